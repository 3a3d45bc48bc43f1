"""Plain-data copies of env attributes and the gym wrapper chain, shared by the branching backends."""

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


def plain_attributes(layer) -> dict[str, Any]:
    """Copies of a layer's plain attributes, without the wrapper chain's `env` link."""
    copies = {key: copy_plain(value) for key, value in vars(layer).items() if key != "env"}
    return {key: value for key, value in copies.items() if value is not NOT_PLAIN}
