"""lerobot-resample: RESample recovery-data augmentation for LeRobot policies.

Importing the package registers its LeRobot types (`--env.type=metaworld_state`,
`--policy.type=coverage_critic`).
"""

import os

# Headless machines have no display for MuJoCo's default GLFW: render offscreen unless the user
# chose a backend. MuJoCo and dm_control read this once, at their import, which in lerobot-train /
# lerobot-eval comes after this plugin is imported.
os.environ.setdefault("MUJOCO_GL", "egl")

from . import envs, policies  # noqa: E402,F401  (registration happens at import)

__version__ = "0.1.0"

# The Python API (docs/python-api.md): each command's work as a function and the configs it takes,
# imported on first use so that `import lerobot_resample` stays the plugin registration it is.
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
__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name not in _API:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(f"{__name__}.{_API[name]}"), name)
