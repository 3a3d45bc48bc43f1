"""The project's own errors, and what a command makes of each.

- `Refusal`: bad input (a flag, a file, inputs that do not belong together), found before the work
  starts or, for what only loading can show, while loading. The command prints its one-line
  message, which names the flag or file and the fix, and exits 2. It is a `ValueError`, so library
  callers that catch `ValueError` keep working.
- `NothingKept`: the work ran and produced nothing to write (no recovery episode kept, no demo
  succeeded); one line, exit 1, and nothing is written.

Every other exception (ours by mistake, torch's, LeRobot's, a simulator's) is a bug or a failure
the user has to see whole: it keeps its traceback.
"""


class Refusal(ValueError):
    """Bad input, named with its flag and the fix: exit 2, one line."""


class NothingKept(RuntimeError):
    """The run finished without anything to write: exit 1, one line."""
