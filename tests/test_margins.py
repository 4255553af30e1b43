"""Exact gain / delay margins of the eq. 6.1 loop (workbench.analysis.margins, sec. 6.4)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tests import tolerances
from workbench import design
from workbench.analysis import margins
from workbench.analysis.loops import gain_family, mismatch_loop, plant_gain_family
from workbench.analysis.margins import (
    delay_margin,
    gain_margin_bisect,
    gain_margins,
    robustness_report,
    root_locus,
    root_locus_control,
    unit_circle_crossings,
)
from workbench.base.affine import AffineLoop, affine_split
from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import to_json
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.model.poles import closed_loop_poles

G = plants.tf([1.0], [1.0, 1.0], Ts=0.3)
A_SLOW = math.exp(-0.3)
MODEL = DualModel.exact(G, 9)
SECOND = plants.dtf([0.0, 1.0, 0.5], [1.0, -1.5, 0.7], Ts=1.0)  # Astrom's example, sec. 6.4.1


def ctrl(lam, P, M, model=MODEL):
    return design.unconstrained(model, P, M, lam)


DESIGNS = [(0.0, 8, 1), (2.0, 7, 1), (2.0, 9, 1), (2.0, 9, 2), (0.5, 9, 2), (3.0, 13, 1),
           (1.0, 5, 3), (0.0, 10, 2)]


def circle_tol(fam, g: float) -> float:
    """Rounding floor of ``| |z| - 1 |`` for the pole of ``B(g) = B0 + g B1`` nearest the
    circle: Wilkinson's bound ``10 m eps ||B(g)|| / s`` over its condition ``s``."""
    B = fam.B0 + g * fam.B1
    w, tol = tolerances.eigenvalue_conditions(B)
    return float(tol[np.argmin(np.abs(np.abs(w) - 1.0))])


def bisect_tol(fam, g: float, rule: str = "strict") -> float:
    """How far the cross-check's gain may sit from the exact crossing ``g``.

    ``gain_margin_bisect`` decides ``rho >= 1`` (strict) or ``rho > 1 + marginal_tol``
    on eigenvalues off by :func:`circle_tol`, and bisects to ``xtol = 1e-12``: the gain is
    off by (threshold shift + eigenvalue error) / ``|d|z|/dg|``, with the slope from
    the left / right eigenvectors (``dz/dg = y^H B1 x / y^H x``).
    """
    if not math.isfinite(g) or g == 0.0:
        return 0.0
    B = fam.B0 + g * fam.B1
    w, vl, vr = __import__("scipy.linalg").linalg.eig(B, left=True, right=True)
    i = int(np.argmin(np.abs(np.abs(w) - 1.0)))
    y, x, z = vl[:, i], vr[:, i], w[i]
    dz = (np.conj(y) @ fam.B1 @ x) / (np.conj(y) @ x)
    slope = abs(np.real(np.conj(z) * dz)) / abs(z)
    shift = fam.marginal_tol if rule == "marginal" else 0.0
    return tolerances.SAFETY * (shift + circle_tol(fam, g)) / slope + 1e-12 * (1 + abs(g))


def simple_pole_tol(A, z) -> float:
    """Wilkinson's bound for the (simple) eigenvalue of ``A`` nearest ``z``."""
    w, tol = tolerances.eigenvalue_conditions(A)
    return float(tol[np.argmin(np.abs(w - z))])


# --------------------------------------------------------------------------- QEP vs bisection


@pytest.mark.parametrize("lam,P,M", DESIGNS)
def test_qep_margins_equal_bisection(lam, P, M):
    fam = gain_family(ctrl(lam, P, M))
    gm = gain_margins(fam)
    assert gm.method == "rank1-pencil" and gm.route == "eq6.1"
    for sign, strict, marginal in ((1, gm.gain_margin_up, gm.gain_margin_up_marginal),
                                   (-1, gm.gain_margin_down, gm.gain_margin_down_marginal)):
        assert strict == pytest.approx(gain_margin_bisect(fam, sign),
                                       abs=bisect_tol(fam, strict))
        assert marginal == pytest.approx(gain_margin_bisect(fam, sign, rule="marginal"),
                                         abs=bisect_tol(fam, marginal, "marginal"))
    # at each crossing a pole sits on the unit circle, to its eigenvalue's rounding floor
    for c in gm.crossings:
        assert c.residual <= circle_tol(fam, c.gain)
        assert min(abs(abs(fam.moving(c.gain)) - 1.0)) <= circle_tol(fam, c.gain)


