"""``workbench review PLANT.toml``: every available analysis on a user's own design.

:func:`review_file` reads a PLANT.toml, validates it strictly (unknown tables or
keys, missing keys and wrong values raise :class:`~workbench.base.errors.WorkbenchError`
naming the file, the ``[table].field`` and what was expected), builds the plant,
the dual model (eq. 2.13) and the unconstrained MPC (eqs. 4.3-4.9), and returns
the review dictionary.  An unstable design is a finding (verdict ``"unstable"``,
a failing ``nominal_stability`` check), not an error.

PLANT.toml schema
-----------------

The reference is ``docs/PLANT.md`` (every table and key with type, default, unit and
meaning; a test checks it against :data:`workbench.app.spec.KEY_SETS`); the
review dictionary's JSON Schema is ``docs/schemas/review.schema.json``.  A summary:

``[plant]`` (required)

* ``kind = "tf"``: continuous ``num(s)/den(s) e^{-delay s}``; ``num``, ``den``
  (descending powers of s), ``delay`` (time units, real >= 0, default 0, at most
  1000 samples), ``Ts`` (required, > 0).
* ``kind = "dtf"``: discrete in ``q^-1``; ``num = [b0, b1, ..]``,
  ``den = [1, a1, ..]``, ``Ts`` (default 1), ``delay`` (whole samples, 0 .. 1000).
* For both (and every mimo channel): ``den``'s leading coefficient is non-zero,
  ``num`` is not all zero, coefficients stay finite once divided by ``den[0]``,
  ``tf`` channels are proper, and the plant is strictly proper (``S_0 = 0``: no
  direct feed-through without a dead time), as the dual model needs.
* ``kind = "mimo"``: a matrix of channels, outputs x inputs::

      kind = "mimo"
      Ts = 2.5
      channel_kind = "tf"                         # or "dtf" (default "tf")
      num = [[[12.8], [-18.9]], [[6.6], [-19.4]]]  # num[i][j]: input j -> output i
      den = [[[16.7, 1], [21.0, 1]], [[10.9, 1], [14.4, 1]]]
      delay = [[1, 3], [7, 3]]                    # or one number for every channel

  ``Ts`` is required for ``"tf"`` channels; delays follow ``channel_kind``
  (time units for ``"tf"``, samples for ``"dtf"``).  At most 50 outputs and 50
  inputs.
* ``kind = "step"``: measured unit-step data ``S = [S_1, .., S_N]`` (SISO only: nested
  lists, i.e. MIMO step data, are refused with that message),
  ``Ts`` (default 1), ``hold`` (default true: beyond ``N`` the last value is
  held, the DMC assumption; false: the review may read no coefficient beyond
  ``N``, so ``N`` must cover ``max(P, n + delay + 1)`` (``n + 202`` with
  ``[model].delay = "auto"``, which searches that far), the fit's ``N`` and every
  simulated step (``[simulation].steps``, or the default run of 60 steps made with
  ``[constraints]``, ``[mismatch]`` or ``[lp]``)).  ``S`` must not be all zero.
  The data's ``Ts`` is the only sampling interval of the document, so a Ts
  mismatch cannot arise.

``[model]`` (required)

* ``n``: integer >= 1 (MIMO: or one per output).  With an explicit ``delay``
  (``"none"`` or samples) the ``n`` step coefficients after the shift must not
  all be zero (the model would see no response), nor, for every output, the
  first ``min(n, P)`` of them (the dynamic matrix would be zero); with
  ``"auto"`` the response must start within ``max(n) + 202`` samples.
* ``slow``: ``"exact"`` (default; the plant's discrete denominator, a common
  one per output row), ``"dmc"`` (``A2 = 1``), a list of slow poles in the
  z-plane -- a real pole is a number, a complex pole an ``[re, im]`` pair, and
  complex poles must come in conjugate pairs (``[0.9, [0.5, 0.3], [0.5, -0.3]]``)
  -- or ``{A2 = [1, a1, ..]}``.  MIMO: one list (or A2) per output.  SISO
  plants may ask for a fitted slow model (sec. 2.6): ``slow = 1`` (the order)
  or ``slow = {fit = 1, method = "oe" | "ee" | "slope", N = 120}``; ``A2`` is
  fitted to ``S_{n+1} .. S_N`` of the plant's step data (``N`` default: all
  measured data for ``kind = "step"``, else ``4 n``) and reported under
  ``model.fit`` with its residual.
* ``form``: only ``"incremental"`` (eq. 2.13); ``"absolute"`` is rejected
  because the MPC law of eq. 4.3 needs the incremental form.
* ``delay``: dead-time shift of eq. 2.15 -- ``"auto"`` (default: the number of
  leading step coefficients that are zero for every input of an output, 0 for
  a plant without dead time, so the dynamic matrix has no all-zero rows),
  ``"none"``, or samples (MIMO: one per output).
* ``steady_state``: add the steady-state state of eq. 2.14 (default false).

``[controller]`` (required): ``P``, ``M`` (integers >= 1, MIMO one per output /
input; every ``M_l <= max P``, checked per input), ``lam`` (default 0; scalar,
per input or per move), ``gamma_y`` (default 1; scalar, per output or per
prediction), ``gamma_s`` (default 0; needs ``steady_state``),
``solve = "exact" | "pinv"`` (default ``"exact"``), ``rcond`` (``"pinv"`` only),
``horizon_from = "dead_time" | "k+1"`` (default ``"dead_time"``: ``P`` predicts
``y(k+d+1) .. y(k+d+P)`` after the dead-time shift ``d``; ``"k+1"``: ``y(k+1) ..
y(k+P)``, designed as ``P - d`` after the shift; ``Spec.horizon``).

``[observer]``: ``kind`` = ``"dmc"`` (default, K = [1 .. 1]), ``"none"``,
``"deadbeat"`` (eq. 5.21), ``"beta"`` (``beta`` in [0, 1]: K = 1 + beta (K_db - 1)),
``"kalman"`` (``W``, ``V`` > 0: eq. 5.16 with the step disturbance T = [1 .. 1]),
``"nfb"`` (``N_FB``, optional ``beta``), ``"lee_morari"`` (``f``, ``fb`` in [0, 1]) or
``"integrator"`` (``D2 = [1, d1, ..]``, sec. 5.5.3).  ``beta`` is accepted
with any kind (DESIGN.md's example) and reported as ignored where unused.
Reported under ``analyses.observer`` (gain, exact poles from eq. 5.20, naive
poles, spectral radius, verdict); the simulation runs with that observer.

``[constraints]``: any of ``du``, ``u``, ``y``, each ``[lo, hi]``, a list of
``[lo, hi]`` per step of the horizon (``max(M)`` entries for ``du`` / ``u``,
``max(P)`` for ``y``; step ``j`` of a channel is used for ``j`` below its own
horizon), or per step a list of ``[lo, hi]`` per channel (MIMO); ``lo <= hi``,
``inf`` / ``-inf`` allowed (``[inf, inf]`` and ``[-inf, -inf]`` are not: no value
meets them), ``nan`` not.  The steady state must be admissible: ``du`` bounds
contain 0; a channel's per-step bounds share a common value; and with a
``[simulation]`` table, the setpoint ``r`` held at the end of the run lies in
the ``y`` bounds and the steady input ``u = G(1)^-1 (r - w)`` (``w`` the held
disturbance, ``G(1)`` the nominal plant's DC gain; checked when ``G(1)`` is
finite, non-zero and square, and well-conditioned for MIMO, so not for
integrating plants, and without ``[mismatch]``) lies in the ``u`` bounds.
The unconstrained design ignores them; they are echoed under
``analyses.constraints`` and, with a simulation, the ``[lo, hi]`` ones are
checked against the simulated trajectories.  They are the hard bounds of the
constrained MPC-QP (eq. 7.2) whose active-set stability is reported under
``analyses.constrained``, and of both controllers of ``workbench compare``.

``[qp]``: ``plugin`` (CasADi conic plugin of the MPC-QP: ``"daqp"``, ``"qpoases"``,
``"osqp"``, ``"qrqp"``; default ``daqp``, or ``qpoases`` for a semidefinite
Hessian).

``[lp]``: ``psi`` (1-norm output weights of the MPC-LP, sec. 7.4: a number, one per
output or one per prediction; default 1) and ``plugin`` (``"highs"``).

``[mismatch]``: ``gain`` (relative, Delta k, default 0) and ``delay`` (extra
plant dead time in samples, 0 .. 1000, default 0), used by the simulation (a default run
of 60 steps with setpoint 1 is made when only ``[mismatch]`` is given).

``[simulation]``: ``steps`` (default 60, at most 10000), ``setpoint`` (default
1), ``disturbance`` (unmeasured output step, default 0): a number (step at
``k = 0``), a list per step (SISO), or for MIMO a list of ``ny`` numbers (one per
output) or a list per step of ``ny`` numbers; a per-step list has at most
``steps`` entries and holds its last one.  Runs
:func:`workbench.simulation.loop.simulate` against the exact plant.

``[fractional]`` (SISO only): the two bounding controllers of the
fractional-horizon alpha-controller of ch. 8 (eqs. 8.6-8.7,
``K = K0 + alpha (K1 - K0)``).  Controller 0 is ``([controller].P, M0, lam0)``,
controller 1 ``(P1, M1, lam1)``, both on the model of ``[model]`` with
``[controller].gamma_y``.  ``M0`` (default ``[controller].M``, ``1 <= M0 <= P``),
``M1`` (default ``M0 + 1`` when that is ``<= P1``, else required;
``1 <= M1 <= P1``, ``M1 != M0``), ``lam0`` / ``lam1`` (weights >= 0, a number or
one per move; default ``[controller].lam``), ``P1`` (default ``[controller].P``;
a per-prediction ``gamma_y`` list needs ``P1 = P``), ``alphas`` (grid points on
``[0, 1]``, an integer 2 .. 1001, default 21), ``eta`` (optional, >= 0: dynamic
tuning by eq. 8.8, reported under ``analyses.dynamic_tuning``) and ``window``
(samples of the residual mean, default 1; only with ``eta``).  Parsed into
``Spec.fractional`` (a dict with ``M0``, ``M1``, ``P0``, ``P1``, ``lam0``, ``lam1``,
``alphas``, ``eta``, ``window``) and reported under ``analyses.fractional``.

Validation: every number must be finite (TOML's ``nan`` / ``inf`` only as
constraint bounds), booleans are never numbers, integers are accepted where a
real is expected (not the reverse: ``n = 8.0`` is an error), lists must not be
empty (but ``slow = []``, no slow poles, is ``A2 = 1``), and sizes that
allocate memory are capped at :data:`workbench.app.spec.MAX_SIZE` = 1000
(``n``, ``P``, ``M`` each and for MIMO their sums over the channels, dead times
in samples, ``N_FB``, ``N_FF``, the fitted order and ``N``, ``P1``) and
magnitudes that overflow the analyses at
:data:`workbench.app.spec.MAX_MAGNITUDE` = 1e12 (setpoint, disturbance,
step data, slow poles, ``A2`` / ``D2``, ``[mismatch].gain``, every weight and
the Kalman variances); the message names the cap.  Unknown keys are errors at
every level, nested tables included.

The review dictionary
---------------------

SISO vectors are flat lists and per-output scalars plain numbers; MIMO ones are
lists per output (``step`` is ``(N, ny, nu)``, ``K`` is ``nu x nx``)::

    plant:      kind, Ts, ny, nu, num, den, delay, [channel_kind], step (S_1..S_N,
                N = max(P, n + d + 1)), dcgain, discrete_poles
    model:      n, variant ("incremental"), r, d, delay, nx, slow, A2, slow_poles,
                steady_state
    controller: horizon (what P predicts: from, P, dead_time, P_design, first, last,
                note), P (of the design, after the dead time), M, lam, gamma_y,
                gamma_s, K (K_mpc), R, solve, rcond, rank (=
                numerical_rank: of the stacked weighted matrix of eq. 4.9 at
                rank_rtol = max(size) * eps, rank_rule), rank_kept (singular values the
                solve used: all for "exact"), sigma_ratio
    analyses:
      conditioning: cond, cond_full, ve, recommended_M, decomposition, cond_lam_eq410,
                    cond_weighted, lam_for_cond_100, effective_cond, weighted, shape,
                    cond_normalised, input_scale, rule (the check judges effective_cond:
                    the solved problem Gamma_y^1/2 A with each input's columns divided by
                    their RMS norm, so units do not change it)
      poles:        exact, naive, controllable, uncontrollable, open_loop, dominant,
                    dominant_naive, spectral_radius, spectral_radius_naive,
                    controllable_dim, krylov_tol, marginal_tol, verdict, verdict_naive
      observer:     kind, description
      constraints:  (with [constraints]) du/u/y: {form, lo, hi}, enforced, note
      simulation:   (with [simulation] or [mismatch]) steps, t, y, u, du, setpoint,
                    disturbance, iae, final_error, observer, mismatch, plant (what it
                    ran against: the exact plant, or the dual model for noisy step
                    data); {status "skipped", reason} for a rank-deficient design
      whole_loop:   the loop the simulation runs (true plant + observer + MPC under
                    [mismatch]): status, spectral_radius, verdict, method (or reason)
      step_noise:   (kind = "step") noise estimate of the tail: status, sigma,
                    relative, order, per_order, noisy, rule, rtol
      mismatch:     (with [mismatch]) gain, delay, note
      constrained:  (with [constraints]) sec. 7.3 for the MPC-QP on the same model:
                    status (done | skipped + reason), equations, rows, max_rows,
                    subsets_two_sided, subsets_one_sided, full_rank_two_sided,
                    full_rank_one_sided, counts / counts_one_sided / counts_x_only
                    ({stable, marginal, unstable}), worst, unconstrained_rho,
                    realizable {status (done | partial | skipped), space, setpoint,
                    box, checked, realizable, counts, worst}, verdict (worst verdict
                    of the realizable sets, None when not decided) -- computed by
                    workbench.analysis.constrained.constrained_analysis, the summary of `compare`
      lp:           (with [constraints] or [lp]) MPC-LP vertex selections (eq. 7.13):
                    selections, stable, marginal, unstable, max_rho, worst,
                    unconstrained_rho, kind, status, verdict, details
      qp_hessian:   the MPC-QP Hessian the solver sees: size, eig_min, eig_max, cond,
                    positive_definite (lambda_min > 1e-12 lambda_max), plugin
      constrained_simulation: (with [constraints]) the constrained MPC-QP and MPC-LP
                    loops of `workbench compare` (qp / lp: y, u, du, status, iae,
                    max_violation, ...; t, setpoint, bounds, settings, tracking)
      softening:    (with [constraints].y, SISO) sec. 7.5.4: single / combinations
                    verdict counts of the psi -> inf limits, satisfied, worst
      fractional:   (with [fractional]) controller0 / controller1, alpha grid, exact
                    spectral_radius per alpha, gains, alpha_max_exact (+ limited_by,
                    verified), alpha_max_formula (Lemma 8.2; None: no bound)
      usl:          (with [fractional] and [constraints]) sec. 8.4 loop: alpha, y, u, du
                    per step, status_counts, alpha_min, ise
      dynamic_tuning: (with [fractional].eta) sec. 8.5.1: the eq. 8.8 loop with the
                    plant gain x (1 + [mismatch].gain) from half-way: alpha, y per
                    step, alpha_mean_after_change, ise (tuned, alpha = 0, alpha = 1)
    checks: [{id, status (pass|warn|fail|skipped), detail, advice (warn / fail: what
            to do)}] ("skipped": the check could not be decided; its detail says why)
            -- steady_state_gain first (rank / cond of G(1) against the setpoints,
            workbench.analysis.steady_state: warn when a setpoint is outside range(G(1)),
            fail when the DC gain is 0 or the loop's input ramps; names the structural
            output direction(s) and a non-unique steady input; analyses.steady_state
            holds the loop's reachable steady state and the weighted least-squares one),
            design_rank (fail: rank deficient with solve = "exact"),
            step_data_noise (kind = "step"), nominal_stability (a pole at 1 that is the
            structural, uncontrollable steady-state direction is named as such, not as a
            marginal design), conditioning, naive_vs_exact, observer_stability,
            qp_hessian, internal_stability / robust_gain / robust_delay (exact
            margins; d > 0 as shift states; MIMO: per input channel, all inputs
            together, a common extra delay; a fixed pole on |z| = 1 is left out and
            named; "skipped" with the reason when undecidable), with a simulation
            offset_free and constraints_in_simulation,
            with [constraints] constrained_stability (pass: every realizable active set
            is stable; warn: some realizable set is marginal / unstable, or the analysis
            was skipped / partial), constrained_simulation, lp_stability (pass: every
            vertex selection stable) and softening_sufficient, with [fractional]
            fractional_stability, (with eta) dynamic_tuning and (with [constraints])
            usl_feasible.  An internally unstable whole loop (analyses.whole_loop or
            internal_stability) fails every simulation check and every model-loop
            stability check (workbench.app.review.verdicts.dominate).
    verdict: {status (pass|warn|fail), reason} -- the overall verdict, whole loop first.
            ``workbench review --out DIR`` writes DIR/review.json and a self-contained
            DIR/review.html (workbench.app.report.review_page).

Realizability is decided in the parameter space
:data:`workbench.analysis.constrained.REGION_SPACE` (X in the controllable subspace of
``(Phi, theta)``, u(k-1) free), constant setpoint, box
:data:`workbench.analysis.constrained.REGION_BOX` (in units of each channel's bounds), within the
work budget :data:`workbench.analysis.regions.LP_BUDGET` (LPs, not seconds); designs whose
enumeration is too large
(:data:`workbench.analysis.constrained.ENUM_COST_LIMIT`, typically MIMO) are skipped with the
reason stated.
"""

