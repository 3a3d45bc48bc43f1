"""Env types registered with LeRobot and helpers to build single (branchable) envs from them."""

import gymnasium as gym
from lerobot.envs.configs import EnvConfig

from .metaworld_state import MetaworldStateEnv, MetaworldStateEnvConfig


def make_single_env(env_cfg: EnvConfig) -> gym.Env:
    """One in-process env built through the config's own `create_envs`, as lerobot-eval builds it.

    Branching needs the env object itself: a sub-env of a `SyncVectorEnv`, never a worker process.
    """
    envs = env_cfg.create_envs(n_envs=1, use_async_envs=False)
    vec = next(iter(next(iter(envs.values())).values()))
    return vec.envs[0]


__all__ = ["MetaworldStateEnv", "MetaworldStateEnvConfig", "make_single_env"]
