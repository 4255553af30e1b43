"""The true plant of a closed loop and its mismatch to the controller's model.

:class:`Mismatch` is the one meaning of a model error everywhere in the library:
``gain`` is the *relative* gain error ``Delta k`` (``0`` = nominal, the plant
gain is ``1 + Delta k`` times the model's), a scalar or one value per sample;
``delay`` the extra dead time ``Delta d`` in whole samples, on the manipulated
inputs.

:func:`true_plant` realises the plant as a state space
``x_p(k+1) = A x_p + B v + B_d v_d``, ``y = C x_p`` (:class:`TruePlant`): by
default the controller's own dual model (``v = du``, ``v_d = dd``, the model's
dead time ``d`` as output delay, i.e. no structural mismatch); a
:class:`~workbench.model.plants.Plant` is realised on the absolute input ``v = u``
(:func:`workbench.model.realize.realization`: minimal ZOH, exact fractional dead
time, step data as an FIR, MIMO stacked).  A constant ``Delta k`` is folded into
``B`` (``B (1 + Delta k)``); a per-sample ``Delta k`` is applied by the simulator
to the absolute input as it reaches the plant, ``B ((1 + Delta k_(k+Delta d)) u(k))``
(a gain change at ``k`` acts on the whole input from then on; the default plant
is then the dual model written on the absolute input).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.model.dualmodel import DualModel
from workbench.model.plants import MIMOPlant, StepData, as_plant
from workbench.model.realize import realization

__all__ = ["Mismatch", "TruePlant", "true_plant"]


@dataclass(frozen=True)
class Mismatch:
    """Plant-model mismatch: relative gain error and extra dead time.

    Attributes
    ----------
    gain : float or array_like (steps,)
        Relative gain error ``Delta k`` (``0`` nominal; ``1`` doubles the gain), one
        value for the whole run or one per sample (e.g.
        :func:`workbench.design.tuning.gain_step`).
    delay : int
        Extra plant dead time ``Delta d >= 0`` in samples (on the inputs).

    Examples
    --------
    A plant 20 % stronger than the model with one more sample of dead time, and a gain
    that rises by half at ``k = 3``:

    >>> import numpy as np, workbench as wb
    >>> wb.Mismatch(gain=0.2, delay=1).describe()
    'gain x1.2, +1 samples'
    >>> step = wb.Mismatch(gain=wb.gain_step(6, at=3, after=0.5))
    >>> step.per_step, step.gains(6)
    (True, array([0. , 0. , 0. , 0.5, 0.5, 0.5]))
    >>> try:
    ...     wb.Mismatch(delay=0.5)
    ... except wb.WorkbenchError as exc:
    ...     print(exc)
    delay: expected a whole number of samples >= 0, got 0.5

    In closed loop (:func:`workbench.simulate`) a DMC design on ``2 e^-s / (5 s + 1)``
    (``Ts = 1``) stays offset free; the input settles at ``1 / (2 (1 + Delta k))``:

    >>> plant = wb.tf([2.0], [5.0, 1.0], delay=1.0, Ts=1.0)
    >>> ctrl = wb.unconstrained(wb.DualModel.from_plant(plant, n=6, slow="exact"), P=8, M=1)
    >>> res = wb.simulate(ctrl, plant, 60, mismatch=wb.Mismatch(gain=0.2, delay=1))
    >>> round(float(res.y[-1, 0]), 4), round(float(res.u[-1, 0]), 4), round(1 / 2.4, 4)
    (1.0, 0.4167, 0.4167)
    """

    gain: float | np.ndarray = 0.0
    delay: int = 0

    def __post_init__(self) -> None:
        d = self.delay
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 0:
            raise WorkbenchError(f"delay: expected a whole number of samples >= 0, got {d!r}")
        g = self.gain
        if isinstance(g, bool) or isinstance(g, str):
            raise WorkbenchError(f"gain: expected a finite relative gain error, got {g!r}")
        try:
            arr = np.asarray(g, dtype=float)
        except (TypeError, ValueError):
            raise WorkbenchError(f"gain: expected a finite relative gain error, got {g!r}") \
                from None
        if arr.ndim > 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
            raise WorkbenchError(f"gain: expected a finite relative gain error (a number or one "
                                 f"per sample), got {g!r}")
        object.__setattr__(self, "delay", int(d))
        if arr.ndim == 0:
            object.__setattr__(self, "gain", float(arr))
        else:
            arr = arr.copy()
            arr.setflags(write=False)
            object.__setattr__(self, "gain", arr)

    @property
    def per_step(self) -> bool:
        """True when ``gain`` is given per sample (applied to the input, not folded in B)."""
        return isinstance(self.gain, np.ndarray)

    def gains(self, steps: int) -> np.ndarray:
        """``Delta k`` per sample, ``(steps,)``."""
        if not self.per_step:
            return np.full(steps, self.gain)
        if self.gain.size != steps:
            raise WorkbenchError(f"gain: expected one relative gain error per step ({steps}), "
                                 f"got {self.gain.size}")
        return np.array(self.gain)

    def describe(self) -> str:
        parts = []
        if self.per_step:
            parts.append(f"gain x(1 + Delta k_k), Delta k in [{self.gain.min():g}, "
                         f"{self.gain.max():g}]")
        elif self.gain:
            parts.append(f"gain x{1 + self.gain:g}")
        if self.delay:
            parts.append(f"+{self.delay} samples")
        return ", ".join(parts)


@dataclass(frozen=True)
class TruePlant:
    """True plant ``x(k+1) = A x + B v + B_d v_d``, ``y = C x``.

    ``input`` says what ``v`` is: ``"du"`` (the dual model itself) or ``"u"`` (a
    realised plant); ``disturbance_input`` the same for ``v_d`` (``dd`` or ``d``);
    ``B_d`` has ``nd`` columns (measured disturbances, possibly none).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    input: str
    description: str
    Bd: np.ndarray | None = None
    disturbance_input: str = "du"

    @property
    def n(self) -> int:
        return self.A.shape[0]


