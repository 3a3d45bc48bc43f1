#!/usr/bin/env bash
# Sets everything up, then runs the whole test suite on TEST_WORKERS processes (default 2, one per
# core of the reference machine; each test file stays on one worker, the longest files first, see
# tests/conftest.py) and prints its 25 slowest tests. Each worker, and what it starts, gets its share
# of the cores as torch threads (OMP_NUM_THREADS), so that two workers do not run four.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
workers=${TEST_WORKERS:-2}
threads=$(( $(nproc) / workers ))
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-$(( threads > 0 ? threads : 1 ))}
HF_HUB_OFFLINE=1 .venv/bin/python -m pytest -n "$workers" --dist=loadfile --no-loadscope-reorder --durations=25 "$@"
