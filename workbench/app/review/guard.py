"""The size guard of ``workbench review`` and ``workbench compare`` (issue 14 item 7).

Every document inside the caps of :mod:`workbench.app.spec` is accepted, but a few
analyses grow much faster than the rest (cubic or worse in the states, or quadratic in
memory).  :func:`size_guard` decides, from the problem's **sizes only** and before any of
them starts, which of them run: no clock, load, BLAS kernel or machine enters the
decision, so it is the same everywhere.  An analysis over its cap is not run; its checks
are ``skipped`` with the reason and what to change (the entry's ``advice``), and the text
review states each skip on a ``size guard:`` line.

The caps are named constants, each documented with what it bounds and the measurement it
comes from (docs/PLANT.md, "Size guard", has the table).  One implementation: the review
(:func:`workbench.app.review.analyses.run`) and compare (:func:`workbench.app.compare.compare`)
both call :func:`size_guard`.
"""

from __future__ import annotations

from typing import Any

from workbench.app.spec import Spec
from workbench.base.errors import WorkbenchError
from workbench.design.mpc import UnconstrainedMPC
from workbench.model.dualmodel import DualModel
from workbench.model.realize import plant_ss

__all__ = ["CONSTRAINED_MAX_WORK", "PERTURBATION_MAX_DIM", "ROBUSTNESS_MAX_DIM",
           "SIZE_GUARD", "STEADY_STATE_MAX_DIM", "WHOLE_LOOP_MAX_DIM", "constraint_rows",
           "loop_dimension", "size_guard", "skips"]

PERTURBATION_MAX_DIM = 160
"""Largest loop dimension ``N = 2 (nx + sum d)`` (the eq. 6.1 loop ``[X; X - X_hat]`` on
the undelayed states) of the Thm 6.1 / 6.2 perturbation bounds.  They evaluate
``(A_c - e^(jw) I)`` on the 401-point grid of
:func:`workbench.analysis.robustness.frequency_grid` as one batched stack (SVDs and solves):
``O(401 N^3)`` work and ``401 N^2`` complex numbers of memory.  Measured on this 2-core
machine (``perturbation_report`` alone, SISO first-order plant, ``P = 30``): ``N = 122``
6.5 s CPU / 3.3 s wall, peak RSS 340 MB; ``N = 242`` 33 s CPU / 19.6 s wall, 879 MB.  At
the cap about 15 s CPU and 0.5 GB.  Over it the bounds are ``skipped``."""

WHOLE_LOOP_MAX_DIM = 500
"""Largest dimension ``N`` of the whole loop (true plant + observer + MPC,
:func:`workbench.analysis.loops.observer_loop`, SISO; :func:`loop_dimension`) whose
poles the review and compare compute (``analyses.whole_loop``, ``summary.whole_loop``).
Two dense nonsymmetric eigensolves with left and right vectors and a few rank tests,
``O(N^3)`` each.  Measured (first-order plant, ``M = 50``, CPU): ``N = 203`` 0.2 s,
``N = 703`` 6 s.  Above ``N ~ 600`` the ``N``-fold scatter ring of the nilpotent
shift blocks (radius ``(eps ||A||)^(1/N)``) is no longer resolved into its structural
zeros (:data:`workbench.base.spectra.EIG_CLUSTER_MAX`): the spectral radius reported
would be the ring's, not the loop's.  Over the cap the whole loop is ``skipped``."""

ROBUSTNESS_MAX_DIM = 300
"""Largest loop dimension (:func:`loop_dimension`) of the exact ch. 6 margins
(``analyses.robustness``: nominal internal stability, gain and delay margins,
:func:`workbench.analysis.margins.robustness_report` and
:func:`workbench.analysis.mimo_margins.mimo_robustness_report`).  The delay margin scans
every representable delay (``max_delay``: ``O(nx)`` checks of ``O(nx)`` matrix-vector
products each, ``O(nx^4)``) and solves the loop at each.  Measured (SISO first-order
plant, ``M = 50``, CPU): ``N = 203`` 1.9 s; ``N = 303`` 7.8 s; ``N = 403`` 25.6 s
(about ``N^3.6``).  Over the cap the margins and ``internal_stability`` are ``skipped``."""

