"""The `mix` command's work: the recovery episodes chosen at the ratio, merged with the demos in
staging with our provenance, carded, moved into place, and pushed if asked."""

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata

from ..configs.mix import MixConfig
from ..datasets import outputs
from ..datasets.hub import CARD, dataset_card, mix_card_text, portable, push
from ..datasets.mixing import (
    SUGGESTED_SPLITS,
    dropped_last_frames,
    mix_datasets,
    parts_root,
    select_recovery_episodes,
    stratified_split,
    trainable_frames,
    use_given_stats,
)
from ..datasets.outputs import AUGMENT_SIDECAR, COLLECT_SIDECAR, MIX_SIDECAR
from ..datasets.provenance import demo_origins, origin, recovery_origin
from ..policies.normalizer_stats import policy_stats_for
from ..utils.inputs import check_checkpoint
from ..utils.locks import OutputLock


@dataclass
class MixSummary:
    root: str
    demo_frames: int
    recovery_frames: int
    recovery_episodes: int
    available_episodes: int
    target_ratio: float
    achieved_ratio: float
    # What the ratio counted (`frames` or `trainable`) and the order episodes were taken in.
    count: str = "frames"
    order: str = "score"
    # With --policy.path: the frames that policy can start a training window at, and their share.
    demo_trainable_frames: int | None = None
    recovery_trainable_frames: int | None = None
    achieved_trainable_ratio: float | None = None
    # Whose stats the mix carries for the fine-tuned policy's features (`--stats`).
    stats: str = "dataset"

    def __str__(self) -> str:
        note = (
            ""
            if self.recovery_episodes < self.available_episodes or self.achieved_ratio >= self.target_ratio
            else " (all recovery episodes used; fewer frames than the ratio asks for)"
        )
        trainable = (
            ""
            if self.recovery_trainable_frames is None
            else f"; trainable {self.demo_trainable_frames} + {self.recovery_trainable_frames}, share "
            f"{self.achieved_trainable_ratio:.3f}"
        )
        reached = self.achieved_trainable_ratio if self.count == "trainable" else self.achieved_ratio
        return (
            f"mix: {self.demo_frames} demo + {self.recovery_frames} recovery frames "
            f"({self.recovery_episodes} of {self.available_episodes} episodes, {self.order} order): recovery "
            f"share {self.achieved_ratio:.3f}{trainable}; target {self.target_ratio:.3f} of {self.count} "
            f"(reached {reached:.3f}){note}; stats of the {self.stats} -> {self.root}"
        )


def mix(cfg: MixConfig) -> MixSummary:
    """Write demos + the best-scored recovery episodes at `cfg.ratio` as one dataset.

    Args:
        cfg: the settings; validated here before anything is read or written.

    Returns:
        The frame counts and the recovery share reached (also in `meta/resample_mix.json`).

    Raises:
        Refusal: bad settings (naming the flag), another run is writing the output, or the
            disk filled up (the partial mix is removed).
    """
    cfg.validate()
    with OutputLock(cfg.output.path, "--output.root"):
        cfg.check_output()  # another run may have written it since
        return _mix(cfg)


