# Why RESample does not win on pick-place-v3 (ablation.yaml): one knob at a time.
# The same settings as ablation.yaml, so its stages (demos, base, critic, the main strategies)
# are reused; each variant re-runs augment (and, with critic_args, its critic), then mix at the
# main conditions' frame budget, fine-tune and eval. The defaults (docs/method.md): K=8, H_e=8, H=32,
# alpha=1, trigger threshold 0.5, every branch kept whatever its length. A variant with
# critic_args trains its own critic (about 11 min more).
name: investigate
output_dir: outputs/experiments/metaworld
report_dir: docs/results
tasks: [pick-place-v3]
seeds: [0]
demos: 50
base_steps: 3000
critic_steps: 10000
augment_episodes: 30
ratio: 0.2
finetune_steps: 1000
eval_episodes: 50
variants:
  k16: {augment_args: ["--num_candidates=16"]}          # K: twice the candidates per trigger
  he4: {augment_args: ["--exploratory_steps=4"]}        # H_e: half the exploratory segment (8 is the chunk's limit)
  thr08: {augment_args: ["--trigger.threshold=0.8"]}    # trigger only on slower, gripper-engaged steps
  minlen16: {augment_args: ["--min_episode_frames=16"]} # drop the near-success 1- and 5-frame branches
  alpha3: {critic_args: ["--critic.alpha=3"]}           # alpha: a more conservative critic scores the candidates
  recipe: {critic_args: ["--critic.gamma=0.9", "--critic.uniform_samples=8"]}  # the best held-out critic recipe (README "Measured") at 50 demos
