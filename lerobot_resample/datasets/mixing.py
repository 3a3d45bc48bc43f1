"""Demos + recovery episodes at a frame ratio, as ONE LeRobotDataset (what `lerobot-train` takes).

`ratio` is the fraction of the mix's frames that come from recovery episodes
(docs/method.md, "Mixing"), counted as stored frames or as *trainable* frames: those that can
start a training window of the policy fine-tuned on the mix (`lerobot-train`'s sampler never starts
one in an episode's last `drop_n_last_frames`, so many short episodes hold fewer of them than their
length says). Recovery episodes are taken best-scored first, or in rollout order (the same
critic-independent order for every strategy), while each brings the recovery share closer to the
target; with too few, all are used and the share reached is reported. The mix is built with LeRobot's own `delete_episodes`, `add_features` (the
`resample.origin` column, `datasets.provenance`) and `aggregate_datasets`.
"""

import math
import shutil
from pathlib import Path

import numpy as np
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata, aggregate_datasets
from lerobot.datasets.dataset_tools import add_features, delete_episodes
from lerobot.datasets.io_utils import load_stats, write_stats
from lerobot.utils.constants import DEFAULT_FEATURES

from ..errors import Refusal
from .provenance import PROVENANCE, PROVENANCE_FEATURE


def check_compatible(demos: LeRobotDatasetMetadata, recovery: LeRobotDatasetMetadata) -> None:
    """What `aggregate_datasets` requires, checked up front with a readable message."""
    problems = []
    if demos.fps != recovery.fps:
        problems.append(f"fps {demos.fps} vs {recovery.fps}")
    if demos.robot_type != recovery.robot_type:
        problems.append(f"robot_type {demos.robot_type!r} vs {recovery.robot_type!r}")
    a = {k: v for k, v in demos.features.items() if k not in (*DEFAULT_FEATURES, PROVENANCE)}
    b = {k: v for k, v in recovery.features.items() if k not in (*DEFAULT_FEATURES, PROVENANCE)}
    if a.keys() != b.keys():
        problems.append(f"features {sorted(a.keys() ^ b.keys())} in only one of them")
    reshaped = [
        f"{k} {a[k]['dtype']}{list(a[k]['shape'])} vs {b[k]['dtype']}{list(b[k]['shape'])}"
        for k in sorted(a.keys() & b.keys())
        if (a[k]["dtype"], tuple(a[k]["shape"])) != (b[k]["dtype"], tuple(b[k]["shape"]))
    ]
    if reshaped:
        problems.append(f"features of other shapes or types ({'; '.join(reshaped)})")
    foreign = sorted(set(recovery.tasks.index) - set(demos.tasks.index))
    if foreign:
        problems.append(f"--recovery's tasks {foreign} are not among the demos' {sorted(demos.tasks.index)}")
    if problems:
        raise Refusal(
            "--demos and --recovery cannot be mixed: "
            + "; ".join(problems)
            + ". Recovery data must come from `augment` on these demonstrations."
        )


MIX_ORDERS = ("score", "rollout", "tasks")
FRAME_COUNTS = ("frames", "trainable")
# Where a mix's stats of the fine-tuned policy's features come from (`mix --stats`).
STATS_SOURCES = ("policy", "dataset")


def check_stats_fit(stats: dict[str, dict[str, np.ndarray]], features: dict, flag: str) -> None:
    """Each feature's given stats have the shape the dataset stores it in (images: one per channel,
    as (C,) or (C, 1, 1)); `count` is one number."""
    wrong = []
    for key, values in stats.items():
        if key not in features:
            wrong.append(f"{key} (not a feature of the demos)")
            continue
        shape = tuple(features[key]["shape"])
        per_dim = [np.asarray(v) for stat, v in values.items() if stat != "count"]
        if features[key]["dtype"] in ("image", "video"):
            fits = all(v.size in (shape[0], shape[-1]) for v in per_dim)
        else:
            fits = all(v.shape[-len(shape) :] == shape for v in per_dim)
        if not fits:
            wrong.append(f"{key} {sorted({v.shape for v in per_dim})} vs {shape}")
    if wrong:
        raise Refusal(
            f"{flag}: its normaliser stats do not fit the demos' features ({'; '.join(wrong)}): give the "
            "checkpoint trained on these demos, or --stats=dataset."
        )


