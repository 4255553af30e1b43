"""Process descriptions and their exact zero-order-hold step / impulse data.

Three plant kinds cover the thesis:

* :class:`ContinuousTF` -- a continuous SISO transfer function ``num(s)/den(s)``
  with any real dead time ``delay`` (time units, not necessarily a multiple of
  the sampling interval);
* :class:`DiscreteTF` -- a discrete SISO transfer function in the backward
  shift operator ``q^-1`` (``num = [b0, b1, ..]``, ``den = [1, a1, ..]``);
* :class:`MIMOPlant` -- a matrix of SISO plants (outputs x inputs).

Step-data convention (DESIGN.md): ``step(N)[0]`` is ``S_1``, the response one
sample after a unit step applied at ``t = 0``; ``S_i`` is the continuous unit
step response sampled at ``t = i*Ts``.  A zero-order hold keeps a step a step,
so the sampled continuous response *is* the ZOH discrete step response, also
for a fractional dead time.  The continuous response is evaluated with one
matrix exponential of an augmented state-space matrix (exact for integrating
and unstable plants too; no ``A^-1`` is formed).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.signal

from workbench.base import checks
from workbench.base.errors import WorkbenchError
from workbench.base.roots import polynomial_roots
from workbench.base.tol import SAMPLE_RTOL

__all__ = [
    "Plant",
    "ContinuousTF",
    "DiscreteTF",
    "MIMOPlant",
    "StepData",
    "tf",
    "dtf",
    "mimo",
    "from_control",
    "as_plant",
    "dead_time_samples",
    "first_response_index",
    "plant_ss",
    "realization",
    "delay_line",
    "plant_poles",
]


def _coeffs(values: Sequence[float], name: str) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if arr.ndim != 1 or arr.size == 0:
        raise WorkbenchError(f"{name}: expected a non-empty list of numbers, got {values!r}")
    if not np.all(np.isfinite(arr)):
        raise WorkbenchError(f"{name}: coefficients must be finite, got {values!r}")
    return arr


class Plant:
    """Common interface of the SISO and MIMO plants.

    Attributes
    ----------
    ny, nu : int
        Number of outputs and inputs.
    Ts : float or None
        Default sampling interval (time units); ``None`` for a continuous plant
        created without one.

    Examples
    --------
    >>> from workbench.model.plants import dtf
    >>> g = dtf([0.0, 0.5], [1.0, -0.5], Ts=1.0)      # 0.5 q^-1 / (1 - 0.5 q^-1)
    >>> g.step(3), g.impulse(3), float(g.dcgain())
    (array([0.5  , 0.75 , 0.875]), array([0.5  , 0.25 , 0.125]), 1.0)
    """

    ny: int = 1
    nu: int = 1
    Ts: float | None = None

    def _resolve_Ts(self, Ts: float | None) -> float:
        Ts = self.Ts if Ts is None else Ts
        if Ts is None or not np.isfinite(Ts) or Ts <= 0:
            raise WorkbenchError(f"Ts: expected a positive sampling interval, got {Ts!r}")
        return float(Ts)

    def step(self, N: int, Ts: float | None = None) -> np.ndarray:
        """Unit-step coefficients ``S_1 .. S_N``.

        Returns shape ``(N,)`` for a SISO plant and ``(N, ny, nu)`` for MIMO.
        """
        raise NotImplementedError

    def step0(self, Ts: float | None = None) -> np.ndarray:
        """``S_0``, the response at the instant of the step (direct feed-through)."""
        raise NotImplementedError

    def impulse(self, N: int, Ts: float | None = None) -> np.ndarray:
        """ZOH pulse-response coefficients ``h_1 .. h_N`` with ``h_i = S_i - S_{i-1}``.

        These are the coefficients of the absolute-input dual model (eq. 2.16).
        """
        N = checks.integer(N, "N", 1)
        S = self.step(N, Ts)
        S0 = self.step0(Ts)
        prev = np.concatenate([S0[None, ...] if np.ndim(S0) else np.array([S0]), S[:-1]])
        return S - prev

    def dcgain(self) -> np.ndarray:
        """Steady-state gain (``inf`` for an integrating channel)."""
        raise NotImplementedError

    def discrete_poles(self, Ts: float | None = None) -> list[np.ndarray]:
        """Poles of the ZOH discretization, one array per output row (union over inputs)."""
        raise NotImplementedError

    def realization(self, Ts: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ZOH state space ``(A_p, B_p, C_p)`` at ``Ts`` on the absolute input (no ``D``).

        The one realization of the library (:func:`realization`): minimal for a SISO
        plant, an exact fractional dead time as past-input states, measured step data
        as a FIR.  ``Ts`` defaults to the plant's own.

        Examples
        --------
        >>> from workbench.model.plants import tf
        >>> A, B, C = tf([1.0], [1.0, 1.0], delay=0.45).realization(0.3)  # 1.5 samples delay
        >>> A.shape, round(float(A[0, 0]), 6)                # e^-0.3 and two past-input states
        ((3, 3), 0.740818)
        """
        return realization(self, self._resolve_Ts(Ts))

    def to_control(self, Ts: float | None = None):
        """The plant as a python-control system.

        Without ``Ts``: the plant in its own domain -- a continuous plant without dead
        time as ``control.tf`` in ``s``; a discrete one as ``control.tf`` in ``z`` with
        the dead time as ``z^-d`` (``dt = Ts``); step data as the FIR ``control.ss``; a
        MIMO plant as one ``control.ss`` stacking its channels.  A continuous dead time
        has no rational form: it is an error that names ``realization(Ts)``.  With
        ``Ts``: the exact ZOH
        discretisation ``control.ss(A_p, B_p, C_p, 0, dt=Ts)`` of :meth:`realization`
        (any plant, any dead time).

        Examples
        --------
        >>> import control
        >>> import numpy as np
        >>> from workbench.model.plants import dtf, tf
        >>> sys = dtf([0.0, 0.5], [1.0, -0.5], Ts=1.0, delay=1).to_control()
        >>> sys.dt, np.sort(sys.poles().real)                 # z = 0.5 and the z^-1 of the delay
        (1.0, array([0. , 0.5]))
        >>> tf([1.0], [1.0, 1.0], delay=0.45).to_control()  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        workbench.base.errors.WorkbenchError: plant: ... use plant.realization(Ts) ...
        >>> tf([1.0], [1.0, 1.0], delay=0.45).to_control(Ts=0.3).nstates
        3
        """
        import control

        if Ts is not None:
            Ts = self._resolve_Ts(Ts)
            A, B, C = self.realization(Ts)
            return control.ss(A, B, C, np.zeros((C.shape[0], B.shape[1])), dt=Ts)
        return self._to_control(control)

    def _to_control(self, control):
        raise NotImplementedError


