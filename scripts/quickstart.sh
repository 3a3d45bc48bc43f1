#!/usr/bin/env bash
# Sets everything up, then runs the main job on the embedded default: scripted pick-place-v3
# demonstrations as a LeRobotDataset, and an exactness check of simulator branching.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export HF_HUB_OFFLINE=1
out=outputs/quickstart
.venv/bin/lerobot-resample collect --env.type=metaworld_state --env.task=pick-place-v3 \
  --dataset.repo_id=local/metaworld_pick_place --dataset.root="$out/demos" \
  --dataset.num_episodes=50 --noise_std=0.1 --resume=true
.venv/bin/lerobot-resample check-env --env.type=metaworld_state --env.task=pick-place-v3 --n_branch_points=20
echo "quickstart: demonstrations in $out/demos"
