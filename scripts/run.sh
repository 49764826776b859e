#!/usr/bin/env bash
# Install the project into .venv and run the main job. Until the web platform lands (see README), the main job
# is the `fast` benchmark: one quadruped policy trained from scratch, evaluated and rendered to a WebM clip.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
mkdir -p data
.venv/bin/dapper bench train --preset fast --task posture --seed 0 --video data/fast_posture.webm "$@"
