"""`train-critic`'s settings, and the dataset features the critic reads."""

import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import draccus
from lerobot.configs import FeatureType
from lerobot.configs.train import TRAIN_CONFIG_NAME
from lerobot.datasets import LeRobotDatasetMetadata
from lerobot.utils.constants import ACTION, HF_LEROBOT_HOME
from lerobot.utils.feature_utils import dataset_to_policy_features

from ..datasets import outputs
from ..datasets.outputs import DatasetRef
from ..errors import Refusal
from ..policies.coverage_critic import CoverageCriticConfig
from ..policies.coverage_critic.modeling_coverage_critic import mlp_parameter_count
from ..policies.coverage_critic.sample_cache import SampleSpec, cache_bytes
from ..policies.loading import check_base_policy
from ..policies.support import check_rollout_support
from ..utils.inputs import check_checkpoint, check_dataset_files, check_device
from ..utils.names import check_folder
from ..utils.paths import LAST_CHECKPOINT, PathFlags


@dataclass
class TrainCriticConfig(PathFlags):
    # The demonstrations the critic learns the support of.
    dataset: DatasetRef = field(default_factory=DatasetRef)
    # The critic's settings (`--critic.<field>`: gamma, alpha, bootstrap, ...).
    critic: CoverageCriticConfig = field(default_factory=CoverageCriticConfig)
    # Where the checkpoint (checkpoints/last/pretrained_model) and the report go.
    output_dir: str = "outputs/critic"
    # Optimiser steps.
    steps: int = 3000
    # Demo transitions per optimiser step.
    batch_size: int = 256
    # Seed of the hold-out split, the initial weights and the batches.
    seed: int = 1000
    # Log the losses every this many steps.
    log_freq: int = 200
    # Save a checkpoint every this many steps (None: only the last), so that a run cut off can
    # continue from its last with --resume=true.
    save_freq: int | None = None
    # Continue the run in --output_dir from its last checkpoint (LeRobot's own resume: weights,
    # optimiser, scheduler, random state and the data order), with the same settings.
    resume: bool = False
    # Demo episodes held out of training, for the report's AUROC (the last ones of --task's).
    holdout_episodes: int = 5
    # Train on the demos of this task only (one of the dataset's task strings): one critic per task
    # of a suite, for `augment --env.task_ids` with several tasks. None: every episode.
    task: str | None = None
    # Gaussian noise added to demo actions for the report's "noisy" set.
    report_noise_std: float = 0.3
    # Where the base-policy samples are cached, keyed by policy, dataset and settings.
    cache_dir: str = str(HF_LEROBOT_HOME / "resample_cache")
    # Frames per base-policy call while the sample cache is built.
    sample_batch_size: int = 256
    # Noise (in action stds) that makes a deterministic base policy's samples differ.
    deterministic_noise_std: float = 0.1
    # Torch device for the critic and the base policy (cpu, cuda, mps).
    device: str = "cpu"
    # Filled from --policy.path (the base policy).
    base_policy_path: str | None = None

    PATH_FLAGS: ClassVar[dict[str, str]] = {"policy": "base_policy_path"}

    @property
    def root(self) -> Path:
        return self.dataset.path

    def validate(self) -> LeRobotDatasetMetadata:
        self._validate_numbers()
        self.dataset.check("dataset", " (the demonstrations the critic learns)")
        check_folder(self.output_dir, "--output_dir")
        check_folder(self.cache_dir, "--cache_dir")
        if Path(self.cache_dir).exists() and not Path(self.cache_dir).is_dir():
            raise Refusal(f"--cache_dir={self.cache_dir} is a file: name a folder for the sample cache.")
        if not self.base_policy_path:
            raise Refusal(
                "--policy.path=<base policy checkpoint> is required: the critic is trained against its samples."
            )
        inputs = {"--dataset.root": self.root, "--policy.path": self.base_policy_path}
        outputs.check_apart("--output_dir", Path(self.output_dir), inputs)
        cache = Path(self.cache_dir).resolve()
        for flag, path in inputs.items():
            if cache == Path(path).resolve() or Path(path).resolve() in cache.parents:
                raise Refusal(
                    f"--cache_dir={self.cache_dir} lies inside the input {flag}={path}: the sample cache "
                    "would be written into it. Choose a cache folder apart from the inputs."
                )
        if not outputs.is_dataset(self.root):
            raise Refusal(f"--dataset.root={self.root} holds no LeRobotDataset (no meta/info.json).")
        check_dataset_files(self.root, "--dataset.root")
        check_rollout_support(self.base_policy_path, "--policy.path")
        check_checkpoint(self.base_policy_path, "--policy.path")
        self.check_output_dir()
        meta = LeRobotDatasetMetadata(self.dataset.repo_id, root=self.root)
        if self.task is not None and self.task not in meta.tasks.index:
            raise Refusal(f"--task={self.task!r} is none of the dataset's tasks: {list(meta.tasks.index)}.")
        n_episodes = len(self.episodes(meta))
        if not 0 <= self.holdout_episodes < n_episodes:
            of = f"--task={self.task!r}" if self.task is not None else "this dataset"
            raise Refusal(
                f"--holdout_episodes must be in [0, {n_episodes}) for {of}, got {self.holdout_episodes}."
            )
        self._check_free_space(meta)
        check_base_policy(Path(self.base_policy_path), meta, self.device)
        return meta

    @property
    def resume_config(self) -> Path:
        """The `train_config.json` of the last checkpoint in --output_dir, which a resume continues."""
        return Path(self.output_dir) / LAST_CHECKPOINT / TRAIN_CONFIG_NAME

    def check_output_dir(self) -> None:
        """--output_dir is new, or with --resume=true holds a checkpoint of this command's run."""
        if self.resume:
            self.check_resumable()
        elif Path(self.output_dir).exists():
            raise Refusal(
                f"--output_dir={self.output_dir} exists: choose another folder, remove it, or continue "
                "its run with --resume=true."
            )

    def check_resumable(self) -> None:
        """--resume=true: --output_dir holds a checkpoint of a run with this command's settings."""
        if not self.resume_config.is_file():
            raise Refusal(
                f"--resume=true: --output_dir={self.output_dir} holds no checkpoint to continue "
                f"({LAST_CHECKPOINT / TRAIN_CONFIG_NAME}); train afresh without --resume."
            )
        saved = json.loads(self.resume_config.read_text())
        differ = [
            flag
            for flag, ours, theirs in (
                ("--dataset.repo_id", self.dataset.repo_id, saved["dataset"]["repo_id"]),
                ("--dataset.root", str(self.root), saved["dataset"]["root"]),
                ("--seed", self.seed, saved["seed"]),
                ("--batch_size", self.batch_size, saved["batch_size"]),
                *(
                    (f"--critic.{name}", value, saved["policy"].get(name))
                    for name, value in critic_settings(self.critic).items()
                ),
            )
            if ours != theirs
        ]
        if differ:
            raise Refusal(
                f"--resume=true: the run in --output_dir={self.output_dir} was trained with other "
                f"{', '.join(differ)}; resume with its settings or train afresh into another folder."
            )

    def episodes(self, meta: LeRobotDatasetMetadata) -> list[int]:
        """The demo episodes the critic learns from and is reported on: those of --task, or all."""
        if self.task is None:
            return list(range(meta.total_episodes))
        tasks = meta.episodes["tasks"]
        return [i for i in range(meta.total_episodes) if self.task in list(tasks[i])]

    def sample_spec(self) -> SampleSpec:
        return SampleSpec(
            n_samples=self.critic.n_policy_samples,
            chunk_length=self.critic.chunk_length,
            seed=self.seed,
            deterministic_noise_std=self.deterministic_noise_std,
        )

    def _check_free_space(self, meta: LeRobotDatasetMetadata) -> None:
        """The checkpoint fits in --output_dir and the base-policy samples in --cache_dir."""
        state_dim = sum(f.shape[0] for f in state_features(meta).values())
        in_dim = state_dim + self.critic.chunk_length * meta.features[ACTION]["shape"][0]
        params = mlp_parameter_count(in_dim, tuple(self.critic.hidden_dims))
        outputs.check_free_space(
            Path(self.output_dir),
            16 * params + 2**20,
            "--output_dir",
            f"a critic of {params} parameters: its weights, target network and Adam's two moments",
        )
        outputs.check_free_space(
            Path(self.cache_dir),
            cache_bytes(meta, self.sample_spec()),
            "--cache_dir",
            f"{meta.total_frames} frames of {self.critic.n_policy_samples} base-policy samples",
        )

    def _validate_numbers(self) -> None:
        """Counts, seeds and noise levels in range, before anything is read or trained."""
        for flag in ("steps", "batch_size", "log_freq", "sample_batch_size"):
            if getattr(self, flag) < 1:
                raise Refusal(f"--{flag} must be >= 1, got {getattr(self, flag)}.")
        if self.save_freq is not None and self.save_freq < 1:
            raise Refusal(
                f"--save_freq must be >= 1 (or left out: save only the last), got {self.save_freq}."
            )
        if self.seed < 0:
            raise Refusal(f"--seed must be >= 0, got {self.seed}.")
        if self.holdout_episodes < 0:
            raise Refusal(f"--holdout_episodes must be >= 0, got {self.holdout_episodes}.")
        check_device(self.device, "--device")
        if not (math.isfinite(self.report_noise_std) and self.report_noise_std > 0):
            raise Refusal(
                f"--report_noise_std must be a finite std > 0 (the report's noisy actions), got {self.report_noise_std}."
            )
        if not (math.isfinite(self.deterministic_noise_std) and self.deterministic_noise_std >= 0):
            raise Refusal(
                f"--deterministic_noise_std must be finite and >= 0, got {self.deterministic_noise_std}."
            )


def critic_settings(critic: CoverageCriticConfig) -> dict:
    """The critic's hyperparameters as its saved config writes them (what a resume must keep); the
    fields `train-critic` fills itself (the cache, the base policy, the features, the device) apart."""
    filled = {"sample_cache", "base_policy", "input_features", "output_features", "device", "pretrained_path"}
    encoded = json.loads(json.dumps(draccus.encode(critic)))
    return {name: value for name, value in encoded.items() if name not in filled and name != "type"}


def state_features(meta: LeRobotDatasetMetadata) -> dict:
    """The dataset's observation features the critic reads: state and environment state. It does
    not score images, so a pixel dataset (whose base policy sees images) trains it on the rest."""
    features = dataset_to_policy_features(meta.features)
    return {k: f for k, f in features.items() if f.type in (FeatureType.STATE, FeatureType.ENV)}


def state_input_features(meta: LeRobotDatasetMetadata) -> dict:
    """`state_features`, saying which image features are left out."""
    images = sorted(
        k for k, f in dataset_to_policy_features(meta.features).items() if f.type is FeatureType.VISUAL
    )
    if images:
        logging.info("coverage_critic scores state observations: leaving out %s", images)
    return state_features(meta)
