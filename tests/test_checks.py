"""workbench.base.checks: the one argument-check module (laws for all inputs)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from workbench.base import checks
from workbench.base.errors import WorkbenchError

NAMES = st.sampled_from(["n", "N_FB", "x1", "P0_2"])
BOUND = st.one_of(st.none(), st.integers(-50, 50))


@given(st.integers(-100, 100), BOUND, BOUND, NAMES)
def test_integer_accepts_exactly_the_integers_in_range(v, lo, hi, name):
    inside = (lo is None or v >= lo) and (hi is None or v <= hi)
    for value in (v, np.int64(v)):
        if inside:
            out = checks.integer(value, name, lo, hi)
            assert out == v and type(out) is int
        else:
            with pytest.raises(WorkbenchError, match=rf"^{name}: expected an integer"):
                checks.integer(value, name, lo, hi)


@given(st.one_of(st.booleans(), st.floats(allow_nan=True), st.text(max_size=3),
                 st.none(), st.lists(st.integers(), max_size=2)), NAMES)
def test_integer_rejects_every_non_integer(value, name):
    # bool is an int subclass and 2.0 == 2: both are rejected (a flag or a float is a bug)
    with pytest.raises(WorkbenchError, match=rf"^{name}: expected an integer"):
        checks.integer(value, name, None)


@given(st.floats(allow_nan=True, allow_infinity=True),
       st.one_of(st.none(), st.floats(-10, 10)), st.one_of(st.none(), st.floats(-10, 10)),
       st.booleans(), st.booleans(), NAMES)
def test_real_accepts_exactly_the_finite_numbers_in_the_interval(v, lo, hi, olo, ohi, name):
    inside = math.isfinite(v)
    if lo is not None:
        inside = inside and (v > lo if olo else v >= lo)
    if hi is not None:
        inside = inside and (v < hi if ohi else v <= hi)
    if inside:
        out = checks.real(v, name, lo=lo, hi=hi, open_lo=olo, open_hi=ohi)
        assert out == v and type(out) is float
    else:
        with pytest.raises(WorkbenchError, match=rf"^{name}: expected a "):
            checks.real(v, name, lo=lo, hi=hi, open_lo=olo, open_hi=ohi)


def test_real_message_states_the_interval():
    with pytest.raises(WorkbenchError, match=r"^level: expected a real number in \(0, 1\), "
                                             r"got 1\.0$"):
        checks.real(1.0, "level", lo=0, hi=1, open_lo=True, open_hi=True)
    with pytest.raises(WorkbenchError, match=r"^R: expected a real number in \(0, inf\)"):
        checks.real(0, "R", lo=0.0, open_lo=True)
    with pytest.raises(WorkbenchError, match=r"^x: expected a real number"):
        checks.real(True, "x")


@given(st.integers(1, 4), st.integers(1, 4), st.integers(1, 4), st.integers(1, 4), NAMES)
def test_matrix_shape_is_checked_per_free_entry(r, c, wr, wc, name):
    A = np.arange(r * c, dtype=float).reshape(r, c)
    for want in ((wr, wc), (None, wc), (wr, None), (None, None)):
        ok = all(w is None or g == w for g, w in zip((r, c), want, strict=True))
        if ok:
            np.testing.assert_array_equal(checks.matrix(A, name, want), A)
        else:
            with pytest.raises(WorkbenchError, match=rf"^{name}: expected a .* matrix"):
                checks.matrix(A, name, want)


def test_matrix_promotes_scalars_and_vectors_and_rejects_bad_entries():
    assert checks.matrix(2.0, "A").shape == (1, 1)
    assert checks.matrix([1.0, 2.0], "A").shape == (1, 2)
    for bad in ([[np.nan]], "x", [], np.zeros((1, 1, 1))):
        with pytest.raises(WorkbenchError, match=r"^A: "):
            checks.matrix(bad, "A")


@given(st.lists(st.text(max_size=3), min_size=1, max_size=4, unique=True),
       st.one_of(st.text(max_size=3), st.integers(), st.none()), NAMES)
def test_choice_accepts_exactly_the_options(options, value, name):
    if value in options:
        assert checks.choice(value, name, options) == value
    else:
        with pytest.raises(WorkbenchError, match=rf"^{name}: expected one of "):
            checks.choice(value, name, options)
    with pytest.raises(WorkbenchError, match=rf"^{name}: expected one of "):
        checks.choice([1], name, frozenset(options))  # unhashable: a clear error, not TypeError
