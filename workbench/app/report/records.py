"""Result records of the thesis studies: printed values, items, tables, figures.

A study module (``studies/ch4_*.py``) receives a :class:`Study` and records what it
computed::

    study.compare("ch4.table4_1.M2.cond", thesis="41.97", computed=41.9712,
                  quantity="cond(A)", params={"P": 20, "M": 2},
                  if_differs="numerical-artifact", note="...")
    study.new("ch4.table4_1.M2.pole_exact", 0.80 + 0.01j, quantity="dominant exact pole")
    study.qualitative("ch4.fig4_1.shape", passed=True, quantity="...", note="evidence ...")
    study.table("table4_1", columns=["M", "cond"], rows=[[1, 1.0], [2, 41.97]])
    study.figure("fig4_1", fig)
    study.log("free text shown under the study")

Status rule (the one rule every study uses; :meth:`Study.compare`, :func:`classify`;
the README and the report header state it): the published value is recorded *as
printed*, a string (``"0.6430"``, ``"7.44e14"``); :func:`parse_printed` reads its
printed precision from it.  A value the thesis does not print is never compared: it is
recorded with :meth:`Study.new`.  The item is

* ``match`` when ``|computed - thesis|`` is at most half a unit of the last printed
  digit (per component for complex values; plus a ``1e-12`` relative slack): the
  computed value agrees with the print to the printed digits;
* ``close`` when not a match but within :data:`CLOSE_REL` (1 %) of the quantity that
  matters: ``|computed - thesis| <= 1 % * |thesis|`` (absolute ``0.01`` when the
  thesis value is zero); for a *pole* (``pole=True``: a root, a spectral radius, a
  first-order coefficient ``a``) the quantity that matters is also its distance to the
  unit circle, which sets the time constant (``tau ~ Ts / (1 - |z|)``), so the bound is
  ``1 % * min(|thesis|, |1 - |thesis||)``;
* ``differs`` otherwise; its note then starts with the reason
  (:data:`REASONS`) followed by ``": "`` and the caller's note.

An item has a *role* (:data:`ROLES`): ``printed`` (one printed number; the headline
counts only these), ``reading`` (a second reading of a printed number already counted,
e.g. the strict rule beside the marginal one) or ``expanded`` (a printed range expanded
to a grid: new evidence, not a printed number).

Quantities that are rounding noise by construction (the naive eigenvalues of a
nilpotent block: their digits depend on the LAPACK build, kernel and thread count)
are recorded with :meth:`Study.compare_artifact`: the computed value is shown, but
the status is that of the *exact* value against the printed one, so it cannot flip
between machines.  Qualitative comparisons of computed values use :func:`trend`
(explicit tolerance; a tie is a tie, never an increase or a decrease).

Study objects are picklable (they keep the PNG / CSV bytes, never figure objects),
so they can be returned from worker processes or dask workers.
"""

from __future__ import annotations

import csv
import io
import math
import numbers
import re
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from decimal import Decimal
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import format_number
from workbench.base.tol import TIE_RTOL

__all__ = [
    "REASONS",
    "REASON_MEANINGS",
    "ROLES",
    "STATUSES",
    "STATUS_RANK",
    "STATUS_RULE",
    "VERDICTS",
    "VERDICT_MEANINGS",
    "ID_PATTERN",
    "Printed",
    "Item",
    "Table",
    "Study",
    "parse_printed",
    "classify",
    "validate_id",
    "TIE_RTOL",
    "trend",
    "exceeds",
    "strictly_increasing",
    "strictly_decreasing",
]

#: Reasons a ``differs`` item may give (DESIGN.md, "Item status").
REASONS: tuple[str, ...] = (
    "numerical-artifact",
    "ocr",
    "unspecified-in-thesis",
    "thesis-error",
    "read-off-figure",
    "unexplained",
)

#: One line per reason: what it asserts (the report's legend).
REASON_MEANINGS: dict[str, str] = {
    "numerical-artifact": "the printed digits are rounding noise of an ill-conditioned or "
                          "defective computation; the exact value is recorded",
    "ocr": "the OCR text garbles the printed number (a digit or sign misread)",
    "unspecified-in-thesis": "the thesis does not state a choice the number depends on "
                             "(a window, a rule, a convention); the reading used is recorded",
    "thesis-error": "the thesis is inconsistent or wrong here (its own statements or "
                    "printed numbers contradict it)",
    "read-off-figure": "the printed number is read off a figure or stated approximately "
                       "('about', 'up to'); its printed digits are not a precision",
    "unexplained": "no explanation was found",
}

