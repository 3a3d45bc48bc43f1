"""`lerobot-resample mix`: demos + recovery episodes at a frame ratio, as ONE LeRobotDataset.

    lerobot-resample mix --demos.repo_id=local/pick_place --demos.root=DEMOS \
        --recovery.repo_id=local/recovery --recovery.root=REC \
        --output.repo_id=local/pick_place_mix --output.root=MIX --ratio=0.2

`ratio` is the fraction of the mix's frames that come from recovery episodes; they are taken
best-scored first (the score from augment's provenance) or, with `--order=rollout`, in the order
their source rollouts ran, by `datasets.mixing`, in staging, and the mix is moved into place when
final. `--count=trainable --policy.path=<the policy to fine-tune>` counts the ratio in frames
that policy's `lerobot-train` can start a training window at. Its card is the one LeRobot's `push_to_hub` uploads (LeRobot's
card function, our provenance as its description, no local paths). With
`--output.repo_id=user/name --output.push_to_hub=true` it is uploaded by LeRobot's `push_to_hub`;
`--dry_run=true` writes the card and lists every file and tag a push creates.
"""

import logging
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
from huggingface_hub import DatasetCard
from lerobot.configs import parser
from lerobot.datasets import CODEBASE_VERSION, LeRobotDataset, LeRobotDatasetMetadata
from lerobot.datasets.utils import create_lerobot_dataset_card

from ..datasets import outputs
from ..datasets.mixing import (
    FRAME_COUNTS,
    MIX_ORDERS,
    check_compatible,
    dropped_last_frames,
    mix_datasets,
    parts_root,
    select_recovery_episodes,
    trainable_frames,
)
from ..datasets.outputs import AUGMENT_SIDECAR, COLLECT_SIDECAR, MIX_SIDECAR, DatasetRef
from ..datasets.provenance import PROVENANCE, demo_origins, recovery_origin
from ..errors import Refusal
from ..utils.inputs import check_checkpoint, check_dataset_files
from ..utils.locks import OutputLock
from ..utils.paths import PathFlags
from .common import refuse_or_exit, validate_or_exit

CARD = "README.md"
# Mirrors LeRobotDataset.push_to_hub, which skips the image cache folder.
UPLOAD_IGNORED = ("images/",)
CARD_TAGS = ["RESample", "recovery"]
# The namespace of repo ids that never leave the disk (LeRobot's own examples use it too).
LOCAL_NAMESPACE = "local/"
CARD_LICENSE = "apache-2.0"  # LeRobotDataset.push_to_hub's default
CRITIC_FREE = " (critic-free: the K candidates checked in a seeded random order)"


@dataclass
class MixOutput(DatasetRef):
    """`--output.*`: where the mix goes and, as LeRobot's record config spells it, its upload."""

    # Upload the mix with LeRobot's push_to_hub, as the Hub dataset --output.repo_id (<user>/<name>).
    push_to_hub: bool = False
    # The Hub repo's visibility; unset: the Hub's default (an organisation's own setting).
    private: bool | None = None


