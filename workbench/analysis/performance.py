"""Closed-loop performance measures of one run (what ``workbench compare`` reports).

Every measure is of a run of ``steps`` samples ``k = 0 .. steps-1`` at ``t_k = k Ts``, with
``y`` the true plant output ``(steps, ny)``, ``ysp`` the setpoint ``(steps, ny)``, ``u`` the
applied input and ``du`` the applied move ``(steps, nu)``, ``du(k) = u(k) - u(k-1)``
(``u(-1) = 0``).  ``r_i = ysp_i(steps-1)`` is the setpoint held at the end and
``step_i = r_i - y_i(0)`` the setpoint change seen by output ``i``.  The definitions (also
in :data:`DEFINITIONS`, written into compare.json):

``iae``
    ``sum_k sum_i |y_i(k) - ysp_i(k)| Ts``.
``ise``
    ``sum_k sum_i (y_i(k) - ysp_i(k))^2 Ts``.
``overshoot``
    The largest over the outputs of ``max(0, max_k sign(step_i) (y_i(k) - r_i)) / |step_i|``
    (a fraction of the setpoint change); ``None`` with the reason when no output sees a
    setpoint change (``step_i = 0``).
``settling_time``
    The largest over the outputs of ``t_{k_i}``, ``k_i`` the first sample from which
    ``|y_i(j) - r_i| <= SETTLING_BAND * scale_i`` for every ``j >= k_i``, ``scale_i =
    |step_i|`` (or, without a setpoint change, the largest ``|y_i(k) - r_i|`` of the run);
    ``None`` with the reason when an output is outside the band at the last sample.
``input_tv``
    Total variation of the input, ``sum_k sum_l |du_l(k)|``.
``tail_mean_abs_du``
    ``mean |du_l(k)|`` over the inputs and the last :data:`TAIL_FRACTION` of the run
    (``k >= steps - ceil(TAIL_FRACTION steps)``).
``time_at_bound``
    ``Ts`` times the number of samples at which some input's applied ``du`` or ``u`` lies
    within :data:`AT_BOUND_RTOL` (relative to the bound's magnitude, 1 for a bound at 0) of
    a finite bound of the first horizon step; ``{"du": .., "u": .., "any": ..}``.
``chattering``
    After the output has settled (from ``max_i k_i``), the number of sign reversals of the
    moves that are *active* (``|du_l(k)| > CHATTER_DU_RTOL * du_scale_l``, ``du_scale_l`` the
    largest finite ``|du|`` bound of input ``l``, else its largest ``|du|`` of the run);
    the flag is set when some input reverses at least :data:`CHATTER_MIN_REVERSALS` times.
    ``False`` with the reason when the output never settles (an oscillation, not chattering).

Which controller is better on each (:func:`better`): the lower value (``False`` before
``True`` for ``chattering``), ``"tie"`` within
:data:`~workbench.base.tol.METRIC_TIE_RTOL` relative, the one with a value when the other
has none for a reason that is a defect (not settled); ``None`` with the reason when
neither has a value.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

from workbench.base.jsonify import OMIT_NONE
from workbench.base.tol import METRIC_TIE_RTOL

__all__ = ["AT_BOUND_RTOL", "CHATTER_DU_RTOL", "CHATTER_MIN_REVERSALS", "DEFINITIONS",
           "METRICS", "SETTLING_BAND", "TAIL_FRACTION", "Better", "Chattering", "Measures",
           "TimeAtBound", "better", "chattering", "measures", "settling_index"]

SETTLING_BAND = 0.02
"""Half-width of the settling band, relative to the setpoint change (2 %)."""

TAIL_FRACTION = 0.5
"""Fraction of the run, at its end, over which ``tail_mean_abs_du`` is taken."""

AT_BOUND_RTOL = 1e-6
"""A value is at a bound when within this, relative to the bound's magnitude (1 at 0)."""

CHATTER_DU_RTOL = 0.01
"""A move is active (counts for chattering) above this fraction of its input's du scale."""

CHATTER_MIN_REVERSALS = 3
"""Sign reversals of active moves after settling from which the input chatters."""

METRICS = ("iae", "ise", "overshoot", "settling_time", "input_tv", "tail_mean_abs_du",
           "time_at_bound", "chattering")
"""The measures, in the order of the summary."""

