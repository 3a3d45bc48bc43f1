"""Trigger cues on real Meta-World physics: contact with movable bodies, and where triggers fall."""

import numpy as np
import pytest

from lerobot_resample.algorithm.triggers import InteractionConfig, TriggerSchedule
from lerobot_resample.branching import get_branching_backend
from lerobot_resample.branching.contact import body_names, contact_cue
from lerobot_resample.envs.metaworld_state import MetaworldStateEnv, join_obs, scripted_expert


def _cue(env):
    return contact_cue(get_branching_backend("metaworld_state"), env, ["hand"], "metaworld_state")


def _touching(env) -> set[tuple[str, str]]:
    model, data = env.sim_env.model, env.sim_env.data
    names = body_names(model)
    return {
        (names[model.geom_bodyid[c.geom1]], names[model.geom_bodyid[c.geom2]])
        for c in data.contact[: data.ncon]
    }


def test_contact_cue_fires_on_the_object_and_not_in_free_space_or_on_the_table():
    env = MetaworldStateEnv("pick-place-v3")
    cue = _cue(env)
    obs, _ = env.reset(seed=0)
    assert not cue()  # the hand starts in free space above the puck
    expert = scripted_expert("pick-place-v3")
    contact_steps = []
    for t in range(60):
        obs, *_ = env.step(
            np.clip(expert.get_action(join_obs(obs["agent_pos"], obs["environment_state"])), -1, 1)
        )
        if cue():
            contact_steps.append(t)
            assert any("obj" in pair for pair in _touching(env))
    assert contact_steps, "the expert's grasp never touched the puck"
    # Negative control: fingers pressed on the table, away from the puck, are a MuJoCo contact
    # but not one with a movable body.
    env.reset(seed=0)
    for t in range(80):
        env.step(np.array([-1.0 if t < 25 else 0.0, 0.0, -1.0 if t >= 25 else 0.0, -1.0], np.float32))
    assert ("tablelink", "rightpad") in _touching(env) and not cue()


def _expert_triggers(task: str, **trigger) -> list[int]:
    env = MetaworldStateEnv(task)
    cfg = InteractionConfig(**trigger).resolved("metaworld_state")
    schedule, cue = TriggerSchedule(cfg), _cue(env)
    expert = scripted_expert(task)
    obs, _ = env.reset(seed=0)
    fired = []
    for t in range(500):
        if schedule(t, {"observation.state": obs["agent_pos"]}, cue() if cfg.contact_cue else None):
            fired.append((t, schedule.last_cues))
        obs, _, terminated, truncated, _ = env.step(
            np.clip(expert.get_action(join_obs(obs["agent_pos"], obs["environment_state"])), -1, 1)
        )
        if terminated or truncated:
            return fired
    return fired


def test_a_press_with_an_open_gripper_triggers_only_with_the_contact_cue():
    assert _expert_triggers("button-press-v3", contact_cue=False) == []  # the gripper never closes
    fired = _expert_triggers("button-press-v3")
    assert fired and all(cues == ["contact"] for _, cues in fired)


def _slow(x: float, gripper: float) -> dict:
    return {"observation.state": np.array([x, 0.0, 0.0, gripper])}


@pytest.mark.parametrize(
    "settings, gripper, contact, fires, cues",
    [
        ({}, 1.0, True, True, ["contact"]),
        ({}, 0.5, False, True, ["gripper"]),
        ({}, 0.5, True, True, ["gripper", "contact"]),
        ({}, 1.0, False, False, None),
        ({"contact_cue": False}, 1.0, True, False, None),
        ({"gripper_cue": False}, 0.5, False, False, None),
        ({"gripper_cue": False, "contact_cue": False}, 1.0, False, True, None),  # speed alone decides
    ],
)
def test_either_engagement_cue_counts_and_each_can_be_switched_off(settings, gripper, contact, fires, cues):
    cfg = InteractionConfig(min_step=0, cooldown=0, **settings).resolved("metaworld_state")
    schedule = TriggerSchedule(cfg)
    assert schedule(0, _slow(0.0, gripper), contact) == fires
    assert schedule.last_cues == cues


def test_contact_cue_needs_bodies_and_a_mujoco_simulation():
    with pytest.raises(ValueError, match="--trigger.contact_bodies"):
        InteractionConfig(
            contact_cue=True, ee_indices=[0], gripper_index=1, v0=1.0, observation_key="x"
        ).resolved("pusht")
    with pytest.raises(ValueError, match=r"--trigger.contact_bodies: \['paw'\] are not bodies"):
        contact_cue(
            get_branching_backend("metaworld_state"),
            MetaworldStateEnv("reach-v3"),
            ["paw"],
            "metaworld_state",
        )
    with pytest.raises(ValueError, match="--trigger.contact_cue=false"):
        contact_cue(get_branching_backend("pusht"), None, ["hand"], "pusht")
