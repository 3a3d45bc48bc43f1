"""Exact branching for PushT (`gym_pusht`, a pymunk 2-D simulation).

pymunk spaces cannot be deep-copied, and writing body states back into the live space does not
replay exactly: the space keeps contact persistence (cached arbiters and their accumulated
impulses, which warm-start the next solve) that no public API reads or writes. So a restore
rebuilds the space with the env's own `_setup()` and writes the bodies' pose and velocity into
the fresh one, and a snapshot does the same to the live env: its own continuation then starts
from the same fresh space as every restored branch, and all of them match bitwise. The price:
taking a snapshot drops the live space's contact cache, a perturbation of the main rollout (the
first solve after it starts cold) against a rollout that never branched.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from .plain import check_same_layers, plain_attributes, restore_plain, wrapper_chain
from .registry import register_branching_backend

BODIES = ("agent", "block")
# Angle before position: pymunk keeps the centre of gravity fixed when the angle changes, so
# this order puts the body origin exactly where it was read from.
BODY_FIELDS = ("angle", "position", "velocity", "angular_velocity")


@dataclass(frozen=True)
class PushTState:
    bodies: dict[str, tuple]  # body name -> values of BODY_FIELDS
    attributes: tuple[dict[str, Any], ...]  # plain attributes per layer, outermost first
    rng_state: dict | None


def _layers(env: gym.Env) -> list[Any]:
    layers, obj = wrapper_chain(env)
    if not all(hasattr(obj, name) for name in ("_setup", "space", *BODIES)):
        raise TypeError(f"{type(obj).__name__} is not gym_pusht's PushTEnv (no _setup/space/agent/block).")
    return [*layers, obj]


@register_branching_backend("pusht")
class PushTBackend:
    def snapshot(self, env: gym.Env) -> PushTState:
        layers = _layers(env)
        pusht = layers[-1]
        rng = getattr(pusht, "_np_random", None)
        state = PushTState(
            bodies={
                name: tuple(_copy_field(getattr(getattr(pusht, name), f)) for f in BODY_FIELDS)
                for name in BODIES
            },
            attributes=tuple(plain_attributes(layer) for layer in layers),
            rng_state=rng.bit_generator.state if isinstance(rng, np.random.Generator) else None,
        )
        self.restore(env, state)
        return state

    def restore(self, env: gym.Env, state: PushTState) -> None:
        layers = _layers(env)
        check_same_layers(layers, state.attributes)
        pusht = layers[-1]
        pusht._setup()
        for name, values in state.bodies.items():
            body = getattr(pusht, name)
            for field, value in zip(BODY_FIELDS, values, strict=True):
                setattr(body, field, value)
        restore_plain(layers, state.attributes)
        if state.rng_state is not None:
            pusht.np_random.bit_generator.state = state.rng_state


def _copy_field(value):
    return tuple(value) if isinstance(value, tuple) else float(value)  # Vec2d is a tuple