def input_delay(A, B, C, d: int):
    """Append ``d`` samples of input delay (``nu * d`` past-input states)."""
    if d == 0:
        return A, B, C
    n, nu = B.shape
    N = n + nu * d
    Az, Bz = np.zeros((N, N)), np.zeros((N, nu))
    Az[:n, :n] = A
    Az[:n, N - nu:] = B                      # the plant sees v(k - d)
    Bz[n:n + nu] = np.eye(nu)
    for i in range(1, d):
        Az[n + i * nu:n + (i + 1) * nu, n + (i - 1) * nu:n + i * nu] = np.eye(nu)
    return Az, Bz, np.hstack([C, np.zeros((C.shape[0], nu * d))])


def output_delay(A, B, C, d):
    """Delay output ``i`` by ``d[i]`` samples (a buffer of past outputs per output)."""
    if not any(d):
        return A, B, C
    n = A.shape[0]
    ny = C.shape[0]
    N = n + sum(d)
    Az, Bz, Cz = np.zeros((N, N)), np.zeros((N, B.shape[1])), np.zeros((ny, N))
    Az[:n, :n], Bz[:n] = A, B
    o = n
    for i, di in enumerate(d):
        if di == 0:
            Cz[i, :n] = C[i]
            continue
        Az[o, :n] = C[i]                     # w_1(k+1) = C_i x(k)
        for m in range(1, di):
            Az[o + m, o + m - 1] = 1.0
        Cz[i, o + di - 1] = 1.0
        o += di
    return Az, Bz, Cz


def _realise(plant, model: DualModel, name: str, n_in: int, steps: int | None):
    """``(A, B, C)`` of a plant (or step coefficients ``(N,)`` / ``(N, ny, n_in)``)."""
    if isinstance(plant, (np.ndarray, list, tuple)):
        S = np.asarray(plant, dtype=float)
        if S.ndim == 1:
            S = S[:, None, None]
        if S.ndim != 3 or S.shape[1:] != (model.ny, n_in) or S.shape[0] == 0 \
                or not np.all(np.isfinite(S)):
            raise WorkbenchError(f"{name}: expected finite step coefficients of shape (N,) or "
                                 f"(N, {model.ny}, {n_in}), got {np.shape(plant)}")
        if steps is not None and S.shape[0] < steps:
            raise WorkbenchError(f"{name}: needs at least {steps} step coefficients, got "
                                 f"{S.shape[0]}")
        Ts = model.Ts if model.Ts else 1.0
        plant = MIMOPlant([[StepData(S[:, i, j], Ts=Ts, hold=False) for j in range(n_in)]
                           for i in range(model.ny)], Ts=Ts)
    try:
        p = as_plant(plant)
    except WorkbenchError:
        raise WorkbenchError(f"{name}: expected a plant, got {plant!r}") from None
    if (p.ny, p.nu) != (model.ny, n_in):
        raise WorkbenchError(f"{name}: has {p.ny}x{p.nu} channels, expected {model.ny}x{n_in}")
    if not model.Ts:
        raise WorkbenchError(f"{name}: the model has no sampling interval Ts to realise it at")
    channels = p.channels if isinstance(p, MIMOPlant) else [[p]]
    if steps is not None and any(isinstance(g, StepData) and not g.hold
                                 for r in channels for g in r):
        p.step(steps, model.Ts)     # measured data that may not be extended: say so
    return realization(p, model.Ts)


