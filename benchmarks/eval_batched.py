"""Batched evaluation: episodes per second at `--batch_size` B vs 1, side by side in one run.

    .venv/bin/python benchmarks/eval_batched.py --policy <checkpoint> [--task pick-place-v3] \
        [--episodes 16] [--batch-size 16]

Both runs evaluate the same episodes (seeds 1 000 000 + i) with `experiment.evaluation`, the code
behind `lerobot-resample eval`; the first is B = 1, the second B episodes in lockstep with one
batched policy call per step. It prints episodes/s of each, the speed-up, and whether every
episode's outcome and every visited state-action is identical in the two runs.
"""

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np  # noqa: E402
from lerobot.configs.policies import PreTrainedConfig  # noqa: E402

from lerobot_resample.envs import MetaworldStateEnvConfig  # noqa: E402
from lerobot_resample.experiment.evaluation import EVAL_SEED, evaluate_policy, load_rollouts  # noqa: E402


def timed_eval(policy: Path, task: str, episodes: int, batch_size: int, out: Path) -> tuple[float, dict]:
    cfg = PreTrainedConfig.from_pretrained(policy)
    cfg.pretrained_path, cfg.device = policy, "cpu"
    start = time.perf_counter()
    info = evaluate_policy(cfg, MetaworldStateEnvConfig(task=task), episodes, EVAL_SEED, out, batch_size)
    return time.perf_counter() - start, info


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", type=Path, required=True)
    parser.add_argument("--task", default="pick-place-v3")
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--batch-size", type=int, default=16)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        single_s, single = timed_eval(args.policy, args.task, args.episodes, 1, Path(tmp, "b1"))
        batched_s, batched = timed_eval(
            args.policy, args.task, args.episodes, args.batch_size, Path(tmp, "bn")
        )
        a, b = load_rollouts(Path(tmp, "b1")), load_rollouts(Path(tmp, "bn"))
        same_rollouts = a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    steps = sum(e["steps"] for e in single["per_episode"])
    print(f"{args.episodes} episodes of {args.task}, {steps} env steps, policy {args.policy}")
    print(f"  B = 1:  {single_s:7.1f} s, {args.episodes / single_s:.3f} episodes/s")
    print(f"  B = {args.batch_size}: {batched_s:7.1f} s, {args.episodes / batched_s:.3f} episodes/s")
    print(f"  speed-up {single_s / batched_s:.2f}x")
    print(
        f"  outcomes identical: {single['per_episode'] == batched['per_episode']}; "
        f"state-actions identical: {same_rollouts}"
    )


if __name__ == "__main__":
    main()
