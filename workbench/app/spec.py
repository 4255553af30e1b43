"""Reading and strict validation of PLANT.toml (reference: docs/PLANT.md).

:func:`load_spec` (a path or ``"-"`` for stdin) is the one validation path of
``workbench review``, ``workbench compare`` and the Python API.  The keys each table
accepts are declared as data in :data:`KEY_SETS` (the reference lists the same sets).

Every problem raises a :class:`~workbench.base.errors.WorkbenchError` whose one-line
message names the file, the ``[table].field`` and what was expected, e.g.
``PLANT.toml: [plant].den: expected a non-empty list of numbers, got "abc"``.
Unknown tables and keys are errors (a typo must not pass silently), at every level
(nested tables such as ``[model].slow = {A2 = [...]}`` included).  Numbers must be
finite (TOML's ``nan`` / ``inf`` are accepted only as constraint bounds, ``inf``
there meaning "no bound"); booleans are never numbers; integers are accepted where a
real number is expected.  Sizes that allocate memory are capped at
:data:`MAX_SIZE`; the steady state a ``[simulation]`` asks for must be admissible
under ``[constraints]`` (:func:`_check_steady_state` states what is checked).
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
import sys
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.design.mpc import UnconstrainedMPC, unconstrained
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.model.plants import Plant
from workbench.problems.lp import LP_PLUGINS
from workbench.problems.qp import QP_PLUGINS

__all__ = [
    "TABLES",
    "OBSERVERS",
    "KEY_SETS",
    "HORIZON_FROM",
    "Spec",
    "as_spec",
    "from_parts",
    "parts_document",
    "load_toml",
    "read_document",
    "load_spec",
    "STDIN",
    "parse",
    "show",
    "lib_call",
]

TABLES = ("plant", "model", "controller", "observer", "constraints", "mismatch", "simulation",
          "feedforward", "qp", "lp", "fractional")
"""Tables a PLANT.toml may hold, in the order of DESIGN.md."""

REQUIRED_TABLES = ("plant", "model", "controller")

OBSERVERS = {
    "dmc": (), "none": (), "deadbeat": (), "beta": ("beta",), "kalman": ("W", "V"),
    "nfb": ("N_FB", "beta"), "lee_morari": ("f", "fb"), "integrator": ("D2",),
}
"""Observer kinds of ch. 5 (eq. 5.15) and the [observer] keys each one takes."""

_PLANT_KEYS = {
    "tf": ("kind", "num", "den", "delay", "Ts"),
    "dtf": ("kind", "num", "den", "delay", "Ts"),
    "mimo": ("kind", "Ts", "channel_kind", "num", "den", "delay"),
    "step": ("kind", "S", "Ts", "hold"),
}

HORIZON_FROM = ("dead_time", "k+1")
"""``[controller].horizon_from``: where ``P`` starts counting (docs/PLANT.md, "P and the
dead time").  ``"dead_time"`` (default): ``P`` predictions after the model's dead-time
shift ``d``, ``y(k+d+1) .. y(k+d+P)``; ``"k+1"``: ``P`` predictions ``y(k+1) .. y(k+P)``
as in textbook DMC, of which the first ``d`` do not depend on the moves."""

KEY_SETS: dict[str, tuple[str, ...]] = {
    "tables": TABLES,
    **{f"plant.{kind}": keys for kind, keys in _PLANT_KEYS.items()},
    "model": ("n", "slow", "form", "delay", "steady_state"),
    "model.slow.A2": ("A2",),
    "model.slow.fit": ("fit", "method", "N"),
    "controller": ("P", "M", "lam", "gamma_y", "gamma_s", "solve", "rcond", "horizon_from"),
    "observer": ("kind", "beta", *sorted({k for keys in OBSERVERS.values() for k in keys
                                          if k != "beta"})),
    "constraints": ("du", "u", "y"),
    "mismatch": ("gain", "delay"),
    "simulation": ("steps", "setpoint", "disturbance"),
    "feedforward": ("kind", "num", "den", "delay", "N_FF", "gamma"),
    "qp": ("plugin",),
    "lp": ("psi", "plugin"),
    "fractional": ("M0", "M1", "lam0", "lam1", "P1", "alphas", "eta", "window"),
}
"""Every key the parser accepts, as data: ``"tables"`` (top level), one set per table,
``plant.<kind>`` per plant kind, ``model.slow.A2`` / ``model.slow.fit`` for the two inline
tables ``[model].slow`` may be.  ``[observer]`` takes ``kind``, ``beta`` and the keys of its
kind (:data:`OBSERVERS`).  The reference docs/PLANT.md lists the same sets (a test reads
both)."""

MAX_STEPS = 10_000
"""Most simulation steps of ``[simulation].steps``."""

MAX_SIZE = 1000
"""Size cap against a memory and time blow-up: ``n``, ``P``, ``M`` (each, and for MIMO
their sum over the channels), dead times in samples (``[plant].delay``, ``/ Ts`` for
continuous plants; ``[model].delay``; ``[mismatch].delay``), ``N_FB``, ``N_FF``, the
fitted order and ``N`` of ``[model].slow``, and ``P1``, ``M0``, ``M1`` of ``[fractional]``.

Lowered from 2000 (issue 14 item 7): the analyses every review needs (the design, the
conditioning SVDs of sec. 4.4, the exact poles of eq. 4.6, the observer poles, the
controllability staircase) are dense and cubic in ``n`` and ``P``; at ``n = P = 2000,
M = 50`` they alone took 107 s CPU (13.8 design + 13.5 conditioning + 18.4 poles + 14.9
observer + 44.3 staircase), over the 60 s budget, whereas at ``n = P = 1000`` they take
about 11 s.  The analyses that grow faster still are guarded by sizes
(:mod:`workbench.app.review.guard`)."""

MAX_CHANNELS = 50
"""Most outputs and most inputs of a ``kind = "mimo"`` plant."""

MAX_MAGNITUDE = 1e12
"""Largest ``|x|`` of a signal, a weight or a monic polynomial's coefficient:
``[simulation]`` setpoint and disturbance, ``kind = "step"`` data ``S``, slow poles,
``A2``, ``D2``, ``[mismatch].gain``, the weights ``lam``, ``gamma_y``, ``gamma_s``,
``psi``, ``gamma``, ``lam0`` / ``lam1`` and the Kalman variances ``W``, ``V`` (larger
finite values overflow in the analyses)."""

AUTO_DELAY_PROBE = 202
"""``[model].delay = "auto"`` looks for the first non-zero step coefficient within
``max(n) + AUTO_DELAY_PROBE`` samples (as
:meth:`workbench.model.dualmodel.DualModel.from_plant`)."""
ALPHAS = (2, 1001)
"""Allowed range of ``[fractional].alphas`` (grid points on ``[0, 1]``)."""

SIZE_CAP = f"at most {MAX_SIZE} (the size cap)"

_MISSING = object()


# --------------------------------------------------------------------------- formatting
def show(value: Any, limit: int = 80) -> str:
    """Render a TOML value as the user wrote it (strings quoted, lists bracketed)."""

    def rec(v: Any, depth: int = 0) -> str:
        if depth > 20:
            return "..."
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
            return "[" + ", ".join(rec(x, depth + 1) for x in v[:50]) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{key_name(k)} = {rec(x, depth + 1)}"
                                   for k, x in list(v.items())[:50]) + "}"
        return " ".join(str(v).split())

    text = rec(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def key_name(key: Any) -> str:
    """A TOML key as it can be written back: bare if possible, else quoted (one line)."""
    key = str(key)
    return key if _BARE_KEY.fullmatch(key) else json.dumps(key, ensure_ascii=False)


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

    def integer(self, where: str, v: Any, lo: int, what: str | None = None,
                hi: int | None = None) -> int:
        """An integer (not a boolean, not ``8.0``) ``>= lo`` and, with ``hi``, ``<= hi``
        (``what`` then states the range)."""
        what = what or f"an integer >= {lo}"
        if not _is_int(v) or v < lo:
            raise self.error(where, f"expected {what}, got {show(v)}")
        if hi is not None and v > hi:
            raise self.error(where, f"expected {what}, got {show(v)}")
        return int(v)

    def size(self, where: str, v: Any, lo: int, what: str | None = None) -> int:
        """An integer ``>= lo`` and at most :data:`MAX_SIZE` (the cap is named)."""
        what = what or f"an integer >= {lo}"
        if not _is_int(v) or v < lo:
            raise self.error(where, f"expected {what}, got {show(v)}")
        if v > MAX_SIZE:
            raise self.error(where, f"expected {what}, {SIZE_CAP}, got {show(v)}")
        return int(v)

    def numlist(self, where: str, v: Any, capped: bool = False) -> list[float]:
        """A non-empty list of finite numbers (``capped``: each ``|x| <= MAX_MAGNITUDE``)."""
        if (not isinstance(v, list) or not v
                or not all(_is_number(x) and math.isfinite(x) for x in v)):
            raise self.error(where, f"expected a non-empty list of numbers, got {show(v)}")
        if capped:
            for i, x in enumerate(v):
                self.magnitude(f"{where}[{i}]", x)
        return [float(x) for x in v]

    def magnitude(self, where: str, x: float) -> float:
        """``|x| <= MAX_MAGNITUDE`` (the cap is named)."""
        if abs(x) > MAX_MAGNITUDE:
            raise self.error(where, f"expected |value| <= {MAX_MAGNITUDE:g} (the magnitude cap "
                                    f"against overflow), got {show(x)}")
        return x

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
        return f"[{self.name}].{key_name(key)}"

    def allow(self, allowed: Sequence[str]) -> None:
        unknown = [k for k in self.data if k not in allowed]
        if unknown:
            rest = [key_name(k) for k in unknown[1:]]
            also = f"; also unknown: {', '.join(rest)}" if rest else ""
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
    is true for ``kind = "tf"`` / ``"dtf"`` / ``"step"`` (vectors are then reported
    flat).  ``fractional`` is the ``[fractional]`` table with every default
    filled in (keys ``M0``, ``M1``, ``P0``, ``P1``, ``lam0``, ``lam1``, ``alphas``),
    None when the table is absent.

    A Spec comes from a file (:func:`load_spec`), from a parsed document (:func:`parse`)
    or from Python objects (:meth:`from_parts`); all three validate the same way.

    Examples
    --------
    >>> import control as ct
    >>> import workbench as wb
    >>> spec = wb.Spec.from_parts(plant=ct.tf([1.0], [10.0, 1.0]), Ts=1.0,
    ...                           model={"n": 10, "slow": "exact"},
    ...                           controller={"P": 10, "M": 2, "lam": 0.5},
    ...                           constraints={"du": (-0.2, 0.2)}, observer="deadbeat")
    >>> spec.kind, spec.Ts, spec.constraints["du"]["lo"], spec.observer["kind"]
    ('tf', 1.0, -0.2, 'deadbeat')
    >>> spec.plant_echo                       # the [plant] table it stands for
    {'num': [0.1], 'den': [1.0, 0.1], 'delay': 0.0}
    >>> wb.Spec.from_parts(plant=ct.tf([1.0], [10.0, 1.0]), model=10, controller={"P": 10})
    Traceback (most recent call last):
    ...
    workbench.base.errors.WorkbenchError: Spec.from_parts: Ts: the continuous plant has no ...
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
    fractional: dict | None = None
    horizon: dict | None = None

    @classmethod
    def from_parts(cls, plant: Any, model: Any, controller: Any, *, Ts: float | None = None,
                   **tables: Any) -> Spec:
        """The Spec of a design given as Python objects (:func:`from_parts`)."""
        return from_parts(plant, model, controller, Ts=Ts, **tables)

    def model_arguments(self, slow: Any = None) -> dict:
        """Keyword arguments of ``DualModel.from_plant(self.plant, **...)`` for the
        ``[model]`` settings (incremental form, eq. 2.13); ``slow`` overrides
        ``[model].slow`` (a fitted ``{"A2": ...}``)."""
        return {"n": self.n, "slow": self.slow if slow is None else slow, "Ts": self.Ts,
                "form": "incremental", "delay": self.model_delay,
                "steady_state": self.steady_state}

    def controller_arguments(self) -> dict:
        """Keyword arguments of ``unconstrained(model, **...)`` for the ``[controller]``
        settings (eqs. 4.3-4.9)."""
        return {"P": self.P, "M": self.M, "lam": self.lam, "gamma_y": self.gamma_y,
                "gamma_s": self.gamma_s, "solve": self.solve, "rcond": self.rcond}


STDIN = "-"
"""The file argument that means "read the document from standard input"."""

STDIN_SOURCE = "<stdin>"
"""The name error messages and reports give a document read from standard input."""


def _loads(raw: bytes, name: str) -> dict:
    """TOML bytes to a dict; a decoding or syntax failure names ``name``."""
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise WorkbenchError(f"{name}: TOML syntax error: {exc}") from None
    except UnicodeDecodeError as exc:
        raise WorkbenchError(f"{name}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except RecursionError:
        raise WorkbenchError(f"{name}: TOML nesting too deep to read (expected the "
                             "PLANT.toml tables)") from None


def check_source(arg: str | os.PathLike) -> str:
    """The name a document argument is reported under; a path must be a regular file.

    ``"-"`` (:data:`STDIN`) is :data:`STDIN_SOURCE`; a missing path, a directory or a
    special file raise the :class:`WorkbenchError` :func:`load_toml` would.
    """
    name = os.fspath(arg)
    return STDIN_SOURCE if name == STDIN else _check_path(name)


def _check_path(name: str) -> str:
    try:
        st = os.stat(name)
    except FileNotFoundError:
        raise WorkbenchError(f"{name}: no such file") from None
    except OSError as exc:
        raise WorkbenchError(f"{name}: cannot read the file ({exc.strerror})") from None
    if stat.S_ISDIR(st.st_mode):
        raise WorkbenchError(f"{name}: is a directory, expected a PLANT.toml file")
    if not stat.S_ISREG(st.st_mode):
        raise WorkbenchError(f"{name}: not a regular file, expected a PLANT.toml file "
                             f"(use '-' to read standard input)")
    return name


def load_toml(path: str | os.PathLike) -> dict:
    """Read a TOML file; every failure becomes a :class:`WorkbenchError` naming the file."""
    name = _check_path(os.fspath(path))
    try:
        with open(name, "rb") as fh:
            raw = fh.read()
    except FileNotFoundError:
        raise WorkbenchError(f"{name}: no such file") from None
    except IsADirectoryError:
        raise WorkbenchError(f"{name}: is a directory, expected a PLANT.toml file") from None
    except OSError as exc:
        raise WorkbenchError(f"{name}: cannot read the file ({exc.strerror})") from None
    return _loads(raw, name)


def read_document(arg: str | os.PathLike, stdin: Any = None) -> tuple[dict, str]:
    """The PLANT.toml a command names: ``(document, source name)``.

    ``arg`` is a path, or :data:`STDIN` (``"-"``) to read standard input (``stdin``, default
    ``sys.stdin``; its name in messages is :data:`STDIN_SOURCE`).  Every command and
    :func:`load_spec` read documents here, so the same file gives the same message.
    """
    if os.fspath(arg) != STDIN:
        name = os.fspath(arg)
        return load_toml(name), name
    stream = sys.stdin if stdin is None else stdin
    try:
        raw = stream.buffer.read() if hasattr(stream, "buffer") else stream.read()
    except OSError as exc:
        raise WorkbenchError(f"{STDIN_SOURCE}: cannot read standard input "
                             f"({exc.strerror})") from None
    if isinstance(raw, str):
        raw = raw.encode("utf-8", "surrogateescape")
    return _loads(raw, STDIN_SOURCE), STDIN_SOURCE


def load_spec(arg: str | os.PathLike, stdin: Any = None) -> Spec:
    """Read and validate a PLANT.toml: the one validation path of ``workbench review``,
    ``workbench compare`` and the Python API (:func:`workbench.app.review.review_file`,
    :func:`workbench.app.compare.compare_file`).  ``arg = "-"`` reads standard input.

    Raises
    ------
    WorkbenchError
        One line ``"<source>: [table].field: expected ..., got ..."``.

    Examples
    --------
    >>> import io
    >>> import workbench as wb
    >>> text = '''
    ... [plant]
    ... kind = "dtf"
    ... num = [0, 0.5]
    ... den = [1, -0.5]
    ... [model]
    ... n = 6
    ... [controller]
    ... P = 6
    ... M = 2
    ... lam = 0.1
    ... '''
    >>> spec = wb.load_spec("-", stdin=io.StringIO(text))       # or a path to the file
    >>> spec.kind, spec.P, spec.M, spec.observer["kind"]
    ('dtf', 6, 2, 'dmc')
    >>> wb.review(spec)["verdict"]["status"]
    'pass'
    >>> wb.load_spec("-", stdin=io.StringIO(text.replace("n = 6", "n = 0")))
    Traceback (most recent call last):
    ...
    workbench.base.errors.WorkbenchError: <stdin>: [model].n: expected ...
    """
    return parse(*read_document(arg, stdin))


def parse(data: Any, source: str = "PLANT.toml") -> Spec:
    """Validate a parsed PLANT.toml document and build the plant.

    Parameters
    ----------
    data : dict
        The document as returned by :func:`tomllib.load`.
    source : str
        File name used in error messages.

    Raises
    ------
    WorkbenchError
        One line ``"<source>: [table].field: expected ..., got ..."`` for the first
        problem found.
    """
    rd = _Reader(source)
    if not isinstance(data, dict):
        raise rd.error("document", f"expected TOML tables, got {show(data)}")
    for key, value in data.items():
        if key not in TABLES:
            kind = "table" if isinstance(value, dict) else "top-level key"
            raise rd.error(f"[{key_name(key)}]" if kind == "table" else key_name(key),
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
    horizon = _horizon(rd, plant_info, model, ctrl)
    _check_model_sees_response(rd, plant_info, model, horizon["P_design"])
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
    _check_step_data_length(rd, plant_info, model, ctrl["P"], simulation,
                            any(k in data for k in ("constraints", "mismatch", "lp")))
    if constraints:
        _check_constraint_lengths(rd, constraints, ctrl["P"], ctrl["M"])
        _check_steady_state(rd, constraints, simulation, plant_info)
    qp = _parse_qp(rd, _Table(rd, "qp", data["qp"])) if "qp" in data else None
    lp = (_parse_lp(rd, _Table(rd, "lp", data["lp"]), ctrl["P"], ny)
          if "lp" in data else None)
    feedforward = None
    if "feedforward" in data:
        if not siso:
            raise rd.error("[feedforward]", "predictive feedforward is reviewed for SISO plants; "
                                            "expected no [feedforward] for a mimo plant")
        feedforward = _parse_feedforward(rd, _Table(rd, "feedforward", data["feedforward"]),
                                         plant_info["Ts"])
    fractional = None
    if "fractional" in data:
        if not siso:
            raise rd.error("[fractional]", "the fractional-horizon alpha-controller (ch. 8) is "
                                           f"reviewed for SISO plants only; expected no "
                                           f"[fractional] for this {ny} x {nu} plant")
        fractional = _parse_fractional(rd, _Table(rd, "fractional", data["fractional"]), ctrl)
    if ctrl["horizon_from"] == "k+1":
        ctrl, constraints, lp, fractional = _design_horizons(rd, horizon, ctrl, constraints, lp,
                                                             fractional, ny)
    return Spec(
        source=source, kind=plant_info["kind"], plant=plant_info["plant"], Ts=plant_info["Ts"],
        ny=ny, nu=nu, siso=siso, plant_echo=plant_info["echo"],
        n=model["n"], slow=model["slow"], slow_echo=model["slow_echo"],
        model_delay=model["delay"], steady_state=model["steady_state"],
        P=ctrl["P"], M=ctrl["M"], lam=ctrl["lam"], gamma_y=ctrl["gamma_y"],
        gamma_s=ctrl["gamma_s"], solve=ctrl["solve"], rcond=ctrl["rcond"],
        observer=observer, constraints=constraints, mismatch=mismatch, simulation=simulation,
        feedforward=feedforward, qp=qp, lp=lp, fractional=fractional, horizon=horizon,
    )


# --------------------------------------------------------------------------- P and the dead time
def _dead_times(plant_info: dict, model: dict) -> list[int]:
    """Per output, the dead-time shift ``d`` of eq. 2.15 the dual model will use.

    ``"none"``: 0; samples: as given; ``"auto"``: the leading step coefficients that are
    zero for every input of the output, searched over ``max(n) + AUTO_DELAY_PROBE``
    coefficients, as :meth:`workbench.model.dualmodel.DualModel.from_plant` does.
    """
    plant, ny = plant_info["plant"], plant_info["plant"].ny
    d = model["delay"]
    if d == "none":
        return [0] * ny
    if d != "auto":
        return list(d) if isinstance(d, list) else [int(d)] * ny
    if plant_info["kind"] == "step":   # the data's leading zeros (never all zero)
        return [int(np.flatnonzero(plant.S)[0])]
    ns = model["n"] if isinstance(model["n"], list) else [model["n"]] * ny
    N = max(ns) + AUTO_DELAY_PROBE
    with np.errstate(all="ignore"):
        S = np.asarray(plant.step(N, plant_info["Ts"]), dtype=float).reshape(N, ny, -1)
    out = []
    for i in range(ny):
        nz = np.flatnonzero(np.any(S[:, i, :] != 0, axis=1))
        out.append(int(nz[0]) if nz.size else 0)
    return out


def _samples(d: int) -> str:
    return f"{d} sample" if d == 1 else f"{d} samples"


def _span(lo: int, hi: int, i: int | None) -> str:
    y = "y" if i is None else f"y{i}"
    return f"{y}(k+{lo})" if lo == hi else f"{y}(k+{lo}) .. {y}(k+{hi})"


def _horizon(rd: _Reader, plant_info: dict, model: dict, ctrl: dict) -> dict:
    """What ``[controller].P`` predicts, with ``horizon_from`` (docs/PLANT.md, "P and the
    dead time"), and the horizons of the design (always counted after the dead time).

    ``"dead_time"``: output ``i`` predicts ``y_i(k+d_i+1) .. y_i(k+d_i+P_i)``, the design
    uses ``P_i``.  ``"k+1"``: it predicts ``y_i(k+1) .. y_i(k+P_i)``; the first ``d_i``
    rows of the dynamic matrix (eq. 4.1) are zero (no move reaches them), so the design is
    the one with ``P_i - d_i`` predictions after the dead time, which must be >= 1 and
    leave every ``M_j <= max_i (P_i - d_i)``.
    """
    ny = plant_info["plant"].ny
    ds = _dead_times(plant_info, model)
    P = ctrl["P"]
    Ps = P if isinstance(P, list) else [P] * ny
    k1 = ctrl["horizon_from"] == "k+1"
    design = [p - d for p, d in zip(Ps, ds, strict=True)] if k1 else list(Ps)
    where = "[controller].P"
    for i, (p, d, q) in enumerate(zip(Ps, ds, design, strict=True)):
        if q < 1:
            out = f" of output {i}" if ny > 1 else ""
            at = f"{where}[{i}]" if isinstance(P, list) else where
            raise rd.error(at, f'with horizon_from = "k+1", P counts from y(k+1) and the first '
                               f"{d} predictions{out} lie in the dead time of {_samples(d)} "
                               f"(no move affects them); expected P > {d}, got {p}")
    Ms = ctrl["M"] if isinstance(ctrl["M"], list) else [ctrl["M"]]
    if k1 and max(Ms) > max(design):
        raise rd.error("[controller].M", f'expected M <= {max(design)}: with horizon_from = '
                                         f'"k+1" the design has P - d = {show(design)} '
                                         f"predictions after the dead time of {show(ds)} "
                                         f"samples, got M = {show(ctrl['M'])}")
    siso = ny == 1
    parts = []
    for i, (p, d, q) in enumerate(zip(Ps, ds, design, strict=True)):
        tag = None if siso else i
        if not k1:
            skip = (f": the dead time of {_samples(d)} is skipped" if d else
                    " (no dead time)")
            parts.append(f"predicts {_span(d + 1, d + p, tag)}{skip}")
        elif d:
            verb = "is" if d == 1 else "are"
            parts.append(f"predicts {_span(1, p, tag)}, of which {_span(1, d, tag)} {verb} in "
                         f"the dead time of {_samples(d)} (no move affects them): designed "
                         f"as P = {q} after the dead time, {_span(d + 1, p, tag)}")
        else:
            parts.append(f"predicts {_span(1, p, tag)} (no dead time)")
    head = (f"P = {show(P)} counted after the dead time (horizon_from = \"dead_time\")"
            if not k1 else f"P = {show(P)} counted from k+1 (horizon_from = \"k+1\")")
    one = (lambda v: v[0]) if siso else list
    if siso or isinstance(P, list) or len(set(design)) > 1:
        P_design = one(design)
    else:
        P_design = design[0]
    return {"from": ctrl["horizon_from"], "P": P, "dead_time": one(ds), "P_design": P_design,
            "first": one([1 if k1 else d + 1 for d in ds]),
            "last": one([p if k1 else d + p for p, d in zip(Ps, ds, strict=True)]),
            "note": f"{head}: " + "; ".join(parts)}


def _drop_leading(v: list, ds: list[int], Ps: list[int]) -> list:
    """A per-prediction list (blocks of ``P_i`` per output) without each block's first
    ``d_i`` entries."""
    out, start = [], 0
    for p, d in zip(Ps, ds, strict=True):
        out += v[start + d:start + p]
        start += p
    return out


def _design_horizons(rd: _Reader, horizon: dict, ctrl: dict, constraints: dict | None,
                     lp: dict | None, fractional: dict | None, ny: int) -> tuple:
    """``horizon_from = "k+1"``: the document in the dead-time convention of the library.

    ``P_i -> P_i - d_i``; per-prediction lists (``gamma_y``, ``[lp].psi``: ``sum P``
    entries) and per-step ``[constraints].y`` bounds lose the ``d_i`` dead-time
    predictions of each output; ``[fractional].P1 -> P1 - d`` (SISO)."""
    P = ctrl["P"]
    Ps = P if isinstance(P, list) else [P] * ny
    ds = horizon["dead_time"] if isinstance(horizon["dead_time"], list) else \
        [horizon["dead_time"]] * ny
    total = sum(Ps)
    ctrl = dict(ctrl, P=horizon["P_design"])
    design = [p - d for p, d in zip(Ps, ds, strict=True)]
    gy = ctrl["gamma_y"]
    if isinstance(gy, list) and len(gy) == total and len(gy) not in (1, ny):
        ctrl["gamma_y"] = _drop_leading(gy, ds, Ps)
    if lp is not None and isinstance(lp["psi"], list) and len(lp["psi"]) == total \
            and len(lp["psi"]) not in (1, ny):
        lp = dict(lp, psi=_drop_leading(lp["psi"], ds, Ps))
    if constraints and "y" in constraints and constraints["y"]["form"] != "pair":
        b = constraints["y"]
        n_new = max(design)
        if b["form"] == "per_step" and len(set(ds)) == 1:
            d = ds[0]
            y = {"form": "per_step", "lo": b["lo"][d:d + n_new], "hi": b["hi"][d:d + n_new]}
        else:
            def col(arr, i):
                return [row[i] for row in arr] if b["form"] != "per_step" else list(arr)
            lo = [[col(b["lo"], i)[min(j + ds[i], len(b["lo"]) - 1)] for i in range(ny)]
                  for j in range(n_new)]
            hi = [[col(b["hi"], i)[min(j + ds[i], len(b["hi"]) - 1)] for i in range(ny)]
                  for j in range(n_new)]
            y = {"form": "per_step_per_channel", "lo": lo, "hi": hi}
        constraints = dict(constraints, y=y)
    if fractional is not None:
        d = ds[0]
        P1 = fractional["P1"] - d
        if P1 < 1 or fractional["M1"] > P1:
            raise rd.error("[fractional].P1", f'with horizon_from = "k+1" the second controller '
                                              f"has P1 - d = {fractional['P1']} - {d} = {P1} "
                                              f"predictions after the dead time; expected "
                                              f"P1 - d >= max(1, M1 = {fractional['M1']})")
        if fractional["M0"] > design[0]:
            raise rd.error("[fractional].M0", f"expected M0 <= P - d = {design[0]} "
                                              f'(horizon_from = "k+1"), got {fractional["M0"]}')
        fractional = dict(fractional, P0=design[0], P1=P1)
    return ctrl, constraints, lp, fractional


# --------------------------------------------------------------------------- [feedforward]
def _parse_feedforward(rd: _Reader, t: _Table, Ts: float) -> dict:
    """Measured disturbance channel (ch. 5): ``kind = "tf" | "dtf"``, ``N_FF``, ``gamma``."""
    kind = rd.choice(t.where("kind"), t.get("kind", "tf"), ("tf", "dtf"))
    t.allow(KEY_SETS["feedforward"])
    num = rd.numlist(t.where("num"), t.get("num"))
    den = rd.numlist(t.where("den"), t.get("den"))
    _check_coefficients(rd, t.where("num"), t.where("den"), num, den, kind)
    delay = _delay_value(rd, t.where("delay"), t.get("delay", 0.0 if kind == "tf" else 0), kind,
                         Ts)
    keys = ("num", "den", "delay")
    if kind == "tf":
        channel = lib_call(rd.source, "feedforward", keys, plants.tf, num, den, delay, Ts)
    else:
        channel = lib_call(rd.source, "feedforward", keys, plants.dtf, num, den, Ts, delay)
    N_FF = rd.size(t.where("N_FF"), t.get("N_FF", 1), 1, "the feedforward horizon, >= 1")
    gamma = rd.magnitude(t.where("gamma"), rd.number(t.where("gamma"), t.get("gamma", 0.0),
                                                     lo=0.0, what="a weight >= 0 (eq. 5.10)"))
    return {"plant": channel, "N_FF": N_FF, "gamma": gamma,
            "echo": {"kind": kind, "num": num, "den": den, "delay": delay, "N_FF": N_FF,
                     "gamma": gamma}}


# --------------------------------------------------------------------------- [plant]
_TS_WHAT = "a positive sampling interval (time units)"


def _check_coefficients(rd: _Reader, where_num: str, where_den: str, num: list[float],
                        den: list[float], kind: str) -> None:
    """A transfer function's coefficients before the library sees them.

    ``den``'s leading coefficient is non-zero (``tf``: of the highest power of s;
    ``dtf``: of ``q^0``), ``num`` is not all zero, and every coefficient stays finite
    once divided by that leading coefficient.  Properness (``tf``: ``num`` of no
    higher degree than ``den``) is checked by :func:`workbench.model.plants.tf`.
    """
    if den[0] == 0:
        what = ("descending powers of s" if kind == "tf"
                else "powers of q^-1, den = [1, a1, ..]")
        raise rd.error(where_den, f"expected a non-zero leading coefficient ({what}), "
                                  f"got {show(den)}")
    if all(x == 0 for x in num):
        raise rd.error(where_num, f"expected a numerator that is not all zero (a zero channel "
                                  f"has no response to the input), got {show(num)}")
    with np.errstate(all="ignore"):
        scaled = np.asarray(num + den, dtype=float) / den[0]
    if not np.all(np.isfinite(scaled)):
        raise rd.error(where_num, f"coefficients overflow when divided by the leading den "
                                  f"coefficient {den[0]!r}; expected a better-scaled transfer "
                                  f"function, got num = {show(num, 40)}")


def _check_strictly_proper(rd: _Reader, where: str, plant: Plant, Ts: float) -> None:
    """The dual model needs ``S_0 = 0`` (no direct feed-through, eq. 2.13)."""
    S0 = np.atleast_2d(np.asarray(plant.step0(Ts), dtype=float))
    if np.any(S0 != 0):
        i, j = (int(x) for x in np.argwhere(S0 != 0)[0])
        at = f"[{i}][{j}]" if S0.size > 1 else ""
        raise rd.error(f"{where}{at}", "expected a strictly proper plant (the dual model of "
                                       "eq. 2.13 needs y(k) to depend on inputs up to k-1), got "
                                       f"direct feed-through S_0 = {S0[i, j]:.6g}; add a dead "
                                       "time or lower the degree of num")


def _parse_plant(rd: _Reader, t: _Table) -> dict:
    kind = rd.choice(t.where("kind"), t.get("kind"), ("tf", "dtf", "mimo", "step"))
    t.allow(KEY_SETS[f"plant.{kind}"])
    if kind == "mimo":
        return _parse_mimo(rd, t)
    if kind == "step":
        return _parse_step(rd, t)
    num = rd.numlist(t.where("num"), t.get("num"))
    den = rd.numlist(t.where("den"), t.get("den"))
    _check_coefficients(rd, t.where("num"), t.where("den"), num, den, kind)
    Ts = rd.number(t.where("Ts"), t.get("Ts", _MISSING if kind == "tf" else 1.0), lo=0.0,
                   lo_open=True, what=_TS_WHAT)
    delay = _delay_value(rd, t.where("delay"), t.get("delay", 0.0 if kind == "tf" else 0), kind,
                         Ts)
    keys = ("num", "den", "delay", "Ts")
    if kind == "tf":
        plant = lib_call(rd.source, "plant", keys, plants.tf, num, den, delay, Ts)
    else:
        plant = lib_call(rd.source, "plant", keys, plants.dtf, num, den, Ts, delay)
    _check_strictly_proper(rd, t.where("num"), plant, Ts)
    echo = {"num": num, "den": den, "delay": delay}
    return {"kind": kind, "plant": plant, "Ts": Ts, "echo": echo}


def _parse_step(rd: _Reader, t: _Table) -> dict:
    """Measured unit-step data ``S = [S_1, .., S_N]`` (``kind = "step"``, SISO)."""
    raw = t.get("S")
    if isinstance(raw, list) and any(isinstance(x, list) for x in raw):
        raise rd.error(t.where("S"), "only SISO step data are read: expected one list of "
                                     "numbers S = [S_1, .., S_N] (one input, one output); for a "
                                     "MIMO plant use kind = \"mimo\" with tf / dtf channels, got "
                                     f"{show(raw)}")
    S = rd.numlist(t.where("S"), raw, capped=True)
    if all(x == 0 for x in S):
        raise rd.error(t.where("S"), f"expected step data with a response (not all zero), "
                                     f"got {show(S)}")
    Ts = rd.number(t.where("Ts"), t.get("Ts", 1.0), lo=0.0, lo_open=True, what=_TS_WHAT)
    hold = rd.boolean(t.where("hold"), t.get("hold", True))
    plant = lib_call(rd.source, "plant", ("S", "Ts", "hold"), plants.StepData, S, Ts, hold)
    return {"kind": "step", "plant": plant, "Ts": Ts, "echo": {"N": len(S), "hold": hold}}


def _check_step_data_length(rd: _Reader, plant_info: dict, model: dict, P: int,
                            simulation: dict | None, default_run: bool) -> None:
    """``hold = false`` step data: the review reads no coefficient beyond the measured ``N``.

    It reads ``max(P, n + d + 1)`` of them for the model and the reported step (``d``:
    ``[model].delay``; ``"auto"`` searches ``n + AUTO_DELAY_PROBE``), the fit's ``N``, and
    one per simulated step (``[simulation].steps``, or the default run of 60 steps made
    with ``[constraints]``, ``[mismatch]`` or ``[lp]``).
    """
    if plant_info["kind"] != "step" or plant_info["echo"]["hold"]:
        return
    N = plant_info["echo"]["N"]
    if simulation is not None and simulation["steps"] > N:
        raise rd.error("[simulation].steps", f"expected at most {N} steps: [plant].hold = false "
                                             f"and only {N} step coefficients were measured, "
                                             f"got {simulation['steps']}")
    n, d = model["n"], model["delay"]
    if d == "auto":
        need, why = n + AUTO_DELAY_PROBE, f'n + {AUTO_DELAY_PROBE} for [model].delay = "auto"'
    else:
        k = 0 if d == "none" else d
        need, why = max(P, n + k + 1), f"max(P, n + delay + 1) = max({P}, {n} + {k} + 1)"
    fit_N = model["slow"].get("N") if isinstance(model["slow"], dict) else None
    if fit_N is not None and fit_N > need:
        need, why = fit_N, "N of [model].slow"
    if simulation is None and default_run and 60 > need:
        need, why = 60, "the default run of 60 steps ([constraints], [mismatch] or [lp])"
    if N < need:
        raise rd.error("[plant].S", f"expected at least {need} step coefficients with hold = "
                                    f"false ({why}), got {N}; measure more or set hold = true")


def _delay_value(rd: _Reader, where: str, v: Any, kind: str, Ts: float) -> float | int:
    """``tf``: a dead time >= 0 in time units (at most MAX_SIZE samples); ``dtf``: samples."""
    if kind == "tf":
        d = rd.number(where, v, lo=0.0, what="a dead time >= 0 (time units)")
        if d / Ts > MAX_SIZE:
            raise rd.error(where, f"expected a dead time of at most {MAX_SIZE} samples (the size "
                                  f"cap; {MAX_SIZE} * Ts = {MAX_SIZE * Ts:.6g} time units), "
                                  f"got {show(v)}")
        return d
    return rd.size(where, v, 0, "a whole number of samples >= 0")


def _channel_matrix(rd: _Reader, where: str, v: Any) -> list[list[list[float]]]:
    """outputs x inputs matrix of coefficient lists."""
    example = "e.g. [[[12.8], [-18.9]], [[6.6], [-19.4]]]"
    if not isinstance(v, list) or not v or not all(isinstance(r, list) and r for r in v):
        raise rd.error(where, f"expected a matrix (outputs x inputs) of coefficient lists, "
                              f"{example}; got {show(v)}")
    if any(len(r) != len(v[0]) for r in v):
        raise rd.error(where, "expected every output row to list the same number of inputs, "
                              f"got row lengths {[len(r) for r in v]}")
    if len(v) > MAX_CHANNELS or len(v[0]) > MAX_CHANNELS:
        raise rd.error(where, f"expected at most {MAX_CHANNELS} outputs and {MAX_CHANNELS} "
                              f"inputs (the size cap), got {len(v)} x {len(v[0])}")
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
    for i in range(ny):
        for j in range(nu):
            _check_coefficients(rd, f"[plant].num[{i}][{j}]", f"[plant].den[{i}][{j}]",
                                num[i][j], den[i][j], ck)
    Ts = rd.number(t.where("Ts"), t.get("Ts", _MISSING if ck == "tf" else 1.0), lo=0.0,
                   lo_open=True, what=_TS_WHAT)
    draw = t.get("delay", 0)
    if isinstance(draw, list):
        if (len(draw) != ny or not all(isinstance(r, list) and len(r) == nu for r in draw)):
            raise rd.error(t.where("delay"), f"expected a number or a {ny} x {nu} matrix "
                                             f"(outputs x inputs), got {show(draw)}")
        delay = [[_delay_value(rd, f"[plant].delay[{i}][{j}]", d, ck, Ts)
                  for j, d in enumerate(r)] for i, r in enumerate(draw)]
    else:
        d = _delay_value(rd, t.where("delay"), draw, ck, Ts)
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
    _check_strictly_proper(rd, t.where("num"), plant, Ts)
    echo = {"channel_kind": ck, "num": num, "den": den, "delay": delay}
    return {"kind": "mimo", "plant": plant, "Ts": Ts, "echo": echo}


# --------------------------------------------------------------------------- [model]
_FIT_METHODS = ("oe", "ee", "slope")
_FIT_KEYS = KEY_SETS["model.slow.fit"]


def _parse_fit(rd: _Reader, where: str, v: Any, siso: bool) -> tuple[dict, dict]:
    """``slow = 1`` or ``slow = {fit = 1, method = "oe", N = 120}``: fit A2 to the step tail."""
    if not siso:
        raise rd.error(where, "a fitted slow model (sec. 2.6) is available for SISO plants "
                              'only; expected "exact", "dmc", slow poles or {A2 = [...]} per '
                              "output")
    spec = {"fit": v} if _is_int(v) else dict(v)
    unknown = [k for k in spec if k not in _FIT_KEYS]
    if unknown:
        raise rd.error(f"{where}.{key_name(unknown[0])}",
                       "unknown key (a fitted slow model takes fit (order), method and N)")
    order = rd.size(f"{where}.fit", spec["fit"], 1, "the fitted order, an integer >= 1")
    method = rd.choice(f"{where}.method", spec.get("method", "oe"), _FIT_METHODS)
    N = spec.get("N")
    if N is not None:
        N = rd.size(f"{where}.N", N, 2, "the last step coefficient used, an integer >= 2")
    out = {"fit": order, "method": method, "N": N}
    return out, dict(out)


def _per_output_ints(rd: _Reader, where: str, v: Any, ny: int, siso: bool, lo: int,
                     channels: str = "output") -> Any:
    """One integer ``>= lo`` (``<= MAX_SIZE``), or for MIMO one per channel (total capped)."""
    if siso or not isinstance(v, list):
        what = f"an integer >= {lo}" if siso else f"an integer >= {lo} or a list of {ny}"
        x = rd.size(where, v, lo, what)
        if not siso and x * ny > MAX_SIZE:
            raise rd.error(where, f"expected a total over the {ny} {channels}s {SIZE_CAP}, got "
                                  f"{ny} x {x} = {x * ny}")
        return x
    if len(v) != ny:
        raise rd.error(where, f"expected one value per {channels} ({ny}), got {show(v)}")
    out = [rd.size(f"{where}[{i}]", x, lo) for i, x in enumerate(v)]
    if sum(out) > MAX_SIZE:
        raise rd.error(where, f"expected a total over the {ny} {channels}s {SIZE_CAP}, got "
                              f"{sum(out)}")
    return out


def _poles(rd: _Reader, where: str, v: Any) -> list[complex]:
    """Slow poles: real numbers or ``[re, im]`` pairs; complex ones in conjugate pairs."""
    if not isinstance(v, list):
        raise rd.error(where, f"expected a list of slow poles, got {show(v)}")
    if len(v) > MAX_SIZE:
        raise rd.error(where, f"expected {SIZE_CAP} slow poles, got {len(v)}")
    out: list[complex] = []
    for i, p in enumerate(v):
        if _is_number(p) and math.isfinite(p):
            out.append(complex(rd.magnitude(f"{where}[{i}]", float(p)), 0.0))
        elif (isinstance(p, list) and len(p) == 2
              and all(_is_number(x) and math.isfinite(x) for x in p)):
            out.append(complex(rd.magnitude(f"{where}[{i}][0]", float(p[0])),
                               rd.magnitude(f"{where}[{i}][1]", float(p[1]))))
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
            raise rd.error(where, f"complex pole [{z.real!r}, {z.imag!r}]: expected its "
                                  f"conjugate [{z.real!r}, {-z.imag!r}] in the list too")
        rest.pop(k)
    return out


def _a2(rd: _Reader, where: str, v: Any) -> list[float]:
    a = rd.numlist(where, v, capped=True)
    if a[0] == 0:
        raise rd.error(where, f"expected A2 = [1, a1, ..] with a non-zero leading coefficient, "
                              f"got {show(v)}")
    if len(a) > MAX_SIZE + 1:
        raise rd.error(where, f"expected a polynomial of degree {SIZE_CAP}, got {len(a) - 1}")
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
        if "A2" in v:
            extra = [k for k in v if k not in KEY_SETS["model.slow.A2"]]
            if extra:
                raise rd.error(f"{where}.{key_name(extra[0])}",
                               "unknown key (expected {A2 = [...]} alone)")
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
    t.allow(KEY_SETS["model"])
    n = _per_output_ints(rd, t.where("n"), t.get("n"), ny, siso, 1)
    slow, slow_echo = _parse_slow(rd, t.where("slow"), t.get("slow", "exact"), ny, siso)
    form = t.get("form", "incremental")
    if form == "absolute":
        raise rd.error(t.where("form"), 'the absolute-input model (eq. 2.16) cannot be reviewed: '
                                        'the MPC law of eq. 4.3 needs it; expected '
                                        'form = "incremental"')
    rd.choice(t.where("form"), form, ("incremental", "absolute"))
    d = t.get("delay", "auto")
    if isinstance(d, str):
        delay = rd.choice(t.where("delay"), d, ("auto", "none"))
    elif siso or not isinstance(d, list):
        what = "samples, an integer >= 0" + ("" if siso else f" or a list of {ny}")
        delay = rd.size(t.where("delay"), d, 0, what)
    else:
        if len(d) != ny:
            raise rd.error(t.where("delay"), f"expected one value per output ({ny}), "
                                             f"got {show(d)}")
        delay = [rd.size(f"{t.where('delay')}[{i}]", x, 0) for i, x in enumerate(d)]
    ss = rd.boolean(t.where("steady_state"), t.get("steady_state", False))
    return {"n": n, "slow": slow, "slow_echo": slow_echo, "delay": delay, "steady_state": ss}


def _first_response(plant_info: dict) -> list[int]:
    """Per output, the index ``k`` of the first step coefficient ``S_k`` that can be non-zero.

    ``tf``: the first sample after the dead time (one later when the dead time is a whole
    number of samples: ``S`` is zero at that instant for a strictly proper plant);
    ``dtf``: ``delay`` plus the index of ``num``'s first non-zero coefficient; ``step``:
    the first non-zero datum; MIMO: the earliest channel of the output row.
    """
    def channel(kind: str, num: list[float], delay: float, Ts: float) -> int:
        if kind == "tf":
            return plants.first_response_index(delay, Ts)
        lead = next(i for i, b in enumerate(num) if b != 0)
        return max(1, int(delay) + lead)

    kind, echo, Ts = plant_info["kind"], plant_info["echo"], plant_info["Ts"]
    if kind == "step":
        S = plant_info["plant"].S
        return [int(np.flatnonzero(S)[0]) + 1]
    if kind in ("tf", "dtf"):
        return [channel(kind, echo["num"], echo["delay"], Ts)]
    return [min(channel(echo["channel_kind"], num, dl, Ts) for num, dl in zip(nums, dls,
                                                                            strict=True))
            for nums, dls in zip(echo["num"], echo["delay"], strict=True)]


def _check_model_sees_response(rd: _Reader, plant_info: dict, model: dict, P: Any) -> None:
    """The ``n_i`` step coefficients ``S_{d_i+1} .. S_{d_i+n_i}`` the model of output ``i``
    is built from must not all be zero (for every input): else that output's model has no
    response at all; and some output must respond within its prediction horizon
    (``S_{d_i+1} .. S_{d_i+min(n_i, P_i)}`` not all zero for some ``i``), else the dynamic
    matrix of eq. 4.1 is zero.  With an explicit ``[model].delay`` (``"none"`` or samples)
    these are computed and checked; with ``"auto"`` (which skips the leading zeros, so
    ``S_{d_i+1}`` is the first non-zero one) the response must start
    (:func:`_first_response`) within the ``max(n) + AUTO_DELAY_PROBE`` samples searched.
    """
    plant, ny = plant_info["plant"], plant_info["plant"].ny
    ns = model["n"] if isinstance(model["n"], list) else [model["n"]] * ny
    d = model["delay"]
    if d == "auto":
        N = max(ns) + AUTO_DELAY_PROBE
        for i, first in enumerate(_first_response(plant_info)):
            if first > N:
                out = f" of output {i}" if ny > 1 else ""
                raise rd.error("[model].delay", f'"auto" finds no response{out} within the first '
                                                f"{N} step coefficients (max(n) + "
                                                f"{AUTO_DELAY_PROBE}; the response starts at "
                                                f"S_{first}); expected an explicit delay in "
                                                f"samples, or a larger n")
        return
    ds = [0] * ny if d == "none" else (d if isinstance(d, list) else [d] * ny)
    N = max(n + k for n, k in zip(ns, ds, strict=True))
    if plant_info["kind"] == "step" and not plant_info["echo"]["hold"] and N > plant.S.size:
        return  # the model cannot be built from these data at all (reported by the library)
    with np.errstate(all="ignore"):
        S = np.asarray(lib_call(rd.source, "model", ("n", "delay"), plant.step, N,
                                plant_info["Ts"]), dtype=float).reshape(N, ny, -1)
    for i, (n, k) in enumerate(zip(ns, ds, strict=True)):
        if not np.any(S[k:k + n, i, :]):
            out = f" of output {i}" if ny > 1 else ""
            raise rd.error("[model].n", f"the model{out} sees no response: its step "
                                        f"coefficients S_{k + 1} .. S_{k + n} (n = {n} after the "
                                        f"shift [model].delay = {k}) are all zero; expected n "
                                        f"and delay that reach past the plant's dead time (or "
                                        f'delay = "auto")')
    Ps = P if isinstance(P, list) else [P] * ny
    windows = [S[k:k + min(n, p), i, :] for i, (n, k, p) in enumerate(zip(ns, ds, Ps,
                                                                           strict=True))]
    if not any(np.any(w) for w in windows):
        raise rd.error("[controller].P", f"no prediction responds: S_{ds[0] + 1} .. "
                                         f"S_{ds[0] + min(ns[0], Ps[0])} (P = {show(P)} after "
                                         f"the shift [model].delay = {show(d)}) are all zero, so "
                                         f"the dynamic matrix (eq. 4.1) is zero; expected P "
                                         f"beyond the plant's dead time (or delay = \"auto\")")


# --------------------------------------------------------------------------- [controller]
def _weight(rd: _Reader, where: str, v: Any) -> float | list[float]:
    if isinstance(v, list):
        if not v:
            raise rd.error(where, "expected a weight >= 0 or a non-empty list of weights, got []")
        return [rd.magnitude(f"{where}[{i}]", rd.number(f"{where}[{i}]", x, lo=0.0,
                                                         what="a weight >= 0"))
                for i, x in enumerate(v)]
    return rd.magnitude(where, rd.number(where, v, lo=0.0,
                                         what="a weight >= 0 or a list of weights"))


def _weight_length(rd: _Reader, where: str, w: Any, channels: int, horizons: list[int],
                   channel: str, step: str) -> None:
    """A list of weights: one, one per channel or one per step of the horizons."""
    if not isinstance(w, list):
        return
    total = sum(horizons)
    if len(w) not in (1, channels, total):
        raise rd.error(where, f"expected a weight, one per {channel} ({channels}) or one per "
                              f"{step} ({total}), got {len(w)} values")


def _parse_controller(rd: _Reader, t: _Table, ny: int, nu: int, siso: bool,
                      steady_state: bool) -> dict:
    t.allow(KEY_SETS["controller"])
    P = _per_output_ints(rd, t.where("P"), t.get("P"), ny, siso, 1)
    M = _per_output_ints(rd, t.where("M"), t.get("M"), nu, siso, 1, channels="input")
    Ps = P if isinstance(P, list) else [P] * ny
    Ms = M if isinstance(M, list) else [M] * nu
    Pmax = max(Ps)
    if isinstance(M, list):
        for j, Mj in enumerate(M):
            if Mj > Pmax:
                raise rd.error(f"{t.where('M')}[{j}]", f"expected M <= P (every control horizon "
                                                      f"at most the prediction horizon), got "
                                                      f"M[{j}] = {Mj} > P = {show(P)}")
    elif M > Pmax:
        raise rd.error(t.where("M"), f"expected M <= P, got M = {show(M)} > P = {show(P)}")
    lam = _weight(rd, t.where("lam"), t.get("lam", 0.0))
    _weight_length(rd, t.where("lam"), lam, nu, Ms, "input", "move")
    gamma_y = _weight(rd, t.where("gamma_y"), t.get("gamma_y", 1.0))
    _weight_length(rd, t.where("gamma_y"), gamma_y, ny, Ps, "output", "prediction")
    gamma_s = rd.magnitude(t.where("gamma_s"), rd.number(t.where("gamma_s"),
                                                         t.get("gamma_s", 0.0), lo=0.0,
                                                         what="a weight >= 0"))
    if gamma_s > 0 and not steady_state:
        raise rd.error(t.where("gamma_s"), "a steady-state weight (eq. 4.9) needs the "
                                           "steady-state state: expected "
                                           "[model].steady_state = true")
    solve = rd.choice(t.where("solve"), t.get("solve", "exact"), ("exact", "pinv"))
    horizon_from = rd.choice(t.where("horizon_from"), t.get("horizon_from", "dead_time"),
                             HORIZON_FROM)
    rcond = None
    if t.has("rcond"):
        if solve != "pinv":
            raise rd.error(t.where("rcond"), 'only used with solve = "pinv" (the exact solve '
                                             'never truncates); expected solve = "pinv" or no '
                                             "rcond")
        rcond = rd.number(t.where("rcond"), t.get("rcond"), lo=0.0, lo_open=True,
                          what="a positive relative singular-value cut-off")
    return {"P": P, "M": M, "lam": lam, "gamma_y": gamma_y, "gamma_s": gamma_s,
            "solve": solve, "rcond": rcond, "horizon_from": horizon_from}


# --------------------------------------------------------------------------- [observer]
def _unit(rd: _Reader, where: str, v: Any, what: str) -> float:
    """A number in ``[0, 1]``."""
    x = rd.number(where, v, lo=0.0, what=what)
    if x > 1:
        raise rd.error(where, f"expected {what}, got {show(v)}")
    return x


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
    beta_what = "a rotating factor in [0, 1]"
    if t.has("beta") and "beta" not in OBSERVERS[kind]:
        ignored["beta"] = _unit(rd, t.where("beta"), t.get("beta"), beta_what)
    elif t.has("beta"):
        params["beta"] = _unit(rd, t.where("beta"), t.get("beta"), beta_what)
    elif kind == "beta":
        raise rd.error(t.where("beta"), 'missing required key (kind = "beta")')
    if kind == "nfb":
        params["N_FB"] = rd.size(t.where("N_FB"), t.get("N_FB"), 1,
                                 "the feedback horizon, an integer >= 1")
    if kind == "lee_morari":
        params["f"] = _unit(rd, t.where("f"), t.get("f"), "a filter factor in [0, 1]")
        params["fb"] = _unit(rd, t.where("fb"), t.get("fb", 0.0), "a filter factor in [0, 1]")
    if kind == "kalman":
        for key in ("W", "V"):
            params[key] = rd.magnitude(t.where(key), rd.number(
                t.where(key), t.get(key, 1.0), lo=0.0, lo_open=True, what="a noise variance > 0"))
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
    if lo == math.inf or hi == -math.inf:
        raise rd.error(where, f"expected lo < inf and hi > -inf (no value meets this bound), "
                              f"got {show(v)}")
    return lo, hi


def _bounds(rd: _Reader, where: str, v: Any, width: int) -> dict:
    shape = ("expected [lo, hi], a list of [lo, hi] per step, or per step a list of "
             f"[lo, hi] per channel ({width})")
    p = _pair(rd, where, v)
    if p is not None:
        return {"form": "pair", "lo": p[0], "hi": p[1]}
    if not isinstance(v, list) or not v:
        raise rd.error(where, f"{shape}, got {show(v)}")
    if len(v) > MAX_SIZE:
        raise rd.error(where, f"expected {SIZE_CAP} per-step entries, got {len(v)}")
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
    t.allow(KEY_SETS["constraints"])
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


def _steady_bounds(b: dict, width: int) -> list[tuple[float, float]]:
    """Per channel, the bounds of the first step of the horizon (the applied move ``j = 0``
    for ``du`` / ``u``, the first prediction for ``y``): ``[(lo, hi), ..]``."""
    if b["form"] == "pair":
        return [(b["lo"], b["hi"])] * width
    if b["form"] == "per_step":
        return [(b["lo"][0], b["hi"][0])] * width
    return [(b["lo"][0][c], b["hi"][0][c]) for c in range(width)]


def _inside(x: float, lo: float, hi: float) -> bool:
    # relative to the values compared (issue 19: no absolute floor, units do not matter)
    tol = 1e-9 * max(0.0, *(abs(v) for v in (x, lo, hi) if math.isfinite(v)))
    return lo - tol <= x <= hi + tol


def _held(value: Any, ny: int, siso: bool) -> list[float]:
    """A [simulation] signal's value at the end of the run (lists hold their last entry)."""
    if isinstance(value, float):
        return [value] * ny
    if siso:
        return [value[-1]]
    if isinstance(value[0], list):
        return list(value[-1])
    return list(value)


def _fmt(v: list[float]) -> str:
    return f"{v[0]:.6g}" if len(v) == 1 else "[" + ", ".join(f"{x:.6g}" for x in v) + "]"


def _check_steady_state(rd: _Reader, constraints: dict, simulation: dict | None,
                        plant_info: dict) -> None:
    """Reject ``[constraints]`` that the closed-loop steady state violates.

    At a steady state the applied move is ``du = 0``, the applied input the steady input
    and the first prediction the setpoint; these meet the bounds of the first step of the
    horizon (``j = 0``: per-step bounds of later steps only shape the plan, which may
    leave the steady state, so they are not checked).  Checked, per channel:

    * ``du``: ``0`` lies in the first step's ``du`` bounds.
    * With a ``[simulation]`` table (the setpoint ``r`` and disturbance ``w`` held at the
      end of the run: a number, or a per-step list's last entry): ``r_i`` lies in the
      first ``y`` bounds of output ``i``; and when the plant's DC gain ``G(1)`` is finite
      and square (MIMO: well-conditioned, ``cond < 1e12``; SISO: non-zero; step data:
      ``hold = true``), the steady input ``u = G(1)^-1 (r - w)`` lies in the first ``u``
      bounds.  Integrating, zero-gain and non-square plants are not checked for ``u``;
      neither is ``[mismatch]`` (the nominal plant's gain is used).
    """
    ny, nu = plant_info["plant"].ny, plant_info["plant"].nu
    siso = plant_info["kind"] != "mimo"
    steady = {key: _steady_bounds(constraints[key], ny if key == "y" else nu)
              for key in ("du", "u", "y") if key in constraints}
    for c, (lo, hi) in enumerate(steady.get("du", [])):
        if not _inside(0.0, lo, hi):
            chan = f" for input {c}" if nu > 1 else ""
            raise rd.error("[constraints].du", f"expected first-step bounds with lo <= 0 <= "
                                               f"hi{chan} (every steady state has du = 0), got "
                                               f"[{lo:.6g}, {hi:.6g}]")
    if simulation is None:
        return
    r = _held(simulation["setpoint"], ny, siso)
    w = _held(simulation["disturbance"], ny, siso)
    for i, (lo, hi) in enumerate(steady.get("y", [])):
        if not _inside(r[i], lo, hi):
            out = f" of output {i}" if ny > 1 else ""
            raise rd.error("[simulation].setpoint", f"the steady setpoint{out} {r[i]:.6g} (held "
                                                    f"at the end of the run) is outside "
                                                    f"[constraints].y = [{lo:.6g}, {hi:.6g}] "
                                                    f"(first step); expected a setpoint the output "
                                                    f"bounds admit")
    if "u" not in steady or ny != nu:
        return
    plant = plant_info["plant"]
    if plant_info["kind"] == "step" and not plant_info["echo"]["hold"]:
        return
    G = np.asarray(plant.dcgain(), dtype=float).reshape(ny, nu)
    if not np.all(np.isfinite(G)):
        return
    e = np.asarray(r) - np.asarray(w)
    with np.errstate(all="ignore"):
        if ny == 1:
            if G[0, 0] == 0:
                return
            u = e / G[0, 0]
        else:
            if not np.isfinite(np.linalg.cond(G)) or np.linalg.cond(G) > 1e12:
                return
            u = np.linalg.solve(G, e)
    if not np.all(np.isfinite(u)):
        return
    for j, (lo, hi) in enumerate(steady["u"]):
        if not _inside(float(u[j]), lo, hi):
            inp = f" (input {j})" if nu > 1 else ""
            raise rd.error("[simulation].setpoint",
                           f"the steady state needs u = G(1)^-1 (r - w) = {_fmt(list(u))}{inp} "
                           f"(setpoint r = {_fmt(r)}, disturbance w = {_fmt(w)}, DC gain "
                           f"G(1) = {_fmt(list(G.ravel()))}), outside [constraints].u = [{lo:.6g}, "
                           f"{hi:.6g}] (first step); expected a setpoint the input bounds can "
                           f"hold")


# --------------------------------------------------------------------------- [qp] / [lp]
def _parse_qp(rd: _Reader, t: _Table) -> dict:
    """``[qp]``: ``plugin`` (default: daqp, or qpoases for a semidefinite Hessian)."""
    t.allow(KEY_SETS["qp"])
    plugin = None
    if t.has("plugin"):
        plugin = rd.choice(t.where("plugin"), t.get("plugin"), QP_PLUGINS)
    return {"plugin": plugin}


def _parse_lp(rd: _Reader, t: _Table, P: Any, ny: int) -> dict:
    """``[lp]``: ``psi`` (1-norm output weights of sec. 7.4) and ``plugin``."""
    t.allow(KEY_SETS["lp"])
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
    t.allow(KEY_SETS["mismatch"])
    gain = rd.magnitude(t.where("gain"), rd.number(t.where("gain"), t.get("gain", 0.0),
                                                   what="a finite relative gain error (Delta k)"))
    delay = rd.size(t.where("delay"), t.get("delay", 0), 0, "a whole number of samples >= 0")
    return {"gain": gain, "delay": delay}


# --------------------------------------------------------------------------- [simulation]
def _per_step_length(rd: _Reader, where: str, v: list, steps: int) -> None:
    if len(v) > steps:
        raise rd.error(where, f"expected at most steps = {steps} per-step values (a shorter list "
                              f"holds its last value), got {len(v)}")


def _signal(rd: _Reader, where: str, v: Any, ny: int, siso: bool, steps: int) -> Any:
    def num(at: str, x: Any) -> float:
        return rd.magnitude(at, rd.number(at, x))

    if _is_number(v):
        return num(where, v)
    if siso:
        if isinstance(v, list) and v and all(_is_number(x) for x in v):
            _per_step_length(rd, where, v, steps)
            return [num(f"{where}[{k}]", x) for k, x in enumerate(v)]
        raise rd.error(where, f"expected a number or a non-empty list per step, got {show(v)}")
    if isinstance(v, list) and len(v) == ny and all(_is_number(x) for x in v):
        return [num(f"{where}[{i}]", x) for i, x in enumerate(v)]
    if isinstance(v, list) and v and all(isinstance(r, list) for r in v):
        _per_step_length(rd, where, v, steps)
        rows = []
        for k, r in enumerate(v):
            if len(r) != ny or not all(_is_number(x) for x in r):
                raise rd.error(f"{where}[{k}]", f"expected {ny} numbers (one per output), "
                                                f"got {show(r)}")
            rows.append([num(f"{where}[{k}][{i}]", x) for i, x in enumerate(r)])
        return rows
    raise rd.error(where, f"expected a number, a list of {ny} (one per output) or a list per "
                          f"step of {ny} numbers, got {show(v)}")


def _parse_simulation(rd: _Reader, t: _Table, ny: int, siso: bool) -> dict:
    t.allow(KEY_SETS["simulation"])
    steps = rd.integer(t.where("steps"), t.get("steps", 60), 1,
                       f"an integer between 1 and {MAX_STEPS}", hi=MAX_STEPS)
    return {
        "steps": steps,
        "setpoint": _signal(rd, t.where("setpoint"), t.get("setpoint", 1.0), ny, siso, steps),
        "disturbance": _signal(rd, t.where("disturbance"), t.get("disturbance", 0.0), ny, siso,
                               steps),
    }


# --------------------------------------------------------------------------- [fractional]
def _default_lam(rd: _Reader, where: str, lam: Any, M: int, name: str) -> Any:
    """``[controller].lam`` as the default of ``lam0`` / ``lam1`` for control horizon ``M``."""
    if not isinstance(lam, list) or len(lam) == 1 or len(lam) == M:
        return lam
    raise rd.error(where, f"missing required key: [controller].lam is a list of {len(lam)} "
                          f"per-move weights, which does not fit {name} = {M}")


def _parse_fractional(rd: _Reader, t: _Table, ctrl: dict) -> dict:
    """``[fractional]``: the two bounding controllers of the alpha-controller (ch. 8, eq. 8.6).

    Controller 0 has ``([controller].P, M0, lam0)``, controller 1 ``(P1, M1, lam1)``;
    ``alphas`` grid points on ``[0, 1]``.  SISO only (checked by :func:`parse`).
    """
    t.allow(KEY_SETS["fractional"])
    P0, M, lam = ctrl["P"], ctrl["M"], ctrl["lam"]
    P1 = rd.size(t.where("P1"), t.get("P1", P0), 1,
                 "the prediction horizon of the second controller, an integer >= 1")
    M0 = rd.integer(t.where("M0"), t.get("M0", M), 1,
                    f"a control horizon between 1 and P = {P0}", hi=P0)
    if t.has("M1"):
        M1 = rd.integer(t.where("M1"), t.get("M1"), 1,
                        f"a control horizon between 1 and P1 = {P1}", hi=P1)
    elif M0 + 1 <= P1:
        M1 = M0 + 1
    else:
        raise rd.error(t.where("M1"), f"missing required key: the default M1 = M0 + 1 = "
                                      f"{M0 + 1} exceeds P1 = {P1} (give M1, 1 <= M1 <= P1, "
                                      f"M1 != M0)")
    if M1 == M0:
        raise rd.error(t.where("M1"), f"expected M1 != M0 (two different control horizons), "
                                      f"got M0 = M1 = {M0}")
    out = {"M0": M0, "M1": M1, "P0": P0, "P1": P1}
    for key, Mk in (("lam0", M0), ("lam1", M1)):
        if t.has(key):
            w = _weight(rd, t.where(key), t.get(key))
            if isinstance(w, list) and len(w) not in (1, Mk):
                raise rd.error(t.where(key), f"expected a weight or one per move ({Mk}), got "
                                             f"{len(w)} values")
            out[key] = w
        else:
            out[key] = _default_lam(rd, t.where(key), lam, Mk, "M0" if key == "lam0" else "M1")
    gy = ctrl["gamma_y"]
    if P1 != P0 and isinstance(gy, list) and len(gy) > 1:
        raise rd.error(t.where("P1"), f"expected P1 = P = {P0}: [controller].gamma_y is a list "
                                      f"of {len(gy)} per-prediction weights, got P1 = {P1}")
    lo, hi = ALPHAS
    out["alphas"] = rd.integer(t.where("alphas"), t.get("alphas", 21), lo,
                               f"a number of grid points between {lo} and {hi}", hi=hi)
    out["eta"] = None
    if t.has("eta"):
        out["eta"] = rd.number(t.where("eta"), t.get("eta"), lo=0.0,
                               what="the sensitivity eta of eq. 8.8, a finite number >= 0")
        if out["eta"] > MAX_MAGNITUDE:
            raise rd.error(t.where("eta"), f"expected eta <= {MAX_MAGNITUDE:g}, got "
                                           f"{show(out['eta'])}")
    out["window"] = rd.integer(t.where("window"), t.get("window", 1), 1,
                               f"a residual window between 1 and {MAX_SIZE} samples",
                               hi=MAX_SIZE)
    if t.has("window") and out["eta"] is None:
        raise rd.error(t.where("window"), "only used with eta (dynamic tuning, eq. 8.8)")
    return out


# --------------------------------------------------------------------------- from Python objects
PARTS_SOURCE = "Spec.from_parts"
"""The name a spec built from Python objects gives in its error messages and reports."""

_PART_TABLES = tuple(t for t in TABLES if t != "plant")


def _toml_value(where: str, v: Any) -> Any:
    """``v`` as the value ``tomllib`` would give (lists, floats, ints, strings, tables)."""
    if isinstance(v, bool | str):
        return v
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, int | float):
        return v
    if isinstance(v, dict):
        out = {}
        for k, x in v.items():
            if not isinstance(k, str):
                raise WorkbenchError(f"{where}: expected string keys (TOML table), got {k!r}")
            out[k] = _toml_value(f"{where}[{k!r}]", x)
        return out
    if isinstance(v, np.ndarray | list | tuple):
        return [_toml_value(f"{where}[{i}]", x) for i, x in enumerate(v.tolist()
                                                                       if isinstance(v, np.ndarray)
                                                                       else v)]
    raise WorkbenchError(f"{where}: expected numbers, strings, lists or tables (the values of a "
                         f"PLANT.toml), got {type(v).__name__} {show(v)}")