def use_given_stats(root: Path, stats: dict[str, dict[str, np.ndarray]]) -> None:
    """Make the dataset at `root` carry `stats` for their features in `meta/stats.json` (the other
    features keep theirs), which is what `lerobot-train` gives the normaliser of a policy it trains."""
    merged = load_stats(root) or {}
    merged.update({key: dict(values) for key, values in stats.items()})
    write_stats(merged, root)


def dropped_last_frames(policy_cfg) -> int:
    """Frames at an episode's end where `lerobot-train` starts no training window for this policy
    (it passes the policy config's `drop_n_last_frames`, if it has one, to its sampler)."""
    return getattr(policy_cfg, "drop_n_last_frames", None) or 0


def trainable_frames(lengths: list[int], drop_n_last_frames: int) -> list[int]:
    """Per episode, the frames that can start a training window: all but the last `drop_n_last_frames`."""
    return [max(0, n - drop_n_last_frames) for n in lengths]


def select_recovery_episodes(
    sizes: list[int],
    scores: list[float | None],
    demo_size: int,
    ratio: float,
    order: str = "score",
    tasks: list[int | None] | None = None,
) -> list[int]:
    """Recovery episodes for a ratio: each added while it brings recovery / (demos + recovery)
    closer to `ratio`, in `order`: `score` (best first, unscored last, in rollout order),
    `rollout` (episode index order, which no critic touches) or `tasks` (`task_balanced_order` of
    the episodes' `tasks`: every task's share of the recovery frames kept even).

    `sizes` and `demo_size` are in one unit: stored frames, or trainable frames (`trainable_frames`).
    """
    if order not in MIX_ORDERS:
        raise Refusal(f"--order must be one of {MIX_ORDERS}, got {order!r}.")
    target = ratio / (1 - ratio) * demo_size
    indices = range(len(sizes))
    if order == "score":
        indices = sorted(indices, key=lambda i: (scores[i] is None, -(scores[i] or 0.0), i))
    elif order == "tasks":
        indices = task_balanced_order(sizes, tasks or [None] * len(sizes))
    chosen, total = [], 0
    for i in indices:
        if abs(total + sizes[i] - target) >= abs(total - target):
            break
        chosen.append(i)
        total += sizes[i]
    return sorted(chosen)


def task_balanced_order(sizes: list[int], tasks: list[int | None]) -> list[int]:
    """Episode indices in the order that keeps the tasks' recovery frames even: each next episode is
    the first not yet taken (in rollout order) of the task with the fewest frames so far (the lower
    task id on a tie), so a mix cut at any point holds about as many frames of every task."""
    queues: dict = {}
    for i, task in enumerate(tasks):
        queues.setdefault(task, []).append(i)
    frames = dict.fromkeys(queues, 0)
    order = []
    while queues:
        task = min(queues, key=lambda t: (frames[t], -1 if t is None else t))
        i = queues[task].pop(0)
        order.append(i)
        frames[task] += sizes[i]
        if not queues[task]:
            del queues[task]
    return order


# The splits a mix's record spells out for `lerobot-edit-dataset split` (name -> fractions).
SUGGESTED_SPLITS = {"train_0.8": {"train": 0.8, "val": 0.2}, "train_0.9": {"train": 0.9, "val": 0.1}}


