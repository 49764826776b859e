#!/usr/bin/env bash
# Install the project into .venv and run the main job. Until the web platform lands (see README), the main job
# is the `fast` benchmark: one quadruped policy trained from scratch, evaluated and rendered to a WebM clip.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip
python -m pip install -q "torch==2.13.0"
python -m pip install -q -e .
mkdir -p data
dapper bench train --preset fast --task posture --seed 0 --video data/fast_posture.webm "$@"
