"""Tests of workbench.model.plants: exact ZOH step / impulse data (DESIGN.md "Step data").

Convention under test: ``step(N)[0]`` is ``S_1`` and ``S_i`` is the continuous unit
step response sampled at ``t = i*Ts`` (thesis eq. 2.1-2.2 use these ``S_j``; the
dynamic matrix of eq. 4.1 is built from them).
"""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from tests import tolerances
from workbench.base.errors import WorkbenchError
from workbench.model import plants

TABLE41_NUM = [0.0, 0.0014, 0.0054]
TABLE41_DEN = [1.0, -1.94, 0.9527]


def first_order_step(K, tau, delay, Ts, N):
    """Analytic ``K (1 - exp(-(t - delay)/tau))`` for ``t >= delay`` sampled at ``t = i Ts``."""
    t = np.arange(1, N + 1) * Ts
    return np.where(t >= delay, K * (1.0 - np.exp(-(t - delay) / tau)), 0.0)


def wood_berry():
    """Wood & Berry column (thesis sec. 4.4.3), Ts = 2.5 min."""
    return plants.mimo(
        [
            [plants.tf([12.8], [16.7, 1], 1.0), plants.tf([-18.9], [21.0, 1], 3.0)],
            [plants.tf([6.6], [10.9, 1], 7.0), plants.tf([-19.4], [14.4, 1], 3.0)],
        ],
        Ts=2.5,
    )


# --------------------------------------------------------------------------- ContinuousTF


@pytest.mark.parametrize(
    "K, tau, delay, Ts",
    [(1.0, 1.0, 0.0, 0.3), (2.5, 4.0, 0.0, 1.0), (12.8, 16.7, 1.0, 2.5), (-19.4, 14.4, 3.0, 2.5),
     (6.6, 10.9, 7.0, 2.5), (0.7, 0.5, 1.3, 0.2)],
)
def test_first_order_step_equals_sampled_analytic_response(K, tau, delay, Ts):
    """S_i = K (1 - exp(-(i Ts - delay)/tau)): exact ZOH data, also for fractional dead time."""
    g = plants.tf([K], [tau, 1.0], delay=delay, Ts=Ts)
    N = 60
    # N steps of a stable recursion from one expm: at most one rounding per step summed
    # (observed <= 5 eps; a planted relative error of 1e-12 fails)
    tol = tolerances.rounding(N)
    np.testing.assert_allclose(g.step(N), first_order_step(K, tau, delay, Ts, N),
                               rtol=tol, atol=tol * abs(K))


def test_wood_berry_g11_first_coefficient_fractional_delay():
    """12.8 e^{-s}/(16.7 s + 1), Ts = 2.5: the step has acted 1.5 min at t = Ts."""
    g = plants.tf([12.8], [16.7, 1], delay=1.0, Ts=2.5)
    S = g.step(3)
    # 1 - e^-x loses log10(1 / (1 - e^-x)) digits: eps / (1 - e^-x) per rounding, 4 of them
    x = 1.5 / 16.7
    rel = tolerances.rounding(4, 1.0, 1.0 / (1.0 - np.exp(-x)))
    assert S[0] == pytest.approx(12.8 * (1 - np.exp(-1.5 / 16.7)), rel=rel)
    assert S[1] == pytest.approx(12.8 * (1 - np.exp(-4.0 / 16.7)), rel=rel)


def test_explicit_Ts_argument_overrides_default():
    g = plants.tf([1.0], [2.0, 1.0], Ts=1.0)
    np.testing.assert_allclose(g.step(5, Ts=0.5), first_order_step(1.0, 2.0, 0.0, 0.5, 5),
                               rtol=tolerances.rounding(5))  # 5 steps of the recursion