DEFINITIONS = {
    "ise": "sum over steps k and outputs i of (y_i(k) - ysp_i(k))^2 * Ts",
    "overshoot": "max over outputs of max(0, max_k sign(step_i) (y_i(k) - r_i)) / |step_i|, "
                 "r_i the setpoint at the end, step_i = r_i - y_i(0); none without a "
                 "setpoint change",
    "settling_time": f"max over outputs of the first t_k from which |y_i - r_i| <= "
                     f"{SETTLING_BAND:g} |step_i| to the end of the run (without a setpoint "
                     "change: of the largest |y_i - r_i|); none when not settled by the end",
    "input_tv": "total variation of the input: sum over k and inputs of |du_l(k)|",
    "tail_mean_abs_du": f"mean |du_l(k)| over the inputs and the last {TAIL_FRACTION:g} of "
                        "the run",
    "time_at_bound": f"Ts x number of steps at which an applied du or u is within "
                     f"{AT_BOUND_RTOL:g} (relative) of a finite bound of the first horizon "
                     "step",
    "chattering": f"after the output settled: some input's active moves (|du| > "
                  f"{CHATTER_DU_RTOL:g} x its du bound, else its largest |du|) change sign "
                  f">= {CHATTER_MIN_REVERSALS} times",
    "better_per_metric": f"lower value (chattering: false), tie within {METRIC_TIE_RTOL:g} "
                         "relative; "
                         "a settled loop beats an unsettled one",
}


@dataclasses.dataclass(frozen=True)
class Chattering:
    """The chattering flag of one run (:func:`chattering`, module docstring).

    Attributes
    ----------
    flag : bool
        Some input's active moves reverse sign at least :data:`CHATTER_MIN_REVERSALS`
        times after settling (``False`` when the output never settles).
    reversals : tuple of int or None
        Sign reversals of the active moves after settling, per input (None: not settled).
    from_step : int, optional
        The sample from which the output is settled (None, and left out of the JSON, when
        it never settles).
    steps_after_settling : int, optional
        Samples from ``from_step`` to the end of the run (None / left out as above).
    reason : str, optional
        Why the flag could not be assessed (only when the output never settles).
    """

    flag: bool
    reversals: tuple[int, ...] | None
    from_step: int | None = dataclasses.field(default=None, metadata=OMIT_NONE)
    steps_after_settling: int | None = dataclasses.field(default=None, metadata=OMIT_NONE)
    reason: str | None = dataclasses.field(default=None, metadata=OMIT_NONE)


@dataclasses.dataclass(frozen=True)
class TimeAtBound:
    """Time (in the units of ``Ts``) spent at a finite bound of the first horizon step.

    Attributes
    ----------
    du, u : float
        ``Ts`` times the number of samples at which some input's ``du`` (``u``) is within
        :data:`AT_BOUND_RTOL` of its bound.
    any : float
        The same for ``du`` or ``u``.
    """

    du: float
    u: float
    any: float


@dataclasses.dataclass(frozen=True)
class Measures:
    """Every measure of :data:`METRICS` for one run (:func:`measures`; module docstring).

    Times are in the units of ``Ts``; ``None`` where a measure is undefined, with the reason
    in ``reasons``.

    Attributes
    ----------
    iae, ise : float
        Integrated absolute / squared tracking error.
    overshoot : float or None
        Largest overshoot over the outputs, a fraction of the setpoint change.
    overshoot_per_output : tuple of float
        The overshoot of every output that sees a setpoint change.
    settling_time : float or None
        ``settling_step * Ts``.
    settling_step : int or None
        The first sample from which every output stays in the settling band.
    input_tv : float
        Total variation of the input.
    tail_mean_abs_du : float
        Mean ``|du|`` over the last ``tail_steps`` samples.
    tail_steps : int
        ``ceil(TAIL_FRACTION * steps)``.
    time_at_bound : TimeAtBound
    chattering : Chattering
    reasons : mapping of str to str
        Measure name -> why it is ``None`` (and ``chattering`` when not assessed).
    """

    iae: float
    ise: float
    overshoot: float | None
    overshoot_per_output: tuple[float, ...]
    settling_time: float | None
    settling_step: int | None
    input_tv: float
    tail_mean_abs_du: float
    tail_steps: int
    time_at_bound: TimeAtBound
    chattering: Chattering
    reasons: Mapping[str, str]


