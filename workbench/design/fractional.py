"""Fractional control horizon: the alpha-controller (thesis ch. 8, secs. 8.2-8.3).

Recursive horizon update (sec. 8.2.1, eqs. 8.3-8.5)
---------------------------------------------------
Adding columns ``X`` (one column ``x_{m+1}`` for ``M = m -> m + 1``, or ``q``
columns for ``m -> n``) to the dynamic matrix ``A_m`` of the least-squares law
``(A^T A + Lambda) dU = A^T E`` (eq. 8.2) gives, by block elimination of
eq. 8.3::

    dU_m    = dU_m^0 - G1 X^T (E - A_m dU_m^0)             (8.4)
    du_new  = G2 X^T (E - A_m dU_m^0)                       (8.5)
    G3 = (A_m^T A_m + lam I)^-1 A_m^T X,  G2 = (X^T X + Lam_new - X^T A_m G3)^-1,
    G1 = G3 G2

(``G2`` is a scalar, here a ``1 x 1`` array, for one new column).  No normal
equations are formed: with ``W = [A_m; sqrt(lam) I]`` (QR), ``dU^0`` and ``G3``
are least-squares solutions of ``W z = [E; 0]`` and ``W Z = [X; 0]``, and with
their residuals ``r_E``, ``r_X`` the Schur complement ``G2^-1 = r_X^T r_X +
Lam_new`` is a sum of squares and ``X^T (E - A_m dU^0) = r_X^T r_E`` (``W^T r_E
= 0``), so ``du_new`` is the least-squares fit of ``r_E`` by ``r_X`` (a QR of the
small ``[r_X; sqrt(Lam_new)]``).  :func:`direct_solve` is the reference solve of
the whole problem (also QR).

The alpha-controller (sec. 8.2.2, eqs. 8.6-8.7)
-----------------------------------------------
:class:`FractionalMPC` interpolates two unconstrained designs on the same model
(the adjacent horizons ``m``, ``m + 1`` of eq. 8.6, ``m``, ``n`` of the remark
after it, or "any two controllers", sec. 8.5.2)::

    dU^alpha  = dU^0 + alpha (dU^1 - dU^0)                  (8.6)
    K^alpha   = K^0 + alpha (K^1 - K^0)                     (8.7, corrected)

Eq. 8.7 is printed with ``-alpha``; the sign that agrees with eq. 8.6 (and with
the proofs of Lemmas 8.1, 8.2) is ``+``.  When the two designs have different
control (prediction) horizons the shorter move vector (setpoint vector) is
padded with zeros per input (output) block: a design with ``M = m`` plans no
moves beyond ``m`` and reads only the first ``P`` setpoints.

Stability (sec. 8.3.2)
----------------------
The loop ``Phi - theta K^alpha = (Phi - theta K^0) - alpha theta (K^1 - K^0)`` is
affine in ``alpha``; :meth:`FractionalMPC.family` writes it as an
:class:`~workbench.base.affine.AffineLoop` (exact fixed poles from the
structure, a small moving part).  :func:`alpha_max_exact` takes the exact
unit-circle crossings of that family (an eigenproblem in
:func:`workbench.analysis.margins.unit_circle_crossings`, no grid), and verifies
the boundary with exact spectral radii on either side.  :func:`alpha_max_formula`
is Lemma 8.2's sufficient bound ``(1 - ||Phi - theta K^0||_2) / ||theta (K^1 -
K^0)||_2``; the 2-norm of these non-normal loops is usually far above their
spectral radius, so the bound often gives nothing for a stable loop -- the
result says so.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg

from workbench.base.affine import AffineLoop, affine_split
from workbench.base.checks import real_array, real_number
from workbench.base.errors import WorkbenchError
from workbench.base.spectra import DEFAULT_TOL, MARGINAL_TOL, PoleResult, sort_poles
from workbench.design.matrices import Phi_p as phi_p_matrix
from workbench.design.matrices import dynamic_matrix, horizons
from workbench.design.mpc import UnconstrainedMPC, unconstrained
from workbench.model.dualmodel import DualModel
from workbench.model.poles import closed_loop_poles

__all__ = [
    "FractionalMPC",
    "RecursiveUpdate",
    "between",
    "direct_solve",
    "fractional",
    "horizon_columns",
    "recursive_update",
]


# ------------------------------------------------------------------------ helpers


def _weights(value, length: int, name: str) -> np.ndarray:
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    except (TypeError, ValueError) as exc:
        raise WorkbenchError(f"{name}: expected a weight >= 0 or {length} weights") from exc
    if arr.size == 1:
        arr = np.full(length, arr[0])
    if arr.size != length:
        raise WorkbenchError(f"{name}: expected a scalar or {length} weights, got {arr.size}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise WorkbenchError(f"{name}: weights must be finite and >= 0, got {value!r}")
    return arr


def _ls_factor(W: np.ndarray, name: str):
    """QR of ``W`` (an exactly zero pivot is rejected, no truncation): a least-squares solver."""
    Q, R = np.linalg.qr(W, mode="reduced")
    d = np.abs(np.diag(R))
    if d.size < W.shape[1] or np.min(d) == 0.0:
        raise WorkbenchError(
            f"{name}: the stacked least-squares matrix is rank deficient (min |diag R| = "
            f"{float(np.min(d)) if d.size else 0.0:.3g}); give lam > 0"
        )

    def solve(B: np.ndarray) -> np.ndarray:
        return scipy.linalg.solve_triangular(R, Q.T @ B)

    return solve, R


def _stack(A: np.ndarray, lam: np.ndarray) -> np.ndarray:
    if np.any(lam > 0):
        return np.vstack([A, np.diag(np.sqrt(lam))])
    return A


def _pad_rhs(B: np.ndarray, extra: int) -> np.ndarray:
    if extra == 0:
        return B
    return np.concatenate([B, np.zeros((extra,) + B.shape[1:])], axis=0)


# ----------------------------------------------------------------- eqs. 8.2-8.5


def direct_solve(A, E, lam=0.0) -> np.ndarray:
    """Least-squares moves of eq. 8.2, ``(A^T A + Lambda) dU = A^T E``, by QR.

    Parameters
    ----------
    A : array_like, shape (P, M)
        Dynamic matrix (eq. 4.1).
    E : array_like, shape (P,) or (P, k)
        Prediction error ``Y_sp - Phi_p X`` (or ``k`` right-hand sides).
    lam : float or array_like (M,)
        Move weights (``Lambda = diag(lam)``).

    Returns
    -------
    ndarray, shape (M,) or (M, k)
        The minimiser, from the QR of ``[A; sqrt(Lambda)]`` (no normal equations).
    """
    A = real_array(A, "A")
    if A.ndim != 2:
        raise WorkbenchError(f"A: expected a P x M matrix, got shape {A.shape}")
    E = real_array(E, "E")
    if E.shape[0] != A.shape[0]:
        raise WorkbenchError(f"E: expected {A.shape[0]} rows (P), got shape {E.shape}")
    lam_v = _weights(lam, A.shape[1], "lam")
    W = _stack(A, lam_v)
    solve, _ = _ls_factor(W, "A")
    return solve(_pad_rhs(E, W.shape[0] - A.shape[0]))


@dataclass(frozen=True)
class RecursiveUpdate:
    """Result of :func:`recursive_update` (eqs. 8.3-8.5).

    ``q`` is the number of new columns (1 for ``M = m -> m + 1``), ``k`` the
    number of right-hand sides (absent for a vector ``E``).

    Attributes
    ----------
    dU : ndarray, shape (m + q,) or (m + q, k)
        The ``M = m + q`` solution ``[dU_m; du_new]`` (eqs. 8.4, 8.5).
    dU0 : ndarray, shape (m,) or (m, k)
        The ``M = m`` solution ``dU_m^0``.
    du_new : ndarray, shape (q,) or (q, k)
        The new moves ``du_{m+1} ..`` (eq. 8.5).
    G1, G3 : ndarray, shape (m, q)
        ``G1 = G3 G2`` and ``G3 = (A_m^T A_m + lam I)^-1 A_m^T X``.
    G2 : ndarray, shape (q, q)
        ``(X^T X + Lam_new - X^T A_m G3)^-1`` (a ``1 x 1`` array for one column).
    Km : ndarray, shape (m, P)
        ``K_m = G1 X^T`` of eq. 8.6: ``dU_m = dU^0 - K_m (E - A_m dU^0)``.
    residual : ndarray, shape (P,) or (P, k)
        ``E - A_m dU^0``, the residual of remark 2.
    """

    dU: np.ndarray
    dU0: np.ndarray
    du_new: np.ndarray
    G1: np.ndarray
    G2: np.ndarray
    G3: np.ndarray
    Km: np.ndarray
    residual: np.ndarray

    def interpolate(self, alpha: float) -> np.ndarray:
        """``dU_m^alpha = dU^0 + alpha (dU_m - dU^0)`` of eq. 8.6 (the first ``m`` moves)."""
        a = real_number(alpha, "alpha")
        m = self.dU0.shape[0]
        return self.dU0 + a * (self.dU[:m] - self.dU0)


def recursive_update(A_m, x_new, E, lam=0.0, lam_new=None) -> RecursiveUpdate:
    """Recursive least-squares update of the moves for a longer horizon (eqs. 8.3-8.5).

    Parameters
    ----------
    A_m : array_like, shape (P, m)
        Dynamic matrix of the ``M = m`` problem.
    x_new : array_like, shape (P,) or (P, q)
        New column ``x_{m+1} = [0 .. 0, S_1 .. S_{P-m}]^T`` (or ``q`` columns, the
        general block form ``m -> m + q``; see :func:`horizon_columns`).
    E : array_like, shape (P,) or (P, k)
        Prediction error ``Y_sp - Phi_p X`` (eq. 8.2).
    lam : float or array_like (m,)
        Move weights of the first ``m`` moves.
    lam_new : float or array_like (q,), optional
        ``lambda_{m+1} ..`` of the new moves (default: ``lam`` when it is a scalar).

    Returns
    -------
    RecursiveUpdate
        Only ``q x q`` systems are solved beyond the ``M = m`` factorisation; no
        normal equations are formed (module docstring).

    Raises
    ------
    WorkbenchError
        Bad shapes (naming ``A_m``, ``x_new``, ``E``, ``lam``, ``lam_new``), a rank
        deficient ``[A_m; sqrt(lam)]`` or new columns in the span of ``A_m`` with
        ``lam_new = 0`` (``G2`` does not exist).
    """
    A = real_array(A_m, "A_m")
    if A.ndim != 2:
        raise WorkbenchError(f"A_m: expected a P x m matrix, got shape {A.shape}")
    P, m = A.shape
    X = real_array(x_new, "x_new")
    X = X.reshape(-1, 1) if X.ndim == 1 else X
    if X.shape[0] != P:
        raise WorkbenchError(f"x_new: expected {P} rows (P), got shape {np.shape(x_new)}")
    q = X.shape[1]
    Ev = real_array(E, "E")
    if Ev.shape[0] != P:
        raise WorkbenchError(f"E: expected {P} rows (P), got shape {Ev.shape}")
    lam_v = _weights(lam, m, "lam")
    if lam_new is None:
        if np.ndim(lam) and np.size(lam) != 1:
            raise WorkbenchError("lam_new: give the new moves' weights when lam is per move")
        lam_new = lam_v[0]
    lamn = _weights(lam_new, q, "lam_new")
    W = _stack(A, lam_v)
    extra = W.shape[0] - P
    solve, _ = _ls_factor(W, "A_m")
    Eb, Xb = _pad_rhs(Ev, extra), _pad_rhs(X, extra)
    dU0 = solve(Eb)
    G3 = solve(Xb)
    rE = Eb - W @ dU0
    rX = Xb - W @ G3
    Ws = _stack(rX, lamn)
    solve_s, Rs = _ls_factor(Ws, "x_new")
    du_new = solve_s(_pad_rhs(rE, Ws.shape[0] - rX.shape[0]))
    Rinv = scipy.linalg.solve_triangular(Rs, np.eye(q))
    G2 = Rinv @ Rinv.T
    G1 = G3 @ G2
    dUm = dU0 - G3 @ du_new
    return RecursiveUpdate(
        dU=np.concatenate([dUm, du_new], axis=0), dU0=dU0, du_new=du_new, G1=G1, G2=G2, G3=G3,
        Km=G1 @ X.T, residual=Ev - A @ dU0,
    )


def horizon_columns(S, P: int, m: int, n: int | None = None) -> np.ndarray:
    """Columns ``x_{m+1} .. x_n`` that extend the SISO dynamic matrix ``A_m`` (sec. 8.2.1).

    ``x_{j} = [0 .. 0, S_1 .. S_{P-j+1}]^T`` (``j - 1`` leading zeros): columns
    ``m .. n - 1`` of ``dynamic_matrix(S, P, n)``.  Shape ``(P, n - m)``.
    """
    S = real_array(S, "S", ndim_max=1)
    n = m + 1 if n is None else n
    for name, v in (("P", P), ("m", m), ("n", n)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise WorkbenchError(f"{name}: expected an integer >= 1, got {v!r}")
    if not m < n <= P:
        raise WorkbenchError(f"n: expected m < n <= P, got m = {m}, n = {n}, P = {P}")
    return dynamic_matrix(S, P, n)[:, m:n]


# ------------------------------------------------------------------ eqs. 8.6-8.7


def _block_index(small: Sequence[int], big: Sequence[int]) -> np.ndarray:
    """Positions of a per-channel-blocked vector of sizes ``small`` inside sizes ``big``."""
    idx, o = [], 0
    for s, b in zip(small, big, strict=True):
        idx.extend(range(o, o + s))
        o += b
    return np.array(idx, dtype=int)


def _same_model(a: DualModel, b: DualModel) -> bool:
    if a is b:
        return True
    return (a.Phi.shape == b.Phi.shape and a.theta.shape == b.theta.shape
            and np.array_equal(a.Phi, b.Phi) and np.array_equal(a.theta, b.theta)
            and np.array_equal(a.H, b.H))


@dataclass(frozen=True, eq=False)
class FractionalMPC:
    """The alpha-controller between two unconstrained designs (eqs. 8.6-8.7).

    Attributes
    ----------
    ctrl0, ctrl1 : UnconstrainedMPC
        The bounding designs (``alpha = 0`` and ``alpha = 1``) on the same model;
        any horizons and weights (the "any two controllers" extension, sec. 8.5.2).
    label : str
        Description, e.g. ``"M = 1 + alpha"``.

    Notes
    -----
    ``alpha`` may be any finite real (``[0, 1]`` interpolates, outside it
    extrapolates, as sec. 8.5.2 allows).  Move vectors are compared in the
    layout of the longer control horizon per input (``M = max(M0, M1)``), the
    setpoint vector in that of the longer prediction horizon per output; the
    shorter one is padded with zeros (a design with horizon ``m`` plans
    ``du(k+m) = .. = 0`` and reads only its own ``P`` setpoints).

    Examples
    --------
    The move vectors of eq. 8.6 between ``M = 1`` and ``M = 2`` for
    ``2 e^-s / (5 s + 1)`` (``Ts = 1``), from rest towards a unit setpoint:

    >>> import numpy as np, workbench as wb
    >>> model = wb.DualModel.from_plant(wb.tf([2.0], [5.0, 1.0], delay=1.0, Ts=1.0),
    ...                                 n=6, slow="exact")
    >>> fr = wb.FractionalMPC(wb.unconstrained(model, P=8, M=1),
    ...                       wb.unconstrained(model, P=8, M=2), label="M = 1 + alpha")
    >>> fr.P, fr.M
    ((8,), (2,))
    >>> x0 = np.zeros(model.nx)
    >>> for alpha in (0.0, 0.5, 1.0):       # M = 1 plans no second move
    ...     print(alpha, np.round(fr.moves(alpha, x0, [1.0]), 4))
    0.0 [0.8549 0.    ]
    0.5 [ 1.8066 -1.1292]
    1.0 [ 2.7583 -2.2583]

    At ``alpha = 1`` the two moves sum to ``0.5``, the input that holds ``y = 1`` on a
    plant of gain 2.
    >>> fr.at(0.5).solve, fr.poles(0.5).verdict
    ('fractional', 'stable')
    """

    ctrl0: UnconstrainedMPC
    ctrl1: UnconstrainedMPC
    label: str = ""
    _poles: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("ctrl0", "ctrl1"):
            if not isinstance(getattr(self, name), UnconstrainedMPC):
                raise WorkbenchError(f"{name}: expected an UnconstrainedMPC, got "
                                     f"{type(getattr(self, name)).__name__}")
        if not _same_model(self.ctrl0.model, self.ctrl1.model):
            raise WorkbenchError("ctrl1: the two controllers must be designed on the same model")

    # ------------------------------------------------------------ shapes
    @property
    def model(self) -> DualModel:
        """The common dual model."""
        return self.ctrl0.model

    @property
    def P(self) -> tuple[int, ...]:
        """Prediction horizon per output of the setpoint layout (the longer of the two)."""
        return tuple(max(a, b) for a, b in zip(self.ctrl0.P, self.ctrl1.P, strict=True))

    @property
    def M(self) -> tuple[int, ...]:
        """Control horizon per input of the move layout (the longer of the two)."""
        return tuple(max(a, b) for a, b in zip(self.ctrl0.M, self.ctrl1.M, strict=True))

    @property
    def dK(self) -> np.ndarray:
        """``K^1 - K^0`` (``nu x nx``)."""
        return self.ctrl1.K - self.ctrl0.K

    def _rows(self, ctrl: UnconstrainedMPC) -> np.ndarray:
        return _block_index(ctrl.M, self.M)

    def _cols(self, ctrl: UnconstrainedMPC) -> np.ndarray:
        return _block_index(ctrl.P, self.P)

    def _padR(self, ctrl: UnconstrainedMPC) -> np.ndarray:
        R = np.zeros((self.model.nu, sum(self.P)))
        R[:, self._cols(ctrl)] = ctrl.R
        return R

    def _padA(self, ctrl: UnconstrainedMPC) -> np.ndarray:
        if ctrl.gamma_s > 0:
            raise WorkbenchError(
                "ctrl0: full move vectors need gamma_s = 0 (the steady-state part of A* is "
                "not kept by the design); the gains K, R of eq. 8.7 work for any gamma_s")
        A = np.zeros((sum(self.M), sum(self.P)))
        A[np.ix_(self._rows(ctrl), self._cols(ctrl))] = ctrl.A_star
        return A

    # -------------------------------------------------------- eq. 8.7
    def gain(self, alpha: float) -> np.ndarray:
        """``K^alpha = K^0 + alpha (K^1 - K^0)`` (eq. 8.7 with the sign corrected)."""
        a = real_number(alpha, "alpha")
        return self.ctrl0.K + a * self.dK

    def R(self, alpha: float) -> np.ndarray:
        """Setpoint gain ``R^alpha = R^0 + alpha (R^1 - R^0)`` (``nu x sum(P)``, padded)."""
        a = real_number(alpha, "alpha")
        R0, R1 = self._padR(self.ctrl0), self._padR(self.ctrl1)
        return R0 + a * (R1 - R0)

    def R_s(self, alpha: float) -> np.ndarray | None:
        """Steady-state setpoint gain (``nu x ny``) when either design has ``gamma_s > 0``."""
        a = real_number(alpha, "alpha")
        if self.ctrl0.R_s is None and self.ctrl1.R_s is None:
            return None
        z = np.zeros((self.model.nu, self.model.ny))
        R0 = z if self.ctrl0.R_s is None else self.ctrl0.R_s
        R1 = z if self.ctrl1.R_s is None else self.ctrl1.R_s
        return R0 + a * (R1 - R0)

    def A_star(self, alpha: float) -> np.ndarray:
        """``A*^alpha`` (``sum(M) x sum(P)``, padded): ``dU^alpha = A*^alpha (Y_sp - Phi_p X)``."""
        a = real_number(alpha, "alpha")
        A0, A1 = self._padA(self.ctrl0), self._padA(self.ctrl1)
        return A0 + a * (A1 - A0)

    @cached_property
    def Phi_p(self) -> np.ndarray:
        """Free-response selector of the longer prediction horizon (``sum(P) x nx``)."""
        return phi_p_matrix(self.model, list(self.P))

    def _ysp(self, Ysp) -> np.ndarray:
        Y = real_array(np.atleast_1d(Ysp), "Ysp", ndim_max=1).ravel()   # a scalar: one output
        if Y.size == self.model.ny and Y.size != sum(self.P):
            Y = np.repeat(Y, self.P)
        if Y.size != sum(self.P):
            raise WorkbenchError(f"Ysp: expected {sum(self.P)} setpoints (sum of P) or one per "
                                 f"output ({self.model.ny}), got {Y.size}")
        return Y

    def _x(self, X) -> np.ndarray:
        Xv = real_array(X, "X", ndim_max=1).ravel()
        if Xv.size != self.model.nx:
            raise WorkbenchError(f"X: expected {self.model.nx} states, got {Xv.size}")
        return Xv

    def moves(self, alpha: float, X, Ysp) -> np.ndarray:
        """``dU^alpha = dU^0 + alpha (dU^1 - dU^0)`` (eq. 8.6), full move vectors.

        Parameters
        ----------
        alpha : float
        X : array_like (nx,)
            State (estimate) ``X(k)``.
        Ysp : array_like (sum(P),) or (ny,)
            Setpoints over the longer prediction horizon (or one per output).

        Returns
        -------
        ndarray, shape (sum(M),)
            In the layout of the longer control horizon; the shorter design's
            moves are padded with zeros (class notes).  Needs ``gamma_s = 0``.
        """
        E = self._ysp(Ysp) - self.Phi_p @ self._x(X)
        return self.A_star(alpha) @ E

    def at(self, alpha: float) -> UnconstrainedMPC:
        """The alpha-controller at one alpha as a controller (:meth:`as_mpc`): its
        ``move`` is ``du(k) = -K^alpha X + R^alpha Y_sp (+ R_s^alpha y_sp(inf))`` (eq. 4.3)."""
        return self.as_mpc(alpha)

    def poles(self, alpha: float) -> PoleResult:
        """Exact poles of ``Phi - theta K^alpha`` (:func:`closed_loop_poles`), kept per alpha.

        The designs are fixed at construction, so the result for one value of alpha
        never changes; the claims ask for the same alpha (the ends, ``0.5``) several times.
        """
        a = real_number(alpha, "alpha")
        got = self._poles.get(a)
        if got is None:
            got = self._poles[a] = closed_loop_poles(self.model, self.gain(a))
        return got

    def loop_matrix(self, alpha: float) -> np.ndarray:
        """Nominal closed loop ``Phi - theta K^alpha`` (sec. 8.3.1)."""
        return self.model.Phi - self.model.theta @ self.gain(alpha)

    @cached_property
    def family(self):
        """The loop as an affine family in alpha, :class:`~workbench.base.affine.AffineLoop`.

        ``A(alpha) = (Phi - theta K^0) + alpha (-theta (K^1 - K^0))``; the fixed poles
        are the exact poles of the ``alpha = 0`` loop outside the part controllable
        from ``theta`` and observable from ``K^1 - K^0`` (route ``"fractional"``).
        """

        m = self.model
        A0 = self.loop_matrix(0.0)
        U, V = -m.theta, self.dK
        exact = self.poles(0.0).exact   # K^0 (+ 0 dK)
        T, fixed = affine_split(A0, exact, U, V, DEFAULT_TOL)
        A1 = U @ V
        return AffineLoop(
            A0=A0, A1=A1, fixed=sort_poles(fixed), T=T, B0=T.T @ A0 @ T, B1=T.T @ A1 @ T,
            U1=T.T @ U, V1=V @ T, route="fractional", Ts=m.Ts, tol=DEFAULT_TOL,
            marginal_tol=MARGINAL_TOL,
        )

    @cached_property
    def _layout(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``A``, ``lam``, ``gamma_y`` of :meth:`as_mpc` in the padded layout (alpha-free)."""
        big = self.ctrl1 if sum(self.ctrl1.M) >= sum(self.ctrl0.M) else self.ctrl0
        A = dynamic_matrix(self.model.step(max(self.P)), list(self.P), list(self.M))
        lam = np.zeros(sum(self.M))
        lam[self._rows(big)] = big.lam
        gy = np.ones(sum(self.P))
        gy[self._cols(big)] = big.gamma_y
        for v in (A, lam, gy):
            v.setflags(write=False)
        return A, lam, gy

    def as_mpc(self, alpha: float) -> UnconstrainedMPC:
        """The alpha-controller as an :class:`UnconstrainedMPC` for loop analyses.

        ``K``, ``R``, ``R_s`` are those of eq. 8.7 and ``A_star`` that of eq. 8.6
        (``gamma_s = 0``; otherwise the longer design's, with a warning in
        ``solve``); ``P``, ``M``, ``A``, ``Phi_p`` are in the padded layout and
        ``lam``, ``gamma_y`` are the longer-horizon design's -- they describe
        the layout, not an optimisation problem the alpha-controller solves.
        ``solve`` is ``"fractional"``.
        """
        a = real_number(alpha, "alpha")
        big = self.ctrl1 if sum(self.ctrl1.M) >= sum(self.ctrl0.M) else self.ctrl0
        try:
            A_star = self.A_star(a)
            solve = "fractional"
        except WorkbenchError:
            A_star = big.A_star
            solve = "fractional (A_star of the longer design: gamma_s > 0)"
        A, lam, gy = self._layout
        return UnconstrainedMPC(
            model=self.model, P=self.P, M=self.M, lam=lam, gamma_y=gy, gamma_s=big.gamma_s,
            A=A, Phi_p=self.Phi_p, A_star=A_star, K=self.gain(a), R=self.R(a), R_s=self.R_s(a),
            solve=solve, rcond=None, rank=sum(self.M),
        )


