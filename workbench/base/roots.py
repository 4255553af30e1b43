"""Polynomial roots with known factors kept exact and repeated roots taken as clusters.

``numpy.roots`` solves the companion eigenproblem: backward stable, but an
``m``-fold root is perturbed by about ``eps^(1/m)`` (a double root at 1 comes out
``1 +- 1.5e-8``, a triple one ``6e-6`` off).  Two facts give the exact answer
back wherever the structure is known (issue 12, item 1):

* **Known factors stay factors.**  The increment ``Delta = 1 - q^-1`` of the
  incremental dual model (eq. 2.13) contributes the root ``z = 1``; a plant
  pole ``s = 0`` contributes ``e^(0 Ts) = 1``; trailing zero coefficients are
  roots at 0 (shift blocks).  These are deflated by synthetic division and
  returned as they are.
* **The mean of a cluster is far more accurate than its members.**  The sum of
  the ``m`` roots of a cluster is a smooth function of the coefficients (a
  trace of the invariant subspace), so its mean is accurate to ``~eps`` times
  its condition number; a few Newton steps on ``p^(m-1)`` (of which an
  ``m``-fold root is a simple root) polish it further.  A
  group of computed roots is merged into its mean with multiplicity ``m`` when
  the polynomial rebuilt from the merged roots still reproduces the
  coefficients to :data:`ROOT_BACKWARD_RTOL` (relative, infinity norm): the
  merged roots are then as valid a backward-stable answer as the scattered
  ones, and no double-precision computation can tell them apart.  Genuinely
  distinct close roots fail that test (``-1`` and ``-1.0001`` change the
  coefficients by ``2.5e-9``) and stay distinct.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.base.tol import EPS

__all__ = ["Roots", "polynomial_roots", "polynomial_roots_many", "single_linkage",
           "ROOT_BACKWARD_RTOL", "CLUSTER_MAX_RTOL", "KNOWN_ROOT_RTOL"]

ROOT_BACKWARD_RTOL = 1e-11
"""Relative (inf-norm) coefficient error up to which merged roots are accepted.

The mean of a cluster is accurate to about ``eps`` times its condition number, which
for neighbouring clusters (double roots ``1/4`` apart, ``|z| = 2``) reaches ``1e3``-``1e4``:
the rebuilt coefficients then differ by ``~1e-13``.  ``1e-11`` accepts those and still
rejects merging two simple roots more than ``~sqrt(1e-11) = 3e-6`` apart (relative),
e.g. ``-1`` and ``-1.0001`` change the coefficients by ``2.5e-9``.  Closer simple roots
are reported as one double root at their mean (within ``1.5e-6`` of both)."""

CLUSTER_MAX_RTOL = 1e-2
"""Largest relative distance ``|z_i - z_j| / max(1, |z|)`` at which two computed
roots are *candidates* for one cluster (``eps^(1/8)``: an 8-fold root).  A
candidate merge is accepted only by :data:`ROOT_BACKWARD_RTOL`."""

KNOWN_ROOT_RTOL = 1e-9
"""Relative residual ``|p(z0)| / sum|c_i||z0|^i`` up to which a root declared known
is accepted; a larger residual is an error (the declared structure is false)."""


@dataclass(frozen=True)
class Roots:
    """Distinct roots of a polynomial with their multiplicities.

    Attributes
    ----------
    values : ndarray of complex
        Distinct roots (cluster means for computed repeated roots).
    multiplicity : ndarray of int
        Algebraic multiplicity of each value.
    known : ndarray of bool
        ``True`` where the value was declared known (deflated exactly, not computed).
    coeffs : ndarray
        The polynomial (descending powers, leading zeros trimmed).
    tol : float
        :data:`ROOT_BACKWARD_RTOL` used for the merges.
    """

    values: np.ndarray
    multiplicity: np.ndarray
    known: np.ndarray
    coeffs: np.ndarray = field(repr=False)
    tol: float = ROOT_BACKWARD_RTOL

    @cached_property
    def backward_error(self) -> float:
        """Relative inf-norm error of ``coeffs`` rebuilt from :meth:`expanded` (on first use:
        most callers only want the roots)."""
        return _backward(self.expanded(), self.coeffs)

    def expanded(self) -> np.ndarray:
        """All roots, each repeated by its multiplicity."""
        if not self.values.size:
            return np.zeros(0, dtype=complex)
        return np.repeat(self.values, self.multiplicity).astype(complex)


def _backward(roots: np.ndarray, c: np.ndarray) -> float:
    """Relative inf-norm coefficient error of ``c[0] * poly(roots)`` against ``c``."""
    rebuilt = c[0] * (np.poly(roots) if roots.size else np.ones(1))
    if np.all(np.abs(rebuilt.imag) <= 1e-300) or np.iscomplexobj(c):
        diff = rebuilt - c
    else:
        diff = rebuilt.real - c
    return float(np.max(np.abs(diff)) / max(np.max(np.abs(c)), np.finfo(float).tiny))


def _deflate(c: np.ndarray, z0: complex) -> np.ndarray:
    """Synthetic division of ``c`` (descending powers) by ``(z - z0)``; checks the remainder."""
    q = np.zeros(c.size - 1, dtype=complex)
    acc = 0j
    for i, ci in enumerate(c[:-1]):
        acc = acc * z0 + ci
        q[i] = acc
    rem = acc * z0 + c[-1]
    scale = float(np.sum(np.abs(c) * np.abs(z0) ** np.arange(c.size - 1, -1, -1)))
    if abs(rem) > KNOWN_ROOT_RTOL * max(scale, np.finfo(float).tiny):
        raise WorkbenchError(
            f"known: z = {z0} is not a root of the polynomial (relative residual "
            f"{abs(rem) / scale:.3g} > {KNOWN_ROOT_RTOL:g})")
    if not np.iscomplexobj(c) and np.isreal(z0):
        return q.real.copy()
    return q


def _nonzero_span(c: np.ndarray) -> tuple[int, int]:
    """``(first, last + 1)`` of the non-zero entries of ``c`` (``(0, 0)`` if none): the
    slice ``numpy.trim_zeros`` keeps, without its per-call overhead."""
    nz = np.flatnonzero(c)
    return (int(nz[0]), int(nz[-1]) + 1) if nz.size else (0, 0)


@lru_cache(maxsize=64)
def _upper_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``numpy.triu_indices(n, 1)``, cached (polynomial sizes repeat)."""
    i, j = np.triu_indices(n, 1)
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j


