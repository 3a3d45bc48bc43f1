"""Which frames of a mix are recovery data, stored where LeRobot's dataset tools keep it.

`lerobot-edit-dataset` delete/split/merge rebuild `meta/episodes` from a fixed set of columns and
copy neither the card nor our `meta/` sidecars; the per-frame columns of the dataset's features
survive all of them, and remove_feature of any other feature (tests/test_augment.py). So every
frame of a `mix` carries the int64 column `resample.origin` = [strategy, rollout seed, trigger
step, source episode]: strategy 0 for a demonstration, else the `augment` strategy that made it;
the seed of the rollout (a demo's `collect` seed, -1 if unknown); the step of that rollout where
the branch began (-1 for demos and naive rollouts); the episode's index in the dataset it came
from (`augment`'s sidecar holds the rest of its record under that index). LeRobot's policies never
read it: their inputs are the `observation.*` and `action` features.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..errors import Refusal

PROVENANCE = "resample.origin"
PROVENANCE_FIELDS = ("strategy", "rollout_seed", "trigger_step", "source_episode")
PROVENANCE_FEATURE = {"dtype": "int64", "shape": (len(PROVENANCE_FIELDS),), "names": list(PROVENANCE_FIELDS)}
STRATEGY_CODES = {"demo": 0, "naive": 1, "random": 2, "resample": 3}


def origin(
    strategy: str, rollout_seed: int | None, trigger_step: int | None, source_episode: int
) -> np.ndarray:
    """One frame's `resample.origin` value (-1 where a field does not apply)."""
    fields = (STRATEGY_CODES[strategy], rollout_seed, trigger_step, source_episode)
    return np.array([-1 if v is None else int(v) for v in fields], dtype=np.int64)


def recovery_origin(strategy: str, episode: dict, episode_index: int) -> np.ndarray:
    """The origin of a recovery episode from its `augment` provenance record."""
    return origin(strategy, episode.get("seed"), episode.get("trigger_step"), episode_index)


def demo_origins(lengths: list[int], seeds: list[int | None]) -> np.ndarray:
    """Per-frame origins of demonstration episodes, episode by episode: (sum(lengths), 4)."""
    rows = [
        np.tile(origin("demo", seed, None, i), (n, 1))
        for i, (n, seed) in enumerate(zip(lengths, seeds, strict=True))
    ]
    return np.concatenate(rows) if rows else np.zeros((0, len(PROVENANCE_FIELDS)), np.int64)


def episode_origins(dataset) -> pd.DataFrame:
    """One row per episode of a LeRobotDataset: its index and the origin its frames carry.

    Raises:
        Refusal: the dataset has no `resample.origin` column.
    """
    if PROVENANCE not in dataset.meta.features:
        raise Refusal(f"{dataset.root} has no {PROVENANCE} column: it was not written by lerobot-resample.")
    table = dataset.hf_dataset.data
    episodes = table.column("episode_index").to_numpy()
    values = np.stack(table.column(PROVENANCE).to_numpy(zero_copy_only=False)).astype(np.int64)
    first = np.unique(episodes, return_index=True)[1]
    rows = pd.DataFrame(values[first], columns=list(PROVENANCE_FIELDS))
    rows.insert(0, "episode_index", episodes[first])
    names = {code: name for name, code in STRATEGY_CODES.items()}
    rows["strategy"] = rows["strategy"].map(names)
    return rows
