import json
import re
import shutil

import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset
from lerobot.envs.configs import AlohaEnv
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_resample.configs.collect import CollectConfig, CollectDatasetConfig
from lerobot_resample.datasets.outputs import COLLECT_SIDECAR as SIDECAR
from lerobot_resample.envs import MetaworldStateEnv, MetaworldStateEnvConfig
from lerobot_resample.pipeline.collect import collect

from .conftest import run_cli


def test_collected_dataset_reloads_with_features_seeds_and_only_successes(demo_dataset):
    cfg, summary = demo_dataset
    ds = LeRobotDataset(cfg.dataset.repo_id, root=cfg.dataset.root)
    assert ds.meta.total_episodes == summary.kept == 6
    assert ds.meta.total_frames == summary.frames == len(ds)
    assert ds.meta.fps == 80 and ds.meta.robot_type == "sawyer"
    assert ds.meta.features[OBS_STATE]["shape"] == (4,)
    assert ds.meta.features[OBS_ENV_STATE]["shape"] == (35,)
    assert ds.meta.features[ACTION]["shape"] == (4,)
    assert ds.meta.features[ACTION]["names"] == ["delta_x", "delta_y", "delta_z", "gripper"]
    assert ds.meta.features[OBS_STATE]["names"] == ["hand_x", "hand_y", "hand_z", "gripper"]
    assert len(ds.meta.features[OBS_ENV_STATE]["names"]) == 35
    assert list(ds.meta.tasks.index) == [MetaworldStateEnv("pick-place-v3").task_description]

    record = json.loads((ds.root / "meta" / SIDECAR).read_text())
    assert [e["episode_index"] for e in record["episodes"]] == list(range(6))
    assert summary.attempted == 6 + len(record["rejected_seeds"])
    episode_index = ds.hf_dataset.data.column("episode_index").to_numpy()
    success = np.asarray(ds.hf_dataset.data.column("next.success").to_pylist()).reshape(-1)
    for episode in record["episodes"]:
        rows = np.flatnonzero(episode_index == episode["episode_index"])
        assert len(rows) == episode["length"]
        assert success[rows[-1]] and not success[rows[:-1]].any()  # ends at its first success

    # The recorded seed reproduces the episode's first observation.
    first_obs, _ = MetaworldStateEnv("pick-place-v3").reset(seed=record["episodes"][2]["seed"])
    start = ds.meta.episodes["dataset_from_index"][2]
    np.testing.assert_allclose(ds[start][OBS_ENV_STATE].numpy(), first_obs["environment_state"], rtol=1e-6)
    assert not (ds.root.parent / f".{ds.root.name}.partial").exists()


def _cfg(root, **overrides):
    dataset = CollectDatasetConfig(repo_id="local/t", root=str(root), num_episodes=overrides.pop("n", 2))
    env = overrides.pop("env", MetaworldStateEnvConfig(task="reach-v3"))
    return CollectConfig(env=env, dataset=dataset, **overrides)


def test_resume_adds_episodes_and_equals_one_uninterrupted_run(tmp_path):
    collect(_cfg(tmp_path / "a", n=2))
    summary = collect(_cfg(tmp_path / "a", n=4, resume=True))
    assert summary.kept == 4
    collect(_cfg(tmp_path / "b", n=4))
    a = LeRobotDataset("local/t", root=tmp_path / "a")
    b = LeRobotDataset("local/t", root=tmp_path / "b")
    assert a.meta.total_frames == b.meta.total_frames
    for key in (ACTION, OBS_STATE, OBS_ENV_STATE):
        np.testing.assert_array_equal(
            np.stack(a.hf_dataset.data.column(key).to_numpy(zero_copy_only=False)),
            np.stack(b.hf_dataset.data.column(key).to_numpy(zero_copy_only=False)),
        )


