"""Statuses and verdicts of selected studies and claims, as JSON on stdout.

Run in a subprocess by ``tests/test_reproducibility.py`` under different OpenBLAS
kernels (``OPENBLAS_CORETYPE``) and thread counts (``OPENBLAS_NUM_THREADS``)::

    python -m tests.repro_probe --studies ch4.table4_1,ch8.fractional \\
        --claims lemma5.1 --random 2 --seed 1997

The output also names the OpenBLAS core each of numpy's and scipy's bundled OpenBLAS
libraries actually selected, so a test can check that two runs used different kernels.
"""

from __future__ import annotations

import argparse
import ctypes
import glob
import json
import os
import sys
from typing import Any

#: ``(module, symbol)`` of the OpenBLAS core-name function of numpy's and scipy's wheels.
_CORENAME = (("numpy", "scipy_openblas_get_corename64_"),
             ("scipy", "scipy_openblas_get_corename"))


def openblas_cores() -> dict[str, str]:
    """The OpenBLAS kernel ("core") in use by numpy's and scipy's bundled libraries.

    Returns
    -------
    dict of str to str
        ``{"numpy": "SkylakeX", "scipy": "SkylakeX"}``; a library that is not a
        ``scipy-openblas`` wheel build (or lacks the symbol) is reported as
        ``"unknown"``.
    """
    import importlib

    out = {}
    for name, symbol in _CORENAME:
        mod = importlib.import_module(name)
        root = os.path.dirname(os.path.dirname(mod.__file__ or ""))
        core = "unknown"
        for path in sorted(glob.glob(os.path.join(root, f"{name}.libs", "libscipy_openblas*.so"))):
            fn = getattr(ctypes.CDLL(path), symbol, None)
            if fn is not None:
                fn.restype = ctypes.c_char_p
                core = fn().decode()
        out[name] = core
    return out


def statuses(studies: list[str], claims: list[str], n_random: int, seed: int) -> dict[str, Any]:
    """Item statuses of ``studies`` and verdicts of ``claims``, run serially in-process.

    Parameters
    ----------
    studies : list of str
        Study ids.
    claims : list of str
        Claim ids (none: no claims are run).
    n_random, seed : int
        Random systems per claim and their seed.

    Returns
    -------
    dict
        ``{"items": {id: status}, "claims": {id: verdict}, "errors": [...]}``.
    """
    from workbench.app.report.runner import run_study

    items: dict[str, str] = {}
    errors: list[str] = []
    for sid in studies:
        study = run_study(sid)
        if study.error:
            errors.append(f"{sid}: {study.error.strip().splitlines()[-1]}")
        items.update({it.id: it.status for it in study.items})
    verdicts: dict[str, str] = {}
    if claims:
        from studies.claims.framework import run_claims

        for res in run_claims(claims, n_random=n_random, seed=seed, executor="serial"):
            if res.error:
                errors.append(f"claim {res.id}: {res.error.strip().splitlines()[-1]}")
            verdicts[res.id] = res.verdict
    return {"items": items, "claims": verdicts, "errors": errors}


def main(argv: list[str] | None = None) -> int:
    """Command line: print the JSON document of :func:`statuses` plus the kernels."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--studies", default="")
    p.add_argument("--claims", default="")
    p.add_argument("--random", type=int, default=2)
    p.add_argument("--seed", type=int, default=1997)
    args = p.parse_args(argv)
    doc = statuses([s for s in args.studies.split(",") if s],
                   [c for c in args.claims.split(",") if c], args.random, args.seed)
    doc["openblas"] = openblas_cores()
    doc["env"] = {k: os.environ.get(k, "") for k in ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS")}
    json.dump(doc, sys.stdout, sort_keys=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
