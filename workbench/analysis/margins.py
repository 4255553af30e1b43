"""Exact gain and time-delay margins of the mismatch loop (thesis sec. 6.4, root loci).

Sec. 6.4 finds "the Delta k or Delta d that moves the eigenvalues of the system
to the unit circle" by stepping the mismatch until the loop goes unstable.  Here
the gain margin is computed exactly and the stepping is kept as a cross-check.

Gain margins
------------
The eq. 6.1 loop is affine in the gain error, ``A(Delta k) = A0 + Delta k A1``
(eq. 6.5; :func:`workbench.analysis.loops.gain_family`), and its poles are
``fixed`` and ``eig(B0 + Delta k B1)``, with ``fixed`` exact and independent of
``Delta k`` and ``B(Delta k) = B0 + Delta k B1`` the small, minimal
(controllable and observable) part of the loop seen from the gain error, of
dimension ``m = co_dim`` (:class:`~workbench.base.affine.AffineLoop`).  The
crossing gains -- the real ``Delta k`` at which ``B`` has an eigenvalue on
``|z| = 1`` -- come from one eigenproblem, by the rank of ``B1``:

* ``"rank1-pencil"`` (``B1 = u v^T``: a single-input loop, every SISO design
  and every :func:`~workbench.analysis.loops.plant_gain_family`).  With
  ``G(z) = v^T (zI - B0)^-1 u``, ``det(zI - B(g)) = a(z) - g b(z)`` with
  ``a(z) = det(zI - B0)`` and ``b = a G`` (so ``z`` not a pole of ``B0`` is an
  eigenvalue of ``B(g)`` iff ``1 = g G(z)``).  For ``|z| = 1`` and real ``g``,
  ``conj(z) = 1/z`` and ``B`` is real, so ``a(z) = g b(z)`` and
  ``a(1/z) = g b(1/z)``: every crossing is a zero of
  ``z^m (a(z) b(1/z) - b(z) a(1/z))`` -- of ``G(z) - G(1/z)`` --, which are the
  finite eigenvalues of the ``(2 m + 1)``-dimensional pencil

      M(z) = [[zI - B0, 0, -u], [0, I - z B0, -z u], [v^T, -v^T, 0]],

  ``det M(z) = det(zI - B0) det(I - z B0) (G(z) - G(1/z))`` (no minimality needed).
  It is solved by the QZ algorithm (LAPACK ``dggev``; ``u``, ``v`` balanced to
  equal norms); eigenvalues with ``|beta| <= 1e-14 |alpha|`` are infinite and
  dropped; zeros with ``| |z| - 1 | <= 1e-4`` are kept (``z = +-1`` are always
  zeros, and a pole that touches the circle is a double zero that rounding may
  split off it by ~``sqrt(eps)``), projected onto the circle, and give the
  candidate ``g = Re(1 / G(z))`` (``g = 0`` if ``z`` is a pole of ``B0``).  Cost
  ``O(m^3)``.  ``B1`` is taken as rank one with the family's factors ``U1 V1``
  when they reproduce ``B1`` to ``1e-12`` (Frobenius, relative), else with its
  leading singular pair when ``sigma_2 <= 1e-12 sigma_1``.
* ``"stein-qep"`` (any rank).  A real matrix ``B`` has an eigenvalue on the unit
  circle exactly when two of its eigenvalues (possibly the same one) multiply
  to 1 -- ``z`` and ``conj(z) = 1/z`` --, i.e. when the Stein operator
  ``B (x) B - I`` is singular (``(x)`` the Kronecker product).  So the crossing
  gains are among the real eigenvalues ``Delta k`` of the quadratic eigenvalue
  problem

      [(B0 (x) B0 - I) + Delta k (B0 (x) B1 + B1 (x) B0) + Delta k^2 (B1 (x) B1)] v = 0,

  solved with a companion linearisation (dimension ``2 m^2``) and QZ
  (``scipy.linalg.eig`` of a pencil; the infinite eigenvalues that the low rank
  of ``B1`` produces are dropped; "real" means ``|Im| <= 1e-6 (1 + |Re|)``).
  Cost ``O(m^6)`` (measured: 0.3 s at ``m = 18``, 42 s at ``m = 34``), which
  is why rank one goes through the pencil above.

Both are singular (``alpha``, ``beta`` both below ``1e-12`` times the pencil's
1-norm) when a pole runs along the circle for a range of gains; then the
crossings are located by :func:`gain_margin_bisect` (method ``"scan+bisection"``,
first strict and first marginal failure on each side).  Every candidate is
*verified*: ``B`` must have an eigenvalue within ``verify_tol`` of the unit
circle there (pairs like ``z = 2, 1/2`` also solve the QEP and are rejected);
candidates closer than ``1e-10`` relative are one; the survivors are polished by
Newton's method on ``|z(Delta k)|^2 = 1``, ``z`` from an eigensolve of
``B(Delta k)`` at every iterate (first-order eigenvalue derivative
``y^H B1 x / y^H x`` with eigenvectors from LAPACK ``dgeev``, or, for rank one,
``-G(z) / (g G'(z))`` from one LU of ``zI - B0``; see :func:`_polish` for the
stopping rules).  ``B1`` is the compression of the exact derivative ``dA/dDelta k`` of
the symbolic loop (:mod:`workbench.loop.symbolic`); the same derivative gives the
first-order sensitivity ``d lambda / d Delta k`` of each crossing pole
(:attr:`Crossing.slope`) and of the critical poles of the nominal loop
(:attr:`GainMargins.dominant_slopes`, :func:`critical_sensitivities`).  Between
consecutive crossings the spectral radius stays on one side of 1, so the stability of
each interval is decided by the exact spectral radius at its midpoint.  Then, with the
thesis's definition "the largest value for which every smaller value keeps the loop
stable":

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
``benchmarks/bench_margins.py`` times the two.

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

Fixed modes on the circle, dead time
------------------------------------
A fixed pole on ``|z| = 1`` (:data:`CIRCLE_TOL`; semisimple by :data:`JORDAN_TOL`) is
the same for every ``Delta k``; the margins are those of the rest of the loop and
:attr:`GainMargins.excluded` / :attr:`DelayMargin.excluded` name it (:func:`circle_modes`;
a defective cluster is unstable and is not excluded).  A design on a model with a
dead-time shift ``d > 0`` (eq. 2.15) is analysed as the same loop on ``d`` more shift
states (:func:`workbench.design.mpc.undelayed_design`): nothing in the
eigenvalue method needs ``d = 0``.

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
from functools import cached_property

import numpy as np
import scipy.linalg
import scipy.linalg.lapack

from workbench.analysis import loops
from workbench.analysis.loops import gain_family, observer_loop, plant_gain_family
from workbench.base import affine
from workbench.base.affine import AffineLoop
from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import PRIVATE
from workbench.base.spectra import (
    CIRCLE_CLUSTER_RTOL,
    DEFAULT_TOL,
    JORDAN_RTOL,
    MARGINAL_TOL,
    classify,
    verdict,
)
from workbench.base.tol import EPS, SAME_GAIN_RTOL
from workbench.design.mpc import UnconstrainedMPC, undelayed_design
from workbench.loop.symbolic import pole_sensitivity
from workbench.model.plants import as_plant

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
    "CIRCLE_TOL",
    "JORDAN_TOL",
    "circle_modes",
    "radius_apart",
]

VERIFY_TOL = 1e-7
"""A candidate gain is a crossing when an eigenvalue lies within this of ``|z| = 1``."""

CIRCLE_TOL = 1e-6
"""A *fixed* pole (one no gain error moves) with ``| |z| - 1 | <= CIRCLE_TOL`` is on the circle.

