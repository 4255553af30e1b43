"""The ``workbench`` command (DESIGN.md, "CLI").

::

    workbench report  [--out reports] [--only ID[,ID..]] [--executor serial|process|dask]
                      [--scheduler ADDRESS] [--jobs N] [--quiet]
    workbench study   ID [--json] [--out DIR]
    workbench review  PLANT.toml [--out DIR] [--json] [--verbose] [--quiet]
    workbench compare PLANT.toml [--out DIR] [--json] [--quiet]
    workbench verify  [--random N] [--seed S] [--only ID[,ID..]] [--json]
    workbench list    [--json]

Exit codes: 0 the job was done (a thesis claim that ``verify`` finds false is a
finding); 1 the tool could not finish it (a study or a claim check raised, a
solver or worker failed; one line ``workbench: failed: <Type>: <message>`` on
stderr); 2 bad input (``workbench: error: <message>``, no traceback); 130 on
SIGINT, 143 on SIGTERM (129 on SIGHUP) after every worker process has ended; 141
when stdout's reader went away (``workbench list | head -1``), silently.  With
``--json`` exactly one JSON document is printed on stdout and nothing else
(output the studies or solvers print is sent to stderr).

``workbench compare`` runs the MPC-QP and the MPC-LP of one PLANT.toml in closed
loop (:mod:`workbench.app.compare`); ``--out DIR`` writes ``DIR/compare.json`` and a
self-contained ``DIR/compare.html``.  An unstable or infeasible design is a
finding (exit 0); a step whose solver returned no usable point (status
``failed``) makes the exit code 1 after the document is printed / written.

``--only`` accepts ids and shell-style patterns (``--only 'ch4.*'``); with it,
``workbench report`` updates the studies it names inside the existing report (the
others are kept, index and summary rebuilt over all).  A failed ``workbench report``
never replaces the existing report directory; two at once on the same ``--out``
take turns (a lock beside it) and the second merges into what the first wrote.
Runtimes go to ``runtimes.json`` in the report, which its ``.gitignore`` leaves out
of git.

Environment
-----------
WORKBENCH_STUDIES_PACKAGE
    Package (dotted name, e.g. ``tests.fake_studies``) or directory scanned for
    studies instead of ``studies``.  The hidden option ``--studies-package`` (before
    the command) does the same.
WORKBENCH_TRACEBACK
    When set to ``1``, failures (exit 1) also print the full traceback on stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import os
import signal
import sys
import tempfile
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from workbench.app import build
from workbench.base import __version__
from workbench.base.errors import WorkbenchError

__all__ = ["main", "build_parser"]

PROG = "workbench"


class _UsageError(Exception):
    """argparse found bad command-line input."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise _UsageError(f"{message} (see '{self.prog} --help')")


class _Failed(Exception):
    """The command could not finish; the message is printed as is (exit 1)."""


def _nonnegative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return value