@dataclass(eq=False)
class ContinuousTF(Plant):
    """Continuous SISO transfer function ``num(s)/den(s) * exp(-delay*s)``.

    Parameters
    ----------
    num, den : sequence of float
        Polynomial coefficients in descending powers of ``s``; ``den`` must
        not be of lower degree than ``num`` (a proper plant).
    delay : float
        Dead time in time units, any real value ``>= 0``.
    Ts : float, optional
        Default sampling interval used by :meth:`step` when none is passed.
    """

    num: Sequence[float]
    den: Sequence[float]
    delay: float = 0.0
    Ts: float | None = None
    _ss: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        num = np.trim_zeros(_coeffs(self.num, "num"), "f")
        den = np.trim_zeros(_coeffs(self.den, "den"), "f")
        if den.size == 0:
            raise WorkbenchError("den: the denominator is identically zero")
        if num.size == 0:
            num = np.zeros(1)
        if num.size > den.size:
            raise WorkbenchError(
                f"num: degree {num.size - 1} exceeds den degree {den.size - 1}; "
                "expected a proper transfer function"
            )
        if not np.isfinite(self.delay) or self.delay < 0:
            raise WorkbenchError(f"delay: expected a real dead time >= 0, got {self.delay!r}")
        if self.Ts is not None and (not np.isfinite(self.Ts) or self.Ts <= 0):
            raise WorkbenchError(f"Ts: expected a positive sampling interval, got {self.Ts!r}")
        self.num, self.den = num / den[0], den / den[0]
        self.delay = float(self.delay)
        self._ss = scipy.signal.tf2ss(self.num, self.den)

    def response(self, t: np.ndarray) -> np.ndarray:
        """Continuous unit-step response ``y(t)`` including the dead time.

        Uses ``expm([[A, B], [0, 0]] * tau)`` whose upper-right block is
        ``int_0^tau exp(A s) ds B``, so integrators need no special case.
        """
        A, B, C, D = self._ss
        t = np.asarray(t, dtype=float)
        tau = t - self.delay
        y = np.zeros_like(tau)
        nx = A.shape[0]
        if nx == 0:
            return np.where(tau >= 0, float(np.squeeze(D)), 0.0)
        aug = np.zeros((nx + 1, nx + 1))
        aug[:nx, :nx] = A
        aug[:nx, nx:] = B
        for idx, ti in np.ndenumerate(tau):
            if ti < 0:
                continue
            E = scipy.linalg.expm(aug * ti)
            y[idx] = float((C @ E[:nx, nx:]).item() + np.squeeze(D))
        return y

    def step(self, N: int, Ts: float | None = None) -> np.ndarray:
        N = checks.integer(N, "N", 1)
        Ts = self._resolve_Ts(Ts)
        A, B, C, D = self._ss
        nx = A.shape[0]
        d = float(np.squeeze(D))
        if nx == 0:
            t = np.arange(1, N + 1) * Ts
            return np.where(t >= self.delay, d, 0.0)
        # Exact ZOH recursion: x_{i+1} = Ad x_i + Bd (unit step input), started at the
        # first sample after the dead time; the fractional part enters once.
        aug = np.zeros((nx + 1, nx + 1))
        aug[:nx, :nx] = A
        aug[:nx, nx:] = B
        E = scipy.linalg.expm(aug * Ts)
        Ad, Bd = E[:nx, :nx], E[:nx, nx:]
        out = np.zeros(N)
        # first sample i >= 1 with i*Ts >= delay; the step has then acted for `frac` time units
        whole, f = dead_time_samples(self.delay, Ts)
        first = max(1, whole) if f == 0.0 else whole + 1
        frac = 0.0 if f == 0.0 and whole >= 1 else first * Ts - self.delay
        if first > N:
            return out
        Ef = scipy.linalg.expm(aug * frac)
        x = Ef[:nx, nx:].copy()
        for i in range(first, N + 1):
            out[i - 1] = float((C @ x).item() + d)
            x = Ad @ x + Bd
        return out

    def step0(self, Ts: float | None = None) -> np.ndarray:
        return np.float64(float(np.squeeze(self._ss[3])) if self.delay == 0 else 0.0)

    def _to_control(self, control):
        if self.delay > 0:
            raise WorkbenchError(
                f"plant: the dead time {self.delay:g} of a continuous plant has no rational "
                "python-control form; use plant.realization(Ts) (exact ZOH, the dead time as "
                "past-input states) or plant.to_control(Ts=...) for its control.ss")
        return control.tf(self.num, self.den)

    def dcgain(self) -> np.ndarray:
        if abs(self.den[-1]) == 0:
            return np.float64(np.inf)
        return np.float64(self.num[-1] / self.den[-1])

    def discrete_poles(self, Ts: float | None = None) -> list[np.ndarray]:
        """``e^(p Ts)`` of the roots ``p`` of ``den``: ``s = 0`` exact, repeated poles as
        cluster means (:func:`workbench.base.roots.polynomial_roots`)."""
        Ts = self._resolve_Ts(Ts)
        return [np.exp(polynomial_roots(self.den).expanded() * Ts)]