Relative to the circle's radius 1.  Such a pole -- the integrator at ``z = 1`` of an
integrating plant's DMC observer, say -- is the same for every ``Delta k`` (and every
extra delay that leaves it fixed), so it cannot end a margin: the margins are computed on
the rest of the loop and the excluded pole is named (issue 12 item 1).  The band is wider
than the rounding of poles found by root finding (``np.roots`` of a repeated root:
``~sqrt(eps) = 1.5e-8``) and far narrower than any genuinely stable or unstable fixed pole
a design produces; exact structural poles (``z = 1`` exactly) are inside it either way."""

JORDAN_TOL = JORDAN_RTOL
"""Relative rank tolerance of the defectiveness test of an excluded pole cluster: the one
test of the package, :func:`workbench.base.spectra.classify` (``JORDAN_RTOL``).

A cluster of poles on the circle at ``z0`` is *semisimple* -- marginal, excluded -- when
its Jordan blocks all have size 1 (``nullity(A0 - z0 I)`` equals the algebraic
multiplicity), else *defective* (the loop is unstable, nothing is excluded)."""

_METHOD_TEXT = {
    "rank1-pencil": "zeros of G(z) - G(1/z) on |z| = 1 from a (2 co_dim + 1) pencil of the "
                    "moving part (rank-one gain direction)",
    "stein-qep": "Stein (Kronecker) quadratic eigenvalue problem on the moving part",
    "scan+bisection": "singular pencil: grid scan and bisection of the exact spectral radius",
}
_DGEEV = scipy.linalg.lapack.dgeev
_DGGEV = scipy.linalg.lapack.dggev
_ZGETRF = scipy.linalg.lapack.zgetrf
_ZGETRS = scipy.linalg.lapack.zgetrs
_IMAG_TOL = 1e-6  # relative imaginary part allowed in a "real" QEP eigenvalue (verified after)
_CIRCLE_TOL = 1e-4  # | |z| - 1 | of a zero of G(z) - G(1/z) kept as a candidate (verified after)
_FACTOR_TOL = 1e-12  # relative size of what a rank-one factorisation of B1 may leave out
_SINGULAR_TOL = 1e-12  # alpha, beta both below this times the pencil norm: a singular pencil
_INF_TOL = 1e-14  # |beta| <= this times |alpha|: an infinite eigenvalue
_CRITICAL_RTOL = 1e-9
"""Poles within this relative distance of the largest moving modulus are the critical ones
whose sensitivity :func:`critical_sensitivities` reports (a conjugate pair, a tie)."""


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
    slope : complex
        ``d pole / d Delta k`` there: ``w^H A1 v / w^H v`` with ``A1`` the exact derivative
        of the symbolic loop (:meth:`workbench.loop.symbolic.LoopModel.derivative`, in the
        family's moving part ``B1 = T^T A1 T``); NaN for a pole that is not simple.
        Computed on first access (one eigensolve; most callers never read it).
    """

    gain: float
    pole: complex
    residual: float
    _family: AffineLoop | None = field(default=None, repr=False, compare=False,
                                       metadata=PRIVATE)

    @cached_property
    def slope(self) -> complex:
        if self._family is None:
            return complex(math.nan, math.nan)
        return _slope_at(self._family, self.gain, self.pole)

    @property
    def modulus_slope(self) -> float:
        """``d|pole|/d Delta k`` (positive: the pole leaves the disc as ``Delta k`` grows)."""
        return float(np.real(np.conj(self.pole) * self.slope) / abs(self.pole))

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
        Dimension of the moving part the crossing eigenproblem was built on.
    method : str
        ``"rank1-pencil"``, ``"stein-qep"`` or ``"scan+bisection"`` (singular pencil
        fallback); module docstring.
    route : str
        ``"eq6.1"`` or ``"plant"`` (see :class:`~workbench.base.affine.AffineLoop`).
    marginal_tol, verify_tol : float
    excluded : tuple of complex
        Fixed semisimple poles on the unit circle (:data:`CIRCLE_TOL`, :data:`JORDAN_TOL`,
        non-negative imaginary part): the margins are those of the rest of the loop.
    defective : tuple of complex
        Fixed poles on the circle in a Jordan block (not excluded: the loop is unstable).
    rest_radius : float or None
        Spectral radius at ``Delta k = 0`` without the excluded poles.
    circle_tol : float
    dominant_slopes : tuple of (complex, complex)
        The critical poles of the nominal loop -- the moving poles of largest modulus at
        ``Delta k = 0`` (non-negative imaginary part) -- with their first-order
        sensitivity ``d lambda / d Delta k`` (:func:`critical_sensitivities`).  The fixed
        poles do not move (slope 0).  Computed on first access.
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
    excluded: tuple[complex, ...] = ()
    defective: tuple[complex, ...] = ()
    rest_radius: float | None = None
    circle_tol: float = CIRCLE_TOL
    _family: AffineLoop | None = field(default=None, repr=False, compare=False,
                                       metadata=PRIVATE)

    @cached_property
    def dominant_slopes(self) -> tuple[tuple[complex, complex], ...]:
        return () if self._family is None else critical_sensitivities(self._family)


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
    error_bounds : tuple of float
        First-order rounding bound of each radius (0 for exact structural poles).
    excluded : tuple of complex
        Fixed semisimple poles on the unit circle of the nominal loop (:func:`circle_modes`)
        left out of the decision; ``strict`` / ``marginal`` are decided on ``rho_rest``.
    rho_rest : tuple of float
        Spectral radius per delay without the poles in ``excluded`` (what is decided).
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
    excluded: tuple[complex, ...] = ()
    rho_rest: tuple[float, ...] = field(default=())


