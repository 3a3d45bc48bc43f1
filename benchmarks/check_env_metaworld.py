"""Branching exactness and cost on many Meta-World tasks, in one run.

    .venv/bin/python benchmarks/check_env_metaworld.py [--n_branch_points 20]

Prints, per task, whether every replay after a restore was bitwise identical, and the median
snapshot + restore time as a ratio to one env step measured in the same run. Exits non-zero on
any mismatch.
"""

import argparse
import sys
import warnings

from lerobot_resample.branching.exactness import check_env
from lerobot_resample.configs.check_env import CheckEnvConfig
from lerobot_resample.envs import MetaworldStateEnvConfig

TASKS = [
    "pick-place-v3",
    "push-v3",
    "door-open-v3",
    "assembly-v3",
    "reach-v3",
    "drawer-close-v3",
    "button-press-v3",
    "window-open-v3",
    "peg-insert-side-v3",
    "basketball-v3",
    "door-lock-v3",
    "sweep-v3",
    "bin-picking-v3",
    "soccer-v3",
    "lever-pull-v3",
]


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--n_branch_points", type=int, default=20)
    parser.add_argument("--tasks", nargs="*", default=TASKS)
    args = parser.parse_args()
    warnings.filterwarnings("ignore")

    header = (
        f"{'task':<20} {'points':>6} {'restores':>8} {'replayed':>8} {'exact':>6} "
        f"{'snap ms':>8} {'rest ms':>8} {'step ms':>8} {'(s+r)/step':>10}"
    )
    print(header)
    print("-" * len(header))
    all_exact = True
    for task in args.tasks:
        report = check_env(
            CheckEnvConfig(env=MetaworldStateEnvConfig(task=task), n_branch_points=args.n_branch_points)
        )
        all_exact &= report.exact
        print(
            f"{task:<20} {report.branch_points:>6} {report.restores:>8} {report.replayed_steps:>8} "
            f"{'yes' if report.exact else 'NO':>6} {report.snapshot_s * 1e3:>8.3f} {report.restore_s * 1e3:>8.3f} "
            f"{report.step_s * 1e3:>8.3f} {report.branch_cost_in_steps:>10.2f}"
        )
    print(f"\nall tasks bitwise exact: {all_exact}")
    return 0 if all_exact else 1


if __name__ == "__main__":
    sys.exit(main())
