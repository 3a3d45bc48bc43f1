import pytest
import torch
from lerobot.datasets import LeRobotDataset
from lerobot.datasets.dataset_reader import DatasetReader
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_resample.datasets import column_views
from lerobot_resample.datasets.column_views import lerobot_query_hf_dataset, query_from_column_views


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


def test_installed_views_serve_the_dataset_items_and_follow_a_reloaded_dataset(demo_dataset, monkeypatch):
    """Installed, whole items (padding masks and all) are LeRobot's; a dataset loaded again gets views
    of the new table, not of the old."""
    ds = horizon_dataset(demo_dataset[0])
    expected = [ds[i] for i in (0, 1, 50, len(ds) - 1)]
    monkeypatch.setattr(DatasetReader, "_query_hf_dataset", DatasetReader._query_hf_dataset)
    column_views.answer_delta_queries_from_column_views()
    assert DatasetReader._query_hf_dataset is query_from_column_views
    for item, idx in zip(expected, (0, 1, 50, len(ds) - 1), strict=True):
        ours = ds[idx]
        assert ours.keys() == item.keys()
        for key, value in item.items():
            assert torch.equal(ours[key], value) if isinstance(value, torch.Tensor) else ours[key] == value
    first_views = ds.reader._resample_column_views
    ds.reader.hf_dataset = ds.reader.hf_dataset.select(range(len(ds)))
    ds[3]
    assert ds.reader._resample_column_views[0] is ds.reader.hf_dataset is not first_views[0]