@pytest.mark.parametrize("delay", [1, 2, 3])
def test_qep_margins_equal_bisection_with_a_delay_held(delay):
    fam = gain_family(ctrl(1.0, 9, 2), delay=delay)
    gm = gain_margins(fam)
    assert gm.gain_margin_up == pytest.approx(gain_margin_bisect(fam, 1),
                                              abs=bisect_tol(fam, gm.gain_margin_up))
    assert gm.gain_margin_down == pytest.approx(gain_margin_bisect(fam, -1),
                                                abs=bisect_tol(fam, gm.gain_margin_down))


@pytest.mark.parametrize("L", ["dmc", "deadbeat"])
def test_qep_margins_on_a_second_order_plant_and_other_observers(L):
    model = DualModel.exact(SECOND, 12)
    fam = gain_family(design.unconstrained(model, 10, 2, 0.5), L)
    gm = gain_margins(fam)
    assert 0 < gm.gain_margin_up < math.inf
    assert gm.gain_margin_up == pytest.approx(gain_margin_bisect(fam, 1),
                                              abs=bisect_tol(fam, gm.gain_margin_up))
    assert gm.gain_margin_down == pytest.approx(gain_margin_bisect(fam, -1),
                                                abs=bisect_tol(fam, gm.gain_margin_down))


def _stein_crossings(fam):
    """The crossings of the Stein QEP (any rank), verified and polished the same way."""
    cand, singular = margins._stein_gains(fam.B0, fam.B1)
    assert not singular
    return margins._crossings_from(fam, cand, margins.VERIFY_TOL)


def _same_crossings(a, b, rel=1e-9):
    assert [round(c.gain, 6) for c in a] == [round(c.gain, 6) for c in b]
    for x, y in zip(a, b, strict=True):
        assert x.gain == pytest.approx(y.gain, rel=rel, abs=rel)
        assert x.pole == pytest.approx(y.pole, abs=1e-9)


@pytest.mark.parametrize("lam,P,M", DESIGNS)
@pytest.mark.parametrize("delay", [0, 3])
def test_rank_one_pencil_finds_the_stein_qep_crossings(lam, P, M, delay):
    """The (2 m + 1) pencil of G(z) - G(1/z) and the 2 m^2 Stein QEP: same crossings."""
    fam = gain_family(ctrl(lam, P, M), delay=delay)
    got, method = unit_circle_crossings(fam)
    assert method == "rank1-pencil"
    _same_crossings(got, _stein_crossings(fam))
    for c in got:
        assert c.residual <= circle_tol(fam, c.gain)


def test_rank_one_pencil_on_a_large_plant_loop():
    """A model that is not exact for the plant: plant route, co_dim 14 (QEP of size 392)."""
    third = plants.tf([1.0], [15.0, 23.0, 9.0, 1.0], Ts=1.0)
    c = design.unconstrained(DualModel.from_plant(third, 10, slow="dmc"), 10, 2, 0.5)
    fam = plant_gain_family(c, third)
    assert fam.route == "plant" and fam.co_dim >= 12
    gm = gain_margins(fam)
    assert gm.method == "rank1-pencil"
    _same_crossings(gm.crossings, _stein_crossings(fam), rel=1e-8)
    assert gm.gain_margin_up == pytest.approx(gain_margin_bisect(fam, 1),
                                              abs=bisect_tol(fam, gm.gain_margin_up))
    assert gm.gain_margin_down == pytest.approx(gain_margin_bisect(fam, -1),
                                            abs=bisect_tol(fam, gm.gain_margin_down))


def test_rank_one_direction_without_rank_one_factors():
    """U1 V1 not a factorisation of B1 (rank one): the leading singular pair is used."""
    fam = _family([[0.5, 0.2], [0.1, 0.3]], [[1.0, 2.0], [0.5, 1.0]])
    gm = gain_margins(fam)
    assert gm.method == "rank1-pencil"
    _same_crossings(gm.crossings, _stein_crossings(fam))
    assert gm.gain_margin_up == pytest.approx(gain_margin_bisect(fam, 1),
                                            abs=bisect_tol(fam, gm.gain_margin_up))
    assert gm.gain_margin_down == pytest.approx(gain_margin_bisect(fam, -1),
                                            abs=bisect_tol(fam, gm.gain_margin_down))


