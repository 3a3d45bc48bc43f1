"""The `train-critic` command's work: the base-policy sample cache, then LeRobot's own training loop
on the coverage critic, then the held-out report."""

import json
import shutil
import sys
from pathlib import Path

from lerobot.configs.default import DatasetConfig, WandBConfig
from lerobot.configs.train import TrainPipelineConfig
from lerobot.datasets import LeRobotDatasetMetadata

from ..configs.train_critic import TrainCriticConfig, state_input_features
from ..datasets import outputs
from ..errors import NothingKept
from ..policies.coverage_critic import CoverageCriticPolicy
from ..policies.coverage_critic.report import critic_report, plot_coverage_separation
from ..policies.coverage_critic.sample_cache import (
    build_or_load_cache,
    load_policy_samples,
    policy_fingerprint,
)
from ..utils.locks import OutputLock
from ..utils.paths import LAST_CHECKPOINT


def train_pipeline_config(
    cfg: TrainCriticConfig, cache: Path, episodes: list[int], meta: LeRobotDatasetMetadata | None = None
) -> TrainPipelineConfig:
    """lerobot-train's config for the critic on the demo `episodes`."""
    cfg.critic.sample_cache = str(cache)
    cfg.critic.base_policy = policy_fingerprint(Path(cfg.base_policy_path))
    cfg.critic.device = cfg.device
    if not cfg.critic.input_features and meta is not None:
        cfg.critic.input_features = state_input_features(meta)
    return TrainPipelineConfig(
        dataset=DatasetConfig(repo_id=cfg.dataset.repo_id, root=str(cfg.root), episodes=episodes),
        policy=cfg.critic,
        output_dir=Path(cfg.output_dir),
        steps=cfg.steps,
        batch_size=cfg.batch_size,
        seed=cfg.seed,
        num_workers=0,
        log_freq=cfg.log_freq,
        save_freq=cfg.save_freq or cfg.steps,
        env_eval_freq=0,
        wandb=WandBConfig(enable=False),
        resume=cfg.resume,
        # A resume keeps the optimiser and scheduler LeRobot restores from the checkpoint's state;
        # their configs are the policy's presets, as a fresh run's validate() sets them.
        optimizer=cfg.critic.get_optimizer_preset() if cfg.resume else None,
        scheduler=cfg.critic.get_scheduler_preset() if cfg.resume else None,
    )


def train_pipeline(
    cfg: TrainCriticConfig, cache: Path, episodes: list[int], meta: LeRobotDatasetMetadata | None = None
) -> None:
    """Train the critic with LeRobot's own `train()`; with --resume=true, LeRobot's own resume from the
    last checkpoint in --output_dir."""
    from lerobot.scripts.lerobot_train import train

    train_cfg = train_pipeline_config(cfg, cache, episodes, meta)
    # lerobot-train re-reads `--policy.path` from sys.argv inside `validate()`; here that flag
    # names the *base* policy, so LeRobot must not see this command's arguments. A resume finds its
    # checkpoint through `--config_path`, as `lerobot-train --config_path=... --resume=true` does.
    resume_argv = [f"--config_path={cfg.resume_config}"] if cfg.resume else []
    argv, sys.argv = sys.argv, [*sys.argv[:1], *resume_argv]
    try:
        train(train_cfg)
    finally:
        sys.argv = argv


def train_critic(cfg: TrainCriticConfig, meta: LeRobotDatasetMetadata | None = None):
    """Build (or reuse) the sample cache, train with lerobot-train's `train`, then report.

    Args:
        cfg: the settings.
        meta: the dataset's metadata, as `cfg.validate()` returned it (validated here when None).

    Returns:
        (the critic checkpoint's path, the held-out `CriticReport`); the report is also written
        as `critic_report.json` and `coverage_separation.png` in `--output_dir`.

    Raises:
        Refusal: bad settings (naming the flag), or another run is writing `--output_dir`.
    """
    meta = meta or cfg.validate()
    with OutputLock(cfg.output_dir, "--output_dir"):
        cfg.check_output_dir()  # again under the lock: another run may have made or moved it since
        with outputs.removed_if_disk_fills(Path(cfg.output_dir), "--output_dir", Path(cfg.output_dir)):
            return _train_critic(cfg, meta)


def _forget_the_cache_path(output_dir: Path) -> None:
    """Each saved critic's `config.json` without the sample cache's path: a critic scores without it
    (only training reads the cache), and a pushed critic would name a folder of this machine. The
    run's `train_config.json` keeps it, for `lerobot-train --resume` on this machine."""
    for config in sorted(output_dir.glob("checkpoints/*/pretrained_model/config.json")):
        fields = json.loads(config.read_text())
        fields["sample_cache"] = None
        config.write_text(json.dumps(fields, indent=4))


def _train_critic(cfg: TrainCriticConfig, meta: LeRobotDatasetMetadata):
    policy_path = Path(cfg.base_policy_path)
    cache = build_or_load_cache(
        cfg.dataset.repo_id,
        cfg.root,
        policy_path,
        cfg.sample_spec(),
        Path(cfg.cache_dir),
        cfg.sample_batch_size,
        cfg.device,
    )
    episodes = cfg.episodes(meta)
    n_train = len(episodes) - cfg.holdout_episodes
    train_pipeline(cfg, cache, episodes[:n_train], meta)
    _forget_the_cache_path(Path(cfg.output_dir))

    checkpoint = Path(cfg.output_dir) / LAST_CHECKPOINT
    critic = CoverageCriticPolicy.from_pretrained(checkpoint)
    holdout = episodes[n_train:] or episodes
    report, scores = critic_report(
        critic,
        cfg.dataset.repo_id,
        cfg.root,
        holdout,
        load_policy_samples(cache),
        cfg.report_noise_std,
        cfg.seed,
    )
    if not report.finite:
        shutil.rmtree(cfg.output_dir)
        raise NothingKept(
            f"train-critic: the trained critic scores the held-out demos as NaN (c_demo {report.c_demo}), so "
            f"--output_dir={cfg.output_dir} was removed; lower --critic.optimizer_lr or check the dataset."
        )
    (Path(cfg.output_dir) / "critic_report.json").write_text(json.dumps(report.to_dict(), indent=2))
    plot_coverage_separation(scores, Path(cfg.output_dir) / "coverage_separation.png", cfg.report_noise_std)
    return checkpoint, report