@dataclasses.dataclass(frozen=True)
class Better:
    """Which of two runs (the MPC-QP's and the MPC-LP's) is better on one measure.

    Attributes
    ----------
    qp, lp : float or None
        The value compared (``time_at_bound``: its ``any``; ``chattering``: 1.0 when
        flagged, else 0.0); None where undefined.
    better : {"qp", "lp", "tie"} or None
        The lower value, ``"tie"`` within ``METRIC_TIE_RTOL`` relative, the run with a value
        when the other has none; None when neither has one.
    reason : str, optional
        Why a value is missing (None, and left out of the JSON, when both have one).
    """

    qp: float | None
    lp: float | None
    better: str | None
    reason: str | None = dataclasses.field(default=None, metadata=OMIT_NONE)


def _2d(x: Any) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    return a[:, None] if a.ndim == 1 else a


def settling_index(e: np.ndarray, scale: float, band: float = SETTLING_BAND) -> int | None:
    """First ``k`` from which ``|e(j)| <= band * scale`` for every ``j >= k`` (None: not at
    the last sample)."""
    e = np.abs(np.asarray(e, dtype=float).ravel())
    if not np.all(np.isfinite(e)):
        return None
    outside = np.flatnonzero(e > band * scale)
    if outside.size == 0:
        return 0
    k = int(outside[-1]) + 1
    return k if k < e.size else None


def chattering(du: Any, settled_from: int | None, du_scale: Any) -> Chattering:
    """The chattering flag of one run (module docstring).

    Parameters
    ----------
    du : array_like, shape (steps,) or (steps, nu)
        The applied moves.
    settled_from : int or None
        The sample from which the output is settled (None: it never settles).
    du_scale : array_like, shape (nu,) or scalar
        Per input, the ``|du|`` scale of an active move (module docstring).

    Returns
    -------
    Chattering
    """
    du = _2d(du)
    if settled_from is None:
        return Chattering(flag=False, reversals=None,
                          reason="the output does not settle within the run (an oscillation, "
                                 "not chattering after settling)")
    scale = np.broadcast_to(np.asarray(du_scale, dtype=float), (du.shape[1],))
    tail = du[settled_from:]
    rev = []
    for c in range(du.shape[1]):
        x = tail[:, c]
        active = x[np.abs(x) > CHATTER_DU_RTOL * scale[c]]
        s = np.sign(active)
        rev.append(int(np.sum(s[1:] != s[:-1])) if s.size > 1 else 0)
    top = max(rev) if rev else 0
    return Chattering(flag=bool(top >= CHATTER_MIN_REVERSALS), reversals=tuple(rev),
                      from_step=int(settled_from), steps_after_settling=int(tail.shape[0]))


