"""`collect`'s settings: the env whose scripted expert demonstrates, and the demos dataset."""

import math
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.envs.configs import EnvConfig

from ..datasets import outputs
from ..datasets.frames import dataset_features_for_env
from ..datasets.outputs import COLLECT_SIDECAR, DatasetRef
from ..envs import MetaworldStateEnvConfig, env_record
from ..envs.experts import make_scripted_expert
from ..errors import Refusal


@dataclass
class CollectDatasetConfig(DatasetRef):
    # The dataset's repo id (<user>/<name>).
    repo_id: str = "local/metaworld_demos"
    # Defaults to $HF_LEROBOT_HOME/<repo_id>.
    root: str | None = None
    # Successful episodes to keep (failed attempts are dropped).
    num_episodes: int = 50
    # Store camera frames as video (LeRobot's default for recorded datasets) rather than as images.
    video: bool = False


@dataclass
class CollectConfig:
    # The simulator whose scripted expert demonstrates: --env.type, then its own flags.
    env: EnvConfig = field(default_factory=MetaworldStateEnvConfig)
    # Where the demonstrations go.
    dataset: CollectDatasetConfig = field(default_factory=CollectDatasetConfig)
    # Std of the Gaussian noise added to each expert action (before clipping to the action space).
    noise_std: float = 0.1
    # Episode i resets with the next unused seed from this one.
    seed: int = 0
    # Give up after this many attempts; default 5 x num_episodes.
    max_attempts: int | None = None
    # Add episodes to a dataset an earlier `collect` wrote at --dataset.root.
    resume: bool = False
    # Replace a dataset that --dataset.root already holds.
    overwrite: bool = False

    @property
    def root(self) -> Path:
        return self.dataset.path

    def validate(self) -> None:
        self.dataset.check("dataset")
        if self.dataset.num_episodes <= 0:
            raise Refusal(f"--dataset.num_episodes must be positive, got {self.dataset.num_episodes}.")
        if not (math.isfinite(self.noise_std) and self.noise_std >= 0):
            raise Refusal(f"--noise_std must be finite and >= 0, got {self.noise_std}.")
        if self.seed < 0:
            raise Refusal(f"--seed must be >= 0 (episode attempt i resets with seed + i), got {self.seed}.")
        if self.max_attempts is not None and self.max_attempts < self.dataset.num_episodes:
            raise Refusal(
                f"--max_attempts={self.max_attempts} is below --dataset.num_episodes="
                f"{self.dataset.num_episodes}."
            )
        make_scripted_expert(self.env)
        self.check_output()

    def check_output(self) -> None:
        """The checks of what the output folder holds (again under the output's lock)."""
        outputs.check_output_root(self.root, resume=self.resume, overwrite=self.overwrite)
        frames = self.dataset.num_episodes * getattr(self.env, "episode_length", 1000)
        outputs.check_free_space(
            self.root,
            2 * frames * outputs.frame_bytes(dataset_features_for_env(self.env)),
            "--dataset.root",
            f"{frames} frames at most, twice for the staging copy",
        )
        if self.resume and outputs.is_dataset(self.root):
            outputs.check_links_inside(self.root, "--dataset.root")  # resuming copies it
            previous = outputs.read_sidecar(self.root, COLLECT_SIDECAR)
            if previous is None:
                raise Refusal(
                    f"--resume: {self.root} was not written by `collect` (no meta/{COLLECT_SIDECAR})."
                )
            for name, now in (("env", env_record(self.env)), ("noise_std", self.noise_std)):
                if previous[name] != now:
                    raise Refusal(
                        f"--resume: the dataset was collected with {name}={previous[name]}, this run "
                        f"asks for {now}. Use the same flags, or --overwrite=true."
                    )
