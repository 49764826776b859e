# One image for the server and the worker (docker-compose.yml). CPU torch from PyTorch's CPU index.
FROM python:3.11-slim
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends libegl1 libgl1-mesa-dri libgomp1 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml README.md alembic.ini ./
COPY alembic alembic
COPY trainer trainer
COPY server server
COPY labeling_ui labeling_ui
# A plain install: the wheel carries the migrations (as trainer/store/migrations).
RUN pip install --no-cache-dir "torch==2.13.0" --index-url https://download.pytorch.org/whl/cpu \
    && pip install --no-cache-dir ".[postgres]"
ENV MUJOCO_GL=egl DAPPER_DATA_DIR=/data
ENTRYPOINT ["dapper"]