def test_second_order_step_matches_analytic():
    """1/((s+1)(3s+1)) has y(t) = 1 - 1.5 e^{-t/3} + 0.5 e^{-t}."""
    g = plants.tf([1.0], np.polymul([1, 1], [3, 1]), Ts=0.7)
    t = np.arange(1, 41) * 0.7
    expected = 1 - 1.5 * np.exp(-t / 3) + 0.5 * np.exp(-t)
    tol = tolerances.rounding(40)  # 40 steps; the 2-state expm is well conditioned
    np.testing.assert_allclose(g.step(40), expected, rtol=tol, atol=tol)


def test_underdamped_second_order_matches_scipy_step():
    """A lightly damped pair: compare with scipy's continuous step response at i*Ts."""
    num, den = [4.0], [1.0, 0.4, 4.0]
    g = plants.tf(num, den, Ts=0.25)
    t = np.arange(0, 81) * 0.25
    _, y = scipy.signal.step((num, den), T=t)
    # both are expm-based; the poles' modulus e^(-0.2 Ts) sums a step's rounding over
    # 1 / (1 - e^(-0.05)) = 20 steps, times the 2-state realisation's size
    memory = 1.0 / (1.0 - np.exp(-0.2 * 0.25))
    np.testing.assert_allclose(g.step(80), y[1:], rtol=0,
                               atol=tolerances.rounding(2, np.max(np.abs(y)), memory))


@pytest.mark.parametrize("delay, Ts", [(0.0, 1.0), (0.7, 0.5), (2.0, 0.5), (3.3, 1.1)])
def test_integrator_step_is_ramp_after_delay(delay, Ts):
    """1/s e^{-delay s}: S_i = max(0, i Ts - delay) (exact also for a pole at s = 0)."""
    g = plants.tf([1.0], [1.0, 0.0], delay=delay, Ts=Ts)
    t = np.arange(1, 21) * Ts
    # the ramp accumulates Ts (and the fractional first sample) 20 times: 20 roundings of t
    tol = tolerances.rounding(20, t[-1])
    np.testing.assert_allclose(g.step(20), np.maximum(0.0, t - delay), rtol=0, atol=tol)
    assert g.dcgain() == np.inf


@pytest.mark.parametrize("delay, Ts, d", [(2.0, 1.0, 2), (5.0, 2.5, 2), (3.0, 0.5, 6)])
def test_exact_multiple_delay_gives_d_zero_samples(delay, Ts, d):
    """A dead time of d*Ts: S_1..S_d are exactly 0 and S_{d+i} is the undelayed S_i."""
    g = plants.tf([3.0], [2.0, 1.0], delay=delay, Ts=Ts)
    g0 = plants.tf([3.0], [2.0, 1.0], Ts=Ts)
    S = g.step(30)
    assert np.all(S[:d] == 0.0)
    assert S[d] != 0.0
    # the same recursion shifted by d samples (same expm, the delay's part is exact)
    np.testing.assert_allclose(S[d:], g0.step(30 - d), rtol=tolerances.rounding(30))


def test_exact_multiple_delay_with_decimal_sampling_interval():
    """delay = 0.3 and Ts = 0.1 is a dead time of exactly 3 samples: S_3 = y(0+) = 0."""
    g = plants.tf([1.0], [1.0, 1.0], delay=0.3, Ts=0.1)
    S = g.step(6)
    assert np.all(S[:3] == 0.0)


def test_biproper_plant_step0_and_impulse():
    """(2s + 1)/(s + 1) has S_0 = 2 (feed-through); h_1 = S_1 - S_0."""
    g = plants.tf([2.0, 1.0], [1.0, 1.0], Ts=0.5)
    t = np.arange(1, 6) * 0.5
    S = g.step(5)
    tol = tolerances.rounding(5)  # 5 steps
    np.testing.assert_allclose(S, 1.0 + np.exp(-t), rtol=tol)
    assert g.step0() == pytest.approx(2.0)
    h = g.impulse(5)
    # a difference of two S: absolute rounding of |S| <= 2
    np.testing.assert_allclose(h, np.diff(np.concatenate([[2.0], S])), rtol=0, atol=2 * tol)
    # with dead time there is no feed-through at t = 0
    assert plants.tf([2.0, 1.0], [1.0, 1.0], delay=0.2, Ts=0.5).step0() == 0.0