def fractional(model: DualModel, P, m, n=None, lam=0.0, *, design=None, **kw
               ) -> FractionalMPC:
    """The fractional-horizon controller ``M = m + alpha (n - m)`` (sec. 8.2.2).

    Parameters
    ----------
    model : DualModel
    P : int or sequence of int
        Prediction horizon (shared by both designs).
    m : int or sequence of int
        Control horizon at ``alpha = 0``.
    n : int or sequence of int, optional
        Control horizon at ``alpha = 1`` (default ``m + 1``: eq. 8.6); ``n > m``
        per input.
    lam : float or sequence
        Move weight, the same for both designs.
    design : callable, optional
        Builds the two designs, called as :func:`workbench.design.mpc`
        (default); a caller that solves many overlapping pairs passes a memo of it.
    **kw
        Passed to :func:`workbench.design.mpc` (``gamma_y``, ``solve`` ..).

    Examples
    --------
    ``M = 1 + alpha`` for ``2 e^-s / (5 s + 1)`` (``Ts = 1``): ``alpha = 0`` is the
    one-move design, ``alpha = 1`` the (here deadbeat) two-move one.

    >>> import numpy as np, workbench as wb
    >>> plant = wb.tf([2.0], [5.0, 1.0], delay=1.0, Ts=1.0)
    >>> model = wb.DualModel.from_plant(plant, n=6, slow="exact")
    >>> fr = wb.fractional(model, P=8, m=1)
    >>> fr.label, fr.ctrl0.M, fr.ctrl1.M
    ('M = 1 + alpha', (1,), (2,))
    >>> [round(fr.poles(a).spectral_radius, 4) for a in (0.0, 0.5, 1.0)]
    [0.6901, 0.345, 0.0]
    >>> bool(np.allclose(fr.gain(0.5), (fr.ctrl0.K + fr.ctrl1.K) / 2))     # eq. 8.7
    True
    """
    ms = horizons(m, model.nu, "m")
    ns = [v + 1 for v in ms] if n is None else horizons(n, model.nu, "n")
    if any(b <= a for a, b in zip(ms, ns, strict=True)):
        raise WorkbenchError(f"n: expected n > m per input, got m = {ms}, n = {ns}")
    make = unconstrained if design is None else design
    c0 = make(model, P, ms, lam, **kw)
    c1 = make(model, P, ns, lam, **kw)
    mm = ms[0] if len(ms) == 1 else ms
    nn = ns[0] if len(ns) == 1 else ns
    label = f"M = {mm} + alpha" if n is None else f"M = {mm} + alpha ({nn} - {mm})"
    return FractionalMPC(c0, c1, label=label)


def between(ctrl0: UnconstrainedMPC, ctrl1: UnconstrainedMPC) -> FractionalMPC:
    """The alpha-controller between any two designs on the same model (sec. 8.5.2).

    Examples
    --------
    Between a cautious (``lam = 1``) and an aggressive (``lam = 0``) design for
    ``2 e^-s / (5 s + 1)`` (``Ts = 1``); the first move from rest is affine in alpha
    (eq. 8.6):

    >>> import numpy as np, workbench as wb
    >>> model = wb.DualModel.from_plant(wb.tf([2.0], [5.0, 1.0], delay=1.0, Ts=1.0),
    ...                                 n=6, slow="exact")
    >>> fr = wb.between(wb.unconstrained(model, P=8, M=2, lam=1.0),
    ...                 wb.unconstrained(model, P=8, M=2, lam=0.0))
    >>> fr.label
    'between two designs'
    >>> x0 = np.zeros(model.nx)
    >>> [round(float(fr.at(a).move(x0, 0.0, 1.0).du[0]), 4) for a in (0.0, 0.5, 1.0)]
    [0.6521, 1.7052, 2.7583]
    >>> fr.poles(0.5).verdict
    'stable'
    """
    return FractionalMPC(ctrl0, ctrl1, label="between two designs")


