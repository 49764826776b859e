FROM python:3.11-slim
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends libegl1 libgl1-mesa-dri libgomp1 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml README.md ./
COPY trainer trainer
COPY server server
COPY labeling_ui labeling_ui
RUN pip install --no-cache-dir "torch==2.13.0" --index-url https://download.pytorch.org/whl/cpu \
    && pip install --no-cache-dir .
ENV MUJOCO_GL=egl
ENTRYPOINT ["dapper"]
