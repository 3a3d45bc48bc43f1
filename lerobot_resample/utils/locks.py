"""One writer per output: an exclusive lock beside it, held for the whole run.

Two runs writing one dataset at once interleave their files into a dataset neither of them wrote
(two `collect`s on one root left an `info.json` of 60 episodes whose parquet LeRobot could not
read), and two `augment`s on one output would share its journal. So every command that writes an
output holds `.<name>.lock` in the output's parent folder from its checks to its last write, and a
second writer is refused at once, naming the holder's pid.

The lock is `fcntl.flock` on that file. It belongs to the open file, so the kernel releases it
however the holder ends, `kill -9` included: a lock left by a dead run is free for the next one,
with no pid to trust. A run that ends normally removes the file; a taker checks that the file it
locked is still the one at the path (a run that opened it just before it was removed retries).
The lock is opened without following a symbolic link: a link planted at its path is refused, and
its target is never truncated.
"""

from __future__ import annotations

import errno
import fcntl
import os
from pathlib import Path

from ..errors import Refusal


def lock_path(root: Path) -> Path:
    return root.parent / f".{root.name}.lock"


class OutputLock:
    """Holds the output `root` for this process from construction until `release()` (or the end of
    a `with` block).

    Raises:
        Refusal: another live process holds it (naming its pid), or the folder beside the
            output cannot be written (naming `flag`); nothing has been changed then.
    """

    def __init__(self, root: str | Path, flag: str):
        self.root = Path(root)
        # Keyed on the resolved path: `out`, `./out` and `/abs/out` are one output.
        self.path = lock_path(self.root.resolve())
        self._fd: int | None = None
        while self._fd is None:
            fd = self._open(flag)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "not yet recorded"
                os.close(fd)
                raise Refusal(
                    f"{flag}={self.root} is being written by another run (pid {holder}): wait for it to "
                    "finish, or choose another folder."
                ) from None
            if self._is_at_path(fd):
                self._fd = fd
            else:  # its holder removed it between our open and our lock: take the new one
                os.close(fd)
        try:
            os.ftruncate(self._fd, 0)
            os.pwrite(self._fd, f"{os.getpid()}\n".encode(), 0)
        except OSError as err:  # a full disk (ENOSPC) or quota: leave no lock behind
            self.release()
            raise Refusal(
                f"{flag}={self.root}: cannot record this run's lock in {self.path.parent} ({err.strerror}): "
                "free some space or choose another folder."
            ) from None

    def _open(self, flag: str) -> int:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # O_NOFOLLOW: a link planted at the lock's path would have us truncate its target.
            return os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        except OSError as err:
            if err.errno == errno.ELOOP:
                raise Refusal(
                    f"{flag}={self.root}: its lock file {self.path} is a symbolic link, which no run of ours "
                    "makes: remove the link, or choose another folder."
                ) from None
            raise Refusal(
                f"{flag}={self.root}: cannot write in {self.path.parent} ({err.strerror}): choose a "
                "folder this user can write to."
            ) from None

    def _is_at_path(self, fd: int) -> bool:
        try:
            return os.lstat(self.path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            return False

    def release(self) -> None:
        if self._fd is not None:
            self.path.unlink(missing_ok=True)  # while still held, so no one holds a removed file
            os.close(self._fd)  # closing the file releases the lock
            self._fd = None

    def __enter__(self) -> OutputLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()
