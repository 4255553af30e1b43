"""The closed loop as one CasADi object (workbench.loop.symbolic, issue 15 item 6).

References are independent of the code under test: the block formulas of eq. 6.1 and of
the plant loop written out here in numpy (what analysis/loops.py assembled before),
a textbook loop simulated sample by sample on python-control's own realisation of the
plant, finite differences of LAPACK eigenvalues, and python-control's step response.
Tolerances: two computations of the same matrix entry that differ only in summation
order agree to ``n eps ||A||`` (``n`` terms per entry, each rounded once).
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench import design
from workbench.analysis.loops import gain_family, mismatch_loop, observer_loop
from workbench.analysis.margins import gain_margins
from workbench.analysis.robustness import (
    nominal_loop,
    robustness_bounds,
    sigma_max,
    stability_radius,
)
from workbench.base.errors import WorkbenchError
from workbench.design.fractional import fractional
from workbench.estimation import deadbeat, dmc
from workbench.loop.symbolic import build_loop, shifted_theta
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.model.realize import delay_line, plant_ss

EPS = float(np.finfo(float).eps)
PLANT = plants.tf([1.0], np.polymul([3.0, 1.0], [1.0, 1.0]))  # 1/((3s+1)(s+1))
MIMO = plants.mimo([[plants.tf([1.0], [4.0, 1.0]), plants.tf([0.5], [2.0, 1.0])],
                    [plants.tf([-0.3], [3.0, 1.0]), plants.tf([1.0], [5.0, 1.0])]])


@pytest.fixture(scope="module")
def siso():
    model = DualModel.exact(PLANT, 12, Ts=1.0)
    return design.unconstrained(model, 10, 2, 0.1)


@pytest.fixture(scope="module")
def siso_ss():
    model = DualModel.exact(PLANT, 12, Ts=1.0, steady_state=True)
    return design.unconstrained(model, 10, 2, 0.1, gamma_s=1.0)


@pytest.fixture(scope="module")
def mimo():
    model = DualModel.exact(MIMO, [10, 10], Ts=1.0)
    return design.unconstrained(model, [8, 8], [2, 2], 0.2)


def _bound(A: np.ndarray) -> float:
    return A.shape[0] * EPS * max(1.0, float(np.linalg.norm(A, 2)))


def _eq61_textbook(ctrl, L, theta_t, dPhi=None):
    """Eq. 6.1 block by block: ``[[Phi_t - theta_t K, theta_t K],
    [(I-LH)(dPhi - dtheta K), (I-LH)(Phi + dtheta K)]]``."""
    m = ctrl.model
    K = ctrl.K
    dPhi = np.zeros_like(m.Phi) if dPhi is None else dPhi
    dth = theta_t - m.theta
    ILH = np.eye(m.nx) - L @ m.H
    return np.block([[m.Phi + dPhi - theta_t @ K, theta_t @ K],
                     [ILH @ (dPhi - dth @ K), ILH @ (m.Phi + dth @ K)]])


@pytest.mark.parametrize("obs", ["dmc", "deadbeat", None])
@pytest.mark.parametrize("dk", [0.0, 0.37, -0.6])
def test_eq61_matrix_is_the_block_formula(siso, obs, dk):
    m = siso.model
    L = {"dmc": dmc(m), "deadbeat": deadbeat(m), None: np.zeros((m.nx, 1))}[obs]
    loop = build_loop(siso, None, obs)
    ref = _eq61_textbook(siso, L, (1.0 + dk) * m.theta)
    A = loop.matrix(dk=dk)
    assert np.max(np.abs(A - ref)) <= _bound(ref)
    if dk == 0.0 and obs != "deadbeat":
        # same operations as the numpy assembly it replaces: bit for bit at Delta k = 0
        assert np.array_equal(A, ref)


def test_eq61_with_delay_slow_and_fast_mismatch(siso):
    m = siso.model
    rng = np.random.default_rng(3)
    dPhi = np.zeros_like(m.Phi)
    dPhi[-1] = 1e-2 * rng.standard_normal(m.nx)
    dtheta = 1e-2 * rng.standard_normal((m.nx, 1))
    loop = build_loop(siso, None, "dmc", delay=2, dPhi=dPhi, dtheta=dtheta)
    theta_b = shifted_theta(m, 2) + dtheta
    for dk in (0.0, 0.25):
        ref = _eq61_textbook(siso, dmc(m), (1.0 + dk) * theta_b, dPhi)
        assert np.max(np.abs(loop.matrix(dk=dk) - ref)) <= _bound(ref)


def test_eq61_mimo(mimo):
    m = mimo.model
    loop = build_loop(mimo, None, "dmc")
    ref = _eq61_textbook(mimo, dmc(m), 1.2 * m.theta)
    assert np.max(np.abs(loop.matrix(dk=0.2) - ref)) <= _bound(ref)
    U, V = loop.factors()
    assert U.shape == (2 * m.nx, 2) and V.shape == (2, 2 * m.nx)


def _plant_textbook(ctrl, plant, L, dk, delay):
    """The plant loop of the analysis/loops.py docstring, ``z = [x_p; X(k|k-1); u(k-1)]``."""
    m = ctrl.model
    Ap, Bp, Cp = plant_ss(plant, m.Ts)
    if delay:
        Ap, Bp, Cp = delay_line(Ap, Bp, np.zeros_like(Bp), Cp, delay)
    Bp = (1.0 + dk) * Bp
    npl, nx = Ap.shape[0], m.nx
    Mx = np.hstack([L @ Cp, np.eye(nx) - L @ m.H, np.zeros((nx, 1))])
    Mdu = -ctrl.K @ Mx
    Mu = Mdu + np.hstack([np.zeros((1, npl + nx)), np.ones((1, 1))])
    return np.vstack([np.hstack([Ap, np.zeros((npl, nx + 1))]) + Bp @ Mu,
                      m.Phi @ Mx + m.theta @ Mdu, Mu])


@pytest.mark.parametrize("dk,delay", [(0.0, 0), (0.3, 0), (-0.2, 3)])
def test_plant_matrix_is_the_block_formula(siso, dk, delay):
    L = dmc(siso.model)
    loop = build_loop(siso, PLANT, L, delay=delay)
    ref = _plant_textbook(siso, PLANT, L, dk, delay)
    assert np.max(np.abs(loop.matrix(dk=dk) - ref)) <= _bound(ref)


@pytest.mark.parametrize("plant", [None, PLANT])
def test_derivative_is_exact_and_is_the_gain_channel(siso, plant):
    loop = build_loop(siso, plant, "dmc")
    A0, A1 = loop.affine("dk")
    U, V = loop.factors("dk")
    assert np.max(np.abs(U @ V - A1)) <= _bound(A1)
    for dk in (-0.9, 0.5, 3.0):  # exactly affine: no truncation error, rounding only
        assert np.max(np.abs(loop.matrix(dk=dk) - (A0 + dk * A1))) <= _bound(A0 + dk * A1)
    assert np.array_equal(loop.derivative("dk", dk=2.0), A1)


@settings(max_examples=20, deadline=None)
@given(st.floats(-5.0, 5.0, allow_nan=False))
def test_eq61_loop_is_affine_in_the_gain_for_every_gain(dk):
    loop = _SHARED["loop"]
    A0, A1 = _SHARED["affine"]
    A = loop.matrix(dk=dk)
    assert np.max(np.abs(A - (A0 + dk * A1))) <= _bound(A)


_model = DualModel.exact(PLANT, 8, Ts=1.0)
_loop = build_loop(design.unconstrained(_model, 8, 2, 0.1), None, "dmc")
_SHARED = {"loop": _loop, "affine": _loop.affine("dk")}


def nearest_to(A, p):
    w = np.linalg.eigvals(A)
    return w[np.argmin(np.abs(w - p))]


def test_pole_sensitivity_matches_finite_differences(siso):
    loop = build_loop(siso, None, "dmc")
    sens = loop.sensitivity("dk", dk=0.4)
    i = 0  # the dominant pole: simple, far from the nilpotent cluster at 0
    p = sens.poles[i]
    h = 1e-6

    def nearest(A):
        w = np.linalg.eigvals(A)
        return w[np.argmin(np.abs(w - p))]

    fd = (nearest(loop.matrix(dk=0.4 + h)) - nearest(loop.matrix(dk=0.4 - h))) / (2 * h)
    assert abs(sens.slopes[i] - fd) <= 1e-6 * (1.0 + abs(fd))
    # every well-separated simple pole, complex ones included (dgeev's packed pairs)
    checked = 0
    for p, slope, cond in zip(sens.poles, sens.slopes, sens.condition, strict=True):
        gap = np.min(np.abs(np.delete(sens.poles, np.argmin(np.abs(sens.poles - p))) - p))
        if abs(p) < 0.05 or cond > 1e4 or gap < 1e-2:
            continue
        fd = (nearest_to(loop.matrix(dk=0.4 + h), p) - nearest_to(loop.matrix(dk=0.4 - h), p))
        assert abs(slope - fd / (2 * h)) <= 1e-5 * (1.0 + abs(slope))
        checked += abs(p.imag) > 1e-6
    assert checked >= 1
    assert np.isfinite(sens.condition[i])
    # the deadbeat cluster of the observer at 0 is not simple: no first-order slope
    assert np.any(np.isnan(sens.slopes))


def test_margins_report_crossing_and_dominant_slopes(siso):
    gm = gain_margins(gain_family(siso, "dmc"))
    loop = build_loop(siso, None, "dmc")
    assert gm.crossings and gm.dominant_slopes
    for c in gm.crossings:
        full = loop.sensitivity("dk", dk=c.gain)
        j = int(np.argmin(np.abs(full.poles - c.pole)))
        slope = full.slopes[j] if full.poles[j].imag >= 0 else np.conj(full.slopes[j])
        assert abs(c.slope - slope) <= 1e-7 * (1.0 + abs(slope))
    up = [c for c in gm.crossings if c.gain == gm.gain_margin_up]
    assert up and up[0].modulus_slope > 0  # the pole leaves the disc as Delta k grows
    full0 = loop.sensitivity("dk")
    for p, s in gm.dominant_slopes:
        j = int(np.argmin(np.abs(full0.poles - p)))
        assert abs(full0.poles[j] - p) <= 1e-9
        assert abs(full0.slopes[j] - s) <= 1e-7 * (1.0 + abs(s))


def _textbook_simulation(ctrl, G, L, dk, steps, setpoint=1.0):
    """Sample by sample on python-control's own ZOH realisation of ``(1 + dk) G``."""
    m = ctrl.model
    sysd = control.ss(control.sample_system(G * (1.0 + dk), m.Ts, "zoh"))
    x = np.zeros(sysd.nstates)
    Xp = np.zeros(m.nx)
    u = 0.0
    Ysp = np.full(ctrl.R.shape[1], setpoint)
    ys, us = [], []
    for _ in range(steps):
        y = float((sysd.C @ x).item())
        X = Xp + L[:, 0] * (y - float((m.H @ Xp).item()))
        du = float((-ctrl.K @ X + ctrl.R @ Ysp).item())
        u += du
        ys.append(y)
        us.append(u)
        x = sysd.A @ x + sysd.B[:, 0] * u
        Xp = m.Phi @ X + m.theta[:, 0] * du
    return np.array(ys), np.array(us)


