"""A Lyapunov certificate for the switched (piecewise-affine) constrained loop (sec. 7.3).

For a fixed setpoint the constrained MPC loop is piecewise affine on the critical regions:
``x(k+1) = A_i x(k) + c_i`` for ``x`` in ``X_i = {E_i x <= f_i}`` (coordinates shifted so
that the equilibrium is ``x = 0``).  Every ``A_i`` Schur stable is necessary, not
sufficient: switching between stable laws can diverge.  This module searches, as SDPs in
cvxpy solved by Clarabel,

1. a common quadratic ``V(x) = x' P x``: ``P >= I`` and, for every mode,
   ``A_i' P A_i - P <= -margin I`` when ``c_i = 0`` (the mode's region touches the
   equilibrium), else, on ``[x; 1]`` with the S-procedure on the region,
   ``Abar_i' Pbar Abar_i - Pbar + Ebar_i' U_i Ebar_i <= -margin I`` (``Ebar_i = [-E_i, f_i]``,
   ``U_i >= 0`` elementwise, symmetric, zero diagonal): then ``V(x+) - V(x) <=
   -margin |x|^2`` on ``X_i``;
2. a piecewise quadratic ``V_i([x; 1]) = [x; 1]' Pbar_i [x; 1]``, positive on its region
   (S-procedure) and decreasing along every transition ``i -> j`` (S-procedure on
   ``X_i`` and the preimage ``{x : A_i x + c_i in X_j}``); in discrete time the decrease
   along every transition is all that is needed, so no continuity across facets is imposed
   (a point on a shared facet satisfies the conditions of both regions).

The solver's answer is never taken on trust: :func:`check` recomputes every LMI block at
the returned matrices (multipliers clipped to ``>= 0``) and accepts only if each block's
largest eigenvalue is below ``-CHECK_MARGIN`` times the requested margin and every
``Pbar`` is positive as required.  Verdicts say exactly what is proved:

* ``"certified: every trajectory that stays in the explored box converges"``;
* ``"not certified: per-region verdicts only (necessary, not sufficient)"``;
* ``"diverging switching trajectory found by simulation"`` (the trajectory is returned).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from workbench.errors import WorkbenchError

__all__ = ["PWASystem", "Certificate", "certify", "check", "find_divergence", "mpc_pwa",
           "LMI_MARGIN", "CHECK_MARGIN", "OFFSET_RTOL", "POS_ATOL", "GROWTH"]

LMI_MARGIN = 1e-3
"""Strictness of the LMIs, relative to ``P >= I``: decrease ``<= -LMI_MARGIN |x|^2``."""

CHECK_MARGIN = 0.5
"""The independent check requires every block's largest eigenvalue ``<= -CHECK_MARGIN *
LMI_MARGIN`` (half the requested margin: the solver's tolerance is far below it)."""

OFFSET_RTOL = 1e-9
"""A mode is linear (its region touches the equilibrium) when ``|c_i| <= OFFSET_RTOL (1 +
|f_i|)``."""

POS_ATOL = 1e-9
"""The positivity blocks are accepted when ``V_i([x; 1]) >= (1 - CHECK_MARGIN) |x|^2 -
POS_ATOL max(1, |Pbar|_max) (1 + |x|^2)`` on ``X_i`` (rounding of the solver's answer on
the constant direction, where no margin can be asked).  Bounded below is all the argument
needs: ``V`` decreases by at least ``CHECK_MARGIN * LMI_MARGIN |x|^2`` per step, so the sum
of ``|x(k)|^2`` along a trajectory that stays in the box is finite and ``x(k) -> 0``."""

GROWTH = 1e3
"""A simulated switching trajectory diverges when its norm grows by this factor while it
stays in the box."""

VERDICTS = ("certified: every trajectory that stays in the explored box converges",
            "not certified: per-region verdicts only (necessary, not sufficient)",
            "diverging switching trajectory found by simulation")


@dataclass(frozen=True, eq=False)
class PWASystem:
    """``x+ = A[i] x + c[i]`` on ``{E[i] x <= f[i]}``; equilibrium at ``x = 0``."""

    A: list
    c: list
    E: list
    f: list
    box: float = np.inf

    def __post_init__(self):
        n = len(self.A)
        if not (len(self.c) == len(self.E) == len(self.f) == n) or n == 0:
            raise WorkbenchError("PWASystem: expected one A, c, E, f per mode (at least one)")

    @property
    def n(self) -> int:
        return int(np.asarray(self.A[0]).shape[0])

    def linear(self, i: int) -> bool:
        return bool(np.abs(self.c[i]).max(initial=0.0)
                    <= OFFSET_RTOL * (1 + np.abs(self.f[i]).max(initial=0.0)))

    def mode(self, x: np.ndarray, tol: float = 1e-12) -> int:
        for i, (E, f) in enumerate(zip(self.E, self.f, strict=True)):
            if np.all(E @ x <= f + tol * (1 + np.abs(f))):
                return i
        return -1


@dataclass(frozen=True, eq=False)
class Certificate:
    kind: str                       # "common" or "piecewise"
    P: list                         # Pbar_i ((n+1) x (n+1)), one (common) or one per mode
    U: dict                         # multipliers of the S-procedure per block
    blocks: dict = field(default_factory=dict)   # block -> largest eigenvalue (check)


def _bar(A, c):
    n = A.shape[0]
    out = np.zeros((n + 1, n + 1))
    out[:n, :n], out[:n, n], out[n, n] = A, c, 1.0
    return out


def _ebar(E, f):
    return np.hstack([-np.asarray(E, float), np.asarray(f, float)[:, None]])


def _blocks(sys: PWASystem, kind: str, P: list, U: dict) -> dict:
    """Every LMI block ``(name) -> symmetric matrix`` at given matrices (numpy or cvxpy)."""
    n = sys.n
    Ix = np.zeros((n + 1, n + 1))
    Ix[:n, :n] = np.eye(n)
    out = {}
    m = len(sys.A)
    if kind == "common":
        Pb = P[0]
        for i in range(m):
            Ab = _bar(np.asarray(sys.A[i], float), np.asarray(sys.c[i], float))
            Eb = _ebar(sys.E[i], sys.f[i])
            if sys.linear(i):
                Ai = np.asarray(sys.A[i], float)
                out[("dec", i)] = Ai.T @ Pb[:n, :n] @ Ai - Pb[:n, :n] + LMI_MARGIN * np.eye(n)
            else:
                out[("dec", i)] = (Ab.T @ Pb @ Ab - Pb + Eb.T @ U[("dec", i)] @ Eb
                                   + LMI_MARGIN * np.eye(n + 1))
        out[("pos", 0)] = np.eye(n) - Pb[:n, :n]
        return out
    for i in range(m):
        Eb = _ebar(sys.E[i], sys.f[i])
        out[("pos", i)] = Ix - P[i] + Eb.T @ U[("pos", i)] @ Eb
    for i, j in _transitions(sys):
        Ab = _bar(np.asarray(sys.A[i], float), np.asarray(sys.c[i], float))
        Eb = np.vstack([_ebar(sys.E[i], sys.f[i]), _ebar(sys.E[j], sys.f[j]) @ Ab])
        marg = LMI_MARGIN * (Ix if sys.linear(i) else np.eye(n + 1))
        out[("dec", i, j)] = Ab.T @ P[j] @ Ab - P[i] + Eb.T @ U[("dec", i, j)] @ Eb + marg
    return out


def _transitions(sys: PWASystem) -> list:
    """Pairs ``(i, j)`` with a point of ``X_i`` mapped into ``X_j`` (one LP each)."""
    from scipy.optimize import linprog

    out = []
    n = sys.n
    for i, j in itertools.product(range(len(sys.A)), repeat=2):
        A, c = np.asarray(sys.A[i], float), np.asarray(sys.c[i], float)
        G = np.vstack([sys.E[i], np.asarray(sys.E[j]) @ A])
        h = np.r_[sys.f[i], np.asarray(sys.f[j]) - np.asarray(sys.E[j]) @ c]
        res = linprog(np.zeros(n), A_ub=G, b_ub=h, bounds=[(None, None)] * n, method="highs")
        if res.status == 0:
            out.append((i, j))
    return out


def _solve(sys: PWASystem, kind: str):
    import cvxpy as cp

    n = sys.n
    m = len(sys.A)
    k = 1 if kind == "common" else m
    P = [cp.Variable((n + 1, n + 1), symmetric=True) for _ in range(k)]
    cons = []
    U: dict = {}

    def mult(rows):
        V = cp.Variable((rows, rows), symmetric=True)
        cons.extend([V >= 0, cp.diag(V) == 0])
        return V

    if kind == "common":
        cons += [P[0][:n, n] == 0, P[0][n, n] == 0]
        for i in range(m):
            if not sys.linear(i):
                U[("dec", i)] = mult(len(sys.f[i]))
    else:
        for i in range(m):
            U[("pos", i)] = mult(len(sys.f[i]))
            if sys.linear(i):
                cons += [P[i][:n, n] == 0, P[i][n, n] == 0]
        for i, j in _transitions(sys):
            U[("dec", i, j)] = mult(len(sys.f[i]) + len(sys.f[j]))
    for B in _blocks(sys, kind, P, U).values():
        S = (B + B.T) / 2
        cons.append(S << 0)
    prob = cp.Problem(cp.Minimize(sum(cp.trace(p[:n, :n]) for p in P)), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return None, f"solver error: {exc}"
    if prob.status not in ("optimal", "optimal_inaccurate"):
        return None, f"SDP {prob.status}"
    return Certificate(kind, [np.array(p.value) for p in P],
                       {key: np.array(v.value) for key, v in U.items()}), prob.status


def check(sys: PWASystem, cert: Certificate) -> tuple[bool, dict]:
    """Independent check of a certificate: eigenvalues of every LMI block at its matrices.

    Multipliers are clipped to ``>= 0`` with zero diagonal and every ``Pbar`` symmetrised
    before the blocks are formed; accepted when every block's largest eigenvalue is
    ``<= -CHECK_MARGIN * LMI_MARGIN`` (the blocks include the margin, so the decrease holds
    with at least half of it) and every positivity block within :data:`POS_ATOL`."""
    P = [(p + p.T) / 2 for p in cert.P]
    U = {}
    for key, v in cert.U.items():
        w = np.maximum((v + v.T) / 2, 0.0)
        np.fill_diagonal(w, 0.0)
        U[key] = w
    if cert.kind == "common":
        n = sys.n
        P = [P[0].copy()]
        P[0][:n, n] = P[0][n, :n] = 0.0
        P[0][n, n] = 0.0
    lam = {}
    ok = True
    n = sys.n
    scale = max(1.0, max(float(np.abs(p).max()) for p in P))
    for name, B in _blocks(sys, cert.kind, P, U).items():
        S = (B + B.T) / 2
        if name[0] == "pos":
            # asked V >= |x|^2; accepted V >= (1 - CHECK_MARGIN) |x|^2 - POS_ATOL ||P||
            S = S.copy()
            S[:n, :n] -= CHECK_MARGIN * np.eye(n)
            thr = POS_ATOL * scale
        else:
            thr = -CHECK_MARGIN * LMI_MARGIN
        lam[name] = float(np.linalg.eigvalsh(S)[-1])
        ok &= lam[name] <= thr
    return bool(ok), lam


def find_divergence(sys: PWASystem, *, starts: int = 200, steps: int = 200,
                    seed: int = 0) -> np.ndarray | None:
    """A simulated switching trajectory whose norm grows by :data:`GROWTH` inside the box.

    Starts: seeded random directions at ``1e-4`` of the box (or of 1 when it is infinite),
    so that a trajectory can grow by ``GROWTH`` and stay inside.  Returns the trajectory
    (``(steps + 1, n)``) or ``None``."""
    rng = np.random.default_rng(seed)
    r0 = 1e-4 * (sys.box if np.isfinite(sys.box) else 1.0)
    for _ in range(starts):
        x = rng.standard_normal(sys.n)
        x *= r0 / np.linalg.norm(x)
        traj = [x]
        for _ in range(steps):
            i = sys.mode(x)
            if i < 0:
                break
            x = np.asarray(sys.A[i], float) @ x + np.asarray(sys.c[i], float)
            traj.append(x)
            if np.abs(x).max() > sys.box:
                break
            if np.linalg.norm(x) >= GROWTH * np.linalg.norm(traj[0]):
                return np.array(traj)
    return None


def certify(sys: PWASystem) -> dict:
    """Common quadratic, then piecewise quadratic; a divergence search when neither holds.

    Returns ``verdict`` (one of the module's three), ``kind``, ``checked`` (the independent
    check's largest block eigenvalue), ``attempts`` (per kind: solver status, check), and
    ``trajectory`` when a diverging one was found."""
    attempts = {}
    for kind in ("common", "piecewise"):
        cert, status = _solve(sys, kind)
        if cert is None:
            attempts[kind] = {"status": status}
            continue
        ok, lam = check(sys, cert)
        attempts[kind] = {"status": status, "check": ok, "max_eig": max(lam.values())}
        if ok:
            return {"verdict": VERDICTS[0], "kind": kind, "attempts": attempts,
                    "margin": LMI_MARGIN, "_certificate": cert}
    traj = find_divergence(sys)
    if traj is not None:
        return {"verdict": VERDICTS[2], "kind": None, "attempts": attempts,
                "trajectory": traj.tolist()}
    return {"verdict": VERDICTS[1], "kind": None, "attempts": attempts}


def mpc_pwa(ctrl, emp, setpoint) -> tuple[PWASystem, dict]:
    """The constrained MPC loop for a fixed setpoint as a :class:`PWASystem`.

    State: the coordinates ``w`` of ``z = [X; u(k-1)]`` in the space of the explicit law
    (``z = P_z w``; the reachable space is invariant under every closed loop), shifted by
    the equilibrium ``w*`` of the region that contains it.  Mode ``i``: ``z+ = (Phi_a +
    B_a C D_z,i) z + B_a C (D_r,i Y_sp + d_i)`` on the slice of region ``i`` at the
    setpoint; regions whose slice has no interior point (Chebyshev LP, scipy HiGHS,
    radius ``<= REGION_RTOL``) are left out.  ``emp`` is an
    :class:`~workbench.analysis.explicit.ExplicitMPC`.
    """
    from scipy.optimize import linprog

    from workbench.analysis import constrained as cs

    model = ctrl.model
    nz = model.nx + model.nu
    st = cs._structure(ctrl, 1e-10)
    P = emp.P
    colz = np.abs(P[:nz]).max(axis=0) > 0
    if np.any(np.abs(P[nz:, colz]) > 0) or np.any(np.abs(P[:nz, ~colz]) > 0):
        raise WorkbenchError("emp: the parameter basis does not split into state and setpoint")
    r = np.atleast_1d(np.asarray(setpoint, float))
    if r.size != model.ny:
        raise WorkbenchError(f"setpoint: expected {model.ny} values, got {r.size}")
    Ysp = np.concatenate([np.full(Pj, r[j]) for j, Pj in enumerate(ctrl.P)])
    Pr = P[nz:, ~colz]
    s, *_ = np.linalg.lstsq(Pr, Ysp, rcond=None)
    if np.abs(Pr @ s - Ysp).max() > 1e-9 * (1 + np.abs(Ysp).max()):
        raise WorkbenchError("setpoint: not in the parameter space of the law")
    Pz = P[:nz, colz]
    Pzi = np.linalg.pinv(Pz)
    ends = np.r_[emp.starts[1:], emp.E.shape[0]]
    modes = []
    for i, (a0, a1) in enumerate(zip(emp.starts, ends, strict=True)):
        E, f = emp.E[a0:a1], emp.f[a0:a1]
        Ew, fw = E[:, colz], f - E[:, ~colz] @ s
        nw = Ew.shape[1]
        nrm = np.linalg.norm(Ew, axis=1)
        res = linprog(np.r_[np.zeros(nw), -1.0], A_ub=np.column_stack([Ew, nrm]), b_ub=fw,
                      bounds=[(None, None)] * nw + [(None, emp.meta["box"])], method="highs")
        if res.status != 0 or -res.fun <= cs.REGION_RTOL:
            continue
        D, d = emp.D[i], emp.d[i]
        Acl = st.Phi_a + st.B_a @ emp.C @ D[:, :nz]       # dU = D p + d, du = C dU
        b = st.B_a @ emp.C @ (D[:, nz:] @ Ysp + d)
        modes.append((i, Pzi @ Acl @ Pz, Pzi @ b, Ew, fw))
    eq = None
    for i, Aw, bw, Ew, fw in modes:
        try:
            w = np.linalg.solve(np.eye(Aw.shape[0]) - Aw, bw)
        except np.linalg.LinAlgError:
            continue
        if np.all(Ew @ w <= fw + 1e-9 * (1 + np.abs(fw))):
            eq = (i, w)
            break
    if eq is None:
        raise WorkbenchError("setpoint: no region holds an equilibrium of its own law")
    w0 = eq[1]
    sysm = PWASystem(A=[m[1] for m in modes],
                     c=[m[1] @ w0 + m[2] - w0 for m in modes],
                     E=[m[3] for m in modes], f=[m[4] - m[3] @ w0 for m in modes],
                     box=float(emp.meta["box"]))
    return sysm, {"regions": [m[0] for m in modes], "equilibrium_region": eq[0],
                  "equilibrium": (Pz @ w0).tolist()}
