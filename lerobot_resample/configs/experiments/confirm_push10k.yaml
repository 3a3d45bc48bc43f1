# PRE-REGISTERED confirmation of the push-v3 headline (protocol_push10k.yaml), committed before its
# first stage ran; nothing below changes after that. Identical to protocol_push10k.yaml except:
# training seeds [2, 3] (fresh), evaluation seeds from 2 000 000 (never used for a decision), each
# seed's own demos (collect seeds 2000... and 3000...), the critic-free arm `resample_nocritic`
# (RESample's K policy-sampled candidates checked in a seeded random order, no critic choosing), and
# fair mixes (every strategy's episodes in rollout order; the shared budget in trainable frames,
# variants included).
#
# Primary test: RESample vs refine, McNemar's exact test, two-sided, alpha = 0.05, on the 400 new
# pairs (training seeds 2 and 3 x evaluation seeds 2 000 000-2 000 199). Confirmed only if RESample
# has more wins than losses and p < 0.05.
# Secondary: RESample vs naive and vs random (each p < 0.05, same test); RESample vs
# resample_nocritic (same test; does the coverage critic's choice matter?). Also reported, not
# tested: the four-seed pool with protocol_push10k's seeds 0 and 1.
name: confirm_push10k
output_dir: outputs/experiments/confirm_push10k
report_dir: docs/results
tasks: [push-v3]
seeds: [2, 3]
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
eval_seed: 2000000
critic_after: false
