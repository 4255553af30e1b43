"""Controllability and observability of dual models (thesis sec. 2.5, eqs. 2.13-2.17).

The dual model ``X(k) = Phi X(k-1) + theta v(k-1)``, ``Y(k) = H X(k)`` is a
non-minimal realisation: its ``n + 1`` states are output predictions, while the
plant behind them has only a few modes.  This module provides

* :func:`ctrb` / :func:`obsv` -- the controllability matrix
  ``C = [theta, Phi theta, .., Phi^(k-1) theta]`` (sec. 2.5.1) and the
  observability matrix ``[H; H Phi; ..; H Phi^(k-1)]``, which is the identity for
  every dual model (eq. 2.17);
* :func:`ctrb_summary` -- determinant (via ``slogdet``, so ``1e-65`` does not
  underflow), 2-norm condition number, singular values and a numerical rank with
  an explicit, recorded tolerance (:func:`numerical_rank`);
* :func:`staircase` -- the controllable / uncontrollable decomposition of
  sec. 2.5.2 in the manner of MATLAB's ``ctrbf`` (orthonormal Krylov basis
  started at ``theta/||theta||``; uncontrollable part first), built on the same
  Krylov core as the exact closed-loop poles
  (:func:`workbench.base.spectra.krylov_basis`);
* :func:`steady_state_controllable` -- the steady-state state of eq. 2.14,
  ``x_ss(k+1) = x_ss(k) + S_ss du(k)``, is controllable by ``du`` but not by the
  absolute input ``u`` (its input coefficient is ``Delta S_ss = 0``);
* :func:`controllability_report` -- a :class:`ControllabilityReport` for ``workbench review``.

Every rank decision takes its tolerance as an argument and records it; no
library default tolerance is used silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.signal

from workbench.base import checks
from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import OMIT_NONE
from workbench.base.roots import CLUSTER_MAX_RTOL
from workbench.base.spectra import DEFAULT_TOL, as_pair, krylov_basis, sort_poles
from workbench.base.tol import EPS
from workbench.model.dualmodel import DualModel

__all__ = [
    "ctrb",
    "obsv",
    "RankResult",
    "numerical_rank",
    "CtrbSummary",
    "ctrb_summary",
    "ctrbf_default_tol",
    "Staircase",
    "staircase",
    "SteadyStateControllability",
    "absolute_steady_state_system",
    "steady_state_controllable",
    "ControllabilityReport",
    "SteadyStateReport",
    "controllability_report",
]

_ORDERS = ("uncontrollable_first", "controllable_first")


# ----------------------------------------------------------------------------- matrices


def _check_k(k, default: int) -> int:
    if k is None:
        return default
    return checks.integer(k, "k", 1)


def _pair(Phi, theta, names=("Phi", "theta")) -> tuple[np.ndarray, np.ndarray]:
    """Validate ``(Phi, theta)``; errors name the caller's arguments."""
    try:
        return as_pair(Phi, theta)
    except WorkbenchError as exc:
        msg = str(exc)
        msg = msg.replace("A, B:", f"{names[0]}, {names[1]}:")
        if msg.startswith("A:"):
            msg = names[0] + msg[1:]
        elif msg.startswith("B:"):
            msg = names[1] + msg[1:]
        raise WorkbenchError(msg) from None


def ctrb(Phi: np.ndarray, theta: np.ndarray, k: int | None = None) -> np.ndarray:
    """Controllability matrix ``C = [theta, Phi theta, .., Phi^(k-1) theta]`` (sec. 2.5.1).

    The thesis writes ``C = [theta, Phi theta, .., Phi^n theta]`` for the
    ``(n + 1)``-state dual model (eq. 2.13), i.e. ``k = nx`` blocks.

    Parameters
    ----------
    Phi : array_like, shape (nx, nx)
        System matrix.
    theta : array_like, shape (nx,) or (nx, nu)
        Input matrix (a flat vector is one input).
    k : int, optional
        Number of blocks; default ``nx``.

    Returns
    -------
    ndarray, shape (nx, nu * k)
    """
    Phi, theta = _pair(Phi, theta)
    k = _check_k(k, Phi.shape[0])
    blocks = [theta]
    for _ in range(k - 1):
        blocks.append(Phi @ blocks[-1])
    return np.hstack(blocks)


