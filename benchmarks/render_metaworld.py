"""Meta-World pixel observations: env steps per second with and without the fast render
settings (shadows, reflections and multisampling off), side by side in one run.

    MUJOCO_GL=egl .venv/bin/python benchmarks/render_metaworld.py [--steps 100]

Each row steps `metaworld_state` with `--env.cameras=[corner2]` at one image size, with the
MuJoCo defaults the Meta-World models ship (MSAA x4, 4096² shadow map) and with
`--env.fast_render=true`; the last column is the speed-up. The state-only step rate is the
ceiling.
"""

import argparse
import os
import time
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco creates a GL context

import numpy as np  # noqa: E402

from lerobot_resample.envs import MetaworldStateEnvConfig, make_single_env  # noqa: E402


def steps_per_second(cfg: MetaworldStateEnvConfig, steps: int) -> float:
    env = make_single_env(cfg)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    env.step(rng.uniform(-1, 1, 4).astype(np.float32))  # the first render builds the GL context
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        if terminated or truncated:
            env.reset(seed=1)
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--task", default="pick-place-v3")
    parser.add_argument("--sizes", type=int, nargs="*", default=[64, 128, 256])
    args = parser.parse_args()
    warnings.filterwarnings("ignore")

    state = steps_per_second(MetaworldStateEnvConfig(task=args.task), args.steps * 10)
    print(f"{args.task}, camera corner2, {args.steps} steps per row; state only: {state:.0f} steps/s")
    header = f"{'image':>7} {'default steps/s':>16} {'fast steps/s':>13} {'fast / default':>15}"
    print(header)
    print("-" * len(header))
    for size in args.sizes:
        rates = [
            steps_per_second(
                MetaworldStateEnvConfig(
                    task=args.task, cameras=["corner2"], image_size=size, fast_render=fast
                ),
                args.steps,
            )
            for fast in (False, True)
        ]
        print(
            f"{size:>4}x{size:<2} {rates[0]:>16.1f} {rates[1]:>13.1f} {rates[1] / rates[0]:>15.1f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