@pytest.mark.parametrize(
    "plant",
    [
        plants.tf([12.8], [16.7, 1], 1.0, Ts=2.5),
        plants.tf([1.0], [1.0, 0.0], 0.7, Ts=0.5),
        plants.dtf(TABLE41_NUM, TABLE41_DEN, delay=2),
    ],
    ids=["fractional-delay", "integrator", "discrete"],
)
def test_impulse_is_difference_of_step(plant):
    """h_i = S_i - S_{i-1} with S_0 = 0 (absolute-input model coefficients, eq. 2.16)."""
    S = plant.step(40)
    h = plant.impulse(40)
    # one subtraction per coefficient (absolute rounding of |S|), 40 for the running sum
    scale = np.max(np.abs(S))
    np.testing.assert_allclose(h, np.diff(np.concatenate([[0.0], S])), rtol=0,
                               atol=tolerances.rounding(1, scale))
    np.testing.assert_allclose(np.cumsum(h), S, rtol=0, atol=tolerances.rounding(40, scale))


def test_continuous_response_method_matches_step():
    g = plants.tf([12.8], [16.7, 1], delay=1.0, Ts=2.5)
    t = np.arange(1, 11) * 2.5
    # one expm per t against a 10-step recursion
    np.testing.assert_allclose(g.response(t), g.step(10), rtol=tolerances.rounding(10))
    assert g.response(np.array([0.5]))[0] == 0.0


def test_continuous_dcgain_and_discrete_poles():
    g = plants.tf([6.0], [2.0, 3.0, 1.0], Ts=0.4)  # poles -1, -0.5
    assert g.dcgain() == pytest.approx(6.0)
    np.testing.assert_allclose(np.sort(g.discrete_poles()[0].real),
                               np.sort(np.exp(np.array([-1.0, -0.5]) * 0.4)),
                               rtol=tolerances.rounding(2))  # exp of simple, separated roots


@settings(max_examples=40, deadline=None)
@given(
    K=st.floats(0.1, 20.0),
    tau=st.floats(0.2, 30.0),
    delay=st.floats(0.0, 10.0),
    Ts=st.floats(0.05, 3.0),
)
def test_first_order_step_is_monotone_and_approaches_dc_gain(K, tau, delay, Ts):
    """A stable first-order plant: S_i non-decreasing, bounded by K and S_N -> K."""
    g = plants.tf([K], [tau, 1.0], delay=delay, Ts=Ts)
    N = int(np.ceil((delay + 40 * tau) / Ts)) + 2
    S = g.step(N)
    # x <- e x + f with e = e^(-Ts / tau) sums a step's rounding over 1 / (1 - e) steps
    # (the recursion's memory, up to 600 here), not over all N
    tol = tolerances.rounding(int(1.0 / -np.expm1(-Ts / tau)) + 2)
    assert np.all(np.diff(S) >= -tol * K)
    assert np.all(S <= K * (1 + tol))
    assert np.all(S >= 0)
    assert S[-1] == pytest.approx(K, rel=tol + np.exp(-40.0))  # 40 time constants
    assert g.dcgain() == pytest.approx(K)


# --------------------------------------------------------------------------- DiscreteTF


def hand_recursion(num, den, delay, N):
    """y(k) = -sum a_i y(k-i) + sum b_i u(k-i-delay) for a unit step u(k) = 1, k >= 0."""
    y = np.zeros(N + 1)
    for k in range(N + 1):
        acc = 0.0
        for i, b in enumerate(num):
            if k - i - delay >= 0:
                acc += b
        for i, a in enumerate(den[1:], start=1):
            if k - i >= 0:
                acc -= a * y[k - i]
        y[k] = acc / den[0]
    return y[1:]


