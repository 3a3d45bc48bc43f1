#!/usr/bin/env bash
# Sets everything up, then runs the whole test suite on TEST_WORKERS processes (default 2, one per
# core of the reference machine; each test file stays on one worker, the longest files first, see
# tests/conftest.py) and prints its 25 slowest tests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
HF_HUB_OFFLINE=1 .venv/bin/python -m pytest -n "${TEST_WORKERS:-2}" --dist=loadfile --no-loadscope-reorder --durations=25 "$@"
