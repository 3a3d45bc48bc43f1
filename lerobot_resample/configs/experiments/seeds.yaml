# Three training seeds on pick-place-v3; seed 0's stages are ablation.yaml's.
name: seeds
output_dir: outputs/experiments/metaworld
report_dir: docs/results
tasks: [pick-place-v3]
seeds: [0, 1, 2]
demos: 50
base_steps: 3000
critic_steps: 10000
augment_episodes: 30
ratio: 0.2
finetune_steps: 1000
eval_episodes: 50
