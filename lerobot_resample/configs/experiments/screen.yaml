# Which tasks qualify: demos + base policy + its evaluation only, on candidate tasks.
# A task qualifies when the base success over 50 episodes lies in 20-80 %.
name: screen
output_dir: outputs/experiments/metaworld
report_dir: docs/results
tasks: [pick-place-v3, push-v3, shelf-place-v3, peg-insert-side-v3, sweep-into-v3]
seeds: [0]
conditions: [base]
demos: 50
base_steps: 3000
eval_episodes: 50
