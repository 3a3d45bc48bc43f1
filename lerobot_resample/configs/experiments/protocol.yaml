# The paired protocol of docs/method.md ("Evaluation protocol") on pick-place-v3: a base policy
# trained twice as long as the ablation's (the `refine` condition then tells whether 1000 more
# demo-only steps still move it), 200 evaluation episodes per condition on shared seeds, batched,
# and RESample in its revised form: the critic bootstrapped from the demos' own next action,
# rank scoring, exploratory frames dropped and branches too short to train on rejected.
# Fine-tunes continue the base's schedule instead of restarting it: a constant-then-cosine 1e-5
# with no warmup, about the base's own learning rate over its last 1000 steps. (Restarting at the
# preset's 1e-4 with 500 warmup steps cost `refine` 6.5 points; docs/experiments.md.)
name: protocol
output_dir: outputs/experiments/protocol
report_dir: docs/results
tasks: [pick-place-v3]
seeds: [0]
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
# The previous defaults (eq. 3's critic, affine scoring, exploratory frames kept: the CLI's
# defaults before the revised setting became the default) on the same source rollouts and budget.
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
