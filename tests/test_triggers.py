"""Trigger cues on real Meta-World physics: contact with movable bodies, and where triggers fall."""

import re
import shutil
from dataclasses import replace

import numpy as np
import pytest

from lerobot_resample.algorithm.triggers import InteractionConfig, TriggerSchedule
from lerobot_resample.branching import get_branching_backend
from lerobot_resample.branching.contact import body_names, contact_cue
from lerobot_resample.calibration.trigger_points import calibrated_threshold, replay_contacts
from lerobot_resample.datasets.outputs import COLLECT_SIDECAR
from lerobot_resample.envs import MetaworldStateEnvConfig
from lerobot_resample.envs.metaworld_state import MetaworldStateEnv, join_obs, scripted_expert

from .conftest import collect_demos, run_cli


def _cue(env):
    bodies = InteractionConfig().resolved("metaworld_state").contact_bodies
    return contact_cue(get_branching_backend("metaworld_state"), env, bodies, "metaworld_state")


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


@pytest.fixture(scope="module")
def button_demos(tmp_path_factory):
    """A real 3-episode button-press-v3 dataset written by `collect`: a press with an open gripper."""
    root = tmp_path_factory.mktemp("demos") / "button"
    collect_demos(root, "button-press-v3", "local/button", 3)
    return root


def _triggers_cli(root, *flags, task="button-press-v3"):
    return run_cli(
        "lerobot-resample",
        "triggers",
        "--env.type=metaworld_state",
        f"--env.task={task}",
        "--dataset.repo_id=local/button",
        f"--dataset.root={root}",
        *flags,
    )


def test_triggers_command_shows_where_each_cue_fires(button_demos):
    fixed = _triggers_cli(button_demos, "--trigger.calibrate=false")
    assert fixed.returncode == 0, fixed.stderr[-2000:]
    lines = fixed.stdout.strip().splitlines()
    assert lines[-1] == "triggers per episode: mean 1.00, episodes without any: 0 of 3"
    assert all(re.fullmatch(r"episode \d \(\d+ frames\): \d+ \[contact\]", line) for line in lines[:-1])
    # The old preset (gripper cue only) misses presses: only noise closes the gripper now and then.
    old = _triggers_cli(button_demos, "--trigger.calibrate=false", "--trigger.contact_cue=false")
    assert old.returncode == 0, old.stderr[-2000:]
    assert int(re.search(r"episodes without any: (\d) of 3", old.stdout).group(1)) >= 2
    # By default the threshold is calibrated on the same episodes first, and says so.
    calibrated = _triggers_cli(button_demos)
    assert calibrated.returncode == 0 and calibrated.stdout.startswith("trigger calibration: threshold ")
    assert calibrated.stdout.strip().endswith("episodes without any: 0 of 3")


def test_triggers_command_refuses_a_dataset_of_another_task_or_without_seeds(button_demos, tmp_path):
    other = _triggers_cli(button_demos, task="push-v3")
    assert (
        other.returncode == 2
        and "was collected with --env.type=metaworld_state --env.task=button-press-v3" in other.stderr
    )
    copy = tmp_path / "no_seeds"
    shutil.copytree(button_demos, copy)
    (copy / "meta" / COLLECT_SIDECAR).unlink()
    unseeded = _triggers_cli(copy)
    assert unseeded.returncode == 2 and "set --trigger.contact_cue=false" in unseeded.stderr
    assert "Traceback" not in other.stderr + unseeded.stderr
    # Without the contact cue, the recorded observations are enough.
    assert _triggers_cli(copy, "--trigger.contact_cue=false").returncode == 0


def test_a_replay_that_departs_from_the_recording_is_refused(button_demos):
    from lerobot.datasets import LeRobotDataset

    from lerobot_resample.datasets.frames import read_frame_columns

    env_cfg = MetaworldStateEnvConfig(task="button-press-v3")
    env = MetaworldStateEnv("button-press-v3")
    columns = read_frame_columns(
        LeRobotDataset("local/button", root=button_demos), ["observation.state", "action"]
    )
    rows = np.flatnonzero(columns["episode_index"] == 1)
    columns["observation.state"][rows[5], 0] += 0.01  # 1 cm off at frame 5 of episode 1
    with pytest.raises(ValueError, match="episode 1 .* diverged from the dataset at frame 5"):
        replay_contacts(env, env_cfg, _cue(env), columns, {0: 0, 1: 1, 2: 2}, "action")


def test_calibration_lowers_the_threshold_only_as_far_as_the_demos_need():
    cfg = InteractionConfig(threshold=0.5).resolved("metaworld_state")
    etas = [np.array([0.0, 0.9]), np.array([0.3, 0.1]), np.array([0.2]), np.array([0.0, 0.0])]
    assert calibrated_threshold(cfg, etas, 0.25) == 0.5  # one demo in four already triggers
    low = calibrated_threshold(cfg, etas, 0.5)
    assert low < 0.3 and low == pytest.approx(0.3) and sum(e.max() > low for e in etas) == 2
    assert calibrated_threshold(cfg, [np.zeros(3)] * 4, 0.5) is None  # the cues never engage


def test_calibration_is_reproducible_and_falls_back_to_speed_alone_without_interaction(button_demos):
    from lerobot_resample.calibration.trigger_points import dataset_triggers

    env_cfg = MetaworldStateEnvConfig(task="button-press-v3")
    env = MetaworldStateEnv("button-press-v3")
    cfg = InteractionConfig(threshold=0.99, calibrate=True).resolved("metaworld_state")
    runs = [
        dataset_triggers(cfg, env_cfg, env, _cue(env), "local/button", button_demos, True) for _ in range(2)
    ]
    (first, points, note), (second, _, _) = runs
    assert first.threshold == second.threshold < 0.99 and "3 of 3 demos hold a trigger point" in note
    assert all(p.steps for p in points)
    # No engagement cue at all (contact off, a gripper that never closes): speed alone decides.
    no_cues = replace(cfg, contact_cue=False)
    fallback, points, note = dataset_triggers(no_cues, env_cfg, env, None, "local/button", button_demos, True)
    assert not fallback.gripper_cue and "speed alone decides" in note and all(p.steps for p in points)


def test_the_preset_end_effector_includes_the_wrist_that_pushes_a_window():
    def contact_frames(bodies):
        env = MetaworldStateEnv("window-open-v3")
        cue = contact_cue(get_branching_backend("metaworld_state"), env, bodies, "metaworld_state")
        expert = scripted_expert("window-open-v3")
        obs, _ = env.reset(seed=0)
        frames = 0
        for _ in range(200):
            action = expert.get_action(join_obs(obs["agent_pos"], obs["environment_state"]))
            obs, _, terminated, _, _ = env.step(np.clip(action, -1, 1))
            frames += cue()
            if terminated:
                break
        return frames

    assert contact_frames(InteractionConfig().resolved("metaworld_state").contact_bodies) > 0
    assert contact_frames(["hand"]) == 0  # the fingers never touch the handle: the wrist does
