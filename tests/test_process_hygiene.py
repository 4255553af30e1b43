"""Process hygiene of the ``workbench`` command, with real signals on real subprocesses.

* SIGTERM / SIGINT to ``workbench report`` / ``verify`` ends every worker process
  within a few seconds (exit 143 / 130), with the process pool and with a dask
  ``LocalCluster``; SIGKILL of the parent still takes its pool workers with it (Linux).
* A SIGKILL at any moment of writing leaves the previous report intact (or the new
  one complete), and the next run cleans up what the killed one left.
* Two runs on the same ``--out`` at once take turns on the report's lock, and the
  second merges into what the first wrote: neither one's studies are lost.

The studies used here are written into ``tmp_path`` (they sleep, or record an env
tag), and the subprocesses replace the thesis claims by none, so that the tests
cost little CPU.  Everything lives in ``tmp_path``: safe under pytest-xdist.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FAKE = "tests.fake_studies"

#: ``workbench`` in a subprocess; thesis claims replaced by none (they are not tested here);
#: SIGINT handled by Python even when the parent shell started us with it ignored.
RUNNER = """
import os, signal, sys, time
signal.signal(signal.SIGINT, signal.default_int_handler)
import workbench.app.report as report
report.run_report_claims = lambda **kw: []
pause = os.environ.get("HYG_PAUSE")
if pause:
    import workbench.app.report.writer as writer
    marks = os.environ["HYG_MARKS"]
    def hold(name):
        open(os.path.join(marks, name), "w").close()
        end = time.monotonic() + 600
        while time.monotonic() < end and not os.path.exists(os.path.join(marks, "release")):
            time.sleep(0.05)
    if pause == "before-swap":
        real_swap = writer._swap_in
        def swap(tmp, out):
            hold("before-swap")
            return real_swap(tmp, out)
        writer._swap_in = swap
    elif pause == "after-exchange":
        real_ex = writer._exchange
        def ex(a, b):
            done = real_ex(a, b)
            hold("after-exchange")
            return done
        writer._exchange = ex
    elif pause == "between-renames":
        writer._exchange = lambda a, b: False
        real_rename = os.rename
        def rename(a, b):
            real_rename(a, b)
            if ".old-" in os.path.basename(str(b)):
                hold("between-renames")
        writer.os.rename = rename
    elif pause == "in-lock":
        real_load = writer.load_studies
        def load(root):
            hold("in-lock")
            return real_load(root)
        writer.load_studies = load
    elif pause == "lock-wait":
        real_locked = writer.locked
        def locked(out):
            open(os.path.join(marks, "lock-wait"), "w").close()
            return real_locked(out)
        writer.locked = locked
from workbench.app.cli import main
sys.exit(main(sys.argv[1:]))
"""

SLOW_STUDY = '''
import os, pathlib, time
ID = "slow.{name}"
TITLE = "Sleeps"
SOURCE = "nowhere"
def run(study):
    pathlib.Path(os.environ["HYG_MARKS"], f"{{os.getpid()}}.pid").write_text("")
    time.sleep(600)
    study.new("slow.{name}.x", 1.0)
'''

TAG_STUDY = '''
import os
ID = "tag.{name}"
TITLE = "Records its run's tag"
SOURCE = "nowhere"
def run(study):
    study.new("tag.{name}.run", os.environ.get("HYG_TAG", "initial"))
'''


def _env(tmp_path: Path, **extra: str) -> dict[str, str]:
    marks = tmp_path / "marks"
    marks.mkdir(exist_ok=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("HYG_", "WORKBENCH_"))}
    env.update(PYTHONPATH=str(ROOT), MPLBACKEND="Agg", HYG_MARKS=str(marks), **extra)
    return env


def _start(args: list[str], env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", RUNNER, *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _package(tmp_path: Path, template: str, names: list[str], pkg: str) -> Path:
    d = tmp_path / pkg
    d.mkdir()
    for n in names:
        (d / f"{pkg}_{n}.py").write_text(template.format(name=n))
    return d


def _wait_for(cond, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def _alive(pid: int) -> bool:
    """Running (a zombie nobody reaped has ended: it counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry))
    out, todo = set(), [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


def _marked_pids(tmp_path: Path) -> set[int]:
    return {int(p.stem) for p in (tmp_path / "marks").glob("*.pid")}


@pytest.fixture(autouse=True)
def _no_orphans_left(tmp_path):
    """Whatever a failing test leaves running (a sleeping study worker) is killed."""
    yield
    if (tmp_path / "marks").is_dir():
        for pid in _marked_pids(tmp_path):
            if _alive(pid):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)


pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="reads /proc; uses Linux signal semantics")


# ----------------------------------------------------------------------------------------
# signals end every worker
# ----------------------------------------------------------------------------------------


