"""State observers for the dual model (thesis sec. 2.7, Qi & Fisher 1993; ch. 5 later).

Minimal for now: the deadbeat observer that sec. 2.7 (Fig. 2.6) uses to
stabilise the unstable Case 2, and the DMC observer it generalises.  Chapter 5
(sec. 5.4: the observer structure of the dual model, the beta observer
``K = 1 + beta (K_db - 1)``, ``N_FB``, Kalman and Lee-Morari gains) extends
this module; the form and the conventions below are the contract.

Form (the one :func:`workbench.simulate.simulate` uses for a gain matrix ``L``)::

    X(k|k-1) = Phi X(k-1) + theta du(k-1)                 (prediction)
    X(k)     = X(k|k-1) + L (y(k) - H X(k|k-1))           (correction)

so the estimation error ``e = X - X_true`` of an exact model obeys
``e(k) = (I - L H) Phi e(k-1)``.  *Deadbeat* means ``(I - L H) Phi`` is
nilpotent: the error vanishes after at most ``n + 1`` samples.

Deadbeat gain from the structure.  For every dual model the observability
matrix of a block is the identity (eq. 2.17), so Ackermann's formula for the
predictor form gives ``L_p = Phi^(n+1) e_(n+1)``; the filter form needs
``Phi L = L_p`` (``(I - L H) Phi`` and ``Phi (I - L H)`` share their non-zero
eigenvalues), solved by the last column of ``Phi^n``::

    L = Phi^n e_(n+1),   i.e.  L_1 = 1,  L_i = r_1 L_(i-1) + .. + r_nr L_(i-nr)

(``L_i = 0`` for ``i < 1``): the impulse response of ``1 / (1 - r_1 q^-1 - ..)``.
The measured output replaces ``Ym(k|k)`` and the innovation is propagated into
the future predictions by the slow model.  For the DMC model (``r_1 = 1``)
this is ``L = [1 .. 1]``, the DMC bias correction.  The recursion is exact
(no matrix powers, no pole placement with repeated poles at 0).

MIMO models are handled block by block (``Phi`` is block diagonal and ``H``
selects each block's first state, so the observer decouples per output).  The
steady-state state of eq. 2.14 is unobservable (no prediction depends on it):
its eigenvalue 1 cannot be moved by any ``L``.  Its gain is set to
``1 / A2(1)``, the limit of ``L_i``, so that a state whose steady-state entry
equals the limit of its predictions stays so after the correction; on that
invariant subspace the error dynamics are nilpotent.  This needs a stable
``A2`` (so that the limit exists).
"""

from __future__ import annotations

import numpy as np

from workbench.dualmodel import DualModel
from workbench.errors import WorkbenchError

__all__ = ["deadbeat", "dmc", "error_dynamics"]


def _ar_impulse(r: np.ndarray, m: int) -> np.ndarray:
    """``L_1 .. L_m`` with ``L_1 = 1`` and ``L_i = sum_j r_j L_(i-j)``."""
    L = np.zeros(m)
    for i in range(m):
        acc = 1.0 if i == 0 else 0.0
        for j, rj in enumerate(r, start=1):
            if i - j >= 0:
                acc += rj * L[i - j]
        L[i] = acc
    return L


def _check_model(model) -> DualModel:
    if not isinstance(model, DualModel):
        raise WorkbenchError(f"model: expected a DualModel, got {type(model).__name__}")
    if any(model.d):
        raise WorkbenchError(
            "model: the observer needs states that start at Ym(k|k) (no dead-time shift, "
            f"d = 0); got d = {list(model.d)}"
        )
    return model


def deadbeat(model: DualModel) -> np.ndarray:
    """Deadbeat observer gain ``L`` (``nx x ny``) of a dual model (module docstring).

    Parameters
    ----------
    model : DualModel
        Incremental (eq. 2.13) or absolute-input (eq. 2.16) form, SISO or MIMO,
        with ``d = 0``; with the steady-state state of eq. 2.14 the slow
        polynomial of every output must be stable.

    Returns
    -------
    ndarray, shape (nx, ny)
        ``L`` with ``((I - L H) Phi)^(n+1) = 0`` on the prediction states; per
        output block ``L_1 = 1, L_i = sum_j r_j L_(i-j)``.

    Raises
    ------
    WorkbenchError
        Not a dual model, a dead-time shift ``d > 0``, or a steady-state state
        with an unstable / integrating slow polynomial.
    """
    model = _check_model(model)
    L = np.zeros((model.nx, model.ny))
    for j in range(model.ny):
        rows = model.prediction_rows(j)
        r = np.asarray(model.r[j], dtype=float)
        m = model.n[j] + 1
        L[rows, j] = _ar_impulse(r, m)
        if model.steady_state:
            A2 = _slow_polynomial(r, model.form)
            roots = np.roots(A2) if A2.size > 1 else np.zeros(0)
            if roots.size and np.max(np.abs(roots)) >= 1.0:
                raise WorkbenchError(
                    f"model: output {j} has a steady-state state (eq. 2.14) but an unstable or "
                    f"integrating slow polynomial A2 = {np.round(A2, 6).tolist()}; its "
                    "steady state is undefined"
                )
            L[model.ss_index(j), j] = 1.0 / float(np.sum(A2))
    return L


def _slow_polynomial(r: np.ndarray, form: str) -> np.ndarray:
    """``A2`` from the last-row coefficients (``r`` holds ``A2 Delta`` or ``A2``)."""
    poly = np.concatenate([[1.0], -r])
    if form == "absolute":
        return poly
    # divide A2 Delta by Delta = 1 - q^-1 (exact: A2 Delta has a root at q = 1)
    q, rem = np.polynomial.polynomial.polydiv(poly, [1.0, -1.0])
    if np.max(np.abs(rem), initial=0.0) > 1e-9 * max(1.0, np.max(np.abs(poly))):
        raise WorkbenchError("model: the last row is not of the form A2 Delta (eq. 2.13)")
    return np.asarray(q, dtype=float)


def dmc(model: DualModel) -> np.ndarray:
    """The DMC observer ``L = [1 .. 1]`` per output block (bias correction of every state).

    Equals ``simulate(..., observer="dmc")`` for ``d = 0`` because ``Phi 1 = 1``
    for every incremental dual model.
    """
    model = _check_model(model)
    L = np.zeros((model.nx, model.ny))
    for j, blk in enumerate(model.blocks):
        L[blk, j] = 1.0
    return L


def error_dynamics(model: DualModel, L) -> np.ndarray:
    """``(I - L H) Phi``, the estimation-error map of the filter-form observer."""
    L = np.asarray(L, dtype=float).reshape(model.nx, model.ny)
    return (np.eye(model.nx) - L @ model.H) @ model.Phi
