"""The CPU cost of the protocol's trainings, LeRobot's dataset reads vs `datasets/fast_reads.py`.

    .venv/bin/python benchmarks/training_cost.py --dataset-root <demos> --repo-id <id> \
        [--steps 300] [--rounds 2] [--critic-policy <base checkpoint> --critic-steps 300]

Trains the protocol's small diffusion policy (`configs/experiment.py`, `SMALL_DIFFUSION`, batch 32)
and, with `--critic-policy`, its coverage critic (`train-critic`, batch 256, the policy-sample cache
included), each on one thread, with the same dataset and seed, once per round through each read path,
the two paths alternating so that a change in the machine's load falls on both: LeRobot 0.6.1's own
reads, and the fast reads every experiment stage and `lerobot-resample` command use. Prints the CPU
seconds of each run (user + system, start-up included), the ratio per training kind, LeRobot's own
`data_s` / `updt_s` split of the last logged step, and whether the final checkpoints are bitwise
the same.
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

# The two read paths, as programs: LeRobot's `lerobot-train` main, and `lerobot-resample`'s main
# (which installs the fast reads), the latter with the install made a no-op for LeRobot's reads.
PROGRAMS = {
    ("base", "lerobot"): "from lerobot.scripts.lerobot_train import main",
    ("base", "fast reads"): (
        "from lerobot_resample.datasets.fast_reads import use_fast_dataset_reads\n"
        "use_fast_dataset_reads()\n"
        "from lerobot.scripts.lerobot_train import main"
    ),
    ("critic", "lerobot"): (
        "import lerobot_resample.datasets.fast_reads as reads\n"
        "reads.use_fast_dataset_reads = lambda: None\n"
        "from lerobot_resample.scripts.cli import main"
    ),
    ("critic", "fast reads"): "from lerobot_resample.scripts.cli import main",
}


def flags(kind: str, args: argparse.Namespace, out: Path) -> list[str]:
    data = [f"--dataset.repo_id={args.repo_id}", f"--dataset.root={args.dataset_root}"]
    if kind == "critic":
        return [
            "train-critic",
            *data,
            f"--policy.path={args.critic_policy}",
            f"--output_dir={out}",
            f"--cache_dir={out.parent / (out.name + '_cache')}",
            f"--steps={args.critic_steps}",
            "--critic.optimizer_lr=1e-3",
            "--batch_size=256",
            "--critic.bootstrap=dataset",
        ]
    return [
        *data,
        *SMALL_DIFFUSION,
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--batch_size=32",
        f"--steps={args.steps}",
        f"--save_freq={args.steps}",
        f"--log_freq={args.steps}",
        "--seed=3",
        "--num_workers=0",
        "--wandb.enable=false",
        "--env_eval_freq=0",
        f"--output_dir={out}",
    ]


def train(kind: str, path: str, argv: list[str]) -> tuple[float, str]:
    """CPU seconds and log of one training."""
    program = f"import sys\n{PROGRAMS[kind, path]}\nsys.argv[0] = 'benchmark'\nmain()\n"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    before = os.times()
    proc = subprocess.run([sys.executable, "-c", program, *argv], capture_output=True, env=env, text=True)
    after = os.times()
    if proc.returncode != 0:
        raise SystemExit(f"{kind} / {path}: training failed:\n{proc.stderr[-3000:]}")
    cpu = after.children_user - before.children_user + after.children_system - before.children_system
    return cpu, proc.stdout + proc.stderr


def digest(out: Path) -> str:
    files = ["pretrained_model/model.safetensors", "training_state/optimizer_state.safetensors"]
    last = out / "checkpoints" / "last"
    return hashlib.sha256(b"".join((last / f).read_bytes() for f in files)).hexdigest()[:16]


def split(log: str) -> str:
    found = re.findall(r"updt_s:([\d.]+) data_s:([\d.]+)", log)
    return f"updt_s {found[-1][0]}, data_s {found[-1][1]}" if found else "no step logged"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset-root", type=Path, required=True)
    parser.add_argument("--repo-id", required=True)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--critic-policy", type=Path, help="a base checkpoint: also time its critic")
    parser.add_argument("--critic-steps", type=int, default=300)
    args = parser.parse_args()
    kinds = ["base", *(["critic"] if args.critic_policy else [])]
    cpu = {(kind, path): [] for kind in kinds for path in ("lerobot", "fast reads")}
    digests = {kind: set() for kind in kinds}
    with tempfile.TemporaryDirectory() as tmp:
        for round_ in range(args.rounds):
            for kind, path in cpu:
                out = Path(tmp, f"{kind}_{path.replace(' ', '_')}{round_}")
                seconds, log = train(kind, path, flags(kind, args, out))
                cpu[kind, path].append(seconds)
                digests[kind].add(digest(out))
                print(
                    f"round {round_} {kind:<6} {path:<10} {seconds:7.1f} CPU s  {split(log)}  {digest(out)}"
                )
    for kind in kinds:
        old, new = sum(cpu[kind, "lerobot"]), sum(cpu[kind, "fast reads"])
        steps = args.critic_steps if kind == "critic" else args.steps
        same = "bitwise identical" if len(digests[kind]) == 1 else f"DIFFER {sorted(digests[kind])}"
        print(
            f"{kind}: {old / args.rounds:.1f} vs {new / args.rounds:.1f} CPU s for {steps} steps, "
            f"fast reads / lerobot {new / old:.2f} ({old / new:.2f}x); final checkpoints {same}"
        )


if __name__ == "__main__":
    main()
