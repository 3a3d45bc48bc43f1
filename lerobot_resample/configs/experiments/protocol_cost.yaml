# The small protocol `benchmarks/protocol_cost.py` times from two commits: one seed of the headroom
# task with every condition (the ablation and both positive controls), each stage kind the protocol
# has, cut to minutes (short trainings, few rollouts and episodes). What it computes is not a result.
name: protocol_cost
output_dir: outputs/experiments/protocol_cost
report_dir: outputs/experiments/protocol_cost/report
tasks: [pick-place-wall-v3]
seeds: [0]
conditions: [base, refine, naive, random, resample, more_demos, dagger]
demos: 10
base_steps: 400
critic_steps: 400
critic_args: ["--critic.optimizer_lr=1e-3", "--batch_size=256", "--critic.bootstrap=dataset"]
augment_episodes: 3
augment_args: ["--score=rank", "--exploratory_frames=drop", "--require_success=false"]
ratio: 0.2
finetune_steps: 100
finetune_args: ["--policy.optimizer_lr=1e-5", "--policy.scheduler_warmup_steps=0"]
eval_episodes: 8
eval_batch_size: 8
critic_after: false
