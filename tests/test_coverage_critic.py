import dataclasses
import json
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.datasets import LeRobotDatasetMetadata
from safetensors.torch import load_file, save_file

from lerobot_resample.configs.train_critic import TrainCriticConfig
from lerobot_resample.datasets.outputs import DatasetRef
from lerobot_resample.policies.coverage_critic import (
    CoverageCriticConfig,
    CoverageCriticPolicy,
    sample_cache as sample_cache_module,
)
from lerobot_resample.policies.coverage_critic.sample_cache import (
    SAMPLES_KEY,
    SampleSpec,
    build_or_load_cache,
    cache_key,
    load_policy_samples,
)

from .conftest import edited_checkpoint, lerobot_train


def _config(**overrides) -> CoverageCriticConfig:
    return CoverageCriticConfig(
        input_features={
            "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(2,)),
            "observation.environment_state": PolicyFeature(type=FeatureType.ENV, shape=(1,)),
        },
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(1,))},
        device="cpu",
        **overrides,
    )


def test_discovered_by_lerobot_in_a_fresh_process():
    code = textwrap.dedent(
        """
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import get_policy_class
        from lerobot.utils.import_utils import register_third_party_plugins
        register_third_party_plugins()
        print(PreTrainedConfig.get_choice_class("coverage_critic").__name__, get_policy_class("coverage_critic").__name__)
        """
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "CoverageCriticConfig CoverageCriticPolicy" in result.stdout


def test_loss_on_a_hand_built_batch_equals_the_formula(tmp_path):
    gamma, alpha = 0.5, 2.0
    cfg = _config(gamma=gamma, alpha=alpha, n_policy_samples=2, hidden_dims=(4,), bootstrap="policy")
    stats = {
        "observation.state": {"mean": torch.tensor([1.0, -1.0]), "std": torch.tensor([2.0, 0.5])},
        "observation.environment_state": {"mean": torch.tensor([0.5]), "std": torch.tensor([1.0])},
        "action": {"mean": torch.tensor([0.1]), "std": torch.tensor([0.2])},
    }
    torch.manual_seed(0)
    policy = CoverageCriticPolicy(cfg, dataset_stats=stats)
    policy.target_net[0].weight.data += 0.3  # make target and online nets differ
    # 5 demo frames in two episodes; M=2, L=1, A=1. The batch starts at frames 0 and 2 (s' is
    # the next frame) and 3, the last frame of episode 0 (terminal).
    samples = torch.randn(5, 2, 1, 1)
    state, env_state, actions = torch.randn(5, 2), torch.randn(5, 1), torch.randn(5, 1)
    save_file(
        {
            SAMPLES_KEY: samples,
            "demo.observation.state": state,
            "demo.observation.environment_state": env_state,
            "demo.action": actions,
            "demo.episode_index": torch.tensor([0, 0, 0, 0, 1]),
        },
        str(tmp_path / "cache.safetensors"),
    )
    policy.config.sample_cache = str(tmp_path / "cache.safetensors")
    index = torch.tensor([0, 2, 3])
    terminal = [False, False, True]
    batch = {"index": index}
    loss, info = policy.forward(batch)

    def C(net, s, e, a):  # noqa: N802 (the paper's C).
        # by hand: standardise, concatenate (env_state before state: sorted keys), MLP, bound
        x = torch.cat(
            [
                (e - 0.5) / (1.0 + 1e-6),
                (s - torch.tensor([1.0, -1.0])) / (torch.tensor([2.0, 0.5]) + 1e-6),
                (a - 0.1) / (0.2 + 1e-6),
            ]
        )
        return torch.sigmoid(net(x)).item() / (1 - gamma)

    expected = []
    for b in range(3):
        t = index[b].item()
        s, e, s2, e2 = state[t], env_state[t], state[t + 1], env_state[t + 1]
        c_sa = C(policy.net, s, e, actions[t])
        if terminal[b]:
            y = 1 + gamma * (1 / (1 - gamma))
        else:
            y = 1 + gamma * sum(C(policy.target_net, s2, e2, samples[t + 1, m, 0]) for m in range(2)) / 2
        c_pi = sum(C(policy.net, s, e, samples[t, m, 0]) for m in range(2)) / 2
        expected.append((c_sa - y) ** 2 + alpha * (c_pi - c_sa))
    assert loss.item() == pytest.approx(sum(expected) / 3, rel=1e-5)

    zero_cfg = _config(
        gamma=gamma,
        alpha=alpha,
        n_policy_samples=2,
        hidden_dims=(4,),
        terminal_value="zero",
        bootstrap="policy",
    )
    zero = CoverageCriticPolicy(zero_cfg, dataset_stats=stats)
    zero.load_state_dict(policy.state_dict())
    zero.config.sample_cache = policy.config.sample_cache
    c_last = C(policy.net, state[3], env_state[3], actions[3])
    c_pi_last = sum(C(policy.net, state[3], env_state[3], samples[3, m, 0]) for m in range(2)) / 2
    per_sample, _ = zero.forward(batch, reduction="none")
    assert per_sample[2].item() == pytest.approx((c_last - 1) ** 2 + alpha * (c_pi_last - c_last), rel=1e-5)

    # In-sample bootstrap: the target reads the demo's next action instead of the policy samples.
    in_sample_cfg = _config(
        gamma=gamma, alpha=alpha, n_policy_samples=2, hidden_dims=(4,), bootstrap="dataset"
    )
    in_sample = CoverageCriticPolicy(in_sample_cfg, dataset_stats=stats)
    in_sample.load_state_dict(policy.state_dict())
    in_sample.config.sample_cache = policy.config.sample_cache
    per_sample, _ = in_sample.forward(batch, reduction="none")
    for b in range(2):  # the non-terminal transitions
        t = index[b].item()
        c_sa = C(policy.net, state[t], env_state[t], actions[t])
        y = 1 + gamma * C(policy.target_net, state[t + 1], env_state[t + 1], actions[t + 1])
        c_pi = sum(C(policy.net, state[t], env_state[t], samples[t, m, 0]) for m in range(2)) / 2
        assert per_sample[b].item() == pytest.approx((c_sa - y) ** 2 + alpha * (c_pi - c_sa), rel=1e-5)
    assert per_sample[2].item() == pytest.approx(expected[2], rel=1e-5)  # terminal: unchanged


def test_uniform_samples_add_their_push_down_within_the_demo_action_range(tmp_path):
    gamma, alpha, n_uniform = 0.5, 2.0, 3
    actions = torch.tensor([[0.5, -1.0], [1.0, 0.0], [-0.5, 2.0], [0.0, 1.0]])
    save_file(
        {
            SAMPLES_KEY: torch.randn(4, 2, 1, 2),
            "demo.observation.state": torch.randn(4, 2),
            "demo.observation.environment_state": torch.randn(4, 1),
            "demo.action": actions,
            "demo.episode_index": torch.tensor([0, 0, 0, 0]),
        },
        str(tmp_path / "cache.safetensors"),
    )
    common = {
        "gamma": gamma,
        "alpha": alpha,
        "n_policy_samples": 2,
        "hidden_dims": (4,),
        "sample_cache": str(tmp_path / "cache.safetensors"),
    }
    cfg = _config(**common, uniform_samples=n_uniform)
    cfg.output_features["action"] = PolicyFeature(type=FeatureType.ACTION, shape=(2,))
    policy, plain = (
        CoverageCriticPolicy(cfg),
        CoverageCriticPolicy(dataclasses.replace(cfg, uniform_samples=0)),
    )
    plain.load_state_dict(policy.state_dict())
    index = torch.tensor([0, 1, 3])
    torch.manual_seed(7)
    loss, info = policy.forward({"index": index})
    torch.manual_seed(7)  # the uniform draw is the forward's only random operation
    low, high = actions.amin(0), actions.amax(0)  # (-0.5, -1.0), (1.0, 2.0)
    uniform = low + (high - low) * torch.rand(3, n_uniform, 1, 2)
    state = {k: v[index] for k, v in policy._demo.observation.items()}
    by_hand = alpha * policy._value(policy.net, state, uniform).mean(-1)
    plain_loss, _ = plain.forward({"index": index})
    assert loss.item() == pytest.approx(plain_loss.item() + by_hand.mean().item(), rel=1e-5)
    assert info["c_uniform"] == pytest.approx(by_hand.mean().item() / alpha * (1 - gamma), rel=1e-5)


def test_coverage_is_bounded_and_polyak_moves_the_target(tmp_path):
    policy = CoverageCriticPolicy(_config(tau=0.5, hidden_dims=(8,)))
    obs = {"observation.state": torch.randn(4, 2) * 100, "observation.environment_state": torch.randn(4, 1)}
    c = policy.coverage(obs, torch.randn(4, 3, 1, 1) * 100)
    assert c.shape == (4, 3) and (c >= 0).all() and (c <= 1).all()
    before = policy.target_net[0].weight.clone()
    policy.net[0].weight.data += 1.0
    policy.update()
    torch.testing.assert_close(policy.target_net[0].weight, before + 0.5)


def test_save_load_round_trip_gives_identical_scores(tmp_path):
    stats = {"observation.state": {"mean": torch.ones(2), "std": 2 * torch.ones(2)}}
    policy = CoverageCriticPolicy(_config(hidden_dims=(16, 16)), dataset_stats=stats)
    policy.save_pretrained(tmp_path / "critic")
    loaded = CoverageCriticPolicy.from_pretrained(tmp_path / "critic")
    obs = {"observation.state": torch.randn(5, 2), "observation.environment_state": torch.randn(5, 1)}
    actions = torch.randn(5, 1)
    assert torch.equal(policy.coverage(obs, actions), loaded.coverage(obs, actions))
    assert loaded.config.type == "coverage_critic" and loaded.config.push_to_hub is False


@pytest.mark.parametrize(
    "overrides, flag",
    [
        ({"alpha": -1.0}, "--policy.alpha"),
        ({"gamma": 1.0}, "--policy.gamma"),
        ({"gamma": -0.1}, "--policy.gamma"),
        ({"n_policy_samples": 0}, "--policy.n_policy_samples"),
        ({"terminal_value": "one"}, "--policy.terminal_value"),
        ({"tau": 0.0}, "--policy.tau"),
        ({"uniform_samples": -1}, "--policy.uniform_samples"),
        ({"bootstrap": "greedy"}, "--policy.bootstrap"),
    ],
)
def test_bad_hyperparameters_are_refused_naming_the_flag(overrides, flag):
    with pytest.raises(ValueError, match=flag):
        _config(**overrides)


@pytest.fixture(scope="module")
def sample_cache(demo_dataset, tiny_diffusion, tmp_path_factory):
    cfg, _ = demo_dataset
    cache_dir = tmp_path_factory.mktemp("cache")
    spec = SampleSpec(n_samples=4, chunk_length=1)
    path = build_or_load_cache(cfg.dataset.repo_id, cfg.root, tiny_diffusion, spec, cache_dir)
    return cfg, spec, cache_dir, path


def test_cache_holds_m_distinct_samples_per_frame(sample_cache, demo_dataset):
    cfg, spec, _, path = sample_cache
    samples = load_policy_samples(path)
    assert samples.shape == (demo_dataset[1].frames, 4, 1, 4)
    assert torch.isfinite(samples).all()
    assert samples.std(dim=1).mean() > 0  # diffusion is stochastic: the M samples differ


def test_cache_is_reused_when_valid_and_rebuilt_when_corrupt_or_stale(sample_cache, tiny_diffusion, tmp_path):
    cfg, spec, cache_dir, path = sample_cache
    mtime = path.stat().st_mtime_ns
    assert build_or_load_cache(cfg.dataset.repo_id, cfg.root, tiny_diffusion, spec, cache_dir) == path
    assert path.stat().st_mtime_ns == mtime  # reused, not redrawn

    original = path.read_bytes()
    path.write_bytes(original[: len(original) // 2])  # truncated by a crash
    assert build_or_load_cache(cfg.dataset.repo_id, cfg.root, tiny_diffusion, spec, cache_dir) == path
    assert load_policy_samples(path).shape == load_file(str(path))[SAMPLES_KEY].shape
    assert path.stat().st_size == len(original)
    save_file({"x": torch.zeros(2)}, str(path))  # another program's safetensors file at its name
    assert build_or_load_cache(cfg.dataset.repo_id, cfg.root, tiny_diffusion, spec, cache_dir) == path
    assert path.stat().st_size == len(original)

    # Another policy checkpoint (other weights) or other settings: another key, never the old samples.
    other_policy = tmp_path / "policy"
    other_policy.mkdir()
    for f in tiny_diffusion.iterdir():
        (other_policy / f.name).write_bytes(f.read_bytes())
    weights = load_file(str(other_policy / "model.safetensors"))
    save_file({k: v + 0.01 for k, v in weights.items()}, str(other_policy / "model.safetensors"))
    assert cache_key(cfg.root, other_policy, spec) != cache_key(cfg.root, tiny_diffusion, spec)
    assert cache_key(cfg.root, tiny_diffusion, SampleSpec(8, 1)) != cache_key(cfg.root, tiny_diffusion, spec)


def test_a_bug_in_the_cache_check_keeps_its_traceback_not_a_silent_rebuild(
    sample_cache, tiny_diffusion, monkeypatch
):
    cfg, spec, cache_dir, path = sample_cache
    mtime = path.stat().st_mtime_ns

    def broken(*args, **kwargs):
        raise TypeError("a bug in the check")

    monkeypatch.setattr(sample_cache_module, "safe_open", broken)
    with pytest.raises(TypeError, match="a bug in the check"):
        build_or_load_cache(cfg.dataset.repo_id, cfg.root, tiny_diffusion, spec, cache_dir)
    assert path.stat().st_mtime_ns == mtime  # nothing rebuilt


def test_lerobot_train_trains_the_critic_from_a_cache(sample_cache, tmp_path):
    cfg, spec, _, path = sample_cache
    out = tmp_path / "critic"
    result = lerobot_train(
        cfg.dataset,
        out,
        "--policy.type=coverage_critic",
        f"--policy.sample_cache={path}",  # M and the chunk length are read from it, not repeated
        "--policy.device=cpu",
        steps=4,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    critic = CoverageCriticPolicy.from_pretrained(out / "checkpoints" / "last" / "pretrained_model")
    assert critic.config.sample_cache == str(path)
    assert (
        (critic.config.n_policy_samples, critic.config.chunk_length)
        == (spec.n_samples, spec.chunk_length)
        != (
            CoverageCriticConfig().n_policy_samples,
            CoverageCriticConfig().chunk_length,
        )
    )
    obs = {"observation.state": torch.zeros(2, 4), "observation.environment_state": torch.zeros(2, 35)}
    c = critic.coverage(obs, torch.zeros(2, 4))
    assert c.shape == (2,) and ((c >= 0) & (c <= 1)).all()


def test_train_critic_command_trains_and_reports(tiny_critic):
    out, result = tiny_critic
    assert "critic report on 2 held-out episodes" in result.stdout
    report = json.loads((out / "critic_report.json").read_text())
    assert report["episodes"] == [4, 5]
    for key in (
        "c_demo",
        "c_policy",
        "c_noisy",
        "c_random",
        "auroc_demo_vs_noisy",
        "paired_win_demo_vs_noisy",
    ):
        assert 0.0 <= report[key] <= 1.0
    assert (out / "coverage_separation.png").stat().st_size > 1000
    critic = CoverageCriticPolicy.from_pretrained(out / "checkpoints" / "last" / "pretrained_model")
    assert critic.config.n_policy_samples == 3
    # A pushed critic names no folder of this machine: its config.json forgets the sample cache,
    # which the run's own train_config.json keeps (the negative control: the path was there to forget).
    saved = (out / "checkpoints" / "last" / "pretrained_model" / "config.json").read_text()
    cache_dir = str(out.parent / "cache")
    assert json.loads(saved)["sample_cache"] is None and cache_dir not in saved
    assert cache_dir in (out / "checkpoints" / "last" / "pretrained_model" / "train_config.json").read_text()


def _critic_command(cfg, policy, out, *flags):
    from .conftest import run_cli

    return run_cli(
        "lerobot-resample",
        "train-critic",
        f"--dataset.repo_id={cfg.dataset.repo_id}",
        f"--dataset.root={cfg.root}",
        f"--policy.path={policy}",
        f"--output_dir={out}",
        "--steps=4",
        "--save_freq=2",
        "--batch_size=32",
        "--log_freq=1",
        "--holdout_episodes=2",
        "--critic.n_policy_samples=3",
        f"--cache_dir={out.parent / 'cache'}",
        *flags,
    )


def test_a_critic_cut_off_after_a_checkpoint_resumes_to_the_uninterrupted_critic(
    demo_dataset, tiny_diffusion, tmp_path
):
    cfg, _ = demo_dataset
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    result = _critic_command(cfg, tiny_diffusion, whole)
    assert result.returncode == 0, result.stderr[-3000:]
    assert sorted(p.name for p in (whole / "checkpoints").iterdir()) == ["000002", "000004", "last"]
    # A run cut off between its step-2 and step-4 saves: what it left is the step-2 checkpoint.
    shutil.copytree(whole, cut, symlinks=True)
    shutil.rmtree(cut / "checkpoints" / "000004")
    (cut / "checkpoints" / "last").unlink()
    (cut / "checkpoints" / "last").symlink_to("000002")
    for name in ("critic_report.json", "coverage_separation.png"):
        (cut / name).unlink()

    again = _critic_command(cfg, tiny_diffusion, cut)
    assert again.returncode == 2 and "--resume=true" in again.stderr  # never trained over
    other_seed = _critic_command(cfg, tiny_diffusion, cut, "--resume=true", "--seed=7")
    assert other_seed.returncode == 2 and "other --seed" in other_seed.stderr
    resumed = _critic_command(cfg, tiny_diffusion, cut, "--resume=true")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    logged_steps = [re.findall(r"step:(\d+) ", run.stdout + run.stderr) for run in (result, resumed)]
    assert logged_steps == [["1", "2", "3", "4"], ["3", "4"]]  # it continued, not trained afresh
    # LeRobot restores weights, optimiser, scheduler, random state and the data order: bitwise.
    weights = Path("checkpoints", "000004", "pretrained_model", "model.safetensors")
    assert (cut / weights).read_bytes() == (whole / weights).read_bytes()
    assert json.loads((cut / "critic_report.json").read_text()) == json.loads(
        (whole / "critic_report.json").read_text()
    )
    # Nothing to continue: refused, nothing made.
    fresh = _critic_command(cfg, tiny_diffusion, tmp_path / "never_ran", "--resume=true")
    assert fresh.returncode == 2 and "holds no checkpoint to continue" in fresh.stderr
    assert not (tmp_path / "never_ran").exists()


@pytest.mark.parametrize(
    "flag, message",
    [
        ("--critic.alpha=-1", "--critic.alpha must be finite and >= 0"),
        ("--critic.gamma=1.5", "--critic.gamma must be in [0, 1)"),
        ("--critic.uniform_samples=-2", "--critic.uniform_samples must be >= 0"),
    ],
)
def test_train_critic_cli_names_the_critic_flag_it_refuses(demo_dataset, tmp_path, flag, message):
    from .conftest import run_cli

    cfg, _ = demo_dataset
    result = run_cli(
        "lerobot-resample",
        "train-critic",
        f"--dataset.repo_id={cfg.dataset.repo_id}",
        f"--dataset.root={cfg.root}",
        f"--policy.path={tmp_path / 'no_policy'}",
        f"--output_dir={tmp_path / 'out'}",
        flag,
    )
    assert result.returncode == 2 and message in result.stderr and "--policy." not in result.stderr
    assert not (tmp_path / "out").exists()


def test_train_critic_refuses_a_folder_without_a_dataset(tmp_path):
    cfg = TrainCriticConfig(
        dataset=DatasetRef("local/x", "/nonexistent/ds"),
        base_policy_path=str(tmp_path / "policy"),
        output_dir=str(tmp_path / "out"),
    )
    with pytest.raises(ValueError, match="--dataset.root=/nonexistent/ds holds no LeRobotDataset"):
        cfg.validate()


def test_task_picks_the_episodes_of_one_task_for_training_and_the_report(tmp_path):
    from lerobot.datasets import LeRobotDataset

    features = {"observation.state": {"dtype": "float32", "shape": (2,), "names": None}}
    features["action"] = features["observation.state"]
    dataset = LeRobotDataset.create("local/two_tasks", fps=10, features=features, root=tmp_path / "ds")
    for episode, task in enumerate(["reach", "push", "reach", "push", "push"]):
        for _ in range(3):
            frame = {k: np.full(2, episode, np.float32) for k in features}
            dataset.add_frame({**frame, "task": task})
        dataset.save_episode()
    dataset.finalize()
    meta = LeRobotDatasetMetadata("local/two_tasks", root=tmp_path / "ds")
    cfg = TrainCriticConfig(dataset=DatasetRef("local/two_tasks", str(tmp_path / "ds")))
    assert cfg.episodes(meta) == [0, 1, 2, 3, 4]
    assert dataclasses.replace(cfg, task="push").episodes(meta) == [1, 3, 4]
    assert dataclasses.replace(cfg, task="reach").episodes(meta) == [0, 2]


def test_train_critic_refuses_a_task_the_dataset_does_not_hold_and_a_holdout_the_task_lacks(
    demo_dataset, tiny_diffusion, tmp_path
):
    from .conftest import run_cli

    cfg, _ = demo_dataset
    flags = [
        "lerobot-resample",
        "train-critic",
        f"--dataset.repo_id={cfg.dataset.repo_id}",
        f"--dataset.root={cfg.root}",
        f"--policy.path={tiny_diffusion}",
        f"--output_dir={tmp_path / 'out'}",
    ]
    result = run_cli(*flags, "--task=stack the blocks")
    assert (
        result.returncode == 2 and "--task='stack the blocks' is none of the dataset's tasks" in result.stderr
    )
    task = LeRobotDatasetMetadata(cfg.dataset.repo_id, root=cfg.root).tasks.index[0]
    result = run_cli(*flags, f"--task={task}", "--holdout_episodes=6")
    assert (
        result.returncode == 2
        and f"--holdout_episodes must be in [0, 6) for --task='{task}'" in result.stderr
    )
    assert not (tmp_path / "out").exists()


def test_by_progress_bins_each_episode_from_its_first_to_its_last_frame():
    from lerobot_resample.policies.coverage_critic.report import by_progress

    # Two episodes of 5 and 10 frames whose value is their own progress t / n.
    episode = np.array([0] * 5 + [1] * 10)
    values = np.concatenate([np.arange(5) / 5, np.arange(10) / 10])
    profile = by_progress(values, episode, bins=5)
    np.testing.assert_allclose(
        profile,
        [
            (0 + 0 + 0.1) / 3,
            (0.2 + 0.2 + 0.3) / 3,
            (0.4 + 0.4 + 0.5) / 3,
            (0.6 + 0.6 + 0.7) / 3,
            (0.8 + 0.8 + 0.9) / 3,
        ],
    )
    sparse = by_progress(np.ones(3), np.zeros(3, int))  # progress 0, 1/3, 2/3: bins 2 and 4 stay empty
    assert sparse[0] == sparse[1] == sparse[3] == 1 and np.isnan(sparse[2]) and np.isnan(sparse[4])


def test_auroc_matches_pairwise_definition():
    from lerobot_resample.policies.coverage_critic.report import auroc

    pos, neg = np.array([0.9, 0.8, 0.5, 0.5]), np.array([0.5, 0.1, 0.85])
    pairwise = np.mean([(p > n) + 0.5 * (p == n) for p in pos for n in neg])
    assert auroc(pos, neg) == pytest.approx(pairwise)


def _add_camera(config):
    config["input_features"]["observation.images.top"] = {"type": "VISUAL", "shape": [3, 64, 64]}


def _widen_action(config):
    config["output_features"]["action"]["shape"] = [7]


@pytest.mark.parametrize(
    "edit, message",
    [
        (_add_camera, "expects input features ['observation.images.top'] that the dataset lacks"),
        (_widen_action, "acts in 7 dimensions, the dataset's `action` has 4"),
    ],
)
def test_train_critic_refuses_a_base_policy_that_does_not_fit_the_dataset(
    demo_dataset, tiny_diffusion, tmp_path, edit, message
):
    cfg, _ = demo_dataset
    policy = edited_checkpoint(tiny_diffusion, tmp_path / "policy", edit)
    critic_cfg = TrainCriticConfig(
        dataset=DatasetRef(cfg.dataset.repo_id, str(cfg.root)),
        base_policy_path=str(policy),
        output_dir=str(tmp_path / "out"),
        cache_dir=str(tmp_path / "cache"),
    )
    with pytest.raises(ValueError, match=re.escape(message)) as refused:
        critic_cfg.validate()
    assert f"--policy.path={policy}" in str(refused.value)
    assert not (tmp_path / "out").exists() and not (tmp_path / "cache").exists()


def test_demo_transitions_follow_episode_boundaries():
    from lerobot_resample.algorithm.transitions import chunk_indices, next_indices

    episodes = np.array([0, 0, 0, 1, 1])
    np.testing.assert_array_equal(chunk_indices(episodes, 2), [[0, 1], [1, 2], [2, 2], [3, 4], [4, 4]])
    nxt, terminal = next_indices(episodes, 2)
    np.testing.assert_array_equal(nxt, [2, 1, 2, 3, 4])
    np.testing.assert_array_equal(terminal, [False, True, True, True, True])


def test_cache_stores_the_demo_columns_it_was_drawn_on(sample_cache):
    from lerobot.datasets import LeRobotDataset

    from lerobot_resample.policies.coverage_critic.sample_cache import load_cache

    cfg, _, _, path = sample_cache
    samples, columns = load_cache(path)
    dataset = LeRobotDataset(cfg.dataset.repo_id, root=cfg.root)
    for i in (0, len(dataset) // 2, len(dataset) - 1):
        item = dataset[i]
        for key in ("observation.state", "observation.environment_state", "action", "episode_index"):
            torch.testing.assert_close(columns[key][i], item[key].to(columns[key].dtype))
    assert len(samples) == len(dataset)


def test_coverage_along_rollouts_profiles_succeeded_and_failed_rollouts_apart():
    from lerobot_resample.algorithm.transitions import chunk_indices
    from lerobot_resample.policies.coverage_critic.report import by_progress, coverage_along_rollouts

    torch.manual_seed(0)
    critic = CoverageCriticPolicy(_config(hidden_dims=(8,), chunk_length=2))
    critic.eval()
    rng = np.random.default_rng(0)
    episode = np.array([0] * 6 + [1] * 4 + [2] * 5)
    rollouts = {
        "observation.state": rng.normal(size=(15, 2)).astype(np.float32),
        "observation.environment_state": rng.normal(size=(15, 1)).astype(np.float32),
        "action": rng.normal(size=(15, 1)).astype(np.float32),
        "episode_index": episode,
    }
    # Batches of 4 frames cut across episodes; chunks must still end at each episode's last frame.
    along = coverage_along_rollouts(critic, rollouts, {0: True, 1: False, 2: True}, batch=4)
    obs = {k: torch.from_numpy(rollouts[k]) for k in critic.observation_keys}
    with torch.inference_mode():
        c = critic.coverage(obs, torch.from_numpy(rollouts["action"][chunk_indices(episode, 2)])).numpy()
    succeeded = np.isin(episode, [0, 2])
    np.testing.assert_allclose(along["succeeded"], by_progress(c[succeeded], episode[succeeded]), rtol=1e-6)
    np.testing.assert_allclose(along["failed"], by_progress(c[~succeeded], episode[~succeeded]), rtol=1e-6)
    assert not np.allclose(along["succeeded"], along["failed"])
    assert coverage_along_rollouts(critic, rollouts, dict.fromkeys(range(3), True))["failed"] is None
