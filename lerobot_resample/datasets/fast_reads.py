"""LeRobotDataset reads at a fraction of their cost, with the same tensors: column views and kept rows.

Why: on this project's state-only Meta-World data, LeRobot 0.6.1's dataset reads cost more than the
training step they feed, for two reasons.

- A policy with a horizon (the protocol's diffusion reads 2 observation frames and 16 action
  frames) asks for the neighbouring frames of every sample, one query per feature
  (`DatasetReader._query_hf_dataset`). Since `datasets` 4.4, a dataset with a custom format
  (LeRobot sets `hf_transform_to_torch` on every one) loses the lazy-column fast path, so
  `hf_dataset[key][indices]` builds a new `Dataset` (a deep copy of every feature's type) and
  formats whole rows for each query (lerobot#2895, fixed upstream after 0.6.1 by the same views).
  A view holding only the queried column (`select_columns`, a zero-copy schema projection that
  keeps the transform, which works column by column) answers the same rows with the same values.
- Every item is read and formatted again each epoch: 0.5 ms a row, which at the critic's batch of
  256 is most of its training step. Without cameras an item is a few hundred numbers, a pure
  function of its index while the dataset is loaded, so the first read of each is kept and later
  reads get copies of its tensors.

`benchmarks/training_cost.py` measures both, and that the checkpoints come out bitwise the same.
Only the processes this project starts install them (the experiment's stage launcher,
`lerobot-resample`'s commands), never a user's own `lerobot-train`.
"""

from __future__ import annotations

import torch
from lerobot.datasets.dataset_reader import DatasetReader

# LeRobot's own reads, kept for what the fast ones do not cover and for the tests that compare them.
lerobot_query_hf_dataset = DatasetReader._query_hf_dataset
lerobot_get_item = DatasetReader.get_item

# Items kept per loaded dataset at most (about 1 kB each without cameras).
MAX_KEPT_ITEMS = 500_000


def _for_loaded_dataset(reader: DatasetReader, attribute: str) -> dict:
    """A per-reader store that starts empty again whenever the reader loads another `hf_dataset`
    (episodes appended, another filter)."""
    owner, store = getattr(reader, attribute, (None, {}))
    if owner is not reader.hf_dataset:
        owner, store = reader.hf_dataset, {}
        setattr(reader, attribute, (owner, store))
    return store


def query_from_column_views(reader: DatasetReader, query_indices: dict[str, list[int]]) -> dict:
    """`DatasetReader._query_hf_dataset`, each non-video feature read from a view of its own column."""
    if not set(query_indices) - set(reader._meta.video_keys) <= set(reader.hf_dataset.column_names):
        return lerobot_query_hf_dataset(reader, query_indices)
    views = _for_loaded_dataset(reader, "_resample_column_views")
    result = {}
    for key, indices in query_indices.items():
        if key in reader._meta.video_keys:
            continue
        to_relative = reader._absolute_to_relative_idx
        rows = indices if to_relative is None else [to_relative[i] for i in indices]
        if key not in views:
            views[key] = reader.hf_dataset.select_columns([key])
        result[key] = torch.stack(views[key][rows][key])
    return result


def get_item_kept(reader: DatasetReader, idx) -> dict:
    """`DatasetReader.get_item`, read once per index of a dataset without cameras; each call gets
    its own dict and tensors, so nothing a caller changes reaches the next."""
    if reader._meta.camera_keys:  # frames too large to hold, and image transforms may be random
        return lerobot_get_item(reader, idx)
    kept = _for_loaded_dataset(reader, "_resample_kept_items")
    idx = int(idx)
    item = kept.get(idx)
    if item is None:
        item = lerobot_get_item(reader, idx)
        if len(kept) < MAX_KEPT_ITEMS:
            kept[idx] = item
    return {k: v.clone() if isinstance(v, torch.Tensor) else v for k, v in item.items()}


def use_fast_dataset_reads() -> None:
    """Make every LeRobotDataset of this process read through column views and kept items."""
    DatasetReader._query_hf_dataset = query_from_column_views
    DatasetReader.get_item = get_item_kept
