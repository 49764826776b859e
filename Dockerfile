# One image for the server and the worker (docker-compose.yml). CPU torch from PyTorch's CPU index.
# Build arguments (docker-compose.yml passes them from DAPPER_* variables; README.md, "Docker"):
#   BASE_IMAGE       a Python 3.11 image: python:3.11-slim, or a local Debian bookworm root made by
#                    scripts/docker_base.sh (no Docker Hub needed)
#   TORCH_INDEX_URL  where torch comes from (PyTorch's CPU index; its CUDA build on PyPI is several GB)
#   PYPI_INDEX_URL   where everything else comes from
#   WHEELS_URL       optional: a find-links folder or page searched too (e.g. a local CPU torch wheel)
ARG BASE_IMAGE=python:3.11-slim
FROM ${BASE_IMAGE}
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
ARG PYPI_INDEX_URL=https://pypi.org/simple
ARG WHEELS_URL=
# EGL offscreen rendering and torch's OpenMP; a base that has them (scripts/docker_base.sh) needs no apt mirror.
RUN if dpkg -s libegl1 libgl1-mesa-dri libgomp1 >/dev/null 2>&1; then echo "runtime libraries: in the base"; \
    else apt-get update -qq && apt-get install -y -qq --no-install-recommends libegl1 libgl1-mesa-dri libgomp1 \
    && rm -rf /var/lib/apt/lists/*; fi
# A venv, since Debian's own python3 is externally managed (PEP 668); the same on the slim image.
ENV VIRTUAL_ENV=/opt/venv PATH=/opt/venv/bin:$PATH PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN python3 -m venv /opt/venv \
    && pip install -q --index-url "$PYPI_INDEX_URL" ${WHEELS_URL:+--find-links "$WHEELS_URL"} --upgrade pip
# torch before the code, so that a code change does not fetch it again.
RUN pip install --index-url "$TORCH_INDEX_URL" ${WHEELS_URL:+--find-links "$WHEELS_URL"} "torch==2.13.0" \
    && python -c "import torch; print('torch', torch.__version__, 'cuda', torch.version.cuda)"
WORKDIR /app
COPY pyproject.toml README.md alembic.ini ./
COPY alembic alembic
COPY trainer trainer
COPY server server
COPY labeling_ui labeling_ui
# A plain install: the wheel carries the migrations (as trainer/store/migrations).
RUN pip install --index-url "$PYPI_INDEX_URL" ${WHEELS_URL:+--find-links "$WHEELS_URL"} ".[postgres]"
ENV MUJOCO_GL=egl DAPPER_DATA_DIR=/data
ENTRYPOINT ["dapper"]