def recursion_tol(den, S) -> float:
    """Absolute bound on two evaluations of the recursion ``den(q^-1) S = num(q^-1) u``:
    each step's rounding (``eps |S|``) is summed over the memory ``1 / (1 - rho)`` of the
    slowest pole and amplified by the same transient gain."""
    memory = 1.0 / (1.0 - np.max(np.abs(np.roots(den))))
    return tolerances.rounding(int(np.ceil(memory)), np.max(np.abs(S)), memory)


@pytest.mark.parametrize("delay", [0, 1, 4])
def test_discrete_step_equals_difference_equation(delay):
    """A(q^-1) y = q^-delay B(q^-1) u for a unit step (the DARMA model of eq. 2.5)."""
    g = plants.dtf(TABLE41_NUM, TABLE41_DEN, delay=delay)
    ref = hand_recursion(TABLE41_NUM, TABLE41_DEN, delay, 200)
    np.testing.assert_allclose(g.step(200), ref, rtol=0, atol=recursion_tol(TABLE41_DEN, ref))


def test_discrete_delay_shifts_by_whole_samples():
    g0 = plants.dtf(TABLE41_NUM, TABLE41_DEN)
    g3 = plants.dtf(TABLE41_NUM, TABLE41_DEN, delay=3)
    S0, S3 = g0.step(50), g3.step(53)
    assert np.all(S3[:3] == 0.0)
    np.testing.assert_array_equal(S3[3:], S0)


def test_discrete_normalises_leading_denominator_and_gain():
    g = plants.dtf([0.0, 2.0], [2.0, -1.0])  # = q^-1 / (1 - 0.5 q^-1), gain 2
    np.testing.assert_allclose(g.step(3), [1.0, 1.5, 1.75])
    assert g.dcgain() == pytest.approx(2.0)
    np.testing.assert_allclose(g.discrete_poles()[0], [0.5])


def test_discrete_table41_dc_gain_and_poles():
    g = plants.dtf(TABLE41_NUM, TABLE41_DEN)
    assert g.dcgain() == pytest.approx(0.0068 / (1 - 1.94 + 0.9527))
    p = g.discrete_poles()[0]
    np.testing.assert_allclose(np.sort_complex(p), np.sort_complex(np.roots(TABLE41_DEN)))
    assert g.step0() == 0.0
    # an integrating discrete plant
    assert plants.dtf([0, 1], [1, -1]).dcgain() == np.inf


# --------------------------------------------------------------------------- from_control


def test_from_control_continuous_tf():
    g = plants.from_control(control.tf([12.8], [16.7, 1]), delay=1.0)
    assert isinstance(g, plants.ContinuousTF)
    assert g.delay == 1.0
    np.testing.assert_allclose(g.step(20, Ts=2.5), first_order_step(12.8, 16.7, 1.0, 2.5, 20),
                               rtol=tolerances.rounding(20))  # 20 steps of the recursion


@pytest.mark.parametrize("dt", [1, True])
def test_from_control_discrete_tf_in_z(dt):
    """(0.0014 z + 0.0054)/(z^2 - 1.94 z + 0.9527) is the Table 4.1 process in q^-1."""
    sys = control.tf([0.0014, 0.0054], [1, -1.94, 0.9527], dt=dt)
    g = plants.from_control(sys, Ts=1.0 if dt is True else None)  # dt=True: Ts is needed
    assert isinstance(g, plants.DiscreteTF)
    assert g.Ts == 1.0
    np.testing.assert_allclose(g.num, TABLE41_NUM)
    np.testing.assert_allclose(g.den, TABLE41_DEN)
    ref = plants.dtf(TABLE41_NUM, TABLE41_DEN).step(100)
    np.testing.assert_allclose(g.step(100), ref, rtol=0, atol=recursion_tol(TABLE41_DEN, ref))


