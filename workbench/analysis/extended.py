"""Closed-loop poles of a design that are exact to the digits shown (issue 12, item 3).

:func:`workbench.model.poles.closed_loop_poles` is exact in *structure* (no
spurious poles from the nilpotent shift block), but its controllable poles are
only as accurate as the gain ``K_mpc`` they are formed from.  ``K_mpc`` is a
least-squares solve with the weighted dynamic matrix ``W`` (eqs. 4.3-4.5), so a
double-precision ``K`` carries an error of about ``cond(W) eps ||K||``.  For
Table 4.1, ``M = P = 20`` (``cond(A) = 7.4e14``) that moves the pole at the
plant's sampling zero ``-27/7`` to ``-3.85679``: wrong in the 4th digit.

:func:`design_poles` therefore

1. computes the poles in double precision with the first-order error bound
   ``kappa_i (eps ||F|| + ||Q^T theta|| dK)``, ``dK = cond(W) eps ||A*|| ||Phi_p||``
   (:attr:`PoleResult.error_bound`, ``kappa_i`` the eigenvalue condition
   numbers of the small controllable matrix ``F``);
2. when that bound exceeds :data:`EXACT_RTOL` ``* max(1, |z|)``, recomputes the
   whole design in ``mpmath`` with ``dps`` digits chosen from the bound: the step
   coefficients ``H Phi^(i-1) theta`` and the rows ``H Phi^i`` from the stored
   ``Phi, theta, H`` (the model's double entries taken as exact), ``W``, the
   least-squares solve (``mpmath.qr_solve``, Householder), ``K``, an orthonormal
   basis of the controllable subspace (Gram-Schmidt twice) and the small
   eigenproblem (``mpmath.eig``).  The error bound is the same first-order
   expression with ``u = 10^-dps``, plus the final rounding to double.

The structural (uncontrollable) poles come from the model's structure
(:meth:`DualModel.open_loop_poles`) either way.
"""

from __future__ import annotations

import math

import mpmath
import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.base.spectra import DEFAULT_TOL, MARGINAL_TOL, PoleResult, eig_condition, sort_poles
from workbench.base.tol import EPS
from workbench.design.mpc import UnconstrainedMPC
from workbench.model.poles import channel_balance, closed_loop_poles

__all__ = ["design_poles", "gain_error_bound", "EXACT_RTOL", "MAX_DPS", "MIN_DPS",
           "DPS_STEP", "MAX_EXTENDED_STATES"]


EXACT_RTOL = 1e-10
"""A double-precision pole is called exact when its error bound is at most
``EXACT_RTOL * max(1, |z|)`` (every digit the review and the studies print is
then right); otherwise it is recomputed in extended precision."""

MIN_DPS = 40
"""Fewest decimal digits of an extended-precision recomputation."""

DPS_STEP = 20
"""Extended precisions are multiples of this many digits."""

MAX_DPS = 400
"""Most decimal digits tried; a bound still too large then is reported as it is."""


MAX_EXTENDED_STATES = 120
"""Largest model (states) recomputed in extended precision; beyond it the double result is
returned with its bound and ``precision`` says so (mpmath cost grows like ``nx^3 P``)."""


def gain_error_bound(ctrl: UnconstrainedMPC) -> tuple[float, float]:
    """``(dK, cond(W))``: first-order bound ``cond(W) eps ||A*||_2 ||Phi_p||_2`` on the error of
    ``K_mpc`` (a backward-stable least-squares solve with the weighted matrix ``W``)."""
    W = _weighted(ctrl)
    s = np.linalg.svd(W, compute_uv=False)
    cw = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    dK = cw * EPS * float(np.linalg.norm(ctrl.A_star, 2) * np.linalg.norm(ctrl.Phi_p, 2))
    return dK, cw


def _weighted(ctrl: UnconstrainedMPC) -> np.ndarray:
    blocks = [np.sqrt(ctrl.gamma_y)[:, None] * ctrl.A]
    if np.any(ctrl.lam > 0):
        blocks.append(np.diag(np.sqrt(ctrl.lam)))
    return np.vstack(blocks)


def _mp(M: np.ndarray) -> mpmath.matrix:
    M = np.atleast_2d(np.asarray(M, dtype=float))
    out = mpmath.matrix(M.shape[0], M.shape[1])
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            out[i, j] = mpmath.mpf(float(M[i, j]))
    return out


def _to_np(M: mpmath.matrix) -> np.ndarray:
    return np.array([[complex(M[i, j]) for j in range(M.cols)] for i in range(M.rows)])