@dataclass
class MixConfig(PathFlags):
    # The demonstrations, taken whole.
    demos: DatasetRef = field(default_factory=DatasetRef)
    # The recovery episodes `augment` wrote; the best-scored are taken first.
    recovery: DatasetRef = field(default_factory=DatasetRef)
    # The mix: --output.repo_id / --output.root, and its upload (--output.push_to_hub, --output.private).
    output: MixOutput = field(default_factory=lambda: MixOutput("local/mix"))
    # Fraction of the mix's frames that come from recovery episodes, in [0, 1).
    ratio: float = 0.2
    # The order recovery episodes are taken in: `score` (augment's, best first) or `rollout` (the order
    # their source rollouts ran: the same critic-independent order for every strategy).
    order: str = "score"
    # What --ratio counts: stored `frames`, or `trainable` frames (where the fine-tuned policy's
    # lerobot-train can start a training window; needs --policy.path).
    count: str = "frames"
    # Filled from --policy.path: the policy that will be fine-tuned on the mix (its config is read).
    policy_path: str | None = None
    # Replace a dataset that --output.root already holds.
    overwrite: bool = False
    # With --output.push_to_hub: write the card, list every file and tag a push creates, send nothing.
    dry_run: bool = False

    PATH_FLAGS: ClassVar[dict[str, str]] = {"policy": "policy_path"}

    def validate(self) -> None:
        if not 0 <= self.ratio < 1:
            raise Refusal(f"--ratio is a fraction of frames in [0, 1), got {self.ratio}.")
        if self.order not in MIX_ORDERS:
            raise Refusal(f"--order must be one of {MIX_ORDERS}, got {self.order!r}.")
        if self.count not in FRAME_COUNTS:
            raise Refusal(f"--count must be one of {FRAME_COUNTS}, got {self.count!r}.")
        if self.count == "trainable" and not self.policy_path:
            raise Refusal(
                "--count=trainable reads the fine-tuned policy's training window: give --policy.path "
                "(the checkpoint lerobot-train will fine-tune on the mix), or use --count=frames."
            )
        if self.policy_path:
            check_checkpoint(self.policy_path, "--policy.path")
        if self.output.push_to_hub and (
            self.output.repo_id.count("/") != 1 or self.output.repo_id.startswith(LOCAL_NAMESPACE)
        ):
            raise Refusal(
                f"--output.push_to_hub=true uploads the mix as --output.repo_id, which must be the Hub "
                f"dataset <user>/<name> (not the offline {LOCAL_NAMESPACE}...), got {self.output.repo_id!r}."
            )
        self.output.check("output")
        metas = {}
        for flag, ref in (("--demos", self.demos), ("--recovery", self.recovery)):
            ref.check(flag.removeprefix("--"))
            if not outputs.is_dataset(ref.path):
                raise Refusal(
                    f"{flag}.root={ref.path} holds no LeRobotDataset (set {flag}.repo_id and {flag}.root)."
                )
            check_dataset_files(ref.path, f"{flag}.root")
            metas[flag] = LeRobotDatasetMetadata(ref.repo_id, root=ref.path)
        check_compatible(metas["--demos"], metas["--recovery"])
        outputs.check_apart(
            "--output.root",
            self.output.path,
            {
                "--demos.root": self.demos.path,
                "--recovery.root": self.recovery.path,
                "--policy.path": self.policy_path,
            },
        )
        self.check_output()

    def check_output(self) -> None:
        """What the output folder holds (again under the output's lock), and room for the mix."""
        outputs.check_output_root(
            self.output.path, resume=None, overwrite=self.overwrite, flag="--output.root"
        )
        inputs = sum(
            f.stat().st_size
            for ref in (self.demos, self.recovery)
            for f in ref.path.rglob("*")
            if f.is_file()
        )
        outputs.check_free_space(
            self.output.path,
            2 * inputs,
            "--output.root",
            "twice the inputs: the chosen recovery subset, then the mix",
        )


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
            f"(reached {reached:.3f}){note} -> {self.root}"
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
    drop = (
        dropped_last_frames(check_checkpoint(cfg.policy_path, "--policy.path")) if cfg.policy_path else None
    )
    if cfg.count == "trainable":
        sizes, demo_size = trainable_frames(lengths, drop), sum(trainable_frames(demo_lengths, drop))
    else:
        sizes, demo_size = lengths, demos.total_frames
    chosen = select_recovery_episodes(sizes, scores, demo_size, cfg.ratio, cfg.order)

    root = cfg.output.path
    stage = outputs.prepare_staging(root)
    origins = (_demo_origins(cfg.demos.path, demos), _recovery_origins(augment_record, len(lengths)))
    with outputs.removed_if_disk_fills(root, "--output.root", stage, parts_root(stage)):
        mix_datasets(demos_dataset, recovery, chosen, cfg.output.repo_id, stage, origins)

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
        available_episodes=len(lengths),
        target_ratio=cfg.ratio,
        achieved_ratio=recovery_frames / (recovery_frames + demos.total_frames),
        count=cfg.count,
        order=cfg.order,
        **trainable,
    )
    record = {
        "summary": asdict(summary),
        "demos": asdict(cfg.demos),
        "recovery": asdict(cfg.recovery),
        "recovery_episodes": [
            {
                "source_episode": i,
                "mix_episode": demos.total_episodes + j,
                **(provenance[i] if provenance else {}),
            }
            for j, i in enumerate(chosen)
        ],
        "augment": augment_record.get("config"),
    }
    record = portable(record)
    outputs.write_sidecar(stage, MIX_SIDECAR, record)
    description = dataset_card_text(record)
    card = dataset_card(
        LeRobotDatasetMetadata(cfg.output.repo_id, root=stage), cfg.output.repo_id, description
    )
    card.save(stage / CARD)
    outputs.commit_staged(stage, root)
    if cfg.output.push_to_hub:
        push(cfg, root, description)
    return summary


def _demo_origins(root: Path, demos: LeRobotDatasetMetadata) -> np.ndarray:
    """Per-frame origins of the demos: their `collect` seeds where `collect` wrote them."""
    lengths = [int(n) for n in demos.episodes["length"]]
    record = outputs.read_sidecar(root, COLLECT_SIDECAR)
    seeds = [e["seed"] for e in record["episodes"]] if record else []
    return demo_origins(lengths, seeds if len(seeds) == len(lengths) else [None] * len(lengths))


