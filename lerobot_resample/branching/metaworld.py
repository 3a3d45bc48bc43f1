"""Bitwise-exact branching for MuJoCo gym envs whose Python wrapper keeps its own bookkeeping.

Meta-World's pickling keeps only qpos/qvel, so `copy.deepcopy(env)` diverges from the first
step. A snapshot here has four parts, restored in this order:
1. model fields that `reset_model()` edits (so a restore may cross a reset);
2. the full MuJoCo integration state (`mj_getState(mjSTATE_INTEGRATION)`: time, qpos, qvel,
   act, warm-start accelerations, ctrl, mocap pose, ...);
3. the plain Python attributes of every layer (wrappers, the gym env, the simulator env): step
   counter, previous observation, goal, random vector, ...;
4. the simulator env's RNG state, which the next reset draws from.
Attributes that are views into MjData/MjModel memory are skipped: replacing them by copies
would detach them from the simulation.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from .plain import AttributeSelector, check_same_layers, restore_plain, wrapper_chain
from .registry import register_branching_backend

# Model arrays that Meta-World's `reset_model()` rewrites (object and goal placement).
RESET_EDITED_MODEL_FIELDS = (
    "body_pos",
    "body_quat",
    "site_pos",
    "site_quat",
    "geom_pos",
    "geom_quat",
    "eq_data",
    "cam_pos",
)
PHYSICS_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def _find_sim_env(unwrapped: gym.Env):
    for candidate in (unwrapped, getattr(unwrapped, "sim_env", None), getattr(unwrapped, "_env", None)):
        if isinstance(getattr(candidate, "model", None), mujoco.MjModel) and isinstance(
            getattr(candidate, "data", None), mujoco.MjData
        ):
            return candidate
    raise TypeError(
        f"{type(unwrapped).__name__} exposes no MuJoCo `model`/`data` (looked at the env, "
        "`.sim_env` and `._env`): this backend cannot branch it."
    )


def _layers(env: gym.Env) -> tuple[list[Any], Any]:
    """Every object whose attributes define the env's future (outermost first), and the one
    holding the MuJoCo model and data."""
    layers, obj = wrapper_chain(env)
    layers.append(obj)
    sim = _find_sim_env(obj)
    if sim is not obj:
        layers.append(sim)
    return layers, sim


@dataclass(frozen=True)
class MujocoEnvState:
    physics: np.ndarray
    model_fields: dict[str, np.ndarray]
    attributes: tuple[dict[str, Any], ...]  # one dict per layer, outermost first
    rng_state: dict | None


@register_branching_backend("metaworld_state")
class MujocoGymBackend:
    def __init__(self):
        self._selectors: weakref.WeakKeyDictionary[Any, AttributeSelector] = weakref.WeakKeyDictionary()

    def _selector(self, sim) -> AttributeSelector:
        if sim not in self._selectors:
            self._selectors[sim] = AttributeSelector(sim)
        return self._selectors[sim]

    def mujoco_handles(self, env: gym.Env) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """The live model and data (for cues such as contact)."""
        sim = _layers(env)[1]
        return sim.model, sim.data

    def snapshot(self, env: gym.Env) -> MujocoEnvState:
        layers, sim = _layers(env)
        model, data = sim.model, sim.data
        physics = np.empty(mujoco.mj_stateSize(model, PHYSICS_STATE), dtype=np.float64)
        mujoco.mj_getState(model, data, physics, PHYSICS_STATE)
        selector = self._selector(sim)
        rng = getattr(sim, "_np_random", None)
        return MujocoEnvState(
            physics=physics,
            model_fields={name: getattr(model, name).copy() for name in RESET_EDITED_MODEL_FIELDS},
            attributes=tuple(selector.capture(layer) for layer in layers),
            rng_state=rng.bit_generator.state if isinstance(rng, np.random.Generator) else None,
        )

    def restore(self, env: gym.Env, state: MujocoEnvState) -> None:
        layers, sim = _layers(env)
        check_same_layers(layers, state.attributes)
        model, data = sim.model, sim.data
        for name, saved in state.model_fields.items():
            np.copyto(getattr(model, name), saved)
        mujoco.mj_setState(model, data, state.physics, PHYSICS_STATE)
        # Derived quantities (site positions, contacts) are stale after mj_setState; forward
        # recomputes them from the integration state exactly as the env's own step() ends.
        mujoco.mj_forward(model, data)
        restore_plain(layers, state.attributes)
        if state.rng_state is not None:
            sim.np_random.bit_generator.state = state.rng_state