def _plant_table(plant: Any, Ts: float | None) -> dict:
    """The ``[plant]`` table of a workbench or python-control plant."""
    try:
        p = plants.as_plant(plant)
    except WorkbenchError as exc:
        raise WorkbenchError(f"{PARTS_SOURCE}: plant: expected a workbench plant (wb.tf, wb.dtf, "
                             f"wb.mimo, wb.StepData) or a python-control system, got "
                             f"{type(plant).__name__} {show(plant)}") from exc

    def sample_time(own: float | None, discrete: bool) -> float:
        if Ts is None and own is None:
            raise WorkbenchError(f"{PARTS_SOURCE}: Ts: the continuous plant has no sampling "
                                 "interval; pass Ts= (or build the plant with Ts=)")
        if discrete and Ts is not None and own is not None and Ts != own:
            raise WorkbenchError(f"{PARTS_SOURCE}: Ts: the discrete plant is sampled at Ts = "
                                 f"{own}, not {Ts}; leave Ts out")
        return float(own if Ts is None else Ts)

    if isinstance(p, plants.StepData):
        return {"kind": "step", "S": p.S, "Ts": sample_time(p.Ts, True), "hold": p.hold}
    if isinstance(p, plants.ContinuousTF):
        return {"kind": "tf", "num": p.num, "den": p.den, "delay": p.delay,
                "Ts": sample_time(p.Ts, False)}
    if isinstance(p, plants.DiscreteTF):
        return {"kind": "dtf", "num": p.num, "den": p.den, "Ts": sample_time(p.Ts, True),
                "delay": p.delay}
    kinds = {type(g) for row in p.channels for g in row}
    if kinds not in ({plants.ContinuousTF}, {plants.DiscreteTF}):
        raise WorkbenchError(f"{PARTS_SOURCE}: plant: expected a MIMO plant whose channels are "
                             f"all continuous (wb.tf) or all discrete (wb.dtf), got "
                             f"{sorted(k.__name__ for k in kinds)}")
    discrete = kinds == {plants.DiscreteTF}
    own = {g.Ts for row in p.channels for g in row if g.Ts is not None} | (
        {p.Ts} if p.Ts is not None else set())
    if discrete and len(own) > 1:
        raise WorkbenchError(f"{PARTS_SOURCE}: plant: the discrete channels are sampled at "
                             f"different intervals {sorted(own)}; expected one")
    return {"kind": "mimo", "channel_kind": "dtf" if discrete else "tf",
            "num": [[g.num for g in row] for row in p.channels],
            "den": [[g.den for g in row] for row in p.channels],
            "delay": [[g.delay for g in row] for row in p.channels],
            "Ts": sample_time(p.Ts if p.Ts is not None else (min(own) if own else None),
                              discrete)}


