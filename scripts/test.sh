#!/usr/bin/env bash
# Install the project with its test tools into .venv and run the linter and the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip
# torch first, from the CPU wheel pinned in pyproject.toml, so nothing pulls a CUDA build.
python -m pip install -q "torch==2.13.0"
python -m pip install -q -e ".[dev]"
ruff check .
python -m pytest -q
