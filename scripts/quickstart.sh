#!/usr/bin/env bash
# Sets everything up, then runs the main job: the quick profile of the RESample experiment on one
# Meta-World task (drawer-close-v3), end to end -- scripted demos, a diffusion base policy, the coverage
# critic, RESample's augment, the mix, fine-tunes of RESample and the demos-only refine control,
# evaluation of base, refine and RESample -- then prints the results table and where the datasets,
# checkpoints and plots are. 9-10 minutes on 2 idle cores. Flags go on to the experiment:
# --conditions='[base,refine,naive,random,resample]' adds the ablation's other two strategies.
# Running it again skips every finished stage.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export HF_HUB_OFFLINE=1 WANDB_MODE=disabled
.venv/bin/lerobot-resample check-env --env.type=metaworld_state --env.task=drawer-close-v3 --n_branch_points=5
.venv/bin/lerobot-resample experiment --config_path=quick "$@"
