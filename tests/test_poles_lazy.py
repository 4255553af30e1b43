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


def _textbook_bound(F: np.ndarray) -> float:
    """``max_i 1/|y_i^H x_i| * eps * ||F||_2`` from scipy's left/right eigenvectors (unit
    columns), the gain-error term being zero here: an independent form of the bound."""
    import scipy.linalg

    _, vl, vr = scipy.linalg.eig(F, left=True, right=True)
    s = np.abs(np.sum(np.conj(vl) * vr, axis=0)) / (
        np.linalg.norm(vl, axis=0) * np.linalg.norm(vr, axis=0))
    return float(np.max(1.0 / s) * np.finfo(float).eps * np.linalg.norm(F, 2))


def test_error_bound_is_formed_on_first_read_kept_and_pickles():
    pr = _pr()
    assert callable(pr.__dict__["_error_bound"])   # not formed yet
    back = pickle.loads(pickle.dumps(pr))           # the pending bound travels (pools)
    Q = np.asarray(pr.__dict__["_error_bound"].args[0])
    want = _textbook_bound(Q)
    b = pr.error_bound
    assert isinstance(b, float) and pr.__dict__["_error_bound"] == b
    assert b == pr.error_bound
    # the same formula on the same eigenvectors up to their rounding (a few ulps)
    assert abs(b - want) <= 1e-6 * want
    assert back.error_bound == b
    given = PoleResult(exact=pr.exact, controllable=pr.controllable,
                       uncontrollable=pr.uncontrollable, naive=None,
                       controllable_dim=pr.controllable_dim, tol=pr.tol, matrix=pr.matrix,
                       error_bound=0.25)
    assert given.error_bound == 0.25
    default = PoleResult(exact=pr.exact, controllable=pr.controllable,
                         uncontrollable=pr.uncontrollable, naive=None,
                         controllable_dim=pr.controllable_dim, tol=pr.tol)
    assert default.error_bound == 0.0


def test_eigvals_geev_are_eig_condition_eigenvalues():
    from workbench.base.spectra import eig_condition, eigvals_geev

    rng = np.random.default_rng(3)
    for n in (1, 2, 5, 12, 25):
        for F in (rng.standard_normal((n, n)), np.triu(rng.standard_normal((n, n)), -1),
                  np.diag(np.ones(n - 1), 1) + 1e-14 * rng.standard_normal((n, n))):
            w, _ = eig_condition(F)   # the vector run: the same values, bit for bit
            np.testing.assert_array_equal(eigvals_geev(F), w)
        # and eigenvalues: a well-conditioned case against its closed form
        F = np.diag(np.arange(1.0, n + 1)) + np.triu(rng.standard_normal((n, n)), 1) * 0.1
        np.testing.assert_allclose(np.sort(eigvals_geev(F).real), np.arange(1.0, n + 1),
                                   rtol=0, atol=1e-10 * n)