@dataclass(eq=False)
class DiscreteTF(Plant):
    """Discrete SISO transfer function in ``q^-1``.

    ``y(k) = (b0 + b1 q^-1 + ..)/(1 + a1 q^-1 + ..) q^-delay u(k)``.

    Parameters
    ----------
    num : sequence of float
        ``[b0, b1, ..]``; a leading ``0`` is the usual one-sample ZOH delay.
    den : sequence of float
        ``[1, a1, ..]`` (normalised so the leading coefficient is 1).
    Ts : float
        Sampling interval (time units), used only for time axes.
    delay : int
        Extra dead time in whole samples.
    """

    num: Sequence[float]
    den: Sequence[float]
    Ts: float | None = 1.0
    delay: int = 0

    def __post_init__(self) -> None:
        num = _coeffs(self.num, "num")
        den = _coeffs(self.den, "den")
        if den[0] == 0:
            raise WorkbenchError("den: the leading coefficient (of q^0) must be non-zero")
        if isinstance(self.delay, bool) or int(self.delay) != self.delay or self.delay < 0:
            raise WorkbenchError(
                f"delay: expected a whole number of samples >= 0, got {self.delay!r}"
            )
        if self.Ts is not None and (not np.isfinite(self.Ts) or self.Ts <= 0):
            raise WorkbenchError(f"Ts: expected a positive sampling interval, got {self.Ts!r}")
        self.num, self.den = num / den[0], den / den[0]
        self.delay = int(self.delay)

    def step(self, N: int, Ts: float | None = None) -> np.ndarray:
        N = checks.integer(N, "N", 1)
        u = np.ones(N + 1)
        y = scipy.signal.lfilter(self.num, self.den, u)
        y = np.concatenate([np.zeros(self.delay), y])[: N + 1]
        return y[1:]

    def step0(self, Ts: float | None = None) -> np.ndarray:
        return np.float64(self.num[0] if self.delay == 0 else 0.0)

    def _to_control(self, control):
        # q^-1 polynomials times z^L (L the larger degree) are z polynomials; z^-d in den
        L = max(self.num.size, self.den.size) - 1
        num_z = np.pad(self.num, (0, L + 1 - self.num.size))
        den_z = np.pad(self.den, (0, L + 1 - self.den.size + self.delay))
        return control.tf(num_z, den_z, True if self.Ts is None else self.Ts)

    def dcgain(self) -> np.ndarray:
        s = self.den.sum()
        if s == 0:
            return np.float64(np.inf)
        return np.float64(self.num.sum() / s)

    def discrete_poles(self, Ts: float | None = None) -> list[np.ndarray]:
        """Roots of ``z^na + a1 z^(na-1) + ..``; repeated poles as cluster means."""
        if self.den.size <= 1:
            return [np.zeros(0)]
        return [polynomial_roots(self.den).expanded()]


