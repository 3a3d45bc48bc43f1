"""LIBERO snapshots: what one costs, and what a K-candidate trigger costs, against one env step.

    MUJOCO_GL=egl .venv/bin/python benchmarks/libero_snapshot.py [--task_id 0] [--size 128]

One LIBERO-Spatial env (two cameras at --size x --size, as LeRobot builds it), side by side in
one run:

- one env step; a snapshot and a restore (the backend as it is: physics state and Python
  attributes, the model held, not copied), each as a ratio to the step; the bytes a snapshot holds;
- the same snapshot plus a copy of every model array, which is what each new simulator's first
  snapshot took before (a hard reset builds a new simulator, so every episode paid it);
- the peak memory that a trigger allocates (tracemalloc: one snapshot, then K restores, each
  followed by `--steps` env steps with random actions), with and without that model copy, and the
  trigger's env-side time (the policy's share depends on the policy and the device);
- which model arrays two hard resets changed.
"""

import argparse
import os
import pickle
import statistics
import time
import tracemalloc

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from lerobot.envs.configs import LiberoEnv  # noqa: E402

from lerobot_resample.branching.robosuite import RobosuiteBackend, _model_arrays  # noqa: E402
from lerobot_resample.envs import make_single_env  # noqa: E402


def timed(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def trigger(env, backend, k: int, steps: int, copy_model: bool, rng) -> None:
    """One snapshot and K candidate rollouts from it (with the model copy a snapshot used to take)."""
    state = backend.snapshot(env)
    model_copy = {n: a.copy() for n, a in _model_arrays(state.model).items()} if copy_model else None
    for _ in range(k):
        backend.restore(env, state)
        for _ in range(steps):
            env.step(rng.uniform(-1, 1, 7).astype(np.float32))
    del model_copy


def peak_allocated_mb(fn) -> float:
    tracemalloc.start()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**20


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task_id", type=int, default=0)
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--k", type=int, default=8)
    parser.add_argument("--steps", type=int, default=40, help="steps per candidate (H_e + H = 8 + 32)")
    args = parser.parse_args()

    env = make_single_env(
        LiberoEnv(
            task="libero_spatial",
            task_ids=[args.task_id],
            observation_height=args.size,
            observation_width=args.size,
        )
    )
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    backend = RobosuiteBackend()
    step = timed(lambda: env.step(rng.uniform(-1, 1, 7).astype(np.float32)), args.repeats)
    state = backend.snapshot(env)
    snapshot = timed(lambda: backend.snapshot(env), args.repeats)
    restore = timed(lambda: backend.restore(env, state), args.repeats)
    arrays = _model_arrays(state.model)
    model_bytes = sum(a.nbytes for a in arrays.values())
    copy_model = timed(lambda: {n: a.copy() for n, a in arrays.items()}, 3)
    held = len(pickle.dumps((state.physics, state.wrappers, state.objects, state.global_rng)))
    print(
        f"LIBERO-Spatial task {args.task_id}, two {args.size}x{args.size} cameras; medians of {args.repeats}"
    )
    print(f"  env step                         {step * 1e3:8.1f} ms")
    print(f"  snapshot                         {snapshot * 1e3:8.1f} ms  ({snapshot / step:.3f} x step)")
    print(f"  restore (same simulator)         {restore * 1e3:8.1f} ms  ({restore / step:.3f} x step)")
    print(f"  snapshot bytes (pickled)         {held / 1e6:8.3f} MB")
    print(
        f"  before: + model copy             {copy_model * 1e3:8.1f} ms  ({(snapshot + copy_model) / step:.3f} x step), "
        f"{model_bytes / 1e6:.1f} MB more, once per simulator (every episode)"
    )
    seconds = timed(lambda: trigger(env, backend, args.k, args.steps, False, rng), 1)
    print(f"  K={args.k} trigger, {args.steps} steps per candidate: env side {seconds:.1f} s")
    for copy in (False, True):
        peak = peak_allocated_mb(lambda c=copy: trigger(env, backend, args.k, args.steps, c, rng))
        print(f"    peak allocated, {'before (model copied)' if copy else 'now':22s} {peak:8.1f} MB")
    changed = set()
    for seed in (1, 2):  # hard resets: each compiles a new model
        before = {n: a.copy() for n, a in _model_arrays(backend.snapshot(env).model).items()}
        env.reset(seed=seed)
        after = _model_arrays(backend.snapshot(env).model)
        changed |= {
            n for n in before if after[n].shape != before[n].shape or not np.array_equal(after[n], before[n])
        }
    print(f"  model arrays two hard resets changed: {sorted(changed)}, of {len(after)}")
    env.close()


if __name__ == "__main__":
    main()
