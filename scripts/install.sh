#!/usr/bin/env bash
# Create .venv and install the project into it; extra arguments name pip extras, e.g. `dev`.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip
# torch first, from the CPU wheel pinned in pyproject.toml, so nothing pulls a CUDA build.
python -m pip install -q "torch==2.13.0"
extras=$(IFS=,; echo "$*")
python -m pip install -q -e ".${extras:+[$extras]}"