def test_multi_input_gain_direction_uses_the_stein_qep():
    mimo = plants.mimo([[G, G], [G, plants.tf([1.0], [2.0, 1.0])]], Ts=0.3)
    fam = gain_family(design.unconstrained(DualModel.exact(mimo, 6), 6, 1, 0.5))
    gm = gain_margins(fam)
    assert gm.method == "stein-qep"
    assert gm.gain_margin_up_marginal == pytest.approx(
        gain_margin_bisect(fam, 1, rule="marginal"),
        abs=bisect_tol(fam, gm.gain_margin_up_marginal, "marginal"))
    assert gm.gain_margin_down_marginal == pytest.approx(
        gain_margin_bisect(fam, -1, rule="marginal"),
        abs=bisect_tol(fam, gm.gain_margin_down_marginal, "marginal"))


def test_a_pole_running_along_the_circle_falls_back_to_the_scan():
    """B(g) = [[g, -1], [1, 0]]: z^2 - g z + 1, both poles on |z| = 1 for |g| <= 2.

    G(z) = G(1/z) for every z, so the pencil is singular; the marginal margins are +-2.
    """
    fam = _family([[0.0, -1.0], [1.0, 0.0]], [[1.0, 0.0], [0.0, 0.0]])
    gm = gain_margins(fam)
    assert gm.method == "scan+bisection"
    assert gm.gain_margin_up == gm.gain_margin_down == 0.0
    # at g = +-2 the double pole z = +-1 is defective, |z| - 1 ~ sqrt(|g| - 2): the
    # eigenvalue error is O(sqrt(eps)) ~ 1e-8 in z, O(eps) in g; 1e-6 is the scan's bisection
    # resolution (no conditioning bound exists at a defective point)
    assert gm.gain_margin_up_marginal == pytest.approx(2.0, abs=1e-6)
    assert gm.gain_margin_down_marginal == pytest.approx(-2.0, abs=1e-6)


def test_plant_route_gives_the_same_margins_for_an_exact_model():
    c = ctrl(0.5, 9, 2)
    a, b = gain_margins(gain_family(c)), gain_margins(plant_gain_family(c, G))
    assert b.route == "plant"
    assert a.gain_margin_up == pytest.approx(b.gain_margin_up, abs=1e-8)
    assert a.gain_margin_down == pytest.approx(b.gain_margin_down, abs=1e-8)


def test_gain_margin_down_is_the_plant_gain_through_zero():
    """Delta k = -1 switches the plant off: the integrating controller has a pole at 1."""
    for lam, P, M in DESIGNS[:5]:
        gm = gain_margins(ctrl(lam, P, M))
        assert gm.gain_margin_down == pytest.approx(-1.0, abs=1e-9)
        low = [c for c in gm.crossings if c.gain < 0]
        assert low[-1].pole == pytest.approx(1.0, abs=1e-9)


def test_thesis_example_gain_bound_lam0_P8_M1():
    gm = gain_margins(ctrl(0.0, 8, 1))
    assert gm.gain_margin_up == pytest.approx(4.7268832, abs=1e-6)
    up = [c for c in gm.crossings if c.gain > 0][0]
    assert up.pole == pytest.approx(-1.0, abs=1e-9)  # leaves the circle at the Nyquist frequency


# --------------------------------------------------------------------------- root locus


@pytest.mark.parametrize("lam,P,M,delay", [(0.5, 9, 2, 0), (0.5, 9, 2, 2), (2.0, 7, 1, 0),
                                           (0.0, 8, 1, 3)])
