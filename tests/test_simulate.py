"""Closed-loop simulation of unconstrained MPC (workbench.simulation.loop)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from studies.cases import WOOD_BERRY
from workbench import WorkbenchError, design
from workbench.base.signals import sequence
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.simulation.loop import simulate

G = plants.tf([1.0], [1.0, 1.0], Ts=0.3)


def _ctrl(M: int = 1, lam: float = 0.0, slow="exact", n: int = 8):
    return design.unconstrained(DualModel.from_plant(G, n, slow=slow), 8, M, lam)


def test_nominal_first_sample_is_the_designed_move():
    """At k = 0 the estimate is zero, so du(0) = R Y_sp (eq. 4.3) and y(1) = S_1 du(0)."""
    ctrl = _ctrl()
    res = simulate(ctrl, 5, plant=G)
    assert res.du[0, 0] == pytest.approx(ctrl.R.sum())
    assert res.y[1, 0] == pytest.approx(G.step(1)[0] * res.du[0, 0])


def test_nominal_loop_matches_state_recursion():
    """With the exact plant and the DMC observer the estimate equals the true state (eq. 4.6)."""
    ctrl = _ctrl(M=2, lam=0.1)
    model = ctrl.model
    res = simulate(ctrl, 30, plant=G)
    X = np.zeros(model.nx)
    for k in range(30):
        np.testing.assert_allclose(res.X[k], X, atol=1e-12)
        du = ctrl.move(X, np.ones(8))
        X = model.Phi @ X + model.theta @ du


@pytest.mark.parametrize("gain,delay", [(0.0, 0), (0.5, 0), (-0.3, 0), (0.0, 1)])
def test_offset_free_under_mismatch(gain, delay):
    """Integral action of the incremental form: a stable loop removes the offset."""
    res = simulate(_ctrl(lam=0.5), 200, plant=G, gain=gain, delay=delay)
    assert res.y[-1, 0] == pytest.approx(1.0, abs=1e-6)


def test_dmc_model_against_exact_plant():
    """A truncated DMC model (n = 8, r1 = 1) controlling the exact plant still reaches y = 1."""
    res = simulate(_ctrl(slow="dmc"), 200, plant=G)
    assert res.y[-1, 0] == pytest.approx(1.0, abs=1e-6)


def test_disturbance_is_rejected_with_feedback_but_not_without():
    w = [0.0] * 10 + [0.4]
    fb = simulate(_ctrl(), 120, plant=G, setpoint=0.0, disturbance=w)
    ol = simulate(_ctrl(), 120, plant=G, setpoint=0.0, disturbance=w, observer="none")
    assert fb.y[-1, 0] == pytest.approx(0.0, abs=1e-6)
    assert ol.y[-1, 0] == pytest.approx(0.4, abs=1e-9)
    assert fb.iae[0] < ol.iae[0]


def test_observer_gain_of_ones_equals_dmc():
    """Phi 1 = 1 for an incremental dual model, so L = [1 .. 1] is the DMC bias update."""
    ctrl = _ctrl(M=2)
    a = simulate(ctrl, 40, plant=G, gain=0.4, disturbance=[0] * 5 + [0.2])
    b = simulate(ctrl, 40, plant=G, gain=0.4, disturbance=[0] * 5 + [0.2],
                 observer=np.ones((ctrl.model.nx, 1)))
    np.testing.assert_allclose(a.y, b.y, atol=1e-12)


def test_mimo_wood_berry_tracks_and_decouples():
    model = DualModel.exact(WOOD_BERRY, n=20, delay="auto")
    ctrl = design.unconstrained(model, 20, 2, lam=1.0)
    res = simulate(ctrl, 150, plant=WOOD_BERRY, setpoint=[1.0, 0.0])
    assert res.y.shape == (150, 2) and res.u.shape == (150, 2)
    np.testing.assert_allclose(res.y[-1], [1.0, 0.0], atol=1e-5)
    assert res.y[1, 1] == 0.0  # output 2 has a one-sample dead time beyond the ZOH delay


@settings(max_examples=25, deadline=None)
@given(gain=st.floats(-0.5, 0.5), lam=st.floats(0.0, 2.0))
def test_u_is_cumulative_du(gain, lam):
    res = simulate(_ctrl(M=2, lam=lam), 30, plant=G, gain=gain)
    np.testing.assert_allclose(res.u, np.cumsum(res.du, axis=0), atol=1e-12)


def test_sequence_broadcasting():
    assert sequence(2.0, 3, 1, "s").tolist() == [[2.0]] * 3
    assert sequence([0.0, 1.0], 4, 1, "s")[:, 0].tolist() == [0.0, 1.0, 1.0, 1.0]
    assert sequence([1.0, -1.0], 2, 2, "s").tolist() == [[1.0, -1.0], [1.0, -1.0]]


@pytest.mark.parametrize(
    "kwargs,name",
    [({"steps": 0}, "steps"), ({"steps": 5, "delay": -1}, "delay"),
     ({"steps": 5, "gain": float("nan")}, "gain"), ({"steps": 5, "observer": "kalman"}, "observer"),
     ({"steps": 5, "setpoint": [float("inf")]}, "setpoint"),
     ({"steps": 5, "plant": WOOD_BERRY}, "plant")],
)
def test_bad_input_names_the_argument(kwargs, name):
    steps = kwargs.pop("steps")
    with pytest.raises(WorkbenchError, match=rf"^{name}"):
        simulate(_ctrl(), steps, **kwargs)
