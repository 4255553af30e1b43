"""Critical regions of sec. 7.3 against PPOPT's explicit MPC on the same parameter space.

Issue 12 item 6: regions on which dependent rows are all tight (LICQ fails) were missed.
The reference is PPOPT's combinatorial mpQP algorithm (Gupta et al. 2011) run on the
same QP, the same constraint rows and the same parameter space and box (orthonormal
coordinates of the normalised space of :func:`~workbench.analysis.constrained.
normalised_basis`): a set is a region there when PPOPT builds a full-dimensional
critical region for it.  Its sub-solvers are free software that install from PyPI: GLPK
(through ``cvxopt``) for the LPs, DAQP for QPs -- not its default, the commercial
``gurobipy``.
"""

from __future__ import annotations

import numpy as np
import pytest

from studies.cases import THIRD_ORDER
from workbench import design
from workbench.analysis import constrained as cs
from workbench.model.dualmodel import DualModel

ppopt = pytest.importorskip(
    "ppopt", reason="ppopt is not importable: install the dev extra (pip install -e .[dev])")
pytest.importorskip(
    "cvxopt", reason="cvxopt (GLPK, PPOPT's LP solver here) is not importable: install the "
                     "dev extra (pip install -e .[dev])")


def _ppopt_regions(ctrl, cons, space: str, box: float):
    """PPOPT's critical regions: ``{active set (sorted rows): (E, f)}`` with ``E a <= f``."""
    from ppopt.mp_solvers.solve_mpqp import mpqp_algorithm, solve_mpqp
    from ppopt.mpqp_program import MPQP_Program
    from ppopt.solver import Solver

    P, units = cs.normalised_basis(ctrl, cons, space, "constant")
    Qn = P / units[:, None]
    model = ctrl.model
    nP, nM = ctrl.A.shape
    A, Pp, W = ctrl.A, ctrl.Phi_p, ctrl.gamma_y
    H = A.T @ (W[:, None] * A) + np.diag(ctrl.lam)
    # cost ||e - A dU||_W^2 + dU' Lam dU, e = Ysp - Pp X, p = P a:  1/2 x'(2H)x + a'(lin)'x
    E = np.hstack([-Pp, np.zeros((nP, model.nu)), np.eye(nP)]) @ P
    lin = -2.0 * A.T @ (W[:, None] * E)
    F = np.hstack([cons.Bx, cons.Bu, np.zeros((cons.n_rows, nP))]) @ P
    # the box |Qn_j a| <= box of normalised parameter j (duplicate rows merged)
    qn = np.linalg.norm(Qn, axis=1)
    Qu = np.unique(np.column_stack([Qn[qn > 0] / qn[qn > 0, None], box / qn[qn > 0]]), axis=0)
    A_t = np.vstack([Qu[:, :-1], -Qu[:, :-1]])
    b_t = np.r_[Qu[:, -1], Qu[:, -1]].reshape(-1, 1)
    prog = MPQP_Program(cons.G, cons.b0.reshape(-1, 1), np.zeros((nM, 1)), lin, 2.0 * H,
                        A_t, b_t, F, post_process=False,   # keep the row numbering
                        solver=Solver({"lp": "glpk", "qp": "daqp", "milp": "glpk",
                                       "miqp": "daqp"}))
    sol = solve_mpqp(prog, mpqp_algorithm.combinatorial)
    return {tuple(sorted(int(i) for i in r.active_set)): (r.E, r.f)
            for r in sol.critical_regions}


def _chebyshev(E, f) -> float:
    from scipy.optimize import linprog

    n = E.shape[1]
    nr = np.linalg.norm(E, axis=1)
    res = linprog(np.r_[np.zeros(n), -1.0], A_ub=np.column_stack([E, nr]), b_ub=f.ravel(),
                  bounds=[(None, None)] * (n + 1), method="highs")
    assert res.status == 0
    return float(res.x[-1])


@pytest.fixture(scope="module")
def case():
    """Sec. 7.3.1 plant, M = 3, du and u bounds, P = 3, reachable space, constant setpoint
    as a parameter (PPOPT needs about 10 s here; the full example with y bounds and P = 8
    gives 630 = 622 + 8 in both, in several minutes)."""
    model = DualModel.exact(THIRD_ORDER, 8)
    ctrl = design.unconstrained(model, 3, 3, 0.0)
    cons = cs.constraint_rows(ctrl, du=(-0.5, 0.5), u=(-2.0, 2.0))
    ref = _ppopt_regions(ctrl, cons, "reachable", cs.REGION_BOX)
    return ctrl, cons, ref


def test_graph_exploration_equals_ppopt(case):
    """The graph exploration (workbench.analysis.regions) finds PPOPT's region set, the
    unconstrained region and the degenerate pieces included, with the same radii."""
    from workbench.analysis import regions as rg

    ctrl, cons, ref = case
    ex = rg.explore(ctrl, cons, space="reachable", setpoint="constant")
    assert ex.status == "done"
    assert ex.active_sets() == set(ref)
    for r in ex.regions:
        E, f = ref[tuple(sorted(r.active))]
        assert _chebyshev(E, f) == pytest.approx(r.radius, rel=1e-6, abs=1e-9), r.active


def test_regions_equal_ppopt_including_degenerate_ones(case):
    """u(k+2) - u(k) = du(k+1) + du(k+2): with u(k), u(k+2) at one bound and du(k+1),
    du(k+2) at opposite bounds four rows of rank 3 are tight on a full-dimensional
    region.  PPOPT tiles it by its four LICQ bases; so must the workbench, which groups
    them as one degenerate region per sign."""
    ctrl, cons, ref = case
    ref = dict(ref)
    en = cs.enumerate_active_sets(ctrl, cons)
    sets = cs.one_sided_sets(en)
    regs = cs.realizable_sets(ctrl, cons, [a for a, _ in sets], space="reachable")
    ours = {tuple(sorted(r.active)): r for r in regs if r.realizable}
    ref.pop((), None)                       # the unconstrained region: not an active set
    assert set(ours) == set(ref)
    assert len(ours) == 94
    # the same polytopes: Chebyshev radii of PPOPT's region descriptions (scipy) agree
    for a, (E, f) in ref.items():
        assert _chebyshev(E, f) == pytest.approx(ours[a].radius, rel=1e-6, abs=1e-9), a
    # the degenerate regions: {u(k) hi, du(k+1) lo, du(k+2) hi, u(k+2) hi} and its mirror
    deg = cs.degenerate_regions(cons, regs)
    lab = cons.labels

    def row(name, side):
        return 2 * lab.index(name) + (1 if side == "hi" else 0)

    hi = tuple(sorted([row("u1(k+0)", "hi"), row("du1(k+1)", "lo"), row("du1(k+2)", "hi"),
                       row("u1(k+2)", "hi")]))
    lo = tuple(sorted([row("u1(k+0)", "lo"), row("du1(k+1)", "hi"), row("du1(k+2)", "lo"),
                       row("u1(k+2)", "lo")]))
    assert sorted(d.rows for d in deg) == sorted([hi, lo])
    for d in deg:
        assert d.rank == 3 and len(d.pieces) == 4
        assert all(tuple(sorted(p)) in ref for p in d.pieces)
        # one face, one law: every piece has the same exact spectral radius
        where = {a: k for a, k in sets}
        rho = [en.rho[where[p]] for p in d.pieces]
        assert max(rho) - min(rho) <= 1e-12 * max(1.0, max(rho))