@dataclass(eq=False)
class StepData(Plant):
    """A SISO plant known only by measured unit-step coefficients ``S_1 .. S_N``.

    Parameters
    ----------
    S : sequence of float
        Step coefficients, ``S[0] = S_1`` (DESIGN.md convention).
    Ts : float
        Sampling interval the data were taken at.
    hold : bool
        Beyond ``N`` samples, hold ``S_N`` (the DMC assumption of a settled,
        stable response, sec. 2.2.1).  With ``hold=False`` asking for more
        samples than measured is an error.

    Examples
    --------
    >>> from workbench.model.plants import StepData
    >>> StepData([0.2, 0.5, 0.7], Ts=1.0).step(5)        # S_N held beyond the data
    array([0.2, 0.5, 0.7, 0.7, 0.7])
    """

    S: Sequence[float]
    Ts: float | None = 1.0
    hold: bool = True

    def __post_init__(self) -> None:
        self.S = _coeffs(self.S, "S")
        if self.Ts is None or not np.isfinite(self.Ts) or self.Ts <= 0:
            raise WorkbenchError(f"Ts: expected a positive sampling interval, got {self.Ts!r}")

    def step(self, N: int, Ts: float | None = None) -> np.ndarray:
        N = checks.integer(N, "N", 1)
        if Ts is not None and not np.isclose(Ts, self.Ts):
            raise WorkbenchError(f"Ts: step data were sampled at Ts = {self.Ts}, not {Ts}")
        if N <= self.S.size:
            return self.S[:N].copy()
        if not self.hold:
            raise WorkbenchError(f"N: only {self.S.size} step coefficients were measured, not {N}")
        return np.concatenate([self.S, np.full(N - self.S.size, self.S[-1])])

    def step0(self, Ts: float | None = None) -> np.ndarray:
        return np.float64(0.0)

    def _to_control(self, control):
        A, B, C = _step_fir(self, self._resolve_Ts(None))
        return control.ss(A, B, C, np.zeros((1, 1)), dt=self.Ts)

    def dcgain(self) -> np.ndarray:
        return np.float64(self.S[-1])

    def discrete_poles(self, Ts: float | None = None) -> list[np.ndarray]:
        raise WorkbenchError(
            "slow: step data carry no denominator; use slow = 'dmc', slow poles, or a fitted "
            "slow model"
        )


