"""Verdicts that fit the plant's shape (issue 19, items 4-6).

A 3 x 2 plant (more outputs than inputs), a 2 x 3 plant (more inputs than outputs) and
a plant with a zero at s = 0 (no steady-state gain) are reviewed and checked against an
independent textbook loop written here: the exact plant as a ZOH state space, the
predictions of eq. 4.1 from its own step coefficients, the move of eq. 4.3 from
``(A^T Gamma A + Lambda)^{-1} A^T Gamma (Y_sp - Y_free)``.
"""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import cont2discrete, tf2ss

from workbench.app.review import review
from workbench.base.errors import WorkbenchError

P, M, LAM, N_MODEL = 15, 2, 0.1, 20


def _doc(num, den, setpoint, steps=150) -> str:
    mimo = isinstance(num[0], list)
    plant = (f'kind = "mimo"\nchannel_kind = "tf"\nnum = {num}\nden = {den}\n' if mimo
             else f'kind = "tf"\nnum = {num}\nden = {den}\n')
    return (f"[plant]\n{plant}Ts = 1.0\n\n[model]\nn = {N_MODEL}\nslow = \"exact\"\n\n"
            f"[controller]\nP = {P}\nM = {M}\nlam = {LAM}\n\n"
            f"[simulation]\nsteps = {steps}\nsetpoint = {setpoint}\n")


NUM32 = [[[1.0], [0.5]], [[0.4], [1.2]], [[0.8], [0.9]]]
DEN32 = [[[5.0, 1], [4.0, 1]], [[3.0, 1], [6.0, 1]], [[4.0, 1], [5.0, 1]]]
NUM23 = [[[1.0], [0.5], [0.7]], [[0.4], [1.2], [0.3]]]
DEN23 = [[[5.0, 1], [4.0, 1], [3.0, 1]], [[3.0, 1], [6.0, 1], [2.0, 1]]]


def _state_space(num, den):
    """Block-diagonal ZOH realisation (Ts = 1) of the ny x nu matrix of channels."""
    ny, nu = len(num), len(num[0])
    blocks = []
    for i in range(ny):
        for j in range(nu):
            A, B, C, _, _ = cont2discrete(
                tf2ss(np.array(num[i][j], float), np.array(den[i][j], float)), 1.0, "zoh")
            blocks.append((i, j, A, B, C))
    n = sum(b[2].shape[0] for b in blocks)
    A = np.zeros((n, n))
    B = np.zeros((n, nu))
    C = np.zeros((ny, n))
    o = 0
    for i, j, a, b, c in blocks:
        k = a.shape[0]
        A[o:o + k, o:o + k], B[o:o + k, j], C[i, o:o + k] = a, b.ravel(), c.ravel()
        o += k
    return A, B, C


def _textbook_loop(A, B, C, ysp, steps):
    """Unconstrained MPC on the exact plant state (nominal, no observer needed)."""
    ny, nu = C.shape[0], B.shape[1]
    # step coefficients S_i = sum_{l < i} C A^l B, i = 1..P
    S, Al, acc = [], np.eye(A.shape[0]), np.zeros((ny, nu))
    for _ in range(P):
        acc = acc + C @ Al @ B
        S.append(acc.copy())
        Al = Al @ A
    Dm = np.zeros((ny * P, nu * M))               # output-major rows, input-major columns
    for i in range(ny):
        for j in range(nu):
            for r in range(P):
                for c in range(min(r + 1, M)):
                    Dm[i * P + r, j * M + c] = S[r - c][i, j]
    H = Dm.T @ Dm + LAM * np.eye(nu * M)
    gain = np.linalg.solve(H, Dm.T)
    x, u = np.zeros(A.shape[0]), np.zeros(nu)
    Ysp = np.repeat(np.asarray(ysp, float), P)
    ys, us, dus = [], [], []
    for _ in range(steps):
        ys.append(C @ x)
        free, xf = np.zeros((ny, P)), x.copy()
        for r in range(P):                        # inputs held at u(k-1)
            xf = A @ xf + B @ u
            free[:, r] = C @ xf
        dU = gain @ (Ysp - free.ravel())
        du = dU[::M]
        u = u + du
        x = A @ x + B @ u
        us.append(u.copy())
        dus.append(du)
    return np.array(ys), np.array(us), np.array(dus)


