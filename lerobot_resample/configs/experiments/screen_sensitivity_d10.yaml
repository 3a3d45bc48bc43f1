# PRE-REGISTERED SCREEN (issue: an instrument that can see a data effect), committed with its
# selection rule before its first stage ran; nothing below changes after that. The rule is the same
# in the four files screen_sensitivity_d{10,25}{,_long}.yaml and in docs/experiments.md
# ("Screen: a regime where added data shows"):
#
#   Settings: demos in {10, 25} x fine-tune schedule in {A: 1000 steps at lr 1e-5, warmup 0 (the
#   pre-registered runs' schedule), B ("_long"): 2000 steps at the base's lr 1e-4 with LeRobot's
#   diffusion schedule (500 warmup steps, cosine)}. Every fine-tune keeps the base's normaliser
#   (finetune_stats: base). Conditions: base, refine (the demos alone) and the positive control
#   more_demos (extra scripted demos, seeds 3 500 on, cut to a 20 % trainable-frame share).
#   Chosen setting: the one where more_demos beats refine by the most, counted as wins minus losses
#   of McNemar's discordant pairs on the 100 shared evaluation episodes; a tie goes to the smaller
#   exact two-sided p, then to fewer demos, then to schedule A. If no
#   setting has more wins than losses, the screen's result is that the instrument sees no data effect
#   in any setting tried, and no pre-registered run follows from it.
#
# Seeds apart from every run so far: pick-place-wall-v3 (the headroom task) with training seed 3
# (its demos from collect seed 3 000, more_demos' from 3 500; seeds 0-2 were used before) and
# evaluation seeds from 5 000 000 (never used). The pre-registered run in the chosen setting will use
# training seeds and evaluation seeds of its own again. The 10 000-step base is the protocol's.
# Schedule B's file trains no base: it starts from this file's (base_checkpoint).
name: screen_sensitivity_d10
output_dir: outputs/experiments/screen_sensitivity_d10
report_dir: docs/results
tasks: [pick-place-wall-v3]
seeds: [3]
conditions: [base, refine, more_demos]
demos: 10
demos_per_seed: true
base_steps: 10000
ratio: 0.2
fair_mixes: true
finetune_stats: base
finetune_steps: 1000
finetune_args: ["--policy.optimizer_lr=1e-5", "--policy.scheduler_warmup_steps=0"]
eval_episodes: 100
eval_batch_size: 16
eval_seed: 5000000
critic_after: false