# defaults of ``workbench verify`` (studies.claims.framework.DEFAULT_RANDOM / DEFAULT_SEED;
# repeated here so that building the parser does not import the numerical code)
VERIFY_RANDOM = 40
VERIFY_SEED = 1997


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``workbench`` command."""

    parser = _Parser(prog=PROG, description="DMPC Workbench: Qi's Dual-Model Predictive "
                     "Control (1997) as checkable software.")
    parser.add_argument("--version", action="version", version=f"workbench {__version__}")
    parser.add_argument("--studies-package", default=None, help=argparse.SUPPRESS)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("report", help="run the thesis studies and write the report directory")
    p.add_argument("--out", default="reports", help="report directory (default: reports)")
    p.add_argument("--only", default=None, metavar="ID[,ID..]",
                   help="comma-separated study ids or patterns (default: all studies)")
    _executor_options(p, "studies and claims", "serial")
    p.add_argument("--quiet", action="store_true",
                   help="no per-study lines and no progress bar on stderr")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("study", help="run one study and print its results")
    p.add_argument("id", metavar="ID", help="study id (see 'workbench list')")
    p.add_argument("--json", action="store_true", help="print the study's results.json entry")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="also save the study's figures/ and tables/ into DIR")
    p.set_defaults(func=cmd_study)

    p = sub.add_parser("review", help="review a design described by a PLANT.toml file")
    p.epilog = FORMATS_HELP.format(name="review")
    p.add_argument("path", metavar="PLANT.toml",
                   help="plant / model / controller description (docs/PLANT.md; '-': stdin)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="also write DIR/review.json and DIR/review.html")
    p.add_argument("--json", action="store_true", help="print the review as JSON")
    p.add_argument("--verbose", action="store_true",
                   help="after the verdict, checklist and summary, print every field")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=cmd_review)

    p = sub.add_parser("compare", help="MPC-QP vs MPC-LP in closed loop on a PLANT.toml design")
    p.epilog = FORMATS_HELP.format(name="compare")
    p.add_argument("path", metavar="PLANT.toml",
                   help="plant / model / controller / constraints (docs/PLANT.md; '-': stdin)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="also write DIR/compare.json and DIR/compare.html")
    p.add_argument("--json", action="store_true", help="print the comparison as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("verify", help="check the thesis's claims (lemmas, equations) "
                       "numerically")
    p.add_argument("--random", type=_nonnegative_int, default=VERIFY_RANDOM, metavar="N",
                   help=f"seeded random systems per claim besides the thesis's own "
                        f"(default: {VERIFY_RANDOM})")
    p.add_argument("--seed", type=_nonnegative_int, default=VERIFY_SEED, metavar="S",
                   help=f"seed of the random systems (default: {VERIFY_SEED})")
    p.add_argument("--only", default=None, metavar="ID[,ID..]",
                   help="comma-separated claim ids or patterns (default: all claims)")
    p.add_argument("--json", action="store_true",
                   help='print {"claims": [...]} with the full evidence as JSON')
    _executor_options(p, "claims and chunks of their random systems", "process")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=cmd_verify)

    p = sub.add_parser("list", help="list the studies and their ids")
    p.add_argument("--json", action="store_true", help="print the list as JSON")
    p.set_defaults(func=cmd_list)

    # -- regions (issue 16): the explicit law on the critical regions explored as a graph
    p = sub.add_parser("regions", help="explore the critical regions of a PLANT.toml design's "
                                       "MPC-QP and write the explicit law (regions.json)")
    p.add_argument("plant", metavar="PLANT.toml")
    p.add_argument("--out", required=True, metavar="DIR", help="directory for regions.json")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    _executor_options(p, "batches of region LPs", "serial")
    p.set_defaults(func=cmd_regions)
    return parser


# ----------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------


def _err(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


@contextlib.contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    """Send everything written to stdout (Python and C level) to stderr meanwhile."""
    sys.stdout.flush()
    saved_fd = None
    try:
        saved_fd = os.dup(1)
        os.dup2(2, 1)
    except OSError:
        saved_fd = None
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        with contextlib.suppress(Exception):
            sys.stderr.flush()
        if saved_fd is not None:
            os.dup2(saved_fd, 1)
            os.close(saved_fd)


def _package(args: argparse.Namespace) -> str:
    from workbench.app.report.registry import resolve_package

    return resolve_package(args.studies_package)


def _print_json(doc: Any) -> None:
    from workbench.base.jsonify import to_json

    text = json.dumps(to_json(doc), indent=2, allow_nan=False, ensure_ascii=False)
    sys.stdout.write(text + "\n")
    sys.stdout.flush()


FORMATS_HELP = ("PLANT.toml reference (every table and key, defaults, units, the P / "
                "dead-time convention, examples per plant kind): docs/PLANT.md; JSON "
                "Schemas of the outputs: docs/schemas/{name}.schema.json.  '-' reads the "
                "document from standard input.")
"""The epilog of ``review --help`` / ``compare --help`` (where the formats are)."""


def _plant_source(arg: str) -> str:
    """The PLANT.toml argument checked before any work (a path must be a regular file;
    '-' is stdin): the name messages and pages use.  Reading and validation are
    :func:`workbench.app.spec.load_spec`, inside ``review_file`` / ``compare_file``,
    the path of the Python API too."""
    from workbench.app.spec import check_source

    return check_source(arg)


def _check_out_dir(arg: str, beside: bool = False) -> Path:
    """Check before any work that ``--out`` can be written (exit 2 naming it if not).

    Nothing is created: a scratch directory is made and removed in the nearest
    existing ancestor of the directory (for ``beside``: of its parent, where the
    report's temporary copy is built), which must be a writable directory.
    """
    out = Path(arg)
    if out.exists() and not out.is_dir():
        raise WorkbenchError(f"--out: {arg} exists and is not a directory")
    where = out.absolute().parent if beside else out.absolute()
    while not where.exists() and where != where.parent:
        where = where.parent
    try:
        if not where.is_dir():
            raise NotADirectoryError(20, "Not a directory", str(where))
        os.rmdir(tempfile.mkdtemp(prefix=".workbench-probe-", dir=where))
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise WorkbenchError(f"--out: cannot write {arg} ({reason}: "
                             f"{exc.filename or where})") from None
    return out


def _first_line(text: str) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1].strip() if lines else "error"


# ----------------------------------------------------------------------------------------
# commands
# ----------------------------------------------------------------------------------------


def cmd_list(args: argparse.Namespace) -> int:
    """``workbench list``: one line per study, ``ID  TITLE  (SOURCE)``."""
    from workbench.app.report.registry import discover

    pkg = _package(args)
    registry = discover(pkg)
    rows = [(sid, m.TITLE, m.SOURCE) for sid, m in registry.items()]
    if args.json:
        _print_json([{"id": i, "title": t, "source": s} for i, t, s in rows])
        return 0
    if not rows:
        _err(f"no studies registered in {pkg!r}")
        return 0
    width = max(len(r[0]) for r in rows)
    for sid, title, source in rows:
        print(f"{sid.ljust(width)}  {title}  ({source})")
    return 0


def _summary_line(study: Any) -> str:
    if study.error:
        return f"{study.id}: FAILED after {study.runtime_s:.2f} s: {_first_line(study.error)}"
    counts = ", ".join(f"{n} {s}" for s, n in study.counts().items() if n) or "no items"
    return f"{study.id}: {counts} ({study.runtime_s:.2f} s)"


def cmd_report(args: argparse.Namespace) -> int:
    """``workbench report``: run studies, write the report directory atomically."""
    from workbench.app.parallel import check_executor
    from workbench.app.report import (
        ReportError,
        duplicate_item_ids,
        run_report_claims,
        run_studies,
        write_report,
    )

    ids = None
    if args.only is not None:
        ids = [s.strip() for s in args.only.split(",") if s.strip()]
        if not ids:
            raise WorkbenchError("--only: expected one or more study ids separated by commas")
    if args.scheduler is not None and args.executor != "dask":
        raise WorkbenchError("--scheduler is only used with --executor dask")
    check_executor(args.executor, args.jobs, args.scheduler)
    _check_out_dir(args.out, beside=True)
    if ids is not None and Path(args.out).is_dir():
        from workbench.app.report.stored import load_studies

        load_studies(args.out)   # --only merges into it: refuse now if it cannot be read
    pkg = _package(args)
    with _stdout_to_stderr():
        results = run_studies(ids, executor=args.executor, jobs=args.jobs,
                              scheduler=args.scheduler, package=pkg, quiet=args.quiet)
    failed = [st for st in results if st.error]
    for st in results:
        if st.error or not args.quiet:
            _err(_summary_line(st))
    out = Path(args.out)
    if failed:
        for st in failed:
            _err(f"--- traceback of study {st.id} ---\n{st.error.rstrip()}")
        names = ", ".join(st.id for st in failed)
        raise _Failed(f"study {names} raised; {out} was not replaced")
    dups = duplicate_item_ids(results)
    if dups:
        raise _Failed("duplicate item ids across studies: " + "; ".join(dups)
                      + f"; {out} was not replaced")
    if not results:
        _err(f"no studies registered in {pkg!r}; writing an empty report")
    with _stdout_to_stderr():
        claims = run_report_claims(executor=args.executor, jobs=args.jobs,
                                   scheduler=args.scheduler)
    raised = [c for c in claims if c.error]
    if raised:
        for c in raised:
            _err(f"--- traceback of claim {c.id} ---\n{c.error.rstrip()}")
        names = ", ".join(c.id for c in raised)
        raise _Failed(f"claim check {names} raised; {out} was not replaced")
    if not args.quiet:
        _err("claims: " + ", ".join(f"{c.id} {c.verdict}" for c in claims))
    try:
        path = write_report(results, out, claims=claims, merge=ids is not None)
    except ReportError as exc:
        raise _Failed(f"{exc}; {out} was not replaced") from exc
    if not args.quiet:
        n = sum(len(st.items) for st in results)
        kept = " (the report's other studies kept)" if ids is not None else ""
        _err(f"wrote {len(results)} studies, {n} items{kept}")
    print(path)
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    """``workbench study ID``: run one study, print a table (or its results.json entry)."""
    from workbench.app.report import render_text, run_study
    from workbench.app.report.registry import get

    pkg = _package(args)
    get(args.id, pkg)  # unknown id -> WorkbenchError before anything runs
    if args.out is not None:
        _check_out_dir(args.out)
    with _stdout_to_stderr():
        study = run_study(args.id, package=pkg)
    if study.error:
        _err(study.error.rstrip())
        raise _Failed(f"study {study.id} raised: {_first_line(study.error)}")
    if args.out is not None:
        out = Path(args.out)
        for rel, data in study.artifacts.items():
            dest = out / rel
            dest.parent.mkdir(parents=True, exist_ok=True)
            dest.write_bytes(data)
        if study.artifacts:
            _err(f"saved {len(study.artifacts)} files under {out}")
    elif study.artifacts and not args.json:
        _err(f"({len(study.artifacts)} figure/table files not saved; use --out DIR to keep them)")
    if args.json:
        _print_json(study.to_dict())
    else:
        sys.stdout.write(render_text(study))
    return 0


def _executor_options(p: argparse.ArgumentParser, what: str, default: str) -> None:
    """``--executor``, ``--scheduler``, ``--jobs`` (workbench.app.parallel)."""
    p.add_argument("--executor", default=default, choices=("serial", "process", "dask"),
                   help=f"where the {what} run (default: {default}; results are identical)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="dask scheduler address (with --executor dask)")
    p.add_argument("--jobs", type=_positive_int, default=None, metavar="N",
                   help="number of worker processes (default: CPU count)")


def cmd_verify(args: argparse.Namespace) -> int:
    """``workbench verify``: check the registered thesis claims, print a table or JSON.

    A claim found false (verdict ``fails``) is a finding: exit 0.  A check that
    raised makes the exit code 1 (the other claims are still printed, the raised
    one with its ``error``).
    """
    _studies_claims_framework = importlib.import_module("studies.claims.framework")
    run_claims = _studies_claims_framework.run_claims
    from workbench.app.report import claim_dicts, render_claims_text

    ids = None
    if args.only is not None:
        ids = [s.strip() for s in args.only.split(",") if s.strip()]
        if not ids:
            raise WorkbenchError("--only: expected one or more claim ids separated by commas")
    _studies_claims_framework = importlib.import_module("studies.claims.framework")
    count_tasks = _studies_claims_framework.count_tasks
    from workbench.app.parallel import check_executor
    from workbench.app.progress import Progress

    if args.scheduler is not None and args.executor != "dask":
        raise WorkbenchError("--scheduler is only used with --executor dask")
    check_executor(args.executor, args.jobs, args.scheduler)
    with _stdout_to_stderr():
        total = count_tasks(ids, args.random)
        with Progress(total, "claims", quiet=args.quiet or args.json) as bar:
            results = run_claims(ids, n_random=args.random, seed=args.seed,
                                 executor=args.executor, jobs=args.jobs,
                                 scheduler=args.scheduler, progress=bar)
    if args.json:
        _print_json({"claims": claim_dicts(results)})
    else:
        sys.stdout.write(render_claims_text(results))
        sys.stdout.flush()
    raised = [c for c in results if c.error]
    if raised:
        for c in raised:
            _err(f"--- traceback of claim {c.id} ---\n{c.error.rstrip()}")
        raise _Failed("claim check " + ", ".join(c.id for c in raised) + " raised: "
                      + _first_line(raised[0].error))
    return 0


def render_review(doc: dict[str, Any], verbose: bool = False) -> str:
    """The text review (:func:`workbench.app.review.text.render_review`)."""
    from workbench.app.review.text import render_review as _render

    return _render(doc, verbose=verbose)


def cmd_review(args: argparse.Namespace) -> int:
    """``workbench review PLANT.toml``: analyse a user's design (``workbench.app.review``)."""
    from workbench.app.report import write_text_atomic
    from workbench.base.jsonify import to_json

    source = _plant_source(args.path)
    if args.out is not None:
        _check_out_dir(args.out)
    from workbench.app.progress import Progress
    from workbench.app.review import REVIEW_STAGES, review_file

    with _stdout_to_stderr(), Progress(REVIEW_STAGES, "review", delay=1.0,
                                       quiet=args.quiet or args.json) as bar:
        bar.stage("model and controller")
        result = review_file(args.path, progress=bar)
    doc = to_json(result)
    text = json.dumps(doc, indent=2, allow_nan=False, ensure_ascii=False)
    if args.out is not None:
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise WorkbenchError(f"--out: {out} exists and is not a directory")
        from workbench.app.report.review_page import render_review_html

        with _stdout_to_stderr():
            page = render_review_html({"source": source, **doc})
        dest = write_text_atomic(out / "review.json", text + "\n")
        _err(f"wrote {dest}")
        dest = write_text_atomic(out / "review.html", page)
        _err(f"wrote {dest}")
    if args.json:
        sys.stdout.write(text + "\n")
    else:
        sys.stdout.write(render_review(doc, verbose=args.verbose))
    sys.stdout.flush()
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """``workbench compare PLANT.toml``: MPC-QP vs MPC-LP (:mod:`workbench.app.compare`).

    Exit 0 when both loops ran (infeasible steps and unstable verdicts are findings);
    1 when a solver returned no usable point at some step (status ``"failed"``: the
    document is still printed / written, and stderr names the steps) or could not
    be built; 2 for bad input.
    """
    from workbench.app.report import write_text_atomic
    from workbench.base.jsonify import to_json

    _plant_source(args.path)
    out = _check_out_dir(args.out) if args.out is not None else None
    from workbench.app.compare import COMPARE_STAGES, compare_file, failed_steps
    from workbench.app.progress import Progress
    from workbench.app.report.compare_page import render_compare_html, render_compare_text

    with _stdout_to_stderr(), Progress(COMPARE_STAGES, "compare", delay=1.0,
                                       quiet=args.quiet or args.json) as bar:
        bar.stage("model and problems")
        result = compare_file(args.path, progress=bar)
        doc = to_json(result)
        text = json.dumps(doc, indent=2, allow_nan=False, ensure_ascii=False)
        page = render_compare_html(doc) if out is not None else None
    if out is not None:
        dest_html = write_text_atomic(out / "compare.html", page)
        dest_json = write_text_atomic(out / "compare.json", text + "\n")
        _err(f"wrote {dest_json} and {dest_html}")
    if args.json:
        sys.stdout.write(text + "\n")
    else:
        sys.stdout.write(render_compare_text(doc))
    sys.stdout.flush()
    failed = {k: v for k, v in failed_steps(doc).items() if v}
    if failed:
        raise _Failed("solver returned no usable point (status 'failed', input held) at "
                      + "; ".join(f"{k.upper()} steps {v[:10]}{' ...' if len(v) > 10 else ''}"
                                  for k, v in failed.items()))
    return 0


# ----------------------------------------------------------------------------------------
# entry point
# ----------------------------------------------------------------------------------------


class Terminated(BaseException):
    """SIGTERM (or SIGHUP) arrived: unwinds like ``KeyboardInterrupt`` so that every
    ``finally`` runs (worker pools are ended, a dask ``LocalCluster`` is closed)."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"signal {signum}")
        self.signum = signum


_UNWIND_SIGNALS = (signal.SIGTERM, signal.SIGHUP)

#: Signals that arrived inside :func:`_signals_unwind`.  The exception a handler raises
#: can be masked on its way up -- a SWIG wrapper (CasADi) turns it into
#: ``NotImplementedError``, a library may catch it as a failed step -- so the exit code
#: is taken from here, not from whichever exception reaches :func:`main`.
_RECEIVED: list[int] = []


def _raise_terminated(signum: int, frame: Any) -> None:
    # one graceful attempt: a second signal ends the process at once (the pool
    # workers still end with it, see workbench.app.parallel)
    _RECEIVED.append(signum)
    signal.signal(signum, signal.SIG_DFL)
    raise Terminated(signum)


def _raise_interrupt(signum: int, frame: Any) -> None:
    _RECEIVED.append(signum)
    raise KeyboardInterrupt


@contextlib.contextmanager
def _signals_unwind() -> Iterator[None]:
    """Turn SIGTERM / SIGHUP into :class:`Terminated` meanwhile (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _RECEIVED.clear()
    saved = {sig: signal.signal(sig, _raise_terminated) for sig in _UNWIND_SIGNALS
             if signal.getsignal(sig) is not signal.SIG_IGN}   # nohup stays nohup
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:   # Ctrl-C as usual,
        saved[signal.SIGINT] = signal.signal(signal.SIGINT, _raise_interrupt)  # recorded
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)


def _stdout_gone() -> int:
    """stdout's reader went away (``workbench list | head -1``): exit quietly."""
    with contextlib.suppress(OSError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())   # the interpreter's final flush is harmless
        os.close(devnull)
    return 128 + signal.SIGPIPE


def cmd_regions(args: argparse.Namespace) -> int:
    """``workbench regions PLANT.toml --out DIR``: explore the regions, write regions.json."""
    from functools import partial

    from workbench.app.parallel import check_executor, map_tasks

    if args.scheduler is not None and args.executor != "dask":
        raise WorkbenchError("--scheduler is only used with --executor dask")
    check_executor(args.executor, args.jobs, args.scheduler)
    run = partial(map_tasks, executor=args.executor, jobs=args.jobs, scheduler=args.scheduler)
    with _stdout_to_stderr():
        law, summary = explicit_from_file(args.plant, map=run)
        path = law.save(args.out)
    summary = {**summary, "file": str(path)}
    if args.json:
        _print_json(summary)
    else:
        n = summary["counts"]
        print(f"{summary['status']}: {summary['regions']} regions ({summary['sets']} active "
              f"sets, {summary['tested']} tested): {n['stable']} stable, {n['marginal']} "
              f"marginal, {n['unstable']} unstable -> {path}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``workbench`` command.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit code: 0 done, 1 could not finish, 2 bad input.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(list(argv) if argv is not None else None)
    except _UsageError as exc:
        _err(f"{PROG}: error: {exc}")
        return 2
    except SystemExit as exc:  # --help / --version
        return exc.code if isinstance(exc.code, int) else 0
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        with _signals_unwind():
            code = int(args.func(args))
        return _signalled() if _RECEIVED else code
    except BrokenPipeError:
        return _signalled() if _RECEIVED else _stdout_gone()
    except Terminated as exc:
        _err(f"{PROG}: terminated (signal {exc.signum})")
        return 128 + exc.signum
    except Exception as exc:
        if _RECEIVED:     # the signal's exception was masked on its way up (_RECEIVED)
            return _signalled()
        return _failure(exc)
    except KeyboardInterrupt:
        _err(f"{PROG}: interrupted")
        return 130


def _signalled() -> int:
    """Exit code and message of the last signal in :data:`_RECEIVED`."""
    signum = _RECEIVED[-1]
    if signum == signal.SIGINT:
        _err(f"{PROG}: interrupted")
    else:
        _err(f"{PROG}: terminated (signal {signum})")
    return 128 + signum


def _failure(exc: Exception) -> int:
    """Exit code and one-line message of an exception that ended a command: 2 bad input
    (:class:`WorkbenchError`), 1 could not finish."""
    if isinstance(exc, WorkbenchError):
        _err(f"{PROG}: error: {_one_line(exc)}")
        return 2
    if isinstance(exc, _Failed):
        _err(f"{PROG}: failed: {_one_line(exc)}")
        return 1
    if os.environ.get("WORKBENCH_TRACEBACK") == "1":
        import traceback

        traceback.print_exception(exc, file=sys.stderr)
    _err(f"{PROG}: failed: {type(exc).__name__}: {_one_line(exc)}")
    return 1


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def explicit_from_file(path: str | os.PathLike, *, map=None) -> tuple:  # noqa: A002
    """(ExplicitMPC, summary) of a PLANT.toml design's MPC-QP and its explicit law.

    The design, model and hard rows are those of ``workbench review`` / ``compare``
    (``[controller]``, ``[model]``, ``[constraints]``).  Returns the law and the
    exploration's summary (:func:`workbench.analysis.regions.summarise`).
    """
    import numpy as np

    from workbench.analysis import constrained as cs
    from workbench.analysis import regions as rg
    from workbench.analysis.explicit import ExplicitMPC
    from workbench.app.build import build_controller, build_model
    from workbench.app.spec import load_toml, parse
    from workbench.base.jsonify import as_dict

    spec = parse(load_toml(path), str(path))
    if not spec.constraints:
        raise WorkbenchError(f"{path}: [constraints]: expected at least one bound (du, u or "
                             "y): without bounds there is one region, the unconstrained law")
    model = build_model(spec)
    ctrl = build_controller(spec, model)
    qp, _ = build.build_problems(spec, model, build.build_mpc_spec(spec, ctrl))
    rows = cs.constraint_set(qp)
    if rows is None:
        raise WorkbenchError(f"{path}: [constraints]: no finite bound")
    with np.errstate(all="ignore"):
        ex = rg.explore(ctrl, rows.cons, absent=rows.absent, map=map)
    return ExplicitMPC.from_exploration(ctrl, rows.cons, ex), as_dict(rg.summarise(ex, rows.cons))


if __name__ == "__main__":
    sys.exit(main())