#: Designed objects ``Spec.from_parts`` takes for a table: the class and the builder that
#: records its settings (``DualModel.settings`` / ``UnconstrainedMPC.settings``).
_DESIGNED = {"model": (DualModel, "DualModel.from_plant"),
             "controller": (UnconstrainedMPC, "unconstrained")}


def parts_document(plant: Any, model: Any, controller: Any, *, Ts: float | None = None,
                   **tables: Any) -> dict:
    """The PLANT.toml document (``tomllib`` layout) of a design given as Python objects.

    ``plant`` is a workbench or python-control plant; ``model`` a mapping of ``[model]`` keys
    or the order ``n``; ``controller``, ``constraints``, ``mismatch``, ``simulation``,
    ``feedforward``, ``qp``, ``lp``, ``fractional`` mappings of their tables' keys
    (docs/PLANT.md); ``observer`` a mapping or the observer kind.  Tuples and numpy arrays
    become lists, numpy scalars numbers; ``None`` leaves a table out.  A designed
    :class:`DualModel` (``model``) or :class:`UnconstrainedMPC` (``controller``) stands for
    the settings it records (:attr:`DualModel.settings`, :attr:`UnconstrainedMPC.settings`).
    """
    unknown = [k for k in tables if k not in _PART_TABLES]
    if unknown:
        raise WorkbenchError(f"{PARTS_SOURCE}: {unknown[0]}: unknown argument (expected plant, "
                             f"Ts and the tables {', '.join(_PART_TABLES)})")
    doc: dict[str, Any] = {"plant": _toml_value("plant", _plant_table(plant, Ts))}
    parts = {"model": model, "controller": controller, **tables}
    for name in _PART_TABLES:
        v = parts.get(name)
        if v is None:
            if name in REQUIRED_TABLES:
                raise WorkbenchError(f"{PARTS_SOURCE}: {name}: missing (expected a mapping of "
                                     f"[{name}] keys, docs/PLANT.md)")
            continue
        designed = _DESIGNED.get(name)
        if designed is not None and isinstance(v, designed[0]):
            if v.settings is None:
                raise WorkbenchError(f"{PARTS_SOURCE}: {name}: this {designed[0].__name__} was "
                                     f"not built by {designed[1]}; pass its settings as a "
                                     f"mapping of [{name}] keys (docs/PLANT.md)")
            v = _one_channel(v.settings.table())
        elif name == "model" and isinstance(v, int) and not isinstance(v, bool):
            v = {"n": v}
        elif name == "observer" and isinstance(v, str):
            v = {"kind": v}
        if not isinstance(v, dict):
            hint = {"model": " or the order n", "observer": " or the observer kind"}.get(name, "")
            raise WorkbenchError(
                f"{PARTS_SOURCE}: {name}: expected a mapping of [{name}] keys{hint} "
                f"(docs/PLANT.md), got {type(v).__name__} {show(v)}"
                + ("; or a DualModel.from_plant model" if name == "model" else
                   "; or an UnconstrainedMPC of wb.unconstrained" if name == "controller"
                   else ""))
        doc[name] = _toml_value(name, v)
    return doc


