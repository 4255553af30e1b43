"""``review()`` / ``compare()`` from Python objects: the same Spec and the same review as
the equivalent PLANT.toml, and errors that name the argument (workbench.app.spec.from_parts)."""

from __future__ import annotations

import dataclasses
import tomllib

import control as ct
import numpy as np
import pytest

import workbench as wb
from workbench.app.spec import PARTS_SOURCE, Spec, as_spec, parse, parts_document
from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import to_json

TOML = """\
[plant]
kind = "tf"
num = [0.5]
den = [1.0, 0.6, 0.05]
delay = 0.6
Ts = 0.3

[model]
n = 12
slow = "exact"

[controller]
P = 10
M = 2
lam = [0.1, 0.2]

[observer]
kind = "beta"
beta = 0.5

[mismatch]
gain = 0.2
delay = 1

[simulation]
steps = 40
setpoint = 1.0
disturbance = 0.1
"""
"""A SISO design with dead time, per-move weights, an observer, mismatch and a run."""


def parts() -> dict:
    """The Python objects of :data:`TOML` (python-control plant, tuples, numpy values)."""
    return dict(plant=wb.tf(np.array([1.0]), [2.0, 1.2, 0.1], delay=0.6), Ts=0.3,
                model={"n": np.int64(12), "slow": "exact"},
                controller={"P": 10, "M": 2, "lam": np.array([0.1, 0.2])},
                observer={"kind": "beta", "beta": 0.5}, mismatch={"gain": 0.2, "delay": 1},
                simulation={"steps": 40, "setpoint": 1.0, "disturbance": np.float64(0.1)})


@pytest.fixture(scope="module")
def reviews():
    return (to_json(wb.review(tomllib.loads(TOML))), to_json(wb.review(**parts())))


def test_parts_give_the_spec_of_the_toml():
    a, b = parse(tomllib.loads(TOML), PARTS_SOURCE), Spec.from_parts(**parts())
    for name in Spec.__dataclass_fields__:
        if name != "plant":
            assert getattr(a, name) == getattr(b, name), name
    # the plant: same coefficients after normalisation (1/(s^2 + .6 s + .05) scaled by 0.5)
    assert np.array_equal(a.plant.num, b.plant.num) and np.array_equal(a.plant.den, b.plant.den)
    assert a.plant.delay == b.plant.delay and a.Ts == b.Ts


def test_parts_give_the_review_of_the_toml(reviews):
    from_toml, from_parts = reviews
    assert from_parts == from_toml
    assert {c["id"] for c in from_parts["checks"]} >= {"offset_free", "robust_gain"}


def test_python_control_plants_are_accepted():
    cont = Spec.from_parts(plant=ct.tf([0.5], [1.0, 0.6, 0.05]), Ts=0.3, model=12,
                           controller={"P": 10, "M": 2})
    assert cont.kind == "tf" and cont.plant_echo["den"] == [1.0, 0.6, 0.05]
    disc = Spec.from_parts(plant=ct.tf([0.2], [1.0, -0.8], dt=0.5), model=6,
                           controller={"P": 6, "M": 1})
    assert (disc.kind, disc.Ts, disc.plant_echo["num"]) == ("dtf", 0.5, [0.0, 0.2])
    mimo = Spec.from_parts(plant=ct.tf([[[1.0], [0.5]], [[0.3], [1.0]]],
                                       [[[5.0, 1.0], [4.0, 1.0]], [[3.0, 1.0], [6.0, 1.0]]]),
                           Ts=1.0, model=10, controller={"P": 10, "M": 2})
    assert (mimo.kind, mimo.ny, mimo.nu, mimo.plant_echo["channel_kind"]) == ("mimo", 2, 2, "tf")
    step = Spec.from_parts(plant=wb.StepData(np.linspace(0.1, 1.0, 30), Ts=2.0),
                           model={"n": 8, "slow": "dmc"}, controller={"P": 8, "M": 1})
    assert (step.kind, step.Ts, step.plant_echo["N"]) == ("step", 2.0, 30)


def test_compare_from_parts_is_compare_of_the_toml():
    toml = ('[plant]\nkind = "dtf"\nnum = [0, 0.4]\nden = [1, -0.7]\n[model]\nn = 6\n'
            '[controller]\nP = 6\nM = 1\nlam = 0.1\n[constraints]\ndu = [-0.3, 0.3]\n'
            '[simulation]\nsteps = 20\n')
    a = wb.compare(tomllib.loads(toml))
    b = wb.compare(plant=wb.dtf([0, 0.4], [1, -0.7]), model=6,
                   controller={"P": 6, "M": 1, "lam": 0.1}, constraints={"du": (-0.3, 0.3)},
                   simulation={"steps": 20})
    for name in ("qp", "lp"):
        assert np.array_equal(a[name]["u"], b[name]["u"]), name
        assert a[name]["status"] == b[name]["status"]
    assert a["summary"]["tracking"]["better"] == b["summary"]["tracking"]["better"]