class MIMOPlant(Plant):
    """A matrix of SISO plants, ``G[i][j]`` from input ``j`` to output ``i``.

    Parameters
    ----------
    channels : list of list of Plant
        Rows are outputs, columns inputs; every entry is a SISO plant.
    Ts : float, optional
        Default sampling interval (overrides the channels' own defaults).
    """

    def __init__(self, channels: Sequence[Sequence[Plant]], Ts: float | None = None) -> None:
        rows = [list(r) for r in channels]
        if not rows or not rows[0] or any(len(r) != len(rows[0]) for r in rows):
            raise WorkbenchError("channels: expected a non-empty rectangular matrix of plants")
        for i, r in enumerate(rows):
            for j, g in enumerate(r):
                if not isinstance(g, (ContinuousTF, DiscreteTF, StepData)):
                    raise WorkbenchError(f"channels[{i}][{j}]: expected a SISO plant, got {g!r}")
        self.channels = rows
        self.ny, self.nu = len(rows), len(rows[0])
        if Ts is None:
            ts = {g.Ts for r in rows for g in r if g.Ts is not None}
            Ts = ts.pop() if len(ts) == 1 else None
        self.Ts = Ts

    def __repr__(self) -> str:
        return f"MIMOPlant({self.ny}x{self.nu}, Ts={self.Ts})"

    def step(self, N: int, Ts: float | None = None) -> np.ndarray:
        N = checks.integer(N, "N", 1)
        Ts = self._resolve_Ts(Ts)
        out = np.zeros((N, self.ny, self.nu))
        for i, r in enumerate(self.channels):
            for j, g in enumerate(r):
                out[:, i, j] = g.step(N, Ts)
        return out

    def step0(self, Ts: float | None = None) -> np.ndarray:
        return np.array([[g.step0(Ts) for g in r] for r in self.channels], dtype=float)

    def _to_control(self, control):
        # one SISO control.ss per channel (python-control converts SISO without slycot),
        # stacked as realization() stacks them: block-diagonal A, B routes input j,
        # C sums row i; D the channels' feed-through
        systems = [[control.ss(g._to_control(control)) for g in r] for r in self.channels]
        dts = {sys.dt for r in systems for sys in r}
        if len(dts) > 1:
            raise WorkbenchError(
                f"plant: the channels have different sampling (dt = {sorted(map(str, dts))}); "
                "use plant.to_control(Ts=...) for one discrete control.ss")
        n = sum(sys.nstates for r in systems for sys in r)
        A, B, C = np.zeros((n, n)), np.zeros((n, self.nu)), np.zeros((self.ny, n))
        D = np.zeros((self.ny, self.nu))
        o = 0
        for i, r in enumerate(systems):
            for j, sys in enumerate(r):
                m = sys.nstates
                A[o:o + m, o:o + m] = sys.A
                B[o:o + m, j] = np.asarray(sys.B)[:, 0]
                C[i, o:o + m] = np.asarray(sys.C)[0]
                D[i, j] = float(np.asarray(sys.D)[0, 0])
                o += m
        return control.ss(A, B, C, D, dt=dts.pop())

    def dcgain(self) -> np.ndarray:
        return np.array([[g.dcgain() for g in r] for r in self.channels], dtype=float)

    def discrete_poles(self, Ts: float | None = None) -> list[np.ndarray]:
        Ts = self._resolve_Ts(Ts)
        out = []
        for r in self.channels:
            out.append(_merge_repeated([g.discrete_poles(Ts)[0] for g in r]))
        return out


def _merge_repeated(channels: Sequence[np.ndarray], rtol: float = 1e-12) -> np.ndarray:
    """Poles of a common denominator of one output row (the least common multiple).

    A pole shared by several channels (within relative ``rtol``) is kept with its
    largest multiplicity in any one channel, so a repeated pole of one channel
    stays repeated.
    """
    kept: list[complex] = []
    mult: list[int] = []
    for poles in channels:
        here: list[complex] = []
        count: list[int] = []
        for p in np.asarray(poles, dtype=complex).ravel():
            for k, q in enumerate(here):
                if abs(p - q) <= rtol * max(1.0, abs(q)):
                    count[k] += 1
                    break
            else:
                here.append(p)
                count.append(1)
        for p, m in zip(here, count, strict=True):
            for k, q in enumerate(kept):
                if abs(p - q) <= rtol * max(1.0, abs(q)):
                    mult[k] = max(mult[k], m)
                    break
            else:
                kept.append(p)
                mult.append(m)
    out = np.repeat(np.array(kept, dtype=complex), mult) if kept else np.zeros(0, dtype=complex)
    return out if np.any(out.imag) else out.real


def tf(num: Sequence[float], den: Sequence[float], delay: float = 0.0,
       Ts: float | None = None) -> ContinuousTF:
    """Continuous SISO plant ``num(s)/den(s) e^{-delay s}`` (see :class:`ContinuousTF`).

    Examples
    --------
    >>> g = tf([1.0], [1.0, 1.0], Ts=0.3)                 # 1/(s+1), sampled at 0.3
    >>> g.step(3).round(4)
    array([0.2592, 0.4512, 0.5934])
    """
    return ContinuousTF(num, den, delay, Ts)