STEADY_STATE_MAX_DIM = 600
"""Largest ``nx`` of the loop steady state of eq. 4.6
(:func:`workbench.analysis.steady_state.steady_state_report`: the mean over 64 nodes of
a circle around ``z = 1`` keeps the 64 complex LU factors of ``z I - A_cl``,
``64 * 16 nx^2`` bytes -- 370 MB at the cap, 1 GB at ``nx = 1000``, 4 GB at 2000 -- and
one dense eigensolve).  Measured: ``nx = 1001`` 10 s CPU, peak RSS 1.2 GB.  Over the cap
the steady-state check (``steady_state_gain``) is ``skipped``."""

CONSTRAINED_MAX_WORK = 12_000_000
"""Cap of ``rows^2 (rows + nx)`` for the ch. 7 constrained analyses (the
``workbench compare`` MPC-QP / MPC-LP loops, the active-set enumeration, the
critical-region graph and the softening limits of the review, and the whole of
``workbench compare``): ``rows`` the inequality rows of the MPC-QP (eq. 7.2: two per
bounded ``du`` / ``u`` move and per bounded ``y`` prediction, :func:`constraint_rows`),
``nx`` the model's states (the parameter of every region).  Dense factorisations of the
``rows``-row active sets over an ``nx``-parameter: cubic in the rows.  Measured on this
2-core machine (whole ``workbench review``, first-order plant, ``M = 2``, ``du``, ``u``,
``y`` bounded): ``n = 40, P = 100`` (rows 208, nx 41, work 1.08e7) 22.4 s wall / 21.4 s
user, peak RSS 775 MB; ``n = 10, P = 300`` (rows 608, nx 11, work 2.3e8) 59 s wall /
37.5 s user, peak RSS 2.2 GB.  The cap keeps the first point inside; over it they are
``skipped`` (compare refuses the document before it starts)."""

SIZE_GUARD = ("perturbation_bounds", "robustness", "whole_loop", "steady_state",
              "constrained")
"""The analyses :func:`size_guard` decides, in the order they are listed."""


def constraint_rows(spec: Spec, ctrl: UnconstrainedMPC) -> int:
    """Inequality rows of the MPC-QP of eq. 7.2 counted from the sizes: two per bounded
    move (``du``, ``u``: ``sum M`` each) and per bounded prediction (``y``: ``sum P``)."""
    c = spec.constraints or {}
    moves = int(sum(ctrl.M))
    preds = int(sum(ctrl.P))
    return 2 * (moves * ((c.get("du") is not None) + (c.get("u") is not None))
                + preds * (c.get("y") is not None))


def _plant_states(spec: Spec, model: DualModel) -> int:
    """States of the true plant's realisation (SISO: the minimal ZOH realisation of
    :func:`workbench.model.realize.plant_ss`, its dead time as past inputs; MIMO and step
    data: the model's ``nx``, the realisation the loop would carry)."""
    if spec.siso and spec.kind != "step":
        try:
            return int(plant_ss(spec.plant, spec.Ts)[0].shape[0])
        except WorkbenchError:
            pass
    return int(model.nx)


def loop_dimension(spec: Spec, model: DualModel) -> int:
    """States of the whole loop: plant (:func:`_plant_states`) + the ``[mismatch].delay``
    + the model on the undelayed states (``nx + sum d``) + the held input ``u(k-1)``."""
    mm = spec.mismatch or {"delay": 0}
    return (_plant_states(spec, model) + int(mm.get("delay") or 0) + int(model.nx)
            + int(sum(model.d)) + int(model.nu))


