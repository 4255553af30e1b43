"""Run independent tasks serially, in local processes, or on a dask cluster.

:func:`map_tasks` is the one entry point: ``map_tasks(fn, items, executor=...)``
returns ``[fn(x) for x in items]`` in the order of ``items`` whatever the executor.

* ``"serial"``: in this process, one after the other.
* ``"process"``: a :class:`concurrent.futures.ProcessPoolExecutor` with ``jobs``
  workers (default ``os.cpu_count()``); ``fn`` and the items must be picklable
  (top-level functions, ``functools.partial`` of them).
* ``"dask"``: ``dask.distributed`` (optional extra ``pip install -e '.[dask]'``);
  connects to ``scheduler`` (an address such as ``tcp://host:8786``) when given,
  else starts a ``LocalCluster`` of ``jobs`` worker processes for the call.

An exception raised by ``fn`` propagates to the caller (the first one, in item
order, for the pools).

No worker outlives the call.  Process-pool workers ignore SIGINT (the caller
handles Ctrl-C), reset SIGTERM to its default and, on Linux, are asked by the
kernel (``PR_SET_PDEATHSIG``) to end when the calling process dies, even by
SIGKILL.  When the call is left by any exception (a task's, ``KeyboardInterrupt``,
or the one :mod:`workbench.app.cli` raises on SIGTERM) the workers still running are
terminated (then killed after :data:`KILL_AFTER_S`) before it propagates; a
``LocalCluster`` is closed on every exit path.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import TypeVar

from workbench.app.progress import Progress
from workbench.base.errors import WorkbenchError

__all__ = ["EXECUTORS", "map_tasks", "check_executor"]

T = TypeVar("T")
R = TypeVar("R")

#: Executors understood by :func:`map_tasks`.
EXECUTORS: tuple[str, ...] = ("serial", "process", "dask")

DASK_MISSING = "executor 'dask' needs the optional extra: pip install -e '.[dask]'"

#: Seconds a terminated pool worker gets to exit before it is killed.
KILL_AFTER_S = 2.0

#: Seconds to wait for an ended pool's manager thread before it is forgotten anyway.
MANAGER_JOIN_S = 10.0

#: Seconds between wake-ups of the calling thread while it waits for the pool.  A signal
#: that the kernel delivers to another thread of the process (the pool's manager or queue
#: feeder thread) only sets CPython's flag: its Python handler (the CLI's SIGTERM unwind)
#: runs when the main thread next executes bytecode, which a wait without timeout on a
#: long task never does (``workbench verify`` then ignored a SIGTERM).  Only when the
#: handler runs depends on this; no result does.
WAKE_S = 0.2

_PR_SET_PDEATHSIG = 1


def check_executor(
    executor: str = "serial", jobs: int | None = None, scheduler: str | None = None
) -> None:
    """Validate the executor arguments of :func:`map_tasks`.

    Parameters
    ----------
    executor : str
        One of :data:`EXECUTORS`.
    jobs : int or None
        Number of workers, at least 1.
    scheduler : str or None
        Dask scheduler address; only with ``executor="dask"``.

    Raises
    ------
    WorkbenchError
        Naming the offending argument.
    """
    if executor not in EXECUTORS:
        raise WorkbenchError(f"executor must be one of {', '.join(EXECUTORS)}; got {executor!r}")
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise WorkbenchError(f"jobs must be a positive integer; got {jobs!r}")
    if scheduler is not None:
        if executor != "dask":
            raise WorkbenchError(
                f"scheduler is only used with executor 'dask' (executor is {executor!r})"
            )
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise WorkbenchError(f"scheduler must be an address like tcp://host:8786; "
                                 f"got {scheduler!r}")


def _default_jobs(jobs: int | None, n_items: int) -> int:
    n = jobs if jobs is not None else (os.cpu_count() or 1)
    return max(1, min(n, n_items))


def _worker_init(parent_pid: int | None) -> None:
    """Initializer of every pool worker: die with the parent, leave Ctrl-C to it.

    ``parent_pid`` is the caller's pid when the workers are forked from it (else
    ``None``: under forkserver / spawn the kernel parent is another process).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)   # not a handler inherited by fork
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM))
    if parent_pid is not None and os.getppid() != parent_pid:
        os._exit(1)   # the parent died before the request took effect


