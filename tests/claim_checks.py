"""Checks every claim test module makes of its results (tests/test_claims_ch6.py, _ch8.py)."""

from __future__ import annotations


def check_verdicts(results: dict, expected: dict[str, str], *, seed: int, n_random: int) -> None:
    """Each claim's verdict is the expected one, and its evidence carries what that verdict
    promises: a counterexample for ``fails``, a correction for ``holds-with-correction``,
    none for ``holds`` / ``vacuous``, and no informative case for ``vacuous``."""
    for cid, verdict in expected.items():
        assert results[cid]["verdict"] == verdict, (cid, results[cid]["summary"])
        assert "\n" not in results[cid]["summary"]
        ev = results[cid]["evidence"]
        assert ev["seed"] == seed and ev["n_random"] == n_random
        if verdict == "fails":
            assert "counterexample" in ev
        if verdict == "holds-with-correction":
            assert ev["correction"]
        if verdict in ("holds", "vacuous"):
            assert "counterexample" not in ev
        if verdict == "vacuous":
            assert ev["vacuity"]["informative"] == 0 < ev["vacuity"]["cases"]