def test_from_control_unspecified_sampling_time_needs_Ts():
    """dt=True is "discrete, sampling time unspecified": never silently Ts = 1."""
    sys = control.tf([0.0014, 0.0054], [1, -1.94, 0.9527], dt=True)
    with pytest.raises(WorkbenchError, match=r"^Ts: the system has an unspecified sampling "
                                             r"time \(dt=True\); pass Ts="):
        plants.from_control(sys)
    with pytest.raises(WorkbenchError, match=r"^Ts:"):
        plants.as_plant(sys)
    assert plants.from_control(sys, Ts=0.25).Ts == 0.25
    with pytest.raises(WorkbenchError, match=r"^Ts: 0.3 differs from the system's sampling"):
        plants.from_control(control.tf([1.0], [1.0, -0.5], dt=0.5), Ts=0.3)


def test_from_control_discrete_with_sample_delay():
    sys = control.tf([0.0014, 0.0054], [1, -1.94, 0.9527], dt=0.5)
    g = plants.from_control(sys, delay=2)
    assert g.Ts == 0.5 and g.delay == 2
    ref = hand_recursion(TABLE41_NUM, TABLE41_DEN, 2, 30)
    np.testing.assert_allclose(g.step(30), ref, rtol=0, atol=recursion_tol(TABLE41_DEN, ref))


def test_from_control_state_space():
    """x' = -2 x + u, y = 3 x: the step response 1.5 (1 - e^{-2t})."""
    sys = control.ss([[-2.0]], [[1.0]], [[3.0]], [[0.0]])
    g = plants.from_control(sys)
    assert isinstance(g, plants.ContinuousTF)
    np.testing.assert_allclose(g.step(10, Ts=0.1), first_order_step(1.5, 0.5, 0.0, 0.1, 10),
                               rtol=tolerances.rounding(10))  # 10 steps of the recursion
    assert plants.as_plant(sys).dcgain() == pytest.approx(1.5)


def test_from_control_mimo_and_bad_object():
    sys = control.tf([[[1.0], [2.0]]], [[[1.0, 1.0], [1.0, 2.0]]])
    g = plants.from_control(sys, delay=[[0.0, 0.5]])
    assert isinstance(g, plants.MIMOPlant)
    assert (g.ny, g.nu) == (1, 2)
    assert g.channels[0][1].delay == 0.5
    with pytest.raises(WorkbenchError, match="sys"):
        plants.from_control("not a system")
    with pytest.raises(WorkbenchError, match="plant"):
        plants.as_plant(42)


# --------------------------------------------------------------------------- MIMO


def test_mimo_shapes_and_channels():
    W = wood_berry()
    assert (W.ny, W.nu, W.Ts) == (2, 2, 2.5)
    S = W.step(40)
    assert S.shape == (40, 2, 2)
    assert W.step0().shape == (2, 2)
    assert W.impulse(40).shape == (40, 2, 2)
    tol = tolerances.rounding(40)  # 40 steps of each channel's recursion
    np.testing.assert_allclose(S[:, 0, 1], first_order_step(-18.9, 21.0, 3.0, 2.5, 40), rtol=tol)
    np.testing.assert_allclose(S[:, 1, 0], first_order_step(6.6, 10.9, 7.0, 2.5, 40), rtol=tol)
    np.testing.assert_allclose(W.dcgain(), [[12.8, -18.9], [6.6, -19.4]])
    # differences, then a 40-term running sum: 40 roundings of max |S|
    np.testing.assert_allclose(np.cumsum(W.impulse(40), axis=0), S, rtol=0,
                               atol=tolerances.rounding(40, np.max(np.abs(S))))


def test_mimo_discrete_poles_merge_common_denominator():
    a = plants.tf([1.0], [2.0, 1.0])
    b = plants.tf([3.0], [2.0, 1.0], delay=1.0)
    c = plants.tf([1.0], [5.0, 1.0])
    G = plants.mimo([[a, b], [a, c]], Ts=1.0)
    p = G.discrete_poles()
    assert len(p) == 2
    np.testing.assert_allclose(p[0], [np.exp(-0.5)])
    np.testing.assert_allclose(np.sort(p[1].real), np.sort(np.exp([-0.5, -0.2])))


