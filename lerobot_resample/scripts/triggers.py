"""`lerobot-resample triggers`: where `augment`'s trigger cues fire along a dataset's episodes.

Replays each episode of a dataset recorded by `collect` in the env (from the reset seed that
`collect` records, with the recorded actions) so that the simulator's contact cue is there, and
runs `augment`'s trigger schedule along it. Prints, per episode, the trigger steps and the cues
engaged at each; the last line reads `triggers per episode: mean X, episodes without any: Y of N`.
The threshold is calibrated on the same episodes first, as `augment` calibrates it on its demos,
unless `--trigger.calibrate=false`.
"""

from dataclasses import dataclass, field

import numpy as np
from lerobot.configs import parser
from lerobot.datasets import LeRobotDatasetMetadata
from lerobot.envs.configs import EnvConfig

from ..algorithm.trigger_points import (
    EpisodeTriggers,
    check_replayable,
    dataset_triggers,
    trigger_contact,
    wants_calibration,
)
from ..algorithm.triggers import InteractionConfig, log_trigger_mode
from ..branching import get_branching_backend
from ..datasets import outputs
from ..datasets.outputs import DatasetRef
from ..envs import MetaworldStateEnvConfig, make_single_env, require_simulator
from ..envs.compatibility import check_dataset_matches_env
from ..errors import Refusal
from .common import refuse_or_exit, validate_or_exit


@dataclass
class TriggersConfig:
    # The episodes to replay (recorded by `collect`, or any with the env's features).
    dataset: DatasetRef = field(default_factory=DatasetRef)
    # The simulator to replay them in: --env.type, then its own flags.
    env: EnvConfig = field(default_factory=MetaworldStateEnvConfig)
    # The trigger's cues and threshold (`--trigger.<field>`), as `augment` takes them.
    trigger: InteractionConfig = field(default_factory=InteractionConfig)

    def validate(self) -> InteractionConfig:
        """Checks from metadata only; returns the trigger settings resolved for the env type."""
        require_simulator(self.env)
        self.dataset.check("dataset", " (the episodes to replay)")
        root = self.dataset.path
        if not outputs.is_dataset(root):
            raise Refusal(f"--dataset.root={root} holds no LeRobotDataset (no meta/info.json).")
        meta = LeRobotDatasetMetadata(self.dataset.repo_id, root=root)
        check_dataset_matches_env(meta, self.env)
        self.trigger.validate()
        trigger = self.trigger.resolved(self.env.type)
        trigger.check_fits(meta.features)
        check_replayable(trigger, root, self.env)
        if trigger.contact_cue:
            get_branching_backend(self.env.type)
        return trigger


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
