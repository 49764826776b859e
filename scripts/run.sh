#!/usr/bin/env bash
# Install the project into .venv and run the main job. Until the web platform lands (see README), the main job
# is a headless DAPPER experiment with the simulated annotator, then its figures. Extra arguments go to
# `dapper run`; rerunning resumes.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
mkdir -p data
.venv/bin/dapper run --method dapper --task posture --preset fast --threshold medium --max-queries 100 \
  --out data/dapper_posture "$@"
.venv/bin/dapper report data/dapper_posture