def single_linkage(r: np.ndarray, t: float) -> list[tuple[int, ...]]:
    """Single-linkage groups of ``r`` at relative distance ``t`` (``|r_i - r_j| / max(1,
    |r_i|) <= t``), as index tuples in order of first member."""
    n = r.size
    label = list(range(n))

    def find(i: int) -> int:
        while label[i] != i:
            label[i] = label[label[i]]
            i = label[i]
        return i

    for i in range(n):
        for j in range(i + 1, n):
            if abs(r[i] - r[j]) / max(1.0, abs(r[i])) <= t:
                label[find(i)] = find(j)
    out: dict[int, list[int]] = {}
    for i in range(n):
        out.setdefault(find(i), []).append(i)
    return [tuple(g) for g in out.values()]


def _merge_clusters(r: np.ndarray, c: np.ndarray, rtol: float) -> list[list[complex]] | None:
    """Merge computed roots into clusters, each merge checked backward (``None``: no two
    roots are candidates, every root is its own cluster).

    For every candidate radius ``t`` (the pairwise relative distances up to
    :data:`CLUSTER_MAX_RTOL`, smallest first) the new single-linkage groups at ``t``
    are tried whole, all together first and then one by one: a group replaces the
    accepted groups it contains when the roots rebuilt with every group replaced by
    its (polished) mean reproduce ``c`` to ``rtol``.
    """
    n = r.size
    accepted: list[tuple[int, ...]] = [(i,) for i in range(n)]
    # vectorised pre-check (the same distances to within a few ulps): no pair anywhere near
    # CLUSTER_MAX_RTOL means no candidate radius, the loop below would accept nothing
    gap = np.abs(r[:, None] - r[None, :]) / np.maximum(1.0, np.abs(r))[:, None]
    if np.min(gap[_upper_pairs(n)]) > CLUSTER_MAX_RTOL * (1.0 + 1e-9):
        return None
    dists = sorted({abs(r[i] - r[j]) / max(1.0, abs(r[i]))
                    for i in range(n) for j in range(i + 1, n)})

    def values(groups):
        return np.concatenate([np.full(len(g), _refine(c, r[list(g)])) for g in groups])

    def with_(groups, comps):
        inside = set().union(*(set(g) for g in comps))
        trial = [g for g in groups if not set(g) <= inside] + list(comps)
        return trial if sum(len(g) for g in trial) == n else None  # no group cut through

    for t in dists:
        if t > CLUSTER_MAX_RTOL:
            break
        comps = [g for g in single_linkage(r, t) if len(g) >= 2 and g not in accepted]
        if not comps:
            continue
        # all new groups at once first (neighbouring clusters are only consistent together),
        # then one by one
        for batch in [comps] + ([[g] for g in comps] if len(comps) > 1 else []):
            trial = with_(accepted, batch)
            if trial is not None and _backward(_conjugate_clean(values(trial)), c) <= rtol:
                accepted = trial
                if batch is comps:
                    break
    return [[complex(z) for z in r[list(g)]] for g in accepted]


