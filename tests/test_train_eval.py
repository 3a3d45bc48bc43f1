"""A real diffusion policy trained by `lerobot-train` on collected demos, evaluated by
`lerobot-eval --env.type=metaworld_state`: the plugin works inside LeRobot's own tools."""

import json

from .conftest import run_cli

SMALL_DIFFUSION = [
    "--policy.type=diffusion",
    "--policy.down_dims=[32,64,128]",
    "--policy.horizon=16",
    "--policy.n_action_steps=8",
    "--policy.noise_scheduler_type=DDIM",
    "--policy.num_inference_steps=5",
    "--policy.device=cpu",
    "--policy.push_to_hub=false",
]


def test_lerobot_train_then_lerobot_eval_on_metaworld_state(demo_dataset, tmp_path):
    cfg, _ = demo_dataset
    train_dir = tmp_path / "train"
    train = run_cli(
        "lerobot-train", f"--dataset.repo_id={cfg.dataset.repo_id}", f"--dataset.root={cfg.dataset.root}",
        *SMALL_DIFFUSION, "--batch_size=8", "--steps=6", "--save_freq=6", "--log_freq=3",
        "--num_workers=0", "--wandb.enable=false", "--env_eval_freq=0", f"--output_dir={train_dir}",
    )
    assert train.returncode == 0, train.stderr[-3000:]
    checkpoint = train_dir / "checkpoints" / "last" / "pretrained_model"
    train_config = json.loads((checkpoint / "train_config.json").read_text())
    assert train_config["steps"] == 6
    assert {"observation.state", "observation.environment_state"} <= set(train_config["policy"]["input_features"])

    eval_dir = tmp_path / "eval"
    evaluation = run_cli(
        "lerobot-eval", f"--policy.path={checkpoint}", "--env.type=metaworld_state",
        "--env.task=pick-place-v3", "--env.episode_length=40", "--eval.n_episodes=2", "--eval.batch_size=1",
        "--policy.device=cpu", f"--output_dir={eval_dir}",
    )
    assert evaluation.returncode == 0, evaluation.stderr[-3000:]
    overall = json.loads((eval_dir / "eval_info.json").read_text())["overall"]
    assert overall["n_episodes"] == 2
    assert 0.0 <= overall["pc_success"] <= 100.0