def _one_channel(table: dict) -> dict:
    """Recorded settings as table values: a one-entry sequence (``P=[6]`` of a SISO
    design) is its entry, as the SISO tables take it."""
    return {k: v[0] if k in _PER_CHANNEL and isinstance(v, tuple | list) and len(v) == 1
            else v for k, v in table.items()}


_PER_CHANNEL = ("n", "delay", "P", "M", "lam", "gamma_y")


_TABLE_REF = re.compile(r"\[(" + "|".join(TABLES) + r")\]")


def from_parts(plant: Any, model: Any, controller: Any, *, Ts: float | None = None,
               **tables: Any) -> Spec:
    """:class:`Spec` of a design given as Python objects (:func:`parts_document`), validated
    by :func:`parse` as a PLANT.toml is: the same Spec the file would give.

    A designed ``model`` (:meth:`DualModel.from_plant`) or ``controller``
    (:func:`~workbench.design.mpc.unconstrained`) stands for its recorded settings; the
    objects those settings rebuild on ``plant`` must equal the given ones (``Phi``,
    ``theta``, ``H``; ``K``: the same code on the same settings), and a ``controller``
    given with a ``model`` must be designed on it.

    Examples
    --------
    >>> import workbench as wb
    >>> plant = wb.tf([1.0], [5.0, 1.0], delay=2.0, Ts=1.0)
    >>> model = wb.DualModel.from_plant(plant, n=6, slow="exact", delay="auto")
    >>> spec = wb.Spec.from_parts(plant=plant, model=model,
    ...                           controller=wb.unconstrained(model, P=6, M=1, lam=0.1))
    >>> spec.n, spec.slow, spec.model_delay, spec.P, spec.lam
    (6, 'exact', 'auto', 6, 0.1)

    Raises
    ------
    WorkbenchError
        A bad argument; the message names it (``controller.P``, ``constraints.du``, ...)
        and what was expected.
    """
    doc = parts_document(plant, model, controller, Ts=Ts, **tables)
    try:
        spec = parse(doc, PARTS_SOURCE)
    except WorkbenchError as exc:
        raise WorkbenchError(_TABLE_REF.sub(r"\1", str(exc))) from exc
    _check_designed(spec, model, controller)
    return spec


