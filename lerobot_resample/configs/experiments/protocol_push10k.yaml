# The push-v3 protocol (protocol_push.yaml) with a base trained long enough to converge: its 6000-step
# base still gained 5.25 points from 1000 more demo-only steps (p = 0.00051), so `refine` matched
# RESample for the wrong reason. Everything else as there: 50 demos, fine-tunes of 1000 steps that
# continue the schedule, 200 paired evaluation episodes per seed, revised RESample, 40 source rollouts.
name: protocol_push10k
output_dir: outputs/experiments/protocol_push10k
report_dir: docs/results
tasks: [push-v3]
seeds: [0, 1]
demos: 50
base_steps: 10000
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
