# Server and worker from one image, sharing the SQLite database and the media folder on the `data` volume.
# `docker compose up` serves http://localhost:8000 (dashboard at /experiments, label pages at /label/ID, API docs
# at /docs); the researcher token is
# DAPPER_API_TOKEN from the environment, or generated on first start, printed in the server's log and kept in
# /data/api_token. Docker does not run on the development machines: this file is kept minimal and checked by
# hand. For PostgreSQL, set DAPPER_DATABASE_URL on both services.
x-dapper: &dapper
  image: dapper:latest
  environment:
    DAPPER_DATA_DIR: /data
    DAPPER_API_TOKEN: ${DAPPER_API_TOKEN:-}
  volumes:
    - data:/data
  restart: unless-stopped

services:
  server:
    <<: *dapper
    build: .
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
