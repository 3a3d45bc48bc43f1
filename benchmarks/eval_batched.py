"""Batched evaluation: episodes per second at `--batch_size` B vs 1, side by side in one run.

    .venv/bin/python benchmarks/eval_batched.py --policy <checkpoint> [--task pick-place-v3] \
        [--episodes 16] [--batch-size 16]

Both runs evaluate the same episodes (seeds 1 000 000 + i) with `evaluation.rollouts`, the code
behind `lerobot-resample eval`; the first is B = 1, the second B episodes in lockstep with one
batched policy call per step. It prints episodes/s of each, the speed-up, how many episodes kept
their outcome and length, and the largest difference of the actions taken. Then what bounds the
speed-up: the policy's own action-chunk call (`predict_action_chunk`, no env, no processors) at
1 and at B inputs, alternating for `--rounds` rounds; B x (time at 1) / (time at B) is the most
lockstep batching can give while that call dominates the loop; and one env step's time alone, the
part of the loop that runs env after env at any B.
"""

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from lerobot.configs.policies import PreTrainedConfig  # noqa: E402
from lerobot.policies.factory import get_policy_class  # noqa: E402

from lerobot_resample.envs import MetaworldStateEnvConfig, make_single_env  # noqa: E402
from lerobot_resample.evaluation.rollouts import EVAL_SEED, evaluate_policy, load_rollouts  # noqa: E402


def timed_eval(policy: Path, task: str, episodes: int, batch_size: int, out: Path) -> tuple[float, dict]:
    cfg = PreTrainedConfig.from_pretrained(policy)
    cfg.pretrained_path, cfg.device = policy, "cpu"
    start = time.perf_counter()
    info = evaluate_policy(cfg, MetaworldStateEnvConfig(task=task), episodes, EVAL_SEED, out, batch_size)
    return time.perf_counter() - start, info


def policy_call_seconds(policy: Path, batch_sizes: tuple[int, ...], rounds: int) -> dict[int, float]:
    """Median seconds of one `predict_action_chunk` on `b` random (normalised) observations, per b."""
    cfg = PreTrainedConfig.from_pretrained(policy)
    cfg.device = "cpu"
    model = get_policy_class(cfg.type).from_pretrained(policy, config=cfg).eval()
    n_obs = getattr(cfg, "n_obs_steps", 1)
    times = {b: [] for b in batch_sizes}
    for _ in range(rounds):
        for b in batch_sizes:
            batch = {key: torch.randn(b, n_obs, *f.shape) for key, f in cfg.input_features.items()}
            model.reset()
            start = time.perf_counter()
            with torch.inference_mode():
                model.predict_action_chunk(batch)
            times[b].append(time.perf_counter() - start)
    return {b: statistics.median(t) for b, t in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", type=Path, required=True)
    parser.add_argument("--task", default="pick-place-v3")
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        single_s, single = timed_eval(args.policy, args.task, args.episodes, 1, Path(tmp, "b1"))
        batched_s, batched = timed_eval(
            args.policy, args.task, args.episodes, args.batch_size, Path(tmp, "bn")
        )
        a, b = load_rollouts(Path(tmp, "b1")), load_rollouts(Path(tmp, "bn"))
    pairs = list(zip(single["per_episode"], batched["per_episode"], strict=True))
    same_success = sum(x["success"] == y["success"] for x, y in pairs)
    same_steps = sum(x["steps"] == y["steps"] for x, y in pairs)
    steps = sum(e["steps"] for e in single["per_episode"])
    print(f"{args.episodes} episodes of {args.task}, {steps} env steps, policy {args.policy}")
    for name, seconds, info in (("B = 1", single_s, single), (f"B = {args.batch_size}", batched_s, batched)):
        loop = info["overall"]["eval_s"]
        print(
            f"  {name:<7} {seconds:6.1f} s in all, {loop:6.1f} s in the episode loop, "
            f"{args.episodes / loop:.3f} episodes/s; successes {info['overall']['successes']}"
        )
    print(
        f"  speed-up of the episode loop {single['overall']['eval_s'] / batched['overall']['eval_s']:.2f}x, "
        f"in all {single_s / batched_s:.2f}x"
    )
    print(
        f"  episodes with the same outcome: {same_success} of {args.episodes}; with the same length: {same_steps}"
    )
    if a["action"].shape == b["action"].shape:
        print(f"  largest action difference: {abs(a['action'] - b['action']).max():.2e}")
    calls = policy_call_seconds(args.policy, (1, args.batch_size), args.rounds)
    one, many = calls[1], calls[args.batch_size]
    print(
        f"  one action-chunk call (median of {args.rounds}): {one * 1e3:.1f} ms at 1, {many * 1e3:.1f} ms "
        f"at {args.batch_size}: the policy alone bounds the speed-up at {args.batch_size * one / many:.2f}x"
    )
    step_s = env_step_seconds(args.task)
    print(
        f"  env steps alone (no policy): {step_s * 1e3:.2f} ms each, {steps} of them {steps * step_s:.1f} s, "
        f"one after another at any B; {batched['overall']['eval_s'] - steps * step_s:.1f} s of the B = "
        f"{args.batch_size} loop is everything else"
    )


def env_step_seconds(task: str, steps: int = 500) -> float:
    """Seconds of one env step of `task` on random actions (the serial part of any lockstep loop)."""
    env = make_single_env(MetaworldStateEnvConfig(task=task))
    env.reset(seed=EVAL_SEED)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 4)).astype(np.float32)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset(seed=EVAL_SEED)
    return (time.perf_counter() - start) / steps


if __name__ == "__main__":
    main()