def _refine(c: np.ndarray, members: np.ndarray) -> complex:
    """The cluster's mean, polished by Newton steps on ``p^(m-1)`` (a simple root there).

    A step is kept only while it shrinks ``|p^(m-1)|`` and stays within the cluster's
    spread of the mean; a single root is returned as computed."""
    m = members.size
    if m == 1:
        return complex(members[0])
    z = complex(np.mean(members))
    spread = float(np.max(np.abs(members - z)))
    d0 = np.polyder(c, m - 1)
    d1 = np.polyder(c, m)
    f = abs(np.polyval(d0, z))
    for _ in range(4):
        der = np.polyval(d1, z)
        if der == 0:
            break
        zn = z - np.polyval(d0, z) / der
        fn = abs(np.polyval(d0, zn))
        if not (fn < f and abs(zn - np.mean(members)) <= spread):
            break
        z, f = complex(zn), fn
    return z


def _conjugate_clean(v: np.ndarray) -> np.ndarray:
    """Tiny imaginary parts of cluster means of real polynomials set to 0 (a real cluster)."""
    v = np.asarray(v, dtype=complex).copy()
    small = np.abs(v.imag) <= 4 * EPS * np.maximum(1.0, np.abs(v.real))
    v[small] = v[small].real
    return v


def _companion_roots(polys: Sequence[np.ndarray]) -> list[np.ndarray]:
    """``numpy.roots`` of each polynomial, the companion eigenproblems of one size batched.

    The same companion matrix as ``numpy.roots`` builds (leading and trailing zeros
    stripped, ``A[0, :] = -p[1:] / p[0]``), solved by one stacked
    ``numpy.linalg.eigvals`` per size and dtype: the same LAPACK call per matrix, so
    the same values as ``numpy.roots`` one polynomial at a time (without its
    per-call overhead).
    """
    out: list[np.ndarray | None] = [None] * len(polys)
    groups: dict[tuple[int, np.dtype], list[tuple[int, np.ndarray, int]]] = {}
    for idx, p in enumerate(polys):
        first, stop = _nonzero_span(p)
        if stop == 0:
            out[idx] = np.zeros(0)
            continue
        trailing = p.size - stop
        q = p[first:stop]
        if not issubclass(q.dtype.type, (np.floating, np.complexfloating)):
            q = q.astype(float)
        if q.size > 1:
            groups.setdefault((q.size, q.dtype), []).append((idx, q, trailing))
        else:
            out[idx] = np.zeros(trailing)
    for (N, dt), members in groups.items():
        A = np.zeros((len(members), N - 1, N - 1), dtype=dt)
        if N > 2:
            A[:, np.arange(1, N - 1), np.arange(N - 2)] = 1
        for row, (_, q, _) in enumerate(members):
            A[row, 0, :] = -q[1:] / q[0]
        w = np.linalg.eigvals(A)
        for row, (idx, _, trailing) in enumerate(members):
            wi = w[row]
            if not np.iscomplexobj(A) and np.all(wi.imag == 0.0):
                wi = wi.real
            out[idx] = np.concatenate([wi, np.zeros(trailing, wi.dtype)]) if trailing else wi
    return out  # type: ignore[return-value]


def _prepare(coeffs: Sequence[complex], known: Sequence[complex]
             ) -> tuple[np.ndarray, np.ndarray, list[complex]]:
    """``(full, c, exact)``: the trimmed polynomial, what is left after the exact roots
    (trailing zeros, ``known``) are deflated, and those exact roots."""
    c = np.asarray(coeffs).ravel()
    first, stop = _nonzero_span(c)
    c = c[first:]
    if stop == 0 or not np.isfinite(c).all():
        raise WorkbenchError(f"coeffs: expected finite coefficients, not all zero, got {coeffs!r}")
    if not np.iscomplexobj(c):
        c = c.astype(float)
    full = c.copy()
    # trailing zeros: roots at 0 exactly
    nz = full.size - (stop - first)
    c = c[: c.size - nz] if nz else c
    exact: list[complex] = [0j] * nz
    for z0 in np.atleast_1d(np.asarray(known, dtype=complex)).ravel():
        if c.size <= 1:
            raise WorkbenchError(f"known: more known roots than the degree {full.size - 1}")
        c = _deflate(c, complex(z0))
        exact.append(complex(z0))
    return full, c, exact


