"""Test-suite configuration.

Hypothesis runs derandomized by default (the ``"workbench"`` profile), so that
``make test`` explores the same examples on every run and a CI run cannot fail on
a draw a local run never saw.  ``HYPOTHESIS_PROFILE=explore`` draws fresh
examples (with more of them) for a search by hand.
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("workbench", derandomize=True, deadline=None)
settings.register_profile("explore", derandomize=False, deadline=None, max_examples=500)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "workbench"))