def _checks(res):
    return {c["id"]: c for c in res["checks"]}


@pytest.fixture(scope="module")
def r32():
    return review(tomllib.loads(_doc(NUM32, DEN32, [1.0, 0.5, -0.5])))


def test_3x2_loop_matches_the_textbook_loop(r32):
    A, B, C = _state_space(NUM32, DEN32)
    y, u, du = _textbook_loop(A, B, C, [1.0, 0.5, -0.5], 150)
    sim = r32["analyses"]["simulation"]
    np.testing.assert_allclose(np.asarray(sim["y"]), y, atol=1e-8)
    np.testing.assert_allclose(np.asarray(sim["u"]), u, atol=1e-8)


def test_3x2_reachable_steady_state_and_verdicts(r32):
    A, B, C = _state_space(NUM32, DEN32)
    y, _, _ = _textbook_loop(A, B, C, [1.0, 0.5, -0.5], 600)
    ss = r32["analyses"]["steady_state"]
    assert ss["rank"] == 2 and ss["structural_poles_at_1"] == 1
    G1 = np.array([[1.0, 0.5], [0.4, 1.2], [0.8, 0.9]])
    # the unreachable direction: the left null vector of G(1) (numpy SVD)
    w = np.linalg.svd(G1)[0][:, 2]
    assert abs(abs(np.dot(w, ss["unreachable_output_directions"][0])) - 1) < 1e-12
    case = ss["setpoints"][0]
    assert not case["reachable"]
    np.testing.assert_allclose(case["loop"]["y"], y[-1], rtol=1e-9, atol=1e-12)
    u_ls = np.linalg.lstsq(G1, [1.0, 0.5, -0.5], rcond=None)[0]
    np.testing.assert_allclose(case["least_squares"]["offset"],
                               np.array([1.0, 0.5, -0.5]) - G1 @ u_ls, atol=1e-12)
    ch = _checks(r32)
    assert r32["checks"][0]["id"] == "steady_state_gain"
    assert ch["steady_state_gain"]["status"] == "warn"
    assert "no tuning can help" in ch["steady_state_gain"]["advice"]
    # the pole at 1 is structural, the design itself is stable: no "detune"
    assert ch["nominal_stability"]["status"] == "pass"
    assert "structural" in ch["nominal_stability"]["detail"]
    assert ch["offset_free"]["status"] == "pass"
    assert "reachable steady state" in ch["offset_free"]["detail"]
    assert not any("detune" in c.get("advice", "") for c in r32["checks"])


def test_2x3_non_unique_steady_input_is_named():
    res = review(tomllib.loads(_doc(NUM23, DEN23, [1.0, 0.5])))
    A, B, C = _state_space(NUM23, DEN23)
    y, u, _ = _textbook_loop(A, B, C, [1.0, 0.5], 150)
    np.testing.assert_allclose(np.asarray(res["analyses"]["simulation"]["y"]), y, atol=1e-8)
    ss = res["analyses"]["steady_state"]
    G1 = np.array([[1.0, 0.5, 0.7], [0.4, 1.2, 0.3]])
    v = np.linalg.svd(G1)[2][2]                     # the right null vector
    assert ss["rank"] == 2 and len(ss["free_input_directions"]) == 1
    assert abs(abs(np.dot(v, ss["free_input_directions"][0])) - 1) < 1e-12
    case = ss["setpoints"][0]
    assert case["reachable"]
    np.testing.assert_allclose(case["loop"]["y"], [1.0, 0.5], atol=1e-10)
    ch = _checks(res)
    assert ch["steady_state_gain"]["status"] == "pass"
    assert "not unique" in ch["steady_state_gain"]["detail"]
    assert ch["nominal_stability"]["status"] == "pass"
    assert ch["offset_free"]["status"] == "pass"