def _end_pool(pool: ProcessPoolExecutor) -> None:
    """Terminate (then kill) the pool's workers; the pool marks what is left broken.

    The futures are not cancelled here: the pool's manager thread fails every
    pending one with ``BrokenProcessPool`` when it sees the workers gone (cancelling
    them first makes it raise ``InvalidStateError`` in that thread on Python 3.11).
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)   # shutdown() forgets it
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(KILL_AFTER_S)
            if p.is_alive():
                p.kill()
                p.join(KILL_AFTER_S)
    with contextlib.suppress(Exception):
        pool.shutdown(wait=False, cancel_futures=True)
    # let the manager thread see the broken pool and close its wakeup pipe, then forget
    # it: concurrent.futures' atexit hook (_python_exit) writes to every registered
    # wakeup pipe without the pool's lock, so a manager still closing its pipe at that
    # moment (a slow manager under load outlived a short join) made the write fail with
    # "OSError: Bad file descriptor" after the CLI's last line.  A manager of an ended
    # pool needs no wakeup (it exits by itself on the broken pool); interpreter shutdown
    # still joins it as a non-daemon thread.  (The manager is read before shutdown(),
    # which sets the pool's reference to None: reading it after, as this code once did,
    # never removed the registration.)
    if manager is not None:
        with contextlib.suppress(Exception):
            manager.join(MANAGER_JOIN_S)
        with contextlib.suppress(Exception):
            import concurrent.futures.process as _cfp

            _cfp._threads_wakeups.pop(manager, None)


def _map_process(fn: Callable[[T], R], work: list[T], jobs: int | None,
                 tick: Callable[..., None]) -> list[R]:
    method = (multiprocessing.get_start_method(allow_none=True)
              or multiprocessing.get_all_start_methods()[0])   # the default, not fixed here
    forked = method == "fork"
    pool = ProcessPoolExecutor(max_workers=_default_jobs(jobs, len(work)),
                               initializer=_worker_init,
                               initargs=(os.getpid() if forked else None,))
    futures = []
    try:
        futures = [pool.submit(fn, x) for x in work]
        pending = set(futures)
        while pending:   # not a bare as_completed(): see WAKE_S
            done, pending = wait(pending, timeout=WAKE_S, return_when=FIRST_COMPLETED)
            for f in done:
                if f.exception() is None:
                    tick()
        return [f.result() for f in futures]   # first exception in item order
    except BaseException:
        if not (futures and all(f.done() for f in futures)):
            _end_pool(pool)   # interrupted (signal, Ctrl-C) while workers still run
        raise
    finally:
        pool.shutdown(wait=True)


def _map_dask(
    fn: Callable[[T], R], items: list[T], jobs: int | None, scheduler: str | None,
    tick: Callable[..., None],
) -> list[R]:
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:
        raise WorkbenchError(DASK_MISSING) from exc
    cluster = client = None
    try:
        if scheduler is not None:
            client = Client(scheduler)
        else:
            cluster = LocalCluster(
                n_workers=_default_jobs(jobs, len(items)),
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            )
            client = Client(cluster)
        from dask.distributed import as_completed as dask_completed

        futures = client.map(fn, items, pure=False)
        for f in dask_completed(futures):
            if f.status == "finished":
                tick()
        return list(client.gather(futures))
    finally:   # every exit path, SIGTERM (as raised by workbench.app.cli) included
        try:
            if client is not None:
                client.close()
        finally:
            if cluster is not None:
                cluster.close()


def map_tasks(
    fn: Callable[[T], R],
    items: Iterable[T],
    executor: str = "serial",
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: Progress | None = None,
) -> list[R]:
    """Apply ``fn`` to every item and return the results in item order.

    Parameters
    ----------
    fn : callable
        Function of one argument.  For ``"process"`` and ``"dask"`` it must be
        picklable (a module-level function or a ``functools.partial`` of one).
    items : iterable
        Arguments, one per task.
    executor : {"serial", "process", "dask"}
        Where the tasks run (see the module docstring).
    jobs : int, optional
        Number of worker processes (``"process"``, local ``"dask"``); default
        ``os.cpu_count()``, never more than the number of items.
    scheduler : str, optional
        Address of a running dask scheduler (``executor="dask"`` only).
    progress : Progress, optional
        Advanced by one as each task finishes (in completion order).

    Returns
    -------
    list
        ``[fn(x) for x in items]``.

    Raises
    ------
    WorkbenchError
        Unknown executor, invalid ``jobs`` / ``scheduler``, or dask requested but
        not installed.
    """
    check_executor(executor, jobs, scheduler)
    work = list(items)
    tick = progress.advance if progress is not None else (lambda n=1, note="": None)
    if executor == "serial":
        out = []
        for x in work:
            out.append(fn(x))
            tick()
        return out
    if executor == "process":
        if not work:
            return []
        return _map_process(fn, work, jobs, tick)
    if not work:
        try:
            import dask.distributed  # noqa: F401
        except ImportError as exc:
            raise WorkbenchError(DASK_MISSING) from exc
        return []
    return _map_dask(fn, work, jobs, scheduler, tick)