# ------------------------------------------------------------------------------ circle modes


def circle_modes(family: AffineLoop, circle_tol: float = CIRCLE_TOL,
                 jordan_tol: float = JORDAN_TOL) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split the fixed poles of ``family`` into ``(excluded, defective, rest)``.

    ``excluded``: fixed poles within ``circle_tol`` of ``|z| = 1`` whose cluster is
    semisimple in the whole loop ``A0`` (:func:`~workbench.base.spectra.classify`,
    :data:`JORDAN_TOL`); ``defective``: fixed poles on the circle in a Jordan block (or
    not confirmed as eigenvalues of ``A0``); ``rest``: the other fixed poles.  See
    :data:`CIRCLE_TOL`.
    """
    fixed = np.asarray(family.fixed, dtype=complex)
    on = np.abs(np.abs(fixed) - 1.0) <= circle_tol
    if not np.any(on):
        return np.zeros(0, dtype=complex), np.zeros(0, dtype=complex), fixed
    everything = np.concatenate([fixed, family.moving(0.0)])
    A0 = np.asarray(family.A0)
    if A0.shape != (everything.size, everything.size):
        raise WorkbenchError(f"family: A0 is {A0.shape} but the family has {everything.size} "
                             "poles; the defectiveness of its circle poles cannot be decided")
    st = classify(everything, A0, marginal_tol=circle_tol, jordan_rtol=jordan_tol)
    excluded, defective = [], []
    near = max(circle_tol, CIRCLE_CLUSTER_RTOL)
    for z in fixed[on]:
        cp = min(st.circle, key=lambda c: abs(c.z - z), default=None)
        if cp is None or abs(cp.z - z) > near or cp.defective:
            defective.append(z if cp is None else cp.z)
        else:
            excluded.append(cp.z)
    rest = fixed[~on]
    return (np.asarray(excluded, dtype=complex), np.asarray(defective, dtype=complex), rest)


def upper_half(z) -> tuple[complex, ...]:
    """Poles with non-negative imaginary part, one per conjugate pair, sorted."""
    out = sorted({(round(float(w.real), 12), round(abs(float(w.imag)), 12)) for w in z})
    return tuple(complex(a, b) for a, b in out)


def _rest_radius(family: AffineLoop, g: float, rest: np.ndarray) -> float:
    """Spectral radius at ``g`` over the moving poles and the ``rest`` of the fixed ones."""
    fr = float(np.max(np.abs(rest))) if rest.size else 0.0
    return _radius(family, g, fr)


def delay_margins(rests: list[float], marginal_tol: float) -> tuple[int | None, int | None,
                                                                       bool]:
    """``(strict, marginal, lower_bound)`` of a delay scan from the radii ``rests[d]`` of
    extra delays ``d = 0, 1, ...`` (circle modes left out, :func:`radius_apart`), the scan
    stopped at the first unstable ``d``: ``strict`` is the last ``d`` of the leading run of
    stable loops, ``marginal`` the last ``d`` before the first unstable one, and
    ``lower_bound`` says the scan ended without an unstable loop (the margins are then lower
    bounds)."""
    vs = [verdict(r, marginal_tol) for r in rests]
    strict = marginal = None
    for d, v in enumerate(vs):
        if v != "stable":
            break
        strict = d
    for d, v in enumerate(vs):
        if v == "unstable":
            break
        marginal = d
    return strict, marginal, vs[-1] != "unstable"


def radius_apart(family: AffineLoop, excluded, g: float = 0.0) -> tuple[np.ndarray, float]:
    """Spectral radius at ``g`` leaving out the circle modes ``excluded`` while they stay fixed.

    ``excluded`` (``None``: the circle modes of ``family`` itself, :func:`circle_modes`)
    are the nominal loop's semisimple circle modes; a delay or gain change that keeps
    such a mode fixed leaves it out again, one that moved it puts it among the moving
    poles, where it counts.  Returns ``(excluded, radius)``.
    """
    ex, defective, rest = circle_modes(family)
    if excluded is None:
        excluded = ex
    keep = list(ex)
    for z in excluded:
        k = int(np.argmin(np.abs(np.asarray(keep) - z))) if keep else -1
        if k >= 0 and abs(keep[k] - z) <= CIRCLE_TOL:
            keep.pop(k)
    rest = np.concatenate([rest, np.asarray(keep, dtype=complex), defective])
    return np.asarray(excluded, dtype=complex), _rest_radius(family, g, rest)


# ------------------------------------------------------------------------------ crossings


def _no_shift(ctrl: UnconstrainedMPC, L) -> UnconstrainedMPC:
    """``ctrl`` on states that start at ``Ym(k|k)`` (:func:`~workbench.model.deadtime.
    undelayed_design`); an observer gain matrix must then be sized for those states."""
    if any(ctrl.model.d) and not (isinstance(L, str) or L is None):
        Lm = np.asarray(L, dtype=float)
        if Lm.size != ctrl.model.nx + sum(ctrl.model.d):
            raise WorkbenchError(
                f"L: with the dead-time shift d = {list(ctrl.model.d)} an observer gain acts on "
                f"the {ctrl.model.nx + sum(ctrl.model.d)} states of deadtime.undelayed(model) "
                f"(got {Lm.size} gains)")
    return undelayed_design(ctrl)


def _as_family(target, L, delay, tol, marginal_tol) -> AffineLoop:
    if isinstance(target, AffineLoop):
        return target
    if isinstance(target, UnconstrainedMPC):
        return gain_family(_no_shift(target, L), L, delay=delay, tol=tol,
                           marginal_tol=marginal_tol)
    raise WorkbenchError(
        f"target: expected an AffineLoop or an UnconstrainedMPC, got {type(target).__name__}"
    )


def _closest_to_circle(B: np.ndarray):
    """Eigenvalue of ``B`` nearest ``|z| = 1`` with its left and right eigenvectors.

    LAPACK ``dgeev`` called directly (what :func:`scipy.linalg.eig` calls, without
    its per-call overhead; the same eigenvalues and vectors): ``y^H B = z y^H``, ``B x = z x``.
    """
    if B.dtype != np.float64:
        w, vl, vr = scipy.linalg.eig(B, left=True, right=True)
        i = int(np.argmin(np.abs(np.abs(w) - 1.0)))
        return w[i], vl[:, i], vr[:, i]
    wr, wi, vl, vr, info = _DGEEV(B, compute_vl=1, compute_vr=1)
    if info != 0:
        raise WorkbenchError(f"eigenvalues of the moving part did not converge (dgeev info {info})")
    w = wr + 1j * wi
    i = int(np.argmin(np.abs(np.abs(w) - 1.0)))
    if wi[i] == 0:
        return w[i], vl[:, i].astype(complex), vr[:, i].astype(complex)
    j, sgn = (i, 1.0) if wi[i] > 0 else (i - 1, -1.0)  # packed conjugate pair (j, j + 1)
    return (w[i], vl[:, j] + sgn * 1j * vl[:, j + 1], vr[:, j] + sgn * 1j * vr[:, j + 1])


def _radius(fam: AffineLoop, g: float, fixed_radius: float) -> float:
    """Exact spectral radius at ``g``: ``max(fixed_radius, rho(B0 + g B1))`` (``dgeev``)."""
    if fam.co_dim == 0:
        return fixed_radius
    B = fam.B0 + float(g) * fam.B1
    return max(fixed_radius, float(np.max(np.abs(_eigvals(B)))))


_eigvals = affine.eigvals_real
"""Eigenvalues of a real ``B`` by ``dgeev`` (:func:`workbench.base.affine.eigvals_real`)."""


def _nearest_circle(w: np.ndarray) -> complex:
    return complex(w[int(np.argmin(np.abs(np.abs(w) - 1.0)))])


def _rank_one_slope(B0, u, v, g: float, z: complex) -> complex | None:
    """``dz/dg`` of the eigenvalue ``z`` of ``B0 + g u v^T`` from ``1 = g G(z)``.

    ``dz/dg = -G / (g G')`` with ``G = v^T R^-1 u``, ``G' = -v^T R^-2 u``,
    ``R = zI - B0`` (one LU, LAPACK ``zgetrf`` / ``zgetrs``); None when it does
    not apply (``g = 0``, ``z`` a pole of ``B0``, a non-finite value).
    """
    if g == 0.0:
        return None
    R = z * np.eye(B0.shape[0]) - B0
    lu, piv, info = _ZGETRF(R)
    if info != 0:
        return None
    x, _ = _ZGETRS(lu, piv, u.astype(complex))
    y, _ = _ZGETRS(lu, piv, v.astype(complex), trans=1)  # R^T y = v
    G, dG = complex(v @ x), -complex(y @ x)
    if dG == 0 or not (np.isfinite(G) and np.isfinite(dG)):
        return None
    dz = -G / (g * dG)
    return dz if np.isfinite(dz) else None


def _polish(fam: AffineLoop, g: float, iters: int = 8, start=None,
            factors=None) -> tuple[float, complex, float]:
    """Newton on ``|z(g)|^2 - 1 = 0`` for the eigenvalue ``z`` of ``B(g)`` nearest the circle.

    ``z`` is recomputed by an eigensolve of ``B(g)`` at every iterate; its derivative
    is ``y^H B1 x / y^H x`` (left / right eigenvectors, LAPACK ``dgeev``; ``B1 = T^T A1 T``
    with ``A1 = U1 V1`` the exact derivative ``dA/dDelta k`` read off the gain channel of
    the symbolic loop, :meth:`workbench.loop.symbolic.LoopModel.factors` -- no secant or
    finite difference), or, with
    ``factors = (u, v)`` (``B1 = u v^T``), :func:`_rank_one_slope` (eigenvalues only,
    which is cheaper; the eigenvector formula where that does not apply).  At most
    ``iters`` steps; stops when ``| |z| - 1 | < 1e-15``, when a step no longer lowers
    that residual (the rounding floor of the eigenvalue), when the step is below
    ``2 eps (1 + |g|)``, or when it exceeds ``1e-3 (1 + |g|)`` (not in the basin).
    The iterate of smallest residual is returned.  ``start`` is what the
    verification computed at ``g``: ``z`` with ``factors``, else ``(z, y, x)``.
    """
    best = None
    for _ in range(iters + 1):
        B = fam.B0 + g * fam.B1
        y = x = None
        if start is not None:
            z, start = start, None
            if factors is None:
                z, y, x = z
        elif factors is not None:
            z = _nearest_circle(_eigvals(B))
        else:
            z, y, x = _closest_to_circle(B)
        res = abs(abs(z) - 1.0)
        if best is None or res < best[2]:
            best = (g, z, res)
        else:
            break  # no progress: the residual is at its rounding floor
        if res < 1e-15:
            break
        dz = None if factors is None else _rank_one_slope(fam.B0, *factors, g, z)
        if dz is None:
            if y is None:
                z, y, x = _closest_to_circle(B)
            den = np.vdot(y, x)
            if den == 0:
                break
            dz = np.vdot(y, fam.B1 @ x) / den
        slope = 2.0 * float(np.real(np.conj(z) * dz))
        if slope == 0 or not np.isfinite(slope):
            break
        step = (abs(z) ** 2 - 1.0) / slope
        if not np.isfinite(step) or abs(step) > 1e-3 * (1.0 + abs(g)) \
                or abs(step) <= 2.0 * EPS * (1.0 + abs(g)):
            break
        g = g - step
    g, z, res = best
    return float(g), complex(z.real, abs(z.imag)), float(res)


def _slope_at(family: AffineLoop, g: float, z: complex) -> complex:
    """``d lambda / d Delta k`` of the moving pole of ``B(g)`` nearest ``z`` (upper half)."""
    sens = pole_sensitivity(family.B0 + g * family.B1, family.B1, "dk")
    i = int(np.argmin(np.abs(sens.poles - z)))
    p, s = sens.poles[i], sens.slopes[i]
    return complex(s) if p.imag >= 0 else complex(np.conj(s))


def critical_sensitivities(family: AffineLoop, g: float = 0.0,
                           rtol: float = _CRITICAL_RTOL) -> tuple[tuple[complex, complex], ...]:
    """The moving poles of largest modulus at ``Delta k = g`` with ``d lambda / d Delta k``.

    First-order eigenvalue sensitivity ``w^H B1 v / w^H v`` (left / right eigenvectors of
    ``B(g) = B0 + g B1``, :func:`workbench.loop.symbolic.pole_sensitivity`): the moving
    part has the loop's moving poles and ``B1 = T^T A1 T`` is the compression of the exact
    derivative ``A1 = dA/dDelta k`` of the symbolic loop.  Poles within ``rtol`` (relative)
    of the largest modulus, non-negative imaginary part; NaN slope for a pole that is not
    simple.  Empty when nothing moves.
    """
    if family.co_dim == 0 or not np.any(family.B1):
        return ()
    sens = pole_sensitivity(family.B0 + float(g) * family.B1, family.B1, "dk")
    r = np.abs(sens.poles)
    top = (r >= r.max() * (1.0 - rtol)) & (sens.poles.imag >= 0)
    return tuple((complex(p), complex(s)) for p, s in zip(sens.poles[top], sens.slopes[top],
                                                          strict=True))


def _rank_one(family: AffineLoop):
    """``(u, v)`` with ``B1 = u v^T`` when ``B1`` has rank one, else None.

    The family's own factors are used when ``U1`` has one column and
    ``||U1 V1 - B1||_F <= _FACTOR_TOL ||B1||_F``; otherwise the leading singular
    pair, when the second singular value is at most ``_FACTOR_TOL`` times the first.
    """
    B1 = family.B1
    nb = float(np.linalg.norm(B1))
    U1, V1 = np.asarray(family.U1, dtype=float), np.asarray(family.V1, dtype=float)
    if U1.ndim == 2 and V1.ndim == 2 and U1.shape == (B1.shape[0], 1) \
            and V1.shape == (1, B1.shape[0]) \
            and float(np.linalg.norm(U1 @ V1 - B1)) <= _FACTOR_TOL * nb:
        return U1[:, 0], V1[0]
    W, s, Vt = np.linalg.svd(B1)
    if s.size > 1 and s[1] > _FACTOR_TOL * s[0]:
        return None
    return W[:, 0] * s[0], Vt[0]


def _pencil_gains(B: np.ndarray, u: np.ndarray, v: np.ndarray):
    """Candidate crossing gains of ``B + g u v^T`` from the zeros of ``G(z) - G(1/z)``.

    ``G(z) = v^T (zI - B)^-1 u``; the pencil and the tolerances are those of the
    module docstring.  Returns ``(gains, singular)``.
    """
    m = B.shape[0]
    s = math.sqrt(float(np.linalg.norm(v)) / float(np.linalg.norm(u)))
    u, v = u * s, v / s  # balanced: G is unchanged
    N = 2 * m + 1
    M0, M1 = np.zeros((N, N)), np.zeros((N, N))
    idx = np.arange(m)
    M0[:m, :m] = -B
    M0[m + idx, m + idx] = 1.0
    M0[:m, -1] = -u
    M0[-1, :m] = v
    M0[-1, m:2 * m] = -v
    M1[idx, idx] = -1.0  # -M1 of the module docstring: M0 w = z (-M1) w
    M1[m:2 * m, m:2 * m] = B
    M1[m:2 * m, -1] = u
    ar, ai, beta, _, _, _, info = _DGGEV(M0, M1, compute_vl=0, compute_vr=0)
    if info != 0:
        raise WorkbenchError(f"the crossing pencil did not converge (dggev info {info})")
    alpha = ar + 1j * ai
    scale = max(np.linalg.norm(M0, 1), np.linalg.norm(M1, 1))
    if np.any((np.abs(alpha) < _SINGULAR_TOL * scale) & (np.abs(beta) < _SINGULAR_TOL * scale)):
        return np.zeros(0), True
    finite = np.abs(beta) > _INF_TOL * np.maximum(np.abs(alpha), 1e-300)
    z = alpha[finite] / beta[finite]
    z = z[np.isfinite(z) & (np.abs(np.abs(z) - 1.0) <= _CIRCLE_TOL)]
    if z.size == 0:
        return np.zeros(0), False
    zh = (z.real + 1j * np.abs(z.imag)) / np.abs(z)  # on the circle, upper half-plane
    R = zh[:, None, None] * np.eye(m) - B  # (k, m, m)
    rhs = np.broadcast_to(u.astype(complex), (zh.size, m))[..., None]
    try:
        G = (np.linalg.solve(R, rhs)[..., 0] @ v).astype(complex)
    except np.linalg.LinAlgError:  # a pole of B exactly on the circle: one at a time
        G = np.empty(zh.size, dtype=complex)
        for i, Ri in enumerate(R):
            try:
                G[i] = v @ np.linalg.solve(Ri, u)
            except np.linalg.LinAlgError:
                G[i] = np.inf  # 1 / G = 0: the nominal loop has that pole
    with np.errstate(divide="ignore", invalid="ignore"):
        g = (1.0 / G).real
    return g[np.isfinite(g)], False


def _stein_gains(B0: np.ndarray, B1: np.ndarray):
    """Real eigenvalues of the Stein QEP (module docstring).  Returns ``(gains, singular)``."""
    m = B0.shape[0]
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
    if np.any((np.abs(alpha) < _SINGULAR_TOL * scale) & (np.abs(beta) < _SINGULAR_TOL * scale)):
        return np.zeros(0), True
    finite = np.abs(beta) > _INF_TOL * np.maximum(np.abs(alpha), 1e-300)
    cand = alpha[finite] / beta[finite]
    cand = cand[np.isfinite(cand)]
    cand = cand[np.abs(cand.imag) <= _IMAG_TOL * (1.0 + np.abs(cand.real))].real
    return cand, False


def unit_circle_crossings(
    family: AffineLoop, *, verify_tol: float = VERIFY_TOL, gain_max: float = 1e8
) -> tuple[tuple[Crossing, ...], str]:
    """All real ``Delta k`` where a moving pole of ``family`` is on ``|z| = 1``.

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
        Crossings by increasing gain; ``method`` is ``"rank1-pencil"`` (``B1`` of
        rank one), ``"stein-qep"`` (any rank), or ``"scan+bisection"`` when the
        pencil is singular (then the crossings are located by
        :func:`gain_margin_bisect`-style scans in both directions).  See the
        module docstring.
    """
    if not isinstance(family, AffineLoop):
        raise WorkbenchError(f"family: expected an AffineLoop, got {type(family).__name__}")
    if not (verify_tol > 0):
        raise WorkbenchError(f"verify_tol: expected a positive tolerance, got {verify_tol!r}")
    m = family.co_dim
    if m == 0 or not np.any(family.B1):
        return (), "stein-qep"
    B0, B1 = family.B0, family.B1
    factors = _rank_one(family)
    if factors is not None:
        cand, singular = _pencil_gains(B0, *factors)
        method = "rank1-pencil"
    else:
        cand, singular = _stein_gains(B0, B1)
        method = "stein-qep"
    if singular:
        return _scan_crossings(family, verify_tol), "scan+bisection"
    return _crossings_from(family, cand[np.abs(cand) <= gain_max], verify_tol, factors), method


def _crossings_from(family: AffineLoop, cand, verify_tol: float,
                    factors=None) -> tuple[Crossing, ...]:
    """Verify candidate gains (an eigenvalue of ``B(g)`` within ``verify_tol`` of the
    circle), polish the survivors (:func:`_polish`) and drop duplicates, by gain."""
    B0, B1 = family.B0, family.B1
    found: list[Crossing] = []
    prev = None
    for g in np.sort(np.asarray(cand, dtype=float)):
        if prev is not None and abs(g - prev) <= SAME_GAIN_RTOL * (1.0 + abs(g)):
            continue  # a conjugate pair, or the same crossing twice
        prev = g
        if factors is not None:
            z = start = _nearest_circle(_eigvals(B0 + g * B1))
        else:
            start = _closest_to_circle(B0 + g * B1)
            z = start[0]
        if abs(abs(z) - 1.0) > verify_tol * (1.0 + abs(z)):
            continue
        gp, zp, res = _polish(family, float(g), start=start, factors=factors)
        if any(abs(gp - c.gain) <= 1e-9 * (1.0 + abs(gp)) for c in found):
            continue
        found.append(Crossing(gain=gp, pole=zp, residual=res, _family=family))
    found.sort(key=lambda c: c.gain)
    return tuple(found)


def _scan_crossings(family: AffineLoop, verify_tol: float) -> tuple[Crossing, ...]:
    """Singular pencil: the first strict and marginal failure on each side, by bisection."""
    out: list[Crossing] = []
    for sign in (1.0, -1.0):
        for rule in ("strict", "marginal"):
            g = gain_margin_bisect(family, sign, rule=rule)
            if math.isfinite(g) and g != 0.0 \
                    and not any(abs(g - c.gain) <= 1e-9 * (1.0 + abs(g)) for c in out):
                z, _, _ = _closest_to_circle(family.B0 + g * family.B1)
                out.append(Crossing(gain=g, pole=complex(z.real, abs(z.imag)),
                                    residual=abs(abs(z) - 1.0)))
    return tuple(sorted(out, key=lambda c: c.gain))


def _side_margin(family: AffineLoop, points: list[float], sign: float, tol: float,
                 rho0: float, fr: float | None = None):
    """Strict and marginal margin on one side from the crossing gains (module docstring).

    ``fr``: the fixed radius the intervals are judged with (default all fixed poles;
    :func:`gain_margins` passes the radius without the excluded circle poles)."""
    fr = family.fixed_radius() if fr is None else fr
    dist = sorted({abs(p) for p in points if sign * p > 0})
    if rho0 < 1.0 - tol:
        strict = sign * dist[0] if dist else sign * math.inf
    else:
        strict = 0.0
    if rho0 > 1.0 + tol:
        return strict, 0.0
    prev = 0.0
    for p in dist:
        if _radius(family, sign * 0.5 * (prev + p), fr) > 1.0 + tol:
            return strict, sign * prev if prev else 0.0
        prev = p
    if _radius(family, sign * (prev + max(1.0, prev)), fr) > 1.0 + tol:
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
        Acceptance band ``| |z| - 1 |`` of a candidate crossing before polishing.

    Returns
    -------
    GainMargins

    Examples
    --------
    >>> import workbench as wb
    >>> plant = wb.tf([1.0], [5.0, 1.0])
    >>> ctrl = wb.unconstrained(wb.DualModel.exact(plant, 6, Ts=1.0), 6, 1, 0.1)
    >>> gm = wb.gain_margins(ctrl)
    >>> round(gm.gain_margin_up, 6), round(gm.gain_margin_down, 6), gm.method
    (5.666138, -1.0, 'rank1-pencil')
    >>> c = gm.crossings[-1]   # the pole leaves the disc at z = -1 as Delta k grows
    >>> round(c.pole.real, 9), c.modulus_slope > 0
    (-1.0, True)
    """
    if not (marginal_tol >= 0):
        raise WorkbenchError(f"marginal_tol: expected a tolerance >= 0, got {marginal_tol!r}")
    fam = _as_family(target, L, delay, tol, marginal_tol)
    crossings, method = unit_circle_crossings(fam, verify_tol=verify_tol)
    gains = [c.gain for c in crossings]
    # a crossing within rounding of 0 is the nominal loop on the circle
    gains = [0.0 if abs(g) < 1e-12 else g for g in gains]
    rho0 = fam.spectral_radius(0.0)
    excluded, defective, rest = circle_modes(fam)
    if defective.size:  # a Jordan block on the circle: the loop itself is unstable
        rest = np.concatenate([rest, defective])
    fr = float(np.max(np.abs(rest))) if rest.size else 0.0
    rho_rest = _rest_radius(fam, 0.0, rest)
    up_s, up_m = _side_margin(fam, gains, 1.0, marginal_tol, rho_rest, fr)
    dn_s, dn_m = _side_margin(fam, gains, -1.0, marginal_tol, rho_rest, fr)
    if defective.size:
        up_s = dn_s = up_m = dn_m = 0.0
    return GainMargins(
        gain_margin_up=float(up_s), gain_margin_down=float(dn_s),
        gain_margin_up_marginal=float(up_m), gain_margin_down_marginal=float(dn_m),
        crossings=crossings, nominal_radius=rho0,
        fixed_radius=fam.fixed_radius(), co_dim=fam.co_dim, method=method, route=fam.route,
        marginal_tol=marginal_tol, verify_tol=verify_tol, excluded=upper_half(excluded),
        defective=upper_half(defective), rest_radius=rho_rest,
        _family=fam,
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

    Examples
    --------
    >>> import workbench as wb
    >>> plant = wb.tf([1.0], [5.0, 1.0])
    >>> ctrl = wb.unconstrained(wb.DualModel.exact(plant, 6, Ts=1.0), 6, 1, 0.1)
    >>> from workbench.analysis.loops import gain_family
    >>> locus = wb.root_locus(gain_family(ctrl), [0.0, 5.666137604582502])
    >>> locus.shape, round(float(abs(locus[1, 0])), 6)
    ((2, 2), 1.0)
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
    scale = float(np.max(np.abs(S_p)))          # relative: the plant's gain units drop out
    return bool(np.max(np.abs(S_m - S_p)) <= 1e-9 * (scale if scale > 0 else 1.0))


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

    Examples
    --------
    >>> import workbench as wb
    >>> plant = wb.tf([1.0], [5.0, 1.0])
    >>> ctrl = wb.unconstrained(wb.DualModel.exact(plant, 6, Ts=1.0), 6, 1, 0.1)
    >>> dm = wb.delay_margin(ctrl, "dmc", plant=plant)
    >>> dm.strict, dm.marginal, dm.lower_bound
    (4, 4, False)
    """
    if not isinstance(ctrl, UnconstrainedMPC):
        raise WorkbenchError(f"ctrl: expected an UnconstrainedMPC, got {type(ctrl).__name__}")
    gain = loops.check_gain_error(gain)
    ctrl = _no_shift(ctrl, L)  # a dead-time shift d > 0 as shift states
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
    nominal = loops.nominal_parts(ctrl, L, tol) if exact else None
    rhos, routes, bounds, rests = [], [], [], []
    excluded: np.ndarray | None = None
    for d in range(int(max_delay) + 1):
        if exact and d <= limit:
            parts = loops.eq61_parts(ctrl, L, d, None, None, tol, nominal)
            fam = loops.affine_family(parts["A_nom"], parts["exact"], parts["U0"], parts["V0"],
                                parts["U1"], parts["V1"], tol, marginal_tol, "eq6.1", model.Ts,
                                scale=parts["scale"], A_norm=parts["A_norm"])
            rho = fam.spectral_radius(gain)
            routes.append("eq6.1")
            bounds.append(0.0)
        else:
            lp = observer_loop(ctrl, plant, L, gain=gain, delay=d, tol=tol,
                               marginal_tol=marginal_tol)
            rho = lp.spectral_radius
            routes.append("plant")
            bounds.append(lp.error_bound)
            fam = None
            if excluded is None or excluded.size:
                fam = plant_gain_family(ctrl, plant, L, Ts, delay=d, tol=tol,
                                        marginal_tol=marginal_tol)
        rest_rho = rho
        if fam is not None and (excluded is None or excluded.size):
            excluded, apart = radius_apart(fam, excluded, gain)
            if excluded.size:  # the nominal loop's circle modes (d = 0), while still fixed
                rest_rho = apart
        elif excluded is None:
            excluded = np.zeros(0, dtype=complex)
        rhos.append(rho)
        rests.append(rest_rho)
        if verdict(rest_rho, marginal_tol) == "unstable":
            break
    checked = len(rhos) - 1
    strict, marginal, lower = delay_margins(rests, marginal_tol)
    return DelayMargin(strict=strict, marginal=marginal, rho=tuple(float(r) for r in rhos),
                       routes=tuple(routes), checked=checked, lower_bound=lower, gain=gain,
                       marginal_tol=marginal_tol, error_bounds=tuple(bounds),
                       excluded=upper_half(excluded if excluded is not None else ()),
                       rho_rest=tuple(float(r) for r in rests))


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
        Krylov tolerance, marginal band, acceptance band of a candidate crossing.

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
        ``method`` (text per quantity) and ``tolerances``; ``crossings`` carry the
        first-order ``slope`` ``d pole / d Delta k`` and ``sensitivity`` the critical
        nominal poles with theirs (:attr:`GainMargins.dominant_slopes`).

    Examples
    --------
    >>> import workbench as wb
    >>> plant = wb.tf([1.0], [5.0, 1.0])
    >>> ctrl = wb.unconstrained(wb.DualModel.exact(plant, 6, Ts=1.0), 6, 1, 0.1)
    >>> rep = wb.robustness_report(ctrl, plant)
    >>> rep["route"], round(rep["gain_margin_up"], 6), rep["delay_margin"]
    ('eq6.1', 5.666138, 4)
    >>> d = rep["sensitivity"]["dominant"][0]
    >>> round(d["pole"].real, 6), round(d["slope"].real, 6)
    (0.659082, -0.356049)
    """
    if not isinstance(ctrl, UnconstrainedMPC):
        raise WorkbenchError(f"ctrl: expected an UnconstrainedMPC, got {type(ctrl).__name__}")
    if ctrl.model.ny != 1 or ctrl.model.nu != 1:
        raise WorkbenchError("ctrl: the robustness report is SISO (got a MIMO design; see "
                             "workbench.analysis.mimo_margins)")
    shift = int(ctrl.model.d[0])
    ctrl = _no_shift(ctrl, observer)  # the dead time as shift states (d = 0, same loop)
    model = ctrl.model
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
        "nominal": fam.stability(0.0).to_dict(),
        "gain_margin_up": gm.gain_margin_up,
        "gain_margin_down": gm.gain_margin_down,
        "gain_margin_up_marginal": gm.gain_margin_up_marginal,
        "gain_margin_down_marginal": gm.gain_margin_down_marginal,
        "crossings": [{"gain": c.gain, "pole": c.pole, "slope": c.slope}
                      for c in gm.crossings],
        "sensitivity": {
            "dominant": [{"pole": p, "slope": d,
                          "modulus_slope": float(np.real(np.conj(p) * d) / abs(p))
                          if p != 0 else float("nan")}
                         for p, d in gm.dominant_slopes],
            "method": "first-order d lambda / d Delta k = w^H A1 v / w^H v (simple poles), "
                      "A1 the exact derivative of the symbolic loop (workbench.loop.symbolic)",
        },
        "excluded": list(gm.excluded),
        "defective": list(gm.defective),
        "rest_radius": gm.rest_radius,
        "delay_excluded": list(dm.excluded),
        "delay_rho_rest": list(dm.rho_rest),
        "dead_time_shift": shift,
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
            "gain_margin": f"{gm.method}: {_METHOD_TEXT[gm.method]}, verified and "
                           "Newton-polished crossings",
            "delay_margin": "exact spectral radius per integer delay, "
                            + ", ".join(sorted(set(dm.routes))) + " loop",
            "rule": "strict: |z| < 1 - marginal_tol; marginal: |z| <= 1 + marginal_tol",
            "excluded": "fixed poles within circle_tol of |z| = 1 (semisimple by the rank of "
                        "A0 - z I, jordan_tol) are left out; the margins are those of the "
                        "rest of the loop",
            "dead_time": (f"the d = {shift} shift of eq. 2.15 as {shift} shift states "
                          "(workbench.model.deadtime.undelayed)") if shift else "d = 0",
        },
        "tolerances": {"krylov_tol": tol, "marginal_tol": marginal_tol,
                       "verify_tol": verify_tol, "co_dim": gm.co_dim,
                       "circle_tol": CIRCLE_TOL, "jordan_tol": JORDAN_TOL},
    }
