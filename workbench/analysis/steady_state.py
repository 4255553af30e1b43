"""The steady state a plant can reach and the one the MPC loop settles at (issue 19).

Two facts decide whether a setpoint can be met, before any tuning:

* the plant's steady-state gain ``G(1)`` (``ny x nu``; ``K_0`` of the step
  response, sec. 2.2).  A setpoint with a component outside ``range(G(1))`` can
  not be held by any constant input (more outputs than inputs, or a zero at
  ``s = 0`` / ``q = 1``: "no steady-state gain"); with ``rank G(1) < nu`` the
  steady input is not unique (more inputs than outputs).  The rank is decided on
  ``G(1)`` normalised per output row and input column by the largest step
  coefficient of that row / column, so it does not depend on units
  (:data:`RANK_RTOL`);
* the nominal loop of eq. 4.6, ``X(k+1) = (Phi - theta K_mpc) X(k) + theta R Y_sp``
  (incremental dual model, eq. 2.13, with the unconstrained law of eq. 4.3).  Its
  steady state is the final value of ``X`` from rest,
  ``X_ss = lim_{z -> 1} (zI - A_cl)^{-1} theta R Y_sp``: the structural poles at 1
  of the steady-state directions no input moves are uncontrollable and not
  excited, so the limit exists; it is computed as the mean over a circle around
  1 that holds only the poles at 1 (mean-value property: exact regular part, no
  Krylov rank decision, no dependence on the state's units).  It gives the output the
  loop settles at, ``y_ss = H X_ss``, and the move it keeps making,
  ``du_ss = -K X_ss + R Y_sp``; ``du_ss != 0`` is an input ramp (:data:`RAMP_RTOL`).

Also reported: the best any constant input can do, the weighted least-squares
steady state ``min_u ||Gamma_y^(1/2) (y_sp - G(1) u)||`` (``Gamma_y`` of eq. 4.9,
averaged over each output's horizon).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from workbench.base.tol import STEADY_GAIN_RANK_RTOL as RANK_RTOL
from workbench.design.mpc import UnconstrainedMPC
from workbench.model.poles import channel_balance

__all__ = ["RANK_RTOL", "REACH_RTOL", "RAMP_RTOL", "RESIDUE_RTOL", "loop_poles_at_one",
           "loop_steady_state", "steady_state_report"]

# RANK_RTOL (base.tol.STEADY_GAIN_RANK_RTOL): a singular value of the normalised G(1)
# (entries at most 1: each row / column divided by its largest step coefficient) counts as
# zero below RANK_RTOL times the largest normalised step coefficient (1).

REACH_RTOL = 1e-6
"""A setpoint is unreachable when its component outside ``range(G(1))`` (normalised output
coordinates) exceeds ``REACH_RTOL`` times its norm."""

RESIDUE_RTOL = 1e-8
"""A pole at 1 counts as excited (by the inputs, or by a setpoint) when the residue at
``z = 1`` exceeds ``RESIDUE_RTOL`` times the regular part there (same units)."""

AT_ONE_RTOL = 1e-6
"""Eigenvalues of ``A_cl`` within this of 1 are the cluster at 1 (a defective pole at 1 of
multiplicity m spreads by about eps^(1/m)); the circle of :func:`_circle` avoids the rest."""

CIRCLE_NODES = 64
"""Nodes of the trapezoidal mean over the circle around 1 (error about (1/2)^64)."""

RAMP_RTOL = 1e-6
"""The loop ramps its input when the steady move ``|du_ss|`` exceeds ``RAMP_RTOL`` times the
first move from rest ``|R Y_sp|`` (both in the input's units, per input)."""


def _normalisers(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row and column scales: largest ``|S|`` per output, then per input after the rows."""
    a = np.max(np.abs(S), axis=0)                        # (ny, nu) peak per channel
    ry = np.max(a, axis=1)
    ry = np.where(ry > 0, ry, 1.0)
    cu = np.max(a / ry[:, None], axis=0)
    cu = np.where(cu > 0, cu, 1.0)
    return ry, cu


@dataclass(frozen=True)
class _Circle:
    """``A_cl``, its eigenvalues, the radius ``r``, the nodes ``z_k = 1 + r e^{i 2 pi k / N}``
    and the LU factors of ``z_k I - A_cl`` (built once, shared by every right-hand side)."""

    Acl: np.ndarray
    lam: np.ndarray
    r: float
    z: np.ndarray
    lu: tuple


def _circle(ctrl: UnconstrainedMPC) -> _Circle:
    """The nodes around ``z = 1`` of the nominal loop ``A_cl = Phi - theta K`` (eq. 4.6).

    ``r`` is half the distance from 1 to the nearest eigenvalue of ``A_cl`` not at 1
    (``|lambda - 1| > AT_ONE_RTOL``), at most 0.5: the disc holds the poles at 1 only.
    """
    m = ctrl.model
    Acl = m.Phi - m.theta @ ctrl.K
    lam = np.linalg.eigvals(Acl)
    far = np.abs(lam - 1.0)
    far = far[far > AT_ONE_RTOL]
    r = min(0.5, 0.5 * float(far.min())) if far.size else 0.5
    z = 1.0 + r * np.exp(2j * np.pi * np.arange(CIRCLE_NODES) / CIRCLE_NODES)
    I = np.eye(Acl.shape[0])
    lu = tuple(scipy.linalg.lu_factor(zk * I - Acl, check_finite=False) for zk in z)
    return _Circle(Acl=Acl, lam=lam, r=r, z=z, lu=lu)


def _means(c: _Circle, rhs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean over the nodes of ``F(z) = (zI - A_cl)^{-1} rhs`` and of ``(z - 1) F(z)``.

    By the mean-value property the first is the regular part of ``F`` at ``z = 1`` (its
    value when the poles at 1 are not excited), the second its residue at 1; both exact
    up to ``(r / d)^N`` (trapezoidal rule on a circle, ``d`` the next pole's distance).
    """
    rhs = np.asarray(rhs, dtype=complex)
    F = np.array([scipy.linalg.lu_solve(f, rhs, check_finite=False) for f in c.lu])
    w = (c.z - 1.0).reshape((-1,) + (1,) * (F.ndim - 1))
    return np.mean(F, axis=0).real, np.mean(w * F, axis=0).real


def loop_poles_at_one(ctrl: UnconstrainedMPC, circle: _Circle | None = None) -> dict[str, Any]:
    """Whether the loop's poles at 1 are excited by the inputs (eq. 4.6).

    The residue at ``z = 1`` of ``(zI - A_cl)^{-1} theta`` is compared with the regular
    part (both per input column, each state row divided by its output's scale of
    :func:`~workbench.model.poles.channel_balance`, so units do not matter): below
    :data:`RESIDUE_RTOL` times it,
    no input excites a pole at 1 -- the pole is the uncontrollable (structural) one.
    ``count``: eigenvalues of ``A_cl`` in the circle; ``rho_others``: the largest modulus of
    the rest (plain eigvals: the nilpotent shift blocks' spurious moduli, about 0.1-0.3,
    only show when every true pole is smaller).  ``circle``: the nodes of :func:`_circle`
    when the caller already built them.
    """
    m = ctrl.model
    c = circle or _circle(ctrl)
    reg, res = _means(c, m.theta)
    d, _ = channel_balance(m, ctrl.K)        # rows in each output's units: unit-free norms
    reg, res = reg / d[:, None], res / d[:, None]
    num = np.linalg.norm(res, axis=0)
    den = np.linalg.norm(reg, axis=0) + num
    rel = float(np.max(num / np.where(den > 0, den, 1.0)))
    inside = np.abs(c.lam - 1.0) <= c.r
    n_at1 = int(np.sum(inside))
    rho_o = float(np.max(np.abs(c.lam[~inside]))) if np.any(~inside) else 0.0
    return {"count": n_at1, "radius": c.r, "residue_rel": rel, "rho_others": rho_o,
            "excited": bool(rel > RESIDUE_RTOL), "residue_rtol": RESIDUE_RTOL}


def loop_steady_state(ctrl: UnconstrainedMPC, ysp: np.ndarray,
                      circle: _Circle | None = None) -> dict[str, Any]:
    """Steady state of the nominal loop of eq. 4.6 for the constant setpoint ``ysp``.

    ``X_ss = lim_{z -> 1} (zI - A_cl)^{-1} theta R Y_sp`` (the final value of the loop
    from rest): the regular part at ``z = 1`` by the mean over a circle around 1 that
    holds the poles at 1 only (:func:`_means`).  When the setpoint excites a pole at 1
    (residue above :data:`RESIDUE_RTOL` of the regular part, each output divided by its
    scale of :func:`~workbench.model.poles.channel_balance`) the state itself drifts:
    ``status = "no steady state"``.  Returns ``y = H X_ss``, ``du = -K X_ss + R Y_sp``
    and the first move from rest ``R Y_sp``.
    """
    m = ctrl.model
    ysp = np.asarray(ysp, dtype=float).ravel()
    Ysp = np.repeat(ysp, ctrl.P)
    b = m.theta @ (ctrl.R @ Ysp)
    X, res = _means(circle or _circle(ctrl), b)
    d, _ = channel_balance(m, ctrl.K)
    dy = np.array([d[blk.start] for blk in m.blocks]) if len(m.blocks) == m.ny else np.ones(m.ny)
    rel = float(np.linalg.norm(m.H @ res / dy) / max(
        np.linalg.norm(m.H @ X / dy) + np.linalg.norm(ysp / dy), np.finfo(float).tiny))
    if rel > RESIDUE_RTOL:
        return {"status": "no steady state", "y": None, "du": None, "X": None,
                "reason": f"the setpoint excites a pole at 1 (residue {rel:.3g} of the "
                          f"output, above {RESIDUE_RTOL:g})", "residue_rel": rel}
    return {"status": "done", "y": m.H @ X, "du": -ctrl.K @ X + ctrl.R @ Ysp, "X": X,
            "first_move": ctrl.R @ Ysp, "residue_rel": rel}


def steady_state_report(ctrl: UnconstrainedMPC, G1: np.ndarray, setpoints: list[np.ndarray],
                        N: int | None = None) -> dict[str, Any]:
    """Rank / conditioning of ``G(1)`` against the setpoint directions, and the loop's steady
    state for each distinct setpoint (module docstring).

    Parameters
    ----------
    ctrl : UnconstrainedMPC
    G1 : ndarray (ny, nu)
        The plant's steady-state gain (finite).
    setpoints : list of ndarray (ny,)
        The distinct constant setpoints to judge (may be empty).
    N : int, optional
        Step coefficients used for the normalisation (default ``max(P)`` and at least
        ``n + 1``).

    Examples
    --------
    >>> import numpy as np, workbench as wb
    >>> plant = wb.tf([1.0], [5.0, 1.0])
    >>> ctrl = wb.unconstrained(wb.DualModel.exact(plant, 6, Ts=1.0), 6, 1, 0.1)
    >>> rep = wb.steady_state_report(ctrl, np.array([[1.0]]), [np.array([2.0])])
    >>> rep["rank"], rep["setpoints"][0]["reachable"]
    (1, True)
    >>> np.round(rep["setpoints"][0]["loop"]["y"], 9).tolist()
    [2.0]
    """
    m = ctrl.model
    G1 = np.atleast_2d(np.asarray(G1, dtype=float)).reshape(m.ny, m.nu)
    N = N or max(max(ctrl.P), max(m.n) + 1)
    S = np.concatenate([m.step(N), G1[None]], axis=0)
    ry, cu = _normalisers(S)
    Gn = G1 / ry[:, None] / cu[None, :]
    U, sv, Vt = np.linalg.svd(Gn)
    rank = int(np.sum(sv > RANK_RTOL))
    ny, nu = G1.shape
    left = U[:, rank:]                                    # normalised output directions
    right = Vt[rank:].T
    out_dirs = [_unit(d / ry) for d in left.T]            # w^T G(1) = 0 in user units
    in_dirs = [_unit(v / cu) for v in right.T]            # G(1) v = 0 in user units
    gw = np.array([np.mean(g) for g in np.split(np.asarray(ctrl.gamma_y, dtype=float),
                                                 np.cumsum(ctrl.P)[:-1])])
    circle = _circle(ctrl)
    at1 = loop_poles_at_one(ctrl, circle)
    cases = []
    for ysp in setpoints:
        ysp = np.asarray(ysp, dtype=float).ravel()
        yn = ysp / ry
        nrm = float(np.linalg.norm(yn))
        outside = float(np.linalg.norm(left.T @ yn)) / nrm if nrm > 0 else 0.0
        W = np.sqrt(gw)
        u_ls = np.linalg.lstsq(W[:, None] * G1, W * ysp, rcond=None)[0]
        loop = loop_steady_state(ctrl, ysp, circle)
        case = {
            "setpoint": ysp, "reachable": bool(outside <= REACH_RTOL),
            "outside_fraction": outside,
            "least_squares": {"u": u_ls, "y": G1 @ u_ls, "offset": ysp - G1 @ u_ls,
                              "weights": gw},
            "loop": {k: v for k, v in loop.items() if k != "X"},
        }
        if loop["status"] == "done":
            fm = np.abs(loop["first_move"])
            ramp = np.abs(loop["du"]) > RAMP_RTOL * np.where(fm > 0, fm, np.inf)
            case["loop"]["offset"] = ysp - loop["y"]
            case["ramp"] = bool(np.any(ramp))
            case["ramp_inputs"] = np.flatnonzero(ramp).tolist()
        cases.append(case)
    nz = sv[:rank]
    return {
        "G1": G1, "normalised_singular_values": sv, "rank": rank, "ny": ny, "nu": nu,
        "rank_rtol": RANK_RTOL, "reach_rtol": REACH_RTOL, "ramp_rtol": RAMP_RTOL,
        "cond": float(nz[0] / nz[-1]) if rank else None,
        "unreachable_output_directions": out_dirs,
        "free_input_directions": in_dirs,
        "structural_poles_at_1": ny - rank,
        "poles_at_1": at1,
        "normalisation": {"outputs": ry, "inputs": cu,
                          "rule": "G(1) / (largest step coefficient per output row, then "
                                  "per input column)"},
        "setpoints": cases,
    }


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    v = v / n if n > 0 else v
    k = int(np.argmax(np.abs(v)))
    return v if v[k] >= 0 else -v
