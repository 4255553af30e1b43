"""``PoleResult.naive`` of :func:`closed_loop_poles` is computed on first read."""

from __future__ import annotations

import pickle

import numpy as np

from workbench import design
from workbench.analysis import closed_loop_poles
from workbench.base.spectra import PoleResult, sort_poles
from workbench.model import plants
from workbench.model.dualmodel import DualModel


def _pr():
    m = DualModel.exact(plants.dtf([0.0, 0.0014, 0.0054], [1.0, -1.94, 0.9527]), 12)
    return closed_loop_poles(m, design.unconstrained(m, 12, 2).K)


def test_naive_is_eigvals_of_the_stored_matrix_and_kept():
    pr = _pr()
    assert "_naive" not in pr.__dict__ or pr.__dict__["_naive"] is None
    n = pr.naive
    np.testing.assert_array_equal(n, sort_poles(np.linalg.eigvals(pr.matrix)))
    assert pr.naive is n
    assert pr.spectral_radius_naive == float(np.max(np.abs(n)))


def test_given_naive_is_kept_and_pickles():
    pr = _pr()
    given = np.array([0.5 + 0j])
    other = PoleResult(exact=pr.exact, controllable=pr.controllable,
                       uncontrollable=pr.uncontrollable, naive=given,
                       controllable_dim=pr.controllable_dim, tol=pr.tol, matrix=pr.matrix)
    assert other.naive is given
    back = pickle.loads(pickle.dumps(pr))
    np.testing.assert_array_equal(back.naive, pr.naive)
    np.testing.assert_array_equal(back.exact, pr.exact)
