"""Exact gain and time-delay margins of the mismatch loop (thesis sec. 6.4, root loci).

Sec. 6.4 finds "the Delta k or Delta d that moves the eigenvalues of the system
to the unit circle" by stepping the mismatch until the loop goes unstable.  Here
the gain margin is computed exactly and the stepping is kept as a cross-check.

Gain margins (method ``"stein-qep"``)
-------------------------------------
The eq. 6.1 loop is affine in the gain error, ``A(Delta k) = A0 + Delta k A1``
(eq. 6.5; :func:`workbench.analysis.loops.gain_family`), and its poles are
``fixed`` and ``eig(B0 + Delta k B1)``, with ``fixed`` exact and independent of
``Delta k`` and ``B(Delta k) = B0 + Delta k B1`` the small, minimal
(controllable and observable) part of the loop seen from the gain error
(:class:`~workbench.analysis.loops.AffineLoop`).  A real matrix ``B`` has an
eigenvalue on the unit circle exactly when two of its eigenvalues (possibly the
same one) multiply to 1 -- ``z`` and ``conj(z) = 1/z`` --, i.e. when the Stein
operator ``B (x) B - I`` is singular (``(x)`` the Kronecker product).  So the
crossing gains are the real eigenvalues ``Delta k`` of the quadratic
eigenvalue problem

    [(B0 (x) B0 - I) + Delta k (B0 (x) B1 + B1 (x) B0) + Delta k^2 (B1 (x) B1)] v = 0,

solved with a companion linearisation and the QZ algorithm
(``scipy.linalg.eig`` of a pencil; the infinite eigenvalues that the low rank
of ``B1`` produces are dropped).  Every real candidate is *verified*: ``B``
must have an eigenvalue within ``verify_tol`` of the unit circle there (pairs
like ``z = 2, 1/2`` also solve the QEP and are rejected); the survivors are
polished by Newton's method on ``|z(Delta k)|^2 = 1`` (first-order eigenvalue
derivative ``y^H B1 x / y^H x``).  Between consecutive crossings the spectral
radius stays on one side of 1, so the stability of each interval is decided at
its midpoint.  Then, with the thesis's definition "the largest value for
which every smaller value keeps the loop stable":

* ``gain_margin_up`` (strict rule, ``|z| < 1``): the first positive crossing,
  0 if the nominal loop is not strictly stable, ``inf`` if there is none;
* ``gain_margin_up_marginal`` (``|z| <= 1 + marginal_tol`` allowed): the left
  end of the first positive interval whose midpoint is unstable (a pole that
  touches the circle and returns does not end it);
* ``gain_margin_down`` / ``_marginal``: the same towards negative ``Delta k``
  (a value ``<= 0``; ``-1`` is the plant gain going through zero).

:func:`gain_margin_bisect` finds the same numbers by a grid scan of the exact
spectral radius and bisection (the cross-check: the strict margins agree to ~1e-10;
the marginal ones differ by about ``marginal_tol`` / slope, ~1e-8, the band edge).

Delay margin
------------
``Delta d`` is an integer number of samples; :func:`delay_margin` evaluates the
exact spectral radius for ``Delta d = 0, 1, ..`` and returns the largest
``Delta d`` for which every ``d <= Delta d`` is stable, under both rules.  The
eq. 6.1 loop represents delays up to :func:`workbench.analysis.loops.max_delay`
of the model exactly; with a ``plant`` given, larger delays use
:func:`~workbench.analysis.loops.observer_loop` (``eigvals`` with a condition
bound).  When stability holds up to the last delay checked the result is a
lower bound (``lower_bound = True``).

Root locus
----------
With one input, ``det(zI - A(Delta k)) = 0`` is ``1 - Delta k G(z) = 0`` with the
loop transfer function ``G(z) = V1 (zI - B0)^-1 U1`` of the moving part, so the
locus of the moving poles is python-control's root locus of ``-G``
(:func:`root_locus_control`), cross-checked against :func:`root_locus`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from workbench.analysis import loops
from workbench.analysis.loops import AffineLoop, gain_family, observer_loop, plant_gain_family
from workbench.analysis.poles import DEFAULT_TOL, MARGINAL_TOL, verdict
from workbench.design.unconstrained import UnconstrainedMPC
from workbench.errors import WorkbenchError
from workbench.plants import as_plant

__all__ = [
    "Crossing",
    "GainMargins",
    "DelayMargin",
    "unit_circle_crossings",
    "gain_margins",
    "gain_margin_bisect",
    "delay_margin",
    "root_locus",
    "root_locus_control",
    "robustness_report",
    "VERIFY_TOL",
]

VERIFY_TOL = 1e-7
"""A QEP candidate is a crossing when an eigenvalue lies within this of ``|z| = 1``."""

_IMAG_TOL = 1e-6  # relative imaginary part allowed in a "real" QEP eigenvalue (verified after)


@dataclass(frozen=True)
class Crossing:
    """A gain error at which a pole of the loop lies on the unit circle.

    Attributes
    ----------
    gain : float
        ``Delta k``.
    pole : complex
        The pole on ``|z| = 1`` (non-negative imaginary part).
    residual : float
        ``| |pole| - 1 |`` after polishing.
    """

    gain: float
    pole: complex
    residual: float

    @property
    def omega(self) -> float:
        """Angle of the pole, rad/sample (``pi`` is the Nyquist frequency)."""
        return float(np.angle(self.pole))


@dataclass(frozen=True)
class GainMargins:
    """Gain margins of a loop affine in ``Delta k`` (module docstring).

    Attributes
    ----------
    gain_margin_up, gain_margin_down : float
        Strict rule (``|z| < 1``): largest ``Delta k >= 0`` (smallest ``<= 0``) such
        that the loop is stable on ``[0, Delta k)`` (``(Delta k, 0]``); ``inf`` if unbounded.
    gain_margin_up_marginal, gain_margin_down_marginal : float
        Marginal rule (``|z| <= 1 + marginal_tol``).
    crossings : tuple of Crossing
        Every verified crossing, by increasing gain.
    nominal_radius : float
        Exact spectral radius at ``Delta k = 0``.
    fixed_radius : float
        Largest modulus of the poles no ``Delta k`` moves.
    co_dim : int
        Dimension of the moving part the QEP was solved on.
    method : str
        ``"stein-qep"`` or ``"scan+bisection"`` (singular pencil fallback).
    route : str
        ``"eq6.1"`` or ``"plant"`` (see :class:`~workbench.analysis.loops.AffineLoop`).
    marginal_tol, verify_tol : float
    """

    gain_margin_up: float
    gain_margin_down: float
    gain_margin_up_marginal: float
    gain_margin_down_marginal: float
    crossings: tuple[Crossing, ...]
    nominal_radius: float
    fixed_radius: float
    co_dim: int
    method: str
    route: str
    marginal_tol: float = MARGINAL_TOL
    verify_tol: float = VERIFY_TOL


@dataclass(frozen=True)
class DelayMargin:
    """Integer time-delay margin (module docstring).

    Attributes
    ----------
    strict, marginal : int or None
        Largest ``Delta d`` such that every ``0 <= d <= Delta d`` is stable under
        the strict (``|z| < 1``) / marginal (``|z| <= 1 + tol``) rule; ``None`` when
        the nominal loop (``d = 0``) already fails.
    rho : tuple of float
        Exact spectral radius for ``d = 0 .. checked``.
    routes : tuple of str
        Loop used per delay: ``"eq6.1"`` (exact poles) or ``"plant"`` (``eigvals``).
    checked : int
        Largest delay evaluated.
    lower_bound : bool
        True when the marginal rule still held at ``checked`` (the margin is at least that).
    gain : float
        Gain error held during the search.
    marginal_tol : float
    """

    strict: int | None
    marginal: int | None
    rho: tuple[float, ...]
    routes: tuple[str, ...]
    checked: int
    lower_bound: bool
    gain: float = 0.0
    marginal_tol: float = MARGINAL_TOL
    error_bounds: tuple[float, ...] = field(default=())


# ------------------------------------------------------------------------------ crossings


def _as_family(target, L, delay, tol, marginal_tol) -> AffineLoop:
    if isinstance(target, AffineLoop):
        return target
    if isinstance(target, UnconstrainedMPC):
        return gain_family(target, L, delay=delay, tol=tol, marginal_tol=marginal_tol)
    raise WorkbenchError(
        f"target: expected an AffineLoop or an UnconstrainedMPC, got {type(target).__name__}"
    )


def _closest_to_circle(B: np.ndarray):
    w, vl, vr = scipy.linalg.eig(B, left=True, right=True)
    i = int(np.argmin(np.abs(np.abs(w) - 1.0)))
    return w[i], vl[:, i], vr[:, i]


def _polish(fam: AffineLoop, g: float, iters: int = 8) -> tuple[float, complex, float]:
    """Newton on ``|z(g)|^2 - 1 = 0`` for the eigenvalue of ``B(g)`` nearest the circle."""
    best = None
    for _ in range(iters + 1):
        z, y, x = _closest_to_circle(fam.B0 + g * fam.B1)
        res = abs(abs(z) - 1.0)
        if best is None or res < best[2]:
            best = (g, z, res)
        if res < 1e-15:
            break
        den = np.vdot(y, x)
        if den == 0:
            break
        dz = np.vdot(y, fam.B1 @ x) / den
        slope = 2.0 * float(np.real(np.conj(z) * dz))
        if slope == 0 or not np.isfinite(slope):
            break
        step = (abs(z) ** 2 - 1.0) / slope
        if not np.isfinite(step) or abs(step) > 1e-3 * (1.0 + abs(g)):
            break
        g = g - step
    g, z, res = best
    return float(g), complex(z.real, abs(z.imag)), float(res)


def unit_circle_crossings(
    family: AffineLoop, *, verify_tol: float = VERIFY_TOL, gain_max: float = 1e8
) -> tuple[tuple[Crossing, ...], str]:
    """All real ``Delta k`` where a moving pole of ``family`` is on ``|z| = 1`` (Stein QEP).

    Parameters
    ----------
    family : AffineLoop
    verify_tol : float
        Acceptance band ``| |z| - 1 |`` of a candidate before polishing.
    gain_max : float
        Candidates with ``|Delta k| > gain_max`` are ignored.

    Returns
    -------
    (crossings, method)
        Crossings by increasing gain; ``method`` is ``"stein-qep"``, or
        ``"scan+bisection"`` when the pencil is singular (then the crossings are
        located by :func:`gain_margin_bisect`-style scans in both directions).
    """
    if not isinstance(family, AffineLoop):
        raise WorkbenchError(f"family: expected an AffineLoop, got {type(family).__name__}")
    if not (verify_tol > 0):
        raise WorkbenchError(f"verify_tol: expected a positive tolerance, got {verify_tol!r}")
    m = family.co_dim
    if m == 0 or not np.any(family.B1):
        return (), "stein-qep"
    B0, B1 = family.B0, family.B1
    I = np.eye(m * m)
    K0 = np.kron(B0, B0) - I
    K1 = np.kron(B0, B1) + np.kron(B1, B0)
    K2 = np.kron(B1, B1)
    Z = np.zeros_like(I)
    Aa = np.block([[Z, I], [-K0, -K1]])
    Bb = np.block([[I, Z], [Z, K2]])
    w = scipy.linalg.eig(Aa, Bb, right=False, homogeneous_eigvals=True)
    alpha, beta = w[0], w[1]
    scale = max(np.linalg.norm(Aa, 1), np.linalg.norm(Bb, 1))
    if np.any((np.abs(alpha) < 1e-12 * scale) & (np.abs(beta) < 1e-12 * scale)):
        return _scan_crossings(family, verify_tol), "scan+bisection"
    finite = np.abs(beta) > 1e-14 * np.maximum(np.abs(alpha), 1e-300)
    cand = alpha[finite] / beta[finite]
    cand = cand[np.isfinite(cand)]
    cand = cand[np.abs(cand.imag) <= _IMAG_TOL * (1.0 + np.abs(cand.real))].real
    cand = cand[np.abs(cand) <= gain_max]
    found: list[Crossing] = []
    for g in np.sort(cand):
        z, _, _ = _closest_to_circle(B0 + g * B1)
        if abs(abs(z) - 1.0) > verify_tol * (1.0 + abs(z)):
            continue
        gp, zp, res = _polish(family, float(g))
        if any(abs(gp - c.gain) <= 1e-9 * (1.0 + abs(gp)) for c in found):
            continue
        found.append(Crossing(gain=gp, pole=zp, residual=res))
    found.sort(key=lambda c: c.gain)
    return tuple(found), "stein-qep"


def _scan_crossings(family: AffineLoop, verify_tol: float) -> tuple[Crossing, ...]:
    out = []
    for sign in (1.0, -1.0):
        for rule in ("strict",):
            g = gain_margin_bisect(family, sign, rule=rule)
            if math.isfinite(g) and g != 0.0:
                z, _, _ = _closest_to_circle(family.B0 + g * family.B1)
                out.append(Crossing(gain=g, pole=complex(z.real, abs(z.imag)),
                                    residual=abs(abs(z) - 1.0)))
    return tuple(sorted(out, key=lambda c: c.gain))


def _side_margin(family: AffineLoop, points: list[float], sign: float, tol: float):
    """Strict and marginal margin on one side from the crossing gains (module docstring)."""
    rho0 = family.spectral_radius(0.0)
    dist = sorted({abs(p) for p in points if sign * p > 0})
    if rho0 < 1.0 - tol:
        strict = sign * dist[0] if dist else sign * math.inf
    else:
        strict = 0.0
    if rho0 > 1.0 + tol:
        return strict, 0.0
    prev = 0.0
    for p in dist:
        if family.spectral_radius(sign * 0.5 * (prev + p)) > 1.0 + tol:
            return strict, sign * prev if prev else 0.0
        prev = p
    if family.spectral_radius(sign * (prev + max(1.0, prev))) > 1.0 + tol:
        return strict, sign * prev if prev else 0.0
    return strict, sign * math.inf


def gain_margins(
    target,
    L="dmc",
    *,
    delay: int = 0,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
    verify_tol: float = VERIFY_TOL,
) -> GainMargins:
    """Exact gain margins ``Delta k`` of the mismatch loop (module docstring).

    Parameters
    ----------
    target : AffineLoop or UnconstrainedMPC
        A loop family (:func:`~workbench.analysis.loops.gain_family`,
        :func:`~workbench.analysis.loops.plant_gain_family`), or a design whose
        eq. 6.1 loop is built with observer ``L`` and ``delay``.
    L : "dmc", "deadbeat", None or array_like
        Observer gain (only with a design).
    delay : int
        Time-delay mismatch held fixed (only with a design).
    tol : float
        Relative Krylov tolerance of the exact poles.
    marginal_tol : float
        Band around ``|z| = 1`` of the marginal rule.
    verify_tol : float
        Acceptance band of a QEP candidate.

    Returns
    -------
    GainMargins
    """
    if not (marginal_tol >= 0):
        raise WorkbenchError(f"marginal_tol: expected a tolerance >= 0, got {marginal_tol!r}")
    fam = _as_family(target, L, delay, tol, marginal_tol)
    crossings, method = unit_circle_crossings(fam, verify_tol=verify_tol)
    gains = [c.gain for c in crossings]
    # a crossing within rounding of 0 is the nominal loop on the circle
    gains = [0.0 if abs(g) < 1e-12 else g for g in gains]
    up_s, up_m = _side_margin(fam, gains, 1.0, marginal_tol)
    dn_s, dn_m = _side_margin(fam, gains, -1.0, marginal_tol)
    return GainMargins(
        gain_margin_up=float(up_s), gain_margin_down=float(dn_s),
        gain_margin_up_marginal=float(up_m), gain_margin_down_marginal=float(dn_m),
        crossings=crossings, nominal_radius=fam.spectral_radius(0.0),
        fixed_radius=fam.fixed_radius(), co_dim=fam.co_dim, method=method, route=fam.route,
        marginal_tol=marginal_tol, verify_tol=verify_tol,
    )


def gain_margin_bisect(
    family: AffineLoop,
    sign: float = 1.0,
    *,
    rule: str = "strict",
    gain_max: float = 100.0,
    grid: int = 4001,
    xtol: float = 1e-12,
) -> float:
    """Gain margin by scanning the exact spectral radius and bisecting (the cross-check).

    The loop is declared unstable at ``g`` when ``rho(g) >= 1`` (``rule="strict"``)
    or ``rho(g) > 1 + marginal_tol`` (``"marginal"``); ``g`` runs over ``grid``
    equally spaced points of ``[0, sign * gain_max]``, and the first unstable point
    is bracketed and bisected to ``xtol``.  An excursion narrower than the grid
    spacing can be missed -- this is a cross-check, not the method.

    Returns
    -------
    float
        The margin (``sign * inf`` if stable on the whole range, 0 if the nominal
        loop fails the rule).
    """
    if not isinstance(family, AffineLoop):
        raise WorkbenchError(f"family: expected an AffineLoop, got {type(family).__name__}")
    if rule not in ("strict", "marginal"):
        raise WorkbenchError(f"rule: expected 'strict' or 'marginal', got {rule!r}")
    if sign not in (1, -1, 1.0, -1.0):
        raise WorkbenchError(f"sign: expected +1 or -1, got {sign!r}")
    if not (gain_max > 0 and np.isfinite(gain_max)):
        raise WorkbenchError(f"gain_max: expected a positive finite range, got {gain_max!r}")
    if isinstance(grid, bool) or not isinstance(grid, (int, np.integer)) or grid < 2:
        raise WorkbenchError(f"grid: expected an integer >= 2, got {grid!r}")
    tol = family.marginal_tol

    def bad(g: float) -> bool:
        rho = family.spectral_radius(g)
        return rho >= 1.0 if rule == "strict" else rho > 1.0 + tol

    if bad(0.0):
        return 0.0
    pts = sign * np.linspace(0.0, gain_max, int(grid))
    prev = 0.0
    for g in pts[1:]:
        if bad(float(g)):
            lo, hi = prev, float(g)
            while abs(hi - lo) > xtol * (1.0 + abs(hi)):
                mid = 0.5 * (lo + hi)
                if bad(mid):
                    hi = mid
                else:
                    lo = mid
            return 0.5 * (lo + hi)
        prev = float(g)
    return sign * math.inf


# ------------------------------------------------------------------------------ root locus


def root_locus(family: AffineLoop, gains) -> np.ndarray:
    """Moving poles ``eig(B0 + g B1)`` for each gain, shape ``(len(gains), co_dim)``.

    Rows are sorted by decreasing modulus; the fixed poles are ``family.fixed``.
    """
    g = np.atleast_1d(np.asarray(gains, dtype=float))
    if g.ndim != 1 or not np.all(np.isfinite(g)):
        raise WorkbenchError("gains: expected a finite 1-D sequence of gain errors")
    out = np.zeros((g.size, family.co_dim), dtype=complex)
    for i, gi in enumerate(g):
        p = family.moving(float(gi))
        out[i] = p[np.lexsort((-p.imag, -p.real, -np.round(np.abs(p), 12)))]
    return out


def root_locus_control(family: AffineLoop, gains) -> np.ndarray:
    """python-control's root locus of the equivalent loop transfer function, ``(len, co_dim)``.

    ``control.root_locus_map(ss(B0, U1, -V1, 0, dt), gains)``: the roots of
    ``1 + g (-G(z))``, i.e. of ``det(zI - B0 - g U1 V1)``.  Single-input families only.
    """
    import control

    g = np.atleast_1d(np.asarray(gains, dtype=float))
    if g.ndim != 1 or not np.all(np.isfinite(g)):
        raise WorkbenchError("gains: expected a finite 1-D sequence of gain errors")
    if family.U1.shape[1] != 1:
        raise WorkbenchError("family: python-control's root locus needs a single-input family")
    dt = family.Ts if family.Ts else True
    sys = control.ss(family.B0, family.U1, -family.V1, np.zeros((1, 1)), dt)
    return np.asarray(control.root_locus_map(sys, gains=g).loci, dtype=complex)


# ------------------------------------------------------------------------------ delay


def _model_is_exact(model, plant, Ts) -> bool:
    """Whether the (d = 0, SISO) model's step response equals the plant's (relative 1e-9)."""
    if model.ny != 1 or model.nu != 1 or any(model.d):
        return False
    N = model.nx + 100
    S_m = model.step(N)[:, 0, 0]
    S_p = np.asarray(plant.step(N, Ts), dtype=float).ravel()
    return bool(np.max(np.abs(S_m - S_p)) <= 1e-9 * max(1.0, float(np.max(np.abs(S_p)))))


def delay_margin(
    ctrl: UnconstrainedMPC,
    L="dmc",
    *,
    gain: float = 0.0,
    plant=None,
    max_delay: int | None = None,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
) -> DelayMargin:
    """Exact integer time-delay margin ``Delta d`` (samples) of the mismatch loop.

    Parameters
    ----------
    ctrl : UnconstrainedMPC
    L : "dmc", "deadbeat", None or array_like
        Observer gain.
    gain : float
        Gain error held during the search.
    plant : Plant, optional
        True plant.  Without it the true plant is the model (eq. 6.1, delays up
        to :func:`~workbench.analysis.loops.max_delay`).  With it, eq. 6.1 is
        used when the model reproduces the plant's step response exactly and the
        delay is representable, else :func:`~workbench.analysis.loops.observer_loop`.
    max_delay : int, optional
        Largest delay checked (default: the eq. 6.1 limit without a plant, 4 (n + 1)
        with one).
    tol, marginal_tol : float

    Returns
    -------
    DelayMargin
    """
    if not isinstance(ctrl, UnconstrainedMPC):
        raise WorkbenchError(f"ctrl: expected an UnconstrainedMPC, got {type(ctrl).__name__}")
    gain = loops._check_gain_error(gain)
    model = ctrl.model
    limit = loops.max_delay(model)
    exact = True
    if plant is not None:
        plant = as_plant(plant)
        Ts = plant._resolve_Ts(model.Ts)
        exact = _model_is_exact(model, plant, Ts)
    if max_delay is None:
        max_delay = limit if plant is None else max(limit, 4 * model.nx)
    elif isinstance(max_delay, bool) or not isinstance(max_delay, (int, np.integer)) \
            or max_delay < 0:
        raise WorkbenchError(f"max_delay: expected a whole number of samples >= 0, got "
                             f"{max_delay!r}")
    if plant is None and max_delay > limit:
        raise WorkbenchError(
            f"max_delay: the order-n model represents at most {limit} samples of extra delay "
            "in eq. 6.1; pass plant= to check larger delays on the plant loop"
        )
    nominal = loops._nominal(ctrl, L, tol) if exact else None
    rhos, routes, bounds = [], [], []
    strict = marginal = None
    strict_done = False
    for d in range(int(max_delay) + 1):
        if exact and d <= limit:
            parts = loops._eq61_parts(ctrl, L, d, None, None, tol, nominal)
            fam = loops._family(parts["A_nom"], parts["exact"], parts["U0"], parts["V0"],
                                parts["U1"], parts["V1"], tol, marginal_tol, "eq6.1", model.Ts)
            rho = fam.spectral_radius(gain)
            routes.append("eq6.1")
            bounds.append(0.0)
        else:
            lp = observer_loop(ctrl, plant, L, gain=gain, delay=d, tol=tol,
                               marginal_tol=marginal_tol)
            rho = lp.spectral_radius
            routes.append("plant")
            bounds.append(lp.error_bound)
        rhos.append(rho)
        v = verdict(rho, marginal_tol)
        if not strict_done and v == "stable":
            strict = d
        else:
            strict_done = True
        if v == "unstable":
            break
        marginal = d
    checked = len(rhos) - 1
    lower = verdict(rhos[-1], marginal_tol) != "unstable"
    return DelayMargin(strict=strict, marginal=marginal, rho=tuple(float(r) for r in rhos),
                       routes=tuple(routes), checked=checked, lower_bound=lower, gain=gain,
                       marginal_tol=marginal_tol, error_bounds=tuple(bounds))


# ------------------------------------------------------------------------------ review


def robustness_report(
    ctrl: UnconstrainedMPC,
    plant,
    observer="dmc",
    *,
    max_delay: int | None = None,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
    verify_tol: float = VERIFY_TOL,
) -> dict:
    """Exact gain and delay margins of a design on its plant, for ``workbench review``.

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        SISO design.
    plant : Plant or python-control system
        The true plant at nominal conditions.
    observer : "dmc", "deadbeat", None or array_like
        Observer gain of the loop.
    max_delay : int, optional
        Largest extra delay checked (default 4 (n + 1)).
    tol, marginal_tol, verify_tol : float
        Krylov tolerance, marginal band, QEP acceptance band.

    Returns
    -------
    dict
        ``route`` (``"eq6.1"`` when the model reproduces the plant exactly, else
        ``"plant"``), ``nominal`` (``spectral_radius``, ``verdict``),
        ``gain_margin_up`` / ``gain_margin_down`` (strict rule, relative ``Delta k``;
        ``inf`` when unbounded), their ``_marginal`` variants, ``crossings``
        (``gain``, ``pole``), ``delay_margin`` (strict rule, samples; ``None`` if
        the nominal loop is unstable) and ``delay_margin_marginal``,
        ``delay_margin_is_lower_bound``, ``delay_checked``, ``delay_rho``,
        ``method`` (text per quantity) and ``tolerances``.
    """
    if not isinstance(ctrl, UnconstrainedMPC):
        raise WorkbenchError(f"ctrl: expected an UnconstrainedMPC, got {type(ctrl).__name__}")
    model = ctrl.model
    if model.ny != 1 or model.nu != 1:
        raise WorkbenchError("ctrl: the robustness report is SISO (got a MIMO design)")
    plant = as_plant(plant)
    Ts = plant._resolve_Ts(model.Ts)
    exact = _model_is_exact(model, plant, Ts)
    if exact:
        fam = gain_family(ctrl, observer, tol=tol, marginal_tol=marginal_tol)
    else:
        fam = plant_gain_family(ctrl, plant, observer, Ts, tol=tol, marginal_tol=marginal_tol)
    gm = gain_margins(fam, marginal_tol=marginal_tol, verify_tol=verify_tol)
    dm = delay_margin(ctrl, observer, plant=plant, max_delay=max_delay, tol=tol,
                      marginal_tol=marginal_tol)
    route = "eq6.1" if exact else "plant"
    return {
        "route": route,
        "observer": observer if isinstance(observer, str) or observer is None
        else np.asarray(observer, dtype=float).ravel().tolist(),
        "nominal": {"spectral_radius": gm.nominal_radius,
                    "verdict": verdict(gm.nominal_radius, marginal_tol)},
        "gain_margin_up": gm.gain_margin_up,
        "gain_margin_down": gm.gain_margin_down,
        "gain_margin_up_marginal": gm.gain_margin_up_marginal,
        "gain_margin_down_marginal": gm.gain_margin_down_marginal,
        "crossings": [{"gain": c.gain, "pole": c.pole} for c in gm.crossings],
        "delay_margin": dm.strict,
        "delay_margin_marginal": dm.marginal,
        "delay_margin_is_lower_bound": dm.lower_bound,
        "delay_checked": dm.checked,
        "delay_rho": list(dm.rho),
        "method": {
            "loop": ("eq. 6.1 augmented loop [X; X - X_hat], true plant = model with mismatch"
                     if exact else "true plant (minimal ZOH) + observer + MPC, plant mismatch"),
            "poles": ("Kalman split: structural fixed poles + eig of the minimal moving part"
                      if exact else "Kalman split of the moving part; fixed poles from eigvals"),
            "gain_margin": f"{gm.method}: Stein (Kronecker) quadratic eigenvalue problem on the "
                           "moving part, verified and Newton-polished crossings",
            "delay_margin": "exact spectral radius per integer delay, "
                            + ", ".join(sorted(set(dm.routes))) + " loop",
            "rule": "strict: |z| < 1 - marginal_tol; marginal: |z| <= 1 + marginal_tol",
        },
        "tolerances": {"krylov_tol": tol, "marginal_tol": marginal_tol,
                       "verify_tol": verify_tol, "co_dim": gm.co_dim},
    }
