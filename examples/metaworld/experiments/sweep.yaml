# Success vs the recovery share of the fine-tuning data on pick-place-v3: 0 % is the refine
# control, 20 % the main RESample mix (both from ablation.yaml), plus 10 % and 40 %.
name: sweep
output_dir: outputs/experiments/metaworld
report_dir: docs/results
tasks: [pick-place-v3]
seeds: [0]
demos: 50
base_steps: 3000
critic_steps: 10000
augment_episodes: 30
ratio: 0.2
ratio_sweep: [0.1, 0.4]
finetune_steps: 1000
eval_episodes: 50
