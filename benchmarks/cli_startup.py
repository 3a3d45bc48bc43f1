"""How long a user waits for `--help`: `lerobot-resample` beside LeRobot's own `lerobot-train`.

    .venv/bin/python benchmarks/cli_startup.py [--rounds 5]

Runs each command's `--help` as a fresh process, the commands alternating within each round so
that a change in the machine's load falls on all of them, and prints the median wall and CPU
seconds of each and its ratio to `lerobot-train --help`. The top-level usage lists the commands
without importing torch or LeRobot; a command's `--help` needs its config, so it imports them.
"""

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

BIN = Path(sys.executable).parent
COMMANDS = {
    "lerobot-train --help": ["lerobot-train", "--help"],
    "lerobot-resample --help": ["lerobot-resample", "--help"],
    "lerobot-resample augment --help": ["lerobot-resample", "augment", "--help"],
}
REFERENCE = "lerobot-train --help"


def timed(argv: list[str]) -> tuple[float, float]:
    """(wall, CPU) seconds of one run of `argv`, its children's CPU included."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([str(BIN / argv[0]), *argv[1:]], capture_output=True, check=True, env=os.environ)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    runs = {name: [] for name in COMMANDS}
    for _ in range(args.rounds):
        for name, argv in COMMANDS.items():
            runs[name].append(timed(argv))
    reference = statistics.median(cpu for _, cpu in runs[REFERENCE])
    print(f"{'command':<34} {'wall s':>8} {'CPU s':>8} {'CPU / ' + REFERENCE:>28}")
    for name, times in runs.items():
        wall = statistics.median(w for w, _ in times)
        cpu = statistics.median(c for _, c in times)
        print(f"{name:<34} {wall:8.2f} {cpu:8.2f} {cpu / reference:28.3f}")


if __name__ == "__main__":
    main()
