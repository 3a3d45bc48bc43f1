"""Env types registered with LeRobot and helpers to build single (branchable) envs from them."""

import importlib.util

import gymnasium as gym
from lerobot.envs.configs import EnvConfig

from .metaworld_state import MetaworldStateEnv, MetaworldStateEnvConfig


# The simulator package each LeRobot env type imports, and this package's extra that installs it.
SIMULATOR_PACKAGES = {
    "pusht": ("gym_pusht", "pusht"),
    "aloha": ("gym_aloha", "aloha"),
    "libero": ("libero", "libero"),
    "metaworld": ("metaworld", None),
    "metaworld_state": ("metaworld", None),
}


def require_simulator(env_cfg: EnvConfig, flag: str = "--env.type") -> None:
    """A clear error, before any work, when the env type's simulator package is not installed."""
    module, extra = SIMULATOR_PACKAGES.get(env_cfg.type, (None, None))
    if module is not None and importlib.util.find_spec(module) is None:
        how = f"pip install 'lerobot_policy_resample[{extra}]'" if extra else "pip install lerobot_policy_resample"
        raise ValueError(f"{flag}={env_cfg.type} needs the `{module}` package, which is not installed: {how}.")


def make_single_env(env_cfg: EnvConfig) -> gym.Env:
    """One in-process env built through the config's own `create_envs`, as lerobot-eval builds it.

    Branching needs the env object itself: a sub-env of a `SyncVectorEnv`, never a worker process.
    """
    require_simulator(env_cfg)
    envs = env_cfg.create_envs(n_envs=1, use_async_envs=False)
    vec = next(iter(next(iter(envs.values())).values()))
    return vec.envs[0]


__all__ = ["MetaworldStateEnv", "MetaworldStateEnvConfig", "make_single_env", "require_simulator"]