def obsv(Phi: np.ndarray, H: np.ndarray, k: int | None = None) -> np.ndarray:
    """Observability matrix ``[H; H Phi; ..; H Phi^(k-1)]`` (eq. 2.17).

    For a SISO dual model (no steady-state state) with ``k = n + 1`` this is the
    identity ``I_(n+1)``: the states are the output predictions themselves.

    Parameters
    ----------
    Phi : array_like, shape (nx, nx)
    H : array_like, shape (ny, nx) or (nx,)
        Output matrix (a flat vector is one output).
    k : int, optional
        Number of blocks; default ``nx``.

    Returns
    -------
    ndarray, shape (ny * k, nx)
    """
    Phi = np.asarray(Phi, dtype=float)
    if Phi.ndim != 2 or Phi.shape[0] != Phi.shape[1] or Phi.shape[0] == 0:
        raise WorkbenchError(f"Phi: expected a non-empty square matrix, got shape {Phi.shape}")
    H = np.atleast_2d(np.asarray(H, dtype=float))
    if H.ndim != 2 or H.shape[1] != Phi.shape[0]:
        raise WorkbenchError(f"H: expected {Phi.shape[0]} columns, got shape {H.shape}")
    if not (np.all(np.isfinite(Phi)) and np.all(np.isfinite(H))):
        raise WorkbenchError("Phi, H: entries must be finite")
    k = _check_k(k, Phi.shape[0])
    blocks = [H]
    for _ in range(k - 1):
        blocks.append(blocks[-1] @ Phi)
    return np.vstack(blocks)


# ----------------------------------------------------------------------------- rank


@dataclass(frozen=True)
class RankResult:
    """Numerical rank with the tolerance that decided it.

    Attributes
    ----------
    rank : int
        Number of singular values ``> tol``.
    tol : float
        Absolute tolerance used.
    rule : str
        ``"explicit"`` or ``"max(size)*eps*sigma_max"`` (MATLAB ``rank`` default).
    singular_values : ndarray
        All singular values, descending.
    """

    rank: int
    tol: float
    rule: str
    singular_values: np.ndarray


def _check_tol(tol, name: str = "tol", allow_none: bool = False) -> float | None:
    if tol is None and allow_none:
        return None
    return checks.real(tol, name, lo=0.0, open_lo=True)


