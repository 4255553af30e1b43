"""Constrained-MPC stability analysis (workbench.analysis.constrained, thesis sec. 7.3)."""

from __future__ import annotations

import itertools
from functools import partial

import numpy as np
import pytest
import scipy.linalg

from studies.cases import THIRD_ORDER
from workbench import design
from workbench.analysis import constrained as cs
from workbench.app.parallel import map_tasks
from workbench.base import tol
from workbench.base.errors import WorkbenchError
from workbench.model import plants
from workbench.model.dualmodel import DualModel

BOUNDS = dict(du=(-0.5, 0.5), u=(-2.0, 2.0), y=(-1.5, 1.5))


@pytest.fixture(scope="module")
def third():
    model = DualModel.exact(THIRD_ORDER, 8)
    ctrl = design.unconstrained(model, 8, 3, 0.0)
    return ctrl, cs.constraint_rows(ctrl, **BOUNDS)


@pytest.fixture(scope="module")
def weighted():
    model = DualModel.exact(THIRD_ORDER, 6)
    ctrl = design.unconstrained(model, 7, 3, 0.3, gamma_y=np.linspace(0.5, 2.0, 7))
    return ctrl, cs.constraint_rows(ctrl, **BOUNDS)


def _sets(cons):
    lab = cons.labels
    return [
        cons.rows([lab.index("y1(k+2)"), lab.index("y1(k+3)")], ["lo", "hi"]),
        cons.rows([lab.index("du1(k+0)")], "hi"),
        cons.rows([lab.index("u1(k+1)"), lab.index("y1(k+5)")], ["lo", "hi"]),
        cons.rows([lab.index("du1(k+1)"), lab.index("u1(k+0)"), lab.index("y1(k+7)")], "hi"),
    ]


def _random_point(ctrl, rng):
    return (rng.normal(size=ctrl.model.nx), rng.normal(size=ctrl.model.nu),
            rng.normal(size=ctrl.A.shape[0]))


@pytest.mark.parametrize("case", ["third", "weighted"])
def test_empty_set_is_unconstrained(case, request):
    ctrl, cons = request.getfixturevalue(case)
    for law in (cs.kkt_law(ctrl, cons, []), cs.range_null_law(ctrl, cons, [])):
        np.testing.assert_allclose(law.Kx, ctrl.K, atol=1e-10, rtol=1e-9)
        np.testing.assert_allclose(law.C @ law.Fr, ctrl.R, atol=1e-10, rtol=1e-9)
        np.testing.assert_allclose(law.Ku, 0.0, atol=1e-12)


@pytest.mark.parametrize("case", ["third", "weighted"])
def test_kkt_is_the_equality_constrained_minimiser(case, request):
    ctrl, cons = request.getfixturevalue(case)
    rng = np.random.default_rng(7)
    sg, lam = np.sqrt(ctrl.gamma_y), ctrl.lam
    W = np.vstack([sg[:, None] * ctrl.A, np.diag(np.sqrt(lam))])
    for act in _sets(cons):
        law = cs.kkt_law(ctrl, cons, act)
        Ga = cons.G[act]
        for _ in range(3):
            X, u, Ysp = _random_point(ctrl, rng)
            dU = law.moves(X, u, Ysp)
            ba = cons.b0[act] + cons.Bx[act] @ X + cons.Bu[act] @ u
            np.testing.assert_allclose(Ga @ dU, ba, atol=1e-10)
            # direct solution: particular point + null-space least squares
            d0 = np.linalg.lstsq(Ga, ba, rcond=None)[0]
            N = scipy.linalg.null_space(Ga)
            w = np.concatenate([sg * (Ysp - ctrl.Phi_p @ X), np.zeros(lam.size)])
            z = np.linalg.lstsq(W @ N, w - W @ d0, rcond=None)[0] if N.size else np.zeros(0)
            np.testing.assert_allclose(dU, d0 + N @ z, atol=1e-9, rtol=1e-8)
            # and no feasible direction improves the cost
            J = np.sum((w - W @ dU) ** 2)
            for _ in range(5):
                step = N @ rng.normal(size=N.shape[1]) * 1e-3 if N.size else 0.0
                assert np.sum((w - W @ (dU + step)) ** 2) >= J - 1e-12


@pytest.mark.parametrize("case", ["third", "weighted"])
def test_range_null_space_equals_kkt(case, request):
    ctrl, cons = request.getfixturevalue(case)
    for act in _sets(cons):
        a, b = cs.kkt_law(ctrl, cons, act), cs.range_null_law(ctrl, cons, act)
        for x, y in ((a.Fx, b.Fx), (a.Fu, b.Fu), (a.Fr, b.Fr), (a.f0, b.f0)):
            np.testing.assert_allclose(x, y, atol=1e-9, rtol=1e-8)


