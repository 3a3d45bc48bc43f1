"""Names that become paths: repo ids, experiment, task and variant names, checked before use.

A repo id without `--<name>.root` is a folder under `$HF_LEROBOT_HOME`, an experiment's name is a
file under its report folder, a task's name is a run folder that a stage's clean-up may remove. A
`..`, a separator or an absolute path in any of them would put that folder somewhere else, so each
is refused, naming its flag, before anything is written.
"""

import os
import re
from pathlib import Path

from huggingface_hub.utils import HFValidationError, validate_repo_id

from ..errors import Refusal

# One path component: starts with a letter or digit, then letters, digits, '_', '-', '.'.
_PART = r"[A-Za-z0-9][A-Za-z0-9_.-]*"
_NAME = re.compile(_PART)
_REPO_ID = re.compile(f"{_PART}/{_PART}")
_ALLOWED = "letters, digits, '_', '-' and '.', starting with a letter or digit, no '..'"


def check_repo_id(repo_id: str, flag: str) -> None:
    """A Hub-style `<owner>/<name>` that stays one folder deep under `$HF_LEROBOT_HOME`."""
    if not _REPO_ID.fullmatch(repo_id) or ".." in repo_id:
        raise Refusal(f"{flag}={repo_id!r} is not a repo id: write <owner>/<name>, each part of {_ALLOWED}.")


def check_hub_repo_id(repo_id: str, flag: str) -> None:
    """A repo id the Hub accepts, as `huggingface_hub` validates it (no `--` or `..`, no `-` or `.`
    at either end of a part, at most 96 characters): a dataset written under another can never be
    pushed, and a dry run would promise a repo the Hub refuses."""
    try:
        validate_repo_id(repo_id)
    except HFValidationError as err:
        raise Refusal(f"{flag}={repo_id!r} is not a repo id the Hub accepts: {err}") from None


def check_name(name: str, flag: str) -> None:
    """A name that becomes one file or folder name (an experiment, a task, a variant)."""
    if not _NAME.fullmatch(name) or ".." in name:
        raise Refusal(f"{flag}: {name!r} names a folder: use {_ALLOWED}.")


def check_folder(folder: str, flag: str) -> None:
    """A folder flag that names a folder: an empty one would write into the working directory, and
    one through a symbolic link loop or a dangling link resolves nowhere (`check_resolvable`)."""
    if not folder.strip():
        raise Refusal(
            f"{flag} is empty: name a folder (an empty one would write into the working directory)."
        )
    check_resolvable(folder, flag)


def check_resolvable(path: str | Path, flag: str) -> None:
    """A path flag that resolves: no symbolic link loop on the way, and not a link to nothing.

    Raises:
        Refusal: naming the flag and the link, before anything reads or writes through it.
    """
    try:
        Path(path).resolve()
    except (RuntimeError, OSError) as err:  # Python 3.12 raises RuntimeError for a loop
        raise Refusal(
            f"{flag}={path} goes through a symbolic link loop ({err}): point it at a real folder."
        ) from None
    if Path(path).is_symlink() and not Path(path).exists():
        raise Refusal(
            f"{flag}={path} is a symbolic link to nothing ({os.readlink(path)}): point it at a real folder."
        )
