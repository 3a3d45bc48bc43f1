"""ALOHA branching: `mj_getState`/`mj_setState` + `mj_forward` (the library's backend) against
`copy.deepcopy` of the dm_control environment, exactness and cost side by side in one run.

    MUJOCO_GL=egl .venv/bin/python benchmarks/branching_aloha.py [--n_branch_points 20]

Both go through `check-env`'s procedure (branch, record, contaminate in-episode and across a
reset, restore, replay bitwise); prints each one's verdict and median snapshot + restore time as
a ratio to one env step. gym_aloha renders three 480x640 cameras every step, so a step costs a
few hundred ms on CPU and a run of 20 branch points takes minutes.
"""

import argparse
import copy
import os
import sys
import warnings
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")  # before dm_control is imported: it picks its GL backend once

from lerobot.envs.configs import AlohaEnv, EnvConfig  # noqa: E402

from lerobot_resample.branching import register_branching_backend  # noqa: E402
from lerobot_resample.branching.aloha import _box_pose  # noqa: E402
from lerobot_resample.branching.exactness import check_env  # noqa: E402
from lerobot_resample.branching.plain import wrapper_chain  # noqa: E402
from lerobot_resample.configs.check_env import CheckEnvConfig  # noqa: E402


@EnvConfig.register_subclass("bench_aloha_deepcopy")
@dataclass
class DeepcopyAlohaConfig(AlohaEnv):
    @property
    def package_name(self) -> str:
        return "gym_aloha"


@register_branching_backend("bench_aloha_deepcopy")
class DeepcopyBackend:
    """The whole gym env below the wrappers, deep-copied, swapped in on restore."""

    def snapshot(self, env):
        wrappers, inner = wrapper_chain(env)
        return (copy.deepcopy(inner), [dict(vars(w)) for w in wrappers], copy.deepcopy(_box_pose()[0]))

    def restore(self, env, state):
        inner, wrapper_vars, box = state
        wrappers, _ = wrapper_chain(env)
        for wrapper, saved in zip(wrappers, wrapper_vars, strict=True):
            vars(wrapper).update({k: v for k, v in saved.items() if k != "env"})
        wrappers[-1].env = copy.deepcopy(inner)
        _box_pose()[0] = copy.deepcopy(box)


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--n_branch_points", type=int, default=20)
    parser.add_argument("--replay_steps", type=int, default=5)
    parser.add_argument("--max_branch_step", type=int, default=20)
    parser.add_argument("--task", default="AlohaTransferCube-v0")
    args = parser.parse_args()
    warnings.filterwarnings("ignore")

    header = (
        f"{'backend':<24} {'points':>6} {'restores':>8} {'replayed':>8} {'exact':>6} "
        f"{'snap ms':>8} {'rest ms':>8} {'step ms':>8} {'(s+r)/step':>10}"
    )
    print(header)
    print("-" * len(header))
    all_exact = True
    for name, env in (
        ("mj_getState + mj_forward", AlohaEnv(task=args.task)),
        ("copy.deepcopy", DeepcopyAlohaConfig(task=args.task)),
    ):
        report = check_env(
            CheckEnvConfig(
                env=env,
                n_branch_points=args.n_branch_points,
                replay_steps=args.replay_steps,
                max_branch_step=args.max_branch_step,
            )
        )
        all_exact &= report.exact
        print(
            f"{name:<24} {report.branch_points:>6} {report.restores:>8} {report.replayed_steps:>8} "
            f"{str(report.exact):>6} {report.snapshot_s * 1e3:>8.3f} {report.restore_s * 1e3:>8.3f} "
            f"{report.step_s * 1e3:>8.1f} {report.branch_cost_in_steps:>10.4f}",
            flush=True,
        )
        for mismatch in report.mismatches[:3]:
            print(f"    {mismatch}")
    return 0 if all_exact else 1


if __name__ == "__main__":
    sys.exit(main())
