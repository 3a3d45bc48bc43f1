"""`augment` and `mix` end to end on real Meta-World, real LeRobot policies and a real critic.

The policies here are trained for a few steps only, so they rarely succeed: these runs relax
validity to "finite, in-bounds actions up to the time limit" (`--require_success=false`), cap
episodes at 60 steps and trigger on every allowed step (`--trigger.threshold=-1`).
"""

import dataclasses
import itertools
import json
import os
import re
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch
from huggingface_hub import DatasetCard, HfApi
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets import CODEBASE_VERSION, LeRobotDataset, LeRobotDatasetMetadata
from lerobot.envs.configs import EnvConfig
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

from lerobot_resample.configs.augment import MixOptions, min_trainable_frames
from lerobot_resample.configs.mix import MixConfig
from lerobot_resample.datasets.hub import dataset_card, recovery_card_text
from lerobot_resample.datasets.outputs import (
    AUGMENT_PICTURE,
    AUGMENT_SIDECAR as SIDECAR,
    AUGMENT_TABLE,
    DatasetRef,
    OutputRef,
)
from lerobot_resample.datasets.provenance import PROVENANCE, episode_origins
from lerobot_resample.envs import MetaworldStateEnv, MetaworldStateEnvConfig
from lerobot_resample.envs.metaworld_state import join_obs, scripted_expert
from lerobot_resample.evaluation.pictures import KEPT
from lerobot_resample.pipeline.augment import work_dir
from lerobot_resample.pipeline.mix import mix
from lerobot_resample.policies.coverage_critic.sample_cache import SampleSpec, draw_policy_samples
from lerobot_resample.policies.normalizer_stats import (
    NORMALIZER_STEP,
    POSTPROCESSOR,
    PREPROCESSOR,
    UNNORMALIZER_STEP,
    normalized_features,
    normalizer_stats,
)

from .conftest import FAST_AUGMENT, VENV_BIN, edited_checkpoint, lerobot_train, run_cli, save_untrained_policy
from .test_pictures import assert_picture, pixels_of

FAST = ["--env.type=metaworld_state", "--env.task=pick-place-v3", "--env.episode_length=60", *FAST_AUGMENT]


def augment_args(demo_cfg, policy, critic, out, *extra):
    return [
        "augment",
        f"--dataset.repo_id={demo_cfg.dataset.repo_id}",
        f"--dataset.root={demo_cfg.root}",
        f"--policy.path={policy}",
        f"--critic.path={critic}",
        "--output.repo_id=local/recovery",
        f"--output.root={out}",
        *FAST,
        *extra,
    ]


def mix_args(demo_cfg, recovery, mixed):
    return [
        "lerobot-resample",
        "mix",
        f"--demos.repo_id={demo_cfg.dataset.repo_id}",
        f"--demos.root={demo_cfg.root}",
        "--recovery.repo_id=local/recovery",
        f"--recovery.root={recovery}",
        "--output.repo_id=local/mix",
        f"--output.root={mixed}",
    ]


@pytest.fixture(scope="module")
def critic_path(tiny_critic):
    return tiny_critic[0] / "checkpoints" / "last" / "pretrained_model"


