"""Plants and dual models out to python-control and back; the one dead-time sample rule.

References are python-control's own step / impulse responses and poles (a peer library)
and exact rational arithmetic for the dead-time split.
"""

from __future__ import annotations

from fractions import Fraction

import control
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from workbench.base.errors import WorkbenchError
from workbench.base.tol import EPS, SAMPLE_RTOL
from workbench.model import plants
from workbench.model.dualmodel import DualModel

NUM, DEN = [0.0, 0.0014, 0.0054], [1.0, -1.94, 0.9527]   # a second-order process in q^-1


def _steps(sys, N: int) -> np.ndarray:
    """python-control's step response at samples 1..N (squeezed to (N,) for SISO)."""
    return np.asarray(control.step_response(sys, T=np.arange(N + 1) * sys.dt).outputs)[..., 1:]


def _tol(S: np.ndarray, N: int) -> float:
    """Round-off of N steps of a recursion of unit-size coefficients on values |S|."""
    return 64 * N * EPS * max(1.0, float(np.max(np.abs(S))))


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_discrete_tf_to_control_has_the_plant_step_and_poles(delay):
    g = plants.dtf(NUM, DEN, Ts=0.5, delay=delay)
    sys = g.to_control()
    assert isinstance(sys, control.TransferFunction) and sys.dt == 0.5
    S = g.step(60)
    np.testing.assert_allclose(_steps(sys, 60), S, rtol=0, atol=_tol(S, 60))
    # poles: the plant's two and one z = 0 per sample of dead time (the z^-d)
    want = np.sort_complex(np.concatenate([np.roots(DEN), np.zeros(delay)]))
    np.testing.assert_allclose(np.sort_complex(sys.poles()), want, atol=1e-7)
    # and back: the same plant
    back = plants.from_control(sys)
    np.testing.assert_allclose(back.step(60), S, rtol=0, atol=_tol(S, 60))


def test_continuous_tf_to_control_and_its_exact_discretisation():
    g = plants.tf([2.0], [3.0, 1.0], Ts=0.3)           # 2 / (3 s + 1)
    sys = g.to_control()
    assert sys.dt == 0
    np.testing.assert_allclose(sys.poles(), [-1.0 / 3.0])
    # the ZOH discretisation python-control makes equals the plant's own step data
    S = g.step(40)
    np.testing.assert_allclose(_steps(control.c2d(sys, 0.3, "zoh"), 40), S, atol=_tol(S, 40))


@pytest.mark.parametrize("delay", [0.45, 0.6, 1.0])
def test_continuous_dead_time_goes_out_only_through_a_sampling_time(delay):
    g = plants.tf([1.0], [1.0, 1.0], delay=delay, Ts=0.3)
    with pytest.raises(WorkbenchError, match=r"^plant: .*realization\(Ts\)"):
        g.to_control()
    sys = g.to_control(Ts=0.3)
    assert isinstance(sys, control.StateSpace) and sys.dt == 0.3
    S = g.step(40)
    np.testing.assert_allclose(_steps(sys, 40), S, rtol=0, atol=_tol(S, 40))
    A, B, C = g.realization()                            # the plant's own Ts
    np.testing.assert_array_equal(A, sys.A)
    # poles: e^{-Ts} and one z = 0 per past-input state
    p = np.sort(np.abs(np.linalg.eigvals(A)))
    np.testing.assert_allclose(p[-1], np.exp(-0.3), rtol=1e-12)
    np.testing.assert_allclose(p[:-1], 0.0, atol=1e-12)


