"""DMEKF: the extended Kalman filter on the augmented dual model (thesis ch. 3, eqs. 3.1-3.8).

Model (absolute-input dual model, eq. 2.16, with ``m = n + 1`` prediction states)::

    X(k) = Phi(r) X(k-1) + theta(h) u(k-1),     y(k) = H X(k) + v(k)
    Phi(r): upper shift, last row [.., r_2, r_1]  (A2 = 1 - r_1 q^-1 - .. - r_nr q^-nr)
    theta(h) = [h_1 .. h_{n+1}]^T,  H = [1 0 .. 0]

The unknown parameters ``Theta = [h_1 .. h_{n+1}, r_1 .. r_nr]`` follow the
random walk of eq. 3.2 and are appended to the state (eq. 3.3)::

    Z = [X; Theta],   Z(k+1) = f(Z(k), u(k)) = [Phi(r) X + theta(h) u; Theta]
    df/dZ = [[Phi, M(Theta, X, u)], [0, I]]             (eq. 3.4)
    M = d/dTheta [Phi(Theta) X + theta(Theta) u] = [u I_(n+1) | x_(n+2-i) e_(n+1), i = 1..nr]

``M`` (and ``Phi`` as ``dg/dX``) are produced by CasADi's symbolic
differentiation (``casadi.jacobian`` on ``casadi.SX``), never written by hand.
The CasADi functions are built once per ``(n, nr)`` (:func:`functions`, cached);
a whole record is filtered by one call of a ``Function.mapaccum`` of the
per-sample step (cached per record length), or, with ``engine="loop"``, by one
call of the same step function per sample.

Two forms of the EKF are implemented (``form=``):

``"predictor"`` -- the form the thesis prints (sec. 3.5.1, eqs. 3.5-3.8, Ljung 1979's
two-step predictor, with ``Q^c = 0``, ``gamma = I``).  For ``k = 0 .. N-1``, with
``C = [H, 0]`` and ``F_k = df/dZ = [[Phi_k, M_k], [0, I]]`` evaluated at the
*prediction* ``Z(k|k-1) = [X^(k); Theta^(k)]``::

    e(k) = y(k) - H X^(k),                 S_k = H P_1,k H^T + R
    [K_k; L_k] = F_k P_k C^T / S_k         (K_k = [Phi_k P_1 H^T + M_k P_2^T H^T] / S_k,
                                            L_k = P_2^T H^T / S_k)
    X^(k+1) = Phi_k X^(k) + theta_k u(k) + K_k e(k)                          (3.5)
    Theta^(k+1) = Theta^(k) + L_k e(k)                                       (3.6)
    P_(k+1) = F_k P_k F_k^T - [K; L] S_k [K; L]^T + Q

  i.e. the printed P_1, P_2, P_3 recursions (the OCR's ``P_3,k+1 = Phi_k P_3,k - L S L^T``
  reads ``P_3,k - L S L^T``: the parameter block of ``F`` is ``I``; eq. 3.6's
  ``H Theta^(k)`` is ``H X^(k)``, the same innovation as eq. 3.5).  The estimate after
  sample ``k`` is the prediction ``Z(k+1|k)``.

``"filter"`` -- the measurement-update / time-update form (the default of the library,
kept as a second reading; the Jacobian is evaluated at the *filtered* ``Z(k|k)``)::

    e(k) = y(k) - C Z(k|k-1),      S(k) = C P(k|k-1) C^T + R
    K = P(k|k-1) C^T / S,          Z(k|k) = Z(k|k-1) + K e(k)
    P(k|k) = (I - K C) P (I - K C)^T + K R K^T          (Joseph form; or (I - K C) P)
    Z(k+1|k) = f(Z(k|k), u(k)),    P(k+1|k) = F P(k|k) F^T + Q,   F = df/dZ at Z(k|k)

For a model linear in ``Z`` the two coincide; the dual model is bilinear (``theta(h) u``,
``r x``), so they differ by where ``F`` and ``f`` are evaluated.

Optional stability projection (Ljung & Soederstroem's standard safeguard for
recursive prediction-error / EKF parameter estimators): when the measurement
update would move the slow model ``A2`` outside ``|z| < r_max``, the parameter
part of the update is discarded (``Theta(k|k) = Theta(k|k-1)``; in the predictor
form ``Theta^(k+1) = Theta^(k)``); the state part and the covariance are updated as
usual.  :attr:`DMEKFResult.projected` records
the samples where this happened.

Initialisation (sec. 3.5.1, Fig. 3.1): ``X(0) = y(0) 1``, ``h(0) = 0``,
``r(0) = r0`` and ``P0 = diag(p_X I, p_h I, p_r I) Var(y)``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import lru_cache

import casadi as ca
import numpy as np
import scipy.stats

from workbench.base import checks
from workbench.base.errors import WorkbenchError
from workbench.identification.arx import io_signals
from workbench.model.dualmodel import DualModel

__all__ = [
    "FORMS",
    "Tuning",
    "DMEKFFunctions",
    "DMEKFResult",
    "functions",
    "dmekf",
    "model_step",
]


#: The EKF forms of :func:`dmekf` (module docstring): the thesis's printed predictor form
#: (eqs. 3.5-3.8) and the filter form.
FORMS = ("filter", "predictor")


# ----------------------------------------------------------------------------------------
# CasADi functions (built once per (n, nr))
# ----------------------------------------------------------------------------------------


def _stable_region(r, rmax):
    """1 if ``A2 = 1 - r_1 q^-1 - ..`` has all roots in ``|z| < rmax`` (nr <= 2), else 0."""
    nr = r.shape[0]
    if nr == 1:
        return ca.fabs(r[0]) < rmax
    if nr == 2:
        # z^2 - r1 z - r2, roots scaled by rmax: Schur-Cohn triangle |c2| < 1, |c1| < 1 + c2
        c1 = -r[0] / rmax
        c2 = -r[1] / rmax**2
        return ca.logic_and(ca.fabs(c2) < 1, ca.fabs(c1) < 1 + c2)
    return ca.SX(1)  # not available for nr > 2 (dmekf refuses project=True then)


_STEP_IN = ["Z", "P", "u", "y", "q", "R", "project", "r_max"]
_STEP_OUT = ["Znext", "Pnext", "e", "S", "Zpost", "Pdiag", "projected"]


def _step_pair(name: str, full_name: str, ins, outs: list, P_post) -> tuple:
    """The step Function and its ``full`` twin (which also returns ``P(k|k)``)."""
    ins = list(ins)
    return (ca.Function(name, ins, outs, _STEP_IN, _STEP_OUT),
            ca.Function(full_name, ins, outs + [P_post], _STEP_IN, _STEP_OUT + ["Ppost"]))


class DMEKFFunctions:
    """The CasADi functions of the augmented dual model of order ``n`` with ``nr`` slow terms.

    Built once per ``(n, nr)`` by :func:`functions` and reused for every record.

    Attributes
    ----------
    n, nr : int
        Dual-model order (``n + 1`` states) and number of AR coefficients ``r``.
    m, dim : int
        ``n + 1`` and the augmented dimension ``2 (n + 1) + nr``.
    g : casadi.Function
        ``(X, Theta, u) -> Phi(r) X + theta(h) u`` (the dual-model update, eq. 2.16).
    M : casadi.Function
        ``(X, Theta, u) -> M``, shape ``(n + 1, n + 1 + nr)``: ``dg/dTheta`` (eq. 3.4),
        generated by ``casadi.jacobian``.
    f : casadi.Function
        ``(Z, u) -> Z+``, the augmented state update (eq. 3.3).
    F : casadi.Function
        ``(Z, u) -> df/dZ = [[Phi, M], [0, I]]`` (eq. 3.4).
    """

    def __init__(self, n: int, nr: int = 1) -> None:
        n = checks.integer(n, "n", 0)
        nr = checks.integer(nr, "nr", 1)
        if nr > n + 1:
            raise WorkbenchError(f"nr: at most n + 1 = {n + 1} slow coefficients, got {nr}")
        self.n, self.nr = n, nr
        m = self.m = n + 1
        dim = self.dim = 2 * m + nr
        X = ca.SX.sym("X", m)
        Th = ca.SX.sym("Theta", m + nr)
        u = ca.SX.sym("u")
        h, r = Th[:m], Th[m:]
        last = ca.SX(0)
        for i in range(nr):  # x_{n+1}(k) = sum_i r_i x_{n+2-i}(k-1) + h_{n+1} u(k-1)
            last = last + r[i] * X[m - 1 - i]
        g = ca.vertcat(X[1:], last) + h * u
        self.g = ca.Function("g", [X, Th, u], [g], ["X", "Theta", "u"], ["Xnext"])
        self.M = ca.Function("M", [X, Th, u], [ca.jacobian(g, Th)], ["X", "Theta", "u"], ["M"])
        Phi = ca.Function("Phi", [X, Th, u], [ca.jacobian(g, X)])
        Z = ca.SX.sym("Z", dim)
        fz = ca.vertcat(self.g(Z[:m], Z[m:], u), Z[m:])
        self.f = ca.Function("f", [Z, u], [fz], ["Z", "u"], ["Znext"])
        Fz = ca.vertcat(
            ca.horzcat(Phi(Z[:m], Z[m:], u), self.M(Z[:m], Z[m:], u)),
            ca.horzcat(ca.SX(m + nr, m), ca.SX.eye(m + nr)),
        )
        self.F = ca.Function("F", [Z, u], [Fz], ["Z", "u"], ["F"])
        self._steps: dict[bool, tuple[ca.Function, ca.Function]] = {}
        self._pred: tuple[ca.Function, ca.Function] | None = None
        self._accum: dict[tuple[int, bool, str], ca.Function] = {}
        self._stepresp: dict[int, ca.Function] = {}

    def _step_symbols(self) -> tuple:
        """The inputs of both step forms: ``Z, P, u, y, q, R, project, r_max`` (CasADi SX)."""
        dim = self.dim
        return (ca.SX.sym("Z", dim), ca.SX.sym("P", dim, dim), ca.SX.sym("u"), ca.SX.sym("y"),
                ca.SX.sym("q", dim), ca.SX.sym("R"), ca.SX.sym("project"), ca.SX.sym("r_max"))

    def step(self, joseph: bool = True, full: bool = False) -> ca.Function:
        """One filter step (cached per covariance form).

        ``(Z, P, u, y, q, R, project, r_max) -> (Z+, P+, e, S, Z_post, diag P_post,
        projected[, P_post])`` with ``Z, P`` the prediction ``Z(k|k-1), P(k|k-1)``,
        ``q`` the diagonal of ``Q``, ``project`` 0 or 1; ``full=True`` adds ``P(k|k)``.
        """
        joseph = bool(joseph)
        if joseph not in self._steps:
            m = self.m
            ins = Z, P, u, y, q, R, proj, rmax = self._step_symbols()
            dim = self.dim
            e = y - Z[0]
            S = P[0, 0] + R
            K = P[:, 0] / S
            Zu = Z + K * e
            keep = proj * (1 - _stable_region(Zu[2 * m:], rmax))
            Zp = ca.vertcat(Zu[:m], keep * Z[m:] + (1 - keep) * Zu[m:])
            C = ca.SX(1, dim)
            C[0, 0] = 1
            IKC = ca.SX.eye(dim) - ca.mtimes(K, C)
            if joseph:
                Pp = ca.mtimes([IKC, P, IKC.T]) + R * ca.mtimes(K, K.T)
            else:
                Pp = ca.mtimes(IKC, P)
            Fk = self.F(Zp, u)
            Zn = self.f(Zp, u)
            Pn = ca.mtimes([Fk, Pp, Fk.T]) + ca.diag(q)
            tag = "joseph" if joseph else "standard"
            self._steps[joseph] = _step_pair(f"dmekf_step_{tag}", f"dmekf_step_full_{tag}",
                                             ins, [Zn, Pn, e, S, Zp, ca.diag(Pp), keep], Pp)
        return self._steps[joseph][1 if full else 0]

    def predictor_step(self, full: bool = False) -> ca.Function:
        """One step of the printed two-step predictor form (eqs. 3.5-3.8; module docstring).

        Same signature as :meth:`step`: ``(Z, P, u, y, q, R, project, r_max) -> (Z+, P+,
        e, S, Z+, diag P+, projected[, P+])`` with ``Z, P = Z(k|k-1), P(k|k-1)`` and
        ``Z+ = Z(k+1|k)``, the estimate after sample ``k``.
        """
        if self._pred is None:
            m = self.m
            ins = Z, P, u, y, q, R, proj, rmax = self._step_symbols()
            e = y - Z[0]
            S = P[0, 0] + R
            Fk = self.F(Z, u)                       # Phi_k, M_k at the prediction
            G = ca.mtimes(Fk, P[:, 0]) / S          # [K_k; L_k]
            Zu = self.f(Z, u) + G * e               # eqs. 3.5, 3.6
            keep = proj * (1 - _stable_region(Zu[2 * m:], rmax))
            Zn = ca.vertcat(Zu[:m], keep * Z[m:] + (1 - keep) * Zu[m:])
            Pn = ca.mtimes([Fk, P, Fk.T]) - S * ca.mtimes(G, G.T) + ca.diag(q)
            Pn = 0.5 * (Pn + Pn.T)
            self._pred = _step_pair("dmekf_predictor_step", "dmekf_predictor_step_full",
                                    ins, [Zn, Pn, e, S, Zn, ca.diag(Pn), keep], Pn)
        return self._pred[1 if full else 0]

    def _form_step(self, form: str, joseph: bool, full: bool = False) -> ca.Function:
        return self.predictor_step(full) if form == "predictor" else self.step(joseph, full)

    def accum(self, N: int, joseph: bool = True, form: str = "filter") -> ca.Function:
        """The whole record in one call: ``step(joseph).mapaccum`` over ``N`` samples (cached).

        Inputs ``(Z0, P0, u, y, q, R, project, r_max)`` with the per-sample ones as
        rows of ``N`` columns (``q``: ``dim x N``).  Outputs: ``Z(k+1|k)`` for every
        ``k`` (``dim x N``), ``P(N-1|N-2)`` (the prediction covariance of the last
        sample, ``dim x dim``), then ``e, S, Z(k|k), diag P(k|k), projected`` per sample.
        Only the last prediction covariance leaves CasADi, not all ``N`` of them.
        """
        N = int(N)
        key = (N, bool(joseph), form)
        if key not in self._accum:
            dim = self.dim
            base = self._form_step(form, joseph).mapaccum(f"dmekf_{form}_{N}", N, [0, 1],
                                                          [0, 1])
            shapes = [(dim, 1), (dim, dim), (1, N), (1, N), (dim, N), (1, N), (1, N), (1, N)]
            ins = [ca.MX.sym(f"in{i}", *s) for i, s in enumerate(shapes)]
            Zn, Pn, *rest = base(*ins)
            P_last = ins[1] if N == 1 else Pn[:, (N - 2) * dim:(N - 1) * dim]
            self._accum[key] = ca.Function(f"dmekf_record_{form}_{N}", ins,
                                           [Zn, P_last, *rest])
        return self._accum[key]

    def step_response(self, N: int) -> ca.Function:
        """``Theta -> (S_1..S_N, dS/dTheta)`` of the dual model (CasADi, cached per ``N``)."""
        if N not in self._stepresp:
            m, nr = self.m, self.nr
            Th = ca.SX.sym("Theta", m + nr)
            X = Th[:m]  # the state one sample after a unit pulse: theta(h)
            imp = []
            for _ in range(N):
                imp.append(X[0])
                X = self.g(X, Th, 0)
            S = ca.cumsum(ca.vertcat(*imp))
            self._stepresp[N] = ca.Function("step_response", [Th], [S, ca.jacobian(S, Th)])
        return self._stepresp[N]


@lru_cache(maxsize=64)
def functions(n: int, nr: int = 1) -> DMEKFFunctions:
    """The CasADi functions for ``(n, nr)``, built on first use and cached."""
    return DMEKFFunctions(n, nr)


# ----------------------------------------------------------------------------------------
# Filter
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Tuning:
    """DMEKF tuning (sec. 3.5.1).

    The defaults are a neutral starting point for a record nothing is known about,
    every scale relative to the output's variance: a unit prior on the states (they
    start at ``y(0)``, ``X0 = "y0"``), a diffuse prior (``100 Var(y)``) on the impulse
    and slow-model coefficients, a first guess ``r_1(0) = 0.6`` of the slow pole safely
    inside the unit circle, a measurement noise of ``1e-3 Var(y)`` (noise-free data),
    no process noise, the Joseph update and no projection.  Set ``R`` to the noise
    variance for noisy data.  (The thesis's own setting of Fig. 3.1 is
    ``studies.cases.THESIS_TUNING``.)

    Attributes
    ----------
    P0 : tuple of float
        ``(p_X, p_h, p_r)``: ``P0 = diag(p_X I_(n+1), p_h I_(n+1), p_r I_nr) Var(y)``
        (thesis: ``(1, 100, 100)``).
    r0 : float or tuple of float
        Initial slow coefficients ``r(0)`` (scalar: ``r_1(0)``, the rest 0; thesis 0.6).
    R : float or None
        Measurement-noise variance ``Q^v`` (output units squared).  ``None`` takes
        ``R_rel * Var(y)``.  The honest setting for noisy data is the noise variance.
    R_rel : float
        Used when ``R`` is ``None`` (noise-free data: a stand-in for the output error
        left by the approximate slow model).
    Q_X, Q_h, Q_r : float
        Diagonal process-noise variances added per sample to the state, impulse
        and AR blocks (absolute units; eq. 3.2's ``w(k)`` for the parameters).
    joseph : bool
        Joseph-form covariance update (keeps ``P`` symmetric positive semi-definite).
    project : bool
        Stability projection of the slow-model update (see the module docstring).
    r_max : float
        Radius of the projection region (``|z| < r_max``).
    X0 : str
        ``"y0"`` (``X(0) = y(0) 1``, the thesis's choice) or ``"zero"``.
    """

    P0: tuple[float, float, float] = (1.0, 100.0, 100.0)
    r0: float | tuple[float, ...] = 0.6
    R: float | None = None
    R_rel: float = 1e-3
    Q_X: float = 0.0
    Q_h: float = 0.0
    Q_r: float = 0.0
    joseph: bool = True
    project: bool = False
    r_max: float = 1.0
    X0: str = "y0"

    def __post_init__(self) -> None:
        if not isinstance(self.P0, (tuple, list)) or len(self.P0) != 3:
            raise WorkbenchError(f"P0: expected three weights (p_X, p_h, p_r), got {self.P0!r}")
        for i, w in enumerate(self.P0):
            checks.real(w, f"P0[{i}]", lo=0.0, open_lo=True)
        if self.R is not None:
            checks.real(self.R, "R", lo=0.0, open_lo=True)
        checks.real(self.R_rel, "R_rel", lo=0.0, open_lo=True)
        for name in ("Q_X", "Q_h", "Q_r"):
            checks.real(getattr(self, name), name, lo=0.0)
        checks.real(self.r_max, "r_max", lo=0.0, open_lo=True)
        r0 = np.atleast_1d(np.asarray(self.r0, dtype=float))
        if r0.ndim != 1 or r0.size == 0 or not np.all(np.isfinite(r0)):
            raise WorkbenchError(f"r0: expected finite initial AR coefficient(s), got {self.r0!r}")
        checks.choice(self.X0, "X0", ("y0", "zero"))

    def as_dict(self) -> dict:
        """Plain dict (for a report's params)."""
        return asdict(self)


@dataclass(frozen=True, eq=False)
class DMEKFResult:
    """Output of :func:`dmekf`.

    Attributes
    ----------
    n, nr : int
    Theta : ndarray, shape (n + 1 + nr,)
        Final estimate ``[h_1 .. h_{n+1}, r_1 .. r_nr]`` (after the last sample).
    P : ndarray, shape (dim, dim)
        Final covariance of ``Z``: ``P(N-1|N-1)`` (filter form) or ``P(N|N-1)``
        (predictor form).
    Z : ndarray, shape (N, dim)
        The estimate after sample ``k``: ``Z(k|k)`` (filter form) or ``Z(k+1|k)``
        (predictor form, eqs. 3.5-3.6).
    Z_prior : ndarray, shape (N, dim)
        Predictions ``Z(k|k-1)`` (``Z_prior[0]`` is the initial guess).
    P_diag : ndarray, shape (N, dim)
        Diagonal of the covariance of ``Z[k]``.
    e, S : ndarray, shape (N,)
        Innovations ``y(k) - H X(k|k-1)`` and their predicted variances.
    var_y : float
        ``Var(y)`` of the record (scales ``P0``).
    R : float
        Measurement-noise variance used.
    tuning : Tuning
    projected : ndarray of bool, shape (N,)
        Samples whose parameter update the stability projection discarded.
    form : str
        ``"filter"`` or ``"predictor"`` (:data:`FORMS`).
    """

    n: int
    nr: int
    Theta: np.ndarray
    P: np.ndarray
    Z: np.ndarray
    Z_prior: np.ndarray
    P_diag: np.ndarray
    e: np.ndarray
    S: np.ndarray
    var_y: float
    R: float
    tuning: Tuning
    projected: np.ndarray
    _fun: DMEKFFunctions = field(repr=False)
    form: str = "filter"

    @property
    def h(self) -> np.ndarray:
        """Estimated impulse coefficients ``h_1 .. h_{n+1}``."""
        return self.Theta[: self.n + 1]

    @property
    def r(self) -> np.ndarray:
        """Estimated AR coefficients ``r_1 .. r_nr``."""
        return self.Theta[self.n + 1:]

    @property
    def X(self) -> np.ndarray:
        """Filtered state trajectory ``X(k|k)``, shape ``(N, n + 1)``."""
        return self.Z[:, : self.n + 1]

    @property
    def Theta_path(self) -> np.ndarray:
        """Parameter trajectory ``Theta(k|k)``, shape ``(N, n + 1 + nr)``."""
        return self.Z[:, self.n + 1:]

    @property
    def finite(self) -> bool:
        """Whether every estimate and the final covariance are finite (no divergence)."""
        return bool(np.all(np.isfinite(self.Z)) and np.all(np.isfinite(self.P)))

    def residual(self, skip: int = 0) -> float:
        """Sum of squared innovations ``sum_{k >= skip} [y(k) - H X(k|k-1)]^2`` (sec. 3.5.3).

        ``inf`` when the filter diverged.
        """
        skip = checks.integer(skip, "skip", 0)
        e = self.e[skip:]
        if not np.all(np.isfinite(e)) or np.max(np.abs(e), initial=0.0) > 1e150:
            return float("inf")
        return float(np.sum(e**2))

    def model(self) -> DualModel:
        """The estimated absolute-input dual model (eq. 2.16)."""
        return DualModel.from_step(np.cumsum(self.h), self.n, self.r, form="absolute")

    def step(self, N: int) -> np.ndarray:
        """Implied step coefficients ``S_1 .. S_N`` (``h``, then the AR tail)."""
        return model_step(self.Theta, self.n, self.nr, N)

    def interval(self, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """Two-sided ``level`` interval of ``Theta`` from the final ``P`` (sec. 3.5.2).

        ``Theta_i -+ z sqrt(P_ii)`` with ``z`` the normal quantile (1.96 for 95 %).
        Returns ``(lower, upper)``, each of shape ``(n + 1 + nr,)``.
        """
        z = _z(level)
        sd = np.sqrt(np.clip(np.diag(self.P)[self.n + 1:], 0.0, None))
        return self.Theta - z * sd, self.Theta + z * sd

    def step_interval(self, N: int, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """Band of the step response, linearised: ``diag(J P_Theta J^T)`` (delta method).

        ``J = dS/dTheta`` is generated by CasADi.  Returns ``(lower, upper)``, shape ``(N,)``.
        """
        N = checks.integer(N, "N", 1)
        S, J = self._fun.step_response(N)(self.Theta)
        S, J = np.array(S).ravel(), np.array(J)
        m = self.n + 1
        sd = np.sqrt(np.clip(np.einsum("ij,jk,ik->i", J, self.P[m:, m:], J), 0.0, None))
        z = _z(level)
        return S - z * sd, S + z * sd


def _z(level: float) -> float:
    """The two-sided normal quantile of a confidence ``level`` in (0, 1)."""
    level = checks.real(level, "level", lo=0.0, hi=1.0, open_lo=True, open_hi=True)
    return float(scipy.stats.norm.ppf(0.5 + level / 2))


def model_step(Theta, n: int, nr: int, N: int) -> np.ndarray:
    """Step coefficients ``S_1 .. S_N`` of the absolute-form dual model (eq. 2.16).

    The impulse response is ``h_1 .. h_{n+1}`` followed by the AR tail
    ``h_j = sum_i r_i h_{j-i}`` (``j > n + 1``); the step response is its cumulative sum.

    Parameters
    ----------
    Theta : array_like, shape (n + 1 + nr,)
        ``[h_1 .. h_{n+1}, r_1 .. r_nr]``.
    n, nr : int
    N : int

    Returns
    -------
    ndarray, shape (N,)
    """
    Theta = np.asarray(Theta, dtype=float).ravel()
    n, nr, N = checks.integer(n, "n", 0), checks.integer(nr, "nr", 1), checks.integer(N, "N", 1)
    if Theta.size != n + 1 + nr:
        raise WorkbenchError(f"Theta: expected {n + 1 + nr} parameters, got {Theta.size}")
    h, r = Theta[: n + 1], Theta[n + 1:]
    imp = np.concatenate([h, np.zeros(max(0, N - n - 1))])
    for j in range(n + 1, N):
        imp[j] = sum(r[i] * imp[j - 1 - i] for i in range(nr))
    return np.cumsum(imp[:N])


def dmekf(
    u,
    y,
    n: int,
    *,
    nr: int = 1,
    tuning: Tuning | None = None,
    engine: str = "mapaccum",
    form: str = "filter",
) -> DMEKFResult:
    """Estimate the absolute-input dual model of order ``n`` from ``(u, y)`` (DMEKF, sec. 3.5).

    Parameters
    ----------
    u, y : array_like, shape (N,)
        Input ``u(0..N-1)`` (held over each sample) and measured output; ``y(k)``
        depends on ``u`` up to ``k - 1``.
    n : int
        Dual-model order (``n + 1`` prediction states, ``n + 1`` impulse coefficients).
    nr : int
        Number of AR coefficients of the slow model (sec. 3.6 uses 1).
    tuning : Tuning, optional
        Initial covariance, noise variances, covariance form, projection
        (default: the neutral ``Tuning()``, see :class:`Tuning`).
    engine : {"mapaccum", "loop"}
        One CasADi ``mapaccum`` call for the whole record, or one CasADi call per
        sample (the same step function; kept as a reference).
    form : {"filter", "predictor"}
        The filter (measurement / time update) form, or the two-step predictor form
        the thesis prints (eqs. 3.5-3.8); module docstring.  ``tuning.joseph`` applies
        to the filter form only.

    Returns
    -------
    DMEKFResult
        A diverged run (non-finite estimates) is returned as it is: check
        :attr:`DMEKFResult.finite`.

    Examples
    --------
    >>> from workbench.identification import prbs, simulate_io
    >>> from workbench.model.plants import dtf
    >>> d = simulate_io(dtf([0.0, 0.5], [1.0, -0.5]), prbs(200, seed=0, hold=3))
    >>> res = dmekf(d.u, d.y, 6)                           # the neutral Tuning()
    >>> res.finite, res.step(4).round(3)                   # true: 0.5, 0.75, 0.875, 0.9375
    (True, array([0.5  , 0.75 , 0.875, 0.937]))
    """
    u, y = io_signals(u, y)
    n = checks.integer(n, "n", 0)
    nr = checks.integer(nr, "nr", 1)
    tuning = Tuning() if tuning is None else tuning
    if not isinstance(tuning, Tuning):
        raise WorkbenchError(f"tuning: expected a dmekf.Tuning, got {type(tuning).__name__}")
    checks.choice(engine, "engine", ("mapaccum", "loop"))
    checks.choice(form, "form", FORMS)
    if tuning.project and nr > 2:
        raise WorkbenchError("tuning.project: the stability projection is implemented for nr <= 2")
    fun = functions(n, nr)
    m, dim, N = fun.m, fun.dim, u.size
    var_y = float(np.var(y))
    if var_y <= 0:
        raise WorkbenchError("y: the output record is constant (Var(y) = 0); nothing to identify")
    r0 = np.atleast_1d(np.asarray(tuning.r0, dtype=float)).ravel()
    if r0.size == 1 and nr > 1:
        r0 = np.concatenate([r0, np.zeros(nr - 1)])
    if r0.size != nr:
        raise WorkbenchError(f"tuning.r0: expected 1 or {nr} values, got {r0.size}")
    Z0 = np.zeros(dim)
    if tuning.X0 == "y0":
        Z0[:m] = y[0]
    Z0[2 * m:] = r0
    pX, ph, pr = tuning.P0
    P0 = np.diag(np.concatenate([np.full(m, pX), np.full(m, ph), np.full(nr, pr)])) * var_y
    R = float(tuning.R) if tuning.R is not None else tuning.R_rel * var_y
    q = np.concatenate([np.full(m, tuning.Q_X), np.full(m, tuning.Q_h), np.full(nr, tuning.Q_r)])
    proj, rmax = (1.0 if tuning.project else 0.0), tuning.r_max
    step = fun._form_step(form, tuning.joseph)

    with np.errstate(all="ignore"):
        if engine == "mapaccum":
            ones = np.ones((1, N))
            Zn, P_last, e, S, Zp, Pd, kept = fun.accum(N, tuning.joseph, form)(
                Z0, P0, u[None, :], y[None, :], np.tile(q[:, None], N), R * ones, proj * ones,
                rmax * ones)
            Zn, P_last = np.array(Zn), np.array(P_last)
            Z_prior = np.vstack([Z0, Zn[:, :-1].T])
            Zpost, Ppost = np.array(Zp).T, np.array(Pd).T
            e, S = np.array(e).ravel(), np.array(S).ravel()
            projected = np.array(kept).ravel() > 0.5
        else:
            Z, P = Z0, P0
            Z_prior = np.zeros((N, dim))
            Zpost = np.zeros((N, dim))
            Ppost = np.zeros((N, dim))
            e, S = np.zeros(N), np.zeros(N)
            projected = np.zeros(N, dtype=bool)
            P_last = P0
            for k in range(N):
                Z_prior[k], P_last = Z, P
                out = step(Z, P, u[k], y[k], q, R, proj, rmax)
                Z, P = np.array(out[0]).ravel(), np.array(out[1])
                e[k], S[k] = float(out[2]), float(out[3])
                Zpost[k], Ppost[k] = np.array(out[4]).ravel(), np.array(out[5]).ravel()
                projected[k] = float(out[6]) > 0.5
        # full posterior covariance after the last sample
        last = fun._form_step(form, tuning.joseph, full=True)(Z_prior[-1], P_last, u[-1],
                                                               y[-1], q, R, proj, rmax)
        P_final = np.array(last[7])
        P_final = 0.5 * (P_final + P_final.T)
    return DMEKFResult(
        n=n, nr=nr, Theta=Zpost[-1, m:].copy(), P=P_final, Z=Zpost, Z_prior=Z_prior,
        P_diag=Ppost, e=e, S=S, var_y=var_y, R=R, tuning=tuning, projected=projected,
        _fun=fun, form=form,
    )
