"""lerobot-resample: RESample recovery-data augmentation for LeRobot policies.

`register_lerobot_types()` registers the package's LeRobot types (`--env.type=metaworld_state`,
`--policy.type=coverage_critic`). LeRobot's commands do that through the discovery shim
`lerobot_policy_resample`, this package's CLI before it parses a command, and the Python API's names
on first use. `import lerobot_resample` alone imports neither torch nor LeRobot, so that
`lerobot-resample --help` answers at once.
"""

import os

# Headless machines have no display for MuJoCo's default GLFW: render offscreen unless the user
# chose a backend. MuJoCo and dm_control read this once, at their import, which in lerobot-train /
# lerobot-eval comes after this plugin is imported.
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"

# The Python API (docs/python-api.md): each command's work as a function and the configs it takes,
# imported on first use (the LeRobot types registered first) so that `import lerobot_resample` stays cheap.
_API = {
    "augment": "pipeline.augment",
    "AugmentConfig": "configs.augment",
    "collect": "pipeline.collect",
    "CollectConfig": "configs.collect",
    "CollectDatasetConfig": "configs.collect",
    "evaluate": "pipeline.evaluate",
    "EvalConfig": "configs.evaluate",
    "EvalEpisodes": "configs.evaluate",
    "mix": "pipeline.mix",
    "MixConfig": "configs.mix",
    "train_critic": "pipeline.train_critic",
    "TrainCriticConfig": "configs.train_critic",
    "DatasetRef": "datasets.outputs",
    "OutputRef": "datasets.outputs",
    "InteractionConfig": "algorithm.triggers",
    "MetaworldStateEnvConfig": "envs",
    "Refusal": "errors",
}
__all__ = ["__version__", "register_lerobot_types", *_API]


def register_lerobot_types() -> None:
    """Register `metaworld_state` with LeRobot's `EnvConfig` and `coverage_critic` with its
    `PreTrainedConfig` (their modules register at import; importing them again does nothing)."""
    from . import envs, policies  # noqa: F401


def __getattr__(name: str):
    if name not in _API:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    register_lerobot_types()
    return getattr(importlib.import_module(f"{__name__}.{_API[name]}"), name)
