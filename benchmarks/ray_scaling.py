"""`augment` and `eval` on Ray against the in-process run of the same work, side by side in one run.

    .venv/bin/python benchmarks/ray_scaling.py \
        --dataset-root outputs/experiments/protocol/pick-place-v3/demos \
        --policy outputs/experiments/protocol/pick-place-v3/seed0/base/checkpoints/last/pretrained_model \
        --critic outputs/experiments/protocol/pick-place-v3/seed0/critic/checkpoints/last/pretrained_model

Each command runs as the user runs it (the CLI, in a fresh process), at `--ray.num_workers` 0 (in
process, no Ray, torch's default thread count), 1 and 2, on the same source rollouts / evaluation
episodes; every Ray run must write the same data files and provenance (or per-episode outcomes),
or the benchmark fails. (The in-process run at one torch thread writes them too: tests/test_ray.py.
At the default thread count its floats round otherwise.) Goal on 2 cores: N = 2 at <= 0.6x the in-process wall time. Also printed: Ray's start-up
overhead (starting a local instance and N actors, each loading the env, policy and critic once),
and the in-process seconds per source rollout and per evaluation episode that the cost estimate
of a larger run (docs/scale-out.md) is computed from.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

BIN = Path(sys.executable).parent


def run(argv: list[str]) -> float:
    start = time.perf_counter()
    result = subprocess.run([str(BIN / argv[0]), *argv[1:]], capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if result.returncode != 0:
        sys.exit(f"{' '.join(argv)} failed:\n{result.stderr[-3000:]}")
    return seconds


def augment_output(root: Path) -> tuple[dict, list, dict]:
    data = {p.relative_to(root): p.read_bytes() for p in sorted((root / "data").rglob("*.parquet"))}
    sidecar = json.loads((root / "meta" / "resample_augment.json").read_text())
    return data, sidecar["episodes"], sidecar["summary"]


def startup_seconds(args, n: int) -> float:
    """A local Ray instance and `n` actors with their workers built (env, policy, critic)."""
    from lerobot_resample.configs.augment import AugmentConfig
    from lerobot_resample.datasets.outputs import DatasetRef
    from lerobot_resample.distributed.config import RayConfig
    from lerobot_resample.distributed.pool import RayPool
    from lerobot_resample.envs import MetaworldStateEnvConfig
    from lerobot_resample.pipeline.augment import load_context, rollout_worker

    cfg = AugmentConfig(
        dataset=DatasetRef(args.repo_id, args.dataset_root),
        env=MetaworldStateEnvConfig(task=args.task),
        policy_path=args.policy,
        critic_path=args.critic,
        ray=RayConfig(num_workers=n),
    )
    trigger = load_context(cfg, cfg.validate()).trigger
    start = time.perf_counter()
    with RayPool(cfg.ray, rollout_worker, (cfg, trigger), "rollout", "source rollout"):
        return time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--dataset-root", required=True)
    parser.add_argument("--repo-id", default="local/pick_place_v3_demos")
    parser.add_argument("--policy", required=True)
    parser.add_argument("--critic", required=True)
    parser.add_argument("--task", default="pick-place-v3")
    parser.add_argument("--rollouts", type=int, default=8)
    parser.add_argument("--episodes", type=int, default=32)
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args()
    env = ["--env.type=metaworld_state", f"--env.task={args.task}"]
    tmp = Path(tempfile.mkdtemp(prefix="ray_scaling_"))
    print(f"{os.cpu_count()} CPUs; outputs in {tmp}")

    rows = []
    augments = {}
    for n in args.workers:
        out = tmp / f"augment_{n}"
        seconds = run(
            [
                "lerobot-resample",
                "augment",
                f"--dataset.repo_id={args.repo_id}",
                f"--dataset.root={args.dataset_root}",
                f"--policy.path={args.policy}",
                f"--critic.path={args.critic}",
                *env,
                "--output.repo_id=local/bench_recovery",
                f"--output.root={out}",
                f"--n_episodes={args.rollouts}",
                f"--ray.num_workers={n}",
            ]
        )
        augments[n] = augment_output(out)
        rows.append(("augment", n, seconds))
    evals = {}
    for n in args.workers:
        out = tmp / f"eval_{n}"
        seconds = run(
            [
                "lerobot-resample",
                "eval",
                f"--policy.path={args.policy}",
                *env,
                f"--eval.n_episodes={args.episodes}",
                f"--eval.batch_size={args.batch_size}",
                f"--output_dir={out}",
                f"--ray.num_workers={n}",
            ]
        )
        evals[n] = json.loads((out / "eval_info.json").read_text())["per_episode"]
        rows.append(("eval", n, seconds))

    reference = args.workers[0]
    on_ray = [n for n in args.workers if n > 0]
    for n in on_ray[1:]:
        if augments[n][:2] != augments[on_ray[0]][:2]:
            sys.exit(f"augment with --ray.num_workers={n} wrote other data than with {on_ray[0]}")
        if evals[n] != evals[on_ray[0]]:
            sys.exit(f"eval with --ray.num_workers={n} gave other outcomes than with {on_ray[0]}")
    same = sum(
        (a["success"], a["steps"]) == (b["success"], b["steps"])
        for a, b in zip(evals[reference], evals[on_ray[0]], strict=True)
    )
    print(
        f"\nevery Ray run wrote the same data files, provenance and outcomes; in process at torch's "
        f"default threads: {same}/{args.episodes} evaluation episodes the same outcome and length\n"
    )

    base = {cmd: s for cmd, n, s in rows if n == reference}
    print(f"{'command':<8} {'workers':>7} {'wall s':>8} {'x in-process':>13}")
    for cmd, n, seconds in rows:
        print(f"{cmd:<8} {n:>7} {seconds:>8.1f} {seconds / base[cmd]:>13.2f}")
    summary = augments[reference][2]
    print(
        f"\nin-process: {base['augment'] / summary['rollouts']:.1f} s per source rollout "
        f"({summary['rollouts']} rollouts, {summary['env_steps']} env steps, {summary['kept']} kept), "
        f"{base['eval'] / args.episodes:.2f} s per evaluation episode (whole command, start-up included)"
    )
    for n in [w for w in args.workers if w > 0]:
        print(
            f"Ray start-up with {n} worker(s) (local instance + actors loading env, policy, critic): "
            f"{startup_seconds(args, n):.1f} s"
        )


if __name__ == "__main__":
    main()
