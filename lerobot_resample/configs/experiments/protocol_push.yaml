# The paired protocol on a second task, push-v3, where the base policy has headroom (24 % after
# 3000 steps in screen.yaml): everything as in protocol.yaml (sizes, fine-tunes that continue the
# base's schedule, RESample revised as the main condition, the CLI's earlier defaults as `prev`).
name: protocol_push
output_dir: outputs/experiments/protocol_push
report_dir: docs/results
tasks: [push-v3]
seeds: [0, 1]
demos: 50
base_steps: 6000
critic_steps: 10000
critic_args: ["--critic.optimizer_lr=1e-3", "--batch_size=256", "--critic.bootstrap=dataset"]
augment_episodes: 40
augment_args: ["--score=rank", "--exploratory_frames=drop"]
ratio: 0.2
finetune_steps: 1000
finetune_args: ["--policy.optimizer_lr=1e-5", "--policy.scheduler_warmup_steps=0"]
eval_episodes: 200
eval_batch_size: 16
critic_after: false
variants:
  prev:
    augment_args: ["--score=affine", "--exploratory_frames=keep"]
    critic_args: ["--critic.bootstrap=policy"]
  # Expert-labelled recovery (docs/method.md): the same branches with every kept frame labelled by
  # the scripted expert: coverage-guided (resample_expert), DAgger (naive_expert), DART-like
  # (random_expert), at the same added-frame budget.
  expert:
    augment_args: ["--relabel=expert"]
  naive_expert:
    augment_args: ["--relabel=expert"]
  random_expert:
    augment_args: ["--relabel=expert"]
  # The expert drives each kept branch on from the end of its exploratory segment (the episode is
  # the expert's own correction, consistent across a chunk), instead of relabelling the policy's path.
  driven:
    augment_args: ["--recovery_driver=expert"]
