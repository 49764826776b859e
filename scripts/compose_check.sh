#!/usr/bin/env bash
# docker-compose.yml end to end, printing what it sees: build, `up -d`, the health endpoint and a label page, a
# tiny experiment with the simulated annotator until its clips and labels exist, then `restart worker` and
# `down` + `up` (volume kept): the experiment, its labels and clips are still there and the worker goes on.
# Rerunnable: it works on its own compose project (COMPOSE_PROJECT_NAME, default dapper-check), whose volume it
# removes first; at the end it takes the project down and keeps the volume (CLEAN=1 removes it, KEEP=1 leaves it up).
#
#   bash scripts/compose_check.sh                        # as a user builds: python:3.11-slim, PyTorch's CPU index
#   bash scripts/docker_base.sh && DAPPER_BASE_IMAGE=dapper-base:bookworm WHEELS_DIR=/path/to/wheels \
#       bash scripts/compose_check.sh                    # no Docker Hub, torch from a local wheel
#
# Environment: DAPPER_BASE_IMAGE, DAPPER_TORCH_INDEX_URL, DAPPER_PYPI_INDEX_URL, DAPPER_WHEELS_URL,
# DAPPER_BUILD_NETWORK go to the build (docker-compose.yml). WHEELS_DIR: a local folder of wheels, served on
# 127.0.0.1:WHEELS_PORT (default 8765) for the build (host network), with torch's dependencies from PyPI.
# COMPOSE: the compose command (default `docker compose`, else `docker-compose`). NO_BUILD=1 skips the build.
# MAX_QUERIES (default 40), CLIP_TIMEOUT (default 1800 s): the experiment and how long to wait for its clips.
set -euo pipefail
cd "$(dirname "$0")/.."

export COMPOSE_PROJECT_NAME=${COMPOSE_PROJECT_NAME:-dapper-check}
MAX_QUERIES=${MAX_QUERIES:-40}
CLIP_TIMEOUT=${CLIP_TIMEOUT:-1800}
BASE=http://localhost:8000
if [ -z "${COMPOSE:-}" ]; then
    if docker compose version >/dev/null 2>&1; then COMPOSE="docker compose"; else COMPOSE=docker-compose; fi
fi
read -r -a compose <<<"$COMPOSE"
export DAPPER_API_TOKEN=${DAPPER_API_TOKEN:-check-$(od -An -N8 -tx1 /dev/urandom | tr -d ' \n')}

say() { printf '\n== %s\n' "$*"; }
fail() { printf '\nFAILED: %s\n' "$*" >&2; "${compose[@]}" ps >&2 || true; "${compose[@]}" logs --tail 40 >&2 || true; exit 1; }
api() { curl -fsS -H "Authorization: Bearer $DAPPER_API_TOKEN" "$@"; }
json() { python3 -c "import json, sys; d = json.load(sys.stdin); print($1)"; }

server_pid=
cleanup() {
    [ -n "$server_pid" ] && kill "$server_pid" 2>/dev/null || true
    if [ "${KEEP:-0}" = 1 ]; then
        echo "KEEP=1: left running (${COMPOSE} -p $COMPOSE_PROJECT_NAME down [-v] stops it); token $DAPPER_API_TOKEN"
    elif [ "${CLEAN:-0}" = 1 ]; then
        "${compose[@]}" down -v
    else
        "${compose[@]}" down
    fi
}
trap cleanup EXIT