#: Item roles: what an item counts as in the headline (module docstring).
ROLES: tuple[str, ...] = ("printed", "reading", "expanded")

#: Every item status, in the order the report lists them.
STATUSES: tuple[str, ...] = (
    "match",
    "close",
    "differs",
    "qualitative-pass",
    "qualitative-fail",
    "new",
)

#: Claim verdicts (:mod:`studies.claims.framework`), in the order the report counts them.
VERDICTS: tuple[str, ...] = ("holds", "holds-with-correction", "vacuous", "fails",
                             "inconclusive")

#: One line per verdict: exactly what it asserts (the verify table and the report lead
#: with it).  A verdict may not say more than this; :mod:`studies.claims.framework`
#: rejects a result whose evidence contradicts its verdict.
VERDICT_MEANINGS: dict[str, str] = {
    "holds": "true as printed on every case checked, and informative on some of them",
    "holds-with-correction": "not true as printed; the corrected statement "
                             "(evidence.correction) holds on every case checked",
    "vacuous": "true as printed, but never informative on the cases it is about: the bound "
               "or condition gives nothing there (evidence.vacuity)",
    "fails": "false as printed: a counterexample anyone can re-run (evidence.counterexample)",
    "inconclusive": "the check could not decide (it raised, or a budget ran out)",
}

#: The status rule in one sentence (README, report header).
STATUS_RULE = (
    "match: the computed value agrees with the printed value to the printed digits "
    "(within half a unit of the last printed digit); close: within 1 % of the printed "
    "value and, for a pole, within 1 % of its distance to the unit circle (the time "
    "constant); differs: otherwise, with a reason. Only printed values are compared; each "
    "printed number counts once (second readings and expanded grids are shown beside it)."
)

#: Order of the comparison statuses, best first (used for monotonicity checks).
STATUS_RANK: dict[str, int] = {"match": 0, "close": 1, "differs": 2}

#: Item and study ids: lower-case words separated by dots; parameters may be written
#: as in the thesis (``ch4.table4_1.M2.cond``), so upper-case letters are allowed
#: after the first character.
ID_PATTERN = re.compile(r"^[a-z0-9][A-Za-z0-9_.+\-]*$")

_NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+\-]*$")

#: Relative slack added to the half-unit tolerance (floating-point round-off).
REL_SLACK = 1e-12
#: Relative difference below which a non-matching value is ``close``.
CLOSE_REL = 0.01
#: Absolute difference for ``close`` when the thesis value is zero.
CLOSE_ABS = 0.01
#: Resolution of saved figures.
FIGURE_DPI = 110


def validate_id(value: Any, what: str = "id") -> str:
    """Check an item / study id against :data:`ID_PATTERN`.

    Parameters
    ----------
    value : Any
        The candidate id.
    what : str
        Name of the argument, used in the error message.

    Returns
    -------
    str
        ``value`` unchanged.

    Raises
    ------
    WorkbenchError
        If ``value`` is not a string matching ``^[a-z0-9][A-Za-z0-9_.+-]*$``.
    """
    if not isinstance(value, str) or not ID_PATTERN.match(value):
        raise WorkbenchError(
            f"{what} must be a string like 'ch4.table4_1.M2.cond' (letters, digits, "
            f"'_', '.', '+', '-', starting with a lower-case letter or digit); got {value!r}"
        )
    return value


def _validate_name(value: Any, what: str) -> str:
    if not isinstance(value, str) or not _NAME_PATTERN.match(value):
        raise WorkbenchError(
            f"{what} must be a file-name-safe string (letters, digits, '_', '.', '+', '-'); "
            f"got {value!r}"
        )
    return value


# ----------------------------------------------------------------------------------------
# Printed values
# ----------------------------------------------------------------------------------------

_NUM = r"(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_REAL_RE = re.compile(rf"^[+-]?{_NUM}$")
_COMPLEX_RE = re.compile(rf"^(?P<re>[+-]?{_NUM})?(?P<im>[+-]?{_NUM})?[jJi]$")
_TIMES_TEN_RE = re.compile(r"(?P<m>[+-]?(?:\d+(?:\.\d*)?|\.\d+))(?:x|\*|×|·)10\^?(?P<e>[+-]?\d+)")
_INF_WORDS = {"inf": math.inf, "+inf": math.inf, "-inf": -math.inf, "infinity": math.inf,
              "+infinity": math.inf, "-infinity": -math.inf, "∞": math.inf, "+∞": math.inf,
              "-∞": -math.inf}


