"""Soak: many writers at once, random `kill -9`s, and afterwards every output absent or whole.

    .venv/bin/python benchmarks/soak.py [--rounds 3] [--writers 8] [--workdir /tmp/soak]
        [--task reach-v3] [--policy_path CKPT]  # a policy of --task adds `augment --strategy=naive` writers

Each round starts `--writers` `collect` runs at once (half on one shared output, half on outputs
of their own; with `--policy_path`, as many `augment` runs the same way), kills a random half of
them with SIGKILL at random moments, and waits for the rest. Then every output must be absent or
load with LeRobot and hold data files byte-identical to one uninterrupted run of the same command;
the absent ones are run again and must then be identical too. Prints one summary line per round
and the totals: runs, killed, refused (another writer held the output), outputs checked, identical.
"""

import argparse
import os
import random
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

from lerobot.datasets import LeRobotDataset

BIN = Path(sys.executable).parent / "lerobot-resample"
ENV = {**os.environ, "HF_HUB_OFFLINE": "1"}
DATA_FILES = ("data", "meta/episodes", "meta/info.json", "meta/tasks.parquet")


def collect_cmd(root: Path, task: str) -> list[str]:
    return [
        str(BIN),
        "collect",
        "--env.type=metaworld_state",
        f"--env.task={task}",
        "--dataset.repo_id=local/soak",
        f"--dataset.root={root}",
        "--dataset.num_episodes=3",
    ]


def augment_cmd(root: Path, task: str, demos: Path, policy: str) -> list[str]:
    return [
        str(BIN),
        "augment",
        "--env.type=metaworld_state",
        f"--env.task={task}",
        "--env.episode_length=60",
        "--dataset.repo_id=local/soak",
        f"--dataset.root={demos}",
        f"--policy.path={policy}",
        "--strategy=naive",
        "--n_episodes=3",
        "--require_success=false",
        "--output.repo_id=local/soak_recovery",
        f"--output.root={root}",
    ]


def data_bytes(root: Path) -> dict[str, bytes]:
    """The files that hold the dataset's content (stats.json is left out: LeRobot writes its keys in
    an order that varies from run to run)."""
    files = {}
    for name in DATA_FILES:
        path = root / name
        for file in sorted(path.rglob("*")) if path.is_dir() else [path]:
            if file.is_file():
                files[file.relative_to(root).as_posix()] = file.read_bytes()
    return files


def run_round(
    commands: dict[Path, list[list[str]]], kill_share: float, kill_within: float, rng: random.Random
) -> dict[str, int]:
    """Start every command at once, SIGKILL a random share at random moments, wait for all."""
    procs = [
        (root, subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=ENV))
        for root, cmds in commands.items()
        for cmd in cmds
    ]
    doomed = rng.sample(range(len(procs)), round(kill_share * len(procs)))
    timers = [threading.Timer(rng.uniform(1, kill_within), procs[i][1].kill) for i in doomed]
    for timer in timers:
        timer.start()
    counts = {"runs": len(procs), "killed": 0, "refused": 0, "failed": 0}
    for _, proc in procs:
        _, err = proc.communicate()
        if proc.returncode == -9:
            counts["killed"] += 1
        elif proc.returncode == 2 and "is being written by another run" in err:
            counts["refused"] += 1
        elif proc.returncode != 0:
            counts["failed"] += 1
            print(err[-2000:], file=sys.stderr)
    for timer in timers:
        timer.cancel()
    return counts


def check_outputs(
    commands: dict[Path, list[list[str]]], reference: dict[str, dict[str, bytes]], repo: dict
) -> dict:
    """Every output absent or whole and identical; the absent ones rerun, then identical too."""
    counts = {"checked": 0, "identical": 0, "absent": 0, "broken": 0}
    for root, cmds in commands.items():
        kind = "augment" if "augment" in cmds[0] else "collect"
        if not root.exists():
            counts["absent"] += 1
            subprocess.run(cmds[0], capture_output=True, env=ENV, check=True)
        counts["checked"] += 1
        LeRobotDataset(repo[kind], root=root)  # loads
        if data_bytes(root) == reference[kind]:
            counts["identical"] += 1
        else:
            counts["broken"] += 1
            print(f"DIFFERS: {root}", file=sys.stderr)
    return counts


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--writers", type=int, default=8, help="collect runs per round (and augment runs)")
    parser.add_argument("--kill_share", type=float, default=0.5)
    parser.add_argument(
        "--kill_within", type=float, default=40, help="kills fall in the first this many seconds"
    )
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/soak"))
    parser.add_argument("--task", default="reach-v3", help="the Meta-World task collected (and augmented)")
    parser.add_argument("--policy_path", default=None, help="a policy of --task: adds augment writers")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    shutil.rmtree(args.workdir, ignore_errors=True)
    demos = args.workdir / "reference_collect"
    subprocess.run(collect_cmd(demos, args.task), capture_output=True, env=ENV, check=True)
    reference = {"collect": data_bytes(demos)}
    repo = {"collect": "local/soak", "augment": "local/soak_recovery"}
    if args.policy_path:
        ref_aug = args.workdir / "reference_augment"
        subprocess.run(
            augment_cmd(ref_aug, args.task, demos, args.policy_path), capture_output=True, env=ENV, check=True
        )
        reference["augment"] = data_bytes(ref_aug)
    totals: dict[str, int] = {}
    for r in range(args.rounds):
        start = time.perf_counter()
        base = args.workdir / f"round{r}"
        shared, shared_n = base / "shared_collect", args.writers // 2
        commands = {shared: [collect_cmd(shared, args.task)] * shared_n}
        commands |= {
            base / f"own_collect{i}": [collect_cmd(base / f"own_collect{i}", args.task)]
            for i in range(args.writers - shared_n)
        }
        if args.policy_path:
            aug = base / "shared_augment"
            commands[aug] = [augment_cmd(aug, args.task, demos, args.policy_path)] * shared_n
            commands |= {
                base / f"own_augment{i}": [
                    augment_cmd(base / f"own_augment{i}", args.task, demos, args.policy_path)
                ]
                for i in range(args.writers - shared_n)
            }
        counts = run_round(commands, args.kill_share, args.kill_within, rng) | check_outputs(
            commands, reference, repo
        )
        print(
            f"round {r}: "
            + ", ".join(f"{k} {v}" for k, v in counts.items())
            + f" ({time.perf_counter() - start:.0f} s)"
        )
        for k, v in counts.items():
            totals[k] = totals.get(k, 0) + v
    print("total: " + ", ".join(f"{k} {v}" for k, v in totals.items()))


if __name__ == "__main__":
    main()
