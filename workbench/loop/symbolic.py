"""The closed loop as one symbolic object: true plant + observer + linear MPC in CasADi.

:func:`build_loop` writes one sample ``z(k+1) = F(z(k), ext(k); q)`` of the loop as a
CasADi ``SX`` function, with the mismatch parameters ``q`` as symbols:

* ``dk``: relative gain error ``Delta k`` of the true plant (0 = nominal; the true step
  response is ``(1 + Delta k)`` times the nominal one, sec. 6.2.3);
* ``lam``: the move weight of an :class:`~workbench.design.mpc.UnconstrainedMPC`
  with one ``lam`` for every move, ``gamma_s = 0`` and ``solve="exact"``:
  ``K(lam) = C (A^T Gamma_y A + lam I)^-1 A^T Gamma_y Phi_p`` (eq. 4.4) by ``casadi.solve``
  (nominal: the design's ``lam``).  The normal equations are not the design's QR, so
  ``K(lam_0)`` equals ``ctrl.K`` only to :data:`LAM_RTOL` (checked); the loop is not affine
  in ``lam``: for sensitivities and derivatives (:meth:`LoopModel.sensitivity`,
  :meth:`LoopModel.derivative`);
* ``alpha``: the fractional-horizon parameter of a
  :class:`~workbench.design.fractional.FractionalMPC`
  (``K^alpha = K^0 + alpha (K^1 - K^0)``, eq. 8.7), present for such a controller.

The extra dead time ``Delta d`` is an integer argument, not a symbol: in the plant
coordinates it changes the state size (a new loop per delay); in eq. 6.1 it is the value
of the true plant's input matrix ``theta_t``, an input ``p`` of the same graph
(:meth:`LoopModel.with_mismatch`).  Two coordinate systems, chosen by ``plant``:

``"eq6.1"`` (``plant=None``): the true plant is a dual model ``(Phi + dPhi,
(1 + Delta k) (shift_Delta_d(theta) + dtheta))`` of the controller's model (sec. 6.2) and
``z = [X; Xbar]``, ``Xbar = X - X_hat`` the estimation error of the filter-form observer
``X_hat = X_hat(k|k-1) + L (y - H X_hat(k|k-1))``.  One sample, as written in
:func:`_eq61_step`::

    du      = -K (X - Xbar) + R Y_sp (+ R_s y_sp(inf))                    (eq. 4.3)
    X+      = (Phi + dPhi) X + theta_t du                                  (true plant)
    Xbar+   = (I - L H) (X+ - Phi X_hat - theta du)                        (observer)
            = (I - L H) (Phi Xbar + dPhi X + (theta_t - theta) du)

whose Jacobian in ``z`` is the augmented matrix of eq. 6.1.

``"plant"`` (a plant given): the true plant is the minimal ZOH realisation
``(A_p, B_p, C_p)`` of :func:`workbench.model.realize.plant_ss` (``Delta d`` past-input
states by :func:`~workbench.model.realize.delay_line`) scaled by ``1 + Delta k``, and
``z = [x_p; X(k|k-1); u(k-1)]`` (the loop of :func:`workbench.simulation.loop.simulate`).

What is derived from it (:class:`LoopModel`): the numeric loop matrix (the Jacobian of
``z+`` in ``z`` at a parameter value, :meth:`LoopModel.matrix`) for the exact
eigen-analysis -- eigenvalues stay with LAPACK / extended precision --, the exact
derivative ``dA/dq`` (:meth:`~LoopModel.derivative`), the low-rank factors of the gain
direction (``dA/dDelta k = U V``, read off the *gain channel*: the plant input
``(1 + Delta k) u = u + w`` with ``w = Delta k u``, ``U = dz+/dw``, ``V = du/dz``;
:meth:`~LoopModel.factors`), first-order pole sensitivities ``d lambda / d q =
w^H (dA/dq) v / w^H v`` (:meth:`~LoopModel.sensitivity`), the compiled simulation
(``mapaccum``, :meth:`~LoopModel.compiled`) and a python-control state space
(:meth:`~LoopModel.to_control`).

The loop is linear in ``z`` and ``ext``, so every Jacobian is independent of the point it
is taken at; it is evaluated at ``z = 0``, ``ext = 0``.

Cost.  The graph is built once per *structure* (coordinates, sizes, parameters, which
matrices are present and their exact-zero patterns; :class:`_Graph`, kept in a cache of
:data:`GRAPH_CACHE_SIZE`) with the numbers -- ``K``, ``R``, ``Phi``, ``theta``, ``H``,
``I - L H``, the plant -- as one input ``d``; every controller of that structure is an
evaluation of it.  Each matrix enters with the sparsity of its nonzeros, so the
evaluation performs exactly the operations of the graph with the numbers as constants
(CasADi drops a constant zero's terms the same way): bit for bit the same matrices
(tested).  The unit-vector Jacobians are one wrapped mapped Function per graph, called on
the numpy arrays through a CasADi buffer; the bound Functions (:attr:`LoopModel.core`,
:attr:`~LoopModel.step`, ...) are built only when asked for.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.linalg
import scipy.linalg.lapack

from workbench.base.errors import WorkbenchError
from workbench.design.fractional import FractionalMPC
from workbench.design.matrices import first_move_selector
from workbench.design.mpc import UnconstrainedMPC, undelayed_design
from workbench.estimation import observers
from workbench.model.plants import as_plant
from workbench.model.realize import delay_line, plant_ss

__all__ = [
    "DELAY_EXACT_RTOL",
    "LAM_RTOL",
    "LoopModel",
    "PARAMETERS",
    "PoleSensitivity",
    "SIMPLE_POLE_RTOL",
    "build_loop",
    "pole_sensitivity",
    "max_delay",
    "observer_matrix",
    "shifted_theta",
]

PARAMETERS = ("dk", "alpha", "lam")
"""The mismatch / design parameters :func:`build_loop` can carry as symbols."""

DELAY_EXACT_RTOL = 1e-9
"""Relative step-response error up to which an order-``n`` model represents a delay of
``Delta d`` samples exactly in eq. 6.1 (:func:`max_delay`)."""

LAM_RTOL = 1e-8
"""Relative agreement required between ``K(lam_0)`` of the normal equations and the
design's ``K`` (QR of the stacked weighted matrix) for ``lam`` to be a symbol."""