from __future__ import annotations

import os
from typing import Any

from workbench.app.review.analyses import REVIEW_STAGES, run
from workbench.app.spec import Spec, as_spec, load_spec, parse

__all__ = ["REVIEW_STAGES", "review_file", "review", "review_spec", "Spec", "as_spec", "parse",
           "load_spec"]


def review_file(path: str | os.PathLike, progress: Any = None) -> dict:
    """Review the design in a PLANT.toml file (reference: docs/PLANT.md; ``"-"`` reads
    standard input).  Validation is :func:`workbench.app.spec.load_spec`, the one
    path ``workbench review`` and ``workbench compare`` use too.  ``progress`` is
    advanced once per stage (:data:`REVIEW_STAGES`).

    Raises
    ------
    WorkbenchError
        The file is missing, not valid TOML, or does not follow the schema; the
        message names the file, the field and what was expected.
    """
    return run(load_spec(path), progress=progress)


def review_spec(spec: Spec, progress: Any = None) -> dict:
    """Review an already validated :class:`Spec` (:func:`load_spec` / :func:`parse`)."""
    return run(spec, progress=progress)


def review(spec: Spec | dict[str, Any] | str | os.PathLike | None = None, *,
           source: str | None = None, progress: Any = None, plant: Any = None,
           model: Any = None, controller: Any = None, Ts: float | None = None,
           observer: Any = None, constraints: Any = None, mismatch: Any = None,
           simulation: Any = None, feedforward: Any = None, qp: Any = None, lp: Any = None,
           fractional: Any = None) -> dict:
    """Review a design: every available analysis, its checks and an overall verdict.

    The design is a PLANT.toml -- a path, a document already parsed into a dict
    (``tomllib`` layout) or a validated :class:`Spec` -- or its parts as Python objects:
    a plant (``wb.tf`` / ``wb.dtf`` / ``wb.mimo`` / ``wb.StepData`` or a python-control
    system) and the tables' settings as mappings (:meth:`Spec.from_parts`); ``model=`` and
    ``controller=`` may also be a designed ``DualModel.from_plant`` / ``wb.unconstrained``
    object, which stands for the settings it records.  Either way
    :func:`workbench.app.spec.parse` validates it, so both give the same review.

    Parameters
    ----------
    spec : Spec, dict, str or path, optional
        The PLANT.toml (reference: docs/PLANT.md).  Leave it out to give the parts.
    source : str, optional
        Name used in error messages for a dict ``spec`` (default ``"PLANT.toml"``).
    progress : Progress, optional
        Advanced once per stage of the review (:data:`REVIEW_STAGES`).
    plant : Plant or control.TransferFunction or control.StateSpace
        The plant (with ``spec`` left out).
    model : mapping or int
        ``[model]`` keys (``n``, ``slow``, ``delay``, ``steady_state``) or the order ``n``.
    controller : mapping
        ``[controller]`` keys (``P``, ``M``, ``lam``, ``gamma_y``, ...).
    Ts : float, optional
        Sampling interval, for a continuous plant built without one.
    observer, constraints, mismatch, simulation, feedforward, qp, lp, fractional : optional
        The optional tables (``observer`` may be the kind alone, e.g. ``"deadbeat"``);
        tuples and numpy arrays are accepted where the file has lists.

    Returns
    -------
    dict
        ``plant``, ``model``, ``controller``, ``size_guard``, ``analyses``, ``checks``
        and ``verdict`` (module docstring; JSON Schema docs/schemas/review.schema.json).

    Raises
    ------
    WorkbenchError
        Bad input; the message names the file or argument, the field and what was
        expected.

    Examples
    --------
    >>> import workbench as wb
    >>> doc = wb.review(plant=wb.tf([1.0], [1.0, 1.0], Ts=0.3), model={"n": 8},
    ...                 controller={"P": 8, "M": 1})
    >>> doc["verdict"]["status"], doc["analyses"]["poles"]["verdict"]
    ('pass', 'stable')
    >>> [c["id"] for c in doc["checks"]][:3]
    ['steady_state_gain', 'design_rank', 'nominal_stability']

    The same design as a PLANT.toml document gives the same review:

    >>> toml = {"plant": {"kind": "tf", "num": [1.0], "den": [1.0, 1.0], "Ts": 0.3},
    ...         "model": {"n": 8}, "controller": {"P": 8, "M": 1}}
    >>> wb.review(toml)["checks"] == doc["checks"]
    True

    So do the designed objects (they stand for the settings they record):

    >>> plant = wb.tf([1.0], [1.0, 1.0], Ts=0.3)
    >>> model = wb.DualModel.from_plant(plant, n=8, slow="exact", delay="auto")
    >>> wb.review(plant=plant, model=model,
    ...           controller=wb.unconstrained(model, P=8, M=1))["checks"] == doc["checks"]
    True
    >>> wb.review(plant=wb.tf([1.0], [1.0, 1.0], Ts=0.3), model={"n": 8},
    ...           controller={"P": 0, "M": 1})
    Traceback (most recent call last):
    ...
    workbench.base.errors.WorkbenchError: Spec.from_parts: controller.P: ...
    """
    parts = {k: v for k, v in dict(
        plant=plant, model=model, controller=controller, Ts=Ts, observer=observer,
        constraints=constraints, mismatch=mismatch, simulation=simulation,
        feedforward=feedforward, qp=qp, lp=lp, fractional=fractional).items() if v is not None}
    return run(as_spec(spec, source=source, **parts), progress=progress)
