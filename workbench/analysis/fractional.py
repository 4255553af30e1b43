"""Analyses of the fractional-horizon controller (ch. 8): the exact spectral radius along
alpha, Lemma 8.2's bound, the exact alpha_max and the alpha robust to a gain error.

Moved from :mod:`workbench.design.fractional` (issue 15, step 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np

from workbench.analysis.constrained import serial_map
from workbench.analysis.loops import gain_families
from workbench.analysis.margins import gain_margins, unit_circle_crossings
from workbench.base.checks import real_array, real_number
from workbench.base.errors import WorkbenchError
from workbench.base.spectra import MARGINAL_TOL
from workbench.design.fractional import FractionalMPC

__all__ = [
    "AlphaMax",
    "FormulaBound",
    "RobustAlpha",
    "alpha_max_exact",
    "alpha_max_formula",
    "radius_curve",
    "robust_alpha",
    "spectral_radius",
]


def _check_fr(fr) -> FractionalMPC:
    if not isinstance(fr, FractionalMPC):
        raise WorkbenchError(f"fr: expected a FractionalMPC, got {type(fr).__name__}")
    return fr


# ---------------------------------------------------------------- sec. 8.3.2


def spectral_radius(fr: FractionalMPC, alpha: float) -> float:
    """Exact spectral radius of ``Phi - theta K^alpha`` (:func:`closed_loop_poles`)."""
    fr = _check_fr(fr)
    return fr.poles(alpha).spectral_radius


def radius_curve(fr: FractionalMPC, alphas, *, map: Callable | None = None,  # noqa: A002
                 ) -> np.ndarray:
    """Exact spectral radius for each alpha in ``alphas`` (shape of ``alphas``, raveled).

    The points go through ``map(fn, alphas) -> list`` (default: in this process; e.g.
    ``functools.partial(workbench.app.parallel.map_tasks, executor="process")``); the
    result does not depend on it.
    """
    fr = _check_fr(fr)
    a = real_array(alphas, "alphas", ndim_max=1).ravel()
    return np.array((map or serial_map)(partial(spectral_radius, fr), [float(v) for v in a]))


@dataclass(frozen=True)
class FormulaBound:
    """Lemma 8.2's sufficient bound on alpha (see :func:`alpha_max_formula`).

    Attributes
    ----------
    alpha_max : float or None
        ``(1 - norm0) / norm_dK``; ``None`` when ``norm0 >= 1`` (the formula
        gives nothing), ``inf`` when ``norm_dK = 0``.
    norm0 : float
        ``||Phi - theta K^0||_2`` (``||B0||_2`` for ``basis="moving"``).
    norm_dK : float
        ``||theta (K^1 - K^0)||_2`` (``||B1||_2`` for ``basis="moving"``).
    rho0 : float
        Exact spectral radius at ``alpha = 0``: the loop may be stable although
        ``norm0 >= 1`` (the 2-norm is not the spectral radius).
    applies : bool
        ``norm0 < 1`` (and, for ``basis="moving"``, fixed poles inside the circle).
    basis : str
        ``"full"`` (the thesis's state) or ``"moving"`` (the orthonormal basis of
        the part of the loop that alpha moves; the other poles are fixed and
        exact).
    fixed_radius : float
        Largest modulus of the poles alpha does not move.
    """

    alpha_max: float | None
    norm0: float
    norm_dK: float
    rho0: float
    applies: bool
    basis: str
    fixed_radius: float

    @property
    def note(self) -> str:
        """One line of evidence."""
        if self.applies:
            return (f"||A0||_2 = {self.norm0:.4g} < 1, ||dA||_2 = {self.norm_dK:.4g}: "
                    f"alpha_max >= {self.alpha_max:.4g} ({self.basis} basis)")
        return (f"||A0||_2 = {self.norm0:.4g} >= 1 in the {self.basis} basis: the formula gives "
                f"no bound although the exact spectral radius at alpha = 0 is {self.rho0:.4g}")


def alpha_max_formula(fr: FractionalMPC, basis: str = "full") -> FormulaBound:
    """Lemma 8.2: ``alpha_max = (1 - ||Phi - theta K^0||_2) / ||theta (K^1 - K^0)||_2``.

    A sufficient condition only: the triangle inequality on the 2-norm, which
    bounds the spectral radius from above.  ``basis="moving"`` applies the same
    inequality to the part of the loop that alpha changes
    (:attr:`FractionalMPC.family`, orthonormal ``T``: ``B0 + alpha B1``), which
    is still sufficient when the fixed poles lie inside the circle and is
    usually much less conservative (an extension, not the thesis's formula).
    """
    fr = _check_fr(fr)
    if basis not in ("full", "moving"):
        raise WorkbenchError(f"basis: expected 'full' or 'moving', got {basis!r}")
    fam = fr.family
    rho0 = spectral_radius(fr, 0.0)
    if basis == "full":
        n0 = float(np.linalg.norm(fr.loop_matrix(0.0), 2))
        nd = float(np.linalg.norm(fr.model.theta @ fr.dK, 2))
        ok_fixed = True
    else:
        n0 = float(np.linalg.norm(fam.B0, 2)) if fam.co_dim else 0.0
        nd = float(np.linalg.norm(fam.B1, 2)) if fam.co_dim else 0.0
        ok_fixed = fam.fixed_radius() < 1.0
    applies = bool(n0 < 1.0 and ok_fixed)
    if not applies:
        amax = None
    elif nd == 0.0:
        amax = math.inf
    else:
        amax = (1.0 - n0) / nd
    return FormulaBound(alpha_max=amax, norm0=n0, norm_dK=nd, rho0=rho0, applies=applies,
                        basis=basis, fixed_radius=fam.fixed_radius())


@dataclass(frozen=True)
class AlphaMax:
    """Exact stability limit of the alpha-controller (see :func:`alpha_max_exact`).

    Attributes
    ----------
    alpha_max : float
        Largest alpha in ``[0, upper]`` with the loop strictly stable on
        ``[0, alpha_max)`` (``upper`` when no crossing lies in ``(0, upper]``;
        ``0`` when the ``alpha = 0`` loop is not stable).
    limited_by : str
        ``"crossing"``, ``"range"`` (stable on all of ``[0, upper]``) or
        ``"unstable-at-0"``.
    upper : float
        Upper end of the range searched.
    crossings : tuple of float
        Every real alpha (any sign, ``|alpha| <= 1e8``) with a loop pole on ``|z| = 1``.
    pole : complex or None
        The pole on the circle at ``alpha_max`` (crossing case).
    rho0 : float
        Exact spectral radius at ``alpha = 0``.
    rho_below, rho_above : float or None
        Exact spectral radii (:func:`spectral_radius`) at ``alpha_max -/+ delta``.
    delta : float
    verified : bool
        ``rho_below < 1 < rho_above`` (crossing case), ``rho(upper) < 1`` (range case).
    method : str
        Method of :func:`~workbench.analysis.margins.unit_circle_crossings`.
    """

    alpha_max: float
    limited_by: str
    upper: float
    crossings: tuple[float, ...]
    pole: complex | None
    rho0: float
    rho_below: float | None
    rho_above: float | None
    delta: float
    verified: bool
    method: str


def alpha_max_exact(fr: FractionalMPC, upper: float = 1.0, delta: float = 1e-7) -> AlphaMax:
    """Exact ``alpha_max`` of Lemma 8.2 ("root locus methods", sec. 8.3.2), no grid.

    The loop is the affine family :attr:`FractionalMPC.family`; its unit-circle
    crossings come from an eigenproblem (rank-one pencil or Stein QEP,
    :func:`workbench.analysis.margins.unit_circle_crossings`, polished by
    Newton, each verified to have a pole on the circle).  The first crossing
    in ``(0, upper]`` is ``alpha_max``; exact radii at ``alpha_max -/+ delta`` verify it.

    Parameters
    ----------
    fr : FractionalMPC
    upper : float
        End of the range searched (``1`` for interpolation; larger values
        explore extrapolation, sec. 8.5.2).  ``> 0``.
    delta : float
        Offset of the verification radii, ``> 0``.
    """

    fr = _check_fr(fr)
    upper = real_number(upper, "upper")
    if upper <= 0:
        raise WorkbenchError(f"upper: expected a positive end of the alpha range, got {upper!r}")
    delta = real_number(delta, "delta")
    if delta <= 0:
        raise WorkbenchError(f"delta: expected a positive offset, got {delta!r}")
    fam = fr.family
    crossings, method = unit_circle_crossings(fam)
    cross = tuple(float(c.gain) for c in crossings)
    rho0 = spectral_radius(fr, 0.0)
    if rho0 >= 1.0 - MARGINAL_TOL:
        return AlphaMax(0.0, "unstable-at-0", upper, cross, None, rho0, None, None, delta,
                        True, method)
    inside = [c for c in crossings if 0.0 < c.gain <= upper]
    if not inside:
        rho_u = spectral_radius(fr, upper)
        return AlphaMax(upper, "range", upper, cross, None, rho0, rho_u, None, delta,
                        bool(rho_u < 1.0), method)
    first = min(inside, key=lambda c: c.gain)
    a = float(first.gain)
    below = spectral_radius(fr, a - delta)
    above = spectral_radius(fr, a + delta)
    return AlphaMax(a, "crossing", upper, cross, complex(first.pole), rho0, below, above, delta,
                    bool(below < 1.0 < above), method)


# ---------------------------------------------------------------- sec. 8.3.3


@dataclass(frozen=True)
class RobustAlpha:
    """Robust stability of the alpha-controller under gain mismatch (Lemma 8.3).

    Attributes
    ----------
    alphas : ndarray (na,)
    gains : ndarray (ng,)
        Relative gain errors ``Delta k`` (true gain ``1 + Delta k`` times nominal).
    rho : ndarray (na, ng)
        Exact spectral radius of the eq. 6.1 mismatch loop (observer ``L``).
    gain_margin_up, gain_margin_down : ndarray (na,)
        Exact gain margins (strict rule) of each alpha-controller
        (:func:`workbench.analysis.margins.gain_margins`).
    observer : str
    """

    alphas: np.ndarray
    gains: np.ndarray
    rho: np.ndarray
    gain_margin_up: np.ndarray
    gain_margin_down: np.ndarray
    observer: str

    @property
    def robust(self) -> np.ndarray:
        """``(na,)``: every gain of the grid strictly stable."""
        return np.all(self.rho < 1.0 - MARGINAL_TOL, axis=1)


def robust_alpha(fr: FractionalMPC, gains, alphas=None, L="dmc") -> RobustAlpha:
    """Exact spectral radius of the alpha-controller under relative gain mismatch.

    For each alpha the eq. 6.1 loop of :func:`workbench.analysis.loops.gain_family`
    (true plant ``(1 + Delta k)`` times the model, observer ``L``) is evaluated at
    every ``Delta k`` in ``gains`` with exact poles, and its exact gain margins
    are computed (exact crossings).

    Parameters
    ----------
    fr : FractionalMPC
    gains : array_like
        Relative gain errors ``Delta k`` (``> -1``).
    alphas : array_like, optional
        Default ``0, 0.1, .., 1``.
    L : "dmc", "deadbeat", None or array_like
        Observer of the eq. 6.1 loop.
    """

    fr = _check_fr(fr)
    g = real_array(gains, "gains", ndim_max=1).ravel()
    a = np.linspace(0.0, 1.0, 11) if alphas is None else real_array(alphas, "alphas", 1).ravel()
    rho = np.zeros((a.size, g.size))
    up, dn = np.zeros(a.size), np.zeros(a.size)
    fams = gain_families([fr.as_mpc(float(ai)) for ai in a], L)  # observer split once
    for i, fam in enumerate(fams):
        rho[i] = [fam.spectral_radius(float(gk)) for gk in g]
        gm = gain_margins(fam)
        up[i], dn[i] = gm.gain_margin_up, gm.gain_margin_down
    return RobustAlpha(alphas=a, gains=g, rho=rho, gain_margin_up=up, gain_margin_down=dn,
                       observer=str(L))
