"""Exceptions raised by the workbench."""

from __future__ import annotations


class WorkbenchError(ValueError):
    """Bad input: the message names the argument (or file field) and what was expected.

    Examples
    --------
    A control horizon longer than the prediction horizon is refused, naming ``M``:

    >>> import workbench as wb
    >>> model = wb.DualModel.from_plant(wb.tf([2.0], [5.0, 1.0], Ts=1.0), n=4, slow="exact")
    >>> try:
    ...     wb.unconstrained(model, P=3, M=5)
    ... except wb.WorkbenchError as exc:
    ...     print(exc)
    M: each control horizon must be <= P (got M=[5], P=[3])
    >>> issubclass(wb.WorkbenchError, ValueError)
    True
    """


class SolverError(RuntimeError):
    """A numerical back-end could not finish; carries the back-end's status.

    Examples
    --------
    A Kalman filter for a noise model that does not excite the integrator of the
    incremental model (``W = 0``) has no stabilising Riccati solution (eq. 5.16):

    >>> import workbench as wb
    >>> model = wb.DualModel.from_plant(wb.tf([2.0], [5.0, 1.0], Ts=1.0), n=4, slow="exact")
    >>> try:
    ...     wb.kalman(model, W=0.0)
    ... except wb.SolverError as exc:
    ...     print(type(exc).__name__, exc.status in {"not-stabilising", "no-solution"})
    SolverError True

    (Which of the two statuses comes out depends on whether the LAPACK behind scipy's
    Riccati solver gives up or returns the non-stabilising solution; either is reported.)
    """

    def __init__(self, message: str, status: str = "failed") -> None:
        super().__init__(message)
        self.status = status
