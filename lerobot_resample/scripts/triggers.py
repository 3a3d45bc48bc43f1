"""`lerobot-resample triggers`: where `augment`'s trigger cues fire along a dataset's episodes.

Replays each episode of a dataset recorded by `collect` in the env (from the reset seed that
`collect` records, with the recorded actions) so that the simulator's contact cue is there, and
runs `augment`'s trigger schedule along it. Prints, per episode, the trigger steps and the cues
engaged at each; the last line reads `triggers per episode: mean X, episodes without any: Y of N`.
The threshold is calibrated on the same episodes first, as `augment` calibrates it on its demos,
unless `--trigger.calibrate=false`.
"""

import numpy as np
from lerobot.configs import parser

from ..algorithm.triggers import InteractionConfig, log_trigger_mode
from ..calibration.trigger_points import (
    EpisodeTriggers,
    dataset_triggers,
    trigger_contact,
    wants_calibration,
)
from ..configs.triggers import TriggersConfig
from ..envs import make_single_env
from .common import refuse_or_exit, validate_or_exit


def episode_line(points: EpisodeTriggers) -> str:
    where = ", ".join(
        f"{step} [{'+'.join(cues) if cues else ('speed' if cues is None else 'none')}]"
        for step, cues in zip(points.steps, points.cues, strict=True)
    )
    return f"episode {points.episode} ({points.frames} frames): " + (where or "no trigger")


def summary_line(episodes: list[EpisodeTriggers]) -> str:
    counts = [len(e.steps) for e in episodes]
    without = sum(c == 0 for c in counts)
    return (
        f"triggers per episode: mean {np.mean(counts):.2f}, episodes without any: {without} of {len(counts)}"
    )


def _load(cfg: TriggersConfig, trigger: InteractionConfig):
    env = make_single_env(cfg.env)
    root = cfg.dataset.path
    contact = trigger_contact(trigger, env, cfg.env.type)
    calibrate = wants_calibration(trigger, root, cfg.env)
    return dataset_triggers(trigger, cfg.env, env, contact, cfg.dataset.repo_id, root, calibrate)


@parser.wrap()
def triggers_main(cfg: TriggersConfig) -> list[EpisodeTriggers]:
    trigger = validate_or_exit(cfg)
    trigger, episodes, note = refuse_or_exit(_load, cfg, trigger)
    log_trigger_mode(trigger, cfg.env.type)
    if note:
        print(note)
    for points in episodes:
        print(episode_line(points))
    print(summary_line(episodes))
    return episodes
