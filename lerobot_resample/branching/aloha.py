"""Exact branching for ALOHA (`gym_aloha`: a gym env around a dm_control `control.Environment`).

A snapshot holds:
1. the MuJoCo integration state of the dm_control physics (`mj_getState(mjSTATE_INTEGRATION)`:
   time, qpos, qvel, act, warm-start accelerations, ctrl, ...); a restore writes it back with
   `mj_setState` and then runs `mj_forward`, since dm_control steps as `mj_step2` then `mj_step1`
   and the next step starts from the derived quantities (contacts, positions) that `mj_setState`
   leaves stale;
2. the plain attributes of every layer: gym wrappers, `AlohaEnv`, the dm_control environment
   (step count, reset flag) and its task;
3. the task's and the gym env's RNG states, and gym_aloha's module-level `BOX_POSE`, which its
   next reset reads.

`copy.deepcopy` of the env is exact as well, but costs tens of times more than this
(`benchmarks/branching_aloha.py` measures both side by side).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from .plain import check_same_layers, plain_attributes, restore_plain, wrapper_chain
from .registry import register_branching_backend

PHYSICS_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


@dataclass(frozen=True)
class AlohaState:
    physics: np.ndarray
    attributes: tuple[dict[str, Any], ...]  # outermost layer first
    task_random: tuple
    gym_rng: dict | None
    box_pose: np.ndarray | None


def _layers(env: gym.Env) -> list[Any]:
    """Wrappers, the AlohaEnv, its dm_control environment and that environment's task."""
    layers, obj = wrapper_chain(env)
    control_env = getattr(obj, "_env", None)
    if control_env is None or not hasattr(control_env, "physics") or not hasattr(control_env, "task"):
        raise TypeError(
            f"{type(obj).__name__} wraps no dm_control environment (`._env.physics`): not gym_aloha."
        )
    return [*layers, obj, control_env, control_env.task]


def _box_pose():
    from gym_aloha.tasks import sim

    return sim.BOX_POSE


@register_branching_backend("aloha")
class AlohaBackend:
    def mujoco_handles(self, env: gym.Env) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """The live model and data of the dm_control physics (for cues such as contact)."""
        physics = _layers(env)[-2].physics
        return physics.model.ptr, physics.data.ptr

    def snapshot(self, env: gym.Env) -> AlohaState:
        layers = _layers(env)
        aloha, control_env, task = layers[-3:]
        physics = control_env.physics
        state = np.empty(mujoco.mj_stateSize(physics.model.ptr, PHYSICS_STATE), dtype=np.float64)
        mujoco.mj_getState(physics.model.ptr, physics.data.ptr, state, PHYSICS_STATE)
        rng = getattr(aloha, "_np_random", None)
        box = _box_pose()[0]
        return AlohaState(
            physics=state,
            attributes=tuple(plain_attributes(layer) for layer in layers),
            task_random=task.random.get_state(),
            gym_rng=rng.bit_generator.state if isinstance(rng, np.random.Generator) else None,
            box_pose=None if box is None else np.array(box, copy=True),
        )

    def restore(self, env: gym.Env, state: AlohaState) -> None:
        layers = _layers(env)
        check_same_layers(layers, state.attributes)
        aloha, control_env, task = layers[-3:]
        physics = control_env.physics
        mujoco.mj_setState(physics.model.ptr, physics.data.ptr, state.physics, PHYSICS_STATE)
        mujoco.mj_forward(physics.model.ptr, physics.data.ptr)
        restore_plain(layers, state.attributes)
        task.random.set_state(state.task_random)
        if state.gym_rng is not None:
            aloha.np_random.bit_generator.state = state.gym_rng
        _box_pose()[0] = None if state.box_pose is None else state.box_pose.copy()
