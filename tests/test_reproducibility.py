"""The same statuses and verdicts on every machine (issue 13, items 2 and 4).

* The status rules that replace rounding-noise decisions: :func:`trend` with its tie
  tolerance and :meth:`Study.compare_artifact` (status judged on the exact value).
* The noise-prone studies and claims give identical statuses and verdicts under two
  OpenBLAS kernels (``OPENBLAS_CORETYPE``) and with 1 and 2 BLAS threads
  (``OPENBLAS_NUM_THREADS``): this test process (default kernel, 1 thread) against two
  subprocesses (the variables are read when OpenBLAS loads).
* A fresh run of every study reproduces every item status of the committed
  ``reports/results.json``: ``test_reproducibility_committed.py`` (a file of its own, so
  that ``--dist loadfile`` can run it beside this one; the study runs are shared through
  conftest ``study_runs``, each study once per session).  The claims' verdicts are
  compared at the committed ``n_random`` / ``seed`` by the ``repro``-marked test below
  (``make repro``, called by ``.ci/run``), since that costs about a minute of CPU.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from workbench.app.report.records import (
    TIE_RTOL,
    Study,
    strictly_decreasing,
    strictly_increasing,
    trend,
)

ROOT = Path(__file__).resolve().parent.parent
COMMITTED = ROOT / "reports" / "results.json"

#: Studies whose values include rounding noise of nilpotent blocks or exact ties.
NOISY_STUDIES = ("ch4.table4_1", "ch4.table4_2", "ch5.observers", "ch6.rootlocus",
                 "ch8.fractional")
#: Claims built on observer spectra / naive eigenvalues (cheap on the thesis's systems).
NOISY_CLAIMS = ("lemma5.1", "lemma5.2.dmc_deadbeat", "lemma8.1", "lemma8.1_ext")
#: Kernels tried after the default one: the first whose core differs from the default
#: (``Prescott`` loads OpenBLAS's oldest x86-64 kernel, present in every DYNAMIC_ARCH build).
OTHER_KERNELS = ("Prescott", "Nehalem", "Haswell")
#: The probe's default seed (``--seed``), used for the claims run in this process.
PROBE_SEED = 1997


# -- the rules -----------------------------------------------------------------------------


def test_trend_ties_are_ties():
    # the Fig. 6.8 values at lam = 0: M = 2 .. 5 all 1 up to rounding noise
    vals = [0.9999999999999949, 0.999999999999996, 0.9999999999999976, 0.9999999999999993,
            4.943537518979818]
    assert trend(vals) == [0, 0, 0, 1]
    assert not strictly_increasing(vals)
    assert not strictly_decreasing(vals[::-1])
    assert strictly_increasing([1.0, 1.0 + 2 * TIE_RTOL, 2.0])
    assert trend([1.0, 1.0 + 0.5 * TIE_RTOL]) == [0]
    assert trend([2.0, 1.0, np.nan, 0.0]) == [-1, 0, 0]
    assert trend([0.0, 1e-3], atol=1e-2) == [0]
    assert strictly_increasing([1.0]) and strictly_decreasing([])


def test_compare_artifact_is_judged_on_the_exact_value():
    study = Study("ch0.demo", "demo", "nowhere")
    # the naive value matches the print, the exact one does not: differs, reason kept
    it = study.compare_artifact("ch0.demo.naive", "0.2277", 0.22862, 0.0689)
    assert it.status == "differs"
    assert it.computed == pytest.approx(0.22862)
    assert it.note.startswith("numerical-artifact: artifact")
    assert "exact value 0.0689" in it.note
    # and the other way round: a noisy naive value beside an exact match
    it = study.compare_artifact("ch0.demo.naive2", "0.8008", 0.5, 0.80079, note="why")
    assert it.status == "match"
    assert it.note.endswith("; why")
    assert study.compare_artifact("ch0.demo.none", "1.0", 1.0, None).status == "differs"


# -- kernels and threads -------------------------------------------------------------------


def _probe(env_extra: dict[str, str], studies: tuple[str, ...], claims: tuple[str, ...],
           n_random: int) -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    env.update(env_extra, MPLBACKEND="Agg", PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "tests.repro_probe", "--studies", ",".join(studies),
           "--claims", ",".join(claims), "--random", str(n_random)]
    out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=900, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout)


@pytest.fixture(scope="module")
def variants(study_runs) -> dict[str, dict]:
    """The noise-prone studies and claims under three (kernel, threads) settings.

    ``default/<t>`` is this process (the default kernel, ``t`` =
    ``OPENBLAS_NUM_THREADS``, 1 under conftest): its study statuses are the session's
    shared runs (conftest ``study_runs``), its claims are run here.  Two subprocesses change
    one thing each, or two: ``default/<t'>`` the thread count (1 <-> 2), ``<other>/2``
    the kernel (and the thread count).  They run at the same time; the other kernel is
    the first of :data:`OTHER_KERNELS` whose core (reported by the probe itself) differs
    from this process's.  The claims run on the thesis's own systems (``n_random =
    0``: the naive observer spectra are the same; random systems add cost, not
    noise-prone cases).  The subprocesses start before this process runs its
    studies, so the three run side by side.
    """
    from tests.repro_probe import openblas_cores, statuses

    here = openblas_cores()["numpy"]
    if here == "unknown" or os.environ.get("OPENBLAS_CORETYPE"):
        pytest.skip(f"numpy's OpenBLAS does not report its kernel ({here!r}) or a kernel "
                    "is forced by OPENBLAS_CORETYPE")
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "")
    other_threads = "2" if threads == "1" else "1"

    def run_other(kernel: str) -> dict:
        return _probe({"OPENBLAS_CORETYPE": kernel, "OPENBLAS_NUM_THREADS": "2"},
                      NOISY_STUDIES, NOISY_CLAIMS, 0)

    with ThreadPoolExecutor(max_workers=2) as pool:
        thread_run = pool.submit(_probe, {"OPENBLAS_NUM_THREADS": other_threads},
                                 NOISY_STUDIES, NOISY_CLAIMS, 0)
        kernel_run = pool.submit(run_other, OTHER_KERNELS[0])
        ran = study_runs(list(NOISY_STUDIES))  # while the subprocesses run
        local = statuses([], list(NOISY_CLAIMS), 0, PROBE_SEED)
        runs = {f"default/{other_threads}": thread_run.result()}
        kernels = iter(OTHER_KERNELS)
        other = next(kernels)
        doc = kernel_run.result()
        while doc["openblas"]["numpy"] in (here, "unknown"):
            other = next(kernels, None)
            if other is None:
                pytest.skip(f"no OPENBLAS_CORETYPE of {OTHER_KERNELS} loads a core other "
                            f"than {here!r}")
            doc = run_other(other)
        runs[f"{other}/2"] = doc
    noisy = {it.id: it.status for st in ran for it in st.items}
    ref = {"items": noisy, "claims": local["claims"],
           "errors": [f"{st.id}: {st.error.strip().splitlines()[-1]}" for st in ran if st.error]
           + local["errors"], "openblas": {"numpy": here}}
    return {f"default/{threads or '?'}": ref, **runs}


def test_noisy_statuses_do_not_depend_on_kernel_or_threads(variants):
    cores = {name: doc["openblas"]["numpy"] for name, doc in variants.items()}
    assert len(set(cores.values())) == 2, cores  # two different kernels really ran
    assert len({name.split("/")[1] for name in variants}) == 2, list(variants)  # 1 and 2 threads
    ref_name = next(iter(variants))  # this process's run
    ref = variants[ref_name]
    noisy_ids = {i for doc in variants.values() if doc is not ref for i in doc["items"]}
    assert noisy_ids == set(ref["items"]), "the probes recorded other items than this run"
    for name, doc in variants.items():
        assert doc["errors"] == [], (name, doc["errors"])
        changed = {i: (ref["items"][i], s) for i, s in doc["items"].items()
                   if ref["items"].get(i) != s}
        assert changed == {}, f"{name} ({cores[name]}) vs {ref_name} ({cores[ref_name]})"
        assert doc["claims"] == ref["claims"], name
    assert set(ref["claims"]) == set(NOISY_CLAIMS)


def _committed() -> dict:
    if not COMMITTED.is_file():
        pytest.skip("no committed reports/results.json")
    return json.loads(COMMITTED.read_text(encoding="utf-8"))


@pytest.mark.repro
def test_fresh_claims_reproduce_the_committed_verdicts():
    """Every claim at the committed report's own ``n_random`` and ``seed`` (``make repro``)."""
    claims = _committed().get("claims") or []
    if not claims:
        pytest.skip("the committed report has no claims")
    from studies.claims.framework import run_claims

    by_setting: dict[tuple[int, int], list[str]] = {}
    for c in claims:
        key = (int(c["evidence"]["n_random"]), int(c["evidence"]["seed"]))
        by_setting.setdefault(key, []).append(c["id"])
    fresh = {}
    for (n_random, seed), ids in by_setting.items():
        jobs = min(2, os.cpu_count() or 1)
        for res in run_claims(ids, n_random=n_random, seed=seed, executor="process", jobs=jobs):
            assert res.error is None, res.error
            fresh[res.id] = res.verdict
    committed = {c["id"]: c["verdict"] for c in claims}
    assert fresh == committed
