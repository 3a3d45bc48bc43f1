# PRE-REGISTERED protocol on a multi-stage task with headroom, committed before its first stage ran;
# nothing below changes after that. The task is pick-place-wall-v3 (lift the puck over a wall, then
# place it): the first task of `screen_multistage`'s list whose base qualified (base 53 % [43, 62],
# refine 54 %, +1 point, 3/2 discordant of 100, on screening seeds 3 000 000-3 000 099 with training
# seed 0; assembly-v3, screened before it, did not qualify). Identical to confirm_push10k.yaml
# except: the task, training seeds [1, 2] (not the screen's seed 0, so the base that chose the task
# is not one of those tested), evaluation seeds from 4 000 000 (never used for a decision).
# Everything else as there: each seed's own demos, 10 000-step base, the in-sample critic, 40 source
# rollouts, rank scoring with exploratory frames dropped, the critic-free arm `resample_nocritic`,
# fair mixes at a 20 % trainable-frame share, 1000-step fine-tunes that continue the schedule, 200
# paired evaluation episodes per seed.
#
# Primary test: RESample vs refine, McNemar's exact test, two-sided, alpha = 0.05, on the 400 pairs
# (training seeds 1 and 2 x evaluation seeds 4 000 000-4 000 199). Shown only if RESample has more
# wins than losses and p < 0.05.
# Secondary: RESample vs naive and vs random (each p < 0.05, same test); RESample vs
# resample_nocritic (same test; does the coverage critic's choice matter?).
name: headroom_pick_place_wall
output_dir: outputs/experiments/headroom_pick_place_wall
report_dir: docs/results
tasks: [pick-place-wall-v3]
seeds: [1, 2]
demos: 50
demos_per_seed: true
base_steps: 10000
critic_steps: 10000
critic_args: ["--critic.optimizer_lr=1e-3", "--batch_size=256", "--critic.bootstrap=dataset"]
augment_episodes: 40
augment_args: ["--score=rank", "--exploratory_frames=drop"]
variants:
  nocritic: {augment_args: ["--selection=random"]}
ratio: 0.2
fair_mixes: true
finetune_steps: 1000
finetune_args: ["--policy.optimizer_lr=1e-5", "--policy.scheduler_warmup_steps=0"]
eval_episodes: 200
eval_batch_size: 16
eval_seed: 4000000
critic_after: false