if [ -n "${WHEELS_DIR:-}" ]; then
    port=${WHEELS_PORT:-8765}
    python3 -m http.server "$port" --bind 127.0.0.1 --directory "$WHEELS_DIR" >/tmp/dapper-wheels-http.log 2>&1 &
    server_pid=$!
    export DAPPER_WHEELS_URL=http://127.0.0.1:$port/ DAPPER_BUILD_NETWORK=host
    # torch's dependencies from PyPI; pip takes the local 2.13.0+cpu over PyPI's CUDA 2.13.0 (a local version
    # label sorts higher).
    export DAPPER_TORCH_INDEX_URL=${DAPPER_TORCH_INDEX_URL:-https://pypi.org/simple}
    for _ in $(seq 50); do curl -fsS -o /dev/null "$DAPPER_WHEELS_URL" 2>/dev/null && break; sleep 0.2; done
    say "serving $WHEELS_DIR at $DAPPER_WHEELS_URL for the build: $(curl -fsS "$DAPPER_WHEELS_URL" | grep -o 'href="[^"]*\.whl"' | wc -l) wheels"
fi

say "versions"
docker version --format 'docker client {{.Client.Version}}, server {{.Server.Version}}'
"${compose[@]}" version | sed -n 1p
echo "build: base ${DAPPER_BASE_IMAGE:-python:3.11-slim}, torch index ${DAPPER_TORCH_INDEX_URL:-https://download.pytorch.org/whl/cpu}," \
    "index ${DAPPER_PYPI_INDEX_URL:-https://pypi.org/simple}, wheels ${DAPPER_WHEELS_URL:-none}, network ${DAPPER_BUILD_NETWORK:-default}"

say "fresh start: $COMPOSE -p $COMPOSE_PROJECT_NAME down -v"
"${compose[@]}" down -v --remove-orphans
if [ "${NO_BUILD:-0}" != 1 ]; then
    say "build"
    start=$SECONDS
    "${compose[@]}" build server 2>&1 | tee /tmp/dapper-compose-build.log | grep --line-buffered -E '^Step |^torch |uccessfully' \
        || fail "the build failed (log: /tmp/dapper-compose-build.log)"
    echo "built in $((SECONDS - start)) s: $(docker image inspect -f '{{.Id}} {{.Size}}' dapper:latest | awk '{printf "%s, %.0f MB", substr($1, 8, 12), $2/1e6}')"
fi

wait_health() {
    for _ in $(seq 90); do
        if curl -fsS "$BASE/api/v1/health" >/dev/null 2>&1; then return 0; fi
        sleep 2
    done
    fail "no answer from $BASE/api/v1/health in 180 s"
}
worker_state() { docker inspect -f '{{.State.Status}} (restarts {{.RestartCount}}, started {{.State.StartedAt}})' "$("${compose[@]}" ps -q worker)"; }
labels() { api "$BASE/api/v1/experiments/$eid/queries" | json "sum(q['y'] is not None for q in d)"; }
clips_on_volume() { "${compose[@]}" exec -T server sh -c 'find /data -name "*.webm" | wc -l'; }
experiment() { api "$BASE/api/v1/experiments/$eid" | json "f\"status={d['status']} phase={d['phase']} iteration={d['iteration']} labels={d['metrics'].get('labels')} message={d['message']}\""; }
# Wait until the labels pass $1 or the experiment is finished, up to $2 s.
wait_labels_above() {
    local deadline=$((SECONDS + $2)) n status
    while [ $SECONDS -lt $deadline ]; do
        n=$(labels) status=$(api "$BASE/api/v1/experiments/$eid" | json "d['status']")
        if [ "$n" -gt "$1" ] || [ "$status" = finished ]; then echo "$n"; return 0; fi
        [ "$status" = failed ] && fail "the experiment failed: $(experiment)"
        sleep 10
    done
    fail "labels stayed at $1 for $2 s: $(experiment)"
}

say "$COMPOSE up -d"
"${compose[@]}" up -d
wait_health
"${compose[@]}" ps
echo "GET /api/v1/health: $(curl -fsS "$BASE/api/v1/health")"

say "a tiny experiment through the REST API"
eid=$(api -X POST -H 'Content-Type: application/json' "$BASE/api/v1/experiments" \
    -d "{\"name\": \"compose check\", \"preset\": \"tiny\", \"annotator\": \"simulated\", \"threshold\": \"medium\", \"max_queries\": $MAX_QUERIES}" \
    | json "d['id']")
echo "created experiment $eid; start: $(api -X POST "$BASE/api/v1/experiments/$eid/start" | json "d['status']")"
page=$(curl -fsS -w '\n%{http_code}' "$BASE/label/$eid")
echo "GET /label/$eid: HTTP $(tail -1 <<<"$page"), $(grep -o '<title>[^<]*</title>' <<<"$page" | sed -n 1p)"

say "waiting for clips (up to $CLIP_TIMEOUT s)"
start=$SECONDS
while :; do
    clips=$(api "$BASE/api/v1/experiments/$eid/queries" | json "len([q for q in d if q['clip_x_url'] and q['clip_i_url']])")
    [ "$clips" -gt 0 ] && break
    [ $((SECONDS - start)) -gt "$CLIP_TIMEOUT" ] && fail "no clips after $CLIP_TIMEOUT s: $(experiment)"
    [ "$(api "$BASE/api/v1/experiments/$eid" | json "d['status']")" = failed ] && fail "the experiment failed: $(experiment)"
    sleep 10
done
echo "after $((SECONDS - start)) s: $clips queries with both clips; $(clips_on_volume) .webm files on the volume"
url=$(api "$BASE/api/v1/experiments/$eid/queries" | json "[q for q in d if q['clip_x_url']][0]['clip_x_url']")
echo "GET $url: $(curl -fsS -o /dev/null -w 'HTTP %{http_code}, %{content_type}, %{size_download} bytes' "$BASE$url")"
before=$(wait_labels_above 0 900)
echo "labels: $before; $(experiment)"

say "$COMPOSE restart worker"
echo "worker before: $(worker_state)"
"${compose[@]}" restart worker
echo "worker: $(worker_state)"
echo "experiment: $(experiment)"
now=$(labels)
[ "$now" -ge "$before" ] || fail "labels went from $before to $now"
after=$(wait_labels_above "$now" 900)
echo "the worker goes on: labels $now -> $after; $(experiment)"

say "$COMPOSE down, then up -d again (the volume kept)"
"${compose[@]}" down
"${compose[@]}" up -d
wait_health
echo "worker: $(worker_state)"
now=$(labels)
echo "experiment: $(experiment); $(clips_on_volume) .webm files on the volume"
[ "$now" -ge "$after" ] || fail "labels went from $after to $now"
final=$(wait_labels_above "$now" 900)
echo "the worker goes on: labels $now -> $final; $(experiment)"
echo "label page: HTTP $(curl -fsS -o /dev/null -w '%{http_code}' "$BASE/label/$eid")"

say "OK: build, page, clips, restart and down/up with the volume kept"