@dataclass(frozen=True)
class Printed:
    """A published value as printed in the thesis, with the precision it was printed to.

    Attributes
    ----------
    value : int, float or complex
        The parsed value (an int when printed as an integer).
    tol : tuple of float
        Half a unit of the last printed digit: ``(tol,)`` for a real value,
        ``(tol_re, tol_im)`` for a complex value (each component its own).
    text : str
        The text as given (after whitespace removal).
    """

    value: int | float | complex
    tol: tuple[float, ...]
    text: str

    @property
    def is_complex(self) -> bool:
        """Whether the printed value has an imaginary part."""
        return isinstance(self.value, complex)


def _parse_real(text: str) -> tuple[float, float]:
    """Parse a real number in fixed or scientific notation -> (value, half unit)."""
    mantissa, _, exponent = text.lower().partition("e")
    exp = int(exponent) if exponent else 0
    _, _, frac = mantissa.partition(".")
    decimals = len(frac)
    return float(text), 0.5 * 10.0 ** (exp - decimals)


def parse_printed(thesis: Any) -> Printed:
    """Parse a published value and its printed precision.

    Parameters
    ----------
    thesis : str, int, float, complex, Decimal or numpy scalar
        The value as printed in the thesis, preferably as a string: ``"41.97"``,
        ``"7.44e14"`` (also ``"7.44 x 10^14"``), ``"0.928+0.0973j"``,
        ``"-0.2428+0.0073j"``, ``"inf"``.  For fixed notation the precision is the
        number of printed decimals; in scientific notation it is the mantissa's last
        digit (``"7.44e14"`` -> ``0.005e14``).  A Python int / float / complex takes
        its printed precision from ``repr`` (``41.97`` -> 2 decimals; note that
        ``7.44e14`` as a float prints as ``744000000000000.0``: pass a string to
        keep the published precision).

    Returns
    -------
    Printed
        Value and tolerance (half a unit of the last printed digit, per component
        for complex values; a missing real part of ``"0.5j"`` gets the imaginary
        part's tolerance).

    Raises
    ------
    WorkbenchError
        If ``thesis`` is not a number or a string that reads as one (percentages
        are rejected: convert them in the study).
    """
    if isinstance(thesis, bool | np.bool_) or thesis is None:
        raise WorkbenchError(f"thesis must be a number or a numeric string; got {thesis!r}")
    if isinstance(thesis, np.generic):
        thesis = thesis.item()
    if isinstance(thesis, Decimal):
        text = str(thesis)
    elif isinstance(thesis, Fraction):
        raise WorkbenchError("thesis must be given as printed (a string); got a Fraction")
    elif isinstance(thesis, numbers.Integral):
        text = str(int(thesis))
    elif isinstance(thesis, numbers.Real):
        text = repr(float(thesis))
    elif isinstance(thesis, numbers.Complex):
        text = repr(complex(thesis))
    elif isinstance(thesis, str):
        text = thesis
    else:
        raise WorkbenchError(
            f"thesis must be a number or a numeric string; got {type(thesis).__name__}"
        )

    s = "".join(text.split()).replace("−", "-").replace("–", "-")
    if s.startswith("(") and s.endswith(")"):
        s = s[1:-1]
    if s.endswith("%"):
        raise WorkbenchError(
            f"thesis {text!r}: a percentage; pass the plain number (e.g. '95.93') and "
            "compare it with the computed value in the same unit"
        )
    s = _TIMES_TEN_RE.sub(lambda m: f"{m['m']}e{m['e']}", s)
    low = s.lower()
    if low in _INF_WORDS:
        return Printed(_INF_WORDS[low], (0.0,), s)
    if _REAL_RE.match(s):
        value, tol = _parse_real(s)
        if s.lstrip("+-").isdigit():  # printed as an integer: keep it an int
            return Printed(int(s), (tol,), s)
        return Printed(value, (tol,), s)
    m = _COMPLEX_RE.match(s)
    if m and m["im"] is not None and (m["re"] is None or m["im"][0] in "+-"):
        im_val, im_tol = _parse_real(m["im"])
        if m["re"] is not None:
            re_val, re_tol = _parse_real(m["re"])
        else:
            re_val, re_tol = 0.0, im_tol
        return Printed(complex(re_val, im_val), (re_tol, im_tol), s)
    if m and m["im"] is None and m["re"] is not None:  # "0.5j": the regex put it in "re"
        im_val, im_tol = _parse_real(m["re"])
        return Printed(complex(0.0, im_val), (im_tol, im_tol), s)
    raise WorkbenchError(
        f"thesis {text!r} does not read as a number (expected e.g. '41.97', '7.44e14', "
        "'0.928+0.0973j' or 'inf')"
    )