def _recovery_origins(augment_record: dict, n_episodes: int) -> np.ndarray:
    """One origin per recovery episode, from `augment`'s sidecar: (n_episodes, 4)."""
    strategy = (augment_record.get("config") or {}).get("strategy", "resample")
    episodes = augment_record.get("episodes") or [{}] * n_episodes
    return np.stack([recovery_origin(strategy, e, i) for i, e in enumerate(episodes)])


def dataset_card_text(record: dict) -> str:
    """The card's description: where the mix came from, in numbers."""
    s, aug = record["summary"], record.get("augment") or {}
    lines = [
        "Demonstrations mixed with recovery episodes found by RESample exploratory sampling "
        "(lerobot-resample).",
        "",
        f"- demonstrations: `{record['demos']['repo_id']}`, {s['demo_frames']} frames",
        f"- recovery episodes: {s['recovery_episodes']} of {s['available_episodes']} from "
        f"`{record['recovery']['repo_id']}`, {s['recovery_frames']} frames",
        f"- recovery frame ratio: {s['achieved_ratio']:.3f} (target {s['target_ratio']:.3f})",
    ]
    if aug:
        lines += [
            f"- base policy: `{aug.get('policy_path')}`",
            f"- coverage critic: `{aug.get('critic_path')}`",
            f"- strategy: {aug.get('strategy')}{CRITIC_FREE if aug.get('selection') == 'random' else ''}, "
            f"K={aug.get('num_candidates')}, H_e={aug.get('exploratory_steps')}, "
            f"H={aug.get('horizon')}, score={aug.get('score')}, exploratory frames "
            f"{aug.get('exploratory_frames', 'keep')}",
            f"- env: {aug.get('env', {}).get('type')} / {aug.get('env', {}).get('task')}, source rollout seeds "
            f"from {aug.get('seed')}",
        ]
    lines += [
        "",
        f"Per-episode provenance is in `meta/{MIX_SIDECAR}`; every frame also carries it in the "
        f"`{PROVENANCE}` column (strategy, source rollout seed, trigger step, source episode), which "
        "LeRobot's dataset tools keep.",
    ]
    return "\n".join(lines) + "\n"


def dataset_card(meta: LeRobotDatasetMetadata, hub_repo_id: str, description: str) -> DatasetCard:
    """The card `LeRobotDataset.push_to_hub` uploads for this mix, made by LeRobot's own function
    with the arguments `push` passes it."""
    return create_lerobot_dataset_card(
        tags=CARD_TAGS,
        dataset_info=meta.info,
        license=CARD_LICENSE,
        repo_id=hub_repo_id,
        dataset_description=description,
    )


def portable(value):
    """`value` with every absolute local path replaced by a name that means something elsewhere:
    relative to the working directory when under it, else the last two parts of the path."""
    if isinstance(value, dict):
        return {k: portable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [portable(v) for v in value]
    if isinstance(value, str) and os.path.isabs(value):
        path = Path(value)
        try:
            return path.relative_to(Path.cwd()).as_posix()
        except ValueError:
            return Path(*path.parts[-2:]).as_posix()
    return value


def upload_listing(root: Path) -> list[tuple[str, int]]:
    """The files `LeRobotDataset.push_to_hub` uploads from `root`: (relative path, bytes)."""
    files = []
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root).as_posix()
        if path.is_file() and not any(rel.startswith(p) for p in UPLOAD_IGNORED):
            files.append((rel, path.stat().st_size))
    return files


def push(cfg: MixConfig, root: Path, description: str) -> None:
    listing = upload_listing(root)
    private = "the Hub's default" if cfg.output.private is None else cfg.output.private
    if cfg.dry_run:
        print(
            f"dry run: would create the dataset repo {cfg.output.repo_id} (private: {private}), upload "
            f"{len(listing)} files, {sum(n for _, n in listing)} bytes, replace {CARD} by the card "
            f"LeRobot makes (the same as {root / CARD}) and tag the revision {CODEBASE_VERSION}:"
        )
        for rel, size in listing:
            print(f"  {rel}  {size}")
        return
    dataset = LeRobotDataset(cfg.output.repo_id, root=root)
    logging.info("Uploading %d files to https://huggingface.co/datasets/%s", len(listing), cfg.output.repo_id)
    dataset.push_to_hub(
        private=cfg.output.private, tags=CARD_TAGS, license=CARD_LICENSE, dataset_description=description
    )


@parser.wrap()
def mix_main(cfg: MixConfig) -> MixSummary:
    validate_or_exit(cfg)
    summary = refuse_or_exit(mix, cfg)
    print(summary)
    return summary
