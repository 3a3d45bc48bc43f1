"""Delta-frame queries answered from single-column views of the dataset: the same tensors, 7x cheaper.

Why: a policy with a horizon (the protocol's diffusion reads 2 observation frames and 16 action frames
per sample) asks LeRobot's dataset for the neighbouring frames of every sample, one query per feature
(`DatasetReader._query_hf_dataset`). Since `datasets` 4.4, a dataset with a custom format (LeRobot sets
`hf_transform_to_torch` on every one) loses the lazy-column fast path, so `hf_dataset[key][indices]`
builds a new `Dataset` (a deep copy of every feature's type) and formats whole rows for each query
(lerobot#2895, fixed upstream after 0.6.1 by the same views). On this project's state-only Meta-World
data that is 0.18 of the 0.34 s of a batch-32 training step on one core (`benchmarks/training_cost.py`).

A view holding only the queried column (`select_columns`, a zero-copy schema projection that keeps the
transform, which works column by column) answers the same rows with the same values. Only the
processes this project starts install it (the experiment's stage launcher, `lerobot-resample`'s
commands), never a user's own `lerobot-train`.
"""

from __future__ import annotations

import torch
from lerobot.datasets.dataset_reader import DatasetReader

# LeRobot's own query, kept for what the views do not cover and for the tests that compare the two.
lerobot_query_hf_dataset = DatasetReader._query_hf_dataset


def _column_view(reader: DatasetReader, key: str):
    """The view of `key`'s column of the reader's current `hf_dataset` (built once per loaded dataset)."""
    owner, views = getattr(reader, "_resample_column_views", (None, {}))
    if owner is not reader.hf_dataset:  # loaded again (episodes appended, another filter): new views
        owner, views = reader.hf_dataset, {}
        reader._resample_column_views = (owner, views)
    if key not in views:
        views[key] = owner.select_columns([key])
    return views[key]


def query_from_column_views(reader: DatasetReader, query_indices: dict[str, list[int]]) -> dict:
    """`DatasetReader._query_hf_dataset`, each non-video feature read from a view of its own column."""
    columns = set(reader.hf_dataset.column_names)
    if not set(query_indices) - set(reader._meta.video_keys) <= columns:
        return lerobot_query_hf_dataset(reader, query_indices)
    result = {}
    for key, indices in query_indices.items():
        if key in reader._meta.video_keys:
            continue
        to_relative = reader._absolute_to_relative_idx
        rows = indices if to_relative is None else [to_relative[i] for i in indices]
        result[key] = torch.stack(_column_view(reader, key)[rows][key])
    return result


def answer_delta_queries_from_column_views() -> None:
    """Make every LeRobotDataset of this process answer its delta-frame queries from column views."""
    DatasetReader._query_hf_dataset = query_from_column_views
