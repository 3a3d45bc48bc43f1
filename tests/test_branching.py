from dataclasses import dataclass

import mujoco
import numpy as np
import pytest
from lerobot.envs.configs import EnvConfig

from lerobot_resample.branching import (
    NoBranchingBackendError,
    get_branching_backend,
    register_branching_backend,
)
from lerobot_resample.branching.exactness import check_env
from lerobot_resample.branching.metaworld import PHYSICS_STATE
from lerobot_resample.branching.plain import mujoco_arrays
from lerobot_resample.configs.check_env import CheckEnvConfig
from lerobot_resample.envs import MetaworldStateEnvConfig, make_single_env
from lerobot_resample.envs.experts import make_scripted_expert

from .conftest import run_cli


def _rollout(env, expert, obs, steps, rng):
    record = []
    for _ in range(steps):
        action = np.clip(expert(obs) + rng.normal(0, 0.3, 4), -1, 1).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        record.append((action, obs, reward, terminated, info))
    return obs, record


@pytest.mark.parametrize("task", ["pick-place-v3", "door-open-v3", "assembly-v3", "sweep-v3"])
def test_restore_then_replay_is_bitwise_across_a_reset(task):
    cfg = MetaworldStateEnvConfig(task=task)
    env, expert, backend = make_single_env(cfg), make_scripted_expert(cfg), get_branching_backend(cfg.type)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    obs, _ = _rollout(env, expert, obs, 30, rng)
    state = backend.snapshot(env)
    _, expected = _rollout(env, expert, obs, 60, rng)

    env.reset(seed=99)  # contaminate: another episode, other object placement
    _rollout(env, expert, env.reset(seed=99)[0], 10, rng)
    backend.restore(env, state)
    for action, want_obs, want_reward, want_terminated, want_info in expected:
        got_obs, got_reward, got_terminated, _, got_info = env.step(action)
        for key in want_obs:
            assert np.array_equal(want_obs[key], got_obs[key])
        assert got_reward == want_reward and got_terminated == want_terminated and got_info == want_info


def test_restore_keeps_live_views_into_mujoco_memory():
    cfg = MetaworldStateEnvConfig(task="pick-place-v3")
    env, backend = make_single_env(cfg), get_branching_backend(cfg.type)
    env.reset(seed=0)
    sim = env.unwrapped.sim_env
    arrays = mujoco_arrays(sim)
    assert any(np.shares_memory(sim.init_left_pad, a) for a in arrays)
    state = backend.snapshot(env)
    env.step(np.ones(4, dtype=np.float32))
    backend.restore(env, state)
    assert any(np.shares_memory(sim.init_left_pad, a) for a in arrays)


def test_env_type_without_backend_is_refused_with_its_name():
    # LeRobot's own (pixel) Meta-World env type: installed, but no backend.
    with pytest.raises(
        NoBranchingBackendError, match=r"--env.type=metaworld has no simulator branching backend"
    ):
        get_branching_backend("metaworld")
    result = run_cli("lerobot-resample", "check-env", "--env.type=metaworld")
    assert result.returncode == 2
    assert "--env.type=metaworld has no simulator branching backend" in result.stderr


@EnvConfig.register_subclass("test_metaworld_physics_only")
@dataclass
class PhysicsOnlyConfig(MetaworldStateEnvConfig):
    pass


@register_branching_backend("test_metaworld_physics_only")
class PhysicsOnlyBackend:
    """Negative control: restores MuJoCo's state but not the env's Python bookkeeping."""

    def snapshot(self, env):
        sim = env.unwrapped.sim_env
        state = np.empty(mujoco.mj_stateSize(sim.model, PHYSICS_STATE))
        mujoco.mj_getState(sim.model, sim.data, state, PHYSICS_STATE)
        return state

    def restore(self, env, state):
        sim = env.unwrapped.sim_env
        mujoco.mj_setState(sim.model, sim.data, state, PHYSICS_STATE)


def test_check_env_catches_an_incomplete_backend():
    report = check_env(CheckEnvConfig(env=PhysicsOnlyConfig(task="pick-place-v3"), n_branch_points=3))
    assert not report.exact
    assert any("observation" in m for m in report.mismatches)


def test_check_env_reports_exact_and_cheap_branching():
    report = check_env(CheckEnvConfig(env=MetaworldStateEnvConfig(task="push-v3"), n_branch_points=5))
    assert report.exact and report.restores == 10 and report.replayed_steps > 100
    assert report.max_abs_obs_diff == 0.0
    assert report.snapshot_s > 0 and report.restore_s > 0 and report.step_s > 0


def test_check_env_cli_exits_zero_and_prints_the_verdict():
    result = run_cli(
        "lerobot-resample",
        "check-env",
        "--env.type=metaworld_state",
        "--env.task=door-open-v3",
        "--n_branch_points=3",
    )
    assert result.returncode == 0, result.stderr
    assert "bitwise identical" in result.stdout and "x one env step" in result.stdout
