"""LIBERO resets: what drawing only the images a reset returns saves, against LeRobot's reset.

    MUJOCO_GL=egl .venv/bin/python benchmarks/libero_reset.py [--task_id 0] [--size 128] [--resets 4]

One LIBERO-Spatial env (two cameras at --size x --size), side by side in one run, alternating:
our `reset(seed=s)` (`SeededInitState`: the last two settle steps drawn) and LeRobot's own
`LiberoEnv.reset` underneath it (every camera drawn at the reset, the init state and all ten settle
steps), both from the same init state. It prints the median CPU time of each, their ratio, how many
renders each drew, the median CPU time of one env step, and whether the two gave the same
observation bit for bit.
"""

import argparse
import os
import statistics
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from lerobot.envs.configs import LiberoEnv  # noqa: E402
from robosuite.utils.binding_utils import MjRenderContextOffscreen  # noqa: E402

from lerobot_resample.envs import make_single_env  # noqa: E402

draws = []
_draw = MjRenderContextOffscreen.render
MjRenderContextOffscreen.render = lambda *a, **k: draws.append(1) or _draw(*a, **k)


def observation_bytes(obs: dict) -> bytes:
    parts = [obs["pixels"][k] for k in sorted(obs["pixels"])]
    parts += [
        obs["robot_state"][g][k] for g in ("eef", "gripper", "joints") for k in sorted(obs["robot_state"][g])
    ]
    return b"".join(np.ascontiguousarray(p).tobytes() for p in parts)


def timed_reset(reset, seed: int) -> tuple[float, int, bytes]:
    draws.clear()
    start = time.process_time()
    obs, _ = reset(seed)
    return time.process_time() - start, len(draws), observation_bytes(obs)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--task_id", type=int, default=0)
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--resets", type=int, default=4)
    args = parser.parse_args()
    env = make_single_env(
        LiberoEnv(
            task="libero_spatial",
            task_ids=[args.task_id],
            observation_height=args.size,
            observation_width=args.size,
        )
    )
    libero = env.unwrapped
    env.reset(seed=0)  # the first reset builds the scene

    def lerobots(seed: int):
        libero.init_state_id = seed % len(libero._init_states)  # the state ours starts seed `seed` from
        return libero.reset(seed=seed)

    results = {"ours": [], "lerobot": []}
    same = True
    for seed in range(args.resets):
        ours, theirs = timed_reset(lambda s: env.reset(seed=s), seed), timed_reset(lerobots, seed)
        results["ours"].append(ours)
        results["lerobot"].append(theirs)
        same &= ours[2] == theirs[2]
    step_times = []
    for _ in range(5):
        start = time.process_time()
        env.step(env.action_space.sample() * 0.1)
        step_times.append(time.process_time() - start)
    env.close()
    median = {name: statistics.median(r[0] for r in runs) for name, runs in results.items()}
    print(f"LIBERO-Spatial task {args.task_id}, cameras {args.size}x{args.size}, {args.resets} resets each")
    for name, runs in results.items():
        print(f"  {name:8s} reset: {median[name]:.2f} s CPU (median), {runs[-1][1]} renders")
    print(f"  ours / LeRobot's: {median['ours'] / median['lerobot']:.2f}")
    print(f"  one env step: {statistics.median(step_times):.2f} s CPU")
    print(f"  same observations, bit for bit: {same}")


if __name__ == "__main__":
    main()