def _entry(analysis: str, size: str, value: int, cap_name: str, cap: int, what: str,
           advice: str, **extra: Any) -> dict:
    run_ = value <= cap
    return {
        "analysis": analysis, "size": size, "value": int(value), **extra,
        "cap": {"name": cap_name, "value": cap},
        "decision": "run" if run_ else "skip",
        "reason": (f"{what} {'run' if run_ else 'skipped'}: {size} = {value} "
                   f"{'<=' if run_ else '>'} {cap_name} = {cap}"),
        **({} if run_ else {"advice": advice}),
    }


def size_guard(spec: Spec, model: DualModel, ctrl: UnconstrainedMPC) -> list[dict]:
    """Decide from the problem's sizes alone which expensive analyses run.

    One entry per analysis of :data:`SIZE_GUARD` that applies to ``spec``: ``analysis``,
    ``size`` (what is measured), ``value``, ``cap`` (the named constant and its value),
    ``decision`` (``"run"`` | ``"skip"``), ``reason`` and, when skipped, ``advice``.  No
    clock, load or machine enters the decision.
    """
    out: list[dict] = []
    nx = int(model.nx)
    lower_n = "lower the model order n (or the dead time, P and M)"
    if spec.siso and not model.steady_state:
        N = 2 * (nx + int(sum(model.d)))
        out.append(_entry(
            "perturbation_bounds", "loop dimension 2 (nx + d)", N, "PERTURBATION_MAX_DIM",
            PERTURBATION_MAX_DIM,
            f"perturbation bounds (Thms 6.1, 6.2; 401 frequencies x a {N} x {N} complex SVD)",
            "to have them decided, lower the model order n "
            f"(nx + d <= {PERTURBATION_MAX_DIM // 2})"))
    loop = loop_dimension(spec, model)
    if not model.steady_state and spec.kind != "step":
        out.append(_entry(
            "robustness", "whole-loop dimension", loop, "ROBUSTNESS_MAX_DIM",
            ROBUSTNESS_MAX_DIM,
            "exact margins and internal stability (ch. 6: delay scan over every "
            "representable delay, O(nx^4))",
            f"to have them decided, {lower_n}: plant + model states + dead time <= "
            f"{ROBUSTNESS_MAX_DIM}"))
    if spec.siso:
        out.append(_entry(
            "whole_loop", "whole-loop dimension", loop, "WHOLE_LOOP_MAX_DIM",
            WHOLE_LOOP_MAX_DIM,
            "whole-loop poles (true plant + observer + MPC under [mismatch], dense "
            "eigensolve)",
            f"to have them decided, {lower_n}: plant + model states + dead time <= "
            f"{WHOLE_LOOP_MAX_DIM}"))
    out.append(_entry(
        "steady_state", "model states nx", nx, "STEADY_STATE_MAX_DIM", STEADY_STATE_MAX_DIM,
        "loop steady state (eq. 4.6: 64 complex LU factors of nx x nx)",
        f"to have it decided, lower the model order n (nx <= {STEADY_STATE_MAX_DIM})"))
    if spec.constraints:
        rows = constraint_rows(spec, ctrl)
        work = rows * rows * (rows + nx)
        out.append(_entry(
            "constrained", "MPC-QP rows^2 (rows + nx)", work, "CONSTRAINED_MAX_WORK",
            CONSTRAINED_MAX_WORK,
            f"constrained analyses (ch. 7: MPC-QP / MPC-LP loops, active sets, region graph, "
            f"softening; {rows} constraint rows, nx = {nx})",
            "to have them decided, shorten P (or bound fewer of du / u / y) or lower the "
            "model order n", rows=rows, nx=nx))
    return out


def skips(guard: list[dict]) -> dict[str, dict]:
    """The skipped entries of :func:`size_guard`, by analysis."""
    return {g["analysis"]: g for g in guard if g["decision"] == "skip"}
