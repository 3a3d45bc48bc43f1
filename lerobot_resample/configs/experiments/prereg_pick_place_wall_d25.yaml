# PRE-REGISTERED RUN in the regime the pre-registered screen chose (screen_sensitivity_d25_long: 25
# demos, fine-tune schedule B), committed before its first stage ran; nothing below changes after
# that. Settings as the screen's chosen setting: pick-place-wall-v3, each training seed's own 25
# scripted demos, the protocol's 10 000-step small diffusion base, every fine-tune 2000 steps from
# the base at the base's lr 1e-4 with LeRobot's diffusion schedule (500 warmup steps, cosine) and the
# base's normaliser (finetune_stats: base), fair mixes at a 20 % trainable-frame share. Recovery
# conditions as headroom_pick_place_wall.yaml: the in-sample critic (10 000 steps, dataset bootstrap),
# 40 source rollouts, rank scoring with exploratory frames dropped, the critic-free arm
# resample_nocritic; plus the failure-targeted source resample_targeted (beyond the paper) and the
# positive controls more_demos and dagger.
#
# Seeds never used before: training seeds 4 and 5 (demos from collect seeds 4 000 / 5 000, more_demos'
# from 4 500 / 5 500, augment seeds from 140 000 / 150 000), evaluation seeds 6 000 000-6 000 199.
#
# Instrument check (read first): more_demos vs refine, McNemar's exact test, two-sided, alpha = 0.05,
# on the 400 pairs (training seeds 4 and 5 x the 200 evaluation seeds). The instrument counts as able
# to see a data effect only if more_demos has more wins than losses and p < 0.05.
# Primary test: RESample vs refine, the same test on the same 400 pairs. Shown only if RESample has
# more wins than losses and p < 0.05; if the instrument check fails, the primary result is reported
# as one from an instrument that saw no data effect.
# Secondary (same test): RESample vs naive, vs random, vs resample_nocritic, vs resample_targeted;
# dagger vs refine. RESample's effect as a fraction of more_demos' effect over refine, (resample -
# refine) / (more_demos - refine) in success points, with a 95 % paired bootstrap interval over the
# 400 pairs, reported only if the instrument check passes.
name: prereg_pick_place_wall_d25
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
