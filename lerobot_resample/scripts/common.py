"""What every command does the same way: its flags are checked before any work starts, and a
refusal (`errors.Refusal`) ends it with one line and exit 2 while anything else keeps its traceback."""

import logging
import sys

from ..errors import NothingKept, Refusal


def validate_or_exit(cfg):
    """Run `cfg.validate()` before any work; bad input ends the command with its message, exit 2.

    Args:
        cfg: a command's config; its `validate()` raises `Refusal` naming the flag and the fix.

    Returns:
        Whatever `validate()` returns.
    """
    return refuse_or_exit(cfg.validate)


def refuse_or_exit(step, *args):
    """Run a step that can still find bad input: a `Refusal` exits 2 with its message, a run that
    kept nothing (`NothingKept`) exits 1 with its message; any other error keeps its traceback."""
    try:
        return step(*args)
    except Refusal as err:
        logging.error(str(err))
        sys.exit(2)
    except NothingKept as err:
        logging.error(str(err))
        sys.exit(1)
