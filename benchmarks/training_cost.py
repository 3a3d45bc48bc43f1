"""The CPU cost of a `lerobot-train` step, LeRobot's delta-frame queries vs column views, side by side.

    .venv/bin/python benchmarks/training_cost.py --dataset-root <demos> --repo-id <id> [--steps 300]

Trains the protocol's small diffusion policy (`configs/experiment.py`, `SMALL_DIFFUSION`, batch 32,
one thread) twice per round on the same dataset and seed, alternating the two data paths so that a
change in the machine's load falls on both: LeRobot 0.6.1's own `lerobot-train`, and the same trainer
with `datasets/column_views.py` installed (what every experiment stage runs). It prints the CPU
seconds of each (the process's user + system time, import included), their ratio, LeRobot's own
`data_s` / `updt_s` split of its last logged step, and whether the two final checkpoints are bitwise
the same (model and optimizer state digests).
"""

import argparse
import hashlib
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from lerobot_resample.configs.experiment import SMALL_DIFFUSION

WITH_COLUMN_VIEWS = (
    "import sys\n"
    "from lerobot_resample.datasets.column_views import answer_delta_queries_from_column_views\n"
    "answer_delta_queries_from_column_views()\n"
    "from lerobot.scripts.lerobot_train import main\n"
    "sys.argv[0] = 'lerobot-train'\n"
    "main()\n"
)


def train(path: str, dataset_root: Path, repo_id: str, steps: int, out: Path) -> str:
    """One training's log."""
    flags = [
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={dataset_root}",
        *SMALL_DIFFUSION,
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--batch_size=32",
        f"--steps={steps}",
        f"--save_freq={steps}",
        f"--log_freq={steps}",
        "--seed=3",
        "--num_workers=0",
        "--wandb.enable=false",
        "--env_eval_freq=0",
        f"--output_dir={out}",
    ]
    bin_dir = Path(sys.executable).parent
    argv = (
        [str(bin_dir / "lerobot-train")] if path == "lerobot" else [sys.executable, "-c", WITH_COLUMN_VIEWS]
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    proc = subprocess.run([*argv, *flags], capture_output=True, env=env, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{path}: lerobot-train failed:\n{proc.stderr[-3000:]}")
    return proc.stdout + proc.stderr


def digest(checkpoint: Path) -> str:
    files = ["pretrained_model/model.safetensors", "training_state/optimizer_state.safetensors"]
    return hashlib.sha256(b"".join((checkpoint / f).read_bytes() for f in files)).hexdigest()[:16]


def split(log: str) -> str:
    found = re.findall(r"updt_s:([\d.]+) data_s:([\d.]+)", log)
    return f"updt_s {found[-1][0]}, data_s {found[-1][1]}" if found else "no step logged"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset-root", type=Path, required=True)
    parser.add_argument("--repo-id", required=True)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    cpu = {"lerobot": [], "column views": []}
    digests = set()
    with tempfile.TemporaryDirectory() as tmp:
        for round_ in range(args.rounds):
            for path in cpu:
                out = Path(tmp, f"{path.replace(' ', '_')}{round_}")
                before = os.times()
                log = train(path, args.dataset_root, args.repo_id, args.steps, out)
                after = os.times()
                seconds = (
                    after.children_user
                    - before.children_user
                    + after.children_system
                    - before.children_system
                )
                cpu[path].append(seconds)
                digests.add(digest(out / "checkpoints" / "last"))
                print(
                    f"round {round_} {path:<12} {seconds:7.1f} CPU s  {split(log)}  digest {digest(out / 'checkpoints' / 'last')}"
                )
    for path, seconds in cpu.items():
        print(f"{path:<12} mean {sum(seconds) / len(seconds):7.1f} CPU s for {args.steps} steps")
    ratio = sum(cpu["column views"]) / sum(cpu["lerobot"])
    print(f"column views / lerobot: {ratio:.2f} of the CPU seconds ({1 / ratio:.2f}x)")
    print(
        "final checkpoints bitwise identical"
        if len(digests) == 1
        else f"checkpoints DIFFER: {sorted(digests)}"
    )


if __name__ == "__main__":
    main()
