#!/usr/bin/env bash
# Install the project with its test tools into .venv, then run the linter and the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh dev
. .venv/bin/activate
ruff check .
# Two workers: the end-to-end tests mostly wait on servers and subprocesses; two at once take about 0.6 of the time.
python -m pytest -q -n 2