@pytest.mark.parametrize("kwargs, message", [
    (dict(plant=3.0), "Spec.from_parts: plant: expected a workbench plant"),
    (dict(plant=wb.tf([1.0], [1.0, 1.0])), "Spec.from_parts: Ts: the continuous plant has no"),
    (dict(plant=wb.dtf([0, 1.0], [1, -0.5], Ts=2.0), Ts=1.0),
     "Spec.from_parts: Ts: the discrete plant is sampled at Ts = 2.0, not 1.0"),
    (dict(model=[8]), "Spec.from_parts: model: expected a mapping of [model] keys or the order n"),
    (dict(model=None), "Spec.from_parts: model: missing"),
    (dict(controller={"P": 0, "M": 1}), "Spec.from_parts: controller.P: expected"),
    (dict(controller={"P": 8, "M": 1, "tau": 1}), "Spec.from_parts: controller.tau: unknown key"),
    (dict(constraints={"du": (1.0, -1.0)}), "Spec.from_parts: constraints.du"),
    (dict(constraints={"du": (-1.0, object())}),
     "constraints['du'][1]: expected numbers, strings, lists or tables"),
    (dict(observer=3), "Spec.from_parts: observer: expected a mapping of [observer] keys or the "
                       "observer kind"),
    (dict(observer="kalmann"), "Spec.from_parts: observer.kind: expected one of"),
    (dict(horizon=3), "Spec.from_parts: horizon: unknown argument"),
])
def test_bad_parts_name_the_argument(kwargs, message):
    base = dict(plant=wb.tf([1.0], [1.0, 1.0], Ts=0.3), model=8, controller={"P": 8, "M": 1})
    with pytest.raises(WorkbenchError) as exc:
        Spec.from_parts(**{**base, **kwargs})
    assert message in str(exc.value), str(exc.value)


def designed() -> dict:
    """:func:`parts` with the model and controller of :data:`TOML` designed as objects."""
    p = parts()
    plant = p["plant"]
    model = wb.DualModel.from_plant(plant, n=12, slow="exact", Ts=0.3, delay="auto")
    return {**p, "model": model, "controller": wb.unconstrained(model, P=10, M=2,
                                                                 lam=np.array([0.1, 0.2]))}


def test_designed_objects_give_the_review_of_the_toml(reviews):
    from_toml, _ = reviews
    d = designed()
    assert d["model"].d == (2,)                           # the dead time is in the case
    assert d["model"].settings.table() == {"n": 12, "slow": "exact", "form": "incremental",
                                           "delay": "auto", "steady_state": False}
    assert parts_document(**d)["controller"] == {"P": 10, "M": 2, "lam": [0.1, 0.2],
                                                 "gamma_y": 1.0, "gamma_s": 0.0,
                                                 "solve": "exact"}
    assert to_json(wb.review(**d)) == from_toml


def test_a_model_built_otherwise_is_refused_with_what_to_pass():
    plant = wb.tf([1.0], [1.0, 1.0], Ts=0.3)
    model = wb.DualModel.from_A2(plant.step(10), 8, [1.0, -np.exp(-0.3)])
    assert model.settings is None
    with pytest.raises(WorkbenchError, match="^Spec.from_parts: model: this DualModel was not "
                                             "built by DualModel.from_plant; pass its settings "
                                             "as a mapping"):
        wb.review(plant=plant, model=model, controller={"P": 8, "M": 1})
    ctrl = wb.unconstrained(wb.DualModel.from_plant(plant, n=8), P=8, M=1)
    with pytest.raises(WorkbenchError, match="^Spec.from_parts: controller: this "
                                             "UnconstrainedMPC was not built by unconstrained"):
        Spec.from_parts(plant=plant, model=8, controller=dataclasses.replace(ctrl, settings=None))


def test_designed_mimo_objects_give_their_per_channel_settings():
    plant = ct.tf([[[1.0], [0.5]], [[0.3], [1.0]]],
                  [[[5.0, 1.0], [4.0, 1.0]], [[3.0, 1.0], [6.0, 1.0]]])
    model = wb.DualModel.from_plant(plant, n=[10, 8], Ts=1.0, delay="auto")
    spec = Spec.from_parts(plant=plant, Ts=1.0, model=model,
                           controller=wb.unconstrained(model, P=[10, 9], M=[2, 1], lam=0.1))
    assert (spec.n, spec.P, spec.M, spec.lam) == ([10, 8], [10, 9], [2, 1], 0.1)


def test_a_controller_on_another_model_is_refused():
    plant = wb.tf([1.0], [1.0, 1.0], Ts=0.3)
    model = wb.DualModel.from_plant(plant, n=8, slow="exact")
    other = wb.DualModel.from_plant(plant, n=8, slow="dmc")
    with pytest.raises(WorkbenchError, match="^Spec.from_parts: controller: its model is not "
                                             "`model`$"):
        wb.review(plant=plant, model=model, controller=wb.unconstrained(other, P=8, M=1))
    # with the model as settings: the controller's model must be the one they give
    with pytest.raises(WorkbenchError, match="controller: its model is not the model `model` "
                                             "gives on `plant`"):
        Spec.from_parts(plant=plant, model={"n": 8, "slow": "dmc", "delay": "none"},
                        controller=wb.unconstrained(model, P=8, M=1))
    # a model built on another plant: its settings give another model on `plant`
    with pytest.raises(WorkbenchError, match="model: its settings .* give another model on "
                                             "`plant`"):
        Spec.from_parts(plant=wb.tf([2.0], [1.0, 1.0], Ts=0.3), model=model,
                        controller={"P": 8, "M": 1})


def test_spec_and_parts_are_exclusive_and_the_forms_agree(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text(TOML)
    with pytest.raises(WorkbenchError, match="spec: give a PLANT.toml .* or its parts"):
        as_spec(str(path), plant=wb.tf([1.0], [1.0, 1.0], Ts=0.3))
    with pytest.raises(WorkbenchError, match="spec: expected a Spec, a PLANT.toml path"):
        as_spec(3)
    with pytest.raises(WorkbenchError, match="Spec.from_parts: controller: missing"):
        as_spec(plant=wb.tf([1.0], [1.0, 1.0], Ts=0.3), model=8)
    spec = as_spec(path)
    assert as_spec(spec) is spec and spec.source == str(path)
    assert parts_document(**parts())["controller"] == {"P": 10, "M": 2, "lam": [0.1, 0.2]}
