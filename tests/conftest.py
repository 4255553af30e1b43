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


# -- CPU time per test (``pytest --cpu-durations=N``) ----------------------------------------
#
# ``--durations`` reports wall time, which on a loaded machine says more about the load than
# about the test.  ``--cpu-durations=N`` lists the N tests with the most CPU time (user + sys
# of the test process and of the subprocesses it waited for; setup, call and teardown summed,
# so a module fixture is charged to the first test that uses it) and the suite's total, per
# file as well: with ``--dist loadfile`` a file is the unit a worker runs.

import resource  # noqa: E402
import time  # noqa: E402

import pytest  # noqa: E402


def pytest_addoption(parser):
    parser.addoption("--cpu-durations", type=int, default=None, metavar="N",
                     help="list the N tests with the most CPU time (0: all) and the total")


def _cpu_seconds() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


_CPU_KEY = pytest.StashKey[dict]()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    if item.config.getoption("--cpu-durations") is None:
        return
    report = outcome.get_result()
    # the phase's CPU, measured by the pytest_runtest_{setup,call,teardown} wrappers below;
    # user_properties travel from an xdist worker to the controller with the report
    cpu = item.stash.get(_CPU_KEY, {}).get(report.when)
    if cpu is not None:
        report.user_properties.append(("cpu_s", cpu))


def _timed(item, when):
    if item.config.getoption("--cpu-durations") is None:
        yield
        return
    start = _cpu_seconds()
    yield
    item.stash.setdefault(_CPU_KEY, {})[when] = _cpu_seconds() - start


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item):
    yield from _timed(item, "setup")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item):
    yield from _timed(item, "call")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_teardown(item):
    yield from _timed(item, "teardown")


_CPU_BY_TEST: dict[str, float] = {}
_WALL_BY_TEST: dict[str, float] = {}


def pytest_runtest_logreport(report):
    for key, value in report.user_properties:
        if key == "cpu_s":
            _CPU_BY_TEST[report.nodeid] = _CPU_BY_TEST.get(report.nodeid, 0.0) + value
            _WALL_BY_TEST[report.nodeid] = (_WALL_BY_TEST.get(report.nodeid, 0.0)
                                            + report.duration)


def pytest_terminal_summary(terminalreporter, config):
    n = config.getoption("--cpu-durations")
    if n is None or not _CPU_BY_TEST or hasattr(config, "workerinput"):
        return
    tr = terminalreporter
    rows = sorted(_CPU_BY_TEST.items(), key=lambda kv: -kv[1])
    tr.write_sep("=", f"CPU time per test (top {n or len(rows)})")
    for nodeid, cpu in rows[: n or None]:
        tr.write_line(f"{cpu:8.2f}s cpu {_WALL_BY_TEST[nodeid]:8.2f}s wall  {nodeid}")
    files: dict[str, float] = {}
    for nodeid, cpu in rows:
        files[nodeid.split("::")[0]] = files.get(nodeid.split("::")[0], 0.0) + cpu
    tr.write_sep("-", "CPU time per file (top 15)")
    for path, cpu in sorted(files.items(), key=lambda kv: -kv[1])[:15]:
        tr.write_line(f"{cpu:8.2f}s cpu  {path}")
    tr.write_line(f"total: {sum(_CPU_BY_TEST.values()):.1f}s cpu, "
                  f"{sum(_WALL_BY_TEST.values()):.1f}s wall summed over {len(rows)} tests "
                  f"(at {time.strftime('%H:%M:%S')}, load {os.getloadavg()[0]:.1f})")


# -- every study run once per session, shared by the xdist workers ---------------------------


def _study_cache_dir(tmp_path_factory):
    base = tmp_path_factory.getbasetemp()
    # under xdist each worker's basetemp is <run root>/popen-gwN: the root is shared
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    path = root / "study-cache"
    path.mkdir(exist_ok=True)
    return path


@pytest.fixture(scope="session")
def study_runs(tmp_path_factory):
    """``run(ids) -> list[Study]``: each real study is run once per test session.

    Several test files pin the statuses of the same studies (ch3.*, ch4.*, ch2.cases,
    ch8.fractional) and ``test_reproducibility`` needs every study for the comparison
    with the committed report: run through this fixture, each study runs once in the
    whole session, in whichever xdist worker asks first (a per-study ``flock``; a
    worker skips studies another is running, runs the rest, then waits for those), and
    the others read its pickled :class:`~workbench.app.report.records.Study`.  Each call
    returns fresh copies, in the order asked.  Same code path as ``run_studies``
    (serial executor = :func:`run_study` per id, in this process).
    """
    import fcntl
    import pickle

    from workbench.app.report.runner import run_study, select_ids

    cache = _study_cache_dir(tmp_path_factory)

    def one(sid: str, block: bool):
        done = cache / f"{sid}.pkl"
        with open(cache / f"{sid}.lock", "w") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | (0 if block else fcntl.LOCK_NB))
            except BlockingIOError:
                return None  # another worker is running it
            if not done.exists():
                part = cache / f"{sid}.{os.getpid()}.part"
                part.write_bytes(pickle.dumps(run_study(sid, package="studies")))
                os.replace(part, done)
            return pickle.loads(done.read_bytes())

    def run(ids=None) -> list:
        selected = select_ids(ids, "studies")
        got = {sid: one(sid, block=False) for sid in selected}
        for sid in selected:
            if got[sid] is None:
                got[sid] = one(sid, block=True)
        return [got[sid] for sid in selected]

    return run
