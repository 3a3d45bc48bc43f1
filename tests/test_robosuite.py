"""The robosuite backend (what `--env.type=libero` branches with), on robosuite's own Lift task;
LIBERO's own scenes are in test_libero.py."""

from dataclasses import dataclass, field

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig

from lerobot_resample.branching import register_branching_backend
from lerobot_resample.branching.contact import contact_cue
from lerobot_resample.branching.exactness import check_env
from lerobot_resample.branching.robosuite import PHYSICS_STATE, RobosuiteBackend
from lerobot_resample.configs.check_env import CheckEnvConfig

suite = pytest.importorskip("robosuite")


class LiftEnv(gym.Env):
    """robosuite's Lift with a Panda arm under its default controller, as a gym env."""

    def __init__(self, horizon: int = 200):
        self._env = suite.make(
            "Lift",
            robots="Panda",
            has_renderer=False,
            has_offscreen_renderer=False,
            use_camera_obs=False,
            control_freq=20,
            horizon=horizon,
        )
        low, high = self._env.action_spec
        self.action_space = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32))
        self.observation_space = gym.spaces.Dict(
            {
                "agent_pos": gym.spaces.Box(-np.inf, np.inf, (32,), np.float64),
                "environment_state": gym.spaces.Box(-np.inf, np.inf, (10,), np.float64),
            }
        )

    def _obs(self, raw):
        return {"agent_pos": raw["robot0_proprio-state"], "environment_state": raw["object-state"]}

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            np.random.seed(seed)  # robosuite places objects with NumPy's global RNG
        return self._obs(self._env.reset()), {"is_success": False}

    def step(self, action):
        raw, reward, done, _ = self._env.step(action)
        success = bool(self._env._check_success())
        return self._obs(raw), float(reward), success, bool(done), {"is_success": success}


@EnvConfig.register_subclass("test_robosuite_lift")
@dataclass
class LiftConfig(EnvConfig):
    task: str | None = "Lift"
    features: dict = field(
        default_factory=lambda: {
            "action": PolicyFeature(type=FeatureType.ACTION, shape=(8,)),  # 7 joint velocities, gripper
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(32,)),
            "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(10,)),
        }
    )

    @property
    def gym_kwargs(self) -> dict:
        return {}

    def create_envs(self, n_envs: int, use_async_envs: bool = False):
        return {"lift": {0: gym.vector.SyncVectorEnv([LiftEnv] * n_envs)}}


register_branching_backend("test_robosuite_lift")(RobosuiteBackend)


@EnvConfig.register_subclass("test_robosuite_lift_sim_state_only")
@dataclass
class SimStateOnlyConfig(LiftConfig):
    pass


@register_branching_backend("test_robosuite_lift_sim_state_only")
class SimStateOnlyBackend:
    """Negative control: LIBERO's documented `set_state` (robosuite's flattened time, qpos, qvel)
    and `forward`, nothing else."""

    def snapshot(self, env):
        return env.unwrapped._env.sim.get_state().flatten()

    def restore(self, env, state):
        sim = env.unwrapped._env.sim
        sim.set_state_from_flattened(state)
        sim.forward()


def test_robosuite_branching_is_bitwise_across_hard_resets_too():
    # In-episode restores, and restores across a hard reset that compiled a new model (Lift
    # draws a new cube size: mass, inertia and geometry differ).
    report = check_env(
        CheckEnvConfig(env=LiftConfig(), n_branch_points=20, replay_steps=20, max_branch_step=40)
    )
    assert report.exact, report.mismatches[:3]
    assert report.restores == 40 and report.replayed_steps == 800


def test_a_snapshot_holds_its_model_without_copying_it_and_a_restore_after_a_reset_writes_it_back():
    env = LiftEnv()
    env.reset(seed=0)
    backend = RobosuiteBackend()
    state = backend.snapshot(env)
    first = env._env.sim.model._model
    assert state.model is first  # no copy of the model's arrays (LIBERO: 269 MB)
    env.reset(seed=1)  # a hard reset: a new model, with another cube size
    second = env._env.sim.model._model
    assert second is not first and not np.array_equal(second.geom_size, first.geom_size)
    backend.restore(env, state)
    assert env._env.sim.model._model is second
    np.testing.assert_array_equal(second.geom_size, first.geom_size)
    np.testing.assert_array_equal(second.body_mass, first.body_mass)


def test_libero_style_sim_state_restore_alone_is_not_exact():
    report = check_env(
        CheckEnvConfig(env=SimStateOnlyConfig(), n_branch_points=5, replay_steps=30, max_branch_step=60)
    )
    assert not report.exact


def test_the_integration_state_is_what_robosuite_get_state_leaves_out():
    env = LiftEnv()
    env.reset(seed=0)
    sim = env._env.sim
    full = mujoco.mj_stateSize(sim.model._model, PHYSICS_STATE)
    assert full > len(sim.get_state().flatten())  # warm start, actuator state and controls on top


def _teleport(model, data, body: str, to: str) -> None:
    """Move a free body onto another body's position, and recompute the contacts."""
    qpos = model.jnt_qposadr[model.body_jntadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)]]
    data.qpos[qpos : qpos + 3] = data.xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, to)]
    mujoco.mj_forward(model, data)


def test_contact_cue_reads_the_robosuite_simulation():
    env = LiftEnv()
    env.reset(seed=0)
    backend = RobosuiteBackend()
    cue = contact_cue(backend, env, ["gripper0_right_gripper"], "test_robosuite_lift")
    assert not cue()  # the gripper starts in free space above the cube
    _teleport(*backend.mujoco_handles(env), "cube_main", "gripper0_finger_joint1_tip")
    assert cue()