def test_root_locus_matches_python_control(lam, P, M, delay):
    fam = gain_family(ctrl(lam, P, M), delay=delay)
    gains = np.linspace(0.0, 12.0, 13)
    ours, theirs = root_locus(fam, gains), root_locus_control(fam, gains)
    assert ours.shape == theirs.shape == (gains.size, fam.co_dim)
    for a, b in zip(ours, theirs, strict=True):
        rest = list(b)
        # python-control takes the roots of the characteristic polynomial; where two
        # branches meet on the real axis (the breakaway points of this grid) a double
        # root is off by ~ sqrt(eps x coefficients) ~ 1e-8: 1e-6 keeps two orders
        for z in a:  # multiset match, nearest first
            k = int(np.argmin([abs(z - w) for w in rest]))
            assert abs(z - rest.pop(k)) < 1e-6 * max(1.0, abs(z))
    # and the full loop's naive eigenvalues contain the moving poles
    for g, row in zip(gains, ours, strict=True):
        naive = np.linalg.eigvals(fam.matrix(g))
        _, conds = tolerances.eigenvalue_conditions(fam.matrix(g))
        for z in row:
            if abs(z) > 0.05:  # away from the nilpotent cluster (error eps^(1/k) there)
                assert np.min(np.abs(naive - z)) < max(1e-6, float(np.min(conds)))


def test_root_locus_needs_a_single_input_family():
    mimo = plants.mimo([[G, G], [G, plants.tf([1.0], [2.0, 1.0])]], Ts=0.3)
    fam = gain_family(design.unconstrained(DualModel.exact(mimo, 6), 6, 1, 0.5))
    with pytest.raises(WorkbenchError, match=r"^family:"):
        root_locus_control(fam, [0.0, 1.0])


# --------------------------------------------------------------------------- IMC structure


@pytest.mark.parametrize("lam,P,M", DESIGNS)
def test_nominal_poles_are_controller_and_observer_poles(lam, P, M):
    c = ctrl(lam, P, M)
    loop = mismatch_loop(c, "dmc")
    ctrl_p = closed_loop_poles(MODEL, c.K).exact
    # DMC observer = IMC: the error dynamics keep the model's slow pole a, the rest at 0
    obs = loop.observer_poles
    assert obs.size == MODEL.nx
    # the exact-pole split of the observer's structure: rounding of an nx-size computation
    exact = tolerances.rounding(MODEL.nx, np.linalg.norm(MODEL.Phi, 2))
    assert obs[0] == pytest.approx(A_SLOW, abs=exact)
    assert np.max(np.abs(obs[1:])) <= exact
    expected = np.concatenate([ctrl_p, obs])
    assert loop.poles.size == expected.size == 2 * MODEL.nx
    for z in expected:  # simple poles: their own condition; the zeros: the exact split
        tol = simple_pole_tol(loop.A, z) if abs(z) > 1e-6 else 2 * exact
        assert np.min(np.abs(loop.poles - z)) <= max(tol, exact)
    rho = max(np.max(np.abs(ctrl_p)), A_SLOW)
    assert loop.spectral_radius == pytest.approx(rho, abs=simple_pole_tol(loop.A, rho))
    # the eq. 6.1 nominal matrix is block triangular: no mismatch, no coupling
    nx = MODEL.nx
    assert np.all(loop.A[nx:, :nx] == 0)
    np.testing.assert_array_equal(loop.A, loop.A_nominal)


def test_exact_poles_remove_the_spurious_nilpotent_scatter():
    loop = mismatch_loop(ctrl(0.0, 8, 1), "dmc", gain=0.5)
    small = loop.poles[np.abs(loop.poles) < 0.3]
    n = loop.A.shape[0]
    assert np.max(np.abs(small)) <= tolerances.rounding(n, np.linalg.norm(loop.A, 2))  # zeros
    naive_small = loop.naive[np.abs(loop.naive) < 0.3]
    # rounding noise of the shift blocks: a k-block perturbed by delta scatters to
    # delta^(1/k); with k ~ 9 any delta above 1e-36 exceeds 1e-4 (only an exact zero fails)
    assert np.max(np.abs(naive_small)) > 1e-4
    dominant = loop.poles[np.argmax(np.abs(loop.poles))]
    assert loop.spectral_radius == pytest.approx(loop.spectral_radius_naive,
                                                 abs=simple_pole_tol(loop.A, dominant))