def _same(a: Any, b: Any) -> bool:
    """Bit-equal arrays (``None`` equals ``None``)."""
    if a is None or b is None:
        return a is None and b is None
    return np.shape(a) == np.shape(b) and bool(np.array_equal(a, b))


def _same_model(a: DualModel, b: DualModel) -> bool:
    return all(_same(getattr(a, f), getattr(b, f)) for f in ("Phi", "theta", "H"))


def _check_designed(spec: Spec, model: Any, controller: Any) -> None:
    """A designed ``model`` / ``controller`` must be what its settings rebuild on the spec's
    plant (the same builders the review runs, on the same settings: bit-equal)."""
    given = isinstance(model, DualModel)
    if not (given or isinstance(controller, UnconstrainedMPC)):
        return
    try:
        rebuilt = DualModel.from_plant(spec.plant, **spec.model_arguments())
    except WorkbenchError as exc:
        raise WorkbenchError(f"{PARTS_SOURCE}: model: {exc}") from exc
    if given and not _same_model(model, rebuilt):
        raise WorkbenchError(
            f"{PARTS_SOURCE}: model: its settings {show(model.settings.table())} give another "
            "model on `plant` (Phi, theta or H differ): was it built from another plant or "
            "changed after building?")
    if not isinstance(controller, UnconstrainedMPC):
        return
    if given and controller.model is not model and not _same_model(controller.model, model):
        raise WorkbenchError(f"{PARTS_SOURCE}: controller: its model is not `model`")
    if not _same_model(controller.model, rebuilt):
        raise WorkbenchError(f"{PARTS_SOURCE}: controller: its model is not the model "
                             f"`model` gives on `plant`")
    try:
        ctrl = unconstrained(rebuilt, **spec.controller_arguments())
    except WorkbenchError as exc:
        raise WorkbenchError(f"{PARTS_SOURCE}: controller: {exc}") from exc
    if not _same(ctrl.K, controller.K):
        raise WorkbenchError(
            f"{PARTS_SOURCE}: controller: its settings {show(controller.settings.table())} "
            "give another K_mpc on `model`")