def test_compiled_simulation_is_the_loop_and_the_textbook_loop(siso):
    num, den = [1.0], np.polymul([3.0, 1.0], [1.0, 1.0])
    plant = plants.tf(num, den)
    loop = build_loop(siso, plant, "dmc")
    steps = 60
    y, u = loop.simulate(steps, dk=0.3)
    yr, ur = observer_loop(siso, plant, "dmc", gain=0.3).simulate(steps)
    np.testing.assert_allclose(y[:, 0], yr, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(u[:, 0], ur, rtol=1e-12, atol=1e-12)
    yt, ut = _textbook_simulation(siso, control.tf(num, den), dmc(siso.model), 0.3, steps)
    np.testing.assert_allclose(y[:, 0], yt, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(u[:, 0], ut, rtol=1e-9, atol=1e-9)
    F = loop.compiled(steps)
    Z, _ = F(np.zeros(loop.nz), np.ones(loop.step.size1_in(1)), [0.3])
    assert np.array(Z).shape == (loop.nz, steps)


def test_compiled_eq61_is_mismatch_loop_simulate(siso_ss):
    loop = build_loop(siso_ss, None, "dmc", delay=1)
    y, du = loop.simulate(50, setpoint=2.0, dk=-0.25)
    ml = mismatch_loop(siso_ss, "dmc", gain=-0.25, delay=1)
    yr, dur = ml.simulate(50, setpoint=2.0)
    np.testing.assert_allclose(y, yr, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(du, dur, rtol=1e-12, atol=1e-12)


def test_to_control_step_response(siso):
    loop = build_loop(siso, PLANT, "dmc")
    sys = loop.to_control(dk=0.1)
    assert sys.dt == 1.0 and sys.nstates == loop.nz
    T = np.arange(40.0)
    resp = control.forced_response(sys, T, np.ones((sys.ninputs, T.size)))
    y, u = loop.simulate(40, dk=0.1)
    np.testing.assert_allclose(resp.outputs[0], y[:, 0], rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(resp.outputs[1], u[:, 0], rtol=1e-10, atol=1e-10)


def test_fractional_alpha_is_a_symbol():
    model = DualModel.exact(PLANT, 10, Ts=1.0)
    fr = fractional(model, 10, 1, lam=0.1)
    loop = build_loop(fr, None, "dmc")
    assert loop.params == ("dk", "alpha")
    nx = model.nx
    for a in (0.0, 0.4, 1.0):
        ref = fr.loop_matrix(a)
        assert np.max(np.abs(loop.matrix(alpha=a)[:nx, :nx] - ref)) <= _bound(ref)
    dA = loop.derivative("alpha")
    ref = -model.theta @ fr.dK
    assert np.max(np.abs(dA[:nx, :nx] - ref)) <= _bound(ref)


def test_agrees_with_the_loop_analyses(siso):
    """Wiring: the analyses read their matrices off the symbolic loop."""
    loop = build_loop(siso, None, "dmc")
    assert np.array_equal(nominal_loop(siso).A, loop.matrix())
    U, V = loop.factors("dk")
    fam = gain_family(siso, "dmc")
    d = np.concatenate([np.ones(siso.model.nx), np.ones(siso.model.nx)])
    assert fam.A1.shape == (U @ V).shape and d.size == loop.nz
    ml = mismatch_loop(siso, "dmc", gain=0.2)
    assert np.array_equal(ml.A, loop.matrix(dk=0.2))


def test_bad_input(siso):
    with pytest.raises(WorkbenchError, match="controller"):
        build_loop("K")
    with pytest.raises(WorkbenchError, match="symbols"):
        build_loop(siso, symbols=("lam_x",))
    with pytest.raises(WorkbenchError, match="symbols"):
        build_loop(siso, symbols=("alpha",))
    loop = build_loop(siso)
    with pytest.raises(WorkbenchError, match="unknown parameter"):
        loop.matrix(alpha=0.1)
    with pytest.raises(WorkbenchError, match="dk"):
        loop.matrix(dk=float("nan"))
    with pytest.raises(WorkbenchError, match="steps"):
        loop.compiled(0)
    with pytest.raises(WorkbenchError, match="delay"):
        build_loop(siso, delay=-1)
    with pytest.raises(WorkbenchError, match="dPhi"):
        build_loop(siso, PLANT, dPhi=np.eye(siso.model.nx))


def test_stability_radius_and_sigma_max(siso):
    A = nominal_loop(siso).A
    r, w = stability_radius(A)
    rb = robustness_bounds(nominal_loop(siso), ("unstructured",))["unstructured"]
    assert r == rb.min and w == rb.omega_min
    # closed form: a normal matrix's radius is the distance of its spectrum to the circle
    D = np.diag([0.9, -0.3, 0.5])
    assert abs(stability_radius(D)[0] - 0.1) <= 1e-12
    X = np.random.default_rng(0).standard_normal((5, 4, 3))
    np.testing.assert_allclose(sigma_max(X), np.linalg.svd(X, compute_uv=False)[:, 0],
                               rtol=1e-12)
    with pytest.raises(WorkbenchError, match="Schur"):
        stability_radius(np.diag([1.5, 0.1]))
    with pytest.raises(WorkbenchError, match="square"):
        stability_radius(np.ones((2, 3)))


@pytest.mark.parametrize("plant", [None, PLANT])
def test_matrix_is_the_casadi_jacobian(siso, plant):
    import casadi as ca

    loop = build_loop(siso, plant, "dmc")
    z, ext, q = (ca.SX.sym("z", loop.nz), ca.SX.sym("e", loop.step.size1_in(1)),
                 ca.SX.sym("q", 1))
    J = ca.Function("J", [q], [ca.jacobian(loop.step(z, ext, q)[0], z)])
    assert np.array_equal(np.array(J(0.0)), loop.matrix())
    A = loop.matrix(dk=0.7)  # AD's own product order: rounding only
    assert np.max(np.abs(np.array(J(0.7)) - A)) <= _bound(A)


@pytest.mark.parametrize("module", ["workbench.loop.symbolic", "workbench.analysis.loops",
                                    "workbench.analysis.margins",
                                    "workbench.analysis.robustness",
                                    "workbench.analysis.steady_state"])
def test_examples_run(module):
    import doctest
    import importlib

    res = doctest.testmod(importlib.import_module(module), raise_on_error=False,
                          verbose=False, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert res.failed == 0 and res.attempted > 0


def test_lam_symbol_sensitivity_is_the_redesign_slope(siso):
    """``d lambda / d lam`` from K(lam) of the normal equations against eigenvalues of the
    loops of two designs at ``lam +- h`` (the design's own QR solve)."""
    loop = build_loop(siso, None, "dmc", symbols=("dk", "lam"))
    assert loop.nominal["lam"] == 0.1
    assert np.max(np.abs(loop.matrix() - build_loop(siso).matrix())) <= 1e-12
    sens = loop.sensitivity("lam")
    i = int(np.nanargmax(np.abs(sens.slopes)))
    h = 1e-6
    A = [nominal_loop(design.unconstrained(siso.model, 10, 2, 0.1 + s * h)).A for s in (1, -1)]
    w = [np.linalg.eigvals(M) for M in A]
    p = sens.poles[i]
    fd = (w[0][np.argmin(np.abs(w[0] - p))] - w[1][np.argmin(np.abs(w[1] - p))]) / (2 * h)
    assert abs(sens.slopes[i] - fd) <= 1e-5 * (1.0 + abs(fd))
    with pytest.raises(WorkbenchError, match="affine"):
        loop.affine("lam")


def test_lam_symbol_needs_one_weight():
    model = DualModel.exact(PLANT, 10, Ts=1.0)
    with pytest.raises(WorkbenchError, match="lam"):
        build_loop(design.unconstrained(model, 8, 2, [0.1, 0.2]), symbols=("lam",))
    with pytest.raises(WorkbenchError, match="lam"):
        build_loop(fractional(model, 10, 1, lam=0.1), symbols=("lam",))


def _baked_columns(fun, n, args):
    """The old evaluation: the bound Function (this loop's numbers as graph constants) at
    the ``n`` unit vectors of its first input, one mapped call on DMs."""
    import casadi as ca

    res = fun.map(n).call([ca.DM.eye(n)] + [ca.DM(a) for a in args])
    return [np.array(r, dtype=float) for r in res]


@pytest.mark.parametrize("plant", [None, PLANT])
def test_shared_graph_is_bit_for_bit_the_baked_one(siso, plant):
    """Two designs of one structure share one compiled graph (the numbers are its input);
    its matrices are bit for bit those of the graph with the numbers as constants."""
    other = design.unconstrained(siso.model, 10, 2, 0.7)
    a, b = build_loop(siso, plant, "dmc"), build_loop(other, plant, "dmc")
    assert a._graph is b._graph
    for loop in (a, b):
        for dk in (0.0, 0.37):
            ne = loop.step.size1_in(1)
            A, C = _baked_columns(loop.core, loop.nz, [np.zeros(ne), [dk], loop.p_value])
            assert np.array_equal(A, loop.matrix(dk=dk))
            assert np.array_equal(np.signbit(A), np.signbit(loop.matrix(dk=dk)))
            assert np.array_equal(C, loop.linear(dk=dk)[2])
        U, V = loop.factors()
        _, Vb = _baked_columns(loop.channel, loop.nz, [np.zeros(ne), np.zeros(1), [0.0],
                                                       loop.p_value])
        assert np.array_equal(V, Vb)
    ref = _eq61_textbook(other, dmc(other.model), other.model.theta) if plant is None \
        else _plant_textbook(other, PLANT, dmc(other.model), 0.0, 0)
    assert np.max(np.abs(b.matrix() - ref)) <= _bound(ref)


def test_graph_depends_on_the_nonzero_pattern(siso):
    """A matrix with another exact-zero pattern is another graph (the zeros are structural,
    as they were as constants)."""
    L = dmc(siso.model).copy()
    L[0, 0] = 0.0 if L[0, 0] else 0.5
    a, b = build_loop(siso, None, "dmc"), build_loop(siso, None, L)
    assert a._graph is not b._graph
    ref = _eq61_textbook(siso, L, siso.model.theta)
    assert np.max(np.abs(b.matrix() - ref)) <= _bound(ref)
