# PRE-REGISTERED EXTENSION of prereg_pick_place_wall_d25 with fine-tune replicates, committed after
# finetune_replicates existed, before any replicate stage ran and before any result of a condition it
# compares was read (prereg_pick_place_wall_d25 was still running; of its evaluations only the base's
# success had been read, 152 / 200 for training seed 4 and 98 / 200 for seed 5). Nothing below changes
# after that (the first commit said "before any evaluation result"; this comment was corrected before
# any replicate stage ran, no setting or test changed).
#
# Why: a change of fine-tune seed alone moved refine by 5 points on 100 evaluation seeds
# (docs/results/finetune_variance_d25_long.json), as much as the screen's more_demos effect, so one
# fine-tune per condition cannot tell a data effect of that size from fine-tune noise.
#
# What: every setting of prereg_pick_place_wall_d25, the same output_dir (so its stages, replicate 0
# of each condition included, are the same stages with the same keys and are not rerun), plus three
# more fine-tunes (lerobot-train --seed = training seed + 100 r, r = 1, 2, 3) of refine, resample and
# more_demos per training seed, each evaluated on the same 200 evaluation seeds. Units: training seeds
# 4 and 5 x replicates 0-3 = 8 per condition; unit (s, r) of one condition pairs with unit (s, r) of
# another.
#
# Instrument check (read first): more_demos vs refine, the exact two-sided sign-flip test of the mean
# of the 8 unit differences (success of more_demos minus refine on the 200 evaluation seeds), alpha =
# 0.05. The instrument counts as able to see a data effect only if the mean difference is > 0 and
# p < 0.05.
# Primary: resample vs refine, the same test. Shown only if the mean difference is > 0 and p < 0.05;
# if the instrument check fails, reported as a result of an instrument that saw no data effect.
# Secondary: resample vs more_demos, the same test. Reported beside each: the mean difference with its
# Student-t 95 % interval, and McNemar's exact test on all 1 600 episode pairs (descriptive: it treats
# the fine-tunes as fixed). Only if the instrument check passes: resample's mean difference over
# refine as a fraction of more_demos' (a point estimate, with both intervals).
name: prereg_pick_place_wall_d25_replicates
output_dir: outputs/experiments/prereg_pick_place_wall_d25
report_dir: docs/results
tasks: [pick-place-wall-v3]
seeds: [4, 5]
conditions: [base, refine, resample, naive, random, more_demos, dagger]
demos: 25
demos_per_seed: true
base_steps: 10000
critic_steps: 10000
critic_args: ["--critic.optimizer_lr=1e-3", "--batch_size=256", "--critic.bootstrap=dataset"]
augment_episodes: 40
augment_args: ["--score=rank", "--exploratory_frames=drop"]
variants:
  nocritic: {augment_args: ["--selection=random"]}
  targeted: {augment_args: ["--source=failures"]}
ratio: 0.2
fair_mixes: true
finetune_stats: base
finetune_steps: 2000
finetune_args: ["--policy.optimizer_lr=1e-4"]
eval_episodes: 200
eval_batch_size: 16
eval_seed: 6000000
critic_after: false
jobs: 2
finetune_replicates: 4
replicated_conditions: [refine, resample, more_demos]
