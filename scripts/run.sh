#!/usr/bin/env bash
# Install the project into .venv and run the main job: `dapper up` (server + worker on the embedded SQLite
# database under data/), with a Posture experiment for human labeling; it prints the label page, the dashboard
# and the token. Arguments go to `dapper up` (e.g. `--preset tiny` for a quick tour, `--simulated medium` to run
# headless with the simulated annotator). Ctrl-C stops both; running it again resumes.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
exec .venv/bin/dapper up "$@"
