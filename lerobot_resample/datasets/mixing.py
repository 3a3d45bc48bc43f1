"""Demos + recovery episodes at a frame ratio, as ONE LeRobotDataset (what `lerobot-train` takes).

`ratio` is the fraction of the mix's frames that come from recovery episodes
(docs/method.md, "Mixing"). Recovery episodes are taken best-scored first while each brings the
recovery share closer to the target; with too few, all are used and the share reached is
reported. The mix is built with LeRobot's own `delete_episodes` and `aggregate_datasets`.
"""

import shutil
from pathlib import Path

from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata, aggregate_datasets
from lerobot.datasets.dataset_tools import delete_episodes
from lerobot.utils.constants import DEFAULT_FEATURES


def check_compatible(demos: LeRobotDatasetMetadata, recovery: LeRobotDatasetMetadata) -> None:
    """What `aggregate_datasets` requires, checked up front with a readable message."""
    problems = []
    if demos.fps != recovery.fps:
        problems.append(f"fps {demos.fps} vs {recovery.fps}")
    if demos.robot_type != recovery.robot_type:
        problems.append(f"robot_type {demos.robot_type!r} vs {recovery.robot_type!r}")
    a = {k: v for k, v in demos.features.items() if k not in DEFAULT_FEATURES}
    b = {k: v for k, v in recovery.features.items() if k not in DEFAULT_FEATURES}
    if a.keys() != b.keys():
        problems.append(f"features {sorted(a.keys() ^ b.keys())} in only one of them")
    foreign = sorted(set(recovery.tasks.index) - set(demos.tasks.index))
    if foreign:
        problems.append(f"--recovery's tasks {foreign} are not among the demos' {sorted(demos.tasks.index)}")
    if problems:
        raise ValueError(
            "--demos and --recovery cannot be mixed: "
            + "; ".join(problems)
            + ". Recovery data must come from `augment` on these demonstrations."
        )


def select_recovery_episodes(
    lengths: list[int], scores: list[float | None], demo_frames: int, ratio: float
) -> list[int]:
    """Recovery episodes for a frame ratio: best score first (unscored last, in order), each added
    while it brings recovery / (demos + recovery) closer to `ratio`."""
    target = ratio / (1 - ratio) * demo_frames
    order = sorted(range(len(lengths)), key=lambda i: (scores[i] is None, -(scores[i] or 0.0), i))
    chosen, total = [], 0
    for i in order:
        if abs(total + lengths[i] - target) >= abs(total - target):
            break
        chosen.append(i)
        total += lengths[i]
    return sorted(chosen)


def parts_root(root: Path) -> Path:
    """Where `mix_datasets` writes the chosen recovery subset before aggregating it into `root`."""
    return root.parent / f"{root.name}.parts"


def mix_datasets(
    demos: tuple[str, Path], recovery: LeRobotDataset, chosen: list[int], repo_id: str, root: Path
) -> None:
    """Write the demos followed by the `chosen` recovery episodes as one dataset at `root`.

    Args:
        demos: (repo id, root) of the demonstrations, taken whole.
        recovery: the recovery dataset the episodes are chosen from.
        chosen: indices of the recovery episodes to keep, ascending.
        repo_id: the mix's repo id.
        root: an empty or absent folder for the mix (a staging folder, not the final output).
    """
    parts_dir = parts_root(root)
    shutil.rmtree(parts_dir, ignore_errors=True)
    sources = [demos]
    if chosen and len(chosen) < recovery.meta.total_episodes:
        dropped = [i for i in range(recovery.meta.total_episodes) if i not in chosen]
        subset = delete_episodes(
            recovery, dropped, output_dir=parts_dir / "recovery", repo_id=f"{recovery.repo_id}_selected"
        )
        sources.append((subset.repo_id, Path(subset.root)))
    elif chosen:
        sources.append((recovery.repo_id, Path(recovery.root)))
    aggregate_datasets([r for r, _ in sources], repo_id, roots=[p for _, p in sources], aggr_root=root)
    shutil.rmtree(parts_dir, ignore_errors=True)
