"""Silence what is written to stdout while a block runs, at the Python and the C level.

Some solvers behind CasADi print when they are built, e.g. qpOASES's licence
banner on every construction, even with ``printLevel = "none"``.  CasADi's Python
bindings route such output through Python's ``sys.stdout`` (``PySys_WriteStdout``),
while plain C code writes to file descriptor 1.  :func:`c_stdout_silenced` replaces
``sys.stdout`` by a sink and points fd 1 at ``/dev/null`` for the duration of the
block, flushing the C stdio buffers before and after, so nothing written inside the
block reaches the terminal (or, under ``workbench``, which sends stdout to stderr
while it computes, stderr).

Only stdout is touched: stderr, and the progress bar drawn on it, are unaffected.
Keep the blocks short (one solver construction): output another thread writes to
stdout meanwhile is discarded too.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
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
    """Discard everything written to stdout (``sys.stdout`` and fd 1) inside the block.

    Python's ``sys.stdout`` is flushed first, so what was printed before the block
    still appears.  When fd 1 cannot be duplicated (closed), only ``sys.stdout`` is
    replaced.
    """
    with contextlib.suppress(Exception):
        sys.stdout.flush()
    _fflush_all()
    with contextlib.redirect_stdout(io.StringIO()):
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
