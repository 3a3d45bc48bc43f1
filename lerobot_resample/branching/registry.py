"""The registry of branching backends, keyed by LeRobot env type (`EnvConfig.type`)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import gymnasium as gym

from ..errors import Refusal


class BranchingBackend(Protocol):
    """`snapshot` and `restore`; a MuJoCo backend also has `mujoco_handles(env) -> (MjModel, MjData)`,
    the live simulation, which the contact trigger cue reads (`branching.contact`)."""

    def snapshot(self, env: gym.Env) -> Any: ...

    def restore(self, env: gym.Env, state: Any) -> None: ...


class NoBranchingBackendError(Refusal):
    pass


_BACKENDS: dict[str, Callable[[], BranchingBackend]] = {}


def register_branching_backend(env_type: str):
    """Class decorator: `@register_branching_backend("my_env") class MyBackend: ...`."""

    def decorator(factory: Callable[[], BranchingBackend]):
        if env_type in _BACKENDS:
            raise Refusal(f"A branching backend for env type {env_type!r} is already registered.")
        _BACKENDS[env_type] = factory
        return factory

    return decorator


def available_backends() -> list[str]:
    return sorted(_BACKENDS)


def has_branching_backend(env_type: str) -> bool:
    return env_type in _BACKENDS


def get_branching_backend(env_type: str, flag: str = "--env.type") -> BranchingBackend:
    if env_type not in _BACKENDS:
        raise NoBranchingBackendError(
            f"{flag}={env_type} has no simulator branching backend, so its states cannot be "
            f"snapshot and restored. Env types with a backend: {', '.join(available_backends())}. "
            "A plugin env can add one with "
            "`lerobot_resample.branching.register_branching_backend(env_type)` and verify it "
            "with `lerobot-resample check-env`."
        )
    return _BACKENDS[env_type]()
