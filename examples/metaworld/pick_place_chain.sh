#!/usr/bin/env bash
# The whole chain on one Meta-World task, each stage skipped when its output is already there:
#   scripted demos -> diffusion base policy (lerobot-train) -> coverage critic (train-critic,
#   report) -> recovery episodes (augment) -> demos + 20 % recovery (mix) -> LeRobot reads it
#   (lerobot-edit-dataset info) -> fine-tune the base policy on it (lerobot-train).
# Knobs (environment variables): TASK, OUT, DEMOS, BASE_STEPS, CRITIC_STEPS, HOLDOUT (episodes the
# critic report holds out), CRITIC_FLAGS (extra train-critic flags), ROLLOUTS, FINETUNE_STEPS, and
# UNTIL=critic to stop after the critic report. Outputs are reused by path, so a changed knob needs
# a fresh OUT.
set -euo pipefail
cd "$(dirname "$0")/../.."
bash scripts/setup.sh >/dev/null
export HF_HUB_OFFLINE=1 WANDB_MODE=disabled
bin=.venv/bin
task=${TASK:-pick-place-v3}
out=${OUT:-outputs/chain/$task}
demos=${DEMOS:-50}
base_steps=${BASE_STEPS:-3000}
critic_steps=${CRITIC_STEPS:-10000}
rollouts=${ROLLOUTS:-30}
finetune_steps=${FINETUNE_STEPS:-200}
holdout=${HOLDOUT:-5}
read -r -a critic_flags <<< "${CRITIC_FLAGS:-}"
repo=local/${task//-/_}
mkdir -p "$out"

echo "== 1/6 demos: $out/demos"
$bin/lerobot-resample collect --env.type=metaworld_state --env.task="$task" \
  --dataset.repo_id="$repo" --dataset.root="$out/demos" --dataset.num_episodes="$demos" \
  --noise_std=0.1 --seed=0 --resume=true

base="$out/diffusion/checkpoints/last/pretrained_model"
echo "== 2/6 base policy: $base"
if [ ! -f "$base/model.safetensors" ]; then
  rm -rf "$out/diffusion"
  $bin/lerobot-train --dataset.repo_id="$repo" --dataset.root="$out/demos" --policy.type=diffusion \
    '--policy.down_dims=[64,128,256]' --policy.horizon=16 --policy.n_action_steps=8 \
    --policy.noise_scheduler_type=DDIM --policy.num_inference_steps=10 --policy.device=cpu \
    --policy.push_to_hub=false --batch_size=32 --steps="$base_steps" --save_freq="$base_steps" \
    --log_freq=500 --num_workers=0 --wandb.enable=false --env_eval_freq=0 --output_dir="$out/diffusion"
fi

critic="$out/critic/checkpoints/last/pretrained_model"
echo "== 3/6 coverage critic: $critic"
if [ ! -f "$out/critic/critic_report.json" ]; then
  rm -rf "$out/critic"
  $bin/lerobot-resample train-critic --dataset.repo_id="$repo" --dataset.root="$out/demos" \
    --policy.path="$base" --output_dir="$out/critic" --steps="$critic_steps" --batch_size=256 \
    --critic.optimizer_lr=1e-3 --holdout_episodes="$holdout" --log_freq=1000 \
    --cache_dir="$out/cache" "${critic_flags[@]}"
else
  cat "$out/critic/critic_report.json"
fi
if [ "${UNTIL:-}" = critic ]; then
  echo "stopped after the critic (UNTIL=critic): $out/{demos,diffusion,critic}"
  exit 0
fi

echo "== 4/6 recovery episodes and the 20 % mix: $out/recovery, $out/mix"
$bin/lerobot-resample augment --dataset.repo_id="$repo" --dataset.root="$out/demos" \
  --policy.path="$base" --critic.path="$critic" --env.type=metaworld_state --env.task="$task" \
  --output.repo_id="${repo}_recovery" --output.root="$out/recovery" --n_episodes="$rollouts" \
  --target_ratio=0.2 --resume=true
if [ ! -f "$out/mix/meta/info.json" ]; then
  $bin/lerobot-resample mix --demos.repo_id="$repo" --demos.root="$out/demos" \
    --recovery.repo_id="${repo}_recovery" --recovery.root="$out/recovery" \
    --output.repo_id="${repo}_mix" --output.root="$out/mix" --ratio=0.2
fi

echo "== 5/6 LeRobot reads the mix"
$bin/lerobot-edit-dataset --repo_id="${repo}_mix" --root="$out/mix" --operation.type=info 2>&1 | tail -n 12

echo "== 6/6 fine-tune the base policy on the mix: $out/finetune"
if [ ! -f "$out/finetune/checkpoints/last/pretrained_model/model.safetensors" ]; then
  rm -rf "$out/finetune"
  $bin/lerobot-train --policy.path="$base" --dataset.repo_id="${repo}_mix" --dataset.root="$out/mix" \
    --policy.push_to_hub=false --batch_size=32 --steps="$finetune_steps" --save_freq="$finetune_steps" \
    --log_freq=100 --num_workers=0 --wandb.enable=false --env_eval_freq=0 --output_dir="$out/finetune"
fi
echo "chain done: $out/{demos,diffusion,critic,recovery,mix,finetune}"