def _mp_design(ctrl: UnconstrainedMPC):
    """``(K, Phi, theta)`` in the working precision, the design rebuilt from ``Phi, theta, H``."""
    model = ctrl.model
    Phi, theta, H = _mp(model.Phi), _mp(model.theta), _mp(model.H)
    Ps, Ms = list(ctrl.P), list(ctrl.M)
    nu, nx = model.nu, model.nx
    Pmax = max(Ps)
    # markov[i] = H Phi^i theta (ny x nu), rows[j][i] = H_j Phi^(i+1)
    markov = []
    V = theta
    for _ in range(Pmax):
        markov.append(H * V)
        V = Phi * V
    A = mpmath.matrix(sum(Ps), sum(Ms))
    rows = []
    r0 = 0
    for j, Pj in enumerate(Ps):
        c0 = 0
        for l, Ml in enumerate(Ms):
            for i in range(Pj):
                for m in range(min(i + 1, Ml)):
                    A[r0 + i, c0 + m] = markov[i - m][j, l]
            c0 += Ml
        h = H[j, :]
        for _ in range(Pj):
            h = h * Phi
            rows.append(h)
        r0 += Pj
    Pp = mpmath.matrix(sum(Ps), nx)
    for i, h in enumerate(rows):
        for c in range(nx):
            Pp[i, c] = h[0, c]
    # the rebuilt matrices must be the design's (a check of the layout, not of precision)
    for name, mine, ref in (("A", A, ctrl.A), ("Phi_p", Pp, ctrl.Phi_p)):
        got = _to_np(mine).real
        scale = max(1.0, float(np.max(np.abs(ref))))
        if got.shape != ref.shape or np.max(np.abs(got - ref)) > 1e-9 * scale:
            raise WorkbenchError(f"ctrl: the extended-precision rebuild of {name} does not match "
                                 "the design (unsupported design variant)")
    nP, nM = sum(Ps), sum(Ms)
    sg = [mpmath.sqrt(mpmath.mpf(float(g))) for g in ctrl.gamma_y]
    lam = [mpmath.mpf(float(v)) for v in ctrl.lam]
    extra = nM if any(v > 0 for v in lam) else 0
    W = mpmath.matrix(nP + extra, nM)
    for i in range(nP):
        for c in range(nM):
            W[i, c] = sg[i] * A[i, c]
    for c in range(extra):
        W[nP + c, c] = mpmath.sqrt(lam[c])
    # first moves: K = C A* Phi_p with A* = W^+ [diag(sg); 0] = R^-1 Q^T [diag(sg); 0]
    # (Householder QR of W, once; the right-hand sides are the columns of diag(sg) Phi_p)
    Qw, Rw = mpmath.qr(W, mode="skinny")
    B = mpmath.matrix(nP + extra, nx)
    for i in range(nP):
        for c in range(nx):
            B[i, c] = sg[i] * Pp[i, c]
    X = Qw.T * B
    for c in range(nx):  # back substitution, R upper triangular (nM x nM)
        for i in range(nM - 1, -1, -1):
            acc = X[i, c]
            for k in range(i + 1, nM):
                acc -= Rw[i, k] * X[k, c]
            if Rw[i, i] == 0:
                raise WorkbenchError("ctrl: the weighted dynamic matrix is singular in "
                                     "extended precision")
            X[i, c] = acc / Rw[i, i]
    K = mpmath.matrix(nu, nx)
    firsts = np.cumsum([0] + Ms[:-1])
    for l in range(nu):
        for c in range(nx):
            K[l, c] = X[int(firsts[l]), c]
    return K, Phi, theta


def _mp_balanced(K, Phi, theta, d: np.ndarray, e: np.ndarray):
    """``(E^-1 K D, D^-1 Phi D, D^-1 theta E)``: the channel balance of
    :func:`~workbench.model.poles.channel_balance` (the one the double-precision split
    used), so the basis below spans the same, unit-free directions."""
    nx, nu = Phi.rows, theta.cols
    dm = [mpmath.mpf(float(x)) for x in d]
    em = [mpmath.mpf(float(x)) for x in e]
    Kb, Pb, tb = K.copy(), Phi.copy(), theta.copy()
    for r in range(nx):
        for c in range(nx):
            Pb[r, c] = Phi[r, c] * dm[c] / dm[r]
        for j in range(nu):
            tb[r, j] = theta[r, j] * em[j] / dm[r]
    for j in range(nu):
        for c in range(nx):
            Kb[j, c] = K[j, c] * dm[c] / em[j]
    return Kb, Pb, tb


