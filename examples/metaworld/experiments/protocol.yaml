# The paired protocol of docs/method.md ("Evaluation protocol") on pick-place-v3: a base policy
# trained twice as long as the ablation's (the `refine` condition then tells whether 1000 more
# demo-only steps still move it), 200 evaluation episodes per condition on shared seeds, batched,
# and RESample in its revised form: the critic bootstrapped from the demos' own next action,
# rank scoring, exploratory frames dropped and branches too short to train on rejected.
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
eval_episodes: 200
eval_batch_size: 16
critic_after: false
# Which of the revisions matter, on the same source rollouts, critic and budget: the exploratory
# frames kept as labels, and the previous defaults (eq. 3's critic, affine scoring, frames kept).
variants:
  keep: {augment_args: ["--exploratory_frames=keep"]}
  prev:
    augment_args: ["--score=affine", "--exploratory_frames=keep"]
    critic_args: ["--critic.bootstrap=policy"]
# Dose control: half the recovery share, for the default RESample setting and both baselines.
ratio_sweep: [0.1]
ratio_sweep_from: [resample_prev, naive, random]