SIMPLE_POLE_RTOL = 1e-8
"""A pole is treated as simple for :meth:`LoopModel.sensitivity` when ``|w^H v| >
SIMPLE_POLE_RTOL ||w|| ||v||`` (unit left/right eigenvectors: the reciprocal of its
condition number); otherwise its first-order sensitivity is undefined (NaN)."""

_NOMINAL = {"dk": 0.0, "alpha": 0.0}
_DGEEV = scipy.linalg.lapack.dgeev
_AFFINE = ("dk", "alpha")


# ----------------------------------------------------------------------------- helpers


def observer_matrix(model, L) -> np.ndarray:
    """Observer gain ``(nx, ny)`` of the filter form: None (zero), "dmc", "deadbeat", a matrix."""
    if L is None:
        return np.zeros((model.nx, model.ny))
    if isinstance(L, str):
        if L == "dmc":
            return observers.dmc(model)
        if L == "deadbeat":
            return observers.deadbeat(model)
        raise WorkbenchError(f"L: expected None, 'dmc', 'deadbeat' or a matrix, got {L!r}")
    Lm = np.asarray(L, dtype=float)
    if Lm.size != model.nx * model.ny or not np.all(np.isfinite(Lm)):
        raise WorkbenchError(
            f"L: expected {model.nx * model.ny} finite gains (shape nx x ny), got shape {Lm.shape}"
        )
    return Lm.reshape(model.nx, model.ny)


def shifted_theta(model, d: int) -> np.ndarray:
    """``shift_d(theta)``: the SISO step-response part of ``theta`` moved down ``d`` samples
    (sec. 6.2.4, ``theta + Delta theta = Phi_s C_d``)."""
    rows = model.prediction_rows(0)
    th = model.theta.copy()
    pred = th[rows, 0].copy()
    th[rows, 0] = np.concatenate([np.zeros(d), pred])[: pred.size]
    return th


def delay_error(model, d: int) -> float:
    """Relative error of the step response of ``(Phi, shift_d(theta))`` against the
    model's shifted by ``d`` samples (``n + 1 + nr + d + 2`` samples)."""
    th = shifted_theta(model, d)
    N = model.nx + model.r[0].size + d + 2
    got = np.zeros(N)
    v = th[:, 0].copy()
    for i in range(N):
        got[i] = (model.H @ v).item()
        v = model.Phi @ v
    ref = np.concatenate([np.zeros(d), model.markov(N)[:, 0, 0]])[:N]
    return float(np.max(np.abs(got - ref)) / max(1.0, float(np.max(np.abs(ref)))))


def max_delay(model, limit: int = 1000) -> int:
    """Largest ``Delta d`` (samples) the order-``n`` model represents exactly in eq. 6.1.

    The delayed true plant ``(Phi, shift_d(theta))`` is exact when its step
    response ``H Phi^(i-1) theta_d`` equals the model's shifted by ``d`` (checked
    over ``n + 1 + nr + d + 2`` samples, relative :data:`DELAY_EXACT_RTOL`).  SISO models
    without a dead-time shift; 0 otherwise.
    """
    if model.ny != 1 or model.nu != 1 or any(model.d):
        return 0
    best = 0
    for d in range(1, min(limit, model.n[0] + 1) + 1):
        if delay_error(model, d) > DELAY_EXACT_RTOL:
            break
        best = d
    return best


def check_delay(delay) -> int:
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or delay < 0:
        raise WorkbenchError(f"delay: expected a whole number of samples >= 0, got {delay!r}")
    return int(delay)


def check_matrix(value, shape: tuple[int, int], name: str) -> np.ndarray | None:
    if value is None:
        return None
    M = np.asarray(value, dtype=float)
    if M.shape != shape and M.size == shape[0] * shape[1] and 1 in shape:
        M = M.reshape(shape)
    if M.shape != shape or not np.all(np.isfinite(M)):
        raise WorkbenchError(f"{name}: expected a finite matrix of shape {shape}, got shape "
                             f"{np.shape(value)}")
    return M


@dataclass(frozen=True)
class _Law:
    """The linear controller ``du = -K(alpha) X + R(alpha) Y_sp (+ R_s(alpha) y_sp(inf))``
    on undelayed states, each gain as ``G0 + alpha G1``."""

    model: object
    K0: np.ndarray
    K1: np.ndarray | None
    R0: np.ndarray
    R1: np.ndarray | None
    Rs0: np.ndarray | None
    Rs1: np.ndarray | None
    ctrl: object = None

    def gains(self, alpha, lam=None):
        if lam is not None:  # K(lam), R(lam) of eq. 4.4 by the normal equations
            c = self.ctrl
            G = np.asarray(c.gamma_y, dtype=float)[:, None]
            AtG = (c.A * G).T
            S = _dm(AtG @ c.A) + lam * ca.DM.eye(c.A.shape[1])
            C = _dm(first_move_selector(list(c.M), c.model.nu))
            sol = ca.solve(S, ca.horzcat(_dm(AtG @ c.Phi_p), _dm(AtG)))
            K = ca.mtimes(C, sol[:, : c.Phi_p.shape[1]])
            R = ca.mtimes(C, sol[:, c.Phi_p.shape[1]:])
            return K, R, None
        K = ca.DM(self.K0) if self.K1 is None else ca.DM(self.K0) + alpha * ca.DM(self.K1)
        R = ca.DM(self.R0) if self.R1 is None else ca.DM(self.R0) + alpha * ca.DM(self.R1)
        Rs = None
        if self.Rs0 is not None:
            Rs = ca.DM(self.Rs0) if self.Rs1 is None else ca.DM(self.Rs0) + alpha * ca.DM(self.Rs1)
        return K, R, Rs


