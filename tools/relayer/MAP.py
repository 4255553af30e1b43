"""The Step-0 map of issue 15 (plan /work/notes/REDESIGN.md sections 1, 2, 7): moves only.

Everything here is a NAME (a dotted module, or a module plus a top-level definition), never a
line number, so the map still applies after other branches have edited the modules.
``tools/relayer/relayer.py`` reads it.
"""

# New packages (dotted name -> docstring of the __init__.py the relayer creates).
PACKAGES: dict[str, str] = {
    "workbench.base": "Layer 0: errors, signals, spectra, affine splits, roots, quiet helpers.",
    "workbench.model": "Layer 1: plants, dual models, dead-time state maps.",
    "workbench.simulation": "Layer 5: closed-loop simulation of the unconstrained dual-model MPC.",
    "workbench.app": (
        "The application over the library: review, compare, report, cli, parallel, progress\n"
        "(PLANT.toml in, JSON / HTML / text out)."
    ),
    "studies.claims": (
        "The thesis's claims (lemmas, theorems, remarks) checked numerically: the framework with\n"
        "the chapter 5 claims, then chapters 6, 7 and 8."
    ),
}

# Whole-module moves (old dotted -> new dotted), done with ``git mv``.  A package moves with
# all its submodules; an entry for a submodule of a moved package is applied after it.
MODULES: dict[str, str] = {
    "workbench.errors": "workbench.base.errors",
    "workbench.roots": "workbench.base.roots",
    "workbench.quiet": "workbench.base.quiet",
    "workbench.plants": "workbench.model.plants",
    "workbench.dualmodel": "workbench.model.dualmodel",
    "workbench.simulate": "workbench.simulation.loop",
    "workbench.cli": "workbench.app.cli",
    "workbench.compare": "workbench.app.compare",
    "workbench.parallel": "workbench.app.parallel",
    "workbench.progress": "workbench.app.progress",
    "workbench.jsonify": "workbench.base.jsonify",
    "workbench.report": "workbench.app.report",
    "workbench.review": "workbench.app.review",
    "workbench.review.schema": "workbench.app.spec",
    "workbench.analysis.claims": "studies.claims.framework",
    "workbench.analysis.claims_ch6": "studies.claims.ch6",
    "workbench.analysis.claims_ch7": "studies.claims.ch7",
    "workbench.analysis.claims_ch8": "studies.claims.ch8",
}

# Globs over module names: a claims module another branch adds moves too (claims_ch4 -> ch4).
MODULE_PATTERNS: dict[str, str] = {
    "workbench.analysis.claims_*": "studies.claims.*",
}

# Definition moves, applied BEFORE the module moves, on the old module names:
# (source module, target module, names, renames, docstring of a newly created target).
# Each name is a top-level definition of the source (def, class, assignment); it takes its
# decorators, the comment block directly above it, the attribute docstring directly below
# it and any ``Name.attr = ...`` statement of it.  A moved definition that uses a top-level
# name of the source that is not moved too makes the relayer refuse.
DEFINITIONS: list[tuple[str, str, list[str], dict[str, str], str]] = [
    (
        "workbench.simulate",
        "workbench.base.signals",
        ["sequence"],
        {},
        "Signals: setpoint / disturbance sequences over a horizon.",
    ),
    (
        "workbench.analysis.poles",
        "workbench.base.spectra",
        [
            "_EPS",
            "DEFAULT_TOL",
            "MARGINAL_TOL",
            "JORDAN_RTOL",
            "CIRCLE_CLUSTER_RTOL",
            "EIG_CLUSTER_FACTOR",
            "EIG_CLUSTER_MAX",
            "_NAMES",
            "CirclePole",
            "Stability",
            "_fmt",
            "_nullities",
            "_circle_clusters",
            "classify",
            "refine_eigenvalues",
            "sort_poles",
            "verdict",
            "KrylovBasis",
            "_as_pair",
            "krylov_basis",
            "controllable_basis",
            "_LazyNaive",
            "PoleResult",
            "_dominant",
            "_multiset_minus",
            "minimal_poles",
            "_I",
            "_dgeev",
            "_geev_lwork",
            "_complex_eigvecs",
            "_eig_left_right",
            "eig_condition",
        ],
        {"_as_pair": "as_pair", "_multiset_minus": "multiset_minus"},
        "Spectra: eigenvalue tolerances, classification against the unit circle, sorting,\n"
        "verdicts, Krylov bases and the minimal (exact) pole sets of a realization.",
    ),
    (
        "workbench.analysis.loops",
        "workbench.base.affine",
        [
            "_multiset_minus",
            "SPLIT_ZERO",
            "_unit_columns",
            "_NORM_SLACK",
            "_unit_norm",
            "affine_split",
            "_DGEEV",
            "_eigvals",
            "_krylov_Q",
            "_frozen",
            "_thawed",
            "_krylov_Q_of",
            "AffineLoop",
        ],
        {"_eigvals": "eigvals_real"},
        "Affine matrix families A0 + k A1: the exact split and its eigen-analysis.",
    ),
    (
        "workbench.analysis.deadtime",
        "workbench.model.deadtime",
        ["state_map", "undelayed"],
        {},
        "Dead time of a dual model: the state map between delayed and undelayed models.",
    ),
]

# Text written verbatim (path -> content); an existing file is left alone.
FILES: dict[str, str] = {
    "workbench/__main__.py": (
        '"""``python -m workbench``: the command line (:func:`workbench.app.cli.main`)."""\n'
        "\n"
        "import sys\n"
        "\n"
        "from workbench.app.cli import main\n"
        "\n"
        'if __name__ == "__main__":\n'
        "    sys.exit(main())\n"
    ),
}

# Where references are rewritten (files and directories, relative to the repository root).
SCOPE: list[str] = [
    "workbench",
    "studies",
    "tests",
    "benchmarks",
    "examples",
    "docs",
    "tools",
    "README.md",
    "Makefile",
    "pyproject.toml",
    ".ci",
]
# Never touched (the relayer itself names the old modules).
EXCLUDE: list[str] = ["tools/relayer"]

# Modules under workbench/ load these by name (importlib), never by a static import.
DYNAMIC_PREFIXES: tuple[str, ...] = ("studies",)

# Regex rewrites applied (in every file of the scope) before the name rewrite.
TEXT_RULES: list[tuple[str, str]] = [
    # ``python -m workbench.cli`` -> ``python -m workbench`` (workbench/__main__.py)
    (r'(-m\s+|"-m",\s*")workbench\.cli(?![\w.])', r"\1workbench"),
]