def test_resume_refuses_a_link_out_of_the_dataset_and_copies_one_inside_as_a_link(tmp_path):
    root = tmp_path / "a"
    collect(_cfg(root, n=1))
    outside = tmp_path / "secret.txt"
    outside.write_text("not the dataset's\n")
    planted = root / "meta" / "notes.txt"
    planted.symlink_to(outside)
    result = run_cli(
        "lerobot-resample",
        "collect",
        "--env.type=metaworld_state",
        "--env.task=reach-v3",
        "--dataset.repo_id=local/t",
        f"--dataset.root={root}",
        "--dataset.num_episodes=2",
        "--resume=true",
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert "meta/notes.txt is a symbolic link to" in result.stderr and "outside the dataset" in result.stderr
    assert outside.read_text() == "not the dataset's\n" and planted.is_symlink()
    assert LeRobotDataset("local/t", root=root).meta.total_episodes == 1  # nothing added
    assert not (tmp_path / ".a.partial").exists()
    # Negative control: a link that stays inside is copied as a link, and the resume goes on.
    planted.unlink()
    planted.symlink_to("info.json")
    assert collect(_cfg(root, n=2, resume=True)).kept == 2
    assert planted.is_symlink() and planted.resolve() == (root / "meta" / "info.json").resolve()
    assert outside.read_text() == "not the dataset's\n"


def test_overwrite_replaces_and_a_stale_partial_folder_is_discarded(tmp_path):
    root = tmp_path / "ds"
    collect(_cfg(root, n=2))
    stale = tmp_path / ".ds.partial"
    stale.mkdir()
    (stale / "junk").write_text("left by a killed run")
    collect(_cfg(root, n=1, overwrite=True))
    assert LeRobotDataset("local/t", root=root).meta.total_episodes == 1
    assert not stale.exists()


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"n": 0}, "--dataset.num_episodes must be positive"),
        ({"noise_std": -0.1}, "--noise_std must be finite and >= 0"),
        ({"env": AlohaEnv()}, "--env.type=aloha has no scripted expert"),
    ],
)
def test_bad_input_is_refused_before_any_work(tmp_path, overrides, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        collect(_cfg(tmp_path / "out", **overrides))
    assert not any(tmp_path.iterdir())


def test_a_misspelt_task_ends_the_command_with_exit_2_before_any_work(tmp_path):
    root = tmp_path / "out"
    result = run_cli(
        "lerobot-resample",
        "collect",
        "--env.type=metaworld_state",
        "--env.task=pick-place-v9",
        "--dataset.repo_id=local/x",
        f"--dataset.root={root}",
    )
    assert result.returncode == 2
    assert "--env.task='pick-place-v9' is not a Meta-World v3 task" in result.stderr
    assert not root.exists() and not any(tmp_path.iterdir())


def test_existing_dataset_is_refused_unless_resume_or_overwrite(demo_dataset, tmp_path):
    cfg, _ = demo_dataset
    info = (cfg.root / "meta" / "info.json").read_text()
    result = run_cli(
        "lerobot-resample",
        "collect",
        "--env.type=metaworld_state",
        "--env.task=pick-place-v3",
        "--dataset.repo_id=local/pick_place",
        f"--dataset.root={cfg.root}",
        "--dataset.num_episodes=1",
    )
    assert result.returncode == 2
    assert "already holds a dataset. Pass --resume=true" in result.stderr
    assert (cfg.root / "meta" / "info.json").read_text() == info
    with pytest.raises(ValueError, match="collected with noise_std=0.1"):
        collect(CollectConfig(env=cfg.env, dataset=cfg.dataset, noise_std=0.5, resume=True))


def test_lerobot_relative_stats_keep_the_named_gripper_absolute(demo_dataset, tmp_path):
    """`recompute_stats --operation.relative_exclude_joints=['gripper']` finds the gripper by the
    feature names `collect` writes; without names it would silently exclude nothing."""
    cfg, _ = demo_dataset
    unnamed = tmp_path / "unnamed"
    shutil.copytree(cfg.root, unnamed)
    info = json.loads((unnamed / "meta" / "info.json").read_text())
    info["features"][ACTION]["names"] = None
    (unnamed / "meta" / "info.json").write_text(json.dumps(info))

    def relative_action_stats(name: str, root, exclude: str) -> dict:
        out = tmp_path / name
        result = run_cli(
            "lerobot-edit-dataset",
            f"--repo_id={cfg.dataset.repo_id}",
            f"--root={root}",
            f"--new_repo_id=local/{name}",
            f"--new_root={out}",
            "--operation.type=recompute_stats",
            "--operation.relative_action=true",
            "--operation.chunk_size=8",
            f"--operation.relative_exclude_joints={exclude}",
        )
        assert result.returncode == 0, result.stderr[-3000:]
        return {
            k: np.array(v) for k, v in json.loads((out / "meta" / "stats.json").read_text())[ACTION].items()
        }

    excluded = relative_action_stats("excluded", cfg.root, "['gripper']")
    relative = relative_action_stats("relative", cfg.root, "[]")
    absolute = {
        k: np.array(v) for k, v in json.loads((cfg.root / "meta" / "stats.json").read_text())[ACTION].items()
    }
    np.testing.assert_allclose(excluded["mean"][:3], relative["mean"][:3])
    # The gripper stays absolute: its range is the recorded one; made relative, it is not.
    np.testing.assert_allclose(
        [excluded["min"][3], excluded["max"][3]], [absolute["min"][3], absolute["max"][3]]
    )
    assert not np.isclose(relative["mean"][3], excluded["mean"][3])
    # Negative control: the same flag on the dataset without names excludes nothing.
    unnamed_stats = relative_action_stats("unnamed_excluded", unnamed, "['gripper']")
    np.testing.assert_allclose(unnamed_stats["mean"], relative["mean"])
