#!/usr/bin/env bash
# Sets everything up, then runs the whole test suite and prints its 25 slowest tests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
HF_HUB_OFFLINE=1 .venv/bin/python -m pytest --durations=25 "$@"
