"""What every command does the same way: its flags are checked before any work starts."""

import logging
import sys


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
