# Quick profile: the chain on drawer-close-v3 on 2 CPU cores -- base, the demos-only refine control
# and RESample (`--conditions='[base,refine,naive,random,resample]'` adds the ablation's naive and
# random). Too small to tell the conditions apart (10 evaluation episodes each): it shows the
# pipeline, not the result.
# drawer-close is pushed shut with an open gripper: the default triggers (gripper or contact,
# threshold calibrated on the demos) fire there with no --trigger.* flag.
name: quick
output_dir: outputs/experiments/quick
tasks: [drawer-close-v3]
seeds: [0]
conditions: [base, refine, resample]
demos: 20
base_steps: 600
critic_steps: 1000
critic_args: ["--critic.optimizer_lr=1e-3", "--batch_size=256", "--critic.n_policy_samples=4"]
augment_episodes: 6
ratio: 0.2
finetune_steps: 100
eval_episodes: 10
eval_batch_size: 10  # the 10 episodes of a condition side by side, one batched policy call per step
jobs: 2  # stages that need nothing of each other on the two cores side by side
critic_after: false
