"""Reading and strict validation of PLANT.toml (schema: see :mod:`workbench.review`).

Every problem raises a :class:`~workbench.errors.WorkbenchError` whose one-line
message names the file, the ``[table].field`` and what was expected, e.g.
``PLANT.toml: [plant].den: expected a non-empty list of numbers, got "abc"``.
Unknown tables and keys are errors (a typo must not pass silently).
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from workbench import plants
from workbench.errors import WorkbenchError
from workbench.plants import Plant
from workbench.problems.lp import LP_PLUGINS
from workbench.problems.qp import QP_PLUGINS

__all__ = [
    "TABLES",
    "OBSERVERS",
    "Spec",
    "load_toml",
    "parse",
    "show",
    "lib_call",
]

TABLES = ("plant", "model", "controller", "observer", "constraints", "mismatch", "simulation",
          "feedforward", "qp", "lp")
"""Tables a PLANT.toml may hold, in the order of DESIGN.md."""

REQUIRED_TABLES = ("plant", "model", "controller")

OBSERVERS = {
    "dmc": (), "none": (), "deadbeat": (), "beta": ("beta",), "kalman": ("W", "V"),
    "nfb": ("N_FB", "beta"), "lee_morari": ("f", "fb"), "integrator": ("D2",),
}
"""Observer kinds of ch. 5 (eq. 5.15) and the [observer] keys each one takes."""

MAX_STEPS = 10_000

_MISSING = object()


# --------------------------------------------------------------------------- formatting
def show(value: Any, limit: int = 80) -> str:
    """Render a TOML value as the user wrote it (strings quoted, lists bracketed)."""

    def rec(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v, ensure_ascii=False)
        if isinstance(v, float):
            if math.isnan(v):
                return "nan"
            if math.isinf(v):
                return "inf" if v > 0 else "-inf"
            return repr(v)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(rec(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{k} = {rec(x)}" for k, x in v.items()) + "}"
        return str(v)

    text = rec(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


# --------------------------------------------------------------------------- reader
class _Reader:
    """Carries the source name into every error message."""

    def __init__(self, source: str) -> None:
        self.source = source

    def error(self, where: str, message: str) -> WorkbenchError:
        return WorkbenchError(f"{self.source}: {where}: {message}")

    # scalar validators -------------------------------------------------------------
    def number(self, where: str, v: Any, *, lo: float | None = None, lo_open: bool = False,
               what: str = "a number") -> float:
        """A finite real number, optionally ``>= lo`` (``> lo`` with ``lo_open``)."""
        if not _is_number(v) or not math.isfinite(v):
            raise self.error(where, f"expected {what}, got {show(v)}")
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise self.error(where, f"expected {what}, got {show(v)}")
        return float(v)

    def integer(self, where: str, v: Any, lo: int, what: str | None = None) -> int:
        what = what or f"an integer >= {lo}"
        if not _is_int(v) or v < lo:
            raise self.error(where, f"expected {what}, got {show(v)}")
        return int(v)

    def numlist(self, where: str, v: Any) -> list[float]:
        """A non-empty list of finite numbers."""
        if (not isinstance(v, list) or not v
                or not all(_is_number(x) and math.isfinite(x) for x in v)):
            raise self.error(where, f"expected a non-empty list of numbers, got {show(v)}")
        return [float(x) for x in v]

    def choice(self, where: str, v: Any, options: Sequence[str]) -> str:
        if not isinstance(v, str) or v not in options:
            opts = ", ".join(f'"{o}"' for o in options)
            raise self.error(where, f"expected one of {opts}, got {show(v)}")
        return v

    def boolean(self, where: str, v: Any) -> bool:
        if not isinstance(v, bool):
            raise self.error(where, f"expected true or false, got {show(v)}")
        return v


class _Table:
    """One table of the file: its keys, checked against the allowed ones."""

    def __init__(self, rd: _Reader, name: str, data: Any) -> None:
        if not isinstance(data, dict):
            raise rd.error(f"[{name}]", f"expected a table, got {show(data)}")
        self.rd, self.name, self.data = rd, name, data

    def where(self, key: str) -> str:
        return f"[{self.name}].{key}"

    def allow(self, allowed: Sequence[str]) -> None:
        unknown = [k for k in self.data if k not in allowed]
        if unknown:
            also = f"; also unknown: {', '.join(unknown[1:])}" if len(unknown) > 1 else ""
            raise self.rd.error(
                self.where(unknown[0]),
                f"unknown key (expected one of: {', '.join(allowed)}){also}",
            )

    def has(self, key: str) -> bool:
        return key in self.data

    def get(self, key: str, default: Any = _MISSING) -> Any:
        if key not in self.data:
            if default is _MISSING:
                raise self.rd.error(self.where(key), "missing required key")
            return default
        return self.data[key]


def lib_call(source: str, table: str, keys: Sequence[str], fn: Callable, *args, **kw):
    """Call library code and re-raise its :class:`WorkbenchError` with file and table.

    A library message ``"name: text"`` whose ``name`` is one of ``keys`` becomes
    ``"<source>: [table].name: text"``; any other becomes ``"<source>: [table]: msg"``.
    """
    try:
        return fn(*args, **kw)
    except WorkbenchError as exc:
        raise WorkbenchError(relabel(source, table, keys, str(exc))) from exc


def relabel(source: str, table: str, keys: Sequence[str], msg: str) -> str:
    head, sep, rest = msg.partition(":")
    base = head.split("[")[0].split(".")[0].strip()
    if sep and base in keys:
        return f"{source}: [{table}].{head.strip()}:{rest}"
    return f"{source}: [{table}]: {msg}"


# --------------------------------------------------------------------------- the spec
@dataclass
class Spec:
    """A validated PLANT.toml.

    Attributes hold plain Python values ready for the library calls; ``siso``
    is true for ``kind = "tf"`` / ``"dtf"`` (vectors are then reported flat).
    """

    source: str
    kind: str
    plant: Plant
    Ts: float
    ny: int
    nu: int
    siso: bool
    plant_echo: dict
    n: int | list[int]
    slow: Any
    slow_echo: Any
    model_delay: Any
    steady_state: bool
    P: int | list[int]
    M: int | list[int]
    lam: float | list[float]
    gamma_y: float | list[float]
    gamma_s: float
    solve: str
    rcond: float | None
    observer: dict
    constraints: dict | None
    mismatch: dict | None
    simulation: dict | None
    feedforward: dict | None = None
    qp: dict | None = None
    lp: dict | None = None


def load_toml(path: str | os.PathLike) -> dict:
    """Read a TOML file; every failure becomes a :class:`WorkbenchError` naming the file."""
    name = os.fspath(path)
    try:
        with open(name, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise WorkbenchError(f"{name}: no such file") from None
    except IsADirectoryError:
        raise WorkbenchError(f"{name}: is a directory, expected a PLANT.toml file") from None
    except tomllib.TOMLDecodeError as exc:
        raise WorkbenchError(f"{name}: TOML syntax error: {exc}") from None
    except UnicodeDecodeError as exc:
        raise WorkbenchError(f"{name}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise WorkbenchError(f"{name}: cannot read the file ({exc.strerror})") from None


def parse(data: Any, source: str = "PLANT.toml") -> Spec:
    """Validate a parsed PLANT.toml document and build the plant.

    Parameters
    ----------
    data : dict
        The document as returned by :func:`tomllib.load`.
    source : str
        File name used in error messages.
    """
    rd = _Reader(source)
    if not isinstance(data, dict):
        raise rd.error("document", f"expected TOML tables, got {show(data)}")
    for key, value in data.items():
        if key not in TABLES:
            kind = "table" if isinstance(value, dict) else "top-level key"
            raise rd.error(f"[{key}]" if kind == "table" else key,
                           f"unknown {kind} (expected tables: "
                           + ", ".join(f"[{t}]" for t in TABLES) + ")")
    for t in REQUIRED_TABLES:
        if t not in data:
            raise rd.error(f"[{t}]", "missing required table")
    plant_info = _parse_plant(rd, _Table(rd, "plant", data["plant"]))
    siso = plant_info["kind"] != "mimo"
    ny, nu = plant_info["plant"].ny, plant_info["plant"].nu
    model = _parse_model(rd, _Table(rd, "model", data["model"]), ny, siso)
    ctrl = _parse_controller(rd, _Table(rd, "controller", data["controller"]), ny, nu, siso,
                             model["steady_state"])
    observer = _parse_observer(rd, data.get("observer"))
    constraints = None
    if "constraints" in data:
        constraints = _parse_constraints(rd, _Table(rd, "constraints", data["constraints"]),
                                         ny, nu)
    mismatch = None
    if "mismatch" in data:
        mismatch = _parse_mismatch(rd, _Table(rd, "mismatch", data["mismatch"]))
    simulation = None
    if "simulation" in data:
        simulation = _parse_simulation(rd, _Table(rd, "simulation", data["simulation"]),
                                       ny, siso)
    if constraints:
        _check_constraint_lengths(rd, constraints, ctrl["P"], ctrl["M"])
    qp = _parse_qp(rd, _Table(rd, "qp", data["qp"])) if "qp" in data else None
    lp = (_parse_lp(rd, _Table(rd, "lp", data["lp"]), ctrl["P"], ny)
          if "lp" in data else None)
    feedforward = None
    if "feedforward" in data:
        if not siso:
            raise rd.error("[feedforward]", "predictive feedforward is reviewed for SISO plants")
        feedforward = _parse_feedforward(rd, _Table(rd, "feedforward", data["feedforward"]),
                                         plant_info["Ts"])
    return Spec(
        source=source, kind=plant_info["kind"], plant=plant_info["plant"], Ts=plant_info["Ts"],
        ny=ny, nu=nu, siso=siso, plant_echo=plant_info["echo"],
        n=model["n"], slow=model["slow"], slow_echo=model["slow_echo"],
        model_delay=model["delay"], steady_state=model["steady_state"],
        P=ctrl["P"], M=ctrl["M"], lam=ctrl["lam"], gamma_y=ctrl["gamma_y"],
        gamma_s=ctrl["gamma_s"], solve=ctrl["solve"], rcond=ctrl["rcond"],
        observer=observer, constraints=constraints, mismatch=mismatch, simulation=simulation,
        feedforward=feedforward, qp=qp, lp=lp,
    )


# --------------------------------------------------------------------------- [feedforward]
def _parse_feedforward(rd: _Reader, t: _Table, Ts: float) -> dict:
    """Measured disturbance channel (ch. 5): ``kind = "tf" | "dtf"``, ``N_FF``, ``gamma``."""
    kind = rd.choice(t.where("kind"), t.get("kind", "tf"), ("tf", "dtf"))
    t.allow(("kind", "num", "den", "delay", "N_FF", "gamma"))
    num = rd.numlist(t.where("num"), t.get("num"))
    den = rd.numlist(t.where("den"), t.get("den"))
    delay = _delay_value(rd, t.where("delay"), t.get("delay", 0.0 if kind == "tf" else 0), kind)
    keys = ("num", "den", "delay")
    if kind == "tf":
        channel = lib_call(rd.source, "feedforward", keys, plants.tf, num, den, delay, Ts)
    else:
        channel = lib_call(rd.source, "feedforward", keys, plants.dtf, num, den, Ts, delay)
    N_FF = rd.integer(t.where("N_FF"), t.get("N_FF", 1), 1, "the feedforward horizon, >= 1")
    gamma = rd.number(t.where("gamma"), t.get("gamma", 0.0), lo=0.0,
                      what="a weight >= 0 (eq. 5.10)")
    return {"plant": channel, "N_FF": N_FF, "gamma": gamma,
            "echo": {"kind": kind, "num": num, "den": den, "delay": delay, "N_FF": N_FF,
                     "gamma": gamma}}


# --------------------------------------------------------------------------- [plant]
_PLANT_KEYS = {
    "step": ("kind", "S", "Ts", "hold"),
    "tf": ("kind", "num", "den", "delay", "Ts"),
    "dtf": ("kind", "num", "den", "delay", "Ts"),
    "mimo": ("kind", "Ts", "channel_kind", "num", "den", "delay"),
}


def _parse_plant(rd: _Reader, t: _Table) -> dict:
    kind = rd.choice(t.where("kind"), t.get("kind"), ("tf", "dtf", "mimo", "step"))
    t.allow(_PLANT_KEYS[kind])
    if kind == "mimo":
        return _parse_mimo(rd, t)
    if kind == "step":
        return _parse_step(rd, t)
    num = rd.numlist(t.where("num"), t.get("num"))
    den = rd.numlist(t.where("den"), t.get("den"))
    Ts = rd.number(t.where("Ts"), t.get("Ts", _MISSING if kind == "tf" else 1.0), lo=0.0,
                   lo_open=True, what="a positive sampling interval (time units)")
    delay = _delay_value(rd, t.where("delay"), t.get("delay", 0.0 if kind == "tf" else 0), kind)
    keys = ("num", "den", "delay", "Ts")
    if kind == "tf":
        plant = lib_call(rd.source, "plant", keys, plants.tf, num, den, delay, Ts)
    else:
        plant = lib_call(rd.source, "plant", keys, plants.dtf, num, den, Ts, delay)
    echo = {"num": num, "den": den, "delay": delay}
    return {"kind": kind, "plant": plant, "Ts": Ts, "echo": echo}


def _parse_step(rd: _Reader, t: _Table) -> dict:
    """Measured unit-step data ``S = [S_1, .., S_N]`` (``kind = "step"``, SISO)."""
    S = rd.numlist(t.where("S"), t.get("S"))
    Ts = rd.number(t.where("Ts"), t.get("Ts", 1.0), lo=0.0, lo_open=True,
                   what="a positive sampling interval (time units)")
    hold = rd.boolean(t.where("hold"), t.get("hold", True))
    plant = lib_call(rd.source, "plant", ("S", "Ts", "hold"), plants.StepData, S, Ts, hold)
    return {"kind": "step", "plant": plant, "Ts": Ts, "echo": {"N": len(S), "hold": hold}}


def _delay_value(rd: _Reader, where: str, v: Any, kind: str) -> float | int:
    if kind == "tf":
        return rd.number(where, v, lo=0.0, what="a dead time >= 0 (time units)")
    return rd.integer(where, v, 0, "a whole number of samples >= 0")


def _channel_matrix(rd: _Reader, where: str, v: Any) -> list[list[list[float]]]:
    """outputs x inputs matrix of coefficient lists."""
    example = "e.g. [[[12.8], [-18.9]], [[6.6], [-19.4]]]"
    if not isinstance(v, list) or not v or not all(isinstance(r, list) and r for r in v):
        raise rd.error(where, f"expected a matrix (outputs x inputs) of coefficient lists, "
                              f"{example}; got {show(v)}")
    if any(len(r) != len(v[0]) for r in v):
        raise rd.error(where, "expected every output row to list the same number of inputs, "
                              f"got row lengths {[len(r) for r in v]}")
    return [[rd.numlist(f"{where}[{i}][{j}]", c) for j, c in enumerate(r)]
            for i, r in enumerate(v)]


def _parse_mimo(rd: _Reader, t: _Table) -> dict:
    ck = rd.choice(t.where("channel_kind"), t.get("channel_kind", "tf"), ("tf", "dtf"))
    num = _channel_matrix(rd, t.where("num"), t.get("num"))
    den = _channel_matrix(rd, t.where("den"), t.get("den"))
    ny, nu = len(num), len(num[0])
    if (len(den), len(den[0])) != (ny, nu):
        raise rd.error(t.where("den"), f"expected the same shape as num ({ny} x {nu}), "
                                       f"got {len(den)} x {len(den[0])}")
    Ts = rd.number(t.where("Ts"), t.get("Ts", _MISSING if ck == "tf" else 1.0), lo=0.0,
                   lo_open=True, what="a positive sampling interval (time units)")
    draw = t.get("delay", 0)
    if isinstance(draw, list):
        if (len(draw) != ny or not all(isinstance(r, list) and len(r) == nu for r in draw)):
            raise rd.error(t.where("delay"), f"expected a number or a {ny} x {nu} matrix "
                                             f"(outputs x inputs), got {show(draw)}")
        delay = [[_delay_value(rd, f"[plant].delay[{i}][{j}]", d, ck)
                  for j, d in enumerate(r)] for i, r in enumerate(draw)]
    else:
        d = _delay_value(rd, t.where("delay"), draw, ck)
        delay = [[d] * nu for _ in range(ny)]
    channels = []
    for i in range(ny):
        row = []
        for j in range(nu):
            try:
                if ck == "tf":
                    g = plants.tf(num[i][j], den[i][j], delay[i][j], Ts)
                else:
                    g = plants.dtf(num[i][j], den[i][j], Ts, delay[i][j])
            except WorkbenchError as exc:
                head, _, rest = str(exc).partition(":")
                key = head.strip() if head.strip() in ("num", "den", "delay", "Ts") else None
                where = f"[plant].{key}[{i}][{j}]" if key else f"[plant] channel [{i}][{j}]"
                raise rd.error(where, rest.strip() if key else str(exc)) from exc
            row.append(g)
        channels.append(row)
    plant = lib_call(rd.source, "plant", ("num", "den", "delay", "Ts"), plants.mimo, channels,
                     Ts)
    echo = {"channel_kind": ck, "num": num, "den": den, "delay": delay}
    return {"kind": "mimo", "plant": plant, "Ts": Ts, "echo": echo}


# --------------------------------------------------------------------------- [model]
_FIT_METHODS = ("oe", "ee", "slope")


def _parse_fit(rd: _Reader, where: str, v: Any, siso: bool) -> tuple[dict, dict]:
    """``slow = 1`` or ``slow = {fit = 1, method = "oe", N = 120}``: fit A2 to the step tail."""
    if not siso:
        raise rd.error(where, "a fitted slow model (sec. 2.6) is available for SISO plants only")
    spec = {"fit": v} if _is_int(v) else dict(v)
    unknown = set(spec) - {"fit", "method", "N"}
    if unknown:
        raise rd.error(where, f"unknown key(s) {sorted(unknown)}; a fitted slow model takes "
                              "fit (order), method and N")
    order = rd.integer(f"{where}.fit", spec["fit"], 1, "the fitted order, an integer >= 1")
    method = rd.choice(f"{where}.method", spec.get("method", "oe"), _FIT_METHODS)
    N = spec.get("N")
    if N is not None:
        N = rd.integer(f"{where}.N", N, 2, "the last step coefficient used, an integer >= 2")
    out = {"fit": order, "method": method, "N": N}
    return out, dict(out)


def _per_output_ints(rd: _Reader, where: str, v: Any, ny: int, siso: bool, lo: int) -> Any:
    if siso or not isinstance(v, list):
        what = f"an integer >= {lo}" if siso else f"an integer >= {lo} or a list of {ny}"
        return rd.integer(where, v, lo, what)
    if len(v) != ny:
        raise rd.error(where, f"expected one value per output ({ny}), got {show(v)}")
    return [rd.integer(f"{where}[{i}]", x, lo) for i, x in enumerate(v)]


def _poles(rd: _Reader, where: str, v: Any) -> list[complex]:
    """Slow poles: real numbers or ``[re, im]`` pairs; complex ones in conjugate pairs."""
    if not isinstance(v, list):
        raise rd.error(where, f"expected a list of slow poles, got {show(v)}")
    out: list[complex] = []
    for i, p in enumerate(v):
        if _is_number(p) and math.isfinite(p):
            out.append(complex(float(p), 0.0))
        elif (isinstance(p, list) and len(p) == 2
              and all(_is_number(x) and math.isfinite(x) for x in p)):
            out.append(complex(float(p[0]), float(p[1])))
        else:
            raise rd.error(f"{where}[{i}]", "expected a real pole or an [re, im] pair, "
                                            f"got {show(p)}")
    # conjugate pairs: greedy matching with a relative tolerance
    rest = [z for z in out if z.imag != 0.0]
    while rest:
        z = rest.pop(0)
        tol = 1e-12 * max(1.0, abs(z))
        k = next((m for m, w in enumerate(rest) if abs(w - z.conjugate()) <= tol), None)
        if k is None:
            raise rd.error(where, f"complex pole [{z.real!r}, {z.imag!r}] needs its conjugate "
                                  f"[{z.real!r}, {-z.imag!r}] in the list")
        rest.pop(k)
    return out


def _a2(rd: _Reader, where: str, v: Any) -> list[float]:
    a = rd.numlist(where, v)
    if a[0] == 0:
        raise rd.error(where, f"expected A2 = [1, a1, ..] with a non-zero leading coefficient, "
                              f"got {show(v)}")
    return a


def _parse_slow(rd: _Reader, where: str, v: Any, ny: int, siso: bool) -> tuple[Any, Any]:
    """Return (value for DualModel.from_plant, echo for the report)."""
    if isinstance(v, str):
        if v in ("exact", "dmc"):
            return v, v
        raise rd.error(where, f'expected "exact", "dmc", a list of slow poles or {{A2 = [...]}}, '
                              f"got {show(v)}")
    if _is_int(v) or (isinstance(v, dict) and "fit" in v):
        return _parse_fit(rd, where, v, siso)
    if isinstance(v, dict):
        if set(v) == {"A2"}:
            if siso:
                a2 = _a2(rd, f"{where}.A2", v["A2"])
                return {"A2": a2}, {"A2": a2}
            raw = v["A2"]
            if not isinstance(raw, list) or len(raw) != ny:
                raise rd.error(f"{where}.A2", f"expected one polynomial per output ({ny}), "
                                              f"got {show(raw)}")
            a2s = [_a2(rd, f"{where}.A2[{i}]", a) for i, a in enumerate(raw)]
            return {"A2": a2s}, {"A2": a2s}
        raise rd.error(where, f"expected {{A2 = [...]}} or {{fit = order}} as a table, "
                              f"got {show(v)}")
    if isinstance(v, list):
        if siso:
            poles = _poles(rd, where, v)
            return poles, poles
        if len(v) != ny or not all(isinstance(p, list) for p in v):
            raise rd.error(where, f"expected one list of slow poles per output ({ny}) for a "
                                  f"mimo plant, e.g. [[0.9], [0.8, 0.7]]; got {show(v)}")
        poles = [_poles(rd, f"{where}[{i}]", p) for i, p in enumerate(v)]
        return poles, poles
    raise rd.error(where, f'expected "exact", "dmc", a list of slow poles or {{A2 = [...]}}, '
                          f"got {show(v)}")


def _parse_model(rd: _Reader, t: _Table, ny: int, siso: bool) -> dict:
    t.allow(("n", "slow", "form", "delay", "steady_state"))
    n = _per_output_ints(rd, t.where("n"), t.get("n"), ny, siso, 1)
    slow, slow_echo = _parse_slow(rd, t.where("slow"), t.get("slow", "exact"), ny, siso)
    form = t.get("form", "incremental")
    if form == "absolute":
        raise rd.error(t.where("form"), 'the absolute-input model (eq. 2.16) cannot be reviewed: '
                                        'the MPC law of eq. 4.3 needs form = "incremental"')
    rd.choice(t.where("form"), form, ("incremental", "absolute"))
    d = t.get("delay", "auto")
    if isinstance(d, str):
        delay = rd.choice(t.where("delay"), d, ("auto", "none"))
    else:
        delay = _per_output_ints(rd, t.where("delay"), d, ny, siso, 0)
    ss = rd.boolean(t.where("steady_state"), t.get("steady_state", False))
    return {"n": n, "slow": slow, "slow_echo": slow_echo, "delay": delay, "steady_state": ss}


# --------------------------------------------------------------------------- [controller]
def _weight(rd: _Reader, where: str, v: Any) -> float | list[float]:
    if isinstance(v, list):
        if not v:
            raise rd.error(where, "expected a weight >= 0 or a non-empty list of weights")
        return [rd.number(f"{where}[{i}]", x, lo=0.0, what="a weight >= 0")
                for i, x in enumerate(v)]
    return rd.number(where, v, lo=0.0, what="a weight >= 0 or a list of weights")


def _parse_controller(rd: _Reader, t: _Table, ny: int, nu: int, siso: bool,
                      steady_state: bool) -> dict:
    t.allow(("P", "M", "lam", "gamma_y", "gamma_s", "solve", "rcond"))
    P = _per_output_ints(rd, t.where("P"), t.get("P"), ny, siso, 1)
    M = _per_output_ints(rd, t.where("M"), t.get("M"), nu, siso, 1)
    Pmax = max(P) if isinstance(P, list) else P
    Ms = M if isinstance(M, list) else [M]
    if max(Ms) > Pmax:
        raise rd.error(t.where("M"), f"expected M <= P, got M = {show(M)} > P = {show(P)}")
    lam = _weight(rd, t.where("lam"), t.get("lam", 0.0))
    gamma_y = _weight(rd, t.where("gamma_y"), t.get("gamma_y", 1.0))
    gamma_s = rd.number(t.where("gamma_s"), t.get("gamma_s", 0.0), lo=0.0,
                        what="a weight >= 0")
    if gamma_s > 0 and not steady_state:
        raise rd.error(t.where("gamma_s"), "a steady-state weight (eq. 4.9) needs the "
                                           "steady-state state: set [model].steady_state = true")
    solve = rd.choice(t.where("solve"), t.get("solve", "exact"), ("exact", "pinv"))
    rcond = None
    if t.has("rcond"):
        if solve != "pinv":
            raise rd.error(t.where("rcond"), 'only used with solve = "pinv" (the exact solve '
                                             "never truncates)")
        rcond = rd.number(t.where("rcond"), t.get("rcond"), lo=0.0, lo_open=True,
                          what="a positive relative singular-value cut-off")
    return {"P": P, "M": M, "lam": lam, "gamma_y": gamma_y, "gamma_s": gamma_s,
            "solve": solve, "rcond": rcond}


# --------------------------------------------------------------------------- [observer]
def _parse_observer(rd: _Reader, data: Any) -> dict:
    """``[observer]``: ``kind`` and that kind's parameters (ch. 5, eqs. 5.15-5.22)."""
    if data is None:
        return {"kind": "dmc", "given": False, "params": {}}
    t = _Table(rd, "observer", data)
    kind = t.get("kind", "dmc")
    if not isinstance(kind, str) or kind not in OBSERVERS:
        raise rd.error(t.where("kind"), "expected one of "
                       + ", ".join(f'"{k}"' for k in OBSERVERS) + f", got {show(kind)}")
    t.allow(("kind", "beta", *OBSERVERS[kind]))  # beta is accepted for any kind (DESIGN.md)
    params: dict = {}
    ignored: dict = {}
    if t.has("beta") and "beta" not in OBSERVERS[kind]:
        ignored["beta"] = rd.number(t.where("beta"), t.get("beta"), lo=0.0,
                                    what="a rotating factor in [0, 1]")
    elif t.has("beta"):
        params["beta"] = rd.number(t.where("beta"), t.get("beta"), lo=0.0,
                                   what="a rotating factor in [0, 1]")
        if params["beta"] > 1:
            raise rd.error(t.where("beta"), f"expected a rotating factor in [0, 1], "
                                            f"got {show(params['beta'])}")
    elif kind == "beta":
        raise rd.error(t.where("beta"), 'missing required key (kind = "beta")')
    if kind == "nfb":
        params["N_FB"] = rd.integer(t.where("N_FB"), t.get("N_FB"), 1,
                                    "the feedback horizon, an integer >= 1")
    if kind == "lee_morari":
        params["f"] = rd.number(t.where("f"), t.get("f"), lo=0.0, what="a filter factor in [0, 1]")
        params["fb"] = rd.number(t.where("fb"), t.get("fb", 0.0), lo=0.0,
                                 what="a filter factor in [0, 1]")
    if kind == "kalman":
        for key in ("W", "V"):
            params[key] = rd.number(t.where(key), t.get(key, 1.0), lo=0.0, lo_open=True,
                                    what="a noise variance > 0")
    if kind == "integrator":
        params["D2"] = _a2(rd, t.where("D2"), t.get("D2"))
    return {"kind": kind, "given": True, "params": params, "ignored": ignored}