def _law(controller) -> _Law:
    if isinstance(controller, FractionalMPC):
        c0, c1 = undelayed_design(controller.ctrl0), undelayed_design(controller.ctrl1)
        R0, R1 = controller.R(0.0), controller.R(1.0)
        Rs0, Rs1 = controller.R_s(0.0), controller.R_s(1.0)
        return _Law(model=c0.model, K0=c0.K, K1=c1.K - c0.K, R0=R0, R1=R1 - R0, Rs0=Rs0,
                    Rs1=None if Rs0 is None else Rs1 - Rs0)
    if isinstance(controller, UnconstrainedMPC):
        c = undelayed_design(controller)
        return _Law(model=c.model, K0=c.K, K1=None, R0=c.R, R1=None, Rs0=c.R_s, Rs1=None,
                    ctrl=c)
    raise WorkbenchError("controller: expected an UnconstrainedMPC or a FractionalMPC, got "
                         f"{type(controller).__name__}")


# ----------------------------------------------------------------------------- the loop


@dataclass(frozen=True)
class PoleSensitivity:
    """First-order sensitivities of the loop poles to one parameter.

    Attributes
    ----------
    poles : ndarray of complex
        ``eig(A(q))`` (LAPACK), by decreasing modulus.
    slopes : ndarray of complex
        ``d lambda / d q = w^H (dA/dq) v / w^H v`` per pole; NaN for a pole that is not
        simple (:data:`SIMPLE_POLE_RTOL`).
    condition : ndarray of float
        Eigenvalue condition number ``||w|| ||v|| / |w^H v|`` per pole.
    name : str
        The parameter.
    """

    poles: np.ndarray
    slopes: np.ndarray
    condition: np.ndarray
    name: str

    def modulus_slopes(self) -> np.ndarray:
        """``d|lambda|/dq = Re(conj(lambda) d lambda/dq) / |lambda|`` (NaN at 0)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.real(np.conj(self.poles) * self.slopes) / np.abs(self.poles)


@dataclass(frozen=True, eq=False)
class LoopModel:
    """One sample of the closed loop as a CasADi function (:func:`build_loop`).

    Attributes
    ----------
    core : casadi.Function
        ``(z, ext, q, p) -> (z_next, out)`` (property; :attr:`step` is it at
        :attr:`p_value`).  The numbers -- ``K``, ``R``, ``Phi``, ``theta``, ``H``, ``L``,
        the plant -- are an input of one graph shared by every loop of the same structure
        (:class:`_Graph`); :attr:`core`, :attr:`channel`, :attr:`step` and :attr:`dstep`
        bind them (built on first use), the matrices (:meth:`matrix`, :meth:`factors`, ...)
        are evaluated on the shared graph directly.
    params : tuple of str
        Symbol names (among :data:`PARAMETERS`).
    layout : tuple of (str, int)
        Blocks of ``z``: ``("X", nx), ("Xbar", nx)`` or ``("x_p", n_p), ("X", nx), ("u", nu)``.
    coordinates : str
        ``"eq6.1"`` or ``"plant"``.
    Ts : float or None
        Sampling interval.
    n_setpoint : int
        Length of ``Y_sp`` in ``ext`` (``sum(P)``); ``ext`` has ``ny`` more entries when the
        design has ``R_s`` (``gamma_s > 0``).
    outputs : int
        ``ny`` (the first entries of ``out``).
    channel : casadi.Function
        ``(z, ext, w, q, p) -> (z_next, u)`` (property): the step with the gain channel
        ``w`` in place of ``Delta k u`` (:meth:`factors`).
    p_value : ndarray
        The value of ``p`` (``shift_Delta_d(theta) + dtheta``, column-major).
    plant : tuple of ndarray or None
        ``(A_p, B_p, C_p)`` of the nominal true plant (``"plant"`` coordinates; ``Delta d``
        past-input states included).
    nominal : dict
        Parameter values used when a method is not given one (``dk = 0``, ``alpha = 0``,
        ``lam`` = the design's).

    Examples
    --------
    >>> import workbench as wb
    >>> from workbench.loop.symbolic import build_loop
    >>> model = wb.DualModel.exact(wb.tf([1.0], [5.0, 1.0]), 6, Ts=1.0)
    >>> loop = build_loop(wb.unconstrained(model, 6, 1, 0.1))
    >>> loop.matrix(dk=0.5).shape
    (14, 14)
    >>> bool(abs(loop.derivative("dk") - (loop.matrix(dk=1.0) - loop.matrix())).max() < 1e-12)
    True
    """

    params: tuple[str, ...]
    layout: tuple[tuple[str, int], ...]
    coordinates: str
    Ts: float | None
    n_setpoint: int
    outputs: int
    p_value: np.ndarray = field(repr=False)
    plant: tuple | None = field(repr=False, default=None)
    nominal: dict = field(repr=False, default_factory=lambda: dict(_NOMINAL))
    _model: object = field(repr=False, default=None)
    _graph: _Graph = field(repr=False, default=None)
    _data: np.ndarray = field(repr=False, default=None)
    _cache: dict = field(repr=False, default_factory=dict, compare=False)

    def _bound(self, name: str, fun: ca.Function, free: tuple[int, ...],
               names: list[str]) -> ca.Function:
        """``fun`` of the shared graph with its data input (and ``p`` unless free) fixed to
        this loop's values, as an ``SX`` function of the inputs ``free`` (built on first
        use: the graph with this loop's numbers as constants)."""
        key = ("bound", name, self.p_value.tobytes() if 3 not in free else b"")
        if key not in self._cache:
            syms, args = [], []
            for k in range(fun.n_in()):
                if k in free:
                    syms.append(ca.SX.sym(names[len(syms)], fun.sparsity_in(k)))
                    args.append(syms[-1])
                elif k == fun.n_in() - 1:
                    args.append(ca.DM(self._data))
                else:
                    args.append(ca.DM(self.p_value))
            self._cache[key] = ca.Function(name, syms, fun.call(args), names,
                                           fun.name_out())
        return self._cache[key]

    @property
    def core(self) -> ca.Function:
        """``(z, ext, q, p) -> (z_next, out)``; ``ext`` the setpoint ``[Y_sp; y_sp(inf)]``,
        ``q`` the parameters in the order of :attr:`params`, ``p`` the true plant's input
        matrix ``vec(theta_t / (1 + Delta k))`` (eq. 6.1; empty for ``"plant"``);
        ``out = [y(k); u]`` with ``u = u(k)`` (``"plant"``) or ``du(k)`` (``"eq6.1"``)."""
        return self._bound("loop_core", self._graph.core, (0, 1, 2, 3),
                           ["z", "ext", "q", "p"])

    @property
    def channel(self) -> ca.Function:
        """``(z, ext, w, q, p) -> (z_next, u)``: the step with the gain channel ``w`` in place
        of ``Delta k u`` (:meth:`factors`)."""
        return self._bound("loop_channel", self._graph.channel, (0, 1, 2, 3, 4),
                           ["z", "ext", "w", "q", "p"])

    @property
    def step(self) -> ca.Function:
        """``(z, ext, q) -> (z_next, out)``: :attr:`core` at the true plant's :attr:`p_value`."""
        return self._bound("loop_step", self._graph.core, (0, 1, 2), ["z", "ext", "q"])

    @property
    def dstep(self) -> ca.Function:
        """``(z, ext, q, p) -> vec(d z+ / d q)`` (symbolic Jacobian in ``q``, built on first
        use)."""
        return self._bound("loop_dstep", self._graph.dstep(), (0, 1, 2, 3),
                           ["z", "ext", "q", "p"])

    def with_mismatch(self, *, delay: int = 0, dtheta=None) -> LoopModel:
        """The same eq. 6.1 loop with another true-plant input matrix
        ``shift_Delta_d(theta) + dtheta`` (the graph is shared: ``theta_t`` is the input
        ``p`` of :attr:`core`).  ``dPhi`` is the one the loop was built with."""
        if self.coordinates != "eq6.1":
            raise WorkbenchError("with_mismatch: the plant loop's delay is structural; "
                                 "build another loop (build_loop(..., delay=))")
        theta_b = _theta_true(self._model, check_delay(delay), dtheta)
        return dataclasses.replace(self, p_value=theta_b.ravel(order="F"))

    @property
    def nz(self) -> int:
        """Dimension of the loop state ``z``."""
        return int(sum(n for _, n in self.layout))

    def _q(self, q: dict) -> list[float]:
        unknown = set(q) - set(self.params)
        if unknown:
            raise WorkbenchError(f"q: unknown parameter(s) {sorted(unknown)}; this loop has "
                                 f"{list(self.params)}")
        out = []
        for name in self.params:
            v = q.get(name, self.nominal[name])
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                    or not np.isfinite(v):
                raise WorkbenchError(f"{name}: expected a finite real number, got {v!r}")
            out.append(float(v))
        return out

    def _name(self, name: str) -> int:
        if name not in self.params:
            raise WorkbenchError(f"name: expected one of {list(self.params)}, got {name!r}")
        return self.params.index(name)

    def linear(self, **q) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)`` of ``z+ = A z + B ext``, ``out = C z + D ext`` at ``q``."""
        qv = self._q(q)
        g, d = self._graph, self._data
        nz, ne, p = self.nz, g.n_ext, self.p_value
        zA, oC = _columns(g.core, 0, nz, (None, np.zeros(ne), qv, p, d), g.cache)
        zB, oD = _columns(g.core, 1, ne, (np.zeros(nz), None, qv, p, d), g.cache)
        return zA, zB, oC, oD

    def matrix(self, **q) -> np.ndarray:
        """The loop matrix ``A(q) = d z+ / d z`` (keyword parameters; omitted = nominal).

        ``z+`` is linear in ``z``: the columns are the step at the unit vectors
        (forward-mode derivatives with unit seeds, one mapped evaluation of :attr:`step`),
        equal to ``casadi.jacobian`` of the expression to rounding (bit for bit at the
        nominal point; tested)."""
        g = self._graph
        return _columns(g.core, 0, self.nz, (None, np.zeros(g.n_ext), self._q(q),
                                             self.p_value, self._data), g.cache)[0]

    def derivative(self, name: str, **q) -> np.ndarray:
        """The exact ``dA/dq`` of parameter ``name`` at ``q``: the columns of the symbolic
        ``d z+ / d q`` (linear in ``z``) at the unit vectors."""
        i = self._name(name)
        g = self._graph
        G = _columns(g.dstep(), 0, self.nz, (None, np.zeros(g.n_ext), self._q(q),
                                             self.p_value, self._data), g.cache)[0]
        return G[i * self.nz:(i + 1) * self.nz]

    def factors(self, name: str = "dk", **q) -> tuple[np.ndarray, np.ndarray]:
        """``(U, V)`` with ``dA/dDelta k = U V`` from the gain channel (module docstring).

        ``U = dz+/dw`` (``nz x nu``), ``V = du/dz`` (``nu x nz``), ``u`` the input the true
        plant scales by ``1 + Delta k`` (``u(k)`` for ``"plant"``, ``du(k)`` for ``"eq6.1"``).
        """
        if name != "dk":
            raise WorkbenchError(f"name: low-rank factors are read off the gain channel only "
                                 f"('dk'), got {name!r}")
        self._name(name)
        qv = self._q(q)
        g, d = self._graph, self._data
        nz, ne, nw, p = self.nz, g.n_ext, g.channel.size1_in(2), self.p_value
        key = ("V", tuple(qv))  # du/dz is the controller's: the same for every theta_t
        if key not in self._cache:
            self._cache[key] = _columns(g.channel, 0, nz,
                                        (None, np.zeros(ne), np.zeros(nw), qv, p, d),
                                        g.cache)[1]
        V = self._cache[key].copy()
        U, _ = _columns(g.channel, 2, nw, (np.zeros(nz), np.zeros(ne), None, qv, p, d),
                        g.cache)
        return U, V

    def affine(self, name: str = "dk", **q) -> tuple[np.ndarray, np.ndarray]:
        """``(A0, A1)`` with ``A(q_name) = A0 + q_name A1`` (the other parameters at ``q``).

        What :func:`workbench.base.affine.affine_split` splits (with :meth:`factors` for the
        low-rank form of ``A1``).
        """
        if name not in _AFFINE:
            raise WorkbenchError(f"name: the loop is affine in {list(_AFFINE)}, not in {name!r}")
        q = dict(q)
        q[name] = 0.0
        return self.matrix(**q), self.derivative(name, **q)

    def sensitivity(self, name: str, **q) -> PoleSensitivity:
        """First-order pole sensitivities ``d lambda / d q = w^H (dA/dq) v / w^H v``.

        ``w``, ``v`` left and right eigenvectors of :meth:`matrix` (LAPACK ``dgeev``);
        only for simple poles (:data:`SIMPLE_POLE_RTOL`), NaN otherwise.
        """
        A, dA = self.matrix(**q), self.derivative(name, **q)
        return pole_sensitivity(A, dA, name)

    def compiled(self, steps: int) -> ca.Function:
        """``step.mapaccum(steps)``: ``(z0, ext, q) -> (z_1..z_steps, out_0..out_(steps-1))``.

        ``ext`` and ``q`` are one column each (held constant) or ``steps`` columns.
        """
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
            raise WorkbenchError(f"steps: expected a whole number >= 1, got {steps!r}")
        return self.step.mapaccum("loop_sim", int(steps))

    def simulate(self, steps: int, setpoint: float = 1.0, **q) -> tuple[np.ndarray, np.ndarray]:
        """Run the loop from rest for a constant setpoint (:meth:`compiled`): ``(y, u)``,
        shapes ``(steps, ny)`` and ``(steps, nu)``."""
        F = self.compiled(steps)
        ext = np.full(self.step.size1_in(1), float(setpoint))
        _, out = F(np.zeros(self.nz), ext, self._q(q))
        out = np.array(out, dtype=float).T
        return out[:, : self.outputs], out[:, self.outputs:]

    def to_control(self, **q):
        """The loop at ``q`` as ``control.ss`` (inputs ``ext``, outputs ``out``; ``dt = Ts``,
        ``True`` when the sampling interval is unknown)."""
        import control

        A, B, C, D = self.linear(**q)
        return control.ss(A, B, C, D, dt=self.Ts if self.Ts is not None else True)


def pole_sensitivity(A: np.ndarray, dA: np.ndarray, name: str = "q") -> PoleSensitivity:
    """:class:`PoleSensitivity` of ``A`` in the direction ``dA`` (LAPACK ``dgeev``
    eigenvalues with left and right eigenvectors)."""
    A = np.asarray(A, dtype=float)
    if A.size == 0:
        e = np.zeros(0, dtype=complex)
        return PoleSensitivity(poles=e, slopes=e, condition=np.zeros(0), name=name)
    wr, wi, vl, vr, info = _DGEEV(A, compute_vl=1, compute_vr=1)
    if info != 0:
        raise WorkbenchError(f"A: the eigenvalues did not converge (dgeev info {info})")
    w = wr + 1j * wi
    VL, VR = vl.astype(complex), vr.astype(complex)
    j = 0
    while j < w.size:  # conjugate pairs are packed as (re, im) columns
        if wi[j] != 0 and j + 1 < w.size:
            VL[:, j], VL[:, j + 1] = vl[:, j] + 1j * vl[:, j + 1], vl[:, j] - 1j * vl[:, j + 1]
            VR[:, j], VR[:, j + 1] = vr[:, j] + 1j * vr[:, j + 1], vr[:, j] - 1j * vr[:, j + 1]
            j += 2
        else:
            j += 1
    order = np.lexsort((-w.imag, -np.abs(w)))
    w, VL, VR = w[order], VL[:, order], VR[:, order]
    den = np.sum(VL.conj() * VR, axis=0)
    num = np.sum(VL.conj() * (np.asarray(dA, dtype=float) @ VR), axis=0)
    nrm = np.linalg.norm(VL, axis=0) * np.linalg.norm(VR, axis=0)
    simple = np.abs(den) > SIMPLE_POLE_RTOL * nrm
    with np.errstate(divide="ignore", invalid="ignore"):
        slopes = np.where(simple, num / np.where(simple, den, 1.0), np.nan + 0j)
        cond = np.where(simple, nrm / np.abs(den), np.inf)
    return PoleSensitivity(poles=w, slopes=slopes, condition=cond, name=name)


def _dm(M) -> ca.DM:
    """A numeric matrix as a CasADi ``DM`` with its exact zeros structural (skipping an
    exact zero term leaves every sum unchanged: ``x + 0 y = x``)."""
    M = np.atleast_2d(np.asarray(M, dtype=float))
    c, r = np.nonzero(M.T)  # column-major: the order of CasADi's compressed columns
    return ca.DM(ca.Sparsity.triplet(M.shape[0], M.shape[1], r.tolist(), c.tolist()),
                 M[r, c].tolist())


def _eq61_step(g: dict, thb, z, ext, w):
    """One sample of eq. 6.1 (module docstring) with the gain channel ``w`` in place of
    ``Delta k du``: ``(z_next, out, du)``.  ``g``: the matrices (:func:`_data_items`) and
    the gains ``K``, ``R``, ``Rs`` as CasADi expressions."""
    nx = g["Phi"].shape[0]
    Phi, ILH = g["Phi"], g["ILH"]
    X, Xbar = z[:nx], z[nx:]
    K, R, Rs = g["K"], g["R"], g["Rs"]
    nsp = R.shape[1]
    du = -ca.mtimes(K, X - Xbar) + ca.mtimes(R, ext[:nsp])
    if Rs is not None:
        du = du + ca.mtimes(Rs, ext[nsp:])
    slow = ca.mtimes(g["dPhi"], X) if "dPhi" in g else ca.SX.zeros(nx)
    Xn = ca.mtimes(Phi, X) + slow + ca.mtimes(thb, du) + ca.mtimes(thb, w)
    # X+ - (Phi X_hat + theta du): the model's one-step prediction error
    err = ca.mtimes(Phi, Xbar) + slow + ca.mtimes(thb - g["theta"], du) \
        + ca.mtimes(thb, w)
    Xbn = ca.mtimes(ILH, err)
    out = ca.vertcat(ca.mtimes(g["H"], X), du)
    return ca.vertcat(Xn, Xbn), out, du


def _plant_step(g: dict, z, ext, w):
    """One sample of the plant loop ``z = [x_p; X(k|k-1); u(k-1)]`` (module docstring) with
    the gain channel ``w`` in place of ``Delta k u``: ``(z_next, out, u)``."""
    nx = g["Phi"].shape[0]
    npl = g["Ap"].shape[0]
    xp, Xp, up = z[:npl], z[npl:npl + nx], z[npl + nx:]
    X = ca.mtimes(g["LCp"], xp) + ca.mtimes(g["ILH"], Xp)
    K, R, Rs = g["K"], g["R"], g["Rs"]          # X(k) = X(k|k-1) + L (y - H X(k|k-1))
    nsp = R.shape[1]
    du = -ca.mtimes(K, X) + ca.mtimes(R, ext[:nsp])
    if Rs is not None:
        du = du + ca.mtimes(Rs, ext[nsp:])
    u = up + du
    B = g["Bp"]
    xpn = ca.mtimes(g["Ap"], xp) + ca.mtimes(B, u) + ca.mtimes(B, w)
    Xn = ca.mtimes(g["Phi"], X) + ca.mtimes(g["theta"], du)
    out = ca.vertcat(ca.mtimes(g["Cp"], xp), u)
    return ca.vertcat(xpn, Xn, u), out, u


GRAPH_CACHE_SIZE = 256
"""Compiled loop graphs kept (:class:`_Graph`, least recently built dropped first)."""

_GRAPHS: dict = {}


class _Graph:
    """The loop of one *structure* as CasADi Functions whose numbers are an input.

    ``core(z, ext, q, p, d)`` and ``channel(z, ext, w, q, p, d)``: ``d`` the nonzeros of
    the matrices of :func:`_data_items` (column-major, one after the other).  Each matrix
    enters as a symbol with the sparsity of its exact nonzeros, so an evaluation performs
    the operations of the graph with those numbers as constants (CasADi drops the terms
    of an exact-zero constant the same way), bit for bit.  The structure -- coordinates,
    sizes, parameters, which matrices are present and their nonzero patterns -- is the
    key of :data:`_GRAPHS`: one graph (and its mapped evaluations, :attr:`cache`) serves
    every controller of that structure.
    """

    def __init__(self, coordinates, items, symbols, nz, nsp, n_ext, nx, nu, law=None,
                 lam=False):
        z = ca.SX.sym("z", nz)
        ext = ca.SX.sym("ext", n_ext)
        qs = ca.SX.sym("q", len(symbols))
        sym = {name: qs[i] for i, name in enumerate(symbols)}
        nnz = sum(int(np.count_nonzero(m)) for _, m in items)
        ds = ca.SX.sym("d", nnz)
        g, o = {}, 0
        for name, mask in items:
            c, r = np.nonzero(mask.T)  # column-major: CasADi's order of the nonzeros
            sp = ca.Sparsity.triplet(mask.shape[0], mask.shape[1], r.tolist(), c.tolist())
            g[name] = ca.SX(sp, ds[o:o + r.size]) if r.size else ca.SX(*mask.shape)
            o += r.size
        alpha = sym.get("alpha", 0.0)
        if lam:  # K(lam), R(lam) of eq. 4.4: the design's numbers are constants of the graph
            g["K"], g["R"], g["Rs"] = law.gains(alpha, sym["lam"])
        else:
            g["K"] = g["K0"] if "K1" not in g else g["K0"] + alpha * g["K1"]
            g["R"] = g["R0"] if "R1" not in g else g["R0"] + alpha * g["R1"]
            g["Rs"] = None
            if "Rs0" in g:
                g["Rs"] = g["Rs0"] if "Rs1" not in g else g["Rs0"] + alpha * g["Rs1"]
        wg = ca.SX.sym("w", nu)
        if coordinates == "eq6.1":
            ps = ca.SX.sym("theta", nx * nu)
            zn_w, out, v = _eq61_step(g, ca.reshape(ps, nx, nu), z, ext, wg)
        else:
            ps = ca.SX.sym("p", 0)
            zn_w, out, v = _plant_step(g, z, ext, wg)
        zn = ca.substitute(zn_w, wg, sym.get("dk", 0.0) * v)  # true plant input (1+dk) u
        self.core = ca.Function("loop_core", [z, ext, qs, ps, ds], [zn, out],
                                ["z", "ext", "q", "p", "d"], ["z_next", "out"])
        self.channel = ca.Function("loop_channel", [z, ext, wg, qs, ps, ds], [zn_w, v],
                                   ["z", "ext", "w", "q", "p", "d"], ["z_next", "u"])
        self.n_ext = n_ext
        self.cache: dict = {}
        self._sym = (z, ext, qs, ps, ds, zn)

    def dstep(self) -> ca.Function:
        """``(z, ext, q, p, d) -> vec(d z+ / d q)`` (built on first use)."""
        if "dstep" not in self.cache:
            z, ext, qs, ps, ds, zn = self._sym
            self.cache["dstep"] = ca.Function("loop_dstep", [z, ext, qs, ps, ds],
                                              [ca.vec(ca.jacobian(zn, qs))],
                                              ["z", "ext", "q", "p", "d"], ["dz_next_dq"])
        return self.cache["dstep"]


def _data_items(law: _Law, coordinates: str, Lm, dPhi, plant_m, lam: bool):
    """The matrices of the loop, ``[(name, matrix)]`` (what :class:`_Graph` takes as its
    data input ``d``); the gains are left out for ``lam`` (constants of the graph)."""
    model = law.model
    nx = model.nx
    if coordinates == "eq6.1":
        items = [("Phi", model.Phi), ("ILH", np.eye(nx) - Lm @ model.H),
                 ("theta", model.theta), ("H", model.H)]
        if dPhi is not None:
            items.append(("dPhi", dPhi))
    else:
        Ap, Bp, Cp = plant_m
        items = [("LCp", Lm @ Cp), ("ILH", np.eye(nx) - Lm @ model.H), ("Ap", Ap),
                 ("Bp", Bp), ("Cp", Cp), ("Phi", model.Phi), ("theta", model.theta)]
    if not lam:
        for name in ("K0", "K1", "R0", "R1", "Rs0", "Rs1"):
            M = getattr(law, name)
            if M is not None:
                items.append((name, M))
    return [(name, np.atleast_2d(np.asarray(M, dtype=float))) for name, M in items]


def _graph(law: _Law, coordinates: str, items, symbols, nz, nsp, n_ext, lam: bool):
    """``(graph, d)``: the shared :class:`_Graph` of this structure and the data vector."""
    masks = [(name, M != 0) for name, M in items]
    d = np.concatenate([M.T[m.T] for (_, M), (_, m) in zip(items, masks, strict=True)]) \
        if items else np.zeros(0)
    nx, nu = law.model.nx, law.model.nu
    if lam:  # the design is in the graph: not shared
        return _Graph(coordinates, masks, symbols, nz, nsp, n_ext, nx, nu, law, lam=True), d
    key = (coordinates, tuple(symbols), nz, nsp, n_ext, nx, nu,
           tuple((name, m.shape, np.packbits(m, axis=None).tobytes()) for name, m in masks))
    graph = _GRAPHS.pop(key, None)
    if graph is None:
        graph = _Graph(coordinates, masks, symbols, nz, nsp, n_ext, nx, nu)
        if len(_GRAPHS) >= GRAPH_CACHE_SIZE:
            _GRAPHS.pop(next(iter(_GRAPHS)))
    _GRAPHS[key] = graph  # most recently used last
    return graph, d


def build_loop(
    controller,
    plant=None,
    observer="dmc",
    *,
    delay: int = 0,
    symbols: tuple[str, ...] = ("dk",),
    Ts: float | None = None,
    dPhi=None,
    dtheta=None,
) -> LoopModel:
    """True plant + observer + linear MPC as one CasADi model (module docstring).

    Parameters
    ----------
    controller : UnconstrainedMPC or FractionalMPC
        The linear law (a dead-time shift ``d > 0`` becomes ``d`` shift states,
        :func:`~workbench.design.mpc.undelayed_design`).  A ``FractionalMPC``
        always carries ``alpha`` as a symbol.
    plant : Plant, python-control system or None
        ``None``: the eq. 6.1 loop (true plant a dual model of the controller's model);
        else the true plant (SISO, strictly proper) in the ``"plant"`` coordinates.
    observer : None, "dmc", "deadbeat" or array_like (nx, ny)
        Filter-form observer gain ``L`` (None: no feedback, ``L = 0``).
    delay : int
        Extra dead time ``Delta d`` of the true plant, samples (structural).  In eq. 6.1 at
        most :func:`max_delay` of the model (SISO).
    symbols : tuple of str
        Parameters kept symbolic, among :data:`PARAMETERS`.
    Ts : float, optional
        Sampling interval of the plant loop (default: the model's, else the plant's).
    dPhi, dtheta : array_like, optional
        Slow / fast dynamics mismatch of eq. 6.1 (secs. 6.2.1-6.2.2; ``plant=None`` only).

    Returns
    -------
    LoopModel

    Examples
    --------
    >>> import numpy as np, workbench as wb
    >>> from workbench.loop.symbolic import build_loop
    >>> model = wb.DualModel.exact(wb.tf([1.0], [5.0, 1.0]), 6, Ts=1.0)
    >>> loop = build_loop(wb.unconstrained(model, 6, 1, 0.1), symbols=("dk",))
    >>> loop.layout
    (('X', 7), ('Xbar', 7))
    >>> rho = lambda A: max(abs(np.linalg.eigvals(A)))
    >>> bool(rho(loop.matrix()) < 1.0), bool(rho(loop.matrix(dk=50.0)) > 1.0)
    (True, True)
    """
    law = _law(controller)
    model = law.model
    symbols = tuple(symbols)
    for s in symbols:
        if s not in PARAMETERS:
            raise WorkbenchError(f"symbols: expected names among {list(PARAMETERS)}, got {s!r}")
    if len(set(symbols)) != len(symbols):
        raise WorkbenchError(f"symbols: repeated name in {list(symbols)}")
    if law.K1 is not None and "alpha" not in symbols:
        symbols = (*symbols, "alpha")
    if law.K1 is None and "alpha" in symbols:
        raise WorkbenchError("symbols: 'alpha' needs a FractionalMPC controller")
    delay = check_delay(delay)
    Lm = observer_matrix(model, observer)
    nx, nu, ny = model.nx, model.nu, model.ny
    lam = "lam" in symbols
    nominal = dict(_NOMINAL)
    if lam:
        nominal["lam"] = _check_lam(law)
    nsp = law.R0.shape[1]
    next_ = nsp + (ny if law.Rs0 is not None else 0)
    if plant is None:
        dPhi_m = check_matrix(dPhi, (nx, nx), "dPhi")
        dtheta_m = check_matrix(dtheta, (nx, nu), "dtheta")
        theta_b = _theta_true(model, delay, dtheta_m)
        p_value = theta_b.ravel(order="F")
        layout = (("X", nx), ("Xbar", nx))
        coordinates, Ts_loop, plant_m = "eq6.1", model.Ts, None
    else:
        if dPhi is not None or dtheta is not None:
            raise WorkbenchError("dPhi, dtheta: eq. 6.1 mismatches; with a plant the true plant "
                                 "is the plant (give plant=None)")
        if ny != 1 or nu != 1:
            raise WorkbenchError("controller: the plant loop is SISO (got a MIMO design)")
        plant = as_plant(plant)
        Ts_loop = plant._resolve_Ts(model.Ts if Ts is None else Ts)
        Ap, Bp, Cp = plant_ss(plant, Ts_loop)
        if delay:
            Ap, Bp, Cp = delay_line(Ap, Bp, np.zeros_like(Bp), Cp, delay)
        layout = (("x_p", Ap.shape[0]), ("X", nx), ("u", nu))
        coordinates, plant_m, dPhi_m = "plant", (Ap, Bp, Cp), None
        p_value = np.zeros(0)
    nz = int(sum(n for _, n in layout))
    items = _data_items(law, coordinates, Lm, dPhi_m, plant_m, lam)
    graph, data = _graph(law, coordinates, items, symbols, nz, nsp, next_, lam)
    return LoopModel(params=symbols, layout=layout, coordinates=coordinates,
                     Ts=Ts_loop, n_setpoint=nsp, outputs=ny, p_value=p_value, plant=plant_m,
                     nominal=nominal, _model=model, _graph=graph, _data=data)


def _check_lam(law: _Law) -> float:
    """The design's one move weight ``lam_0``, after checking that ``lam`` can be a symbol."""
    c = law.ctrl
    if c is None:
        raise WorkbenchError("symbols: 'lam' needs an UnconstrainedMPC (not a FractionalMPC)")
    if c.gamma_s > 0 or c.solve != "exact":
        raise WorkbenchError("symbols: 'lam' needs a design with gamma_s = 0 and solve='exact'")
    lam = np.asarray(c.lam, dtype=float)
    if lam.size == 0 or np.any(lam != lam[0]):
        raise WorkbenchError("symbols: 'lam' needs one move weight for every move "
                             f"(got {lam.tolist()})")
    lam0 = float(lam[0])
    K = np.array(ca.Function("K", [], [law.gains(0.0, ca.DM(lam0))[0]])()["o0"])
    err = float(np.max(np.abs(K - c.K))) / max(float(np.max(np.abs(c.K))), 1e-300)
    if not err <= LAM_RTOL:
        raise WorkbenchError(
            f"symbols: K(lam) of the normal equations differs from the design's K by {err:.2g} "
            f"relative at lam = {lam0:g} (> LAM_RTOL = {LAM_RTOL:g}): the weighted dynamic "
            "matrix is too ill-conditioned for 'lam' as a symbol")
    return lam0


def _theta_true(model, delay: int, dtheta) -> np.ndarray:
    """``shift_Delta_d(theta) + dtheta`` of eq. 6.1 (sec. 6.2.4; ``Delta d`` at most
    :func:`max_delay`)."""
    theta_d = model.theta
    if delay:
        if model.ny != 1 or model.nu != 1:
            raise WorkbenchError("delay: a time-delay mismatch is SISO (got a MIMO design)")
        if delay > model.n[0] + 1 or delay_error(model, delay) > DELAY_EXACT_RTOL:
            limit = max_delay(model, delay)
            raise WorkbenchError(
                f"delay: Delta d = {delay} samples is more than the order-n = {model.n[0]} "
                f"model represents exactly in eq. 6.1 (up to {limit}); use a larger n or "
                "observer_loop(..., delay=) with the plant"
            )
        theta_d = shifted_theta(model, delay)
    dtheta = check_matrix(dtheta, (model.nx, model.nu), "dtheta")
    return theta_d + (dtheta if dtheta is not None else 0.0)


def _columns(fun: ca.Function, which: int, n: int, args,
             cache: dict | None = None) -> tuple[np.ndarray, ...]:
    """The outputs of ``fun`` (linear in input ``which``, the others held at ``args``) at
    the ``n`` unit vectors of that input, as matrices (one column per unit vector).

    One mapped evaluation (``fun.map(n)`` at the identity, wrapped once per ``(fun, which,
    n)`` in ``cache``), called through a CasADi buffer on the numpy arrays themselves."""
    if n == 0:
        return tuple(np.zeros((fun.size1_out(k), 0)) for k in range(fun.n_out()))
    key = ("cols", fun.name(), which, n)
    wrapped = None if cache is None else cache.get(key)
    if wrapped is None:
        syms = [ca.MX.sym(fun.name_in(k), fun.sparsity_in(k)) for k in range(fun.n_in())
                if k != which]
        full = list(syms)
        full.insert(which, ca.MX(ca.DM.eye(n)))
        res = fun.map(n).call(full)
        wrapped = ca.Function(f"{fun.name()}_cols{which}", syms,
                              [ca.densify(r) for r in res])
        if cache is not None:
            cache[key] = wrapped
    buf, run = wrapped.buffer()
    keep = []
    for i, a in enumerate(a for k, a in enumerate(args) if k != which):
        size = wrapped.nnz_in(i)
        arr = np.zeros(size) if a is None else np.ascontiguousarray(a, dtype=float).ravel()
        if arr.size != size:
            raise WorkbenchError(f"{fun.name_in(i if i < which else i + 1)}: expected "
                                 f"{size} numbers, got {arr.size}")
        keep.append(arr)
        if size:
            buf.set_arg(i, memoryview(arr))
    outs = [np.empty((n, fun.size1_out(k))) for k in range(fun.n_out())]
    for k, o in enumerate(outs):
        if o.size:
            buf.set_res(k, memoryview(o))
    run()
    return tuple(np.ascontiguousarray(o.T) for o in outs)