def test_mimo_rejects_ragged_and_non_siso():
    a = plants.tf([1.0], [1.0, 1.0])
    with pytest.raises(WorkbenchError, match="channels"):
        plants.mimo([[a, a], [a]])
    with pytest.raises(WorkbenchError, match="channels"):
        plants.mimo([])
    with pytest.raises(WorkbenchError, match=r"channels\[0\]\[1\]"):
        plants.mimo([[a, "x"]])
    with pytest.raises(WorkbenchError, match="Ts"):
        plants.mimo([[a]]).step(5)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(num=[], den=[1, 1]), "num"),
        (dict(num=[np.nan], den=[1, 1]), "num"),
        (dict(num=[1, 1, 1], den=[1, 1]), "num"),
        (dict(num=[1], den=[0, 0]), "den"),
        (dict(num=[1], den=[1, np.inf]), "den"),
        (dict(num=[1], den=[1, 1], delay=-1.0), "delay"),
        (dict(num=[1], den=[1, 1], delay=np.nan), "delay"),
        (dict(num=[1], den=[1, 1], Ts=-1.0), "Ts"),
        (dict(num=[1], den=[1, 1], Ts=0.0), "Ts"),
    ],
)
def test_continuous_bad_input_names_argument(kwargs, name):
    with pytest.raises(WorkbenchError, match=rf"^{name}\b"):
        plants.tf(**kwargs)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(num=[], den=[1]), "num"),
        (dict(num=[1], den=[0, 1]), "den"),
        (dict(num=[1], den=[]), "den"),
        (dict(num=[1], den=[1], delay=1.5), "delay"),
        (dict(num=[1], den=[1], delay=-1), "delay"),
    ],
)
def test_discrete_bad_input_names_argument(kwargs, name):
    with pytest.raises(WorkbenchError, match=rf"^{name}\b"):
        plants.dtf(**kwargs)


@pytest.mark.parametrize("Ts", [-1.0, 0.0, np.nan])
def test_discrete_bad_Ts_names_argument(Ts):
    with pytest.raises(WorkbenchError, match=r"^Ts\b"):
        plants.dtf([0, 1], [1, -0.5], Ts=Ts)


@pytest.mark.parametrize("N", [0, -3, 2.5, True])
def test_bad_N_names_argument(N):
    for g in (plants.tf([1], [1, 1], Ts=1.0), plants.dtf([0, 1], [1, -0.5]), wood_berry()):
        with pytest.raises(WorkbenchError, match=r"^N\b"):
            g.step(N)


def test_missing_Ts_names_argument():
    with pytest.raises(WorkbenchError, match=r"^Ts\b"):
        plants.tf([1], [1, 1]).step(5)
    with pytest.raises(WorkbenchError, match=r"^Ts\b"):
        plants.tf([1], [1, 1], Ts=1.0).step(5, Ts=-0.5)


def test_workbench_error_is_value_error():
    with pytest.raises(ValueError):
        plants.tf([1], [0])


def test_step_data_plant_holds_or_refuses_beyond_the_data():
    """A measured step response (StepData): DMC hold beyond S_N, or an error naming N."""
    S = [0.1, 0.5, 0.9, 1.0]
    held = plants.StepData(S, Ts=0.5)
    np.testing.assert_array_equal(held.step(6), [0.1, 0.5, 0.9, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(held.impulse(4), [0.1, 0.4, 0.4, 0.1])
    assert held.dcgain() == 1.0
    with pytest.raises(WorkbenchError, match=r"^N"):
        plants.StepData(S, Ts=0.5, hold=False).step(5)
    with pytest.raises(WorkbenchError, match=r"^slow"):
        held.discrete_poles()
    with pytest.raises(WorkbenchError, match=r"^Ts"):
        plants.StepData(S, Ts=0.0)