def _mp_controllable(Phi, theta, K, nc: int, dps: int):
    """Eigenvalues of the closed loop on an orthonormal basis of ``span[theta, Phi theta, ..]``."""
    nx = Phi.rows
    Acl = Phi - theta * K
    thresh = mpmath.mpf(10) ** (-(dps // 3))
    basis: list = []
    block = [theta[:, c] for c in range(theta.cols)]
    while len(basis) < nc and block:
        new = []
        for v in block:
            w = v.copy()
            for _ in range(2):
                for q in basis + new:
                    w = w - q * (q.T * w)[0]
            nrm = mpmath.norm(w)
            if nrm > thresh * max(mpmath.mpf(1), mpmath.norm(v)) and len(basis) + len(new) < nc:
                new.append(w / nrm)
        if not new:
            break
        basis += new
        block = [Phi * q for q in new]
    if len(basis) != nc:
        raise WorkbenchError("ctrl: the extended-precision controllable subspace has dimension "
                             f"{len(basis)}, not the {nc} of the double-precision Krylov basis")
    Q = mpmath.matrix(nx, nc)
    for c, q in enumerate(basis):
        for i in range(nx):
            Q[i, c] = q[i]
    F = Q.T * Acl * Q
    ev = mpmath.eig(F, left=False, right=False)
    return [complex(z) for z in ev], _to_np(F).real, _to_np(Q.T * theta).real


def design_poles(
    ctrl: UnconstrainedMPC,
    *,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
    rtol: float = EXACT_RTOL,
) -> PoleResult:
    """Closed-loop poles of ``Phi - theta K_mpc`` (eq. 4.6) right to :data:`EXACT_RTOL`.

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        An unconstrained design (``gamma_s = 0`` for the extended-precision route).
    tol : float
        Relative Krylov tolerance (:func:`~workbench.base.spectra.controllable_basis`).
    marginal_tol : float
        Band around the unit circle called marginal.
    rtol : float
        Error bound (relative to ``max(1, |z|)``) above which the poles are recomputed
        in extended precision.

    Returns
    -------
    PoleResult
        ``precision`` is ``"double"`` or ``"mpmath-<dps>"``; ``error_bound`` bounds
        (to first order) the absolute error of every value in ``exact``.  When the
        extended route is not available (``gamma_s > 0``), the double result is
        returned with its (large) bound and ``precision`` says why.
    """
    if not isinstance(ctrl, UnconstrainedMPC):
        raise WorkbenchError(f"ctrl: expected an UnconstrainedMPC, got {type(ctrl).__name__}")
    if not (np.isfinite(rtol) and rtol > 0):
        raise WorkbenchError(f"rtol: expected a positive tolerance, got {rtol!r}")
    model = ctrl.model
    dK, _ = gain_error_bound(ctrl)
    pr = closed_loop_poles(model, ctrl.K, tol=tol, marginal_tol=marginal_tol, gain_error=dK)
    scale = max(1.0, float(np.max(np.abs(pr.exact)))) if pr.exact.size else 1.0
    if pr.error_bound <= rtol * scale or pr.controllable_dim == 0:
        return pr
    if ctrl.gamma_s > 0 or ctrl.solve != "exact" or model.nx > MAX_EXTENDED_STATES:
        why = ("gamma_s > 0" if ctrl.gamma_s > 0 else f"solve = {ctrl.solve!r}"
               if ctrl.solve != "exact" else f"nx > {MAX_EXTENDED_STATES}")
        return _replace(pr, precision=f"double (extended precision not available for {why})")
    ratio = pr.error_bound / (EPS * scale)
    # digits: 20 beyond the double-precision loss, rounded up to a multiple of DPS_STEP so that
    # rounding differences between BLAS builds do not change the precision used
    need = 20 + math.log10(max(ratio, 1.0)) if math.isfinite(ratio) else float(MAX_DPS)
    dps = int(min(MAX_DPS, max(MIN_DPS, DPS_STEP * math.ceil(need / DPS_STEP))))
    nc = pr.controllable_dim
    try:
        with mpmath.workdps(dps):
            d_b, e_b = channel_balance(model, ctrl.K)
            K, Phi, theta = _mp_balanced(*_mp_design(ctrl), d_b, e_b)
            ctrl_poles, F, Qt = _mp_controllable(Phi, theta, K, nc, dps)
    except WorkbenchError as exc:  # reported, never silent: the double result with its bound
        return _replace(pr, precision=f"double (extended precision failed: {exc})")
    _, kappa = eig_condition(F)
    u = 10.0 ** (-dps)
    kmax = float(np.max(kappa)) if np.all(np.isfinite(kappa)) else float("inf")
    # the same bound as in double precision, with the unit roundoff u in place of eps
    bound_mp = kmax * (u * float(np.linalg.norm(F, 2))
                       + float(np.linalg.norm(Qt, 2)) * dK * (u / EPS)
                       * float(np.max(d_b)) / float(np.min(e_b)))
    ctrl_arr = np.array(ctrl_poles, dtype=complex)
    ctrl_arr.imag[np.abs(ctrl_arr.imag) <= bound_mp] = 0.0  # real poles of a real matrix
    unctrl = pr.uncontrollable  # structural: the same as in double precision
    exact = sort_poles(np.concatenate([ctrl_arr, unctrl]))
    rounding = EPS * float(np.max(np.abs(exact))) if exact.size else 0.0
    return PoleResult(
        exact=exact, controllable=sort_poles(ctrl_arr), uncontrollable=sort_poles(unctrl),
        naive=pr.naive, controllable_dim=nc, tol=tol, marginal_tol=marginal_tol,
        matrix=pr.matrix, error_bound=max(bound_mp, rounding), precision=f"mpmath-{dps}",
    )


def _replace(pr: PoleResult, **kw) -> PoleResult:
    import dataclasses

    return dataclasses.replace(pr, **kw)
