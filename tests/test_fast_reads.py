import pytest
import torch
from lerobot.datasets import LeRobotDataset
from lerobot.datasets.dataset_reader import DatasetReader
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_resample.datasets import fast_reads
from lerobot_resample.datasets.fast_reads import (
    get_item_kept,
    lerobot_get_item,
    lerobot_query_hf_dataset,
    query_from_column_views,
)


def horizon_dataset(cfg, episodes=None) -> LeRobotDataset:
    """The demos as the protocol's diffusion policy reads them: 2 observation frames, 16 actions."""
    fps = LeRobotDataset(cfg.dataset.repo_id, root=cfg.dataset.root).meta.fps
    window = {OBS_STATE: [-1, 0], OBS_ENV_STATE: [-1, 0], ACTION: list(range(-1, 15))}
    delta_timestamps = {key: [i / fps for i in deltas] for key, deltas in window.items()}
    return LeRobotDataset(
        cfg.dataset.repo_id, root=cfg.dataset.root, episodes=episodes, delta_timestamps=delta_timestamps
    )


@pytest.mark.parametrize("episodes", [None, [1, 4]], ids=["all episodes", "an episode filter"])
def test_column_views_answer_every_delta_query_as_lerobot_does(demo_dataset, episodes):
    """Every frame's query (episode edges, where LeRobot clamps and pads, included) gets LeRobot's own
    tensors; under an episode filter the views read through its relative indices."""
    ds = horizon_dataset(demo_dataset[0], episodes)
    reader = ds.reader
    for idx in range(len(ds)):
        row = reader.hf_dataset[idx]
        query, _ = reader._get_query_indices(row["index"].item(), row["episode_index"].item())
        ours, lerobots = query_from_column_views(reader, query), lerobot_query_hf_dataset(reader, query)
        assert ours.keys() == lerobots.keys() == {OBS_STATE, OBS_ENV_STATE, ACTION}
        for key in ours:
            assert torch.equal(ours[key], lerobots[key]), (idx, key)
    # Negative control: the views asked for the frames one later answer something else.
    row = reader.hf_dataset[20]
    query, _ = reader._get_query_indices(row["index"].item(), row["episode_index"].item())
    later = {key: [i + 1 for i in indices] for key, indices in query.items()}
    assert not torch.equal(
        query_from_column_views(reader, later)[ACTION], lerobot_query_hf_dataset(reader, query)[ACTION]
    )


def assert_same_item(ours: dict, lerobots: dict) -> None:
    assert ours.keys() == lerobots.keys()
    for key, value in lerobots.items():
        if isinstance(value, torch.Tensor):
            assert ours[key].dtype == value.dtype and torch.equal(ours[key], value), key
        else:
            assert ours[key] == value, key


def test_kept_items_are_lerobots_items_and_a_callers_change_reaches_no_later_read(demo_dataset):
    ds = horizon_dataset(demo_dataset[0])
    reader = ds.reader
    for idx in range(len(ds)):
        assert_same_item(get_item_kept(reader, idx), lerobot_get_item(reader, idx))
    assert len(reader._resample_kept_items[1]) == len(ds)  # each read once, then kept
    changed = get_item_kept(reader, 7)
    changed[ACTION] += 100.0
    changed["task"] = "another"
    assert_same_item(get_item_kept(reader, 7), lerobot_get_item(reader, 7))


def test_installed_reads_serve_the_dataset_and_follow_a_reloaded_dataset(demo_dataset, monkeypatch):
    """Installed, whole items (padding masks and all) are LeRobot's; a dataset loaded again is read
    from the new table, not from what was kept of the old."""
    ds = horizon_dataset(demo_dataset[0])
    indices = (0, 1, 50, len(ds) - 1)
    expected = [ds[i] for i in indices]
    monkeypatch.setattr(DatasetReader, "_query_hf_dataset", DatasetReader._query_hf_dataset)
    monkeypatch.setattr(DatasetReader, "get_item", DatasetReader.get_item)
    fast_reads.use_fast_dataset_reads()
    assert DatasetReader._query_hf_dataset is query_from_column_views
    for item, idx in zip(expected, indices, strict=True):
        assert_same_item(ds[idx], item)
    first = ds.reader._resample_kept_items, ds.reader._resample_column_views
    ds.reader.hf_dataset = ds.reader.hf_dataset.select(range(1, len(ds)))  # one frame fewer, shifted
    assert_same_item(ds[0], lerobot_get_item(ds.reader, 0))
    assert not torch.equal(ds[0][ACTION], expected[0][ACTION])
    assert ds.reader._resample_kept_items[0] is ds.reader.hf_dataset is not first[0][0]
    assert ds.reader._resample_column_views[0] is ds.reader.hf_dataset is not first[1][0]
