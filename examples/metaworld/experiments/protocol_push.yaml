# The paired protocol on a second task, push-v3, where the base policy has headroom (24 % after
# 3000 steps in screen.yaml): the same sizes and fine-tunes as protocol.yaml, and RESample at the
# CLI's defaults (eq. 3's critic, affine scoring, exploratory frames kept).
name: protocol_push
output_dir: outputs/experiments/protocol_push
report_dir: docs/results
tasks: [push-v3]
seeds: [0]
demos: 50
base_steps: 6000
critic_steps: 10000
critic_args: ["--critic.optimizer_lr=1e-3", "--batch_size=256"]
augment_episodes: 40
ratio: 0.2
finetune_steps: 1000
finetune_args: ["--policy.optimizer_lr=1e-5", "--policy.scheduler_warmup_steps=0"]
eval_episodes: 200
eval_batch_size: 16
critic_after: false