def test_zero_dc_gain_says_unreachable_and_ramping():
    num, den = [5.0, 0.0], [10.0, 7.0, 1.0]          # 5s / ((2s+1)(5s+1))
    res = review(tomllib.loads(_doc(num, den, 1.0, steps=300)))
    A, B, C, _, _ = cont2discrete(tf2ss(np.array(num), np.array(den)), 1.0, "zoh")
    y, u, du = _textbook_loop(A, B, C, [1.0], 300)
    np.testing.assert_allclose(np.asarray(res["analyses"]["simulation"]["u"]), u[:, 0],
                               rtol=1e-9, atol=1e-8)
    ss = res["analyses"]["steady_state"]
    assert ss["rank"] == 0
    case = ss["setpoints"][0]
    assert case["ramp"] and not case["reachable"]
    # the textbook loop's move settles at the reported steady move: u ramps
    np.testing.assert_allclose(case["loop"]["du"], du[-1], rtol=1e-9)
    np.testing.assert_allclose(case["loop"]["y"], y[-1], rtol=1e-9)
    assert du[-1, 0] > 0.1 and u[-1, 0] > 0.9 * 300 * du[-1, 0]
    ch = _checks(res)
    assert res["checks"][0]["id"] == "steady_state_gain"
    assert ch["steady_state_gain"]["status"] == "fail"
    assert "DC gain is 0" in ch["steady_state_gain"]["detail"]
    assert "ramps" in ch["steady_state_gain"]["detail"]
    assert ch["offset_free"]["status"] == "fail" and "ramps" in ch["offset_free"]["detail"]
    assert not any("detune" in c.get("advice", "") for c in res["checks"])


def test_square_plant_keeps_its_verdicts():
    """A square full-rank plant: steady_state_gain passes, nothing is called structural."""
    res = review(tomllib.loads(_doc([1.0], [5.0, 1.0], 1.0, steps=80)))
    ch = _checks(res)
    assert ch["steady_state_gain"]["status"] == "pass"
    assert res["analyses"]["steady_state"]["setpoints"][0]["reachable"]
    np.testing.assert_allclose(res["analyses"]["steady_state"]["setpoints"][0]["loop"]["y"],
                               [1.0], atol=1e-10)
    assert "structural" not in ch["nominal_stability"]["detail"]


def test_mimo_step_data_is_refused_with_what_is_supported():
    text = _doc(NUM32, DEN32, [1.0, 0.5, -0.5]).replace(
        f'kind = "mimo"\nchannel_kind = "tf"\nnum = {NUM32}\nden = {DEN32}\n',
        'kind = "step"\nS = [[[0.1, 0.2]], [[0.3, 0.4]]]\n')
    with pytest.raises(WorkbenchError, match=r"\[plant\]\.S.*SISO"):
        review(tomllib.loads(text))


@settings(max_examples=6, deadline=None)
@given(a=st.lists(st.integers(-6, 6), min_size=3, max_size=3), b=st.integers(-6, 6))
def test_3x2_verdicts_do_not_depend_on_units(r32, a, b):
    """Output i in units 10^a[i], the inputs in units 10^b (gamma_y_i by 10^(-2 a_i), lam by
    10^(-2 b)): the same loop, so the same status of every check (conditioning included:
    it judges Gamma_y^1/2 A with the input columns normalised), rank and scaled offsets."""
    ga, gb = 10.0 ** np.array(a, float), 10.0 ** b
    num = [[[float(NUM32[i][j][0] * ga[i] / gb)] for j in range(2)] for i in range(3)]
    sp = [float(v) for v in np.array([1.0, 0.5, -0.5]) * ga]
    weights = f"lam = {float(LAM / gb ** 2)!r}\ngamma_y = {[float(1 / g ** 2) for g in ga]}"
    text = _doc(num, DEN32, sp).replace(f"lam = {LAM}", weights)
    res = review(tomllib.loads(text))
    assert [(c["id"], c["status"]) for c in res["checks"]] == \
        [(c["id"], c["status"]) for c in r32["checks"]]
    assert res["analyses"]["poles"]["controllable_dim"] == \
        r32["analyses"]["poles"]["controllable_dim"]
    ss, ss0 = res["analyses"]["steady_state"], r32["analyses"]["steady_state"]
    assert ss["rank"] == ss0["rank"] == 2
    np.testing.assert_allclose(np.asarray(ss["setpoints"][0]["loop"]["offset"]) / ga,
                               ss0["setpoints"][0]["loop"]["offset"], rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(ss["normalised_singular_values"],
                               ss0["normalised_singular_values"], rtol=1e-9)