def dtf(num: Sequence[float], den: Sequence[float], Ts: float = 1.0, delay: int = 0) -> DiscreteTF:
    """Discrete SISO plant in ``q^-1`` (see :class:`DiscreteTF`).

    Examples
    --------
    >>> g = dtf([0.0, 0.5], [1.0, -0.5], Ts=1.0)         # 0.5 q^-1 / (1 - 0.5 q^-1)
    >>> g.step(4)
    array([0.5   , 0.75  , 0.875 , 0.9375])
    """
    return DiscreteTF(num, den, Ts, delay)


def mimo(channels: Sequence[Sequence[Plant]], Ts: float | None = None) -> MIMOPlant:
    """MIMO plant from a matrix of SISO plants (see :class:`MIMOPlant`).

    Examples
    --------
    >>> G = mimo([[tf([1.0], [1.0, 1.0]), tf([2.0], [1.0, 1.0], delay=0.3)]], Ts=0.3)
    >>> G.ny, G.nu, G.step(2).shape                       # (N, ny, nu)
    (1, 2, (2, 1, 2))
    """
    return MIMOPlant(channels, Ts)


def from_control(sys, delay: float | Sequence[Sequence[float]] = 0.0,
                 Ts: float | None = None) -> Plant:
    """Convert a python-control ``TransferFunction`` or ``StateSpace``.

    Continuous systems (``dt == 0``) become :class:`ContinuousTF` (``delay`` in
    time units; ``Ts`` their default sampling interval); discrete ones become
    :class:`DiscreteTF` in ``q^-1`` with ``delay`` in samples and the system's ``dt``
    as ``Ts``.  A discrete system with an unspecified sampling time (``dt=True``)
    needs ``Ts``; a given ``Ts`` must equal a specified ``dt``.  MIMO systems become
    a :class:`MIMOPlant`; ``delay`` may then be a matrix (outputs x inputs).

    Examples
    --------
    >>> import control
    >>> from_control(control.tf([1.0], [1.0, -0.5], dt=0.1))
    DiscreteTF(num=array([0., 1.]), den=array([ 1. , -0.5]), Ts=0.1, delay=0)
    >>> from_control(control.tf([1.0], [1.0, -0.5], dt=True))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    workbench.base.errors.WorkbenchError: Ts: the system has an unspecified sampling time ...
    >>> from_control(control.tf([1.0], [1.0, -0.5], dt=True), Ts=0.1).Ts
    0.1
    """
    import control

    if isinstance(sys, control.StateSpace):
        sys = control.ss2tf(sys)
    if not isinstance(sys, control.TransferFunction):
        raise WorkbenchError(f"sys: expected a control.TransferFunction or StateSpace, got {sys!r}")
    ny, nu = sys.noutputs, sys.ninputs
    dmat = np.broadcast_to(np.asarray(delay, dtype=float), (ny, nu))
    dt = sys.dt
    if Ts is not None:
        Ts = checks.real(Ts, "Ts", lo=0.0, open_lo=True)
    if dt is True:
        if Ts is None:
            raise WorkbenchError("Ts: the system has an unspecified sampling time (dt=True); "
                                 "pass Ts=")
        dt = Ts
    elif dt not in (0, None, False) and Ts is not None and Ts != float(dt):
        raise WorkbenchError(f"Ts: {Ts:g} differs from the system's sampling time dt = {dt:g}")
    rows: list[list[Plant]] = []
    for i in range(ny):
        row: list[Plant] = []
        for j in range(nu):
            num = np.asarray(sys.num[i][j], dtype=float)
            den = np.asarray(sys.den[i][j], dtype=float)
            if dt in (0, None, False):
                row.append(ContinuousTF(num, den, float(dmat[i, j]), Ts))
            else:
                # z-polynomials -> q^-1: divide by z^deg(den); num padded in front.
                num = np.trim_zeros(num, "f")
                den = np.trim_zeros(den, "f")
                pad = den.size - num.size
                if pad < 0:
                    raise WorkbenchError("sys: discrete transfer function is not proper")
                num_q = np.concatenate([np.zeros(pad), num])
                row.append(DiscreteTF(num_q, den, float(dt), int(round(dmat[i, j]))))
        rows.append(row)
    if ny == 1 and nu == 1:
        return rows[0][0]
    return MIMOPlant(rows)


def as_plant(obj) -> Plant:
    """Accept a workbench plant or a python-control system.

    Examples
    --------
    >>> import control
    >>> as_plant(control.tf([1.0], [1.0, 1.0]))
    ContinuousTF(num=array([1.]), den=array([1., 1.]), delay=0.0, Ts=None)
    """
    if isinstance(obj, Plant):
        return obj
    try:
        import control
    except ImportError:  # pragma: no cover - control is a hard dependency
        control = None
    if control is not None and isinstance(obj, (control.TransferFunction, control.StateSpace)):
        return from_control(obj)
    raise WorkbenchError(
        f"plant: expected a workbench plant or a python-control system, got {obj!r}"
    )


