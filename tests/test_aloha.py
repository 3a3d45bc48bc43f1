"""ALOHA (gym_aloha on dm_control) branching: bitwise, camera images included."""

import pytest

from .conftest import run_cli


@pytest.mark.slow
def test_check_env_on_aloha_is_bitwise_including_the_camera_image():
    # gym_aloha renders three 480x640 cameras per step (~0.3 s on CPU): few, short replays.
    result = run_cli(
        "lerobot-resample",
        "check-env",
        "--env.type=aloha",
        "--env.task=AlohaTransferCube-v0",
        "--n_branch_points=2",
        "--replay_steps=3",
        "--max_branch_step=3",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "bitwise identical" in result.stdout and "max |obs diff| 0" in result.stdout
