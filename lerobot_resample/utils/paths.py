"""Where LeRobot puts a trained policy, and `--policy.path`-style flags on our own configs.

LeRobot's parser reads `--<name>.path=<checkpoint>` before draccus sees it (draccus would try to
parse `--policy.path` as a field of a nested config); a config lists such names in
`__get_path_fields__` and picks the value up in `__post_init__`. `PathFlags` does both from one
table, for every command that loads a checkpoint. A repeated path flag counts its last value, like
every other draccus flag (LeRobot's own lookup keeps the first). LeRobot's parser also drops the other
`--policy.<field>` flags before draccus; they are kept in `path_overrides`, to apply to the
checkpoint's config as `lerobot-eval` does (`--policy.device=cuda`). Only the command line's
parse reads `sys.argv` (`parsing_command_line`): a config built by a Python caller is what it says.
"""

import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import ClassVar

from lerobot.configs import parser
from lerobot.utils.constants import CHECKPOINTS_DIR, LAST_CHECKPOINT_LINK, PRETRAINED_MODEL_DIR

# The policy `lerobot-train --output_dir=OUT` saves last: OUT / LAST_CHECKPOINT.
LAST_CHECKPOINT = Path(CHECKPOINTS_DIR, LAST_CHECKPOINT_LINK, PRETRAINED_MODEL_DIR)


def relink_last_checkpoint(checkpoints: Path) -> bool:
    """Put back the `last` link of a training's `checkpoints/` folder that a kill left without one.

    LeRobot moves `last` to a new checkpoint only after saving it whole, by unlinking the link and
    linking it again (`update_last_checkpoint`). With two or more numbered checkpoints there and no
    `last`, a kill fell between those two calls, so the newest checkpoint is whole: `last` is linked
    to it again, as LeRobot was about to. With one (a first save may have been cut off) or with a
    `last` there, nothing changes.

    Returns:
        Whether the link was put back.
    """
    link = checkpoints / LAST_CHECKPOINT_LINK
    numbered = sorted(p.name for p in checkpoints.glob("*") if p.name.isdigit() and p.is_dir())
    if link.is_symlink() or link.exists() or len(numbered) < 2:
        return False
    link.symlink_to(numbered[-1])
    return True


# Set while a `lerobot-resample` command parses its flags (`parsing_command_line`): only then does
# a config read `--<name>.path` from `sys.argv`; a config a program builds keeps the fields it gets.
_PARSING_COMMAND_LINE: ContextVar[bool] = ContextVar("parsing_command_line", default=False)


@contextmanager
def parsing_command_line() -> Iterator[None]:
    """The configs built inside read their path flags from the command line (the CLI's entry)."""
    token = _PARSING_COMMAND_LINE.set(True)
    try:
        yield
    finally:
        _PARSING_COMMAND_LINE.reset(token)


class PathFlags:
    """Mixin for a draccus config dataclass: `PATH_FLAGS = {"policy": "policy_path"}` makes
    `--policy.path=X` fill the field `policy_path`."""

    PATH_FLAGS: ClassVar[dict[str, str]] = {}

    def __post_init__(self):
        self.path_overrides: dict[str, list[str]] = {flag: [] for flag in self.PATH_FLAGS}
        if not _PARSING_COMMAND_LINE.get():  # a Python caller's config: its fields are what it said
            return
        for flag, field_name in self.PATH_FLAGS.items():
            setattr(self, field_name, last_path_arg(flag) or getattr(self, field_name))
            self.path_overrides[flag] = parser.get_cli_overrides(flag) or []

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return list(cls.PATH_FLAGS)


def type_beside_path_problem(args: Sequence[str]) -> str | None:
    """`--<name>.type` beside `--<name>.path` (LeRobot's parser refuses the pair with a traceback):
    a checkpoint's type is the one its `config.json` names."""
    for i in range(len(args)):
        option = args[i].split("=", 1)[0]
        if not (option.startswith("--") and option.endswith(".type")):
            continue
        name = option[2 : -len(".type")]
        path = last_path_arg(name, args)
        if path is not None:
            given = parser.parse_arg(f"{name}.type", args[i : i + 2])
            return (
                f"--{name}.type={given} with --{name}.path={path}: a checkpoint's type is the one its "
                f"config.json names. Drop --{name}.type (or --{name}.path, to train a new policy)."
            )
    return None


def last_path_arg(field_name: str, args: Sequence[str] | None = None) -> str | None:
    """`--<field_name>.path`'s last value on the command line (`args`, default `sys.argv[1:]`),
    else the one a `--config_path` file gave, else None."""
    args = sys.argv[1:] if args is None else list(args)
    option = f"{field_name}.{parser.PATH_KEY}"
    values = [parser.parse_arg(option, args[i : i + 2]) for i in range(len(args))]
    given = [v for v in values if v is not None]
    return given[-1] if given else parser.get_path_arg(field_name, [])
