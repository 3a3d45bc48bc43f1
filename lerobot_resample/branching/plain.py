"""Plain-data copies of env attributes, the gym wrapper chain, and the selector that leaves live
views into MuJoCo memory alone: what the branching backends share."""

import weakref
from typing import Any

import gymnasium as gym
import numpy as np

_IMMUTABLE_TYPES = frozenset({type(None), bool, int, float, complex, str, bytes})
NOT_PLAIN = object()


def copy_plain(value: Any) -> Any:
    """An independent copy of plain data (scalars, numeric arrays, and tuples, lists and dicts of
    them), or `NOT_PLAIN` for anything else (simulator handles, spaces, RNGs, renderers).

    One pass instead of `_is_plain` + `copy.deepcopy`: snapshots sit on the rollout's hot path.
    """
    if type(value) in _IMMUTABLE_TYPES or isinstance(value, np.generic):
        return value
    if isinstance(value, np.ndarray):
        return value.copy() if value.dtype != object else NOT_PLAIN
    if isinstance(value, (tuple, list)):
        items = [copy_plain(item) for item in value]
        if any(item is NOT_PLAIN for item in items):
            return NOT_PLAIN
        return tuple(items) if isinstance(value, tuple) else items
    if isinstance(value, dict):
        items = {key: copy_plain(item) for key, item in value.items()}
        if any(item is NOT_PLAIN for item in items.values()) or not all(
            type(key) in _IMMUTABLE_TYPES for key in items
        ):
            return NOT_PLAIN
        return items
    return NOT_PLAIN


def wrapper_chain(env: gym.Env) -> tuple[list[gym.Wrapper], gym.Env]:
    """The wrappers around an env, outermost first, and the env they wrap."""
    wrappers = []
    while isinstance(env, gym.Wrapper):
        wrappers.append(env)
        env = env.env
    return wrappers, env


def check_same_layers(layers: list, saved: tuple, what: str = "env layers") -> None:
    if len(layers) != len(saved):
        raise ValueError(
            f"Snapshot has {len(saved)} {what}, this env has {len(layers)}: "
            "restore into an env built the same way as the one snapshot."
        )


def restore_plain(layers: list, saved: tuple) -> None:
    """Write snapshot copies of plain attributes back, fresh copies so a snapshot restores again."""
    for layer, attributes in zip(layers, saved, strict=True):
        vars(layer).update({key: copy_plain(value) for key, value in attributes.items()})


def plain_attributes(layer) -> dict[str, Any]:
    """Copies of a layer's plain attributes, without the wrapper chain's `env` link."""
    copies = {key: copy_plain(value) for key, value in vars(layer).items() if key != "env"}
    return {key: value for key, value in copies.items() if value is not NOT_PLAIN}


def mujoco_arrays(sim) -> list[np.ndarray]:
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


class AttributeSelector:
    """Captures the attributes of a layer that belong in a snapshot: plain data that is not a
    live view into MuJoCo memory.

    The decision is cached per (layer, attribute, type): alias scanning costs milliseconds and
    snapshots sit on the rollout's hot path.
    """

    def __init__(self, sim):
        self._mujoco_arrays = mujoco_arrays(sim)
        self._decisions: weakref.WeakKeyDictionary[Any, dict[str, tuple[type, bool]]] = (
            weakref.WeakKeyDictionary()
        )

    def _include(self, key: str, value: Any) -> bool:
        if key == "env":  # the wrapper chain link: each layer is captured on its own
            return False
        if isinstance(value, np.ndarray) and any(np.shares_memory(value, a) for a in self._mujoco_arrays):
            return False
        return copy_plain(value) is not NOT_PLAIN

    def capture(self, layer) -> dict[str, Any]:
        decisions = self._decisions.get(layer)
        if decisions is None:
            decisions = self._decisions[layer] = {}
        attributes = {}
        for key, value in vars(layer).items():
            known = decisions.get(key)
            if known is None or known[0] is not type(value):
                known = decisions[key] = (type(value), self._include(key, value))
            if known[1]:
                copied = copy_plain(value)
                if copied is not NOT_PLAIN:
                    attributes[key] = copied
        return attributes