def stratified_split(
    demo_episodes: int, added_episodes: int, fractions: dict[str, float]
) -> dict[str, list[int]]:
    """Episode indices of a mix (its demos first, then the added episodes) per split, each split
    taking its fraction of the demos *and* of the added episodes (at least one of each where there
    are enough), each group in episode order. LeRobot's `split` by fractions cuts in episode order, which puts
    every recovery episode of a mix in the last split; these lists, passed to it, do not."""
    groups = [list(range(demo_episodes)), list(range(demo_episodes, demo_episodes + added_episodes))]
    splits = {name: [] for name in fractions}
    for group in groups:
        counts = _counts(len(group), list(fractions.values()))
        start = 0
        for name, count in zip(fractions, counts, strict=True):
            splits[name] += group[start : start + count]
            start += count
    return {name: sorted(indices) for name, indices in splits.items()}


def _counts(n: int, fractions: list[float]) -> list[int]:
    """`n` items cut by `fractions` (largest remainders), every fraction > 0 getting one if n allows."""
    raw = [n * f for f in fractions]
    counts = [math.floor(x) for x in raw]
    for i in sorted(range(len(raw)), key=lambda i: counts[i] - raw[i])[: n - sum(counts)]:
        counts[i] += 1
    for i, f in enumerate(fractions):  # a split with a share gets one item, from the largest
        if f > 0 and counts[i] == 0 and max(counts) > 1:
            counts[counts.index(max(counts))] -= 1
            counts[i] = 1
    return counts


def parts_root(root: Path) -> Path:
    """Where `mix_datasets` writes the chosen recovery subset before aggregating it into `root`."""
    return root.parent / f"{root.name}.parts"


def mix_datasets(
    demos: LeRobotDataset,
    recovery: LeRobotDataset,
    chosen: list[int],
    repo_id: str,
    root: Path,
    origins: tuple[np.ndarray, np.ndarray],
) -> None:
    """Write the demos followed by the `chosen` recovery episodes as one dataset at `root`, every
    frame with its `resample.origin`.

    Args:
        demos: the demonstrations, taken whole.
        recovery: the recovery dataset the episodes are chosen from.
        chosen: indices of the recovery episodes to keep, ascending.
        repo_id: the mix's repo id.
        root: an empty or absent folder for the mix (a staging folder, not the final output).
        origins: the demos' per-frame origins, and one origin per recovery episode.
    """
    parts_dir = parts_root(root)
    shutil.rmtree(parts_dir, ignore_errors=True)
    sources = [with_origin_column(demos, origins[0], parts_dir / "demos")]
    if chosen:
        lengths = [int(n) for n in recovery.meta.episodes["length"]]
        rows = np.concatenate([np.tile(origins[1][i], (lengths[i], 1)) for i in chosen])
        if len(chosen) < recovery.meta.total_episodes:
            dropped = [i for i in range(recovery.meta.total_episodes) if i not in chosen]
            recovery = delete_episodes(
                recovery, dropped, output_dir=parts_dir / "recovery", repo_id=f"{recovery.repo_id}_selected"
            )
        sources.append(with_origin_column(recovery, rows, parts_dir / "recovery_origin"))
    aggregate_datasets(
        [d.repo_id for d in sources], repo_id, roots=[Path(d.root) for d in sources], aggr_root=root
    )
    shutil.rmtree(parts_dir, ignore_errors=True)


def with_origin_column(dataset: LeRobotDataset, frame_origins: np.ndarray, out: Path) -> LeRobotDataset:
    """`dataset` with the `resample.origin` column, added by LeRobot's `add_features` at `out`.

    `add_features` writes no statistics for the column, and the mix's aggregation keeps it so for
    every episode: LeRobot's episode edits aggregate per-episode stats and refuse a feature that
    has them in some episodes only. (A dataset that already has the column is a mix: kept as is.)
    """
    if PROVENANCE in dataset.meta.features:
        return dataset
    return add_features(
        dataset,
        {PROVENANCE: (frame_origins, dict(PROVENANCE_FEATURE))},
        output_dir=out,
        repo_id=f"{dataset.repo_id}_origin",
    )
