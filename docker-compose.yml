# Server and worker from one image, sharing the SQLite database and the media folder on the `data` volume.
# `docker compose up` serves http://localhost:8000 (dashboard at /experiments, label pages at /label/ID, API docs
# at /docs); the researcher token is
# DAPPER_API_TOKEN from the environment, or generated on first start, printed in the server's log and kept in
# /data/api_token. For PostgreSQL, set DAPPER_DATABASE_URL on both services.
# The build arguments default to python:3.11-slim, PyTorch's CPU index and PyPI; without Docker Hub, build from a
# local Debian base (scripts/docker_base.sh) and a local torch wheel (README.md, "Docker"). Checked end to end
# (build, page, a tiny experiment's clips, restarts with the volume kept) by scripts/compose_check.sh.
x-dapper: &dapper
  image: dapper:latest
  environment:
    DAPPER_DATA_DIR: /data
    DAPPER_API_TOKEN: ${DAPPER_API_TOKEN:-}
  volumes:
    - data:/data
  restart: unless-stopped
  # tini as PID 1 passes SIGTERM on, so `docker compose stop` ends the worker at once instead of after 10 s.
  init: true

services:
  server:
    <<: *dapper
    build:
      context: .
      args:
        BASE_IMAGE: ${DAPPER_BASE_IMAGE:-python:3.11-slim}
        TORCH_INDEX_URL: ${DAPPER_TORCH_INDEX_URL:-https://download.pytorch.org/whl/cpu}
        PYPI_INDEX_URL: ${DAPPER_PYPI_INDEX_URL:-https://pypi.org/simple}
        WHEELS_URL: ${DAPPER_WHEELS_URL:-}
      # `host` lets the build reach an index or wheel folder served on this machine's 127.0.0.1.
      network: ${DAPPER_BUILD_NETWORK:-default}
    command: ["serve", "--host", "0.0.0.0", "--port", "8000"]
    ports:
      - "8000:8000"
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health')"]
      interval: 10s
      timeout: 5s
      retries: 6
  worker:
    <<: *dapper
    command: ["worker"]
    depends_on:
      server:
        condition: service_healthy

volumes:
  data:
