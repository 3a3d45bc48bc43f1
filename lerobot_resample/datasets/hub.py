"""Recovery datasets and mixes on the Hub: their card (LeRobot's card function, our provenance as its
description, no local paths), the files a push uploads, and the upload by LeRobot's `push_to_hub`."""

import logging
import os
from pathlib import Path

from huggingface_hub import DatasetCard
from lerobot.datasets import CODEBASE_VERSION, LeRobotDataset, LeRobotDatasetMetadata
from lerobot.datasets.utils import create_lerobot_dataset_card

from .outputs import AUGMENT_SIDECAR, MIX_SIDECAR
from .provenance import PROVENANCE

CARD = "README.md"
# Mirrors LeRobotDataset.push_to_hub, which skips the image cache folder.
UPLOAD_IGNORED = ("images/",)
CARD_TAGS = ["RESample", "recovery"]
CARD_LICENSE = "apache-2.0"  # LeRobotDataset.push_to_hub's default
CRITIC_FREE = " (critic-free: the K candidates checked in a seeded random order)"


def augment_lines(aug: dict) -> list[str]:
    """How `augment` made recovery episodes (its recorded config), as card lines."""
    return [
        f"- base policy: `{aug.get('policy_path')}`",
        f"- coverage critic: `{aug.get('critic_path')}`",
        f"- strategy: {aug.get('strategy')}{CRITIC_FREE if aug.get('selection') == 'random' else ''}, "
        f"K={aug.get('num_candidates')}, H_e={aug.get('exploratory_steps')}, "
        f"H={aug.get('horizon')}, score={aug.get('score')}, exploratory frames "
        f"{aug.get('exploratory_frames', 'keep')}",
        f"- env: {aug.get('env', {}).get('type')} / {aug.get('env', {}).get('task')}, source rollout seeds "
        f"from {aug.get('seed')}",
    ]


def mix_card_text(record: dict) -> str:
    """The mix card's description: where the mix came from, in numbers."""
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
        lines += augment_lines(aug)
    lines += [
        "",
        f"Per-episode provenance is in `meta/{MIX_SIDECAR}`; every frame also carries it in the "
        f"`{PROVENANCE}` column (strategy, source rollout seed, trigger step, source episode), which "
        "LeRobot's dataset tools keep.",
    ]
    return "\n".join(lines) + "\n"


def recovery_card_text(record: dict) -> str:
    """The recovery dataset card's description: how `augment` found its episodes, in numbers."""
    s, source = record["summary"], record["source"]
    lines = [
        "Recovery episodes found by RESample exploratory sampling (lerobot-resample): branches in which "
        "the base policy is pushed off the demonstrated path and comes back, for fine-tuning it on its "
        "own mistakes (mixed with the demonstrations by `lerobot-resample mix`).",
        "",
        f"- demonstrations: `{source['repo_id']}`, {source['frames']} frames",
        f"- recovery episodes: {s['kept']} from {s['rollouts']} source rollouts ({s['triggers']} triggers, "
        f"{s['candidates']} candidates), {s['frames']} frames",
        *augment_lines(record["config"]),
        "",
        f"Per-episode provenance (source rollout seed, trigger step, candidate scores) is in "
        f"`meta/{AUGMENT_SIDECAR}`.",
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


def push(root: Path, repo_id: str, private: bool | None, description: str, dry_run: bool = False) -> None:
    """Upload the dataset at `root` as the Hub dataset `repo_id` with LeRobot's `push_to_hub` (our
    tags, licence and card description); with `dry_run`, print what the push would create and send."""
    listing = upload_listing(root)
    if dry_run:
        visibility = "the Hub's default" if private is None else private
        print(
            f"dry run: would create the dataset repo {repo_id} (private: {visibility}), upload "
            f"{len(listing)} files, {sum(n for _, n in listing)} bytes, replace {CARD} by the card "
            f"LeRobot makes (the same as {root / CARD}) and tag the revision {CODEBASE_VERSION}:"
        )
        for rel, size in listing:
            print(f"  {rel}  {size}")
        return
    dataset = LeRobotDataset(repo_id, root=root)
    logging.info("Uploading %d files to https://huggingface.co/datasets/%s", len(listing), repo_id)
    dataset.push_to_hub(
        private=private, tags=CARD_TAGS, license=CARD_LICENSE, dataset_description=description
    )