# ------------------------------------------------------------------ dead time, sampled


def dead_time_samples(delay: float, Ts: float) -> tuple[int, float]:
    """A dead time in samples: ``delay = (whole + frac) Ts`` with ``0 <= frac < 1``.

    The one place the library divides a dead time by the sampling time: ``delay / Ts``
    within :data:`~workbench.base.tol.SAMPLE_RTOL` of an integer is that integer
    (``frac = 0``; ``0.3 / 0.1`` is ``2.9999999999999996`` in floating point).

    Examples
    --------
    >>> dead_time_samples(0.3, 0.1)
    (3, 0.0)
    >>> whole, frac = dead_time_samples(2.5, 1.0); whole, round(frac, 12)
    (2, 0.5)
    """
    delay = checks.real(delay, "delay", lo=0.0)
    Ts = checks.real(Ts, "Ts", lo=0.0, open_lo=True)
    ratio = delay / Ts
    whole = int(np.floor(ratio + SAMPLE_RTOL))
    frac = ratio - whole
    return whole, (0.0 if frac <= SAMPLE_RTOL else float(frac))


def first_response_index(delay: float, Ts: float) -> int:
    """Index ``k`` of the first step coefficient ``S_k`` a strictly proper continuous plant
    with this dead time can have non-zero: the first sample *after* the dead time (at a
    whole number of samples ``S`` is still zero at that instant), ``whole + 1``.

    Examples
    --------
    >>> [first_response_index(delay, 1.0) for delay in (0.0, 2.0, 1.5)]
    [1, 3, 2]
    """
    return dead_time_samples(delay, Ts)[0] + 1


# ------------------------------------------------- state-space realizations at a Ts