def test_deadbeat_observer_poles_are_zero_except_the_input_level():
    model = DualModel.exact(SECOND, 12)
    loop = mismatch_loop(design.unconstrained(model, 10, 2, 0.5), "deadbeat")
    obs = loop.observer_poles
    # (I - L H) Phi is nilpotent: the moving part of the split is the 3 slow modes of Phi,
    # whose 3x3 nilpotent compression rounds to ~eps^(1/3); naive eigvals scatter far more
    # (Hoelder: a perturbation delta of a nilpotent 3-block moves its eigenvalues delta^(1/3))
    delta = tolerances.rounding(model.nx, np.linalg.norm(model.Phi, 2))
    assert np.max(np.abs(obs)) <= delta ** (1 / 3)
    naive = np.linalg.eigvals((np.eye(model.nx) - loop.L @ model.H) @ model.Phi)
    assert np.max(np.abs(naive)) > 10 * np.max(np.abs(obs))


# --------------------------------------------------------------------------- strict vs marginal


def test_deadbeat_controller_sits_on_the_unit_circle():
    """lam = 0, M = 2: K_mpc is deadbeat, the IMC loop with one extra delay is z^2 - z + 1."""
    c = ctrl(0.0, 10, 2)
    delta = tolerances.rounding(MODEL.nx, np.linalg.norm(MODEL.Phi - MODEL.theta @ c.K, 2))
    # a 2x2 nilpotent part: its eigenvalues move by delta^(1/2) (Hoelder)
    assert np.max(np.abs(closed_loop_poles(MODEL, c.K).exact)) <= delta ** 0.5
    loop = mismatch_loop(c, "dmc", delay=1)
    on_circle = simple_pole_tol(loop.A, np.exp(1j * np.pi / 3))  # a simple pole pair
    ring = loop.poles[np.abs(np.abs(loop.poles) - 1.0) <= on_circle]
    np.testing.assert_allclose(np.sort(np.angle(ring)), [-np.pi / 3, np.pi / 3], atol=on_circle)
    assert loop.verdict == "marginal"
    assert loop.stable_marginal and not loop.stable_strict
    dm = delay_margin(c, "dmc")
    assert (dm.strict, dm.marginal) == (0, 1)
    assert dm.rho[1] == pytest.approx(1.0, abs=on_circle)
    assert dm.routes == ("eq6.1",) * len(dm.rho)
    # gain: 1 + Delta k z^-1 = 0, the pole reaches z = -1 at Delta k = 1
    gm = gain_margins(c)
    tol = bisect_tol(gain_family(c), 1.0)  # eigenvalue error over the crossing's slope
    assert gm.gain_margin_up == pytest.approx(1.0, abs=tol)
    assert gm.gain_margin_up_marginal == pytest.approx(1.0, abs=tol)


def _family(B0, B1, fixed=()):
    m = np.asarray(B0).shape[0]
    return AffineLoop(A0=np.zeros((m, m)), A1=np.zeros((m, m)),
                      fixed=np.asarray(fixed, dtype=complex), T=np.eye(m),
                      B0=np.asarray(B0, dtype=float), B1=np.asarray(B1, dtype=float),
                      U1=np.eye(m), V1=np.eye(m), route="eq6.1")


def test_marginal_rule_passes_a_touching_pole_strict_rule_stops():
    """B(g) = [[1/4, g - 1/4], [7/4 - g, 1/4]]: a real pole touches z = 1 at g = 1 and returns.

    Eigenvalues 1/4 +- sqrt((g - 1/4)(7/4 - g)); |z| = 1 again at g = 1 +- sqrt(3/2).
    """
    fam = _family([[0.25, -0.25], [1.75, 0.25]], [[0.0, 1.0], [-1.0, 0.0]])
    gm = gain_margins(fam)
    # at g = 1 the pole only touches z = 1 (|z| - 1 ~ -(g - 1)^2): no slope, the gain is
    # off by sqrt(eigenvalue error) ~ 1e-8; 1e-6 keeps two orders (no condition bound)
    assert gm.gain_margin_up == pytest.approx(1.0, abs=1e-6)
    up, down = 1.0 + math.sqrt(1.5), 1.0 - math.sqrt(1.5)
    assert gm.gain_margin_up_marginal == pytest.approx(up, abs=bisect_tol(fam, up))
    assert gm.gain_margin_down == pytest.approx(down, abs=bisect_tol(fam, down))
    assert gm.gain_margin_down_marginal == pytest.approx(down, abs=bisect_tol(fam, down))
    assert gain_margin_bisect(fam, 1, rule="marginal") == pytest.approx(
        up, abs=bisect_tol(fam, up, "marginal"))
    assert fam.verdict(1.0) == "marginal" and fam.verdict(1.5) == "stable"


