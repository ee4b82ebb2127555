"""navstack.executor: the same results in this process, a local pool and on Ray; faults retried."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from navstack.errors import ConfigError
from navstack.executor import ExecutorError, ExecutorSpec, fan_out


def _square(shared, item):
    return (shared or 0) + item * item


def _fails(shared, item):
    if item == 2:
        raise ValueError("item 2 is bad")
    return item


def _dies_once(marks: str, item):
    """Kills its worker process the first time it runs item 1 (a marker file remembers)."""
    mark = Path(marks) / f"{item}.started"
    if item == 1 and not mark.exists():
        mark.write_text("x")
        os._exit(3)
    with (Path(marks) / f"{item}.done").open("a") as f:
        f.write("x")
    return item * 10


def _always_dies(shared, item):
    if item == 0:
        os._exit(3)
    return item


def _pid(shared, item):
    return os.getpid(), id(shared)


def test_results_are_the_same_in_this_process_and_a_local_pool() -> None:
    items = list(range(7))
    serial = dict(fan_out(_square, items, shared=5))
    pooled = dict(fan_out(_square, items, shared=5, spec=ExecutorSpec(workers=2)))
    assert serial == pooled == {i: 5 + i * i for i in items}


def test_shared_data_travels_once_per_local_worker() -> None:
    got = dict(fan_out(_pid, range(12), shared=list(range(1000)), spec=ExecutorSpec(workers=2)))
    by_pid: dict[int, set[int]] = {}
    for pid, ident in got.values():
        by_pid.setdefault(pid, set()).add(ident)
    # one copy per worker process: the same object for every task that worker ran
    assert all(len(ids) == 1 for ids in by_pid.values()) and len(by_pid) <= 2


def test_a_task_error_propagates_and_is_not_retried() -> None:
    with pytest.raises(ValueError, match="item 2 is bad"):
        list(fan_out(_fails, range(4), spec=ExecutorSpec(workers=2)))


def test_a_killed_local_worker_costs_its_task_a_retry_not_a_lost_or_twice_done_run(
    tmp_path: Path,
) -> None:
    got = list(fan_out(_dies_once, range(5), shared=str(tmp_path), spec=ExecutorSpec(workers=2)))
    assert sorted(i for i, _ in got) == [0, 1, 2, 3, 4]  # every task once
    assert dict(got) == {i: 10 * i for i in range(5)}
    assert (tmp_path / "1.started").exists()
    assert (tmp_path / "1.done").read_text() == "x"  # the retried task finished once


def test_a_task_whose_worker_keeps_dying_gives_up_with_a_clear_error() -> None:
    with pytest.raises(
        ExecutorError, match=r"task \d: a worker process died while it ran, 2 times"
    ):
        list(fan_out(_always_dies, range(3), spec=ExecutorSpec(workers=2, retries=1)))


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"kind": "slurm"}, "--executor must be one of local, ray"),
        ({"workers": 0}, "--workers must be >= 1"),
        ({"kind": "ray", "workers": -1}, "--workers must be >= 0"),
        ({"address": "auto"}, "--address is for --executor ray only"),
        ({"retries": -1}, "retries must be an integer >= 0"),
    ],
)
def test_bad_executor_settings_are_config_errors(kw, message) -> None:
    with pytest.raises(ConfigError, match=message):
        ExecutorSpec(**kw)


# -- Ray -------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ray_cluster():
    ray = pytest.importorskip("ray")
    from ray import cloudpickle

    # the workers cannot import this test module: send its functions by value
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()
    cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


def test_ray_gives_the_same_results_as_this_process(ray_cluster) -> None:
    items = list(range(7))
    assert dict(fan_out(_square, items, shared=5, spec=ExecutorSpec(kind="ray", workers=2))) == {
        i: 5 + i * i for i in items
    }


def test_a_task_error_on_ray_propagates_as_itself(ray_cluster) -> None:
    with pytest.raises(ValueError, match="item 2 is bad"):
        list(fan_out(_fails, range(4), spec=ExecutorSpec(kind="ray", workers=2)))


def test_a_killed_ray_worker_costs_its_task_a_retry(ray_cluster, tmp_path: Path) -> None:
    got = list(fan_out(_dies_once, range(4), shared=str(tmp_path), spec=ExecutorSpec(kind="ray")))
    assert dict(got) == {i: 10 * i for i in range(4)} and len(got) == 4
    assert (tmp_path / "1.done").read_text() == "x"
