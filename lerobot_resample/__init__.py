"""lerobot-resample: RESample recovery-data augmentation for LeRobot policies.

Importing the package registers its LeRobot types (`--env.type=metaworld_state`,
`--policy.type=coverage_critic`).
"""

from . import envs, policies  # noqa: F401  (registration happens at import)

__version__ = "0.1.0"