@pytest.fixture(scope="module")
def recovery(demo_dataset, tiny_diffusion, critic_path, tmp_path_factory):
    cfg, _ = demo_dataset
    out = tmp_path_factory.mktemp("augment") / "recovery"
    result = run_cli(
        "lerobot-resample", *augment_args(cfg, tiny_diffusion, critic_path, out, "--n_episodes=3")
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return out, result


def _data(root):
    return pd.concat(
        [pd.read_parquet(p) for p in sorted((root / "data").rglob("*.parquet"))], ignore_index=True
    )


def test_augment_writes_recovery_episodes_like_the_source(recovery, demo_dataset):
    out, result = recovery
    cfg, _ = demo_dataset
    assert "kept episodes" in result.stdout and "mean c, exploratory segment" in result.stdout
    source = LeRobotDataset(cfg.dataset.repo_id, root=cfg.root)
    rec = LeRobotDataset("local/recovery", root=out)
    # The demos' features (names included), and each frame's origin as a mix of it will carry.
    assert {k: v for k, v in rec.meta.features.items() if k != PROVENANCE} == source.meta.features
    assert source.meta.features["action"]["names"] == ["delta_x", "delta_y", "delta_z", "gripper"]
    assert (rec.meta.fps, rec.meta.robot_type) == (source.meta.fps, source.meta.robot_type)
    assert list(rec.meta.tasks.index) == list(source.meta.tasks.index)

    sidecar = json.loads((out / "meta" / SIDECAR).read_text())
    episodes = sidecar["episodes"]
    assert len(episodes) == rec.meta.total_episodes >= 3  # 3 rollouts x up to 2 triggers
    lengths = list(rec.meta.episodes["length"])
    origins = episode_origins(rec)  # the provenance lookup answers for augment's own output
    assert list(origins.episode_index) == list(range(len(episodes)))
    assert list(origins.strategy) == ["resample"] * len(episodes)
    assert list(origins.rollout_seed) == [e["seed"] for e in episodes]
    assert list(origins.trigger_step) == [e["trigger_step"] for e in episodes]
    assert list(origins.source_episode) == list(range(len(episodes)))
    assert PROVENANCE not in (rec.meta.stats or {})  # as in a mix: the column has no stats
    for prov, length in zip(episodes, lengths, strict=True):
        assert prov["strategy"] == "resample" and prov["length"] == length
        assert prov["seed"] >= 100_000 and prov["trigger_step"] >= 2
        assert set(prov["trigger_cues"]) <= {"gripper", "contact"}  # the cues engaged at the trigger
        assert 0 <= prov["candidate"] < 3 and prov["score"] == pytest.approx(
            min(prov["j_dev"], prov["j_rec"])
        )
        assert length >= 8  # H steps, then the policy to the time limit
        assert len(prov["candidate_j_dev"]) == len(prov["candidate_j_rec"]) == 3
    # Every scored trigger keeps all K candidates' coverage (K=3, H=8), kept or not.
    triggers = sidecar["scored_triggers"]
    assert len(triggers) == sidecar["summary"]["triggers"] >= len(episodes)
    assert all(len(t["coverage"]) == 3 and all(len(row) == 8 for row in t["coverage"]) for t in triggers)
    assert sidecar["summary"]["selection"]["triggers"] == len(triggers)
    assert "top candidate not argmax recovery / deviation" in result.stdout
    assert not work_dir(out).exists()
    # The picture of where branches were taken and kept, and the printed table, beside the sidecar.
    assert_picture(out / "meta" / AUGMENT_PICTURE)
    assert pixels_of(out / "meta" / AUGMENT_PICTURE, KEPT) > 0  # a dot per kept branch
    assert (out / "meta" / AUGMENT_TABLE).read_text().strip() in result.stdout
    assert [r["seed"] for r in sidecar["rollouts"]] == [100_000, 100_001, 100_002]

    # Each kept episode is one contiguous trajectory: Meta-World's observation repeats the
    # previous frame's hand and gripper (environment_state[14:18]) after the current ones.
    data = _data(out)
    for e in range(rec.meta.total_episodes):
        ep = data[data.episode_index == e]
        state = np.stack(ep["observation.state"].to_numpy())
        previous = np.stack(ep["observation.environment_state"].to_numpy())[:, 14:18]
        np.testing.assert_allclose(previous[1:], state[:-1], atol=1e-6)


def test_mix_gives_a_dataset_lerobot_reads_and_fine_tunes(recovery, demo_dataset, tiny_diffusion, tmp_path):
    out, _ = recovery
    cfg, _ = demo_dataset
    mixed = tmp_path / "mix"
    result = run_cli(
        *mix_args(cfg, out, mixed),
        "--ratio=0.2",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    record = json.loads((mixed / "meta" / "resample_mix.json").read_text())["summary"]
    demo = LeRobotDataset(cfg.dataset.repo_id, root=cfg.root)
    mix = LeRobotDataset("local/mix", root=mixed)
    assert mix.meta.total_frames == demo.meta.total_frames + record["recovery_frames"]
    assert record["achieved_ratio"] == pytest.approx(record["recovery_frames"] / mix.meta.total_frames)
    assert f"recovery share {record['achieved_ratio']:.3f}" in result.stdout
    assert abs(record["achieved_ratio"] - 0.2) < 0.2 and record["recovery_episodes"] >= 1

    info = run_cli("lerobot-edit-dataset", "--repo_id=local/mix", f"--root={mixed}", "--operation.type=info")
    assert info.returncode == 0, info.stderr[-3000:]
    assert str(mix.meta.total_frames) in info.stdout + info.stderr

    class _Mix:
        repo_id, root = "local/mix", mixed

    tuned = lerobot_train(
        _Mix, tmp_path / "tuned", f"--policy.path={tiny_diffusion}", "--policy.push_to_hub=false", steps=2
    )
    assert tuned.returncode == 0, tuned.stderr[-3000:]
    assert (tmp_path / "tuned" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()


def test_a_fine_tune_on_a_mix_keeps_the_base_policys_normaliser_stats(
    recovery, demo_dataset, tiny_diffusion, tmp_path
):
    """LeRobot's fine-tune gives the policy the mix's stats; `--stats=policy` (the default with
    --policy.path) makes those the base's own, `--stats=dataset` (the negative control) does not."""
    out, _ = recovery
    cfg, _ = demo_dataset
    refused = run_cli(*mix_args(cfg, out, tmp_path / "refused"), "--stats=policy")
    assert refused.returncode == 2 and "give --policy.path" in refused.stderr
    assert not (tmp_path / "refused").exists()
    features = normalized_features(PreTrainedConfig.from_pretrained(tiny_diffusion))
    sides = [(PREPROCESSOR, NORMALIZER_STEP), (POSTPROCESSOR, UNNORMALIZER_STEP)]
    base = [normalizer_stats(tiny_diffusion, "base", *side) for side in sides]
    tuned = {}
    for stats in ("policy", "dataset"):
        mixed = tmp_path / f"mix_{stats}"
        flags = [f"--policy.path={tiny_diffusion}", *([f"--stats={stats}"] if stats == "dataset" else [])]
        result = run_cli(*mix_args(cfg, out, mixed), "--ratio=0.3", *flags)
        assert result.returncode == 0, result.stderr[-3000:]
        assert f"stats of the {stats}" in result.stdout
        record = json.loads((mixed / "meta" / "resample_mix.json").read_text())["stats"]
        assert record["source"] == stats and record["features"] == (features if stats == "policy" else [])

        class _Mix:
            repo_id, root = "local/mix", mixed

        run = lerobot_train(
            _Mix,
            tmp_path / f"tuned_{stats}",
            f"--policy.path={tiny_diffusion}",
            "--policy.push_to_hub=false",
            steps=1,
        )
        assert run.returncode == 0, run.stderr[-3000:]
        checkpoint = tmp_path / f"tuned_{stats}" / "checkpoints" / "last" / "pretrained_model"
        tuned[stats] = [normalizer_stats(checkpoint, "tuned", *side) for side in sides]
    for own, kept in zip(base, tuned["policy"], strict=True):
        for key in set(features) & own.keys():
            assert kept[key].keys() == own[key].keys()
            for stat in own[key]:
                np.testing.assert_array_equal(kept[key][stat], own[key][stat], err_msg=f"{key}.{stat}")
    moved = [
        key
        for key in features
        if any(not np.array_equal(tuned["dataset"][0][key][s], base[0][key][s]) for s in ("min", "max"))
    ]
    assert moved, "the plain mix's min/max equal the demos': the negative control tests nothing"


def test_a_mix_cut_by_trainable_frames_counts_the_fine_tuned_policys_windows(
    recovery, demo_dataset, tiny_diffusion, tmp_path
):
    out, _ = recovery
    cfg, _ = demo_dataset
    # What lerobot-train's sampler leaves out at each episode's end for this policy.
    drop = PreTrainedConfig.from_pretrained(tiny_diffusion).drop_n_last_frames
    assert drop > 0
    refused = run_cli(*mix_args(cfg, out, tmp_path / "refused"), "--count=trainable")
    assert refused.returncode == 2 and "give --policy.path" in refused.stderr
    assert not (tmp_path / "refused").exists()
    mixed = tmp_path / "mix"
    args = ["--ratio=0.1", "--order=rollout", "--count=trainable", f"--policy.path={tiny_diffusion}"]
    result = run_cli(*mix_args(cfg, out, mixed), *args)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads((mixed / "meta" / "resample_mix.json").read_text())["summary"]
    demo_lengths = list(LeRobotDataset(cfg.dataset.repo_id, root=cfg.root).meta.episodes["length"])
    lengths = list(LeRobotDataset("local/recovery", root=out).meta.episodes["length"])
    n = summary["recovery_episodes"]
    assert (summary["count"], summary["order"]) == ("trainable", "rollout")
    # Rollout order: the first n recovery episodes, and their frames minus each episode's last `drop`.
    assert summary["recovery_frames"] == sum(lengths[:n])
    assert summary["recovery_trainable_frames"] == sum(max(0, x - drop) for x in lengths[:n])
    assert summary["demo_trainable_frames"] == sum(x - drop for x in demo_lengths)
    assert summary["recovery_trainable_frames"] < summary["recovery_frames"]
    share = summary["achieved_trainable_ratio"]
    assert abs(share - 0.1) <= max(lengths) / summary["demo_trainable_frames"]
    assert (
        f"trainable {summary['demo_trainable_frames']} + {summary['recovery_trainable_frames']}"
        in result.stdout
    )


def test_the_critic_free_arm_checks_the_same_candidates_in_a_seeded_order_no_critic_chose(
    recovery, demo_dataset, tiny_diffusion, critic_path, tmp_path
):
    cfg, _ = demo_dataset
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name
        args = augment_args(cfg, tiny_diffusion, critic_path, out, "--n_episodes=2", "--selection=random")
        result = run_cli("lerobot-resample", *args)
        assert result.returncode == 0, result.stderr[-3000:]
        runs.append(json.loads((out / "meta" / SIDECAR).read_text())["episodes"])
    assert runs[0] == runs[1]  # seeded: the same run twice picks the same candidates
    free = runs[0]
    assert free and all(e["strategy"] == "resample" and e["selection"] == "random" for e in free)
    assert all(e["score"] is None and e["j_dev"] is not None for e in free)  # scored for the record only
    # The critic's run (same seeds, K, triggers) branches at the same states, but picks otherwise.
    ranked = [
        e for e in json.loads((recovery[0] / "meta" / SIDECAR).read_text())["episodes"] if e["seed"] < 100_002
    ]
    assert all(e["selection"] == "critic" and e["score"] is not None for e in ranked)
    assert [(e["seed"], e["trigger_step"]) for e in free] == [(e["seed"], e["trigger_step"]) for e in ranked]
    assert [e["candidate_j_dev"] for e in free] == [e["candidate_j_dev"] for e in ranked]
    assert [e["candidate"] for e in free] != [e["candidate"] for e in ranked]


def test_mix_card_is_the_card_lerobot_pushes_and_the_dry_run_lists_the_push(
    recovery, demo_dataset, tmp_path, monkeypatch
):
    out, _ = recovery
    cfg, _ = demo_dataset
    hub_id = "someone/pick_place_resample"
    dry = tmp_path / "dry"
    base = mix_args(cfg, out, dry)
    base[base.index("--output.repo_id=local/mix")] = f"--output.repo_id={hub_id}"
    refused = run_cli(
        *mix_args(cfg, out, tmp_path / "refused"), "--output.push_to_hub=true", "--dry_run=true"
    )
    assert (
        refused.returncode == 2
        and "<user>/<name> (not the offline local/...), got 'local/mix'" in refused.stderr
    )
    assert not (tmp_path / "refused").exists()
    result = run_cli(*base, "--output.push_to_hub=true", "--dry_run=true")
    assert result.returncode == 0, result.stderr[-3000:]
    listed = {line.split()[0] for line in result.stdout.splitlines() if line.startswith("  ")}
    assert "meta/info.json" in listed and "README.md" in listed
    assert f"create the dataset repo {hub_id} (private: the Hub's default)" in result.stdout
    assert "tag the revision v3.0" in result.stdout

    # What LeRobot's push_to_hub sends, with the Hub's side recorded instead of reached (no network).
    sent = {}
    monkeypatch.setattr(HfApi, "create_repo", lambda self, **kw: sent.setdefault("repo", kw))
    monkeypatch.setattr(HfApi, "upload_folder", lambda self, **kw: sent.setdefault("upload", kw))
    monkeypatch.setattr(HfApi, "delete_tag", lambda self, *a, **kw: None)
    monkeypatch.setattr(HfApi, "create_tag", lambda self, repo_id, **kw: sent.setdefault("tag", kw["tag"]))
    monkeypatch.setattr(DatasetCard, "push_to_hub", lambda card, **kw: sent.setdefault("card", str(card)))
    pushed = tmp_path / "pushed"
    mix_cfg = MixConfig(
        demos=DatasetRef(cfg.dataset.repo_id, str(cfg.root)),
        recovery=DatasetRef("local/recovery", str(out)),
        output=OutputRef(hub_id, str(pushed), push_to_hub=True),
    )
    mix(mix_cfg)
    assert sent["repo"]["repo_id"] == hub_id and sent["repo"]["private"] is None
    assert sent["tag"] == CODEBASE_VERSION
    # The dry run's card is the card LeRobot uploads, metadata (license, tags, configs) and all.
    local_card = DatasetCard.load(dry / "README.md")
    assert local_card.data.to_dict() == DatasetCard(sent["card"]).data.to_dict()
    assert local_card.data.to_dict()["tags"] == ["LeRobot", "RESample", "recovery"]
    assert local_card.data.to_dict()["configs"] == [
        {"config_name": "default", "data_files": "data/*/*.parquet"}
    ]
    assert (dry / "README.md").read_text() == sent["card"]
    assert "K=3, H_e=4, H=8" in sent["card"] and "strategy: resample" in sent["card"]
    # The dry run lists what the push uploads: the folder less LeRobot's ignore patterns.
    uploaded = {
        p.relative_to(pushed).as_posix()
        for p in pushed.rglob("*")
        if p.is_file()
        and not any(
            p.relative_to(pushed).as_posix().startswith(i.rstrip("*"))
            for i in sent["upload"]["ignore_patterns"]
        )
    }
    assert sent["upload"]["folder_path"] == pushed and uploaded == listed
    # No local path in any file the push uploads.
    for rel in listed:
        text = (dry / rel).read_bytes().decode("latin-1")
        for local in {str(tmp_path.parents[1]), str(cfg.root), os.getcwd()}:
            assert local not in text, (rel, local)


def test_a_recovery_dataset_is_a_pushable_lerobot_dataset_with_no_local_path(
    demo_dataset, untrained_diffusion, tmp_path, monkeypatch
):
    cfg, _ = demo_dataset
    hub_id = "someone/pick_place_recovery"
    out = tmp_path / "recovery"
    args = [
        a
        for a in augment_args(cfg, untrained_diffusion, "", out, "--strategy=naive", "--n_episodes=1")
        if not a.startswith("--critic.path")
    ]
    args[args.index("--output.repo_id=local/recovery")] = f"--output.repo_id={hub_id}"
    refused = run_cli(
        "lerobot-resample",
        *[a.replace(hub_id, "local/recovery") for a in args],
        "--output.push_to_hub=true",
        "--dry_run=true",
    )
    assert refused.returncode == 2 and "(not the offline local/...), got 'local/recovery'" in refused.stderr
    assert not out.exists()
    result = run_cli("lerobot-resample", *args, "--output.push_to_hub=true", "--dry_run=true")
    assert result.returncode == 0, result.stderr[-3000:]
    assert f"create the dataset repo {hub_id} (private: the Hub's default)" in result.stdout
    after_dry_run = result.stdout.split("dry run: ")[1].splitlines()[1:]
    listing = itertools.takewhile(lambda line: line.startswith("  "), after_dry_run)
    listed = {line.split()[0] for line in listing}
    files = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert listed == files and {"README.md", f"meta/{SIDECAR}"} <= listed
    # The card is LeRobot's, with how augment found the episodes as its description.
    sidecar = json.loads((out / "meta" / SIDECAR).read_text())
    card = dataset_card(LeRobotDatasetMetadata(hub_id, root=out), hub_id, recovery_card_text(sidecar))
    assert (out / "README.md").read_text() == str(card)
    assert "strategy: naive" in str(card) and f"`{cfg.dataset.repo_id}`" in str(card)
    # No local path in any file: the sidecar's paths are relative to the output, and lead there.
    for rel in files:
        text = (out / rel).read_bytes().decode("latin-1")
        for local in {str(tmp_path), str(cfg.root), os.getcwd(), str(untrained_diffusion)}:
            assert local not in text, (rel, local)
    assert (out / sidecar["config"]["policy_path"]).resolve() == untrained_diffusion.resolve()
    assert (out / sidecar["config"]["dataset"]["root"]).resolve() == cfg.root.resolve()
    # The same run resumed from another working directory is the same run, and pushes again.
    monkeypatch.chdir(tmp_path)
    again = run_cli("lerobot-resample", *args, "--resume=true", "--output.push_to_hub=true", "--dry_run=true")
    assert again.returncode == 0, again.stderr[-3000:]
    assert "is complete for these settings" in again.stderr and f"repo {hub_id}" in again.stdout


def test_recovery_provenance_survives_every_lerobot_edit_dataset_operation(recovery, demo_dataset, tmp_path):
    out, _ = recovery
    cfg, _ = demo_dataset
    mixed = tmp_path / "mix"
    assert run_cli(*mix_args(cfg, out, mixed), "--ratio=0.3").returncode == 0
    record = json.loads((mixed / "meta" / "resample_mix.json").read_text())
    origins = episode_origins(LeRobotDataset("local/mix", root=mixed))
    demos = origins[origins.strategy == "demo"]
    assert list(demos.source_episode) == list(range(6)) == list(demos.episode_index)
    assert list(demos.rollout_seed) == [
        e["seed"] for e in json.loads((cfg.root / "meta" / "resample_collect.json").read_text())["episodes"]
    ]
    recovered = origins[origins.strategy == "resample"]
    assert list(recovered.source_episode) == [e["source_episode"] for e in record["recovery_episodes"]]
    assert list(recovered.rollout_seed) == [e["seed"] for e in record["recovery_episodes"]]
    assert list(recovered.trigger_step) == [e["trigger_step"] for e in record["recovery_episodes"]]
    assert list(recovered.episode_index) == [e["mix_episode"] for e in record["recovery_episodes"]]
    n_recovered = len(recovered)
    assert n_recovered >= 1

    def edit(*args):
        result = run_cli("lerobot-edit-dataset", *args)
        assert result.returncode == 0, result.stderr[-3000:]

    def origins_at(root):
        return episode_origins(LeRobotDataset("local/edited", root=root))

    edit(
        "--repo_id=local/mix",
        f"--root={mixed}",
        "--new_repo_id=local/deleted",
        f"--new_root={tmp_path / 'deleted'}",
        "--operation.type=delete_episodes",
        "--operation.episode_indices=[0]",
    )
    after = origins_at(tmp_path / "deleted")
    assert list(after.source_episode[after.strategy == "demo"]) == list(range(1, 6))
    assert (after.strategy == "resample").sum() == n_recovered

    edit(
        "--repo_id=local/mix",
        f"--root={mixed}",
        f"--new_root={tmp_path / 'split'}",
        "--operation.type=split",
        '--operation.splits={"train": 0.5, "val": 0.5}',
    )
    parts = sorted(p.parent.parent for p in (tmp_path / "split").rglob("meta/info.json"))
    assert len(parts) == 2
    split_origins = pd.concat([origins_at(p) for p in parts])
    assert (split_origins.strategy == "resample").sum() == n_recovered
    # LeRobot's split by fractions cuts in episode order: every recovery episode lands in the last
    # split (the negative control); the episode lists the mix's record suggests keep them in train.
    assert (origins_at(tmp_path / "split" / "train").strategy == "resample").sum() == 0
    suggested = record["splits"]["train_0.8"]
    edit(
        "--repo_id=local/mix",
        f"--root={mixed}",
        f"--new_root={tmp_path / 'stratified'}",
        "--operation.type=split",
        f"--operation.splits={json.dumps(suggested)}",
    )
    train = origins_at(tmp_path / "stratified" / "train")
    assert (train.strategy == "resample").sum() >= 1 and (train.strategy == "demo").sum() >= 1

    edit(
        "--new_repo_id=local/merged",
        f"--new_root={tmp_path / 'merged'}",
        "--operation.type=merge",
        f"--operation.repo_ids={['local/a', 'local/b']}",
        f"--operation.roots={[str(p) for p in parts]}",
    )
    merged = origins_at(tmp_path / "merged")
    assert sorted(merged.source_episode[merged.strategy == "resample"]) == sorted(recovered.source_episode)

    edit(
        "--repo_id=local/mix",
        f"--root={mixed}",
        "--new_repo_id=local/removed",
        f"--new_root={tmp_path / 'removed'}",
        "--operation.type=remove_feature",
        "--operation.feature_names=['next.reward']",
    )
    removed = origins_at(tmp_path / "removed")
    assert removed.equals(origins)
    # Negative control: removing the column itself is the one edit that loses it.
    edit(
        "--repo_id=local/mix",
        f"--root={mixed}",
        "--new_repo_id=local/bare",
        f"--new_root={tmp_path / 'bare'}",
        "--operation.type=remove_feature",
        f"--operation.feature_names=['{PROVENANCE}']",
    )
    with pytest.raises(ValueError, match="no resample.origin column"):
        origins_at(tmp_path / "bare")


def test_kill_9_then_rerun_equals_an_uninterrupted_run(demo_dataset, tiny_diffusion, critic_path, tmp_path):
    cfg, _ = demo_dataset
    whole, resumed = tmp_path / "whole", tmp_path / "resumed"
    assert (
        run_cli(
            "lerobot-resample", *augment_args(cfg, tiny_diffusion, critic_path, whole, "--n_episodes=4")
        ).returncode
        == 0
    )

    args = augment_args(cfg, tiny_diffusion, critic_path, resumed, "--n_episodes=4")
    proc = subprocess.Popen(
        [str(VENV_BIN / "lerobot-resample"), *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    deadline = time.time() + 300
    while not list(work_dir(resumed).glob("rollout_*.npz")) and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = len(list(work_dir(resumed).glob("rollout_*.npz")))
    assert 1 <= done_before < 4
    assert not resumed.exists()  # nothing that looks like a finished dataset

    # A damaged record is refused when the journal is opened, before any rollout runs.
    first = work_dir(resumed) / "rollout_000000.npz"
    intact = first.read_bytes()
    first.write_bytes(intact[: len(intact) // 2])
    damaged = run_cli("lerobot-resample", *args)
    assert damaged.returncode == 2 and "Traceback" not in damaged.stderr, damaged.stderr
    assert f"{first}: the interrupted run's record of source rollout 0 is unreadable" in damaged.stderr
    assert len(list(work_dir(resumed).glob("rollout_*.npz"))) == done_before and not resumed.exists()
    first.write_bytes(intact)

    result = run_cli("lerobot-resample", *args)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "Continuing an interrupted run" in result.stderr
    pd.testing.assert_frame_equal(_data(resumed), _data(whole))
    a = json.loads((whole / "meta" / SIDECAR).read_text())
    b = json.loads((resumed / "meta" / SIDECAR).read_text())
    assert a["episodes"] == b["episodes"]


def test_an_existing_output_needs_resume_or_overwrite(recovery, demo_dataset, tiny_diffusion, critic_path):
    out, _ = recovery
    cfg, _ = demo_dataset
    result = run_cli(
        "lerobot-resample", *augment_args(cfg, tiny_diffusion, critic_path, out, "--n_episodes=3")
    )
    assert result.returncode == 2 and "--resume=true" in result.stderr
    again = run_cli(
        "lerobot-resample",
        *augment_args(cfg, tiny_diffusion, critic_path, out, "--n_episodes=3", "--resume=true"),
    )
    assert again.returncode == 0 and "complete for these settings" in again.stderr


# In-process equivalents of FAST (K=3, H_e=4, H=8, ...), for refusals that need no model.
FAST_SETTINGS = {"num_candidates": 3, "validity_checks": 3, "exploratory_steps": 4, "horizon": 8}


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"num_candidates": 0}, "--num_candidates (K) must be >= 1"),
        ({"exploratory_steps": 8, "horizon": 8}, "1 <= --exploratory_steps (H_e) < --horizon (H)"),
        ({"mix": MixOptions(ratio=1.5)}, "--mix.ratio is a fraction of frames in [0, 1)"),
        ({"target_ratio": -0.1}, "--target_ratio is a fraction of frames in [0, 1)"),
        ({"strategy": "greedy"}, "--strategy must be one of"),
        ({"validity_checks": 4}, "--validity_checks must be in [1, --num_candidates=3]"),
        ({"min_episode_frames": 0}, "--min_episode_frames must be >= 1"),
        ({"score": "best"}, "--score must be one of ('affine', 'zscore', 'rank', 'log', 'raw')"),
        ({"exploratory_frames": "some"}, "--exploratory_frames must be one of ('keep', 'drop')"),
        (
            {"exploratory_frames": "drop", "prefix_steps": 2},
            "--prefix_steps > 0 with --exploratory_frames=drop would join",
        ),
        ({"relabel": "teleop"}, "--relabel must be one of ('policy', 'expert', 'expert_smooth')"),
        ({"recovery_driver": "expert", "strategy": "naive"}, "--strategy=naive has none"),
        ({"selection": "best"}, "--selection must be one of ('critic', 'random')"),
        ({"seed": -1}, "--seed must be >= 0"),
        ({"random_noise_std": float("inf")}, "--random_noise_std must be finite and >= 0"),
        ({"deterministic_noise_std": float("nan")}, "--deterministic_noise_std must be finite"),
        ({"selection": "random", "strategy": "random"}, "--selection=random orders RESample's"),
    ],
)
def test_augment_refuses_bad_flags_before_any_rollout(demo_dataset, tmp_path, overrides, message):
    cfg, _ = demo_dataset
    aug = _config_without_models(cfg, tmp_path)
    aug = dataclasses.replace(aug, **{**FAST_SETTINGS, **overrides})
    with pytest.raises(ValueError, match=re.escape(message)):
        aug.validate()
    assert not (tmp_path / "out").exists() and not work_dir(tmp_path / "out").exists()


def test_a_misspelt_task_is_refused_with_the_near_miss():
    with pytest.raises(ValueError, match="pick-place-v3"):
        MetaworldStateEnvConfig(task="pick-plaec-v3")


def test_augment_cli_exits_2_with_the_message_and_writes_nothing(demo_dataset, tmp_path):
    cfg, _ = demo_dataset
    out = tmp_path / "out"
    args = augment_args(cfg, tmp_path / "no_policy", tmp_path / "no_critic", out, "--num_candidates=0")
    result = run_cli("lerobot-resample", *args)
    assert result.returncode == 2 and "--num_candidates (K) must be >= 1" in result.stderr
    assert "Traceback" not in result.stderr
    assert not out.exists() and not work_dir(out).exists()


def test_augment_refuses_models_that_do_not_fit_the_env(demo_dataset, tiny_diffusion, critic_path, tmp_path):
    cfg, _ = demo_dataset

    def add_camera(c):
        c["input_features"]["observation.images.top"] = {"type": "VISUAL", "shape": [3, 64, 64]}

    def widen_action(c):
        c["output_features"]["action"]["shape"] = [7]

    policy = edited_checkpoint(tiny_diffusion, tmp_path / "policy", add_camera)
    env = MetaworldStateEnvConfig(task="pick-place-v3")
    with pytest.raises(ValueError, match=re.escape("expects ['observation.images.top']")) as refused:
        _config(cfg, policy, critic_path, tmp_path / "a", env).validate()
    assert "--env.type=metaworld_state does not give" in str(refused.value)

    critic = edited_checkpoint(critic_path, tmp_path / "critic", widen_action)
    with pytest.raises(ValueError, match="scores 7-d actions.*acts in 4"):
        _config(cfg, tiny_diffusion, critic, tmp_path / "b", env).validate()


def test_augment_refuses_a_dataset_from_another_env(demo_dataset, tmp_path):
    cfg, _ = demo_dataset
    info_path = tmp_path / "demos" / "meta" / "info.json"
    shutil.copytree(cfg.root, tmp_path / "demos")
    info = json.loads(info_path.read_text())
    info["features"]["observation.environment_state"]["shape"] = [18]
    info_path.write_text(json.dumps(info))
    aug = _config_without_models(cfg, tmp_path)
    aug.dataset.root = str(tmp_path / "demos")
    with pytest.raises(
        ValueError, match=re.escape("observation.environment_state: env float32[35] vs dataset float32[18]")
    ):
        aug.validate()


def test_augment_refuses_demos_recorded_at_another_fps_through_the_cli(demo_dataset, tmp_path):
    cfg, _ = demo_dataset
    shutil.copytree(cfg.root, tmp_path / "demos")
    info_path = tmp_path / "demos" / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    info["fps"] = 30  # Meta-World steps at 80
    info_path.write_text(json.dumps(info))
    args = [
        "augment",
        f"--dataset.repo_id={cfg.dataset.repo_id}",
        f"--dataset.root={tmp_path / 'demos'}",
        "--strategy=naive",
        "--policy.path=unused",
        "--output.repo_id=local/recovery",
        f"--output.root={tmp_path / 'out'}",
        *FAST,
    ]
    result = run_cli("lerobot-resample", *args)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert "was recorded at 30 fps, --env.type=metaworld_state steps at 80 fps" in result.stderr
    assert not (tmp_path / "out").exists()
    # Negative control: the same demos at their own fps get past the check (to the missing policy).
    info["fps"] = 80
    info_path.write_text(json.dumps(info))
    result = run_cli("lerobot-resample", *args)
    assert result.returncode == 2 and "fps" not in result.stderr and "--policy.path=unused" in result.stderr


# Throw-away env types for refusals that need an env of a particular kind (registries are
# process-global: the names are unique to this module).


@EnvConfig.register_subclass("test_metaworld_unbranchable")
@dataclass
class UnbranchableEnvConfig(MetaworldStateEnvConfig):
    pass


class _NoSuccessInfo(gym.Wrapper):
    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return obs, {k: v for k, v in info.items() if k != "is_success"}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {k: v for k, v in info.items() if k != "is_success"}


@EnvConfig.register_subclass("test_metaworld_no_success")
@dataclass
class NoSuccessEnvConfig(MetaworldStateEnvConfig):
    def create_envs(self, n_envs, use_async_envs=False):
        vec = gym.vector.SyncVectorEnv(
            [lambda: _NoSuccessInfo(MetaworldStateEnv(**self.gym_kwargs))] * n_envs
        )
        return {self.task: {0: vec}}


def _config(demo_cfg, policy, critic, out, env):
    from lerobot_resample.configs.augment import AugmentConfig
    from lerobot_resample.datasets.outputs import DatasetRef

    return AugmentConfig(
        dataset=DatasetRef(demo_cfg.dataset.repo_id, str(demo_cfg.root)),
        env=env,
        output=OutputRef("local/recovery", str(out)),
        policy_path=str(policy),
        critic_path=str(critic),
    )


def _config_without_models(demo_cfg, tmp_path):
    """Settings whose checkpoints do not exist: for refusals found before any model is read."""
    env = MetaworldStateEnvConfig(task="pick-place-v3")
    return _config(demo_cfg, tmp_path / "no_policy", tmp_path / "no_critic", tmp_path / "out", env)


def test_augment_refuses_an_env_without_branching_backend(
    demo_dataset, tiny_diffusion, critic_path, tmp_path
):
    cfg, _ = demo_dataset
    aug = _config(cfg, tiny_diffusion, critic_path, tmp_path / "out", UnbranchableEnvConfig())
    with pytest.raises(
        ValueError,
        match="--env.type=test_metaworld_unbranchable has no simulator branching backend.*check-env",
    ):
        aug.validate()
    aug.strategy = "naive"  # plain rollouts need no branching
    aug.validate()


def test_augment_refuses_an_env_without_success_signal(demo_dataset, tiny_diffusion, critic_path, tmp_path):
    cfg, _ = demo_dataset
    aug = _config(cfg, tiny_diffusion, critic_path, tmp_path / "out", NoSuccessEnvConfig())
    from lerobot_resample.branching import register_branching_backend
    from lerobot_resample.branching.metaworld import MujocoGymBackend
    from lerobot_resample.pipeline.augment import load_context

    register_branching_backend("test_metaworld_no_success")(MujocoGymBackend)
    meta = aug.validate()  # the flags are fine: the env is found lacking when it is built
    with pytest.raises(ValueError, match="no `is_success`.*--require_success=false"):
        load_context(aug, meta)
    aug.require_success = False
    load_context(aug, meta)


SMALL_ACT = [
    "--policy.type=act",
    "--policy.dim_model=32",
    "--policy.n_heads=2",
    "--policy.dim_feedforward=64",
    "--policy.n_encoder_layers=1",
    "--policy.n_decoder_layers=1",
    "--policy.n_vae_encoder_layers=1",
    "--policy.latent_dim=8",
    "--policy.chunk_size=8",
    "--policy.n_action_steps=8",
    "--policy.device=cpu",
    "--policy.push_to_hub=false",
]


def test_augment_with_a_deterministic_act_policy_warns_and_adds_noise(demo_dataset, critic_path, tmp_path):
    cfg, _ = demo_dataset
    trained = lerobot_train(cfg.dataset, tmp_path / "act", *SMALL_ACT, steps=4)
    assert trained.returncode == 0, trained.stderr[-3000:]
    act = tmp_path / "act" / "checkpoints" / "last" / "pretrained_model"
    out = tmp_path / "recovery"
    args = augment_args(cfg, act, critic_path, out, "--n_episodes=2")
    refused = run_cli("lerobot-resample", *args)  # the critic was trained against the diffusion policy
    assert refused.returncode == 2 and "was trained against another base policy" in refused.stderr
    assert "--any_critic_base=true" in refused.stderr and not out.exists()
    result = run_cli("lerobot-resample", *args, "--any_critic_base=true")
    assert result.returncode == 0, result.stderr[-3000:]
    assert "act gives identical chunks for one observation" in result.stderr
    episodes = json.loads((out / "meta" / SIDECAR).read_text())["episodes"]
    assert episodes and all(e["strategy"] == "resample" for e in episodes)
    # With noise the K candidates differ, so their exploratory coverage does too (distinct ranks).
    assert all(len({round(x, 9) for x in e["candidate_j_dev"]}) == 3 for e in episodes)


def test_a_policy_that_reads_its_own_queues_branches_like_any_other(demo_dataset, tmp_path):
    """TDMPC's `predict_action_chunk` stacks its own observation queues (which `select_action` fills)
    and takes one observation, though its training window spans its horizon: the runner fills the
    queues from its own history, so K candidates are drawn at every trigger."""
    from lerobot.policies.tdmpc.configuration_tdmpc import TDMPCConfig

    cfg, _ = demo_dataset
    policy = TDMPCConfig(use_mpc=False, device="cpu", push_to_hub=False)  # MPC's planner is slow on a CPU
    tdmpc = save_untrained_policy(policy, cfg.dataset.repo_id, cfg.root, tmp_path / "tdmpc")
    out = tmp_path / "recovery"
    extra = ("--strategy=resample", "--selection=random", "--exploratory_steps=1", "--n_episodes=1")
    args = [a for a in augment_args(cfg, tdmpc, "", out, *extra) if not a.startswith("--critic.path")]
    result = run_cli("lerobot-resample", *args)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads((out / "meta" / SIDECAR).read_text())["summary"]
    assert summary["triggers"] > 0 and summary["candidates"] == 3 * summary["triggers"]
    assert LeRobotDataset("local/recovery", root=out).meta.total_episodes == summary["kept"] > 0
    # train-critic's samples come through the same path: its queues filled, one observation read
    # (TDMPC's training window, 6 steps with future ones, is not the history a prediction reads).
    samples, columns = draw_policy_samples(cfg.dataset.repo_id, cfg.root, tdmpc, SampleSpec(2, 1))
    assert samples.shape == (len(columns["action"]), 2, 1, 4) and torch.isfinite(samples).all()


@pytest.mark.parametrize("strategy", ["naive", "random"])
def test_baseline_strategies_write_their_episodes(
    demo_dataset, tiny_diffusion, critic_path, tmp_path, strategy
):
    cfg, _ = demo_dataset
    out = tmp_path / strategy
    result = run_cli(
        "lerobot-resample",
        *augment_args(cfg, tiny_diffusion, critic_path, out, "--n_episodes=2", f"--strategy={strategy}"),
    )
    assert result.returncode == 0, result.stderr[-3000:]
    episodes = json.loads((out / "meta" / SIDECAR).read_text())["episodes"]
    assert episodes and all(e["strategy"] == strategy for e in episodes)
    if strategy == "naive":  # whole plain rollouts, from reset to the 60-step time limit
        assert [e["trigger_step"] for e in episodes] == [None, None] and all(
            e["length"] == 60 for e in episodes
        )
    else:  # random exploratory actions at the same kind of trigger, then the policy
        assert all(e["trigger_step"] >= 2 and e["length"] >= 8 for e in episodes)


def test_failure_targeted_sources_start_where_the_base_failed_its_probe(
    demo_dataset, tiny_diffusion, critic_path, tmp_path
):
    """`--source=failures` probes the base on the augment seed range and branches only along rollouts
    from the seeds whose probe failed (a two-step policy fails them all: the range's first seeds)."""
    cfg, _ = demo_dataset
    out = tmp_path / "targeted"
    flags = ["--n_episodes=2", "--source=failures", "--probe_episodes=3", "--seed=500"]
    result = run_cli("lerobot-resample", *augment_args(cfg, tiny_diffusion, critic_path, out, *flags))
    assert result.returncode == 0, result.stderr[-3000:]
    assert "the base failed from 3 of 3 probed initial states; 2 source rollouts" in result.stderr
    sidecar = json.loads((out / "meta" / SIDECAR).read_text())
    assert sidecar["source_seeds"] == [500, 501]
    assert {e["seed"] for e in sidecar["episodes"]} <= {500, 501} and sidecar["episodes"]
    refused = run_cli(
        "lerobot-resample",
        *augment_args(cfg, tiny_diffusion, critic_path, tmp_path / "r", *flags, "--ray.num_workers=2"),
    )
    assert refused.returncode == 2 and "--source=failures probes one task's base rollouts" in refused.stderr


def test_branches_shorter_than_min_episode_frames_are_not_kept(
    demo_dataset, tiny_diffusion, critic_path, tmp_path
):
    cfg, _ = demo_dataset
    out = tmp_path / "out"
    # Triggers fire at step 2 and, after the 20-step cooldown, near step 23: only the first
    # leaves 45 steps to the 60-step limit.
    result = run_cli(
        "lerobot-resample",
        *augment_args(cfg, tiny_diffusion, critic_path, out, "--n_episodes=2", "--min_episode_frames=45"),
    )
    assert result.returncode == 0, result.stderr[-3000:]
    sidecar = json.loads((out / "meta" / SIDECAR).read_text())
    assert sidecar["episodes"] and all(e["length"] >= 45 for e in sidecar["episodes"])
    assert sidecar["summary"]["rejected_short"] > 0 and "rejected as too short" in result.stdout


def test_dropped_exploratory_frames_leave_each_branch_from_where_the_deviation_led(
    recovery, demo_dataset, tiny_diffusion, critic_path, tmp_path
):
    drop_root, _ = recovery  # the default, --exploratory_frames=drop
    cfg, _ = demo_dataset
    keep_root = tmp_path / "keep"
    result = run_cli(
        "lerobot-resample",
        *augment_args(
            cfg, tiny_diffusion, critic_path, keep_root, "--n_episodes=3", "--exploratory_frames=keep"
        ),
    )
    assert result.returncode == 0, result.stderr[-3000:]
    keep_prov, drop_prov = (
        json.loads((r / "meta" / SIDECAR).read_text())["episodes"] for r in (keep_root, drop_root)
    )
    # Same seeds, same candidates, same choice: only what is stored differs.
    assert [(p["seed"], p["trigger_step"], p["candidate"]) for p in drop_prov] == [
        (p["seed"], p["trigger_step"], p["candidate"]) for p in keep_prov
    ]
    h_e = 4  # FAST_AUGMENT's --exploratory_steps
    assert {p["first_step"] for p in keep_prov} == {0} and {p["first_step"] for p in drop_prov} == {h_e}
    keep, drop = _data(keep_root), _data(drop_root)
    for e, prov in enumerate(drop_prov):
        kept, dropped = keep[keep.episode_index == e], drop[drop.episode_index == e]
        assert len(dropped) == prov["length"] == len(kept) - h_e
        for key in ("observation.state", "observation.environment_state", "action"):
            np.testing.assert_array_equal(
                np.stack(dropped[key].to_numpy()), np.stack(kept[key].to_numpy())[h_e:]
            )


def test_the_shortest_kept_episode_is_what_the_policy_can_train_on(recovery, tiny_diffusion):
    out, result = recovery
    summary = json.loads((out / "meta" / SIDECAR).read_text())["summary"]
    drop_n_last = PreTrainedConfig.from_pretrained(tiny_diffusion).drop_n_last_frames
    assert summary["min_episode_frames"] == drop_n_last + 1 == min_trainable_frames(DiffusionConfig())
    assert f"rejected as too short (< {drop_n_last + 1} frames)" in result.stdout
    assert min_trainable_frames(ACTConfig()) == 1  # ACT's sampler drops no frame


def test_a_min_episode_length_with_nothing_to_train_on_is_refused(
    demo_dataset, tiny_diffusion, critic_path, tmp_path
):
    cfg, _ = demo_dataset
    env = MetaworldStateEnvConfig(task="pick-place-v3")
    aug = dataclasses.replace(
        _config(cfg, tiny_diffusion, critic_path, tmp_path / "out", env), min_episode_frames=3
    )
    with pytest.raises(
        ValueError, match="--min_episode_frames=3 keeps episodes in which the diffusion"
    ) as refused:
        aug.validate()
    assert "drop_n_last_frames=7" in str(refused.value) and "--min_episode_frames>=8" in str(refused.value)
    dataclasses.replace(aug, min_episode_frames=8).validate()  # the least that trains is accepted


def test_augment_that_keeps_nothing_says_so_without_a_traceback(
    demo_dataset, tiny_diffusion, critic_path, tmp_path
):
    cfg, _ = demo_dataset
    args = [
        a
        for a in augment_args(cfg, tiny_diffusion, critic_path, tmp_path / "out", "--n_episodes=1")
        if a != "--require_success=false"
    ]
    result = run_cli("lerobot-resample", *args)  # a policy trained for 6 steps never succeeds
    assert result.returncode == 1
    assert "No recovery episode was kept" in result.stderr and "Traceback" not in result.stderr
    assert "--require_success=false" in result.stderr  # the way out it has not tried yet
    assert not (tmp_path / "out").exists() and not work_dir(tmp_path / "out").exists()
    # It left nothing that blocks a retry with other settings (no "interrupted run" refusal).
    retry = run_cli("lerobot-resample", *args, "--require_success=false")
    assert retry.returncode == 0, retry.stderr[-3000:]
    assert (tmp_path / "out" / "meta" / "info.json").is_file()


def _expert_actions(task: str, data: pd.DataFrame) -> np.ndarray:
    """Meta-World's scripted expert at each stored frame's observation, clipped as `collect` clips."""
    expert = scripted_expert(task)
    state = np.stack(data["observation.state"].to_numpy())
    env_state = np.stack(data["observation.environment_state"].to_numpy())
    return np.clip([expert.get_action(join_obs(s, e)) for s, e in zip(state, env_state, strict=True)], -1, 1)


def test_expert_relabelling_labels_every_frame_with_the_expert_at_that_state(
    recovery, demo_dataset, tiny_diffusion, critic_path, tmp_path
):
    """DAgger's labels: the states the policy reached, the actions the scripted expert takes there."""
    plain_root, _ = recovery
    cfg, _ = demo_dataset
    out = tmp_path / "relabelled"
    result = run_cli(
        "lerobot-resample",
        *augment_args(cfg, tiny_diffusion, critic_path, out, "--n_episodes=3", "--relabel=expert"),
    )
    assert result.returncode == 0, result.stderr[-3000:]
    data, plain = _data(out), _data(plain_root)
    labels = np.stack(data["action"].to_numpy())
    np.testing.assert_allclose(labels, _expert_actions("pick-place-v3", data), atol=1e-6)
    # Same seeds and selection as without relabelling: the same states, other labels.
    np.testing.assert_array_equal(
        np.stack(data["observation.state"].to_numpy()), np.stack(plain["observation.state"].to_numpy())
    )
    executed = np.stack(plain["action"].to_numpy())
    assert not np.allclose(labels, executed, atol=1e-3)  # negative control: the policy's actions differ
    episodes = json.loads((out / "meta" / SIDECAR).read_text())["episodes"]
    for e, prov in enumerate(episodes):
        assert prov["labellers"] == [["expert", prov["length"]]]
        rows = (data.episode_index == e).to_numpy()
        want = np.linalg.norm(labels[rows] - executed[rows], axis=1).mean()
        assert prov["label_disagreement"] == pytest.approx(want, rel=1e-5) and want > 0
    plain_prov = json.loads((plain_root / "meta" / SIDECAR).read_text())["episodes"]
    assert all(p["labellers"] == [["policy", p["length"]]] for p in plain_prov)  # exploratory frames dropped


def test_expert_driver_continues_each_branch_from_the_deviated_state(
    recovery, demo_dataset, tiny_diffusion, critic_path, tmp_path
):
    plain_root, _ = recovery
    cfg, _ = demo_dataset
    h_e = 4  # FAST_AUGMENT's --exploratory_steps
    runs = {}
    for frames in ("drop", "keep"):
        out = tmp_path / frames
        result = run_cli(
            "lerobot-resample",
            *augment_args(
                cfg,
                tiny_diffusion,
                critic_path,
                out,
                "--n_episodes=3",
                "--recovery_driver=expert",
                f"--exploratory_frames={frames}",
            ),
        )
        assert result.returncode == 0, result.stderr[-3000:]
        runs[frames] = (_data(out), json.loads((out / "meta" / SIDECAR).read_text())["episodes"])
    plain, plain_prov = _data(plain_root), json.loads((plain_root / "meta" / SIDECAR).read_text())["episodes"]
    (dropped, drop_prov), (kept, keep_prov) = runs["drop"], runs["keep"]

    def by_branch(provenance):  # episode index by (seed, trigger step, candidate)
        return {(p["seed"], p["trigger_step"], p["candidate"]): e for e, p in enumerate(provenance)}

    plain_at, keep_at = by_branch(plain_prov), by_branch(keep_prov)
    compared_plain = compared_keep = 0
    for e, prov in enumerate(drop_prov):
        assert prov["labellers"] == [["expert", prov["length"]]]
        episode = dropped[dropped.episode_index == e]
        actions = np.stack(episode["action"].to_numpy())
        np.testing.assert_allclose(actions, _expert_actions("pick-place-v3", episode), atol=1e-6)
        branch = (prov["seed"], prov["trigger_step"], prov["candidate"])
        if branch in plain_at:  # the same deviation: the policy's own recovery starts there too
            before = plain[plain.episode_index == plain_at[branch]]
            first = [
                np.asarray(x.iloc[0]) for x in (episode["observation.state"], before["observation.state"])
            ]
            np.testing.assert_allclose(first[0], first[1], atol=1e-6)
            policy_actions = np.stack(before["action"].to_numpy())
            n = min(len(actions), len(policy_actions))
            assert not np.allclose(actions[:n], policy_actions[:n], atol=1e-3)  # not the policy's recovery
            compared_plain += 1
        if branch in keep_at:  # kept frames: the replayed exploratory segment ends where this starts
            record = keep_prov[keep_at[branch]]
            assert record["labellers"] == [["exploration", h_e], ["expert", record["length"] - h_e]]
            whole = kept[kept.episode_index == keep_at[branch]]
            np.testing.assert_allclose(
                np.stack(whole["observation.state"].to_numpy())[h_e:],
                np.stack(episode["observation.state"].to_numpy()),
                atol=1e-6,
            )
            compared_keep += 1
    # The triggers are the main rollout's, so most branches are the same ones in all three runs
    # (a driven branch can end sooner, fail the length check and leave the choice to the next one).
    assert compared_plain >= 1 and compared_keep >= 1


def test_a_labeller_the_env_cannot_serve_is_refused_before_any_rollout(demo_dataset, tmp_path):
    cfg, _ = demo_dataset
    out = tmp_path / "out"
    args = [a for a in augment_args(cfg, tmp_path / "p", tmp_path / "c", out) if not a.startswith("--env.")]
    result = run_cli("lerobot-resample", *args, "--env.type=pusht", "--relabel=expert")
    assert result.returncode == 2, result.stderr[-3000:]
    assert "--relabel=expert: --env.type=pusht has no expert" in result.stderr
    assert not out.exists() and not work_dir(out).exists()