def test_literal_variants_differ(third):
    ctrl, cons = third
    act = _sets(cons)[0]
    kkt = cs.kkt_law(ctrl, cons, act).Kx
    assert not np.allclose(cs.range_null_law(ctrl, cons, act, r1="inverse").Kx, kkt)
    assert not np.allclose(cs.range_null_law(ctrl, cons, act, range_sign=-1).Kx, kkt)


def test_dependent_rows_rejected(third):
    ctrl, cons = third
    lab = cons.labels
    act = cons.rows([lab.index("du1(k+0)"), lab.index("u1(k+0)")], "hi")  # same direction
    with pytest.raises(WorkbenchError):
        cs.kkt_law(ctrl, cons, act)
    with pytest.raises(WorkbenchError):
        cs.range_null_law(ctrl, cons, act)


def test_input_active_sets_are_marginal(third):
    ctrl, cons = third
    # all three moves fixed by du bounds: open loop in [X; u(k-1)], eigenvalue 1
    act = cons.rows([0, 1, 2], ["hi", "lo", "hi"])
    loop = cs.closed_loop(ctrl, cs.kkt_law(ctrl, cons, act))
    assert loop.verdict == "marginal"
    assert np.min(np.abs(loop.reachable - 1.0)) < 1e-8
    # M = 1 (sec. 7.3.2): du active -> marginal; u active -> X-only loop is Phi (marginal)
    model = DualModel.exact(plants.tf([1.0], [1.0, 1.0], delay=0.06, Ts=0.1), 5)
    c1 = design.unconstrained(model, 5, 1, 0.0)
    k1 = cs.constraint_rows(c1, **BOUNDS)
    du_loop = cs.closed_loop(c1, cs.kkt_law(c1, k1, k1.rows([0], "hi")))
    u_loop = cs.closed_loop(c1, cs.kkt_law(c1, k1, k1.rows([1], "lo")))
    assert du_loop.verdict == "marginal" and du_loop.verdict_x_only == "marginal"
    assert u_loop.verdict_x_only == "marginal"
    assert u_loop.verdict == "stable"  # u(k) pinned: only the plant's own pole remains
    np.testing.assert_allclose(u_loop.rho, np.exp(-0.1), rtol=1e-9)
    # the invariant mode of the augmented pair is reported, not counted
    assert np.min(np.abs(du_loop.fixed - 1.0)) < 1e-8


def test_example_printed_gain_pole(third):
    ctrl, _ = third
    K = np.array([[0, 0.0004, 0, 0, 0.0194, 0.0597, 0.1141, 0.1752, 0.2378]])
    loop = cs.closed_loop(ctrl, K)
    assert abs(loop.dominant - (0.7851 + 0.2091j)) < 1e-4


