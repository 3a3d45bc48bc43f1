"""Pixels end to end: Meta-World with a rendered camera, an image diffusion policy, branching,
a recovery dataset with images, and `lerobot-train` fine-tuning on the mix."""

import json

import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset

from lerobot_resample.branching import get_branching_backend
from lerobot_resample.datasets.outputs import AUGMENT_SIDECAR as SIDECAR
from lerobot_resample.envs import MetaworldStateEnvConfig, make_single_env
from lerobot_resample.policies.support import POLICY_SUPPORT

from .conftest import FAST_AUGMENT, TWO_TRAINING_STEPS, image_policy_and_critic, run_cli
from .tiny_policies import keep_actions_small, tiny_policy_flags

PIXEL_ENV = [
    "--env.type=metaworld_state",
    "--env.task=pick-place-v3",
    "--env.cameras=[corner2]",
    "--env.image_size=64",
    "--env.episode_length=60",
]
IMAGE = "observation.images.corner2"


@pytest.mark.slow
def test_restored_render_equals_the_original_frame():
    env = make_single_env(MetaworldStateEnvConfig(task="pick-place-v3", cameras=["corner2", "topview"]))
    backend = get_branching_backend("metaworld_state")
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    for _ in range(15):
        obs, *_ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
    state = backend.snapshot(env)
    action = rng.uniform(-1, 1, 4).astype(np.float32)
    expected, *_ = env.step(action)
    for _ in range(10):  # elsewhere: the camera now sees another scene
        moved, *_ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
    assert not np.array_equal(moved["pixels"]["corner2"], expected["pixels"]["corner2"])
    backend.restore(env, state)
    replayed, *_ = env.step(action)
    for camera in ("corner2", "topview"):
        assert replayed["pixels"][camera].shape == (64, 64, 3) and replayed["pixels"][camera].std() > 0
        np.testing.assert_array_equal(replayed["pixels"][camera], expected["pixels"][camera])
    env.close()


