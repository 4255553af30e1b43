"""An exclusive lock on a report directory, held while it is read, merged and replaced.

The lock is ``fcntl.flock`` on ``.<name>.lock`` beside the directory (not inside it:
the directory itself is swapped for a new one, and a lock on a file inside it would
move away with the old copy).  A second ``workbench report`` on the same ``--out``
waits for the first to finish writing, then merges its studies into what the first
wrote.  The kernel drops the lock when its holder dies, even by SIGKILL, so a killed
run never blocks the next one.  The lock file is removed by the holder on release;
a waiter that wakes up on a removed file takes the lock again on the new one.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

__all__ = ["lock_path", "locked"]


def lock_path(out: str | os.PathLike[str]) -> Path:
    """The lock file of the report directory ``out``: ``<parent>/.<name>.lock``."""
    out = Path(out).absolute()
    return out.parent / f".{out.name}.lock"


@contextlib.contextmanager
def locked(out: str | os.PathLike[str]) -> Iterator[Path]:
    """Hold the exclusive lock of ``out`` for the ``with`` block (waits for it).

    Yields
    ------
    Path
        The lock file.
    """
    path = lock_path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            try:
                same = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
        except BaseException:
            os.close(fd)
            raise
        if same:
            break
        os.close(fd)   # the holder removed the file we waited on: lock the new one
    try:
        yield path
    finally:
        with contextlib.suppress(OSError):
            path.unlink()
        os.close(fd)