def test_enumeration_counts_brute_force():
    model = DualModel.exact(plants.tf([1.0], [2.0, 1.0], Ts=1.0), 3)
    ctrl = design.unconstrained(model, 3, 2, 0.1)
    cons = cs.constraint_rows(ctrl, **BOUNDS)
    en = cs.enumerate_active_sets(ctrl, cons)
    ne, nr, M = cons.n_equations, cons.n_rows, 2
    assert (ne, nr) == (7, 14)
    assert en.subsets_two_sided == 2**ne - 1
    assert en.subsets_one_sided_raw == 2**nr - 1
    consistent = full_one = 0
    counts = dict.fromkeys(("stable", "marginal", "unstable"), 0)
    for s in range(1, nr + 1):
        for rows in itertools.combinations(range(nr), s):
            eqs = {r // 2 for r in rows}
            if len(eqs) == s:
                consistent += 1
            if s <= M and np.linalg.matrix_rank(cons.G[list(rows)], tol=1e-9) == s:
                full_one += 1
                counts[cs.closed_loop(ctrl, cs.kkt_law(ctrl, cons, rows)).verdict] += 1
    full_two = sum(
        1 for s in range(1, M + 1) for e in itertools.combinations(range(ne), s)
        if np.linalg.matrix_rank(cons.D[list(e)], tol=1e-9) == s
    )
    assert en.subsets_one_sided == consistent == 3**ne - 1
    assert en.full_rank_one_sided == full_one
    assert en.full_rank_two_sided == full_two
    assert en.counts(one_sided=True) == counts
    assert en.stable + en.marginal + en.unstable == full_two
    # a process executor returns the same
    en2 = cs.enumerate_active_sets(
        ctrl, cons, map=partial(map_tasks, executor="process", jobs=2), chunk=10)
    np.testing.assert_allclose(en2.rho, en.rho)


def test_study_runs(monkeypatch):
    from studies import ch7_constrained as mod
    from workbench.app.report.records import Study

    monkeypatch.setattr(mod, "REGION_SPACES", {"reachable": "reachable"})
    st = Study(mod.ID, mod.TITLE, mod.SOURCE)
    mod.run(st)
    assert st.item("ch7.unconstrained.pole").status == "match"
    assert st.item("ch7.example.kc_printed.pole").status == "match"
    assert st.item("ch7.enum.subsets_two_sided").status == "match"
    assert st.item("ch7.check.eq7_9").status == "qualitative-pass"
    assert "figures/fig7_1.png" in st.figures
    assert st.item("ch7.example.realizable.reachable").computed is False
    assert st.item("ch7.siso.rho.y1").status in ("match", "close")
    assert st.item("ch7.siso.model.b2").status == "match"
    assert st.item("ch7.siso.rho.y1").computed > 1.0        # y(k+1) active: unstable
    assert st.item("ch7.siso.rho.u").computed < 1.0         # input active: open loop


def test_critical_region_point_is_qp_optimum():
    cp = pytest.importorskip("cvxpy")
    model = DualModel.exact(plants.tf([1.0], [2.0, 1.0], Ts=1.0), 3)
    ctrl = design.unconstrained(model, 3, 2, 0.1)
    cons = cs.constraint_rows(ctrl, **BOUNDS)
    en = cs.enumerate_active_sets(ctrl, cons)
    sets = [a for a, _ in cs.one_sided_sets(en)]
    regs = cs.realizable_sets(ctrl, cons, sets, space="free")
    good = [r for r in regs if r.realizable]
    assert 0 < len(good) < len(regs)
    sg = np.sqrt(ctrl.gamma_y)
    for r in good[:: max(1, len(good) // 8)]:
        X, u, Ysp = r.point
        law = cs.kkt_law(ctrl, cons, r.active)
        dU = cp.Variable(ctrl.A.shape[1])
        e = Ysp - ctrl.Phi_p @ X
        cost = cp.sum_squares(cp.multiply(sg, e - ctrl.A @ dU)) + cp.sum(
            cp.multiply(ctrl.lam, cp.square(dU)))
        b = cons.b0 + cons.Bx @ X + cons.Bu @ u
        cp.Problem(cp.Minimize(cost), [cons.G @ dU <= b]).solve(solver="CLARABEL")
        # the ball's centre can lie deep in the box (|p| up to 1e3 units): Clarabel's
        # relative accuracy (~1e-8) times the data's magnitude bounds the difference
        mag = 1.0 + max(np.abs(X).max(), np.abs(u).max(), np.abs(Ysp).max())
        np.testing.assert_allclose(dU.value, law.moves(X, u, Ysp), atol=1e-7 * mag)
    with pytest.raises(WorkbenchError):
        cs.critical_region(ctrl, cons, sets[0], space="nowhere")


def test_regions_by_parameter_space(third):
    ctrl, cons = third
    en = cs.enumerate_active_sets(ctrl, cons)
    assert len(cs.one_sided_sets(en)) == en.full_rank_one_sided
    ex = tuple(cons.rows([cons.labels.index("y1(k+2)"), cons.labels.index("y1(k+3)")],
                         ["lo", "hi"]))
    assert cs.critical_region(ctrl, cons, ex, space="free").realizable
    # a point reachable from rest obeys the steady-state invariant w^T X = g u(k-1)
    model = ctrl.model
    vals, vecs = np.linalg.eig(model.Phi.T)
    w = np.real(vecs[:, np.argmin(np.abs(vals - 1.0))])
    g = w @ model.theta[:, 0]
    regs = cs.realizable_sets(ctrl, cons, [a for a, _ in cs.one_sided_sets(en)][:60],
                              space="reachable")
    reg = next(r for r in regs if r.realizable)
    X, u, _ = reg.point
    assert abs(w @ X - g * u[0]) < 1e-8 * max(1.0, np.abs(X).max())


def test_chebyshev_radius_equals_an_independent_scipy_lp():
    """Each set's Chebyshev radius from the mapped CasADi/HiGHS LPs equals a scipy linprog
    built here from scratch: the KKT system solved in the test, the region's rows (active
    multipliers, inactive slacks) normalised, the box in normalised parameters."""
    from scipy.optimize import linprog

    model = DualModel.exact(plants.tf([1.0], [2.0, 1.0], Ts=1.0), 3)
    ctrl = design.unconstrained(model, 3, 2, 0.1)
    cons = cs.constraint_rows(ctrl, **BOUNDS)
    en = cs.enumerate_active_sets(ctrl, cons)
    sets = [a for a, _ in cs.one_sided_sets(en)]
    box = 50.0
    regs = cs.realizable_sets(ctrl, cons, sets, space="free", box=box)
    P, units = cs.normalised_basis(ctrl, cons, "free")
    # orthonormal coordinates of the normalised space (X, u free; one setpoint constant)
    assert P.shape[1] == model.nx + model.nu + model.ny
    np.testing.assert_allclose((P / units[:, None]).T @ (P / units[:, None]),
                               np.eye(P.shape[1]), atol=1e-12)
    nu, nP, nM = model.nu, ctrl.A.shape[0], ctrl.A.shape[1]
    A, Pp, W = ctrl.A, ctrl.Phi_p, ctrl.gamma_y
    H = A.T @ (W[:, None] * A) + np.diag(ctrl.lam)
    Ex = np.hstack([-Pp, np.zeros((nP, nu)), np.eye(nP)]) @ P     # e = Ysp - Pp X
    Bp = np.hstack([cons.Bx, cons.Bu, np.zeros((cons.n_rows, nP))]) @ P
    Qn = P / units[:, None]
    na = P.shape[1]
    decided = 0
    for act, reg in zip(sets, regs, strict=True):
        act = list(act)
        m = len(act)
        K = np.block([[H, cons.G[act].T], [cons.G[act], np.zeros((m, m))]])
        rhs = np.vstack([np.column_stack([A.T @ (W[:, None] * Ex), np.zeros(nM)]),
                         np.column_stack([Bp[act], cons.b0[act]])])
        sol = np.linalg.solve(K, rhs)                    # [dU; mu] = sol @ [a; 1]
        inact = [i for i in range(cons.n_rows) if i not in act]
        slack = np.column_stack([Bp[inact], cons.b0[inact]]) - cons.G[inact] @ sol[:nM]
        rows = np.vstack([sol[nM:], slack])              # every row must be >= 0
        c, d = rows[:, :-1], rows[:, -1]
        cn = np.linalg.norm(c, axis=1)
        live = cn > 1e-9 * np.abs(rows).max()
        if np.any(d[~live] < -1e-9):                     # a constant row is violated
            assert reg.status == "empty" and not reg.realizable
            continue
        qn = np.linalg.norm(Qn, axis=1)
        A_ub = np.vstack([np.column_stack([-c[live] / cn[live, None], np.ones(live.sum())]),
                          np.column_stack([Qn / qn[:, None], np.ones(len(qn))]),
                          np.column_stack([-Qn / qn[:, None], np.ones(len(qn))])])
        b_ub = np.concatenate([d[live] / cn[live], box / qn, box / qn])
        res = linprog(np.r_[np.zeros(na), -1.0], A_ub=A_ub, b_ub=b_ub,
                      bounds=[(None, None)] * na + [(None, box)], method="highs")
        assert res.status == 0
        assert reg.status == "solved"
        assert -res.fun == pytest.approx(reg.radius, abs=1e-9)
        if abs(res.fun) > 1e-6:
            decided += 1
            assert reg.realizable == (-res.fun > cs.REGION_RTOL)
    assert decided > len(sets) // 2
    assert 0 < sum(r.realizable for r in regs) < len(regs)


def test_independence_tolerance_is_explicit():
    model = DualModel.exact(plants.tf([1.0], [2.0, 1.0], Ts=1.0), 3)
    ctrl = design.unconstrained(model, 3, 2, 0.1)
    cons = cs.constraint_rows(ctrl, **BOUNDS)
    # rows are scaled to unit norm before the rank test: the threshold is the tolerance itself
    assert cs.independence_tol(cons) == tol.CONSTRAINT_RANK_RTOL
    # with an absurd tolerance nothing is independent; with a tiny one the count is stable
    assert cs.full_rank_subsets(cons.D, 2, tol=1e6) == []
    assert cs.full_rank_subsets(cons.D, 2, tol=1e-14) == cs.full_rank_subsets(cons.D, 2)


def test_singular_kkt_is_flagged_not_a_crash():
    """lam = 0 and two inputs with proportional channels: A has dependent columns, so some
    KKT matrices are exactly singular; the enumeration counts them, kkt_law says why."""
    from workbench.model import plants as pl

    g = pl.mimo([[pl.tf([1.42], [0.409, 1.0]), pl.tf([0.9], [0.409, 1.0])]], Ts=0.5)
    model = DualModel.exact(g, 1)
    ctrl = design.unconstrained(model, 5, 2, 0.0, solve="pinv")
    cons = cs.constraint_rows(ctrl, y=(-10.0, 10.0))
    en = cs.enumerate_active_sets(ctrl, cons)
    assert en.n_singular > 0
    bad = next(eqs for eqs in en.equations
               if cs.kkt_stack(ctrl, cons, np.array([cons.rows(eqs, "hi")])).singular[0])
    with pytest.raises(WorkbenchError, match="^active: the KKT system"):
        cs.kkt_law(ctrl, cons, cons.rows(bad, "hi"))
