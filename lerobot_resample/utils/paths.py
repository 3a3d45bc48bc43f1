"""Where LeRobot puts a trained policy, and `--policy.path`-style flags on our own configs.

LeRobot's parser reads `--<name>.path=<checkpoint>` before draccus sees it (draccus would try to
parse `--policy.path` as a field of a nested config); a config lists such names in
`__get_path_fields__` and picks the value up in `__post_init__`. `PathFlags` does both from one
table, for every command that loads a checkpoint.
"""

from pathlib import Path
from typing import ClassVar

from lerobot.configs import parser
from lerobot.utils.constants import CHECKPOINTS_DIR, LAST_CHECKPOINT_LINK, PRETRAINED_MODEL_DIR

# The policy `lerobot-train --output_dir=OUT` saves last: OUT / LAST_CHECKPOINT.
LAST_CHECKPOINT = Path(CHECKPOINTS_DIR, LAST_CHECKPOINT_LINK, PRETRAINED_MODEL_DIR)


class PathFlags:
    """Mixin for a draccus config dataclass: `PATH_FLAGS = {"policy": "policy_path"}` makes
    `--policy.path=X` fill the field `policy_path`."""

    PATH_FLAGS: ClassVar[dict[str, str]] = {}

    def __post_init__(self):
        for flag, field_name in self.PATH_FLAGS.items():
            setattr(self, field_name, parser.get_path_arg(flag) or getattr(self, field_name))

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return list(cls.PATH_FLAGS)
