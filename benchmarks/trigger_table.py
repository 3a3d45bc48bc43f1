"""Trigger points per scripted demo on every Meta-World v3 task: old preset, contact added, calibrated.

    .venv/bin/python benchmarks/trigger_table.py [--demos 10] [--tasks button-press-v3 ...]

Per task it runs `collect`'s noisy scripted expert (noise 0.1, seeds 0, 1, ...; only successful
episodes count, as `collect` keeps them), replays each demo for the contact cue (every replayed
observation checked against the recorded one) and runs `augment`'s trigger schedule along it
under three settings: the old `metaworld_state` preset (gripper cue only, threshold 0.5), the
gripper or contact cue at 0.5, and the default: that threshold calibrated on the task's demos.
Prints a markdown table: mean trigger points per demo and the share of demos with at least one.
"""

import argparse
from dataclasses import replace

import numpy as np

from lerobot_resample.algorithm.triggers import InteractionConfig
from lerobot_resample.branching import get_branching_backend
from lerobot_resample.branching.contact import contact_cue
from lerobot_resample.calibration.trigger_points import along_episodes, calibrate_on, replay_contacts
from lerobot_resample.envs import MetaworldStateEnvConfig, make_single_env
from lerobot_resample.envs.experts import make_scripted_expert
from lerobot_resample.envs.metaworld_state import metaworld_task_names
from lerobot_resample.pipeline.collect import run_expert_episode


def demo_columns(env, env_cfg, expert, demos: int, noise_std: float) -> tuple[dict, dict[int, int], int]:
    """The first `demos` successful noisy expert episodes as dataset-like columns, their seeds, attempts."""
    episodes, seeds, seed = [], {}, 0
    while len(episodes) < demos and seed < 3 * demos:
        frames, success = run_expert_episode(env, env_cfg, expert, seed, noise_std)
        if success:
            seeds[len(episodes)] = seed
            episodes.append(frames)
        seed += 1
    keys = [k for k in episodes[0][0] if k != "task"] if episodes else []
    columns = {k: np.stack([f[k] for frames in episodes for f in frames]) for k in keys}
    columns["episode_index"] = (
        np.concatenate([np.full(len(f), i) for i, f in enumerate(episodes)]) if episodes else []
    )
    return columns, seeds, seed


def row(task: str, demos: int, noise_std: float) -> str:
    env_cfg = MetaworldStateEnvConfig(task=task)
    env = make_single_env(env_cfg)
    columns, seeds, attempts = demo_columns(env, env_cfg, make_scripted_expert(env_cfg), demos, noise_std)
    if not seeds:
        return f"| {task} | 0 / {attempts} | – | – | – |"
    new = InteractionConfig().resolved("metaworld_state")
    cue = contact_cue(get_branching_backend("metaworld_state"), env, new.contact_bodies, "metaworld_state")
    contacts = replay_contacts(env, env_cfg, cue, columns, seeds, "action")
    cells = []
    for cfg in (replace(new, contact_cue=False), new):
        counts = [len(e.steps) for e in along_episodes(cfg, columns, contacts)]
        cells.append(f"{np.mean(counts):.2f} / {np.mean([c > 0 for c in counts]):.0%}")
    calibrated, _ = calibrate_on(new, lambda c: [e.eta for e in along_episodes(c, columns, contacts)], 0.9)
    counts = [len(e.steps) for e in along_episodes(calibrated, columns, contacts)]
    speed = " (speed alone)" if not (calibrated.gripper_cue or calibrated.contact_cue) else ""
    cells.append(
        f"{np.mean(counts):.2f} / {np.mean([c > 0 for c in counts]):.0%} at {calibrated.threshold:.3g}{speed}"
    )
    return f"| {task} | {len(seeds)} / {attempts} | " + " | ".join(cells) + " |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", type=int, default=10)
    parser.add_argument("--noise-std", type=float, default=0.1)
    parser.add_argument("--tasks", nargs="*", default=None)
    args = parser.parse_args()
    print(
        f"{args.demos} noisy scripted demos per task (noise {args.noise_std}); triggers per demo / demos with >= 1"
    )
    print()
    print(
        "| task | demos / attempts | old preset: gripper, 0.5 | gripper or contact, 0.5 | default: calibrated |"
    )
    print("|---|---|---|---|---|")
    for task in args.tasks or metaworld_task_names():
        print(row(task, args.demos, args.noise_std), flush=True)


if __name__ == "__main__":
    main()
