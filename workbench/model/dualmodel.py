"""The dual-model state-space formulation (thesis ch. 2, eqs. 2.13-2.17).

A dual model describes the first ``n + 1`` points of the step response by the
step (or impulse) coefficients themselves and the remaining points by a low
order AR recursion, the slow polynomial ``A2(q^-1)``.  The state is the vector
of open-loop output predictions (eq. 2.13)::

    X(k) = [Ym(k|k), Ym(k+1|k), ..., Ym(k+n|k)]^T
    X(k) = Phi X(k-1) + theta du(k-1),     Y(k) = H X(k)

``Phi`` is an upper shift whose last row holds ``[.., r_2, r_1]`` with
``A2 Delta = 1 - r_1 q^-1 - .. - r_nr q^-nr``; ``theta = [S_1 .. S_{n+1}]^T``.
The absolute-input variant (eq. 2.16) uses impulse coefficients ``h_i`` and
``A2`` alone.  With a known dead time ``d`` (eq. 2.15) the states start at
``Ym(k+d|k)`` and ``theta = [S_{d+1} .. S_{d+n+1}]``.  With a steady-state
state (eq. 2.14) each output block carries one more state ``Ym(ss|k)`` that
integrates ``S_ss du``.

MIMO models group states per output: output ``j`` owns a block of
``n_j + 1 (+1)`` states with its own ``A2_j`` (a common denominator of its row);
``theta``'s column ``l`` holds the coefficients of channel ``(j, l)`` in each
block.  Every builder here returns a :class:`DualModel`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from workbench.base import checks
from workbench.base.errors import WorkbenchError
from workbench.base.roots import KNOWN_ROOT_RTOL, polynomial_roots
from workbench.model.plants import DiscreteTF, Plant, as_plant

__all__ = ["DualModel", "ModelSettings", "r_from_A2", "A2_from_poles", "last_row_roots",
           "SLOW_ROOTS_RTOL"]

Form = str  # "incremental" (eq. 2.13) | "absolute" (eq. 2.16)


def A2_from_poles(poles: Sequence[complex]) -> np.ndarray:
    """Coefficients ``[1, a_1, ..]`` of ``A2(q^-1) = prod(1 - p_i q^-1)`` (real).

    Examples
    --------
    >>> A2_from_poles([0.5, 0.5])                          # (1 - 0.5 q^-1)^2
    array([ 1.  , -1.  ,  0.25])
    """
    poles = np.asarray(poles, dtype=complex).ravel()
    coeffs = np.poly(poles) if poles.size else np.ones(1)
    if np.max(np.abs(coeffs.imag), initial=0.0) > 1e-9 * max(1.0, np.max(np.abs(coeffs))):
        raise WorkbenchError("slow poles: complex poles must come in conjugate pairs")
    return coeffs.real.copy()


def r_from_A2(A2: Sequence[float], form: Form = "incremental") -> np.ndarray:
    """Last-row coefficients ``r_1 .. r_nr`` of Phi.

    Incremental form (eq. 2.13): ``A2 Delta = 1 - r_1 q^-1 - .. - r_nr q^-nr``.
    Absolute form (eq. 2.16): ``A2 = 1 - r_1 q^-1 - ..``.

    Parameters
    ----------
    A2 : sequence of float
        ``[1, a_1, .., a_m]``, coefficients of ``A2(q^-1)`` (leading 1).
    form : {"incremental", "absolute"}

    Examples
    --------
    >>> r_from_A2([1.0, -0.5], form="absolute"), r_from_A2([1.0, -0.5])   # times Delta
    (array([0.5]), array([ 1.5, -0.5]))
    """
    A2 = np.asarray(A2, dtype=float).ravel()
    if A2.size == 0 or A2[0] == 0:
        raise WorkbenchError(f"A2: expected coefficients [1, a1, ..] with a leading 1, got {A2!r}")
    A2 = A2 / A2[0]
    if form == "incremental":
        poly = np.convolve(A2, [1.0, -1.0])
    elif form == "absolute":
        poly = A2
    else:
        raise WorkbenchError(f"form: expected 'incremental' or 'absolute', got {form!r}")
    return -poly[1:]


def _per_output(value, ny: int, name: str) -> list:
    """Broadcast a scalar setting to every output, or check a per-output list."""
    if isinstance(value, (list, tuple, np.ndarray)):
        if len(value) != ny:
            raise WorkbenchError(f"{name}: expected one entry per output ({ny}), got {len(value)}")
        return list(value)
    return [value] * ny


def _as_step_array(S) -> np.ndarray:
    S = np.asarray(S, dtype=float)
    if S.ndim == 1:
        S = S[:, None, None]
    if S.ndim != 3 or S.shape[0] == 0:
        raise WorkbenchError(
            f"S: expected step coefficients of shape (N,) or (N, ny, nu), got {np.shape(S)}"
        )
    if not np.all(np.isfinite(S)):
        raise WorkbenchError("S: step coefficients must be finite")
    return S


@dataclass(frozen=True)
class ModelSettings:
    """The arguments :meth:`DualModel.from_plant` was called with, as the PLANT.toml
    ``[model]`` table has them (docs/PLANT.md): ``n``, ``slow``, ``form``, ``delay``,
    ``steady_state``.  ``slow`` and ``delay`` as given (``"exact"``, a list of poles,
    ``{"A2": [...]}``; ``"none"``, ``"auto"``, samples); :meth:`table` is the mapping.
    The plant and ``Ts`` are not part of it (``Ts`` is the model's own)."""

    n: int | tuple[int, ...]
    slow: object
    form: Form
    delay: object
    steady_state: bool

    def table(self) -> dict:
        """The ``[model]`` table of these settings (tuples stay tuples)."""
        return {"n": self.n, "slow": self.slow, "form": self.form, "delay": self.delay,
                "steady_state": self.steady_state}


def _frozen(value):
    """A settings value that the caller cannot change afterwards: lists and arrays become
    tuples (nested), mappings copies with frozen values."""
    if isinstance(value, dict):
        return {k: _frozen(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return _frozen(value.tolist())
    if isinstance(value, (list, tuple)):
        return tuple(_frozen(v) for v in value)
    if isinstance(value, np.generic):
        return value.item()
    return value


@dataclass(frozen=True, eq=False)
class DualModel:
    """A dual model ``X(k) = Phi X(k-1) + theta v(k-1), Y(k) = H X(k)``.

    ``v`` is ``du`` for the incremental form (eq. 2.13) and ``u`` for the
    absolute-input form (eq. 2.16).  Build one with the class methods rather
    than by hand.

    Attributes
    ----------
    Phi : ndarray, shape (nx, nx)
    theta : ndarray, shape (nx, nu)
    H : ndarray, shape (ny, nx)
    form : str
        ``"incremental"`` or ``"absolute"``.
    n : tuple of int
        Per output: the block holds ``Ym(k+d|k) .. Ym(k+d+n|k)``.
    r : tuple of ndarray
        Per output: last-row coefficients ``r_1 .. r_nr``.
    d : tuple of int
        Per output: known dead time shift of eq. 2.15 (samples).
    steady_state : bool
        Whether each block ends with the steady-state state of eq. 2.14.
    S_ss : ndarray or None, shape (ny, nu)
        Steady-state gains carried by the steady-state states.
    Ts : float or None
        Sampling interval (time units).
    Gamma : ndarray or None, shape (nx, nd)
        Measured-disturbance input matrix (ch. 5), when present.
    slow_roots : tuple of (ndarray or None)
        Per output: the exact roots of ``A2`` when the builder knew them (the
        plant's ``e^(p Ts)``, the ``1`` of an integrator, ...), or ``None``.
        :meth:`open_loop_poles` uses them while they still reproduce ``r``.
    settings : ModelSettings or None
        The ``[model]`` settings :meth:`from_plant` built it from (``None`` for a model
        built otherwise, e.g. from ``A2`` directly): what ``wb.review(model=<DualModel>)``
        writes into the ``[model]`` table.

    Examples
    --------
    >>> from workbench.model.plants import tf
    >>> m = DualModel.from_plant(tf([1.0], [1.0, 1.0], Ts=0.3), n=8, slow="exact")
    >>> m.nx, m.form, m.open_loop_poles()[-2:].real.round(4)    # e^-0.3 and the 1 of Delta
    (9, 'incremental', array([0.7408, 1.    ]))
    """

    Phi: np.ndarray
    theta: np.ndarray
    H: np.ndarray
    form: Form
    n: tuple[int, ...]
    r: tuple[np.ndarray, ...]
    d: tuple[int, ...]
    steady_state: bool = False
    S_ss: np.ndarray | None = None
    Ts: float | None = None
    Gamma: np.ndarray | None = None
    slow_roots: tuple = field(default=(), repr=False)
    _blocks: tuple[slice, ...] = field(default=(), repr=False)
    settings: ModelSettings | None = field(default=None, repr=False, compare=False)

    # ------------------------------------------------------------------ shape
    @property
    def nx(self) -> int:
        """Number of states."""
        return self.Phi.shape[0]

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return self.theta.shape[1]

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return self.H.shape[0]

    @property
    def blocks(self) -> tuple[slice, ...]:
        """State slice of each output block (including a steady-state state)."""
        return self._blocks

    def prediction_rows(self, j: int) -> slice:
        """State slice of output ``j``'s predictions ``Ym(k+d|k) .. Ym(k+d+n|k)``."""
        b = self._blocks[j]
        return slice(b.start, b.start + self.n[j] + 1)

    def ss_index(self, j: int) -> int:
        """Index of output ``j``'s steady-state state (eq. 2.14)."""
        if not self.steady_state:
            raise WorkbenchError("model: this dual model has no steady-state state (eq. 2.14)")
        return self._blocks[j].stop - 1

    # ------------------------------------------------------------- behaviour
    def markov(self, N: int) -> np.ndarray:
        """``H Phi^(i-1) theta`` for ``i = 1..N``, shape ``(N, ny, nu)``.

        These are the model's own step coefficients ``S_{d+i}`` (incremental form)
        or impulse coefficients ``h_{d+i}`` (absolute form).
        """
        out = np.zeros((N, self.ny, self.nu))
        v = self.theta.copy()
        for i in range(N):
            out[i] = self.H @ v
            v = self.Phi @ v
        return out

    def step(self, N: int) -> np.ndarray:
        """The model's step coefficients ``S_{d+1} .. S_{d+N}``, shape ``(N, ny, nu)``.

        For the absolute form these are cumulative sums of the impulse
        coefficients (the first ``d`` impulse coefficients are zero by the
        definition of the dead time).
        """
        m = self.markov(N)
        if self.form == "absolute":
            return np.cumsum(m, axis=0)
        return m

    def to_control(self):
        """The model as ``control.ss(Phi, theta, H, 0, dt=Ts)`` (python-control).

        The input is the model's ``v``: ``du`` for the incremental form (the impulse
        response is then the step data ``S``), ``u`` for the absolute form (the step
        response is ``S``).  The output ``H X(k)`` leads the measured output by the
        known dead time ``d`` (eq. 2.15).  Without a ``Ts`` the system is discrete with
        an unspecified sampling time (``dt=True``).

        Examples
        --------
        >>> import control, numpy as np
        >>> from workbench.model.dualmodel import DualModel
        >>> m = DualModel.dmc([0.5, 0.75, 0.875, 0.9375], n=3, Ts=1.0)
        >>> sys = m.to_control()
        >>> sys.nstates, sys.dt
        (4, 1.0)
        >>> np.asarray(control.impulse_response(sys, T=4).outputs)[1:]
        array([0.5   , 0.75  , 0.875 , 0.9375])
        """
        import control

        D = np.zeros((self.ny, self.nu))
        return control.ss(self.Phi, self.theta, self.H, D, dt=True if self.Ts is None else self.Ts)

    def observability_matrix(self, j: int = 0) -> np.ndarray:
        """``[H_j; H_j Phi; ..; H_j Phi^n_j]`` restricted to block ``j`` (eq. 2.17).

        For every dual model this is the identity ``I_(n_j+1)`` on the block's
        prediction states.
        """
        rows = self.prediction_rows(j)
        h = self.H[j].copy()
        out = []
        for _ in range(self.n[j] + 1):
            out.append(h[rows])
            h = h @ self.Phi
        return np.array(out)

    def open_loop_poles(self) -> np.ndarray:
        """Eigenvalues of Phi from its structure, without numerical eigensolving.

        Per output block: ``0`` with multiplicity ``n + 1 - nr`` (the shift block),
        the roots of ``z^nr - r_1 z^(nr-1) - .. - r_nr`` and ``1`` for a
        steady-state state.  The roots of the last row are taken exactly where the
        structure is known (:func:`last_row_roots`): the ``1`` of the increment
        ``Delta`` (eq. 2.13) and the builder's exact slow poles; anything else is
        computed with repeated roots as cluster means.
        """
        poles: list[np.ndarray] = []
        for j in range(self.ny):
            r = self.r[j]
            nr = r.size
            poles.append(np.zeros(self.n[j] + 1 - nr, dtype=complex))
            if nr:
                known = self.slow_roots[j] if j < len(self.slow_roots) else None
                poles.append(last_row_roots(r, self.form, known))
            if self.steady_state:
                poles.append(np.ones(1, dtype=complex))
        return np.concatenate(poles)

    # -------------------------------------------------------------- builders
    @classmethod
    def from_step(
        cls,
        S,
        n: int | Sequence[int],
        r,
        *,
        d: int | Sequence[int] = 0,
        form: Form = "incremental",
        steady_state: bool = False,
        S_ss=None,
        Ts: float | None = None,
        slow_poles=None,
    ) -> DualModel:
        """General builder from step coefficients (eqs. 2.13-2.16).

        Parameters
        ----------
        S : array_like, shape (N,) or (N, ny, nu)
            Step coefficients ``S_1 .. S_N`` (``S[0]`` is ``S_1``), with
            ``N >= d + n + 1`` for every output.
        n : int or sequence of int
            Prediction-state count minus one, per output.
        r : array_like or sequence of array_like
            Last-row coefficients ``r_1 .. r_nr`` per output (see
            :func:`r_from_A2`); ``nr <= n + 1``.
        d : int or sequence of int
            Known dead time shift (eq. 2.15), per output; ``"auto"`` is
            handled by :meth:`from_plant`.
        form : {"incremental", "absolute"}
            Eq. 2.13 (theta holds S) or eq. 2.16 (theta holds h = Delta S).
        steady_state : bool
            Append the steady-state state of eq. 2.14 to every output block.
        S_ss : array_like, shape (ny, nu), optional
            Steady-state gains for ``steady_state``; default ``S[-1]``.
        Ts : float, optional
            Sampling interval, kept for time axes.
        slow_poles : sequence, optional
            The exact roots of ``A2`` behind ``r`` (per output for MIMO; ``None``
            entries where unknown), kept so that :meth:`open_loop_poles` takes them
            exactly.  They must reproduce ``r`` (else a WorkbenchError).
        """
        S = _as_step_array(S)
        N, ny, nu = S.shape
        checks.choice(form, "form", ("incremental", "absolute"))
        ns = [checks.integer(v, "n", 0) for v in _per_output(n, ny, "n")]
        ds = [checks.integer(v, "d", 0) for v in _per_output(d, ny, "d")]
        if ny == 1:
            rs = [np.atleast_1d(np.asarray(r, dtype=float)).ravel()]
        else:
            r_list = r if (isinstance(r, (list, tuple)) and len(r) == ny
                           and not np.isscalar(r[0])) else [r] * ny
            rs = [np.atleast_1d(np.asarray(v, dtype=float)).ravel() for v in r_list]
        if steady_state and form != "incremental":
            raise WorkbenchError("steady_state: eq. 2.14 is defined for the incremental form only")
        if steady_state:
            S_ss = S[-1] if S_ss is None else np.broadcast_to(np.asarray(S_ss, float), (ny, nu))
        sizes = [ns[j] + 1 + int(steady_state) for j in range(ny)]
        nx = sum(sizes)
        Phi = np.zeros((nx, nx))
        theta = np.zeros((nx, nu))
        H = np.zeros((ny, nx))
        blocks = []
        start = 0
        S0 = np.zeros((1, ny, nu))
        h_all = np.diff(np.concatenate([S0, S]), axis=0)  # h_i = S_i - S_{i-1}, S_0 = 0
        for j in range(ny):
            nj, dj, rj = ns[j], ds[j], rs[j]
            if not np.all(np.isfinite(rj)):
                raise WorkbenchError(f"r[{j}]: coefficients must be finite")
            if rj.size > nj + 1:
                raise WorkbenchError(
                    f"n: output {j} needs n >= {rj.size - 1} to hold {rj.size} slow coefficients"
                )
            if N < dj + nj + 1:
                raise WorkbenchError(
                    f"S: output {j} needs at least d + n + 1 = {dj + nj + 1} step coefficients, "
                    f"got {N}"
                )
            m = nj + 1
            blk = slice(start, start + sizes[j])
            blocks.append(blk)
            P = Phi[blk, blk]
            P[np.arange(m - 1), np.arange(1, m)] = 1.0
            if rj.size:
                P[m - 1, m - rj.size: m] = rj[::-1]
            coeff = S if form == "incremental" else h_all
            theta[start: start + m, :] = coeff[dj: dj + m, j, :]
            if steady_state:
                P[m, m] = 1.0
                theta[start + m, :] = S_ss[j]
            H[j, start] = 1.0
            start += sizes[j]
        roots = _slow_roots_arg(slow_poles, ny, rs, form)
        return cls(
            Phi=Phi, theta=theta, H=H, form=form, n=tuple(ns), r=tuple(rs), d=tuple(ds),
            steady_state=steady_state,
            S_ss=None if not steady_state else np.array(S_ss, dtype=float),
            Ts=Ts, slow_roots=roots, _blocks=tuple(blocks),
        )

    @classmethod
    def dmc(cls, S, n, **kw) -> DualModel:
        """Full step-response (DMC) model, sec. 2.4.1: ``A2 = 1``, ``r_1 = 1``."""
        form = kw.get("form", "incremental")
        kw.setdefault("slow_poles", [])
        return cls.from_step(S, n, r_from_A2([1.0], form), **kw)

    @classmethod
    def integrating(cls, S, n, **kw) -> DualModel:
        """Integrating process, sec. 2.4.5: ``A2 = 1 - q^-1`` (``r = [2, -1]``)."""
        form = kw.get("form", "incremental")
        kw.setdefault("slow_poles", [1.0])
        return cls.from_step(S, n, r_from_A2([1.0, -1.0], form), **kw)

    @classmethod
    def unstable(cls, S, n, p: float, **kw) -> DualModel:
        """Exponentially unstable process, sec. 2.4.6: ``A2 = 1 - p q^-1``, ``p > 1``.

        ``r = [p + 1, -p]``.
        """
        if not np.isfinite(p) or abs(p) <= 1:
            raise WorkbenchError(f"p: expected an unstable real pole |p| > 1, got {p!r}")
        form = kw.get("form", "incremental")
        kw.setdefault("slow_poles", [float(p)])
        return cls.from_step(S, n, r_from_A2([1.0, -p], form), **kw)

    @classmethod
    def lightly_damped(cls, S, n, sigma: float, omega: float, **kw) -> DualModel:
        """Slow, lightly damped pair ``sigma +- j omega``, sec. 2.4.7.

        ``r = [1 + 2 sigma, -(sigma^2 + omega^2 + 2 sigma), sigma^2 + omega^2]``.
        """
        form = kw.get("form", "incremental")
        A2 = [1.0, -2.0 * sigma, sigma**2 + omega**2]
        kw.setdefault("slow_poles", [complex(sigma, omega), complex(sigma, -omega)])
        return cls.from_step(S, n, r_from_A2(A2, form), **kw)

    @classmethod
    def from_A2(cls, S, n, A2, **kw) -> DualModel:
        """Model with a chosen slow polynomial ``A2 = [1, a_1, ..]`` (per output for MIMO)."""
        form = kw.get("form", "incremental")
        S_arr = _as_step_array(S)
        ny = S_arr.shape[1]
        if ny > 1 and isinstance(A2, (list, tuple)) and not np.isscalar(A2[0]):
            r = [r_from_A2(a, form) for a in A2]
        else:
            r = r_from_A2(A2, form)
        return cls.from_step(S, n, r, **kw)

    @classmethod
    def from_plant(
        cls,
        plant,
        n: int | Sequence[int],
        *,
        slow="exact",
        Ts: float | None = None,
        form: Form = "incremental",
        delay="none",
        steady_state: bool = False,
    ) -> DualModel:
        """Dual model of a plant with exact ZOH step data.

        Parameters
        ----------
        plant : Plant or python-control system
        n : int or sequence of int
        slow : str or sequence
            ``"exact"``: ``A2`` is the plant's full discrete denominator (a
            common denominator per output row; the model is then exact for
            ``n >= max(n_a, n_b)``, sec. 2.2.3); ``"dmc"``: ``A2 = 1``; a
            sequence of slow poles (``z``-plane, per output for MIMO); or
            ``{"A2": [...]}`` with the coefficients directly.
        Ts : float, optional
            Sampling interval (default: the plant's).
        form : {"incremental", "absolute"}
        delay : "none" | "auto" | int | sequence of int
            Dead time shift of eq. 2.15 per output. ``"auto"`` takes the number
            of leading step coefficients that are exactly zero for every input
            of that output.
        steady_state : bool
            Add the steady-state state of eq. 2.14 (needs a finite plant gain).

        The model records these arguments (not the plant) in :attr:`settings`.
        """
        plant = as_plant(plant)
        Ts = plant._resolve_Ts(Ts)
        ny = plant.ny
        ns = [checks.integer(v, "n", 0) for v in _per_output(n, ny, "n")]
        step0 = np.atleast_2d(plant.step0(Ts))
        if np.any(step0 != 0):
            raise WorkbenchError(
                "plant: has direct feed-through (S_0 != 0); the dual model assumes y(k) "
                "depends on inputs up to k-1 (strictly proper ZOH plant)"
            )
        # enough data for the largest shift we might need
        probe = max(ns) + 2
        if isinstance(delay, str):
            if delay not in ("none", "auto"):
                raise WorkbenchError(f"delay: expected 'none', 'auto' or samples, got {delay!r}")
            if delay == "none":
                ds = [0] * ny
            else:
                Nprobe = probe + 200
                Sp = _as_step_array(plant.step(Nprobe, Ts))
                ds = []
                for j in range(ny):
                    nz = np.flatnonzero(np.any(Sp[:, j, :] != 0, axis=1))
                    ds.append(int(nz[0]) if nz.size else 0)
        else:
            ds = [checks.integer(v, "delay", 0) for v in _per_output(delay, ny, "delay")]
        N = max(ns[j] + ds[j] + 1 for j in range(ny))
        S = _as_step_array(plant.step(N, Ts))
        slow_poles = None
        if isinstance(slow, str):
            if slow == "exact":
                slow_poles = plant.discrete_poles(Ts)
                A2 = [A2_from_poles(p) for p in slow_poles]
            elif slow == "dmc":
                A2 = [np.ones(1)] * ny
                slow_poles = [np.zeros(0)] * ny
            else:
                raise WorkbenchError(
                    f"slow: expected 'exact', 'dmc', a list of poles or {{'A2': [...]}}, "
                    f"got {slow!r}"
                )
        elif isinstance(slow, dict):
            if "A2" not in slow:
                raise WorkbenchError("slow: a table must give 'A2' coefficients")
            A2 = list(slow["A2"]) if ny > 1 else [slow["A2"]]
            if len(A2) != ny:
                raise WorkbenchError(f"slow.A2: expected one polynomial per output ({ny})")
        else:
            poles = list(slow)
            if ny > 1 and poles and not np.isscalar(poles[0]):
                A2 = [A2_from_poles(p) for p in poles]
                slow_poles = [np.asarray(p, dtype=complex) for p in poles]
            else:
                A2 = [A2_from_poles(poles)] * ny
                slow_poles = [np.asarray(poles, dtype=complex)] * ny
        r = [r_from_A2(a, form) for a in A2]
        S_ss = None
        if steady_state:
            S_ss = np.atleast_2d(plant.dcgain())
            if not np.all(np.isfinite(S_ss)):
                raise WorkbenchError("steady_state: the plant has no finite steady-state gain")
        model = cls.from_step(
            S, ns, r if ny > 1 else r[0], d=ds, form=form, steady_state=steady_state,
            S_ss=S_ss, Ts=Ts, slow_poles=slow_poles if ny > 1 or slow_poles is None
            else slow_poles[0],
        )
        settings = ModelSettings(n=_frozen(n), slow=_frozen(slow), form=form,
                                 delay=_frozen(delay), steady_state=bool(steady_state))
        return replace(model, settings=settings)

    @classmethod
    def exact(cls, plant, n, **kw) -> DualModel:
        """Shorthand for :meth:`from_plant` with ``slow="exact"``."""
        return cls.from_plant(plant, n, slow="exact", **kw)

    @classmethod
    def block_companion(cls, plant: Plant, **kw) -> DualModel:
        """Block-companion DARMA realisation, sec. 2.4.2: ``n = n_a`` (needs ``n_a >= n_b``).

        For a :class:`~workbench.model.plants.DiscreteTF` ``B/A`` the last row holds
        all ``n_a + 1`` coefficients ``r_i = -(a_i - a_{i-1})`` of ``A Delta``.
        """
        plant = as_plant(plant)
        if plant.ny != 1 or plant.nu != 1:
            raise WorkbenchError("plant: the block-companion builder is SISO")
        poles = plant.discrete_poles(kw.get("Ts"))[0]
        na = poles.size
        if isinstance(plant, DiscreteTF):
            # B(q^-1) in A Delta y = B Delta u(k-1): one less than the q^-1 numerator degree
            nb = max(np.trim_zeros(plant.num, "b").size - 2 + plant.delay, 0)
            if nb > na:
                raise WorkbenchError(f"plant: block-companion form needs n_a >= n_b ({na} < {nb})")
        return cls.from_plant(plant, max(na, 1), slow="exact", **kw)


SLOW_ROOTS_RTOL = 1e-12
"""Relative inf-norm coefficient error up to which stored exact slow poles are taken
as the roots of a model's last row (a larger one: ``r`` was changed after building)."""


def _last_row_poly(r: np.ndarray) -> np.ndarray:
    return np.concatenate([[1.0], -np.asarray(r, dtype=float)])


def last_row_roots(r, form: Form = "incremental", slow_poles=None) -> np.ndarray:
    """Roots of ``z^nr - r_1 z^(nr-1) - .. - r_nr`` with the known structure taken exactly.

    ``slow_poles`` (the exact roots of ``A2``) are used when ``prod(z - p)`` (times
    ``z - 1`` for the incremental form's ``Delta``) reproduces the coefficients to
    :data:`SLOW_ROOTS_RTOL`.  Otherwise the roots are computed by
    :func:`workbench.base.roots.polynomial_roots`, with ``z = 1`` deflated exactly when the
    form is incremental and the coefficients sum to zero (``Delta`` divides
    ``A2 Delta``; residual test :data:`workbench.base.roots.KNOWN_ROOT_RTOL`), and repeated
    roots as cluster means.
    """
    r = np.asarray(r, dtype=float)
    p = None if slow_poles is None else np.asarray(slow_poles, dtype=complex).ravel()
    if r.ndim != 1:
        return _last_row_roots(r, form, p)
    # the same coefficients give the same roots: memoised on their bytes (by value)
    return _last_row_roots_of(r.tobytes(), form, None if p is None else p.tobytes()).copy()


@lru_cache(maxsize=256)
def _last_row_roots_of(r: bytes, form: Form, slow_poles: bytes | None) -> np.ndarray:
    """:func:`last_row_roots` of the coefficients and poles stored in ``r`` and
    ``slow_poles`` (float64 / complex128 bytes); read-only, callers get a copy."""
    p = None if slow_poles is None else np.frombuffer(slow_poles, dtype=complex)
    out = _last_row_roots(np.frombuffer(r, dtype=float), form, p)
    out.setflags(write=False)
    return out


def _last_row_roots(r: np.ndarray, form: Form, p: np.ndarray | None) -> np.ndarray:
    c = _last_row_poly(r)
    if c.size == 1:
        return np.zeros(0, dtype=complex)
    if p is not None:
        full = np.concatenate([p, [1.0]]) if form == "incremental" else p
        if full.size == c.size - 1:
            rebuilt = np.poly(full) if full.size else np.ones(1)
            err = np.max(np.abs(rebuilt - c)) / np.max(np.abs(c))
            if err <= SLOW_ROOTS_RTOL:
                return full.astype(complex)
    known = [1.0] if form == "incremental" and \
        abs(np.sum(c)) <= KNOWN_ROOT_RTOL * np.sum(np.abs(c)) else []
    return polynomial_roots(c, known).expanded()


def _slow_roots_arg(slow_poles, ny: int, rs: list, form: Form) -> tuple:
    """Validate ``slow_poles`` of :meth:`DualModel.from_step` against ``r`` (per output)."""
    if slow_poles is None:
        return ()
    if ny > 1 and isinstance(slow_poles, (list, tuple)) and len(slow_poles) == ny and \
            all(p is None or not np.isscalar(p) for p in slow_poles):
        per = list(slow_poles)
    else:
        per = [slow_poles] * ny
    out = []
    for j, p in enumerate(per):
        if p is None:
            out.append(None)
            continue
        arr = np.asarray(p, dtype=complex).ravel()
        if not np.all(np.isfinite(arr)):
            raise WorkbenchError(f"slow_poles[{j}]: poles must be finite")
        got = last_row_roots(rs[j], form, arr)
        full = np.concatenate([arr, [1.0]]) if form == "incremental" else arr
        if got.size != full.size or not np.array_equal(got, full.astype(complex)):
            raise WorkbenchError(
                f"slow_poles[{j}]: the poles do not reproduce r[{j}] (A2 = prod(1 - p q^-1) "
                f"must give the last-row coefficients to {SLOW_ROOTS_RTOL:g})")
        out.append(arr)
    return tuple(out)


