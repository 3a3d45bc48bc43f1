"""What every command does the same way: its flags are checked before any work starts."""

import logging
import sys
import warnings


def validate_or_exit(cfg):
    """Run `cfg.validate()` before any work; bad input ends the command with its message, exit 2.

    Args:
        cfg: a command's config; its `validate()` raises `ValueError` naming the flag and the fix.

    Returns:
        Whatever `validate()` returns.
    """
    return refuse_or_exit(cfg.validate)


def refuse_or_exit(step, *args):
    """Run a loading step that can still find bad input (`ValueError`): exit 2 with its message."""
    try:
        return step(*args)
    except ValueError as err:
        logging.error(str(err))
        sys.exit(2)


def take_deprecated(cfg, renamed: dict[str, str]) -> dict:
    """The deprecated flags `cfg` was given (`renamed`: old field -> new flag), each warned about
    once and reset to None, for the config to move to its new place."""
    given = {}
    for old, new in renamed.items():
        value = getattr(cfg, old)
        if value is None:
            continue
        warnings.warn(
            f"--{old} is deprecated and will be removed in the next release: use --{new}.",
            FutureWarning,
            stacklevel=3,
        )
        given[old] = value
        setattr(cfg, old, None)
    return given