# --------------------------------------------------------------------------- [constraints]
def _pair(rd: _Reader, where: str, v: Any) -> tuple[float, float] | None:
    """``[lo, hi]`` (infinite bounds allowed, ``lo <= hi``), or None if ``v`` is not a pair."""
    if not (isinstance(v, list) and len(v) == 2 and all(_is_number(x) for x in v)):
        return None
    lo, hi = float(v[0]), float(v[1])
    if math.isnan(lo) or math.isnan(hi):
        raise rd.error(where, f"expected [lo, hi] without nan, got {show(v)}")
    if lo > hi:
        raise rd.error(where, f"expected lo <= hi, got {show(v)}")
    return lo, hi


def _bounds(rd: _Reader, where: str, v: Any, width: int) -> dict:
    shape = ("expected [lo, hi], a list of [lo, hi] per step, or per step a list of "
             f"[lo, hi] per channel ({width})")
    p = _pair(rd, where, v)
    if p is not None:
        return {"form": "pair", "lo": p[0], "hi": p[1]}
    if not isinstance(v, list) or not v:
        raise rd.error(where, f"{shape}, got {show(v)}")
    if all(isinstance(x, list) and x and all(isinstance(y, list) for y in x) for x in v):
        lo, hi = [], []
        for k, step in enumerate(v):
            if len(step) != width:
                raise rd.error(f"{where}[{k}]", f"expected {width} [lo, hi] pairs (one per "
                                                f"channel), got {show(step)}")
            pairs = []
            for c, x in enumerate(step):
                q = _pair(rd, f"{where}[{k}][{c}]", x)
                if q is None:
                    raise rd.error(f"{where}[{k}][{c}]", f"expected [lo, hi], got {show(x)}")
                pairs.append(q)
            lo.append([q[0] for q in pairs])
            hi.append([q[1] for q in pairs])
        return {"form": "per_step_per_channel", "lo": lo, "hi": hi}
    lo, hi = [], []
    for k, x in enumerate(v):
        q = _pair(rd, f"{where}[{k}]", x)
        if q is None:
            raise rd.error(f"{where}[{k}]", f"{shape}; step {k} is {show(x)}")
        lo.append(q[0])
        hi.append(q[1])
    return {"form": "per_step", "lo": lo, "hi": hi}


