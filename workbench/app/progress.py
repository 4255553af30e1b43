"""A progress bar for long runs (report, sweeps, ``verify``), on stderr.

:class:`Progress` draws ``label [#####.....] k/N  elapsed`` on one line of
stderr, redrawn in place (with ``delay``, only once that many seconds have passed, so
work shorter than about a second prints nothing).  It is silent when ``quiet`` is set,
when stderr is not a terminal (CI logs, pipes, ``--json`` consumers) or when the environment
sets ``WORKBENCH_PROGRESS=0``; ``WORKBENCH_PROGRESS=1`` forces it on (tests).
It never writes to stdout, so ``--json`` output stays one document.
"""

from __future__ import annotations

import os
import sys
import time
from typing import IO

__all__ = ["Progress", "enabled"]

ENV = "WORKBENCH_PROGRESS"


def enabled(quiet: bool = False, stream: IO[str] | None = None) -> bool:
    """Whether a bar is drawn: not ``quiet``, and stderr is a TTY (or forced by :data:`ENV`)."""
    if quiet:
        return False
    forced = os.environ.get(ENV)
    if forced in ("0", "1"):
        return forced == "1"
    stream = sys.stderr if stream is None else stream
    return bool(getattr(stream, "isatty", lambda: False)())


class Progress:
    """Counter with a one-line bar on stderr (a no-op when disabled).

    Parameters
    ----------
    total : int
        Number of steps (``>= 0``).
    label : str
    quiet : bool
        Never draw.
    stream : file, optional
        Default ``sys.stderr``.
    """

    width = 24

    def __init__(self, total: int, label: str = "", *, quiet: bool = False,
                 stream: IO[str] | None = None, delay: float = 0.0) -> None:
        self.total = max(int(total), 0)
        self.label = label
        self.done = 0
        self.stream = sys.stderr if stream is None else stream
        self.active = enabled(quiet, self.stream) and self.total > 0
        self.delay = float(delay)
        self._drawn = False
        self._t0 = time.perf_counter()

    def __enter__(self) -> Progress:
        self._draw()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def advance(self, n: int = 1, note: str = "") -> None:
        """Count ``n`` finished steps and redraw (``note``: e.g. the last item's id)."""
        self.done = min(self.total, self.done + n)
        self._draw(note)

    def stage(self, note: str) -> None:
        """Name the step now running (redraw without counting)."""
        self._draw(note)

    def _draw(self, note: str = "") -> None:
        if not self.active:
            return
        # ``delay``: nothing is drawn before that many seconds have passed, so short work
        # stays silent (display only: no result depends on it)
        if not self._drawn and time.perf_counter() - self._t0 < self.delay:
            return
        self._drawn = True
        frac = self.done / self.total
        bar = "#" * round(frac * self.width)
        line = (f"\r{self.label} [{bar:<{self.width}}] {self.done}/{self.total} "
                f"{time.perf_counter() - self._t0:5.1f}s {note[:40]:<40}")
        self.stream.write(line)
        self.stream.flush()

    def close(self) -> None:
        """End the line (once)."""
        if self.active and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
        self.active = False
