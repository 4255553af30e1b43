"""Dual-model order selection by the residual (thesis sec. 3.5.3).

The thesis chooses ``n`` by minimising the residual of the estimator's own
output predictions over the record::

    min_n  J(n) = sum_{k} [y(k) - y_hat(k)]^2,
    y_hat(k) = H X_hat(k),  X_hat(k+1) = Phi_k X_hat(k) + theta_k u(k) + K_k (y(k) - H X_hat(k))

i.e. the sum of squared one-step innovations of the DMEKF run with order ``n``
(:meth:`DMEKFResult.residual`).  "This procedure is straightforward since the
order is simply an integer in a finite range": :func:`select_order` runs the
DMEKF for every ``n`` of the range and returns the residuals and the minimiser.
A diverged run has residual ``inf``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from workbench.base import checks
from workbench.base.errors import WorkbenchError
from workbench.identification.ekf import DMEKFResult, Tuning, dmekf

__all__ = ["OrderSelection", "select_order"]


@dataclass(frozen=True, eq=False)
class OrderSelection:
    """Residual per model order (sec. 3.5.3, Fig. 3.3).

    Attributes
    ----------
    n : ndarray of int
        The orders tried.
    residual : ndarray
        ``J(n)``, sum of squared innovations from sample ``skip`` on (``inf`` if diverged).
    best_n : int
        The order with the smallest residual (the smallest such ``n`` on ties).
    results : tuple of DMEKFResult
        The runs, in the order of :attr:`n`.
    skip : int
        Samples left out of the residual at the start of the record.
    """

    n: np.ndarray
    residual: np.ndarray
    best_n: int
    results: tuple[DMEKFResult, ...]
    skip: int

    def result(self, n: int) -> DMEKFResult:
        """The DMEKF run of order ``n``."""
        idx = np.flatnonzero(self.n == n)
        if idx.size == 0:
            raise WorkbenchError(f"n: order {n} was not tried (tried {self.n.tolist()})")
        return self.results[int(idx[0])]


def select_order(
    u,
    y,
    n_range: Iterable[int],
    *,
    nr: int = 1,
    tuning: Tuning | None = None,
    skip: int = 0,
) -> OrderSelection:
    """Run the DMEKF for every ``n`` in ``n_range`` and pick the smallest residual.

    Parameters
    ----------
    u, y : array_like, shape (N,)
        Identification record.
    n_range : iterable of int
        Orders to try (each ``>= 0``; duplicates removed, sorted).
    nr : int
        Slow-model order (sec. 3.6: 1).
    tuning : Tuning, optional
        DMEKF tuning (see :class:`~workbench.identification.ekf.Tuning`).
    skip : int
        Leave the first ``skip`` innovations out of the residual (0: the thesis's sum
        over the whole record).

    Returns
    -------
    OrderSelection

    Examples
    --------
    >>> from workbench.identification import prbs, simulate_io
    >>> from workbench.model.plants import dtf
    >>> d = simulate_io(dtf([0.0, 0.5], [1.0, -0.5]), prbs(200, seed=0, hold=3))
    >>> select_order(d.u, d.y, range(1, 5)).best_n
    2
    """
    try:
        ns = sorted({int(v) for v in n_range})
    except (TypeError, ValueError) as exc:
        raise WorkbenchError(f"n_range: expected integers, got {n_range!r}") from exc
    if not ns or ns[0] < 0:
        raise WorkbenchError(f"n_range: expected a non-empty set of orders >= 0, got {ns}")
    skip = checks.integer(skip, "skip", 0)
    results = tuple(dmekf(u, y, n, nr=nr, tuning=tuning) for n in ns)
    if skip >= results[0].e.size:
        raise WorkbenchError(f"skip: {skip} leaves no samples of the {results[0].e.size}")
    J = np.array([res.residual(skip) for res in results])
    if not np.any(np.isfinite(J)):
        raise WorkbenchError("tuning: the DMEKF diverged for every order in n_range")
    best = ns[int(np.argmin(J))]
    return OrderSelection(n=np.array(ns), residual=J, best_n=int(best), results=results,
                          skip=int(skip))