def _mix(cfg: MixConfig) -> MixSummary:
    demos_dataset = LeRobotDataset(cfg.demos.repo_id, root=cfg.demos.path)
    demos = demos_dataset.meta
    recovery = LeRobotDataset(cfg.recovery.repo_id, root=cfg.recovery.path)
    augment_record = outputs.read_sidecar(cfg.recovery.path, AUGMENT_SIDECAR) or {}
    provenance = augment_record.get("episodes")
    lengths = [int(n) for n in recovery.meta.episodes["length"]]
    scores = [p.get("score") for p in provenance] if provenance else [None] * len(lengths)
    demo_lengths = [int(n) for n in demos.episodes["length"]]
    policy_cfg = check_checkpoint(cfg.policy_path, "--policy.path") if cfg.policy_path else None
    drop = dropped_last_frames(policy_cfg) if policy_cfg is not None else None
    policy_stats = (
        policy_stats_for(cfg.policy_path, policy_cfg, "--policy.path") if cfg.stats_source == "policy" else {}
    )
    if cfg.count == "trainable":
        sizes, demo_size = trainable_frames(lengths, drop), sum(trainable_frames(demo_lengths, drop))
    else:
        sizes, demo_size = lengths, demos.total_frames
    eligible = _of_tasks(provenance or [{}] * len(lengths), cfg.recovery_tasks)
    task_ids = [(provenance[i] if provenance else {}).get("task_id") for i in eligible]
    picked = select_recovery_episodes(
        [sizes[i] for i in eligible], [scores[i] for i in eligible], demo_size, cfg.ratio, cfg.order, task_ids
    )
    chosen = [eligible[j] for j in picked]

    root = cfg.output.path
    stage = outputs.prepare_staging(root)
    origins = (
        _demo_origins(cfg.demos.path, demos),
        _recovery_origins(cfg.recovery.path, augment_record, len(lengths)),
    )
    with outputs.removed_if_disk_fills(root, "--output.root", stage, parts_root(stage)):
        mix_datasets(demos_dataset, recovery, chosen, cfg.output.repo_id, stage, origins)
        if cfg.stats_source == "policy":
            use_given_stats(stage, policy_stats)

    recovery_frames = sum(lengths[i] for i in chosen)
    trainable = {}
    if drop is not None:
        demo_trainable = sum(trainable_frames(demo_lengths, drop))
        recovery_trainable = sum(trainable_frames([lengths[i] for i in chosen], drop))
        trainable = {
            "demo_trainable_frames": demo_trainable,
            "recovery_trainable_frames": recovery_trainable,
            "achieved_trainable_ratio": recovery_trainable / (recovery_trainable + demo_trainable),
        }
    summary = MixSummary(
        root=str(root),
        demo_frames=demos.total_frames,
        recovery_frames=recovery_frames,
        recovery_episodes=len(chosen),
        available_episodes=len(eligible),
        target_ratio=cfg.ratio,
        achieved_ratio=recovery_frames / (recovery_frames + demos.total_frames),
        count=cfg.count,
        order=cfg.order,
        stats=cfg.stats_source,
        **trainable,
    )
    record = {
        "summary": asdict(summary),
        "demos": asdict(cfg.demos),
        "recovery": asdict(cfg.recovery),
        "recovery_tasks": cfg.recovery_tasks,
        # Whose stats meta/stats.json holds for the features the fine-tuned policy normalises.
        "stats": {"source": cfg.stats_source, "features": sorted(policy_stats), "policy": cfg.policy_path},
        "recovery_episodes": [
            {
                "source_episode": i,
                "mix_episode": demos.total_episodes + j,
                **(provenance[i] if provenance else {}),
            }
            for j, i in enumerate(chosen)
        ],
        "augment": augment_record.get("config"),
        # Episode lists for `lerobot-edit-dataset split` that keep recovery data in every split.
        "splits": {
            name: stratified_split(demos.total_episodes, len(chosen), fractions)
            for name, fractions in SUGGESTED_SPLITS.items()
        },
    }
    record = portable(record)
    outputs.write_sidecar(stage, MIX_SIDECAR, record)
    description = mix_card_text(record)
    card = dataset_card(
        LeRobotDatasetMetadata(cfg.output.repo_id, root=stage), cfg.output.repo_id, description
    )
    card.save(stage / CARD)
    outputs.commit_staged(stage, root)
    if cfg.output.push_to_hub:
        push(root, cfg.output.repo_id, cfg.output.private, description, cfg.dry_run)
    return summary


def _of_tasks(provenance: list[dict], tasks: list[int] | None) -> list[int]:
    """The recovery episodes `mix` may take: those of `--recovery_tasks` (all when None)."""
    return [i for i, e in enumerate(provenance) if tasks is None or e.get("task_id") in tasks]


def _collect_seeds(root: Path, n_episodes: int) -> list[int | None]:
    """The `collect` seed of each episode where `collect` wrote the dataset, else None each."""
    record = outputs.read_sidecar(root, COLLECT_SIDECAR)
    seeds = [e["seed"] for e in record["episodes"]] if record else []
    return seeds if len(seeds) == n_episodes else [None] * n_episodes


def _demo_origins(root: Path, demos: LeRobotDatasetMetadata) -> np.ndarray:
    """Per-frame origins of the demos: their `collect` seeds where `collect` wrote them."""
    lengths = [int(n) for n in demos.episodes["length"]]
    return demo_origins(lengths, _collect_seeds(root, len(lengths)))


def _recovery_origins(root: Path, augment_record: dict, n_episodes: int) -> np.ndarray:
    """One origin per added episode, (n_episodes, 4): from `augment`'s sidecar, or, for more
    demonstrations `collect` wrote (the experiment's `more_demos` control), demo origins."""
    if not augment_record and outputs.read_sidecar(root, COLLECT_SIDECAR):
        seeds = _collect_seeds(root, n_episodes)
        return np.stack([origin("demo", seed, None, i) for i, seed in enumerate(seeds)])
    strategy = (augment_record.get("config") or {}).get("strategy", "resample")
    episodes = augment_record.get("episodes") or [{}] * n_episodes
    return np.stack([recovery_origin(strategy, e, i) for i, e in enumerate(episodes)])