def true_plant(model: DualModel, plant=None, mismatch: Mismatch | None = None,
               disturbance_plant=None, *, steps: int | None = None) -> TruePlant:
    """The true plant of a closed loop on ``model`` (module docstring).

    Parameters
    ----------
    model : DualModel
        The controller's model (``Gamma`` gives the measured-disturbance inputs).
    plant : Plant, optional
        Default: the dual model itself (no structural mismatch).
    mismatch : Mismatch, optional
        ``Delta k`` (a constant one is folded into ``B``) and ``Delta d``.
    disturbance_plant : Plant, step coefficients or "model", optional
        True measured-disturbance channel ``d -> y`` (``ny x nd``); ``"model"`` (the
        default with the default plant): the model's own ``(Phi, Gamma, H)`` with its
        dead time, acting on ``dd``.  ``None`` with a realised plant: no
        disturbance path (``B_d = 0``).
    steps : int, optional
        Length of the run: step data measured with ``hold=False`` must cover it.
    """
    mm = Mismatch() if mismatch is None else mismatch
    if not isinstance(mm, Mismatch):
        raise WorkbenchError(f"mismatch: expected a Mismatch(gain, delay), got {mm!r}")
    nd = 0 if model.Gamma is None else model.Gamma.shape[1]
    if isinstance(disturbance_plant, str) and disturbance_plant != "model":
        raise WorkbenchError(f"disturbance_plant: expected a plant, step coefficients or "
                             f"'model', got {disturbance_plant!r}")
    if disturbance_plant is not None and not nd:
        raise WorkbenchError("disturbance_plant: the model has no measured disturbance")
    own = disturbance_plant is None or isinstance(disturbance_plant, str) if plant is None \
        else isinstance(disturbance_plant, str)
    if plant is None and mm.per_step:
        # a gain that changes at k scales the whole input from then on, not its moves: the
        # dual model on the absolute input, x+ = Phi x + theta (v(k) - v(k-1)), v = (1+dk) u
        n, nu = model.nx, model.nu
        A0 = np.block([[model.Phi, -model.theta], [np.zeros((nu, n + nu))]])
        B0 = np.vstack([model.theta, np.eye(nu)])
        C0 = np.hstack([model.H, np.zeros((model.ny, nu))])
        Bfull = B0 if not (nd and own) else \
            np.hstack([B0, np.vstack([model.Gamma, np.zeros((nu, nd))])])
        A, Bfull, C = output_delay(A0, Bfull, C0, list(model.d))
        kind, what = "u", "the controller's dual model (on the absolute input)"
    elif plant is None:
        Bfull = model.theta if not (nd and own) else np.hstack([model.theta, model.Gamma])
        A, Bfull, C = output_delay(model.Phi, Bfull, model.H, list(model.d))
        kind, what = "du", "the controller's dual model"
    else:
        A, Bfull, C = _realise(plant, model, "plant", model.nu, steps)
        kind, what = "u", repr(plant)
    dkind = "du"
    if nd and own and plant is not None:          # the model's Gamma on dd beside a real plant
        Am, Bm, Cm = output_delay(model.Phi, model.Gamma, model.H, list(model.d))
        A, Bfull, C = _stack(A, Bfull, C, Am, Bm, Cm)
    elif nd and not own:
        if disturbance_plant is None:              # a real plant, no disturbance path given
            Bfull = np.hstack([Bfull, np.zeros((A.shape[0], nd))])
            dkind = kind
        else:
            Ad, Bd, Cd = _realise(disturbance_plant, model, "disturbance_plant", nd, steps)
            A, Bfull, C = _stack(A, Bfull, C, Ad, Bd, Cd)
            dkind = "u"
    elif nd:
        dkind = "du" if plant is None else kind
    else:
        Bfull = Bfull[:, :model.nu]
    B, Bd = Bfull[:, :model.nu], Bfull[:, model.nu:]
    if not mm.per_step:
        B = B * (1.0 + mm.gain)
    n0 = A.shape[0]
    A, B, C = input_delay(A, B, C, mm.delay)
    Bd = np.vstack([Bd, np.zeros((A.shape[0] - n0, nd))])
    extra = mm.describe()
    return TruePlant(A=A, B=B, C=C, input=kind, description=what + (", " + extra if extra else ""),
                     Bd=Bd, disturbance_input=dkind)


def _stack(A, B, C, A2, B2, C2):
    """Block-diagonal plant: ``B`` on the first inputs, ``B2`` on the next, outputs summed."""
    n1, n2 = A.shape[0], A2.shape[0]
    nu, nd = B.shape[1], B2.shape[1]
    Az = np.block([[A, np.zeros((n1, n2))], [np.zeros((n2, n1)), A2]])
    Bz = np.block([[B, np.zeros((n1, nd))], [np.zeros((n2, nu)), B2]])
    return Az, Bz, np.hstack([C, C2])