def _parse_constraints(rd: _Reader, t: _Table, ny: int, nu: int) -> dict:
    t.allow(("du", "u", "y"))
    out = {}
    for key, width in (("du", nu), ("u", nu), ("y", ny)):
        if t.has(key):
            out[key] = _bounds(rd, t.where(key), t.get(key), width)
    return out


def _check_constraint_lengths(rd: _Reader, constraints: dict, P: Any, M: Any) -> None:
    """Per-step bounds run over the horizon: ``max(M)`` moves (du, u), ``max(P)`` predictions (y).

    Step ``j`` of channel ``l`` is used for ``j < M_l`` (``P_l`` for outputs).
    """
    horizon = {"du": max(M) if isinstance(M, list) else M,
               "u": max(M) if isinstance(M, list) else M,
               "y": max(P) if isinstance(P, list) else P}
    for key, b in constraints.items():
        if b["form"] == "pair":
            continue
        n = horizon[key]
        what = "M" if key in ("du", "u") else "P"
        if len(b["lo"]) != n:
            raise rd.error(f"[constraints].{key}", f"expected {n} per-step [lo, hi] entries "
                                                   f"(one per step of the horizon {what} = {n}),"
                                                   f" got {len(b['lo'])}")


# --------------------------------------------------------------------------- [qp] / [lp]
def _parse_qp(rd: _Reader, t: _Table) -> dict:
    """``[qp]``: ``plugin`` (default: daqp, or qpoases for a semidefinite Hessian)."""
    t.allow(("plugin",))
    plugin = None
    if t.has("plugin"):
        plugin = rd.choice(t.where("plugin"), t.get("plugin"), QP_PLUGINS)
    return {"plugin": plugin}


