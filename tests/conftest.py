"""Test-suite configuration.

Hypothesis runs derandomized by default (the ``"workbench"`` profile), so that
``make test`` explores the same examples on every run and a CI run cannot fail on
a draw a local run never saw.  ``HYPOTHESIS_PROFILE=explore`` draws fresh
examples (with more of them) for a search by hand.
"""

from __future__ import annotations

import os

# One BLAS thread per test process (set before numpy is first imported: OpenBLAS reads it
# at load).  ``make test`` runs one xdist worker per core; OpenBLAS's own threads on top
# of that oversubscribe the cores and spin-wait: the Wood-Berry margin test took 41 s of
# CPU with the default threads and 7 s with one.  This is speed only -- no status depends
# on the thread count (test_reproducibility runs its subprocesses at 1 and 2 threads, and
# sets the variables itself).  Export OPENBLAS_NUM_THREADS to override.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from hypothesis import settings  # noqa: E402

settings.register_profile("workbench", derandomize=True, deadline=None)
settings.register_profile("explore", derandomize=False, deadline=None, max_examples=500)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "workbench"))