def _as_number(value: Any, what: str) -> int | float | complex:
    """Convert a computed value to a Python float or complex (None is handled by callers)."""
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.reshape(()).item()
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        raise WorkbenchError(f"{what} must be a number; got a bool ({value!r})")
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    if isinstance(value, numbers.Complex):
        return complex(value)
    raise WorkbenchError(f"{what} must be a number (float, int, complex); got {value!r}")


def classify(thesis: Printed, computed: int | float | complex | None, *,
             pole: bool = False) -> str:
    """Status of a computed value against a printed thesis value.

    Parameters
    ----------
    thesis : Printed
        The published value with its printed precision (:func:`parse_printed`).
    computed : int, float, complex or None
        The computed value; ``None`` (could not be computed) and NaN give ``differs``.

    Returns
    -------
    str
        ``"match"``, ``"close"`` or ``"differs"`` (see the module docstring).
        Infinite values match only an equal infinity; finite vs infinite differs.
        A real thesis value compared with a complex computed value is treated as
        having imaginary part 0 with the real part's tolerance.
    pole : bool
        The value is a pole (root, spectral radius, first-order coefficient): ``close``
        also needs the distance to the unit circle within :data:`CLOSE_REL`.
    """
    if computed is None:
        return "differs"
    c = complex(computed)
    t = complex(thesis.value)
    if any(math.isnan(x) for x in (c.real, c.imag, t.real, t.imag)):
        return "differs"
    if not all(math.isfinite(x) for x in (c.real, c.imag, t.real, t.imag)):
        return "match" if c == t else "differs"
    tol_re = thesis.tol[0]
    tol_im = thesis.tol[1] if len(thesis.tol) > 1 else thesis.tol[0]
    slack = REL_SLACK * abs(t)
    if abs(c.real - t.real) <= tol_re + slack and abs(c.imag - t.imag) <= tol_im + slack:
        return "match"
    diff = abs(c - t)
    if t == 0:
        return "close" if diff <= CLOSE_ABS else "differs"
    scale = abs(t)
    if pole:
        scale = min(scale, abs(1.0 - abs(t)))
    return "close" if diff <= CLOSE_REL * scale else "differs"


# ----------------------------------------------------------------------------------------
# Qualitative comparisons with an explicit tolerance
# ----------------------------------------------------------------------------------------


def trend(values: Sequence[float] | np.ndarray, *, rtol: float = TIE_RTOL,
          atol: float = 0.0) -> list[int]:
    """Direction of each step of a sequence of computed values, with ties.

    Parameters
    ----------
    values : sequence of float
        The computed values, in the order of the claim (e.g. increasing lam).
    rtol, atol : float
        Two successive values ``a``, ``b`` tie when
        ``|b - a| <= atol + rtol * max(|a|, |b|)``.

    Returns
    -------
    list of int
        ``+1`` (increase), ``-1`` (decrease) or ``0`` (tie) per step; a NaN step is
        a tie (it supports no direction).
    """
    x = [float(v) for v in np.asarray(values, dtype=float).ravel()]
    out = []
    for a, b in zip(x[:-1], x[1:], strict=True):
        if math.isnan(a) or math.isnan(b) or abs(b - a) <= atol + rtol * max(abs(a), abs(b)):
            out.append(0)
        else:
            out.append(1 if b > a else -1)
    return out


def exceeds(a: float, b: float, *, rtol: float = TIE_RTOL, atol: float = 0.0) -> bool:
    """Whether computed ``a`` is larger than computed ``b`` beyond the tie tolerance.

    The one way a study compares two computed values (:func:`trend` of ``[b, a]``): a
    tie is not an increase, so the verdict cannot depend on round-off.
    """
    return trend([b, a], rtol=rtol, atol=atol)[0] > 0


def strictly_increasing(values: Sequence[float] | np.ndarray, *, rtol: float = TIE_RTOL,
                        atol: float = 0.0) -> bool:
    """Whether every step of ``values`` increases beyond the tie tolerance (:func:`trend`)."""
    return all(s > 0 for s in trend(values, rtol=rtol, atol=atol))


