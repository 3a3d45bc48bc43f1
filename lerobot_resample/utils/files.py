"""Atomic file writes: a reader finds the old file or the new one, never a half-written one.

Every file the package writes for another process to read (dataset sidecars, the rollout
journal, evaluation results, experiment stage markers, the base-policy sample cache) is written
under a temporary name next to its target and renamed over it; a rename within one file system
is atomic, so a crash or `kill -9` mid-write leaves the previous state intact.
"""

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def temporary_path(path: Path) -> Path:
    """The hidden name `path` is written under before it is renamed into place: this process's
    own, so two processes writing the same file never share one."""
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


@contextmanager
def atomic_path(path: str | Path, fsync: bool = False) -> Iterator[Path]:
    """A temporary path for the block to write to, renamed onto `path` when the block ends.

    Args:
        path: the file to create or replace.
        fsync: flush the written file to disk before the rename (for records that must survive
            a power loss, not only a crash of the process).

    Yields:
        The temporary path. It is removed if the block raises.
    """
    path = Path(path)
    tmp = temporary_path(path)
    try:
        yield tmp
        if fsync:
            with tmp.open("rb") as f:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write(path: str | Path, content: str | bytes, fsync: bool = False) -> None:
    """Write `content` (text as UTF-8) to `path` atomically."""
    with atomic_path(path, fsync) as tmp:
        tmp.write_bytes(content.encode() if isinstance(content, str) else content)
