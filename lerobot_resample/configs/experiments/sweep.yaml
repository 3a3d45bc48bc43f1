# Success vs the recovery share of the fine-tuning data on pick-place-v3: 0 % is the refine
# control (ablation.yaml); 10, 20 and 40 % mix RESample data from 150 source rollouts, since the
# ablation's 30 reach only about 12 %. Variant `long` (the same 150 rollouts mixed at the
# ablation's equal budget) also shows what choosing the best-scored episodes from more does.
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
variants:
  long: {augment_args: ["--n_episodes=150"]}
ratio_sweep: [0.1, 0.2, 0.4]
ratio_sweep_from: [resample_long]
finetune_steps: 1000
eval_episodes: 50