def _signal_report(tmp_path: Path, sig: int, executor: list[str], n_workers: int,
                   startup: float = 120.0) -> tuple[subprocess.Popen, set[int], set[int]]:
    pkg = _package(tmp_path, SLOW_STUDY, ["a", "b"], "slowpkg")
    proc = _start(["--studies-package", str(pkg), "report", "--out", str(tmp_path / "r"),
                   "--quiet", *executor], _env(tmp_path))
    try:
        _wait_for(lambda: len(_marked_pids(tmp_path)) >= n_workers or proc.poll() is not None,
                  startup, "the studies to start in their workers")
        assert proc.poll() is None, proc.communicate()
        workers = _marked_pids(tmp_path)
        tree = _descendants(proc.pid)
        assert workers <= tree and all(_alive(p) for p in workers)
        os.kill(proc.pid, sig)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc, workers, tree


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_to_report_ends_its_process_pool(tmp_path, sig, code):
    proc, workers, tree = _signal_report(tmp_path, sig, ["--executor", "process",
                                                         "--jobs", "2"], 2)
    _wait_for(lambda: not any(_alive(p) for p in tree), 10, f"workers {tree} to end")
    err = proc.stderr.read().decode()
    assert proc.returncode == code, err
    assert "Traceback" not in err and "Exception in thread" not in err
    assert not (tmp_path / "r").exists()


def test_sigkill_of_report_takes_its_pool_workers_along(tmp_path):
    """PR_SET_PDEATHSIG: the kernel ends the workers when their parent dies."""
    proc, workers, tree = _signal_report(tmp_path, signal.SIGKILL,
                                         ["--executor", "process", "--jobs", "2"], 2)
    assert proc.returncode == -signal.SIGKILL
    _wait_for(lambda: not any(_alive(p) for p in workers), 10, f"workers {workers} to end")


def test_sigterm_to_report_closes_the_dask_cluster(tmp_path):
    pytest.importorskip("dask.distributed")
    proc, workers, tree = _signal_report(tmp_path, signal.SIGTERM,
                                         ["--executor", "dask", "--jobs", "1"], 1, 180)
    _wait_for(lambda: not any(_alive(p) for p in tree), 15, f"dask processes {tree} to end")
    assert proc.returncode == 143, proc.stderr.read().decode()


def test_sigterm_to_verify_ends_its_process_pool(tmp_path):
    """The real ``workbench verify`` (real claims): TERM as soon as its pool is working."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "workbench", "verify", "--random", "400", "--jobs", "2",
         "--quiet"], cwd=ROOT, env=_env(tmp_path), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE)
    try:
        _wait_for(lambda: len(_descendants(proc.pid) - {_tracker(proc.pid)}) >= 2
                  or proc.poll() is not None, 180, "verify's pool workers")
        assert proc.poll() is None, proc.communicate()
        tree = _descendants(proc.pid)
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    _wait_for(lambda: not any(_alive(p) for p in tree), 10, f"workers {tree} to end")
    err = proc.stderr.read().decode()
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1] == "workbench: terminated (signal 15)", err


def _tracker(pid: int) -> int | None:
    """multiprocessing's resource tracker among ``pid``'s children (not a pool worker)."""
    for c in _descendants(pid):
        try:
            if b"resource_tracker" in Path(f"/proc/{c}/cmdline").read_bytes():
                return c
        except OSError:
            pass
    return None


# ----------------------------------------------------------------------------------------
# SIGKILL while writing; concurrent runs
# ----------------------------------------------------------------------------------------


def _snapshot(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file()}


def _first_report(tmp_path: Path) -> tuple[Path, Path, dict[str, bytes]]:
    pkg = _package(tmp_path, TAG_STUDY, ["a", "b", "c"], "tagpkg")
    out = tmp_path / "reports"
    done = subprocess.run([sys.executable, "-c", RUNNER, "--studies-package", str(pkg),
                           "report", "--out", str(out), "--quiet"], cwd=ROOT,
                          env=_env(tmp_path), capture_output=True, timeout=300)
    assert done.returncode == 0, done.stderr.decode()
    return pkg, out, _snapshot(out)


def _tags(out: Path) -> dict[str, str]:
    doc = json.loads((out / "results.json").read_text())
    return {s["id"]: s["items"][0]["computed"] for s in doc["studies"]}


def _debris(tmp_path: Path) -> list[str]:
    return sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".reports."))


@pytest.mark.parametrize("pause", ["before-swap", "after-exchange", "between-renames"])
def test_sigkill_while_writing_keeps_a_whole_report(tmp_path, pause):
    pkg, out, before = _first_report(tmp_path)
    proc = _start(["--studies-package", str(pkg), "report", "--only", "tag.b", "--out",
                   str(out), "--quiet"], _env(tmp_path, HYG_PAUSE=pause, HYG_TAG="second"))
    try:
        _wait_for(lambda: (tmp_path / "marks" / pause).exists() or proc.poll() is not None,
                  120, f"the writer to reach {pause}")
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    if pause == "before-swap":
        assert _snapshot(out) == before               # untouched, byte for byte
    elif pause == "after-exchange":                  # the new report, complete
        assert _tags(out) == {"tag.a": "initial", "tag.b": "second", "tag.c": "initial"}
    else:                                            # out moved away: the next run restores it
        assert not out.exists() and _debris(tmp_path)
    assert _debris(tmp_path)                          # what the killed run left ...
    again = subprocess.run([sys.executable, "-c", RUNNER, "--studies-package", str(pkg),
                            "report", "--only", "tag.c", "--out", str(out), "--quiet"],
                           cwd=ROOT, env=_env(tmp_path, HYG_TAG="third"),
                           capture_output=True, timeout=300)
    assert again.returncode == 0, again.stderr.decode()
    assert _debris(tmp_path) == []                    # ... is cleaned up by the next run
    expect_b = "initial" if pause != "after-exchange" else "second"
    assert _tags(out) == {"tag.a": "initial", "tag.b": expect_b, "tag.c": "third"}


def test_concurrent_runs_on_one_out_both_keep_their_studies(tmp_path):
    """The second run waits on the lock while the first writes, then merges into it."""
    pkg, out, _ = _first_report(tmp_path)
    marks = tmp_path / "marks"
    first = _start(["--studies-package", str(pkg), "report", "--only", "tag.a", "--out",
                    str(out), "--quiet"], _env(tmp_path, HYG_PAUSE="in-lock", HYG_TAG="A"))
    second = None
    try:
        _wait_for(lambda: (marks / "in-lock").exists() or first.poll() is not None,
                  120, "the first run to hold the lock")
        assert first.poll() is None, first.communicate()
        second = _start(["--studies-package", str(pkg), "report", "--only", "tag.b", "--out",
                         str(out), "--quiet"], _env(tmp_path, HYG_PAUSE="lock-wait",
                                                    HYG_TAG="B"))
        _wait_for(lambda: (marks / "lock-wait").exists() or second.poll() is not None,
                  120, "the second run to ask for the lock")
        time.sleep(1.0)
        assert second.poll() is None and first.poll() is None   # the second one waits
        (marks / "release").write_text("")
        assert first.wait(timeout=120) == 0, first.stderr.read().decode()
        assert second.wait(timeout=120) == 0, second.stderr.read().decode()
    finally:
        for p in (first, second):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
    assert _tags(out) == {"tag.a": "A", "tag.b": "B", "tag.c": "initial"}
    assert _debris(tmp_path) == []


#: ``workbench review`` in a subprocess; marks the moment the real review starts.
REVIEW_RUNNER = """
import os, signal, sys
signal.signal(signal.SIGINT, signal.default_int_handler)
import workbench.app.review as review
real = review.review_file
def marked(*a, **kw):
    open(os.path.join(os.environ["HYG_MARKS"], "review-started"), "w").close()
    return real(*a, **kw)