def _with_fixed(A0, moving: int):
    """Family on ``A0 + g e_m e_m^T`` (last state moves) with the other poles fixed."""
    A0 = np.asarray(A0, dtype=float)
    m = A0.shape[0]
    A1 = np.zeros((m, m))
    A1[-1, -1] = 1.0
    T = np.eye(m)[:, m - moving:]
    return AffineLoop(A0=A0, A1=A1, fixed=np.linalg.eigvals(A0[:m - moving, :m - moving])
                      .astype(complex), T=T, B0=T.T @ A0 @ T, B1=T.T @ A1 @ T,
                      U1=T.T @ A1[:, -1:], V1=np.eye(m)[-1:] @ T, route="eq6.1")


def test_a_simple_fixed_pole_on_the_circle_is_excluded_and_named():
    """diag(1, 0.5 + g): the fixed z = 1 cannot end a margin; the rest |0.5 + g| < 1 does."""
    fam = _with_fixed(np.diag([1.0, 0.5]), 1)
    gm = gain_margins(fam)
    assert gm.excluded == (1 + 0j,) and gm.defective == ()
    assert gm.nominal_radius == 1.0 and gm.rest_radius == pytest.approx(0.5)
    # the moving block is 1 x 1, 0.5 + g: each crossing is a couple of roundings
    rel = tolerances.rounding(2)
    assert gm.gain_margin_up == pytest.approx(0.5, rel=rel)
    assert gm.gain_margin_down == pytest.approx(-1.5, rel=rel)
    assert gm.gain_margin_up_marginal == pytest.approx(0.5, rel=rel)


def test_a_defective_fixed_pole_on_the_circle_gives_zero_margins():
    """[[1, 1], [0, 1]] (a Jordan block at z = 1, rank(A - I) = 1) is unstable: not excluded."""
    fam = _with_fixed([[1.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.5]], 1)
    gm = gain_margins(fam)
    assert gm.excluded == () and gm.defective == (1 + 0j,)
    assert gm.gain_margin_up == gm.gain_margin_down == 0.0
    assert gm.gain_margin_up_marginal == gm.gain_margin_down_marginal == 0.0


def test_a_semisimple_double_fixed_pole_on_the_circle_is_excluded():
    fam = _with_fixed(np.diag([1.0, 1.0, 0.5]), 1)
    gm = gain_margins(fam)
    assert gm.excluded == (1 + 0j,) and gm.defective == ()
    assert gm.gain_margin_up == pytest.approx(0.5, rel=tolerances.rounding(2))  # 1 x 1 block


def test_unstable_fixed_poles_give_zero_margins():
    fam = AffineLoop(A0=np.zeros((2, 2)), A1=np.zeros((2, 2)),
                     fixed=np.array([1.2 + 0j]), T=np.eye(2)[:, :1], B0=np.array([[0.1]]),
                     B1=np.array([[0.1]]), U1=np.ones((1, 1)), V1=np.ones((1, 1)),
                     route="eq6.1")
    gm = gain_margins(fam)
    assert gm.gain_margin_up == gm.gain_margin_up_marginal == 0.0
    assert gm.gain_margin_down == gm.gain_margin_down_marginal == 0.0
    assert gain_margin_bisect(fam, 1) == 0.0


def test_no_crossing_means_an_infinite_margin():
    fam = AffineLoop(A0=np.zeros((1, 1)), A1=np.zeros((1, 1)), fixed=np.zeros(0, dtype=complex),
                     T=np.eye(1), B0=np.array([[0.5]]), B1=np.zeros((1, 1)),
                     U1=np.zeros((1, 1)), V1=np.zeros((1, 1)), route="eq6.1")
    gm = gain_margins(fam)
    assert gm.gain_margin_up == math.inf and gm.gain_margin_down == -math.inf
    assert unit_circle_crossings(fam) == ((), "stein-qep")