def numerical_rank(M: np.ndarray, tol: float | None = None) -> RankResult:
    """Numerical rank ``#{sigma_i > tol}`` of a matrix, with an explicit tolerance.

    Parameters
    ----------
    M : array_like, shape (m, p)
    tol : float, optional
        Absolute tolerance on the singular values.  ``None`` applies MATLAB's
        ``rank`` default ``max(m, p) * eps * sigma_max`` -- computed here and
        recorded in the result, not left to a library default.

    Returns
    -------
    RankResult
    """
    M = np.asarray(M, dtype=float)
    if M.ndim != 2 or M.size == 0:
        raise WorkbenchError(f"M: expected a non-empty matrix, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise WorkbenchError("M: entries must be finite")
    tol = _check_tol(tol, allow_none=True)
    s = np.linalg.svd(M, compute_uv=False)
    if tol is None:
        tol, rule = max(M.shape) * EPS * float(s[0]), "max(size)*eps*sigma_max"
    else:
        rule = "explicit"
    return RankResult(rank=int(np.sum(s > tol)), tol=float(tol), rule=rule, singular_values=s)


@dataclass(frozen=True)
class CtrbSummary:
    """Conditioning of the controllability matrix (sec. 2.5.1).

    Attributes
    ----------
    C : ndarray, shape (nx, nu * k)
        The controllability matrix (:func:`ctrb`).
    singular_values : ndarray
        Descending.
    cond : float
        2-norm condition number ``sigma_max / sigma_min`` (``inf`` if ``sigma_min = 0``).
    rank : int
        Numerical rank at ``rank_tol``.
    rank_tol : float
        Absolute singular-value tolerance used.
    rank_tol_rule : str
        ``"explicit"`` or ``"max(size)*eps*sigma_max"``.
    det_sign : float or None
        Sign of ``det(C)`` (``-1``, ``0``, ``+1``; ``None`` if ``C`` is not square).
    log10_abs_det : float or None
        ``log10 |det(C)|`` from ``numpy.linalg.slogdet`` (LU), ``-inf`` for an
        exactly singular ``C``.
    det : float or None
        ``det(C)`` itself when representable as a normal double, else ``None``.
    """

    C: np.ndarray
    singular_values: np.ndarray
    cond: float
    rank: int
    rank_tol: float
    rank_tol_rule: str
    det_sign: float | None
    log10_abs_det: float | None
    det: float | None

    @property
    def det_text(self) -> str:
        """``det(C)`` in scientific notation from sign and log (never underflows)."""
        if self.det_sign is None:
            return "n/a"
        if self.det_sign == 0:
            return "0"
        e = math.floor(self.log10_abs_det)
        mant = 10.0 ** (self.log10_abs_det - e)
        if round(mant, 4) >= 10.0:  # log10 just below an integer
            mant, e = mant / 10.0, e + 1
        return f"{'-' if self.det_sign < 0 else ''}{mant:.4f}e{e:+d}"


def ctrb_summary(
    Phi: np.ndarray, theta: np.ndarray, tol: float | None = None, *, k: int | None = None
) -> CtrbSummary:
    """det, cond, singular values and rank of ``C = ctrb(Phi, theta, k)`` (sec. 2.5.1).

    Parameters
    ----------
    Phi : array_like, shape (nx, nx)
    theta : array_like, shape (nx,) or (nx, nu)
    tol : float, optional
        Absolute rank tolerance (see :func:`numerical_rank`; ``None`` is MATLAB's
        ``rank`` default, recorded in the result).
    k : int, optional
        Number of blocks of ``C`` (default ``nx``).

    Returns
    -------
    CtrbSummary

    Examples
    --------
    The double integrator ``Phi = [[1, 1], [0, 1]]``, ``theta = [0, 1]``: ``C = [[0, 1],
    [1, 1]]``, ``det C = -1``, singular values the golden ratio and its inverse:

    >>> import numpy as np
    >>> import workbench as wb
    >>> s = wb.ctrb_summary(np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([0.0, 1.0]))
    >>> s.rank, s.det, round(s.cond, 4), s.det_text
    (2, -1.0, 2.618, '-1.0000e+0')
    >>> np.round(s.singular_values, 6)
    array([1.618034, 0.618034])
    """
    C = ctrb(Phi, theta, k)
    rk = numerical_rank(C, tol)
    s = rk.singular_values
    cond = float(s[0] / s[-1]) if s[-1] > 0 else math.inf
    det_sign = log10 = det = None
    if C.shape[0] == C.shape[1]:
        sign, logabs = np.linalg.slogdet(C)
        det_sign = float(sign)
        log10 = float(logabs / math.log(10.0)) if sign != 0 else -math.inf
        if sign == 0:
            det = 0.0
        elif math.log10(np.finfo(float).tiny) < log10 < math.log10(np.finfo(float).max):
            det = float(sign * 10.0**log10)
    return CtrbSummary(C=C, singular_values=s, cond=cond, rank=rk.rank, rank_tol=rk.tol,
                       rank_tol_rule=rk.rule, det_sign=det_sign, log10_abs_det=log10, det=det)


# ----------------------------------------------------------------------------- staircase


def ctrbf_default_tol(Phi: np.ndarray) -> float:
    """MATLAB ``ctrbf``'s default rank tolerance ``nx * ||Phi||_1 * eps`` (absolute)."""
    Phi = np.asarray(Phi, dtype=float)
    if Phi.ndim != 2 or Phi.shape[0] != Phi.shape[1] or Phi.shape[0] == 0:
        raise WorkbenchError(f"Phi: expected a non-empty square matrix, got shape {Phi.shape}")
    return float(Phi.shape[0] * np.linalg.norm(Phi, 1) * EPS)


@dataclass(frozen=True)
class Staircase:
    """Controllable / uncontrollable decomposition ``Phi_bar = T Phi T^T`` (sec. 2.5.2).

    With ``order="uncontrollable_first"`` (MATLAB ``ctrbf``, and the thesis's
    printed layout)::

        Phi_bar = [[Phi_uc, 0   ],     theta_bar = [[0      ],     H_bar = H T^T
                   [Phi_21, Phi_c]]                 [theta_c]]

    and with ``"controllable_first"`` ``Phi_bar = [[Phi_c, Phi_12], [0, Phi_uc]]``,
    ``theta_bar = [theta_c; 0]``.

    Attributes
    ----------
    T : ndarray, shape (nx, nx)
        Orthogonal (``T T^T = I``).  The controllable rows are the Krylov basis
        ``q_1 .. q_nc`` of :func:`~workbench.base.spectra.krylov_basis`
        (``q_1 = theta/||theta||`` for one input, positive Arnoldi couplings), in
        reversed order for ``"uncontrollable_first"`` (as ``ctrbf`` lists them:
        ``theta_c = [0, .., 0, ||theta||]``) and in Krylov order otherwise.  The
        uncontrollable rows are an orthonormal complement (complete Householder QR).
    Phi_bar, theta_bar : ndarray
        ``T Phi T^T`` and ``T theta``.
    H_bar : ndarray or None
        ``H T^T`` when ``H`` was given.
    nc : int
        Dimension of the controllable subspace at ``tol``.
    order : str
    tol : float
        Absolute Krylov deflation tolerance used.
    residuals : ndarray
        Norms of every Krylov candidate after orthogonalisation (the numbers the
        tolerance splits; for one input entry ``j`` is the ``j``-th Arnoldi coupling).
    block_sizes : tuple of int
        Directions added per Krylov block (``ctrbf``'s ``k``).
    """

    T: np.ndarray
    Phi_bar: np.ndarray
    theta_bar: np.ndarray
    H_bar: np.ndarray | None
    nc: int
    order: str
    tol: float
    residuals: np.ndarray
    block_sizes: tuple[int, ...]

    @property
    def nx(self) -> int:
        """Number of states."""
        return self.Phi_bar.shape[0]

    def _slices(self) -> tuple[slice, slice]:
        nuc = self.nx - self.nc
        if self.order == "uncontrollable_first":
            return slice(nuc, self.nx), slice(0, nuc)
        return slice(0, self.nc), slice(self.nc, self.nx)

    @property
    def Phi_c(self) -> np.ndarray:
        """Controllable block ``(nc, nc)``."""
        c, _ = self._slices()
        return self.Phi_bar[c, c]

    @property
    def theta_c(self) -> np.ndarray:
        """Input matrix of the controllable block ``(nc, nu)``."""
        c, _ = self._slices()
        return self.theta_bar[c, :]

    @property
    def Phi_uc(self) -> np.ndarray:
        """Uncontrollable block ``(nx - nc, nx - nc)``."""
        _, u = self._slices()
        return self.Phi_bar[u, u]

    @property
    def Phi_coupling(self) -> np.ndarray:
        """The block fed by the uncontrollable states into the controllable ones.

        ``Phi_21`` (lower left) for ``"uncontrollable_first"``, ``Phi_12`` (upper
        right) for ``"controllable_first"``.
        """
        c, u = self._slices()
        return self.Phi_bar[c, u]

    @property
    def Phi_zero(self) -> np.ndarray:
        """The block that is zero by construction (controllable -> uncontrollable)."""
        c, u = self._slices()
        return self.Phi_bar[u, c]

    @property
    def theta_uc(self) -> np.ndarray:
        """The part of ``theta_bar`` that is zero by construction."""
        _, u = self._slices()
        return self.theta_bar[u, :]

    @property
    def controllable_poles(self) -> np.ndarray:
        """Eigenvalues of ``Phi_c`` (a small, well-conditioned eigenproblem)."""
        if self.nc == 0:
            return np.zeros(0, dtype=complex)
        return np.linalg.eigvals(self.Phi_c).astype(complex)

    @property
    def uncontrollable_poles(self) -> np.ndarray:
        """Eigenvalues of ``Phi_uc``.

        For a dual model these include nilpotent shift blocks whose numerical
        eigenvalues are rounding noise of size ``eps^(1/m)``; prefer the
        structural poles (:meth:`DualModel.open_loop_poles`) for exact values.
        """
        if self.nc == self.nx:
            return np.zeros(0, dtype=complex)
        return np.linalg.eigvals(self.Phi_uc).astype(complex)


def staircase(
    Phi: np.ndarray,
    theta: np.ndarray,
    tol: float,
    *,
    H: np.ndarray | None = None,
    order: str = "uncontrollable_first",
) -> Staircase:
    """Controllability staircase ``(T Phi T^T, T theta)`` in the manner of MATLAB ``ctrbf``.

    Sec. 2.5.2 splits the dual model into an uncontrollable and a controllable
    subsystem, ``Phi_bar = [[Phi_uc, 0], [Phi_21, Phi_c]]``,
    ``theta_bar = [0; theta_c]``, by a similarity transformation.  ``T``'s
    controllable rows are the orthonormal Krylov basis of ``(Phi, theta)``
    started at ``theta/||theta||`` (shared core
    :func:`~workbench.base.spectra.krylov_basis`); a direction is kept while its
    residual norm exceeds ``tol``, which is what ``ctrbf``'s ``rank(bb, tol)`` of
    the coupling block decides.

    Parameters
    ----------
    Phi : array_like, shape (nx, nx)
    theta : array_like, shape (nx,) or (nx, nu)
    tol : float
        Absolute deflation tolerance on the Krylov residual norms (no default: the
        split depends on it.  ``ctrbf``'s default is :func:`ctrbf_default_tol`,
        ``nx ||Phi||_1 eps``, often too tight for dual models).
    H : array_like, shape (ny, nx), optional
        Output matrix, transformed to ``H T^T``.
    order : {"uncontrollable_first", "controllable_first"}
        Block layout; the first is ``ctrbf``'s and the thesis's.

    Returns
    -------
    Staircase
    """
    Phi, theta = _pair(Phi, theta)
    tol = _check_tol(tol)
    if order not in _ORDERS:
        raise WorkbenchError(f"order: expected one of {', '.join(_ORDERS)}, got {order!r}")
    nx = Phi.shape[0]
    if H is not None:
        H = np.atleast_2d(np.asarray(H, dtype=float))
        if H.ndim != 2 or H.shape[1] != nx:
            raise WorkbenchError(f"H: expected {nx} columns, got shape {H.shape}")
    kb = krylov_basis(Phi, theta, tol)
    Qc = kb.Q
    nc = Qc.shape[1]
    if nc == 0:
        Quc = np.eye(nx)
    else:
        # orthonormal complement: the trailing columns of a complete Householder QR
        Quc = np.linalg.qr(Qc, mode="complete")[0][:, nc:]
    if order == "uncontrollable_first":
        cols = np.hstack([Quc, Qc[:, ::-1]])
    else:
        cols = np.hstack([Qc, Quc])
    T = cols.T
    return Staircase(
        T=T, Phi_bar=T @ Phi @ T.T, theta_bar=T @ theta,
        H_bar=None if H is None else H @ T.T, nc=nc, order=order, tol=tol,
        residuals=kb.residuals, block_sizes=kb.block_sizes,
    )


# ----------------------------------------------------------------------------- steady state


@dataclass(frozen=True)
class SteadyStateControllability:
    """Whether the steady-state state of eq. 2.14 can be moved by the input (sec. 2.5.2).

    Attributes
    ----------
    controllable : bool
        True when every output's steady-state state is controllable.
    by : str
        ``"du"`` (incremental input, eq. 2.14) or ``"u"`` (absolute input, eq. 2.16
        extended by the steady-state state).
    input_coefficient : ndarray, shape (ny, nu)
        The steady-state state's row of ``theta``: ``S_ss`` for ``du``,
        ``Delta S_ss = 0`` for ``u``.
    row_rank : tuple of int
        Per output: rank of ``e_ss^T C`` (the separated scalar subsystem
        ``x_ss(k+1) = x_ss(k) + b du(k)`` is controllable iff its row has rank 1).
    row_norm : tuple of float
        Per output: ``||e_ss^T C||_2``.
    threshold : float
        Absolute threshold the row norms were compared with (``tol * ||C||_2``).
    distance : tuple of float
        Per output: distance of the unit vector ``e_ss`` from the controllable
        subspace of the whole model (Krylov basis at the same threshold).  Non-zero
        for ``du`` too: ``x_ss`` is tied to the prediction states' integrating mode
        (it is their limit), so it cannot be set *independently* of them.
    tol : float
        Relative tolerance given.
    nx : int
        States of the system analysed.
    """

    controllable: bool
    by: str
    input_coefficient: np.ndarray
    row_rank: tuple[int, ...]
    row_norm: tuple[float, ...]
    threshold: float
    distance: tuple[float, ...]
    tol: float
    nx: int


def _require_ss_model(model) -> DualModel:
    if not isinstance(model, DualModel):
        raise WorkbenchError(f"model: expected a DualModel, got {type(model).__name__}")
    if model.form != "incremental" or not model.steady_state:
        raise WorkbenchError(
            "model: expected an incremental dual model with the steady-state state of eq. 2.14 "
            "(DualModel.from_plant(..., steady_state=True))"
        )
    return model


def absolute_steady_state_system(model: DualModel) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """The absolute-input model (eq. 2.16) of an eq. 2.14 model, plus its steady-state states.

    Per output block: the prediction states keep their meaning; the last row of
    ``Phi`` holds ``A2`` (``A2 Delta`` divided by ``Delta = 1 - q^-1``), ``theta``
    holds the impulse coefficients ``h_i = S_i - S_(i-1)`` (``S_d = 0`` by the
    definition of the dead time), and the steady-state state
    ``x_ss(k+1) = x_ss(k) + Delta S_ss u(k)`` has input coefficient
    ``Delta S_ss = S_ss - S_ss = 0`` (the steady-state gain does not change from
    one sample to the next).

    Parameters
    ----------
    model : DualModel
        Incremental form with ``steady_state=True``.

    Returns
    -------
    Phi : ndarray, shape (nx, nx)
    theta : ndarray, shape (nx, nu)
    ss_index : list of int
        Index of each output's steady-state state.
    """
    model = _require_ss_model(model)
    Phi = np.zeros_like(model.Phi)
    theta = np.zeros_like(model.theta)
    ss = []
    for j in range(model.ny):
        rows = model.prediction_rows(j)
        m = rows.stop - rows.start
        a2delta = np.concatenate([[1.0], -np.asarray(model.r[j], dtype=float)])
        A2, rem = scipy.signal.deconvolve(a2delta, [1.0, -1.0])
        if np.max(np.abs(rem), initial=0.0) > 1e-9 * max(1.0, float(np.max(np.abs(a2delta)))):
            raise WorkbenchError(
                f"model: output {j}'s last row 1 - r1 q^-1 - .. has no Delta = 1 - q^-1 factor "
                "(not an eq. 2.13 incremental model)"
            )
        r_abs = -A2[1:]
        P = Phi[rows, rows]
        P[np.arange(m - 1), np.arange(1, m)] = 1.0
        if r_abs.size:
            P[m - 1, m - r_abs.size: m] = r_abs[::-1]
        S = model.theta[rows, :]
        theta[rows, :] = np.diff(np.vstack([np.zeros((1, model.nu)), S]), axis=0)
        k = model.ss_index(j)
        Phi[k, k] = 1.0
        theta[k, :] = model.S_ss[j] - model.S_ss[j]  # Delta S_ss = 0
        ss.append(k)
    return Phi, theta, ss


def steady_state_controllable(
    model: DualModel, by: str = "du", tol: float = DEFAULT_TOL
) -> SteadyStateControllability:
    """Controllability of the steady-state state ``x_ss`` (sec. 2.5.2).

    ``x_ss(k+1) = x_ss(k) + S_ss du(k)`` (eq. 2.14) is controllable by ``du``;
    with the absolute input the same state obeys ``x_ss(k+1) = x_ss(k) +
    Delta S_ss u(k)`` with ``Delta S_ss = 0``, so it is not controllable by ``u``
    ("an integral term must be used for steady state control").

    The test is the rank of the steady-state state's row of the controllability
    matrix, ``e_ss^T [theta, Phi theta, ..]`` (controllability of the separated
    scalar subsystem), with threshold ``tol * ||C||_2``.

    Parameters
    ----------
    model : DualModel
        Incremental model with the steady-state state
        (``DualModel.from_plant(..., steady_state=True)``).
    by : {"du", "u"}
        Incremental input (the model as given) or absolute input
        (:func:`absolute_steady_state_system`).
    tol : float
        Relative tolerance (recorded in the result).

    Returns
    -------
    SteadyStateControllability
    """
    model = _require_ss_model(model)
    tol = _check_tol(tol)
    if by == "du":
        Phi, theta = model.Phi, model.theta
        ss = [model.ss_index(j) for j in range(model.ny)]
    elif by == "u":
        Phi, theta, ss = absolute_steady_state_system(model)
    else:
        raise WorkbenchError(f"by: expected 'du' or 'u', got {by!r}")
    C = ctrb(Phi, theta)
    scale = max(float(np.linalg.norm(C, 2)), float(np.linalg.norm(Phi, 2)), np.finfo(float).tiny)
    thresh = tol * scale
    Q = krylov_basis(Phi, theta, thresh).Q
    ranks, norms, dist = [], [], []
    for k in ss:
        row = C[k, :]
        nrm = float(np.linalg.norm(row))
        norms.append(nrm)
        ranks.append(int(nrm > thresh))
        e = np.zeros(Phi.shape[0])
        e[k] = 1.0
        dist.append(float(np.linalg.norm(e - Q @ (Q.T @ e))))
    return SteadyStateControllability(
        controllable=all(r == 1 for r in ranks), by=by,
        input_coefficient=np.array([theta[k, :] for k in ss]),
        row_rank=tuple(ranks), row_norm=tuple(norms), threshold=thresh,
        distance=tuple(dist), tol=tol, nx=Phi.shape[0],
    )


# ----------------------------------------------------------------------------- report


def _structural_match(computed: np.ndarray, structural: np.ndarray) -> np.ndarray:
    """Each computed eigenvalue of ``Phi_c`` replaced by its nearest unused structural pole.

    ``eig(Phi_c)`` is a sub-multiset of ``eig(Phi)``, which the dual model knows exactly
    (:meth:`DualModel.open_loop_poles`); ``eigvals`` scatters a repeated one (a double
    pole at 1 comes out ``1 +- 3e-8 j``).  Greedy matching, largest modulus first, within
    :data:`workbench.base.roots.CLUSTER_MAX_RTOL` (relative); an unmatched value is kept."""
    rest = list(np.asarray(structural, dtype=complex))
    out = []
    for z in sorted(np.asarray(computed, dtype=complex), key=lambda v: -abs(v)):
        if not rest:
            out.append(z)
            continue
        k = int(np.argmin([abs(z - q) for q in rest]))
        if abs(z - rest[k]) <= CLUSTER_MAX_RTOL * max(1.0, abs(rest[k])):
            out.append(rest.pop(k))
        else:  # no structural pole near: keep the computed value
            out.append(z)
    return np.array(out, dtype=complex)


@dataclass(frozen=True)
class SteadyStateReport:
    """Steady-state controllability of an eq. 2.14 model (:func:`steady_state_controllable`).

    Attributes
    ----------
    by_du, by_u : bool
        Every steady-state component is controllable by ``du`` / by ``u``.
    tol : float
        The relative tolerance of both tests.
    """

    by_du: bool
    by_u: bool
    tol: float


@dataclass(frozen=True)
class ControllabilityReport:
    """Controllability and observability of a dual model (:func:`controllability_report`).

    Attributes
    ----------
    nx : int
        Model order.
    rank, rank_tol, rank_tol_rule, cond, det_sign, log10_abs_det, singular_values
        Those of :class:`CtrbSummary` of ``C = ctrb(Phi, theta)`` (sec. 2.5.1).
    controllable_dim : int
        ``nc`` of the staircase (sec. 2.5.2).
    staircase_tol : float
        The absolute staircase tolerance used.
    staircase_tol_rule : str
        ``"<rel_tol>*max(||Phi||_2, ||theta||_2)"`` or ``"explicit"``.
    krylov_residuals : ndarray
        :attr:`Staircase.residuals`.
    controllable_poles : ndarray of complex
        Eigenvalues of ``Phi_c`` by decreasing modulus, each snapped to its structural pole
        of ``eig(Phi)`` within ``CLUSTER_MAX_RTOL``.
    observability_rank : int
        Rank of ``obsv(Phi, H)`` by the ``rank_tol`` rule.
    observability_identity : bool
        eq. 2.17 holds on every output block.
    steady_state : SteadyStateReport, optional
        For eq. 2.14 (incremental, steady-state) models only; None (and left out of the
        JSON) otherwise.
    """

    nx: int
    rank: int
    rank_tol: float
    rank_tol_rule: str
    cond: float
    det_sign: float | None
    log10_abs_det: float | None
    singular_values: np.ndarray
    controllable_dim: int
    staircase_tol: float
    staircase_tol_rule: str
    krylov_residuals: np.ndarray
    controllable_poles: np.ndarray
    observability_rank: int
    observability_identity: bool
    steady_state: SteadyStateReport | None = field(default=None, metadata=OMIT_NONE)


def controllability_report(
    model: DualModel,
    tol: float | None = None,
    *,
    rel_tol: float = DEFAULT_TOL,
    rank_tol: float | None = None,
) -> ControllabilityReport:
    """Controllability and observability of a dual model (what ``review`` reports).

    Parameters
    ----------
    model : DualModel
    tol : float, optional
        Absolute staircase tolerance; default ``rel_tol * max(||Phi||_2, ||theta||_2)``
        (the rule of :func:`~workbench.base.spectra.controllable_basis`).
    rel_tol : float
        Relative staircase tolerance used when ``tol`` is not given.
    rank_tol : float, optional
        Absolute rank tolerance for ``C``; default MATLAB's ``rank`` rule.

    Returns
    -------
    ControllabilityReport
        Its JSON (``workbench.base.jsonify.to_json``) is the review's ``controllability``
        analysis.
    """
    if not isinstance(model, DualModel):
        raise WorkbenchError(f"model: expected a DualModel, got {type(model).__name__}")
    rel_tol = _check_tol(rel_tol, "rel_tol")
    if tol is None:
        scale = max(np.linalg.norm(model.Phi, 2), np.linalg.norm(model.theta, 2),
                    np.finfo(float).tiny)
        tol_used, rule = float(rel_tol * scale), f"{rel_tol:g}*max(||Phi||_2, ||theta||_2)"
    else:
        tol_used, rule = _check_tol(tol), "explicit"
    summ = ctrb_summary(model.Phi, model.theta, rank_tol)
    st = staircase(model.Phi, model.theta, tol_used)
    O = obsv(model.Phi, model.H)
    orank = numerical_rank(O, rank_tol)
    identity = all(
        np.array_equal(model.observability_matrix(j), np.eye(model.n[j] + 1))
        for j in range(model.ny)
    )
    steady = None
    if model.steady_state and model.form == "incremental":
        steady = SteadyStateReport(
            by_du=steady_state_controllable(model, "du", rel_tol).controllable,
            by_u=steady_state_controllable(model, "u", rel_tol).controllable, tol=rel_tol)
    return ControllabilityReport(
        nx=model.nx, rank=summ.rank, rank_tol=summ.rank_tol, rank_tol_rule=summ.rank_tol_rule,
        cond=summ.cond, det_sign=summ.det_sign, log10_abs_det=summ.log10_abs_det,
        singular_values=summ.singular_values, controllable_dim=st.nc, staircase_tol=tol_used,
        staircase_tol_rule=rule, krylov_residuals=st.residuals,
        controllable_poles=sort_poles(_structural_match(st.controllable_poles,
                                                        model.open_loop_poles())),
        observability_rank=orank.rank, observability_identity=bool(identity),
        steady_state=steady)