review.review_file = marked
from workbench.app.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_to_review_ends_it_promptly(tmp_path, sig, code):
    """``workbench review`` starts no worker processes: a signal during the real review
    (examples/compare.toml: its constrained analysis and switched-loop certificate are
    about ten seconds of work, the Wood-Berry review became too quick to be caught in
    it) ends it within seconds with the signal's exit code, no traceback, and nothing
    left running under it."""
    env = _env(tmp_path)
    proc = subprocess.Popen([sys.executable, "-c", REVIEW_RUNNER, "review",
                             str(ROOT / "examples" / "compare.toml"), "--out",
                             str(tmp_path / "rev")], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        _wait_for(lambda: (tmp_path / "marks" / "review-started").exists()
                  or proc.poll() is not None, 120, "the review to start")
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.5)   # inside the review's numerics, not at its first line
        assert proc.poll() is None, proc.communicate()
        tree = _descendants(proc.pid)
        t0 = time.monotonic()
        os.kill(proc.pid, sig)
        proc.wait(timeout=15)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    _wait_for(lambda: not any(_alive(p) for p in tree), 10, f"children {tree} to end")
    err = proc.stderr.read().decode()
    assert proc.returncode == code, err
    assert took < 10, f"review took {took:.1f} s to end after the signal"
    assert "Traceback" not in err, err
    assert not (tmp_path / "rev" / "review.json").exists()


def _masking_list(swallow: bool):
    """A ``workbench list`` that receives SIGTERM inside a call which masks the handler's
    exception, as a SWIG wrapper does (CasADi: NotImplementedError) or as a library that
    counts an exception as a failed step does (swallowed)."""
    def run(args):
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)                  # the handler runs here and raises
        except BaseException as exc:         # noqa: BLE001 -- the masking under test
            if not swallow:
                raise NotImplementedError("Wrong number or type of arguments") from exc
        return 0
    return run


@pytest.mark.parametrize("swallow", [False, True])
def test_a_masked_sigterm_still_exits_143(monkeypatch, capsys, swallow):
    """The exit code comes from the signal that arrived, not from the exception (or the
    return) that reaches ``main``."""
    from workbench.app import cli

    monkeypatch.setattr(cli, "cmd_list", _masking_list(swallow))
    assert cli.main(["list"]) == 128 + signal.SIGTERM
    assert capsys.readouterr().err.strip().splitlines()[-1] == \
        "workbench: terminated (signal 15)"
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL   # handlers restored
