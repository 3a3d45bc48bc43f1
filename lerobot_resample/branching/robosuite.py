"""Exact branching for robosuite envs, LIBERO's among them (`--env.type=libero`).

robosuite's own `sim.get_state()` holds time, qpos and qvel only (no warm start, actuator state or
controls), so a snapshot takes the full MuJoCo integration state instead and a restore follows
`mj_setState` with `mj_forward`, as LIBERO's `regenerate_obs_from_state` does.

The rest of the future lives in Python objects: the env's step counter and flags, each robot's
controller (goal, integrated error, ...), its gripper (whose commanded opening accumulates),
its sensor buffers, and every observable's sampling and delay state. Rather than list them per
class, a snapshot walks the object graph from the gym env through attributes, lists and dicts
into objects of robosuite's and LIBERO's own classes (not the simulator bindings or renderers)
and keeps the plain attributes of each, by attribute path; a restore walks the same paths, so it also lands in the objects a hard reset
rebuilt. Attributes that are live views into MuJoCo memory are left alone (`plain.AttributeSelector`).
robosuite draws placement and noise from NumPy's global RNG, whose state is kept too.

A hard reset (robosuite's default) compiles a new model, and some tasks draw its parameters anew
(Lift's cube size, hence its mass and inertia; LIBERO's object placements, `body_pos` and
`body_quat`). A restore across such a reset writes the snapshot's model arrays into the new model.
A snapshot copies none of them: it holds the model it was taken in, which nothing changes within
an episode (a restore within one never touches it). So a snapshot costs the physics state and the
Python attributes only, not a copy of the model (269 MB for a LIBERO scene, nearly all textures
and meshes), and a snapshot kept past its episode's end keeps that episode's model alive.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from .plain import AttributeSelector, check_same_layers, plain_attributes, restore_plain, wrapper_chain
from .registry import register_branching_backend

PHYSICS_STATE = mujoco.mjtState.mjSTATE_INTEGRATION
# Objects of these packages carry simulation state worth walking into ...
STATEFUL_PACKAGES = ("robosuite", "libero")
# ... except the simulator bindings (saved as physics) and renderers. Not the models either:
# grippers live there, and a gripper keeps its commanded opening between steps.
STATELESS_MODULES = ("robosuite.utils.binding_utils", "robosuite.renderers")


@dataclass(frozen=True)
class RobosuiteState:
    physics: np.ndarray
    model: mujoco.MjModel  # that simulator's model, for a restore into another one
    wrappers: tuple[dict[str, Any], ...]
    objects: dict[tuple, dict[str, Any]]  # attribute path from the gym env -> plain attributes
    global_rng: tuple


def _stateful(value) -> bool:
    module = type(value).__module__
    return module.startswith(STATEFUL_PACKAGES) and not module.startswith(STATELESS_MODULES)


def _walk(root) -> list[tuple[tuple, Any]]:
    """(path, object) for the gym env and every stateful object reachable from it, each once."""
    found, seen, stack = [], set(), [((), root)]
    while stack:
        path, obj = stack.pop()
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        found.append((path, obj))
        children = []
        for key, value in sorted(vars(obj).items()):
            items = (
                value.items()
                if isinstance(value, dict)
                else enumerate(value)
                if isinstance(value, (list, tuple))
                else [(None, value)]
            )
            for index, item in items:
                if _stateful(item):
                    children.append(((*path, key) if index is None else (*path, key, index), item))
        stack.extend(reversed(children))
    return found


def _model_arrays(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """The model's writable arrays, as live views."""
    arrays = {}
    for name in dir(model):
        value = getattr(model, name, None) if not name.startswith("_") else None
        if isinstance(value, np.ndarray) and value.size and value.flags.writeable:
            arrays[name] = value
    return arrays


def _simulator(objects: list[tuple[tuple, Any]]):
    for _, obj in objects:
        sim = getattr(obj, "sim", None)
        if sim is not None and isinstance(
            getattr(getattr(sim, "model", None), "_model", None), mujoco.MjModel
        ):
            return sim
    raise TypeError("Found no robosuite simulator (`.sim` with MuJoCo model and data) under this env.")


@register_branching_backend("libero")
class RobosuiteBackend:
    def __init__(self):
        # Per simulator (a hard reset builds a new one): the alias scan is slow and its result stable.
        self._selectors: weakref.WeakKeyDictionary[Any, AttributeSelector] = weakref.WeakKeyDictionary()

    def mujoco_handles(self, env: gym.Env) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """The live model and data of the robosuite simulator (for cues such as contact)."""
        sim = _simulator(_walk(wrapper_chain(env)[1]))
        return sim.model._model, sim.data._data

    def snapshot(self, env: gym.Env) -> RobosuiteState:
        wrappers, inner = wrapper_chain(env)
        objects = _walk(inner)
        sim = _simulator(objects)
        model, data = sim.model._model, sim.data._data
        physics = np.empty(mujoco.mj_stateSize(model, PHYSICS_STATE), dtype=np.float64)
        mujoco.mj_getState(model, data, physics, PHYSICS_STATE)
        if sim not in self._selectors:
            self._selectors[sim] = AttributeSelector(SimpleNamespace(model=model, data=data))
        selector = self._selectors[sim]
        return RobosuiteState(
            physics=physics,
            model=model,
            wrappers=tuple(plain_attributes(w) for w in wrappers),
            objects={path: selector.capture(obj) for path, obj in objects},
            global_rng=np.random.get_state(),
        )

    def restore(self, env: gym.Env, state: RobosuiteState) -> None:
        wrappers, inner = wrapper_chain(env)
        check_same_layers(wrappers, state.wrappers, "wrappers")
        objects = _walk(inner)
        sim = _simulator(objects)
        model, data = sim.model._model, sim.data._data
        if state.model is not model:
            live, saved = _model_arrays(model), _model_arrays(state.model)
            if live.keys() != saved.keys() or any(live[k].shape != v.shape for k, v in saved.items()):
                raise ValueError(
                    "The env's model changed structure since the snapshot (another task or "
                    "robot?): it cannot be restored into this env."
                )
            for name, array in saved.items():
                np.copyto(live[name], array)
        mujoco.mj_setState(model, data, state.physics, PHYSICS_STATE)
        mujoco.mj_forward(model, data)
        restore_plain(wrappers, state.wrappers)
        known = [(obj, state.objects[path]) for path, obj in objects if path in state.objects]
        restore_plain([obj for obj, _ in known], tuple(saved for _, saved in known))
        np.random.set_state(state.global_rng)
