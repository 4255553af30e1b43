"""Silence what C libraries write to the process's stdout (fd 1) while a block runs.

Some solvers behind CasADi print to the C-level stdout when they are built, e.g.
qpOASES's licence banner on every construction, even with ``printLevel = "none"``.
:func:`c_stdout_silenced` points fd 1 at ``/dev/null`` for the duration of the block
and flushes the C stdio buffers before and after, so nothing written inside the block
reaches the terminal (or, under ``workbench``'s ``--json`` mode, stderr).

It only touches fd 1: stderr, and the progress bar drawn on it, are unaffected.  Keep
the blocks short (one solver construction): output another thread writes to stdout
meanwhile is discarded too.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator

__all__ = ["c_stdout_silenced"]


def _fflush_all() -> None:
    """``fflush(NULL)``: write out every C stdio buffer (a no-op where libc is unknown)."""
    with contextlib.suppress(Exception):
        ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def c_stdout_silenced() -> Iterator[None]:
    """Discard everything written to file descriptor 1 inside the ``with`` block.

    Python's ``sys.stdout`` is flushed first, so what was printed before the block
    still appears.  When fd 1 cannot be duplicated (closed), the block runs unchanged.
    """
    with contextlib.suppress(Exception):
        sys.stdout.flush()
    _fflush_all()
    try:
        saved = os.dup(1)
    except OSError:
        yield
        return
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, 1)
        finally:
            os.close(devnull)
        yield
    finally:
        _fflush_all()
        os.dup2(saved, 1)
        os.close(saved)