# --------------------------------------------------------------------------- delay margin


@pytest.mark.parametrize("lam,P,M,expected", [(0.0, 5, 1, 3), (2.0, 7, 1, 4), (3.0, 10, 1, 4),
                                              (3.0, 10, 2, 5), (0.5, 10, 4, 2)])
def test_delay_margins_of_the_thesis_tables(lam, P, M, expected):
    dm = delay_margin(ctrl(lam, P, M))
    assert dm.strict == dm.marginal == expected
    assert dm.rho[expected] < 1.0 < dm.rho[expected + 1]
    assert not dm.lower_bound


def test_delay_margin_agrees_with_the_plant_loop():
    c = ctrl(3.0, 10, 2)
    a = delay_margin(c)
    b = delay_margin(c, plant=G, max_delay=8)
    assert a.marginal == b.marginal == 5
    # two loop matrices (eq. 6.1 and the plant loop) with the same dominant, simple pole;
    # its condition differs per delay and route: 1e-9 stands for both Wilkinson bounds
    # (about 1e-13 here), not derived per delay
    np.testing.assert_allclose(a.rho, b.rho[: len(a.rho)], atol=1e-9)
    # a model that is not exact for the plant uses the plant loop throughout
    dmc_model = DualModel.from_plant(G, 9, slow="dmc")
    d = delay_margin(design.unconstrained(dmc_model, 10, 2, 3.0), plant=G, max_delay=8)
    assert set(d.routes) == {"plant"}


def test_delay_search_beyond_the_model_is_a_lower_bound_or_uses_the_plant():
    small = DualModel.exact(G, 2)
    c = design.unconstrained(small, 2, 1, 3.0)
    with pytest.raises(WorkbenchError, match=r"^max_delay:"):
        delay_margin(c, max_delay=20)
    dm = delay_margin(c, plant=G, max_delay=12)
    assert "plant" in dm.routes and dm.routes[0] == "eq6.1"


# --------------------------------------------------------------------------- review API


def test_robustness_report_is_json_ready():
    rep = robustness_report(ctrl(0.5, 9, 2), G)
    doc = json.loads(json.dumps(to_json(rep), allow_nan=False))
    for key in ("gain_margin_up", "gain_margin_down", "delay_margin", "method", "tolerances",
                "gain_margin_up_marginal", "delay_margin_marginal", "nominal", "route"):
        assert key in doc
    assert doc["route"] == "eq6.1"
    # pinned to 10 decimals (half a digit) plus the computed margin's own error bound
    assert doc["gain_margin_up"] == pytest.approx(
        9.6291615543, abs=5e-11 + bisect_tol(gain_family(ctrl(0.5, 9, 2)), 9.6291615543))
    assert doc["delay_margin"] == 3
    assert doc["tolerances"]["marginal_tol"] == 1e-8
    rep2 = robustness_report(design.unconstrained(DualModel.from_plant(G, 9, slow="dmc"), 9, 2,
                                                  0.5), G)
    assert rep2["route"] == "plant" and rep2["gain_margin_up"] > 0


# --------------------------------------------------------------------------- bad input


def test_bad_input_names_the_argument():
    c = ctrl(0.5, 9, 2)
    fam = gain_family(c)
    cases = [
        (lambda: gain_margins(c.model), r"^target:"),
        (lambda: gain_margins(c, marginal_tol=-1.0), r"^marginal_tol:"),
        (lambda: unit_circle_crossings(c), r"^family:"),
        (lambda: unit_circle_crossings(fam, verify_tol=0.0), r"^verify_tol:"),
        (lambda: gain_margin_bisect(fam, 1, rule="loose"), r"^rule:"),
        (lambda: gain_margin_bisect(fam, 2), r"^sign:"),
        (lambda: gain_margin_bisect(fam, 1, gain_max=-1.0), r"^gain_max:"),
        (lambda: gain_margin_bisect(fam, 1, grid=1), r"^grid:"),
        (lambda: gain_margin_bisect(c, 1), r"^family:"),
        (lambda: root_locus(fam, [0.0, np.nan]), r"^gains:"),
        (lambda: root_locus_control(fam, [np.inf]), r"^gains:"),
        (lambda: delay_margin(c.model), r"^ctrl:"),
        (lambda: delay_margin(c, max_delay=-2), r"^max_delay:"),
        (lambda: delay_margin(c, gain=np.nan), r"^gain:"),
        (lambda: robustness_report(c.model, G), r"^ctrl:"),
        (lambda: affine_split(np.eye(2), [0.0], np.ones((2, 1)), np.ones((1, 2))), r"^exact:"),
        (lambda: affine_split(np.eye(2), [0.0, 0.0], np.ones((2, 1)), np.ones((1, 2)), tol=0),
         r"^tol:"),
    ]
    for call, pattern in cases:
        with pytest.raises(WorkbenchError, match=pattern):
            call()