def _parse_lp(rd: _Reader, t: _Table, P: Any, ny: int) -> dict:
    """``[lp]``: ``psi`` (1-norm output weights of sec. 7.4) and ``plugin``."""
    t.allow(("psi", "plugin"))
    psi = _weight(rd, t.where("psi"), t.get("psi", 1.0))
    if isinstance(psi, list):
        Ps = P if isinstance(P, list) else [P] * ny
        if len(psi) not in (ny, sum(Ps)):
            raise rd.error(t.where("psi"), f"expected a weight, one per output ({ny}) or one "
                                           f"per prediction ({sum(Ps)}), got {len(psi)} values")
    plugin = None
    if t.has("plugin"):
        plugin = rd.choice(t.where("plugin"), t.get("plugin"), LP_PLUGINS)
    return {"psi": psi, "plugin": plugin}


# --------------------------------------------------------------------------- [mismatch]
def _parse_mismatch(rd: _Reader, t: _Table) -> dict:
    t.allow(("gain", "delay"))
    gain = rd.number(t.where("gain"), t.get("gain", 0.0),
                     what="a finite relative gain error (Delta k)")
    delay = rd.integer(t.where("delay"), t.get("delay", 0), 0, "a whole number of samples >= 0")
    return {"gain": gain, "delay": delay}


