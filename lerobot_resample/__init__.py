"""lerobot-resample: RESample recovery-data augmentation for LeRobot policies.

Importing the package registers its LeRobot types (`--env.type=metaworld_state`).
"""

from . import envs  # noqa: F401  (registers the env types with LeRobot's EnvConfig)

__version__ = "0.1.0"
