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


@pytest.mark.slow
def test_contact_cue_reads_the_dm_control_physics():
    import mujoco
    from lerobot.envs.configs import AlohaEnv

    from lerobot_resample.branching import get_branching_backend
    from lerobot_resample.branching.contact import contact_cue
    from lerobot_resample.envs import make_single_env

    env = make_single_env(AlohaEnv(task="AlohaTransferCube-v0"))
    env.reset(seed=0)
    backend = get_branching_backend("aloha")
    grippers = ["vx300s_left/gripper_link", "vx300s_right/gripper_link"]
    cue = contact_cue(backend, env, grippers, "aloha")
    assert not cue()  # both grippers start above the table, away from the cube
    model, data = backend.mujoco_handles(env)
    box = model.jnt_qposadr[model.body_jntadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "box")]]
    finger = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "vx300s_left/left_finger_link")
    data.qpos[box : box + 3] = data.xpos[finger]
    mujoco.mj_forward(model, data)
    assert cue()
