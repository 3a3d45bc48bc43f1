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

import copy
import weakref
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from . import register_branching_backend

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
_PLAIN_SCALARS = (type(None), bool, int, float, complex, str, bytes, np.generic)


def _is_plain(value: Any) -> bool:
    if isinstance(value, _PLAIN_SCALARS):
        return True
    if isinstance(value, np.ndarray):
        return value.dtype != object
    if isinstance(value, (tuple, list)):
        return all(_is_plain(item) for item in value)
    if isinstance(value, dict):
        return all(_is_plain(key) and _is_plain(item) for key, item in value.items())
    return False


def _copy_plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, (tuple, list, dict)):
        return copy.deepcopy(value)
    return value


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
    layers = []
    obj = env
    while isinstance(obj, gym.Wrapper):
        layers.append(obj)
        obj = obj.env
    layers.append(obj)
    sim = _find_sim_env(obj)
    if sim is not obj:
        layers.append(sim)
    return layers, sim


def _mujoco_arrays(sim) -> list[np.ndarray]:
    arrays = []
    for struct in (sim.data, sim.model):
        for name in dir(struct):
            if name.startswith("_"):
                continue
            try:
                value = getattr(struct, name)
            except Exception:  # some MjData properties raise for this model (e.g. plugins)
                continue
            if isinstance(value, np.ndarray) and value.size:
                arrays.append(value)
    return arrays


@dataclass(frozen=True)
class MujocoEnvState:
    physics: np.ndarray
    model_fields: dict[str, np.ndarray]
    attributes: tuple[dict[str, Any], ...]  # one dict per layer, outermost first
    rng_state: dict | None


class _AliasIndex:
    """Which ndarray attributes of a layer are live views into MuJoCo memory.

    Scanning costs milliseconds, so each attribute is classified once per layer object.
    """

    def __init__(self, sim):
        self._mujoco_arrays = _mujoco_arrays(sim)
        self._aliased: weakref.WeakKeyDictionary[Any, dict[str, bool]] = weakref.WeakKeyDictionary()

    def is_alias(self, layer, key: str, value: np.ndarray) -> bool:
        known = self._aliased.setdefault(layer, {})
        if key not in known:
            known[key] = any(np.shares_memory(value, array) for array in self._mujoco_arrays)
        return known[key]


@register_branching_backend("metaworld_state")
class MujocoGymBackend:
    def __init__(self):
        self._alias_indices: weakref.WeakKeyDictionary[Any, _AliasIndex] = weakref.WeakKeyDictionary()

    def _alias_index(self, sim) -> _AliasIndex:
        if sim not in self._alias_indices:
            self._alias_indices[sim] = _AliasIndex(sim)
        return self._alias_indices[sim]

    def _plain_attributes(self, layer, aliases: _AliasIndex) -> dict[str, Any]:
        attributes = {}
        for key, value in vars(layer).items():
            if key == "env" or not _is_plain(value):
                continue
            if isinstance(value, np.ndarray) and aliases.is_alias(layer, key, value):
                continue
            attributes[key] = _copy_plain(value)
        return attributes

    def snapshot(self, env: gym.Env) -> MujocoEnvState:
        layers, sim = _layers(env)
        model, data = sim.model, sim.data
        physics = np.empty(mujoco.mj_stateSize(model, PHYSICS_STATE), dtype=np.float64)
        mujoco.mj_getState(model, data, physics, PHYSICS_STATE)
        aliases = self._alias_index(sim)
        rng = getattr(sim, "_np_random", None)
        return MujocoEnvState(
            physics=physics,
            model_fields={name: getattr(model, name).copy() for name in RESET_EDITED_MODEL_FIELDS},
            attributes=tuple(self._plain_attributes(layer, aliases) for layer in layers),
            rng_state=copy.deepcopy(rng.bit_generator.state) if isinstance(rng, np.random.Generator) else None,
        )

    def restore(self, env: gym.Env, state: MujocoEnvState) -> None:
        layers, sim = _layers(env)
        if len(layers) != len(state.attributes):
            raise ValueError(
                f"Snapshot has {len(state.attributes)} env layers, this env has {len(layers)}: "
                "restore into an env built the same way as the one snapshot."
            )
        model, data = sim.model, sim.data
        for name, saved in state.model_fields.items():
            np.copyto(getattr(model, name), saved)
        mujoco.mj_setState(model, data, state.physics, PHYSICS_STATE)
        # Derived quantities (site positions, contacts) are stale after mj_setState; forward
        # recomputes them from the integration state exactly as the env's own step() ends.
        mujoco.mj_forward(model, data)
        for layer, attributes in zip(layers, state.attributes, strict=True):
            for key, value in attributes.items():
                setattr(layer, key, _copy_plain(value))
        if state.rng_state is not None:
            sim.np_random.bit_generator.state = copy.deepcopy(state.rng_state)
