"""Where the `libero` trigger preset fires along scripted reach-and-grasp episodes, per LIBERO task.

    MUJOCO_GL=egl .venv/bin/python benchmarks/libero_triggers.py [--suite libero_spatial] \
        [--tasks 0 1 ...] [--seeds 2] [--steps 80] [--size 64]

Per task and seed it runs `envs.experts.libero_reach_and_grasp` (above the task's first object of
interest, down to its rim, close, lift) live from `reset(seed)` (init state seed mod 50), reads the
contact cue from the live simulation and runs `augment`'s trigger schedule with the preset
(`InteractionConfig().resolved("libero")`, threshold 0.5, not calibrated: LIBERO's demos record no
reset seeds to replay). Prints a markdown table: episodes with a trigger, the first trigger's step
and the cues engaged there, and whether the object was lifted (its height rose by 5 cm or more).
"""

import argparse

from lerobot.envs.configs import LiberoEnv

from lerobot_resample.algorithm.triggers import InteractionConfig
from lerobot_resample.calibration.trigger_points import scripted_episode_triggers
from lerobot_resample.envs import make_single_env
from lerobot_resample.envs.experts import libero_reach_and_grasp

LIFTED = 0.05  # metres


def object_height(env) -> float:
    libero = env.unwrapped._env
    return float(libero.env.sim.data.get_body_xpos(f"{libero.obj_of_interest[0]}_main")[2])


class HeightAtStart:
    """The expert, recording the object's height at its first call of an episode."""

    def __init__(self, env, expert):
        self.env, self.expert, self.start = env, expert, None

    def __call__(self, obs):
        if self.start is None:
            self.start = object_height(self.env)
        return self.expert(obs)


def task_row(suite: str, task_id: int, seeds: int, steps: int, size: int) -> str:
    env_cfg = LiberoEnv(
        task=suite, task_ids=[task_id], observation_height=size, observation_width=size, episode_length=steps
    )
    env = make_single_env(env_cfg)
    trigger = InteractionConfig().resolved("libero")
    first, cues, lifted = [], set(), 0
    for seed in range(seeds):
        expert = HeightAtStart(env, libero_reach_and_grasp(env))
        result = scripted_episode_triggers(env, env_cfg, expert, trigger, seed, steps)
        if result.steps:
            first.append(result.steps[0])
            cues.add("+".join(result.cues[0] or []) or "none")
        lifted += object_height(env) - expert.start >= LIFTED
    instruction = env.unwrapped.task_description
    env.close()
    return (
        f"| {task_id} | {instruction} | {len(first)}/{seeds} | {', '.join(map(str, first)) or '-'} | "
        f"{', '.join(sorted(cues)) or '-'} | {lifted}/{seeds} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--suite", default="libero_spatial")
    parser.add_argument("--tasks", type=int, nargs="*", default=list(range(10)))
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--steps", type=int, default=80)
    parser.add_argument("--size", type=int, default=64)
    args = parser.parse_args()
    print(
        "| task | instruction | episodes with a trigger | first trigger step | cues there | object lifted |"
    )
    print("|---|---|---|---|---|---|")
    for task_id in args.tasks:
        print(task_row(args.suite, task_id, args.seeds, args.steps, args.size), flush=True)


if __name__ == "__main__":
    main()
