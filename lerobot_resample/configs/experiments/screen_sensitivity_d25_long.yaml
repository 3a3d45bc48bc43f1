# PRE-REGISTERED SCREEN, schedule B of screen_sensitivity_d25.yaml (its header states the rule for
# all four files): the same demos, base and evaluation seeds; every fine-tune 2000 steps at the
# base's lr 1e-4 with LeRobot's diffusion schedule, the base's normaliser kept. The base is that
# file's (its stage must have run first).
name: screen_sensitivity_d25_long
output_dir: outputs/experiments/screen_sensitivity_d25_long
report_dir: docs/results
tasks: [pick-place-wall-v3]
seeds: [3]
conditions: [base, refine, more_demos]
demos: 25
demos_per_seed: true
base_checkpoint: outputs/experiments/screen_sensitivity_d25/pick-place-wall-v3/seed3/base/checkpoints/last/pretrained_model
ratio: 0.2
fair_mixes: true
finetune_stats: base
finetune_steps: 2000
finetune_args: ["--policy.optimizer_lr=1e-4"]
eval_episodes: 100
eval_batch_size: 16
eval_seed: 5000000
critic_after: false
