"""Env types registered with LeRobot (`metaworld_state`) and the offline fixes of LIBERO's, helpers
that build single (branchable) envs from any `EnvConfig`, the scripted experts that collect demos
and label states, and the checks that a dataset or policy fits an env (features, fps, task)."""

import copy
import importlib.util

import gymnasium as gym
from lerobot.envs.configs import EnvConfig

from ..errors import Refusal
from .libero import (
    LIBERO_ASSETS_REPO,
    SeededInitState,
    apply_offline_fixes,
    libero_assets_dir,
    libero_assets_problem,
    libero_task_language,
    libero_task_problem,
)
from .metaworld_state import MetaworldStateEnv, MetaworldStateEnvConfig

# The simulator package each LeRobot env type imports, and this package's extra that installs it.
SIMULATOR_PACKAGES = {
    "pusht": ("gym_pusht", "pusht"),
    "aloha": ("gym_aloha", "aloha"),
    "libero": ("libero", "libero-offline"),
    "metaworld": ("metaworld", None),
    "metaworld_state": ("metaworld", None),
}


def require_simulator(env_cfg: EnvConfig, flag: str = "--env.type") -> None:
    """A clear error, before any work, when the env type's simulator package is not installed."""
    module, extra = SIMULATOR_PACKAGES.get(env_cfg.type, (None, None))
    if module is not None and importlib.util.find_spec(module) is None:
        how = (
            f"pip install 'lerobot_policy_resample[{extra}]'"
            if extra
            else "pip install lerobot_policy_resample"
        )
        raise Refusal(f"{flag}={env_cfg.type} needs the `{module}` package, which is not installed: {how}.")
    if env_cfg.type == "libero":
        if problem := libero_assets_problem(libero_assets_dir()):
            raise Refusal(f"{flag}=libero: {problem}")
        if problem := libero_task_problem(env_cfg.task, env_cfg.task_ids):
            raise Refusal(problem)


def env_record(env_cfg: EnvConfig) -> dict:
    """What identifies an env config in a provenance record: its type, task and gym kwargs."""
    return {"type": env_cfg.type, "task": env_cfg.task, "gym_kwargs": env_cfg.gym_kwargs}


def env_task_ids(env_cfg: EnvConfig) -> list[int | None]:
    """The env's task ids (LIBERO's `--env.task_ids`), or [None] for an env of one task."""
    return list(getattr(env_cfg, "task_ids", None) or [None])


def single_task_env(env_cfg: EnvConfig, task_id: int | None) -> EnvConfig:
    """The env config of one of the env's tasks (the config itself when it has one task)."""
    if len(env_task_ids(env_cfg)) == 1:
        return env_cfg
    env = copy.deepcopy(env_cfg)
    env.task_ids = [task_id]
    return env


def task_instruction(env_type: str, task: str, task_id: int) -> str:
    """The instruction of task `task_id` of a multi-task env (`--env.task=<task>`), as its env and
    its datasets spell it (what `train-critic --task` selects episodes by)."""
    if env_type != "libero":
        raise Refusal(f"--env.type={env_type} has no task ids; only libero's envs hold several tasks.")
    return libero_task_language(task, task_id)


def make_single_env(env_cfg: EnvConfig) -> gym.Env:
    """One in-process env built through the config's own `create_envs`, as lerobot-eval builds it.

    Branching needs the env object itself: a sub-env of a `SyncVectorEnv`, never a worker process.
    """
    require_simulator(env_cfg)
    if env_cfg.type == "libero":
        apply_offline_fixes()
    envs = env_cfg.create_envs(n_envs=1, use_async_envs=False)
    vec = next(iter(next(iter(envs.values())).values()))
    env = vec.envs[0]
    if env_cfg.type == "libero":
        # LeRobot's LiberoEnv never truncates: lerobot-eval's rollout loop stops it at its
        # `_max_episode_steps` (`--env.episode_length`, else the suite's length). Rollouts and
        # branches here run the env itself, so the limit becomes a TimeLimit, whose step counter
        # the branching backend keeps with the other wrappers' attributes.
        env = gym.wrappers.TimeLimit(SeededInitState(env), max_episode_steps=env.unwrapped._max_episode_steps)
    return env


__all__ = [
    "LIBERO_ASSETS_REPO",
    "MetaworldStateEnv",
    "MetaworldStateEnvConfig",
    "env_record",
    "env_task_ids",
    "libero_assets_dir",
    "libero_assets_problem",
    "make_single_env",
    "require_simulator",
    "single_task_env",
    "task_instruction",
]