@pytest.mark.slow
def test_check_env_compares_camera_images_bitwise():
    result = run_cli(
        "lerobot-resample",
        "check-env",
        *PIXEL_ENV,
        "--n_branch_points=3",
        "--replay_steps=10",
        "--max_branch_step=30",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "bitwise identical" in result.stdout


def test_unknown_camera_is_refused_with_the_list():
    with pytest.raises(ValueError, match=r"corner9.*corner2"):
        MetaworldStateEnvConfig(task="pick-place-v3", cameras=["corner9"])


@pytest.fixture(scope="module")
def pixel_chain(tmp_path_factory):
    """Camera demos stored as video (LeRobot's default for recorded data) -> image diffusion policy
    -> critic -> augment (-> mix): each a real command."""
    root = tmp_path_factory.mktemp("pixels")
    demos = root / "demos"
    result = run_cli(
        "lerobot-resample",
        "collect",
        *PIXEL_ENV,
        "--dataset.repo_id=local/pixel_demos",
        f"--dataset.root={demos}",
        "--dataset.num_episodes=3",
        "--dataset.video=true",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    policy, critic = image_policy_and_critic(root, "local/pixel_demos", demos)
    recovery = root / "recovery"
    result = run_cli(
        "lerobot-resample",
        "augment",
        "--dataset.repo_id=local/pixel_demos",
        f"--dataset.root={demos}",
        f"--policy.path={policy}",
        f"--critic.path={critic}",
        *PIXEL_ENV,
        "--output.repo_id=local/pixel_recovery",
        f"--output.root={recovery}",
        "--n_episodes=1",
        *FAST_AUGMENT,
        "--mix.ratio=0.3",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return root, demos, policy, recovery


def test_augment_on_pixels_records_the_camera_like_the_source(pixel_chain):
    _, demos, _, recovery = pixel_chain
    source = LeRobotDataset("local/pixel_demos", root=demos)
    rec = LeRobotDataset("local/pixel_recovery", root=recovery)
    assert source.meta.video_keys == [IMAGE]  # the demos' camera is video,
    assert rec.meta.features[IMAGE] == source.meta.features[IMAGE] and rec.meta.video_keys == [
        IMAGE
    ]  # so is theirs
    mix = LeRobotDataset("local/pixel_recovery_mix", root=recovery.parent / f"{recovery.name}_mix")
    assert mix.meta.video_keys == [IMAGE] and mix[mix.meta.total_frames - 1][IMAGE].shape == (3, 64, 64)
    episodes = json.loads((recovery / "meta" / SIDECAR).read_text())["episodes"]
    assert episodes and rec.meta.total_frames == sum(e["length"] for e in episodes)
    first, last = rec[0][IMAGE], rec[rec.meta.total_frames - 1][IMAGE]
    assert first.shape == (3, 64, 64) and first.std() > 0
    assert not np.array_equal(first.numpy(), last.numpy())  # the branch moves the arm in view


def test_lerobot_train_fine_tunes_on_the_pixel_mix(pixel_chain):
    root, _, policy, recovery = pixel_chain
    mix = recovery.parent / f"{recovery.name}_mix"
    assert LeRobotDataset("local/pixel_recovery_mix", root=mix).meta.video_keys == [IMAGE]
    result = run_cli(
        "lerobot-train",
        "--dataset.repo_id=local/pixel_recovery_mix",
        f"--dataset.root={mix}",
        f"--policy.path={policy}",
        *TWO_TRAINING_STEPS,
        f"--output_dir={root / 'finetune'}",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert (root / "finetune" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()


def test_lerobot_eval_runs_the_image_policy_on_the_rendered_env(pixel_chain, tmp_path):
    _, _, policy, _ = pixel_chain
    eval_dir = tmp_path / "eval"
    result = run_cli(
        "lerobot-eval",
        f"--policy.path={policy}",
        *PIXEL_ENV[:-1],
        "--env.episode_length=20",
        "--eval.n_episodes=1",
        "--eval.batch_size=1",
        "--policy.device=cpu",
        f"--output_dir={eval_dir}",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert json.loads((eval_dir / "eval_info.json").read_text())["overall"]["n_episodes"] == 1


@pytest.mark.parametrize("policy_type", ["vqbet", "smolvla"])
def test_a_policy_type_the_table_says_runs_trains_branches_mixes_and_fine_tunes(
    pixel_chain, tmp_path, policy_type
):
    """VQBeT reads its own queues; SmolVLA is a language-conditioned VLA built offline from a local
    tiny SmolVLM. Each: `lerobot-train`, `train-critic` (its samples), `augment` with K = 3 and a
    mix, `lerobot-train` fine-tuning on the mix."""
    assert POLICY_SUPPORT[policy_type].runs
    _, demos, _, _ = pixel_chain
    dataset = ["--dataset.repo_id=local/pixel_demos", f"--dataset.root={demos}"]
    train = [
        "--batch_size=8",
        "--log_freq=10",
        "--num_workers=0",
        "--wandb.enable=false",
        "--env_eval_freq=0",
    ]
    result = run_cli(
        "lerobot-train",
        *dataset,
        *tiny_policy_flags(policy_type, tmp_path),
        *train,
        f"--output_dir={tmp_path / 'base'}",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    policy = tmp_path / "base" / "checkpoints" / "last" / "pretrained_model"
    keep_actions_small(policy)
    result = run_cli(
        "lerobot-resample",
        "train-critic",
        *dataset,
        f"--policy.path={policy}",
        f"--output_dir={tmp_path / 'critic'}",
        "--steps=4",
        "--batch_size=32",
        "--holdout_episodes=1",
        "--critic.n_policy_samples=2",
        f"--cache_dir={tmp_path / 'cache'}",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    recovery = tmp_path / "recovery"
    result = run_cli(
        "lerobot-resample",
        "augment",
        *dataset,
        f"--policy.path={policy}",
        f"--critic.path={tmp_path / 'critic' / 'checkpoints' / 'last' / 'pretrained_model'}",
        *PIXEL_ENV,
        "--output.repo_id=local/recovery",
        f"--output.root={recovery}",
        "--n_episodes=1",
        *FAST_AUGMENT,
        "--mix.ratio=0.3",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    kept = json.loads((recovery / "meta" / SIDECAR).read_text())["episodes"]
    assert kept and all(len(e["candidate_scores"]) == 3 and e["selection"] == "critic" for e in kept), kept
    rec = LeRobotDataset("local/recovery", root=recovery)
    assert set(rec.meta.tasks.index) == set(LeRobotDataset("local/pixel_demos", root=demos).meta.tasks.index)
    mix = recovery.parent / "recovery_mix"
    result = run_cli(
        "lerobot-train",
        "--dataset.repo_id=local/recovery_mix",
        f"--dataset.root={mix}",
        f"--policy.path={policy}",
        *TWO_TRAINING_STEPS,
        f"--output_dir={tmp_path / 'finetune'}",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert (
        tmp_path / "finetune" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors"
    ).is_file()
