"""Env types registered with LeRobot and helpers to build single (branchable) envs from them."""

import importlib.util
import os
from pathlib import Path

import gymnasium as gym
import yaml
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
        how = (
            f"pip install 'lerobot_policy_resample[{extra}]'"
            if extra
            else "pip install lerobot_policy_resample"
        )
        raise ValueError(
            f"{flag}={env_cfg.type} needs the `{module}` package, which is not installed: {how}."
        )
    if env_cfg.type == "libero":
        problem = libero_assets_problem(libero_assets_dir())
        if problem:
            raise ValueError(f"{flag}=libero: {problem}")


LIBERO_ASSETS_REPO = "lerobot/libero-assets"


def libero_assets_dir() -> Path:
    """Where LIBERO reads its scene assets: its config.yaml's `assets`, else inside the package.

    Found without importing `libero`, whose first import asks a question on stdin when its config
    is missing.
    """
    config = Path(os.environ.get("LIBERO_CONFIG_PATH", Path.home() / ".libero")) / "config.yaml"
    if config.is_file():
        assets = (yaml.safe_load(config.read_text()) or {}).get("assets")
        if assets:
            return Path(assets)
    package = Path(importlib.util.find_spec("libero").submodule_search_locations[0])
    return package / "libero" / "assets"


def libero_assets_problem(assets: Path) -> str | None:
    """Why LIBERO cannot build a scene from `assets`, or None. LIBERO's wheels ship no scenes and
    fetch them from the Hub at run time, which fails offline with a bare FileNotFoundError."""
    scenes = assets / "scenes"
    if scenes.is_dir() and any(scenes.glob("*.xml")):
        return None
    return (
        f"LIBERO's scene assets are missing (no scene XML in {scenes}). LIBERO downloads them from the "
        f"Hub dataset {LIBERO_ASSETS_REPO} at run time, which fails offline. On a machine with network: "
        f"`hf download {LIBERO_ASSETS_REPO} --repo-type dataset --local-dir {assets}`."
    )


def env_record(env_cfg: EnvConfig) -> dict:
    """What identifies an env config in a provenance record: its type, task and gym kwargs."""
    return {"type": env_cfg.type, "task": env_cfg.task, "gym_kwargs": env_cfg.gym_kwargs}


def make_single_env(env_cfg: EnvConfig) -> gym.Env:
    """One in-process env built through the config's own `create_envs`, as lerobot-eval builds it.

    Branching needs the env object itself: a sub-env of a `SyncVectorEnv`, never a worker process.
    """
    require_simulator(env_cfg)
    envs = env_cfg.create_envs(n_envs=1, use_async_envs=False)
    vec = next(iter(next(iter(envs.values())).values()))
    return vec.envs[0]


__all__ = [
    "MetaworldStateEnv",
    "MetaworldStateEnvConfig",
    "env_record",
    "libero_assets_dir",
    "libero_assets_problem",
    "make_single_env",
    "require_simulator",
]
