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
