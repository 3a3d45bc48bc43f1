# Screen for a task with headroom (issue: "a task with headroom, multi-stage"): Meta-World's
# multi-stage tasks with the protocol's base (50 demos of the task's own seed range, 10 000-step
# diffusion base) and its demos-only fine-tune (`refine`, 1000 steps at lr 1e-5), nothing else.
# A task qualifies when its base is converged by the protocol's rule (refine - base within 3 points)
# and succeeds 50-80 %. Evaluation seeds from 3 000 000 are used for this choice only: the headroom
# protocol that follows evaluates on seeds of its own (4 000 000 on), so the choice does not see them.
# Cost, 2 CPU cores: about an hour per task and core (the base is ~45 min at ~3.5 steps/s), 8 tasks
# about 4 h with one task per core (`taskset`, docs/commands.md "experiment").
name: screen_multistage
output_dir: outputs/experiments/screen_multistage
report_dir: docs/results
tasks:
  - assembly-v3
  - pick-place-wall-v3
  - bin-picking-v3
  - hammer-v3
  - peg-insert-side-v3
  - stick-pull-v3
  - disassemble-v3
  - box-close-v3
seeds: [0]
conditions: [base, refine]
demos: 50
demos_per_seed: true
base_steps: 10000
finetune_steps: 1000
finetune_args: ["--policy.optimizer_lr=1e-5", "--policy.scheduler_warmup_steps=0"]
eval_episodes: 100
eval_batch_size: 16
eval_seed: 3000000
critic_after: false