# --------------------------------------------------------------------------- [simulation]
def _signal(rd: _Reader, where: str, v: Any, ny: int, siso: bool) -> Any:
    if _is_number(v):
        return rd.number(where, v)
    if siso:
        if isinstance(v, list) and v and all(_is_number(x) for x in v):
            return [rd.number(f"{where}[{k}]", x) for k, x in enumerate(v)]
        raise rd.error(where, f"expected a number or a non-empty list per step, got {show(v)}")
    if isinstance(v, list) and len(v) == ny and all(_is_number(x) for x in v):
        return [rd.number(f"{where}[{i}]", x) for i, x in enumerate(v)]
    if isinstance(v, list) and v and all(isinstance(r, list) for r in v):
        rows = []
        for k, r in enumerate(v):
            if len(r) != ny or not all(_is_number(x) for x in r):
                raise rd.error(f"{where}[{k}]", f"expected {ny} numbers (one per output), "
                                                f"got {show(r)}")
            rows.append([rd.number(f"{where}[{k}][{i}]", x) for i, x in enumerate(r)])
        return rows
    raise rd.error(where, f"expected a number, a list of {ny} (one per output) or a list per "
                          f"step of {ny} numbers, got {show(v)}")


def _parse_simulation(rd: _Reader, t: _Table, ny: int, siso: bool) -> dict:
    t.allow(("steps", "setpoint", "disturbance"))
    steps = rd.integer(t.where("steps"), t.get("steps", 60), 1,
                       f"an integer between 1 and {MAX_STEPS}")
    if steps > MAX_STEPS:
        raise rd.error(t.where("steps"), f"expected an integer between 1 and {MAX_STEPS}, "
                                         f"got {steps}")
    return {
        "steps": steps,
        "setpoint": _signal(rd, t.where("setpoint"), t.get("setpoint", 1.0), ny, siso),
        "disturbance": _signal(rd, t.where("disturbance"), t.get("disturbance", 0.0), ny, siso),
    }
