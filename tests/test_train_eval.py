"""A real diffusion policy trained by `lerobot-train` on collected demos, evaluated by
`lerobot-eval --env.type=metaworld_state`: the plugin works inside LeRobot's own tools."""

import json

from .conftest import run_cli


def test_lerobot_train_then_lerobot_eval_on_metaworld_state(tiny_diffusion, tmp_path):
    checkpoint = tiny_diffusion
    train_config = json.loads((checkpoint / "train_config.json").read_text())
    assert train_config["steps"] == 6
    assert {"observation.state", "observation.environment_state"} <= set(
        train_config["policy"]["input_features"]
    )

    eval_dir = tmp_path / "eval"
    evaluation = run_cli(
        "lerobot-eval",
        f"--policy.path={checkpoint}",
        "--env.type=metaworld_state",
        "--env.task=pick-place-v3",
        "--env.episode_length=40",
        "--eval.n_episodes=2",
        "--eval.batch_size=1",
        "--policy.device=cpu",
        f"--output_dir={eval_dir}",
    )
    assert evaluation.returncode == 0, evaluation.stderr[-3000:]
    overall = json.loads((eval_dir / "eval_info.json").read_text())["overall"]
    assert overall["n_episodes"] == 2
    assert 0.0 <= overall["pc_success"] <= 100.0
