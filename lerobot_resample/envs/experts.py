"""Scripted experts by env type: the demonstrators for `collect` and the driver for `check-env`."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from lerobot.envs.configs import EnvConfig

from ..errors import Refusal
from .metaworld_state import join_obs, scripted_expert

ExpertFn = Callable[[dict[str, np.ndarray]], np.ndarray]


def _metaworld_state_expert(env_cfg: EnvConfig) -> ExpertFn:
    expert = scripted_expert(env_cfg.task)

    def act(obs: dict[str, np.ndarray]) -> np.ndarray:
        return expert.get_action(join_obs(obs["agent_pos"], obs["environment_state"]))

    return act


_EXPERT_FACTORIES: dict[str, Callable[[EnvConfig], ExpertFn]] = {
    "metaworld_state": _metaworld_state_expert,
}


def has_scripted_expert(env_type: str) -> bool:
    return env_type in _EXPERT_FACTORIES


def make_scripted_expert(env_cfg: EnvConfig) -> ExpertFn:
    """A function from one raw env observation to one expert action."""
    if env_cfg.type not in _EXPERT_FACTORIES:
        raise Refusal(
            f"--env.type={env_cfg.type} has no scripted expert; "
            f"scripted demonstrations exist for: {', '.join(sorted(_EXPERT_FACTORIES))}."
        )
    return _EXPERT_FACTORIES[env_cfg.type](env_cfg)