def test_step_data_and_mimo_to_control():
    S = np.array([0.2, 0.5, 0.7, 0.8, 0.85])
    sd = plants.StepData(S, Ts=2.0)
    np.testing.assert_allclose(_steps(sd.to_control(), 8), sd.step(8), atol=_tol(S, 8))
    G = plants.mimo([[plants.dtf(NUM, DEN, Ts=1.0), plants.dtf([0.0, 0.5], [1.0, -0.5], Ts=1.0,
                                                                delay=2)],
                     [plants.dtf([0.0, 1.0], [1.0, -0.9], Ts=1.0), sd.__class__(S, Ts=1.0)]])
    sys = G.to_control()
    assert (sys.noutputs, sys.ninputs, sys.dt) == (2, 2, 1.0)
    ref = G.step(30)                                     # (N, ny, nu)
    got = np.asarray(control.step_response(sys, T=np.arange(31)).outputs)[:, :, 1:]
    np.testing.assert_allclose(np.moveaxis(got, -1, 0), ref, atol=_tol(ref, 30))
    with pytest.raises(WorkbenchError, match=r"^plant: the channels have different sampling"):
        plants.mimo([[plants.dtf(NUM, DEN, Ts=1.0), plants.tf([1.0], [1.0, 1.0])]]).to_control()


@pytest.mark.parametrize("form", ["incremental", "absolute"])
def test_dual_model_to_control(form):
    g = plants.dtf(NUM, DEN, Ts=1.0)
    m = DualModel.from_plant(g, n=12, slow="exact", form=form)
    sys = m.to_control()
    assert sys.dt == 1.0 and sys.nstates == m.nx
    np.testing.assert_array_equal(sys.A, m.Phi)
    S = g.step(40)
    if form == "incremental":                        # input du: impulse response = steps
        y = np.asarray(control.impulse_response(sys, T=np.arange(41)).outputs)[1:]
    else:                                            # input u: step response = steps
        y = _steps(sys, 40)
    np.testing.assert_allclose(y, S, rtol=0, atol=1e-10 * np.max(np.abs(S)))
    np.testing.assert_allclose(np.sort_complex(sys.poles()),
                               np.sort_complex(np.linalg.eigvals(m.Phi)), atol=1e-12)


def test_dual_model_without_Ts_is_discrete_with_unspecified_dt():
    m = DualModel.dmc([0.5, 0.75, 0.875], n=2)
    assert m.to_control().dt is True


# ------------------------------------------------------------------- dead-time samples


@given(st.integers(0, 40), st.integers(0, 7), st.sampled_from([0.1, 0.3, 0.25, 1.0, 7.0, 0.05]))
def test_dead_time_samples_is_the_exact_split(whole, eighths, Ts):
    """delay = (whole + eighths/8) Ts rounded to float splits into exactly (whole, eighths/8)."""
    delay = float((whole + Fraction(eighths, 8)) * Fraction(Ts))
    w, f = plants.dead_time_samples(delay, Ts)
    assert w == whole
    assert abs(f - eighths / 8) <= 64 * EPS * max(1, whole)
    assert plants.first_response_index(delay, Ts) == whole + 1


def test_dead_time_samples_snaps_rounding_only():
    assert plants.dead_time_samples(0.3, 0.1) == (3, 0.0)         # 2.9999999999999996
    assert plants.dead_time_samples(0.7, 0.1) == (7, 0.0)         # 6.999999999999999
    w, f = plants.dead_time_samples(0.1 * (3 + 10 * SAMPLE_RTOL), 0.1)
    assert w == 3 and f > SAMPLE_RTOL                             # a real fraction is kept
    with pytest.raises(WorkbenchError, match=r"^delay:"):
        plants.dead_time_samples(-0.1, 1.0)
    with pytest.raises(WorkbenchError, match=r"^Ts:"):
        plants.dead_time_samples(1.0, 0.0)


@pytest.mark.parametrize("delay, Ts", [(0.0, 0.3), (0.3, 0.1), (0.45, 0.3), (0.6, 0.3),
                                       (2.0, 1.0), (0.7, 0.1)])
def test_first_response_index_is_where_the_step_data_start(delay, Ts):
    """The first non-zero S_k of a strictly proper plant is at first_response_index."""
    S = plants.tf([1.0], [1.0, 1.0], delay=delay).step(30, Ts)
    k = plants.first_response_index(delay, Ts)
    assert np.all(S[:k - 1] == 0) and S[k - 1] > 1e-6