# --------------------------------------------------------------------------- the study


@pytest.fixture(scope="module")
def study_items(study_runs):
    ran = study_runs(["ch6.rootlocus"])  # the session's shared run (conftest), as run_studies
    assert all(s.error is None for s in ran), [s.error for s in ran]
    return {it.id: it for s in ran for it in s.items}


def test_study_reproduces_the_delay_tables(study_items):
    assert study_items["ch6.table6_4.matches.marginal"].computed == 65
    assert study_items["ch6.table6_4.matches.strict"].computed == 65
    assert study_items["ch6.table6_5.matches.marginal"].computed == 70
    assert study_items["ch6.table6_5.matches.strict"].computed == 66
    for M in (2, 3, 4, 5):
        item = study_items[f"ch6.table6_5.lam0.M{M}.strict"]
        assert item.status == "differs" and item.note.startswith("unspecified-in-thesis")
        assert study_items[f"ch6.table6_5.lam0.M{M}"].status == "match"
    assert study_items["ch6.table6_4.lam1.25.P7"].status == "match"
    assert study_items["ch6.table6_5.lam2.75.M3"].status == "match"


def test_study_verdicts_and_gain_bound(study_items):
    for key in "abcd":
        assert study_items[f"ch6.dk10.{key}.verdict"].status == "qualitative-pass"
        assert study_items[f"ch6.dk10.{key}.rho"].status == "new"
    for M in (1, 2):
        assert study_items[f"ch6.dd5.M{M}.verdict"].status == "qualitative-pass"
    item = study_items["ch6.gain_margin.lam0_P8_M1"]
    assert item.status == "differs" and item.computed == pytest.approx(4.7268832, abs=1e-6)
    assert item.note.startswith("read-off-figure:")


def test_delay_tables_count_each_printed_cell_once(study_items):
    cells = {t: [it for k, it in study_items.items() if k.startswith(f"ch6.{t}.lam")
                 and it.role == "printed"] for t in ("table6_4", "table6_5")}
    assert len(cells["table6_4"]) == 20 and len(cells["table6_5"]) == 50
    assert all(it.status == "match" for c in cells.values() for it in c)
    # the strict rule: the same cells, a second reading
    strict = [it for it in study_items.values() if it.id.startswith("ch6.table6_")
              and it.id.endswith(".strict") and it.role == "reading"]
    assert len(strict) == 70 and sum(it.status == "differs" for it in strict) == 4
    # the range rows' grid points are expanded evidence
    grid = [it for it in study_items.values() if it.role == "expanded"]
    # Table 6.4: 3 range rows of 4 lam each, Table 6.5: 1 of 5; x 5 columns x 2 rules
    assert len(grid) == (3 * 4 + 5) * 5 * 2
    assert study_items["ch6.table6_4.lam0.25-1.P5"].status == "match"
    assert study_items["ch6.table6_4.lam0.25.P5"].role == "expanded"
    assert study_items["ch6.table6_5.lam0.M1"].role == "printed"


def test_margins_json_leaves_out_the_family_it_keeps_for_the_slopes():
    """``GainMargins`` / ``Crossing`` keep their loop family (PRIVATE) for the lazy slopes;
    the one JSON rule (base.jsonify) never writes it."""
    gm = gain_margins(gain_family(ctrl(0.0, 8, 1)))
    assert gm._family is not None and gm.crossings
    doc = json.loads(json.dumps(to_json(gm)))
    assert "_family" not in doc
    assert all("_family" not in c for c in doc["crossings"])
