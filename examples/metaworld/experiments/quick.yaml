# Quick profile: the whole chain on reach-v3 in about 15 minutes on 2 CPU cores. Too small to
# tell the conditions apart (10 evaluation episodes each): it shows the pipeline, not the result.
# reach-v3 never closes the gripper, so the trigger counts the gripper as always engaged and
# fires where the hand slows down.
name: quick
output_dir: outputs/experiments/quick
tasks: [reach-v3]
seeds: [0]
demos: 20
base_steps: 600
critic_steps: 1000
critic_args: ["--critic.optimizer_lr=1e-3", "--batch_size=256", "--critic.n_policy_samples=4"]
augment_episodes: 6
augment_args: ["--trigger.gripper_engaged_below=1.01"]
ratio: 0.2
finetune_steps: 100
eval_episodes: 10
critic_after: false
