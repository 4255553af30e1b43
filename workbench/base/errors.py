"""Exceptions raised by the workbench."""

from __future__ import annotations


class WorkbenchError(ValueError):
    """Bad input: the message names the argument (or file field) and what was expected."""


class SolverError(RuntimeError):
    """A numerical back-end could not finish; carries the back-end's status."""

    def __init__(self, message: str, status: str = "failed") -> None:
        super().__init__(message)
        self.status = status
