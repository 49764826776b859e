#!/usr/bin/env bash
# Install the project into .venv and run the main job: `dapper up` (server + worker on the embedded SQLite
# database under data/). Without arguments it runs headless with the simulated annotator at the medium
# threshold; arguments replace that (e.g. `--preset tiny --simulated small`, or `--preset fast` for a
# human-labelled experiment). Ctrl-C stops both; running it again resumes.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
if [ "$#" -eq 0 ]; then set -- --simulated medium; fi
exec .venv/bin/dapper up "$@"