def strictly_decreasing(values: Sequence[float] | np.ndarray, *, rtol: float = TIE_RTOL,
                        atol: float = 0.0) -> bool:
    """Whether every step of ``values`` decreases beyond the tie tolerance (:func:`trend`)."""
    return all(s < 0 for s in trend(values, rtol=rtol, atol=atol))


# ----------------------------------------------------------------------------------------
# Records
# ----------------------------------------------------------------------------------------


@dataclass
class Item:
    """One recorded quantity of a study (one row of the report).

    Attributes
    ----------
    id : str
        Result id, ``ch<chapter>.<artifact>.<row>.<quantity>``.
    quantity : str
        What is compared, e.g. ``"cond(A)"``.
    params : dict
        Parameters of the row, written as in the thesis (``{"P": 20, "M": 2}``).
    thesis : float, complex or None
        Parsed published value (``None`` for ``new`` and qualitative items).
    thesis_text : str or None
        The published value as printed.
    computed : Any
        The computed value (a number for comparisons; anything JSON-able for ``new``;
        ``None`` when it could not be computed; ``True`` / ``False`` for qualitative).
    status : str
        One of :data:`STATUSES`.
    note : str
        For ``differs``: ``"<reason>: <note>"``; otherwise the caller's note.
    role : str
        One of :data:`ROLES`: ``printed`` (counted in the headline), ``reading`` (a
        second view of a printed number counted elsewhere) or ``expanded`` (a printed
        range expanded to a grid).
    """

    id: str
    quantity: str
    params: dict[str, Any]
    thesis: int | float | complex | None
    thesis_text: str | None
    computed: Any
    status: str
    note: str
    role: str = "printed"

    def to_dict(self) -> dict[str, Any]:
        """The item's ``results.json`` entry (raw values; apply ``jsonify.to_json``)."""
        return {
            "id": self.id,
            "quantity": self.quantity,
            "params": dict(self.params),
            "thesis": self.thesis,
            "computed": self.computed,
            "status": self.status,
            "note": self.note,
            **({} if self.role == "printed" else {"role": self.role}),
        }


@dataclass
class Table:
    """A table produced by a study: saved as ``tables/<name>.csv``, rendered in the report.

    Attributes
    ----------
    name : str
        File stem (``table4_1``).
    columns : list of str
        Column headers.
    rows : list of list
        Cell values (numbers, complex, strings, None).
    title : str or None
        Caption shown in the report.
    path : str
        Path relative to the report root, ``tables/<name>.csv``.
    """

    name: str
    columns: list[str]
    rows: list[list[Any]]
    title: str | None
    path: str


def _csv_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return repr(float(value))
    if isinstance(value, numbers.Complex):
        z = complex(value)
        sign = "-" if math.copysign(1.0, z.imag) < 0 else "+"
        return f"{z.real!r}{sign}{abs(z.imag)!r}j"
    return str(value)