def _at_bound(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Per step: some channel within AT_BOUND_RTOL of a finite bound."""
    hit = np.zeros(x.shape[0], dtype=bool)
    for b in (lo, hi):
        b = np.broadcast_to(np.asarray(b, dtype=float), (x.shape[1],))
        fin = np.isfinite(b)
        if not fin.any():
            continue
        tol = AT_BOUND_RTOL * np.where(b[fin] != 0, np.abs(b[fin]), 1.0)
        hit |= np.any(np.abs(x[:, fin] - b[fin]) <= tol, axis=1)
    return hit


def measures(y: Any, ysp: Any, u: Any, du: Any, Ts: float,
             bounds: dict[str, tuple[Any, Any]] | None = None) -> Measures:
    """Every measure of :data:`METRICS` for one run (module docstring).

    Parameters
    ----------
    y, ysp : array_like, shape (steps,) or (steps, ny)
    u, du : array_like, shape (steps,) or (steps, nu)
    Ts : float
    bounds : dict, optional
        ``{"du": (lo, hi), "u": (lo, hi)}``, per input (or scalars), of the first horizon
        step; infinite where unbounded.

    Returns
    -------
    Measures
        One field per measure (``None`` where undefined) and ``reasons`` for every ``None``
        (and for ``chattering`` when it could not be assessed).
    """
    y, ysp, u, du = _2d(y), _2d(ysp), _2d(u), _2d(du)
    steps = y.shape[0]
    bounds = bounds or {}
    reasons: dict[str, str] = {}
    with np.errstate(all="ignore"):
        e = y - ysp
        iae = float(np.sum(np.abs(e)) * Ts)
        ise = float(np.sum(e ** 2) * Ts)
    r = ysp[-1]
    step = r - y[0]
    over, settle = [], []
    for i in range(y.shape[1]):
        dev = y[:, i] - r[i]
        if step[i] != 0:
            over.append(max(0.0, float(np.max(np.sign(step[i]) * dev))) / abs(step[i]))
            scale = abs(step[i])
        else:
            scale = float(np.max(np.abs(dev))) if dev.size else 0.0
        settle.append(0 if scale == 0 else settling_index(dev, scale))
    overshoot = max(over) if over else None
    if overshoot is None:
        reasons["overshoot"] = "no setpoint change (ysp at the end equals y(0) on every output)"
    if any(k is None for k in settle):
        bad = [f"y{i + 1}" for i, k in enumerate(settle) if k is None]
        settled_from = None
        reasons["settling_time"] = (f"{', '.join(bad)} not within {SETTLING_BAND:g} of the "
                                    "setpoint change at the end of the run")
    else:
        settled_from = max(settle)
    settling_time = None if settled_from is None else settled_from * Ts
    tv = float(np.sum(np.abs(du)))
    n_tail = max(1, math.ceil(TAIL_FRACTION * steps))
    tail = float(np.mean(np.abs(du[-n_tail:])))
    at = {}
    for key, x in (("du", du), ("u", u)):
        lo, hi = bounds.get(key, (-math.inf, math.inf))
        at[key] = _at_bound(x, np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))
    time_at = TimeAtBound(du=float(np.sum(at["du"]) * Ts), u=float(np.sum(at["u"]) * Ts),
                          any=float(np.sum(at["du"] | at["u"]) * Ts))
    du_lo, du_hi = bounds.get("du", (-math.inf, math.inf))
    b = np.stack([np.broadcast_to(np.abs(np.asarray(du_lo, dtype=float)), (du.shape[1],)),
                  np.broadcast_to(np.abs(np.asarray(du_hi, dtype=float)), (du.shape[1],))])
    b = np.where(np.isfinite(b), b, 0.0).max(axis=0)
    run_max = np.max(np.abs(du), axis=0) if steps else np.zeros(du.shape[1])
    du_scale = np.where(b > 0, b, np.where(run_max > 0, run_max, 1.0))
    ch = chattering(du, settled_from, du_scale)
    if ch.reason is not None:
        reasons["chattering"] = ch.reason
    return Measures(iae=iae, ise=ise, overshoot=overshoot, overshoot_per_output=tuple(over),
                    settling_time=settling_time, settling_step=settled_from, input_tv=tv,
                    tail_mean_abs_du=tail, tail_steps=n_tail, time_at_bound=time_at,
                    chattering=ch, reasons=MappingProxyType(reasons))


def _value(m: Measures, key: str) -> float | None:
    if key not in METRICS:
        raise ValueError(f"key: expected one of {', '.join(METRICS)}, got {key!r}")
    v = getattr(m, key)
    if key == "time_at_bound":
        return float(v.any)
    if key == "chattering":
        return float(bool(v.flag))
    return None if v is None or not math.isfinite(v) else float(v)


def better(qp: Measures, lp: Measures, key: str) -> Better:
    """Which of two runs' :func:`measures` is better on ``key`` (module docstring).

    Parameters
    ----------
    qp, lp : Measures
        The measures of the MPC-QP's and the MPC-LP's run.
    key : str
        One of :data:`METRICS`.

    Returns
    -------
    Better
    """
    va, vb = _value(qp, key), _value(lp, key)
    if va is None and vb is None:
        return Better(qp=va, lp=vb, better=None,
                      reason=qp.reasons.get(key) or "not defined for either run")
    if va is None or vb is None:
        missing = "qp" if va is None else "lp"
        return Better(qp=va, lp=vb, better="lp" if va is None else "qp",
                      reason=(f"{missing.upper()}: "
                              + ((qp if va is None else lp).reasons.get(key) or "none")))
    if abs(va - vb) <= METRIC_TIE_RTOL * max(abs(va), abs(vb), 1e-300):
        return Better(qp=va, lp=vb, better="tie")
    return Better(qp=va, lp=vb, better="qp" if va < vb else "lp")
