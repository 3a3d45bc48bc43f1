"""`triggers`' settings: the demos to calibrate on and the trigger to calibrate."""

from dataclasses import dataclass, field

from lerobot.datasets import LeRobotDatasetMetadata
from lerobot.envs.configs import EnvConfig

from ..algorithm.triggers import InteractionConfig
from ..branching import get_branching_backend
from ..calibration.trigger_points import (
    check_replayable,
)
from ..datasets import outputs
from ..datasets.outputs import DatasetRef
from ..envs import MetaworldStateEnvConfig, require_simulator
from ..envs.compatibility import check_dataset_matches_env
from ..errors import Refusal
from ..utils.inputs import check_dataset_files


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
        check_dataset_files(root, "--dataset.root")  # LeRobot would look for what is missing on the Hub
        meta = LeRobotDatasetMetadata(self.dataset.repo_id, root=root)
        check_dataset_matches_env(meta, self.env)
        self.trigger.validate()
        trigger = self.trigger.resolved(self.env.type)
        trigger.check_fits(meta.features)
        check_replayable(trigger, root, self.env)
        if trigger.contact_cue:
            get_branching_backend(self.env.type)
        return trigger