def table_csv(columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """CSV text of a table: floats with ``repr``, complex as ``a+bj``, None empty.

    Parameters
    ----------
    columns : sequence of str
        Header row.
    rows : sequence of sequences
        Cell values.

    Returns
    -------
    str
        The CSV document (``\\n`` line endings).
    """
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([str(c) for c in columns])
    for row in rows:
        writer.writerow([_csv_cell(v) for v in row])
    return buf.getvalue()


def _check_role(role: Any) -> str:
    if role not in ROLES:
        raise WorkbenchError(f"role must be one of {', '.join(ROLES)}; got {role!r}")
    return role


def _check_printed(thesis: Any) -> Any:
    """The thesis value must be given as printed (a string or Decimal), never a number.

    A number carries no printed precision, and a number made up in the study (a
    placeholder such as 0.0 for "reproduces exactly") is not a printed value.
    """
    if not isinstance(thesis, str | Decimal):
        raise WorkbenchError(
            f"thesis must be the value as printed in the thesis, a string such as '0.6430' "
            f"(or a Decimal); got {type(thesis).__name__} {thesis!r}. A quantity the thesis "
            "does not print is recorded with Study.new, not compared"
        )
    return thesis


def _check_reason(if_differs: Any) -> str:
    if if_differs not in REASONS:
        raise WorkbenchError(
            f"if_differs must be one of {', '.join(REASONS)}; got {if_differs!r}"
        )
    return if_differs


def _differs_note(reason: str, note: str, default: str) -> str:
    if note.startswith(f"{reason}:"):
        return note
    return f"{reason}: {note or default}"


class Study:
    """Collector handed to a study's ``run(study)``: items, tables, figures, log.

    Parameters
    ----------
    id : str
        Study id (the module's ``ID``, e.g. ``"ch4.table4_1"``).
    title : str
        The module's ``TITLE``.
    source : str
        Where the thesis prints it (the module's ``SOURCE``, e.g. ``"Table 4.1, p. 58"``).
    scratch : str or Path or None
        Directory where figures (``figures/<name>.png``) and tables
        (``tables/<name>.csv``) are saved; a temporary directory is created on first
        use when ``None``.

    Attributes
    ----------
    items : list of Item
    tables : list of Table
    figures : list of str
        Saved figures, relative to the report root (``"figures/fig4_1.png"``).
    paragraphs : list of str
        Free text recorded with :meth:`log`.
    artifacts : dict of str to bytes
        File contents by report-relative path (``figures/*.png``, ``tables/*.csv``);
        the report writer writes these, so a Study computed on another machine
        carries its figures with it.
    runtime_s : float or None
        Wall time of ``run`` (set by the runner).
    error : str or None
        Traceback text when ``run`` raised (set by the runner).
    """

    def __init__(
        self, id: str, title: str, source: str, scratch: str | Path | None = None
    ) -> None:
        self.id = validate_id(id, "study ID")
        self.title = str(title)
        self.source = str(source)
        self.scratch: Path | None = Path(scratch) if scratch is not None else None
        self.items: list[Item] = []
        self.tables: list[Table] = []
        self.figures: list[str] = []
        self.paragraphs: list[str] = []
        self.artifacts: dict[str, bytes] = {}
        self.runtime_s: float | None = None
        self.error: str | None = None
        self._ids: set[str] = set()

    def __repr__(self) -> str:
        return (
            f"Study({self.id!r}, items={len(self.items)}, tables={len(self.tables)}, "
            f"figures={len(self.figures)}, error={'yes' if self.error else 'no'})"
        )

    # -- items ---------------------------------------------------------------------------

    def _add(self, item: Item) -> Item:
        if item.id in self._ids:
            raise WorkbenchError(f"study {self.id}: duplicate item id {item.id!r}")
        self._ids.add(item.id)
        self.items.append(item)
        return item

    @staticmethod
    def _params(params: Mapping[str, Any] | None) -> dict[str, Any]:
        if params is None:
            return {}
        if not isinstance(params, Mapping):
            raise WorkbenchError(f"params must be a mapping (dict); got {type(params).__name__}")
        return {str(k): v for k, v in params.items()}

    def compare(
        self,
        id: str,
        thesis: Any,
        computed: Any,
        *,
        quantity: str = "",
        params: Mapping[str, Any] | None = None,
        if_differs: str = "unexplained",
        note: str = "",
        pole: bool = False,
        role: str = "printed",
    ) -> Item:
        """Record a computed value beside the value the thesis prints.

        Parameters
        ----------
        id : str
            Unique result id (``ch4.table4_1.M2.cond``).
        thesis : str, Decimal or None
            The published value as printed, a string (see :func:`parse_printed`);
            ``None`` records a ``new`` item.  A number is rejected: it carries no
            printed precision and may be a placeholder the thesis does not print.
        computed : float, int, complex, numpy scalar or None
            The computed value; ``None`` means it could not be computed (status
            ``differs``; say why in ``note``).
        quantity : str
            What the number is (``"cond(A)"``).
        params : mapping, optional
            Parameters of the row as written in the thesis.
        if_differs : str
            Reason recorded when the status is ``differs``; one of :data:`REASONS`.
        note : str
            Explanation; for ``differs`` it is prefixed with ``"<if_differs>: "``.
        pole : bool
            The value is a pole: ``close`` is judged on its distance to the unit
            circle too (module docstring, :func:`classify`).
        role : str
            One of :data:`ROLES` (what the item counts as in the headline).

        Returns
        -------
        Item
            The recorded item (its ``status`` is ``match``, ``close``, ``differs``
            or ``new``).

        Raises
        ------
        WorkbenchError
            Invalid id, duplicate id, invalid reason, unreadable thesis value, or a
            computed value that is not a number.
        """
        validate_id(id, "item id")
        reason = _check_reason(if_differs)
        role = _check_role(role)
        params_d = self._params(params)
        note = str(note or "")
        if thesis is None:
            return self.new(id, computed, quantity=quantity, params=params_d, note=note,
                            if_missing=reason)
        printed = parse_printed(_check_printed(thesis))
        value = None if computed is None else _as_number(computed, "computed")
        status = classify(printed, value, pole=pole)
        if status == "differs":
            if value is None:
                default = "could not be computed"
            else:
                default = f"computed {format_number(value)} vs thesis {printed.text}"
                t = abs(complex(printed.value))
                if math.isfinite(t) and t > 0 and math.isfinite(abs(complex(value))):
                    rel = abs(complex(value) - complex(printed.value)) / t
                    default += f" (relative difference {rel:.3g})"
            note = _differs_note(reason, note, default)
        return self._add(
            Item(id, str(quantity), params_d, printed.value, printed.text, value, status, note,
                 role)
        )

    def compare_artifact(
        self,
        id: str,
        thesis: Any,
        computed: Any,
        exact: Any,
        *,
        quantity: str = "",
        params: Mapping[str, Any] | None = None,
        if_differs: str = "numerical-artifact",
        note: str = "",
        pole: bool = False,
        role: str = "printed",
    ) -> Item:
        """Record a computed value that is rounding noise by construction.

        The item shows ``computed`` (e.g. the naive numpy eigenvalue of a loop with a
        nilpotent block, whose digits depend on the LAPACK build, kernel and thread
        count), but its status is :func:`classify` of the printed value against
        ``exact`` (the value the noisy one approximates), so the status cannot flip
        from one machine to the next.  The note says so.

        Parameters
        ----------
        id, thesis, quantity, params, if_differs, note, pole, role
            As in :meth:`compare`.
        computed : float, complex or None
            The noisy value (shown, never judged).
        exact : float, complex or None
            The exact value the status is judged on.

        Returns
        -------
        Item
        """
        validate_id(id, "item id")
        reason = _check_reason(if_differs)
        role = _check_role(role)
        params_d = self._params(params)
        printed = parse_printed(_check_printed(thesis))
        value = None if computed is None else _as_number(computed, "computed")
        ref = None if exact is None else _as_number(exact, "exact")
        status = classify(printed, ref, pole=pole)
        rule = (f"artifact (rounding noise, machine dependent); status judged on the exact "
                f"value {format_number(ref) if ref is not None else 'n/a'} vs thesis "
                f"{printed.text}")
        text = f"{rule}; {note}" if note else rule
        if status == "differs":
            text = _differs_note(reason, text, text)
        return self._add(
            Item(id, str(quantity), params_d, printed.value, printed.text, value, status, text,
                 role)
        )

    def new(
        self,
        id: str,
        computed: Any,
        *,
        quantity: str = "",
        params: Mapping[str, Any] | None = None,
        note: str = "",
        if_missing: str = "unexplained",
        role: str = "printed",
    ) -> Item:
        """Record a quantity the thesis does not print (status ``new``).

        Parameters
        ----------
        id : str
            Unique result id.
        computed : Any
            The computed value (number, vector, anything ``jsonify.to_json`` takes).
            ``None`` (could not be computed) gives status ``differs`` with reason
            ``if_missing``.
        quantity, params, note
            As in :meth:`compare`.
        if_missing : str
            Reason used when ``computed`` is ``None``; one of :data:`REASONS`.
        role : str
            One of :data:`ROLES` (``reading`` for a second reading's evidence).

        Returns
        -------
        Item
        """
        validate_id(id, "item id")
        reason = _check_reason(if_missing)
        role = _check_role(role)
        params_d = self._params(params)
        note = str(note or "")
        if isinstance(computed, np.generic):
            computed = computed.item()
        status = "new"
        if computed is None:
            status = "differs"
            note = _differs_note(reason, note, "could not be computed")
        return self._add(Item(id, str(quantity), params_d, None, None, computed, status, note,
                              role))

    def qualitative(
        self,
        id: str,
        passed: bool,
        *,
        quantity: str = "",
        params: Mapping[str, Any] | None = None,
        note: str = "",
        role: str = "printed",
    ) -> Item:
        """Record a claim about a figure's shape (``qualitative-pass`` / ``qualitative-fail``).

        Parameters
        ----------
        id : str
            Unique result id (``ch4.fig4_1.shape``).
        passed : bool
            Whether the measured evidence supports the claim.
        quantity : str
            The claim.
        params : mapping, optional
            Parameters.
        note : str
            The measured evidence.
        role : str
            One of :data:`ROLES`: ``reading`` for the same claim judged on a second
            reading (e.g. another form of the algorithm), counted apart.

        Returns
        -------
        Item
        """
        validate_id(id, "item id")
        role = _check_role(role)
        if not isinstance(passed, bool | np.bool_):
            raise WorkbenchError(f"passed must be True or False; got {passed!r}")
        status = "qualitative-pass" if bool(passed) else "qualitative-fail"
        return self._add(
            Item(id, str(quantity), self._params(params), None, None, bool(passed), status,
                 str(note or ""), role)
        )

    def item(self, id: str) -> Item:
        """The recorded item with this id (``KeyError`` if absent)."""
        for it in self.items:
            if it.id == id:
                return it
        raise KeyError(id)

    def counts(self, role: str = "printed") -> dict[str, int]:
        """Number of items per status (every status in :data:`STATUSES`, zeros included).

        Only items of ``role`` are counted (default ``printed``: each printed number
        once; ``"reading"`` and ``"expanded"`` give the other views, ``"all"`` every
        item).
        """
        if role != "all":
            _check_role(role)
        out = dict.fromkeys(STATUSES, 0)
        for it in self.items:
            if role == "all" or it.role == role:
                out[it.status] = out.get(it.status, 0) + 1
        return out

    # -- artifacts -----------------------------------------------------------------------

    def _scratch_dir(self) -> Path:
        if self.scratch is None:
            self.scratch = Path(tempfile.mkdtemp(prefix="workbench-study-"))
        return self.scratch

    def _save(self, rel: str, data: bytes) -> None:
        if rel in self.artifacts:
            raise WorkbenchError(f"study {self.id}: {rel} recorded twice")
        path = self._scratch_dir() / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        self.artifacts[rel] = data

    def table(
        self,
        name: str,
        columns: Sequence[str],
        rows: Sequence[Sequence[Any]],
        title: str | None = None,
    ) -> Table:
        """Record a table: written to ``<scratch>/tables/<name>.csv`` and shown in the report.

        Parameters
        ----------
        name : str
            File stem (``table4_1``).
        columns : sequence of str
            Column headers.
        rows : sequence of sequences
            One sequence per row, each as long as ``columns``.  Floats are written
            with ``repr``, complex numbers as ``a+bj``.
        title : str, optional
            Caption.

        Returns
        -------
        Table
        """
        _validate_name(name, "table name")
        cols = [str(c) for c in columns]
        body = [list(r) for r in rows]
        for i, r in enumerate(body):
            if len(r) != len(cols):
                raise WorkbenchError(
                    f"table {name}: row {i} has {len(r)} cells, expected {len(cols)} (columns)"
                )
        rel = f"tables/{name}.csv"
        self._save(rel, table_csv(cols, body).encode("utf-8"))
        tab = Table(name, cols, body, None if title is None else str(title), rel)
        self.tables.append(tab)
        return tab

    def figure(self, name: str, fig: Any) -> str:
        """Save a matplotlib figure as ``<scratch>/figures/<name>.png`` (dpi 110) and close it.

        Parameters
        ----------
        name : str
            File stem, ``fig<chapter>_<number>`` (``fig4_1``); a trailing ``.png`` is
            dropped.
        fig : matplotlib.figure.Figure
            The figure; it is closed after saving.

        Returns
        -------
        str
            The path relative to the report root, ``"figures/<name>.png"``.
        """
        if isinstance(name, str) and name.endswith(".png"):
            name = name[: -len(".png")]
        _validate_name(name, "figure name")
        if not hasattr(fig, "savefig"):
            raise WorkbenchError(f"fig must be a matplotlib Figure; got {type(fig).__name__}")
        rel = f"figures/{name}.png"
        buf = io.BytesIO()
        try:
            # no "Software: Matplotlib x.y" chunk: the bytes do not depend on the version
            fig.savefig(buf, format="png", dpi=FIGURE_DPI, metadata={"Software": None})
        finally:
            import matplotlib.pyplot as plt

            plt.close(fig)
        self._save(rel, buf.getvalue())
        self.figures.append(rel)
        return rel

    def log(self, text: str) -> None:
        """Add a paragraph of free text shown under the study in the report."""
        self.paragraphs.append(str(text))

    # -- serialization -------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The study's ``results.json`` entry (raw values; apply ``jsonify.to_json``).

        Returns
        -------
        dict
            ``id``, ``title``, ``source``, ``runtime_s``, ``items``, ``figures``,
            ``tables`` (names) and ``log`` (paragraphs).
        """
        return {
            "id": self.id,
            "title": self.title,
            "source": self.source,
            "runtime_s": self.runtime_s,
            "items": [it.to_dict() for it in self.items],
            "figures": list(self.figures),
            "tables": [t.name for t in self.tables],
            "log": list(self.paragraphs),
        }