def _finish(full: np.ndarray, c: np.ndarray, exact: Sequence[complex], computed: np.ndarray,
            rtol: float) -> Roots:
    """The :class:`Roots` of ``full`` from its exact roots and the computed roots of ``c``."""
    computed = computed.astype(complex)
    # entries keyed by (value, known): equal values of the same kind are one entry (dict
    # key equality is ==, insertion order is first occurrence)
    entries: dict[tuple[complex, bool], int] = {}
    for z in exact:
        entries[(z, True)] = entries.get((z, True), 0) + 1
    groups = _merge_clusters(computed, c, rtol) if computed.size > 1 else None
    if groups is None:
        # no cluster (or at most one root): each computed root is its own mean
        means = _conjugate_clean(computed)
        sizes = [1] * computed.size
    else:
        # _conjugate_clean is elementwise: one call on all the refined means
        means = _conjugate_clean(np.array([_refine(c, np.array(g)) for g in groups],
                                          dtype=complex))
        sizes = [len(g) for g in groups]
    for z, m in zip(means.tolist(), sizes, strict=True):
        key = (complex(z), False)
        entries[key] = entries.get(key, 0) + m
    # a computed cluster that coincides with a known root (to the rounding of the mean) stays
    # a separate entry: only declared structure is called known.
    values = np.array([k[0] for k in entries], dtype=complex)
    return Roots(values=values, multiplicity=np.array(list(entries.values()), dtype=int),
                 known=np.array([k[1] for k in entries], dtype=bool), coeffs=full, tol=rtol)


def polynomial_roots(
    coeffs: Sequence[complex],
    known: Sequence[complex] = (),
    *,
    rtol: float = ROOT_BACKWARD_RTOL,
) -> Roots:
    """Roots of ``c_0 z^n + c_1 z^(n-1) + .. + c_n`` with known roots exact and clusters merged.

    Parameters
    ----------
    coeffs : sequence of float or complex
        Coefficients in descending powers (``numpy.roots`` convention), leading one
        non-zero after trimming leading zeros.
    known : sequence of complex
        Roots known from the structure (``1`` of the increment ``Delta``, ``e^(p Ts)``
        of a known pole, ...), one entry per occurrence; deflated exactly.
    rtol : float
        Backward tolerance of a cluster merge (:data:`ROOT_BACKWARD_RTOL`).

    Returns
    -------
    Roots

    Raises
    ------
    WorkbenchError
        Non-finite or empty coefficients, or a ``known`` root that is not a root.
    """
    return polynomial_roots_many([coeffs], [known], rtol=rtol)[0]


def polynomial_roots_many(
    polys: Sequence[Sequence[complex]],
    known: Sequence[Sequence[complex]] | None = None,
    *,
    rtol: float = ROOT_BACKWARD_RTOL,
) -> list[Roots]:
    """:func:`polynomial_roots` of each polynomial, the eigenproblems batched by size.

    The same values as one :func:`polynomial_roots` call per polynomial (the same
    companion matrices and LAPACK routine, :func:`_companion_roots`), at a fraction of
    the per-call overhead when many small polynomials are solved.

    Parameters
    ----------
    polys : sequence of coefficient sequences
        Each as ``coeffs`` of :func:`polynomial_roots`.
    known : sequence of sequences of complex, optional
        ``known`` of each polynomial (default: none).
    rtol : float

    Returns
    -------
    list of Roots
    """
    if known is None:
        known = [()] * len(polys)
    if len(known) != len(polys):
        raise WorkbenchError(f"known: expected one entry per polynomial ({len(polys)}), got "
                             f"{len(known)}")
    prepared = [_prepare(c, kn) for c, kn in zip(polys, known, strict=True)]
    computed = _companion_roots([c for _, c, _ in prepared])
    return [_finish(full, c, exact, np.asarray(w), rtol)
            for (full, c, exact), w in zip(prepared, computed, strict=True)]
