"""The DMEKF in the thesis's two-step predictor form (eqs. 3.5-3.8) against a textbook loop."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.base.errors import WorkbenchError
from workbench.identification import dmekf
from workbench.identification.ekf import FORMS, Tuning


def _textbook_predictor(u, y, n, Z0, P0, R, Q):
    """Ljung's two-step EKF written out with the printed blocks K_k, L_k, P_1, P_2, P_3.

    X(k+1) = Phi X + theta u + K e, Theta(k+1) = Theta + L e (eqs. 3.5, 3.6);
    Phi, theta and M = d(Phi X + theta u)/dTheta at the prediction, written by hand here.
    """
    m = n + 1
    Z, P = Z0.copy(), P0.copy()
    out = []
    for k in range(u.size):
        X, h, r = Z[:m], Z[m:2 * m], Z[2 * m:]
        Phi = np.eye(m, k=1)
        Phi[-1, -1] = r[0]
        Mk = np.zeros((m, m + 1))
        Mk[:, :m] = u[k] * np.eye(m)
        Mk[-1, m] = X[-1]
        P1, P2, P3 = P[:m, :m], P[:m, m:], P[m:, m:]
        e = y[k] - X[0]
        S = P1[0, 0] + R
        K = (Phi @ P1[:, 0] + Mk @ P2.T[:, 0]) / S
        L = P2.T[:, 0] / S
        P1n = (Phi @ P1 @ Phi.T + Phi @ P2 @ Mk.T + Mk @ P2.T @ Phi.T + Mk @ P3 @ Mk.T
               - S * np.outer(K, K))
        P2n = Phi @ P2 + Mk @ P3 - S * np.outer(K, L)
        P3n = P3 - S * np.outer(L, L)
        Xn = Phi @ X + h * u[k] + K * e
        Thn = np.concatenate([h, r]) + L * e
        Z = np.concatenate([Xn, Thn])
        P = np.block([[P1n, P2n], [P2n.T, P3n]]) + np.diag(Q)
        out.append(Z)
    return np.array(out), P


@pytest.fixture(scope="module")
def record():
    rng = np.random.default_rng(7)
    N, n = 60, 2
    u = np.sign(rng.standard_normal(N))
    h, r = np.array([0.0, 0.3, 0.2]), 0.7
    x = np.zeros(n + 1)
    y = np.zeros(N)
    for k in range(N):          # the dual model itself generates the data
        y[k] = x[0] + 0.01 * rng.standard_normal()
        x = np.concatenate([x[1:], [r * x[-1]]]) + h * u[k]
    return u, y, n


@pytest.mark.parametrize("engine", ["mapaccum", "loop"])
def test_predictor_form_is_the_printed_recursion(record, engine):
    u, y, n = record
    tun = Tuning(R=1e-4, Q_h=1e-6)
    res = dmekf(u, y, n, tuning=tun, form="predictor", engine=engine)
    m = n + 1
    var_y = float(np.var(y))
    Z0 = np.zeros(2 * m + 1)
    Z0[:m] = y[0]
    Z0[-1] = 0.6
    P0 = np.diag([1.0] * m + [100.0] * m + [100.0]) * var_y
    Q = np.concatenate([np.zeros(m), np.full(m, 1e-6), [0.0]])
    Zs, P = _textbook_predictor(u, y, n, Z0, P0, 1e-4, Q)
    scale = np.max(np.abs(Zs))
    assert res.form == "predictor"
    assert np.max(np.abs(res.Z - Zs)) <= 1e-9 * scale
    assert np.allclose(res.Z_prior[1:], Zs[:-1], rtol=0, atol=1e-9 * scale)
    assert np.allclose(res.P, P, rtol=1e-8, atol=1e-12 * np.max(np.abs(P)))
    assert np.allclose(res.Theta, Zs[-1, m:], rtol=0, atol=1e-9 * scale)


def test_the_two_forms_differ_on_the_bilinear_model_but_agree_on_the_innovation_at_k0(record):
    u, y, n = record
    a = dmekf(u, y, n, form="filter")
    b = dmekf(u, y, n, form="predictor")
    assert a.e[0] == pytest.approx(b.e[0])          # same initial prediction
    assert np.max(np.abs(a.Theta - b.Theta)) > 1e-6  # Jacobian at Z(k|k) vs Z(k|k-1)
    assert set(FORMS) == {"filter", "predictor"}


def test_form_is_checked(record):
    u, y, n = record
    with pytest.raises(WorkbenchError, match="form"):
        dmekf(u, y, n, form="smoother")


def test_sec2_7_window_k31_88_reproduces_both_printed_fits():
    """Plain equation-error LS (numpy, not the library's estimator), n = 30, k = 31..88."""
    from studies import ch2_cases as c2
    from workbench.app.report.records import classify, parse_printed

    for case in (1, 2):
        S = c2.CASES[case]["plant"].step(120)
        k = np.arange(c2.N_DIV + 1, c2.N_REPRO + 1)            # 1-based k = 31..88
        A = np.column_stack([S[k - 2], np.ones(k.size)])       # S_k = a S_(k-1) + b
        (a, b), *_ = np.linalg.lstsq(A, S[k - 1], rcond=None)
        for q, v in (("a", a), ("b", b)):
            assert classify(parse_printed(c2.PUBLISHED_FIT[case][q]), v) == "match", (case, q, v)
        N120 = np.arange(c2.N_DIV + 1, c2.N_DATA + 1)
        A = np.column_stack([S[N120 - 2], np.ones(N120.size)])
        (_, b120), *_ = np.linalg.lstsq(A, S[N120 - 1], rcond=None)
        if case == 1:   # the window the text suggests does not reproduce Case 1's b
            assert classify(parse_printed(c2.PUBLISHED_FIT[1]["b"]), b120) == "differs"
