"""Exact simulator branching: `snapshot(env) -> state`, `restore(env, state)`, per env type.

A backend captures everything that decides the env's future (physics and the wrapper's own
bookkeeping), so that restoring a snapshot and replaying the same actions reproduces the same
observations, rewards and success flags. Backends are keyed by LeRobot env type
(`EnvConfig.type`); a plugin env registers its own with `@register_branching_backend("my_env")`.
Beside the backends: the exactness check `check-env` runs (`exactness`), the contact cue of the
triggers (`contact`) and the plain-data copies of env attributes the backends share (`plain`).
"""

from . import aloha, metaworld, pusht, robosuite  # noqa: F401  (registers the built-in backends)
from .registry import (
    BranchingBackend,
    NoBranchingBackendError,
    available_backends,
    get_branching_backend,
    has_branching_backend,
    register_branching_backend,
)

__all__ = [
    "BranchingBackend",
    "NoBranchingBackendError",
    "available_backends",
    "get_branching_backend",
    "has_branching_backend",
    "register_branching_backend",
]
