"""workbench.base.tol: one documented definition per tolerance concept."""

from __future__ import annotations

import ast
from pathlib import Path

from workbench.analysis import constrained, lp, performance, softening
from workbench.base import roots, spectra, tol

SOURCE = Path(tol.__file__).read_text()


def test_every_tolerance_is_a_positive_documented_float():
    tree = ast.parse(SOURCE)
    documented = set()
    for a, b in zip(tree.body, tree.body[1:], strict=False):
        if (isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr)
                and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str)):
            documented.add(a.target.id)
    assert set(tol.__all__) == documented
    for name in tol.__all__:
        value = getattr(tol, name)
        assert isinstance(value, float) and value > 0, name


def test_the_users_share_the_one_definition():
    assert spectra.MARGINAL_TOL is tol.MARGINAL_TOL and spectra.JORDAN_RTOL is tol.JORDAN_RTOL
    assert spectra.EPS is tol.EPS and roots.EPS is tol.EPS
    assert lp.RANK_RTOL is tol.SELECTION_RANK_RTOL          # re-export, until its callers move
    assert softening.RANK_TOL is tol.PIVOT_RANK_RTOL
    assert not hasattr(constrained, "RANK_RTOL") and not hasattr(performance, "TIE_RTOL")
