"""Build steps shared by ``workbench review`` and ``workbench compare``: PLANT.toml spec
-> dual model, controller, observer and MPC-QP / MPC-LP problems.

Moved here from :mod:`workbench.app.compare` and :mod:`workbench.app.review.analyses` (issue 15).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from workbench.app.spec import Spec, lib_call, relabel
from workbench.base.errors import WorkbenchError
from workbench.design import unconstrained
from workbench.design.mpc import UnconstrainedMPC
from workbench.estimation.observers import observer_gain
from workbench.identification.tail import TailFit, fit_tail
from workbench.model.dualmodel import DualModel
from workbench.problems import MPCLP, MPCQP, MPCSpec

__all__ = [
    "build_controller",
    "build_model",
    "build_mpc_spec",
    "build_problems",
    "fit_slow",
    "observer_for_simulation",
    "spec_error",
]


# --------------------------------------------------------------------------- building
def _horizon_bounds(b: dict, groups: Sequence[int]) -> tuple[Any, Any]:
    """``(lo, hi)`` for :class:`MPCSpec` from a parsed ``[constraints]`` entry.

    A pair stays scalar; per-step lists (``max(groups)`` entries, step ``j`` of
    channel ``l`` used for ``j < groups[l]``) become one value per horizon step,
    channel by channel.
    """
    if b["form"] == "pair":
        return b["lo"], b["hi"]
    lo, hi = [], []
    for c, g in enumerate(groups):
        for j in range(g):
            if b["form"] == "per_step":
                lo.append(b["lo"][j])
                hi.append(b["hi"][j])
            else:
                lo.append(b["lo"][j][c])
                hi.append(b["hi"][j][c])
    return lo, hi


_SPEC_FIELDS = {
    "du_min": "[constraints].du", "du_max": "[constraints].du",
    "u_min": "[constraints].u", "u_max": "[constraints].u",
    "y_min": "[constraints].y", "y_max": "[constraints].y",
    "psi": "[lp].psi", "lam": "[controller].lam", "gamma_y": "[controller].gamma_y",
    "gamma_s": "[controller].gamma_s", "P": "[controller].P", "M": "[controller].M",
    "model": "[model]",
}


def spec_error(spec: Spec, exc: WorkbenchError) -> WorkbenchError:
    """A library error (``"du_min: ..."``, ``"psi: ..."``) relabelled with file and field."""
    msg = str(exc)
    head, sep, rest = msg.partition(":")
    field = _SPEC_FIELDS.get(head.strip())
    if sep and field:
        return WorkbenchError(f"{spec.source}: {field}: {head.strip()}:{rest}")
    return WorkbenchError(f"{spec.source}: [constraints]: {msg}")


def build_mpc_spec(spec: Spec, ctrl: UnconstrainedMPC) -> MPCSpec:
    """The one :class:`MPCSpec` both controllers use.

    Parameters
    ----------
    spec : Spec
        Validated PLANT.toml.
    ctrl : UnconstrainedMPC
        The ``[controller]`` design (supplies the per-channel horizons).

    Returns
    -------
    MPCSpec
        ``P``, ``M``, ``lam``, ``gamma_y``, ``gamma_s`` of ``[controller]``, ``psi`` of
        ``[lp]`` (default 1) and the hard bounds of ``[constraints]``.
    """
    Ms, Ps = list(ctrl.M), list(ctrl.P)
    kw: dict[str, Any] = {}
    for key, groups in (("du", Ms), ("u", Ms), ("y", Ps)):
        b = (spec.constraints or {}).get(key)
        if b is not None:
            kw[f"{key}_min"], kw[f"{key}_max"] = _horizon_bounds(b, groups)
    psi = spec.lp["psi"] if spec.lp else 1.0
    try:
        return MPCSpec(P=Ps, M=Ms, lam=spec.lam, gamma_y=spec.gamma_y, gamma_s=spec.gamma_s,
                       psi=psi, **kw)
    except WorkbenchError as exc:
        raise spec_error(spec, exc) from exc


def build_problems(spec: Spec, model: DualModel, mspec: MPCSpec) -> tuple[MPCQP, MPCLP]:
    """``(MPCQP, MPCLP)`` on the same model and spec, with the ``[qp]`` / ``[lp]`` plugins.

    Raises
    ------
    WorkbenchError
        A bound or weight does not fit the model (message names the field).
    SolverError
        A CasADi plugin is not available (the CLI exits with 1).
    """
    try:
        rs = mspec.resolve(model)
    except WorkbenchError as exc:
        raise spec_error(spec, exc) from exc
    qp = MPCQP(model, rs, plugin=(spec.qp or {}).get("plugin"))
    lp = MPCLP(model, rs, plugin=(spec.lp or {}).get("plugin"))
    return qp, lp


# --------------------------------------------------------------------------- building
def fit_slow(spec: Spec) -> TailFit | None:
    """Sec. 2.6: fit ``A2`` to the step tail when ``[model].slow`` asks for it."""
    if not (isinstance(spec.slow, dict) and "fit" in spec.slow):
        return None
    n = spec.n
    N = spec.slow["N"]
    if N is None:
        N = spec.plant.S.size if spec.kind == "step" else 4 * n
    S = spec.plant.step(N, spec.Ts)
    return lib_call(spec.source, "model", ("n", "slow", "slow.N", "slow.fit", "slow.method"),
                    fit_tail, S, n, spec.slow["fit"], spec.slow["method"], N)


def build_model(spec: Spec, fit: TailFit | None = None) -> DualModel:
    """``DualModel.from_plant`` with the [model] settings (incremental form, eq. 2.13)."""
    slow = None if fit is None else {"A2": fit.A2}
    try:
        return DualModel.from_plant(spec.plant, **spec.model_arguments(slow))
    except WorkbenchError as exc:
        msg = str(exc)
        table = "plant" if msg.startswith("plant:") else "model"
        if table == "plant":
            raise WorkbenchError(f"{spec.source}: [plant]: {msg.partition(':')[2].strip()}") \
                from exc
        raise WorkbenchError(relabel(spec.source, "model",
                                     ("n", "slow", "delay", "form", "steady_state"), msg)) from exc


def build_controller(spec: Spec, model: DualModel) -> UnconstrainedMPC:
    """``design.unconstrained`` with the [controller] settings (eqs. 4.3-4.9)."""
    return lib_call(
        spec.source, "controller", ("P", "M", "lam", "gamma_y", "gamma_s", "solve", "rcond"),
        unconstrained, model, **spec.controller_arguments(),
    )



def observer_for_simulation(spec: Spec, model: DualModel):
    """What :func:`simulate` takes: "dmc" / "none" by name, any other kind as its gain."""
    kind = spec.observer["kind"]
    if kind in ("dmc", "none"):
        return kind
    return observer_gain(model, kind, **spec.observer["params"])  # d > 0: on shift states


def certificate_setpoint(spec: Spec, ny: int) -> list[float]:
    """The setpoint at which the switched loop is certified: the ``[simulation]`` setpoint
    held at the end of the run (a list of rows: its last row), else 1 per output."""
    sim = spec.simulation or {}
    r = sim.get("setpoint", 1.0)
    if isinstance(r, int | float):
        return [float(r)] * ny
    if ny == 1:
        v = r[-1] if isinstance(r, list) else r
        return [float(v[0] if isinstance(v, list) else v)]
    return [float(v) for v in (r[-1] if isinstance(r[0], list) else r)]
