"""Tests of workbench.app.parallel.map_tasks."""

from __future__ import annotations

import functools
import importlib.util

import pytest

from workbench.app.parallel import EXECUTORS, map_tasks
from workbench.base.errors import WorkbenchError

HAS_DASK = importlib.util.find_spec("dask") is not None


def square(x: int) -> int:
    """Module-level (picklable) task."""
    return x * x


def scaled(x: float, factor: float) -> float:
    """Task with a bound argument (via functools.partial)."""
    return x * factor


def fail_on_three(x: int) -> int:
    """Task raising for one item."""
    if x == 3:
        raise ValueError("three is not allowed")
    return x


def test_serial_and_process_agree_and_keep_order():
    items = list(range(17, -1, -1))
    serial = map_tasks(square, items)
    assert serial == [x * x for x in items]
    assert map_tasks(square, items, executor="process", jobs=2) == serial


def test_process_with_partial_and_generator():
    task = functools.partial(scaled, factor=0.5)
    assert map_tasks(task, (x for x in range(5)), executor="process", jobs=2) == [
        0.0, 0.5, 1.0, 1.5, 2.0
    ]


def test_empty_items():
    assert map_tasks(square, [], executor="serial") == []
    assert map_tasks(square, [], executor="process") == []


@pytest.mark.parametrize("executor", ["serial", "process"])
def test_exceptions_propagate(executor):
    with pytest.raises(ValueError, match="three"):
        map_tasks(fail_on_three, range(5), executor=executor, jobs=2)


@pytest.mark.parametrize("bad", ["threads", "", None, "Serial"])
def test_unknown_executor_raises(bad):
    with pytest.raises(WorkbenchError, match="executor"):
        map_tasks(square, [1], executor=bad)


@pytest.mark.parametrize("jobs", [0, -1, 1.5, True, "2"])
def test_bad_jobs_raise(jobs):
    with pytest.raises(WorkbenchError, match="jobs"):
        map_tasks(square, [1], executor="process", jobs=jobs)


def test_scheduler_needs_dask_executor():
    with pytest.raises(WorkbenchError, match="scheduler"):
        map_tasks(square, [1], executor="serial", scheduler="tcp://127.0.0.1:8786")


def test_executors_listed():
    assert EXECUTORS == ("serial", "process", "dask")


@pytest.mark.parametrize("items", [[1, 2], []])
def test_dask_missing_raises(items, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "dask.distributed", None)   # import fails: not installed
    with pytest.raises(WorkbenchError, match=r"pip install -e '\.\[dask\]'"):
        map_tasks(square, items, executor="dask")


def test_dask_local_cluster_agrees():
    """A real distributed.LocalCluster on loopback (installed with the dev extra)."""
    assert HAS_DASK, "dask[distributed] is part of the dev extra"
    assert map_tasks(square, range(6), executor="dask", jobs=2) == [x * x for x in range(6)]
    fn = functools.partial(scaled, factor=0.5)
    assert map_tasks(fn, [1.0, 2.0], executor="dask", jobs=2) == [0.5, 1.0]


def test_dask_scheduler_address_is_used():
    """--scheduler connects to an existing cluster instead of starting one."""
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None, host="127.0.0.1") as cluster:
        out = map_tasks(square, [1, 2, 3], executor="dask", scheduler=cluster.scheduler_address)
    assert out == [1, 4, 9]