def as_spec(spec: Any = None, *, source: str | None = None, **parts: Any) -> Spec:
    """The :class:`Spec` that ``review`` / ``compare`` run on, from any of its forms.

    ``spec``: a :class:`Spec`, a parsed PLANT.toml (dict, named ``source`` in messages), or
    a path to a PLANT.toml (``"-"``: standard input); or, with ``spec`` left out, the parts
    of :func:`from_parts` (``plant=``, ``model=``, ``controller=``, ...).
    """
    if spec is not None and parts:
        raise WorkbenchError(f"spec: give a PLANT.toml (spec) or its parts ({', '.join(parts)}"
                             "), not both")
    if spec is None:
        missing = [k for k in ("plant", "model", "controller") if parts.get(k) is None]
        if missing:
            raise WorkbenchError(f"{PARTS_SOURCE}: {missing[0]}: missing (expected spec, a "
                                 "PLANT.toml, or plant=, model=, controller=)")
        return from_parts(**parts)
    if isinstance(spec, Spec):
        return spec
    if isinstance(spec, dict):
        return parse(spec, source or "PLANT.toml")
    if isinstance(spec, str | os.PathLike):
        return load_spec(spec)
    raise WorkbenchError(f"spec: expected a Spec, a PLANT.toml path or a parsed document "
                         f"(dict), got {type(spec).__name__} {show(spec)}")
