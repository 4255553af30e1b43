"""The claims read the thesis processes from studies/cases.py, with the printed values exactly."""

from fractions import Fraction

import numpy as np

from studies import cases
from studies.claims import ch8, framework
from studies.claims.framework import Case


def test_table41_exact_A2_is_the_printed_decimals() -> None:
    # The printed Table 4.1 denominator 1 - 1.94 q^-1 + 0.9527 q^-2 (sec. 4.4.1), written out
    # here independently of studies/cases.py.
    printed = [Fraction(1), Fraction(-194, 100), Fraction(9527, 10000)]
    got = dict((name, A2) for name, A2, _ in framework._exact_thesis_cases())["table4.1"]
    assert got == printed
    assert all(type(c) is Fraction for c in got)


def test_ch8_table41_floats_are_the_printed_ones() -> None:
    num, den = ch8._TABLE41
    assert num == [0.0, 0.0014, 0.0054]
    assert den == [1.0, -1.94, 0.9527]
    assert all(type(x) is float for x in num + den)


def test_thesis_systems_use_the_cases_processes() -> None:
    by_name = {s.name: s for s in framework.thesis_systems()}
    # closed form: 1/((s+1)(3s+1)(5s+1)) at Ts = 1 has z-poles e^-1, e^-1/3, e^-1/5
    np.testing.assert_allclose(np.sort(by_name["sec5.3.2"].slow_poles.real),
                               np.exp([-1.0, -1 / 3, -1 / 5]), rtol=1e-12)
    np.testing.assert_allclose(by_name["ch6"].slow_poles.real, [np.exp(-0.3)], rtol=1e-14)
    t41 = cases.TABLE_4_1_PROCESS
    assert t41.num.tolist() == [0.0, 0.0014, 0.0054] and t41.den.tolist() == [1.0, -1.94, 0.9527]
    fo = cases.FIRST_ORDER_TS03
    assert fo.Ts == 0.3 and fo.num.tolist() == [1.0] and fo.den.tolist() == [1.0, 1.0]


def test_case_defaults_mark_unused_chapter_fields() -> None:
    c = Case("x", "src", None, {}, "stable")  # type: ignore[arg-type]
    assert (c.designs, c.thesis, c.A2, c.settings, c.pairs, c.group) == ((), True, None, (), (),
                                                                         "thesis")
