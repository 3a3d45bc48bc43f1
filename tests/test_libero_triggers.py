"""The `libero` trigger preset on a scripted reach-and-grasp of every LIBERO-Spatial task (its own
file, so that pytest-xdist runs it beside the rest of the LIBERO tests)."""

import pytest
from lerobot.envs.configs import LiberoEnv

from lerobot_resample.algorithm.triggers import InteractionConfig
from lerobot_resample.branching import get_branching_backend
from lerobot_resample.calibration.trigger_points import scripted_episode_triggers, trigger_contact
from lerobot_resample.envs import make_single_env
from lerobot_resample.envs.experts import libero_reach_and_grasp

from .conftest import no_image_drawn


@pytest.mark.slow  # ten LIBERO scenes built and run
def test_the_libero_preset_fires_on_scripted_grasps_of_most_libero_spatial_tasks_and_not_on_the_way(
    cameras_render_black,
):
    """On every LIBERO-Spatial task, `libero_reach_and_grasp` (above the bowl's rim, down, close,
    lift) from init state 0, 80 steps: the preset fires, engaged by the gripper or the contact cue,
    in at least 8 of the 10 tasks; never in the reach's first 10 steps (the arm speeding toward the
    bowl, gripper open, nothing touched). The preset reads the robot state and the simulator's
    contacts, no image: the cameras render black."""
    trigger = InteractionConfig().resolved("libero")
    fired = {}
    for task_id in range(10):
        env_cfg = LiberoEnv(
            task="libero_spatial",
            task_ids=[task_id],
            observation_height=32,
            observation_width=32,
            episode_length=80,
        )
        env = make_single_env(env_cfg)
        result = scripted_episode_triggers(env, env_cfg, libero_reach_and_grasp(env), trigger, 0, 80)
        if task_id == 0:  # the contact cue follows the new simulation a hard reset builds
            cue = trigger_contact(trigger, env, "libero")
            before = cue.model
            obs, _ = env.reset(seed=1)
            assert no_image_drawn(obs)
            cue()
            assert (
                cue.model is not before
                and cue.model is get_branching_backend("libero").mujoco_handles(env)[0]
            )
        env.close()
        fired[task_id] = result.steps
        assert all(step >= 10 for step in result.steps), (task_id, result.steps)
        assert all(cues for cues in result.cues), (task_id, result.cues)  # engaged, not speed alone
    assert sum(bool(steps) for steps in fired.values()) >= 8, fired