def plant_ss(plant, Ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimal ZOH state space ``(A_p, B_p, C_p)`` of a strictly proper SISO plant.

    A continuous plant ``num/den e^(-delay s)`` is realised by ``tf2ss`` and
    discretised with ``scipy.signal.cont2discrete(..., method="zoh")``.  A dead
    time ``delay = (d + f) Ts`` (``d`` integer, ``0 <= f < 1``) adds the past
    inputs as states, with the modified-z split
    ``x(k+1) = A x + G0 u(k-d) + G1 u(k-d-1)`` for ``f > 0``.  A
    :class:`~workbench.model.plants.DiscreteTF` in ``q^-1`` is realised with
    ``tf2ss`` directly (its whole-sample ``delay`` as past inputs).

    Parameters
    ----------
    plant : Plant or python-control system (SISO)
    Ts : float
        Sampling interval (time units).

    Returns
    -------
    (A_p, B_p, C_p) : ndarrays of shape (np, np), (np, 1), (1, np)
    """
    plant = as_plant(plant)
    if plant.ny != 1 or plant.nu != 1:
        raise WorkbenchError("plant: the loop helper is SISO (got a MIMO plant)")
    if isinstance(plant, DiscreteTF):
        num = np.asarray(plant.num, dtype=float)
        den = np.asarray(plant.den, dtype=float)
        if num[0] != 0:
            raise WorkbenchError("plant: expected b0 = 0 (a strictly proper discrete plant)")
        size = max(num.size, den.size)
        num = np.pad(num, (0, size - num.size))
        den = np.pad(den, (0, size - den.size))
        with warnings.catch_warnings():  # b0 = 0 is the point, not a bad coefficient
            warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
            A, B, C, _ = scipy.signal.tf2ss(num, den)
        return delay_line(A, B, np.zeros_like(B), C, plant.delay)
    if not isinstance(plant, ContinuousTF):  # pragma: no cover - as_plant covers the kinds
        raise WorkbenchError(f"plant: unsupported plant {plant!r}")
    if len(plant.num) == len(plant.den) and plant.num[0] != 0:
        raise WorkbenchError("plant: expected a strictly proper plant (no direct feed-through)")
    Ac, Bc, Cc, _ = scipy.signal.tf2ss(plant.num, plant.den)
    d, f = dead_time_samples(plant.delay, Ts)
    if f == 0.0:
        A, B, C, _, _ = scipy.signal.cont2discrete((Ac, Bc, Cc, np.zeros((1, 1))), Ts, "zoh")
        return delay_line(A, B, np.zeros_like(B), C, d)
    nx = Ac.shape[0]
    aug = np.zeros((nx + 1, nx + 1))
    aug[:nx, :nx] = Ac
    aug[:nx, nx:] = Bc

    def phi_gamma(tau: float):
        E = scipy.linalg.expm(aug * tau)
        return E[:nx, :nx], E[:nx, nx:]

    # u(k-d-1) acts during the first f Ts of the interval, u(k-d) during the last (1 - f) Ts
    Ad, _ = phi_gamma(Ts)
    Ea, G0 = phi_gamma((1.0 - f) * Ts)
    _, Gf = phi_gamma(f * Ts)
    return delay_line(Ad, G0, Ea @ Gf, Cc, d)


def _step_fir(plant: StepData, Ts: float):
    """FIR realisation of measured step data on the absolute input (``h_i = S_i - S_(i-1)``).

    States are the past inputs ``u(k-1) .. u(k-N)``; beyond ``N`` samples the
    response is taken as settled (``S_N`` held, :class:`~workbench.model.plants.StepData`).
    """
    S = np.asarray(plant.step(len(plant.S), Ts), dtype=float)
    h = np.diff(np.concatenate([[0.0], S]))
    N = h.size
    A = np.eye(N, k=-1)
    B = np.zeros((N, 1))
    B[0, 0] = 1.0
    return A, B, h.reshape(1, N)


def realization(plant, Ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State space ``(A_p, B_p, C_p)`` of any plant on the absolute input ``u``.

    SISO continuous / discrete plants use :func:`plant_ss` (minimal ZOH, exact
    fractional dead time); measured step data a FIR on ``u`` (:func:`_step_fir`);
    a :class:`~workbench.model.plants.MIMOPlant` stacks one realisation per channel
    (block diagonal ``A_p``; ``B_p`` routes input ``j`` to the channels of column
    ``j``; ``C_p`` sums the channels of row ``i``).  Not minimal for MIMO, which
    does not matter for simulation.

    Returns
    -------
    (A_p, B_p, C_p) : ndarrays of shape (np, np), (np, nu), (ny, np)
    """
    plant = as_plant(plant)
    channels = plant.channels if isinstance(plant, MIMOPlant) else [[plant]]
    ny, nu = len(channels), len(channels[0])
    blocks = []
    for i, row in enumerate(channels):
        for j, g in enumerate(row):
            A, B, C = _step_fir(g, Ts) if isinstance(g, StepData) else plant_ss(g, Ts)
            blocks.append((i, j, A, B, C))
    n = sum(b[2].shape[0] for b in blocks)
    Ap, Bp, Cp = np.zeros((n, n)), np.zeros((n, nu)), np.zeros((ny, n))
    o = 0
    for i, j, A, B, C in blocks:
        m = A.shape[0]
        Ap[o:o + m, o:o + m] = A
        Bp[o:o + m, j] = B[:, 0]
        Cp[i, o:o + m] = C[0]
        o += m
    return Ap, Bp, Cp


def delay_line(A, G0, G1, C, d: int):
    """Realise ``x(k+1) = A x + G0 u(k-d) + G1 u(k-d-1)`` with past inputs as states."""
    nx = A.shape[0]
    G0 = np.asarray(G0, dtype=float).reshape(nx, 1)
    G1 = np.asarray(G1, dtype=float).reshape(nx, 1)
    C = np.asarray(C, dtype=float).reshape(1, nx)
    has_g1 = bool(np.any(G1 != 0))
    need = d + int(has_g1)  # states w_i(k) = u(k-i), i = 1..need
    if need == 0:
        return np.asarray(A, dtype=float), G0, C
    nz = nx + need
    Az = np.zeros((nz, nz))
    Bz = np.zeros((nz, 1))
    Az[:nx, :nx] = A
    Bz[nx, 0] = 1.0
    for i in range(1, need):
        Az[nx + i, nx + i - 1] = 1.0
    if d == 0:
        Bz[:nx] += G0
    else:
        Az[:nx, nx + d - 1: nx + d] += G0
    if has_g1:
        Az[:nx, nx + d: nx + d + 1] += G1
    return Az, Bz, np.hstack([C, np.zeros((1, need))])


def plant_poles(plant, Ts: float, n_states: int) -> np.ndarray:
    """Discrete poles of the realisation of :func:`plant_ss`, from the plant's own poles."""
    p = np.asarray(plant.discrete_poles(Ts)[0], dtype=complex)
    return np.concatenate([p, np.zeros(n_states - p.size, dtype=complex)])
