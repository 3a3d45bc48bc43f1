"""Evaluation on fixed seeds, for `eval` and the experiment: batched lockstep episodes whose outcomes
do not depend on the batch, `eval_info.json` in `lerobot-eval`'s layout with every episode's rollout,
and the statistics read from them (Wilson intervals, exact paired tests)."""
