# The paper's Table III ablation on three Meta-World v3 tasks, one training seed.
# Tasks picked by measurement (screen.yaml): base success within 20-80 %.
name: ablation
output_dir: outputs/experiments/metaworld
report_dir: docs/results
tasks: [pick-place-v3, push-v3, sweep-into-v3]
seeds: [0]
demos: 50
base_steps: 3000
critic_steps: 10000
augment_episodes: 30
ratio: 0.2
finetune_steps: 1000
eval_episodes: 50
# The before/after coverage map needs a second critic (~11 min a run); pick-place-v3 has one.
critic_after: false
