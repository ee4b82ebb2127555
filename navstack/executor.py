"""Fan-out of independent tasks: in this process, a local process pool, or a Ray cluster.

Everything navstack runs many of (navigation benchmark tasks, collection jobs) goes through
:func:`fan_out`: ``fn(shared, item)`` for every item, results yielded as ``(index, result)``
as soon as each finishes, whatever the executor. The caller writes them, so what ends up on
disk does not depend on where or in which order tasks ran: each task carries its own seed
from the caller's seed tree.

- ``local`` (the default, no dependency beyond the standard library): ``workers == 1`` runs in
  this process; more is a ``spawn``-context process pool, each worker receiving ``shared``
  once (through the pool's initializer), not once per task. A worker that dies (killed, out
  of memory) breaks the pool: the pool is rebuilt and the unfinished tasks run again, each at
  most ``retries`` more times (a pool cannot tell which task's worker died, so every task
  in flight then counts the attempt). An exception raised by ``fn`` is a result, not a fault: it
  propagates at once.
- ``ray`` (the optional extra ``navstack[ray]``): tasks are Ray tasks with Ray's
  ``max_retries`` for worker deaths; ``shared`` is put in the object store once per batch
  and every worker reads it from there. ``address=None`` starts a local Ray instance with
  ``workers`` CPUs (0: all), ``"auto"`` joins a running cluster (``ray start --head``). At
  most ``workers`` tasks are in flight (0: as many as the cluster schedules).

``fn``, ``shared`` and the items must be picklable, and ``fn`` importable by the workers
(a module-level function of an installed package).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from navstack.errors import ConfigError, NavstackError

#: The executors :func:`fan_out` knows.
KINDS = ("local", "ray")


class ExecutorError(NavstackError):
    """A task could not be run (its workers kept dying), or the executor could not start."""


@dataclass(frozen=True)
class ExecutorSpec:
    """Where tasks run: ``kind`` 'local' or 'ray', ``workers`` (local: processes, 1 = this
    process; ray: tasks in flight, 0 = as many as the cluster takes), ``address`` (ray only:
    None = a local instance, 'auto' = a running cluster, or 'host:port'), and ``retries`` (how
    often a task whose worker died is run again)."""

    kind: str = "local"
    workers: int = 1
    address: str | None = None
    retries: int = 2

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError(f"--executor must be one of {', '.join(KINDS)}, got {self.kind!r}")
        lowest = 1 if self.kind == "local" else 0
        if isinstance(self.workers, bool) or not isinstance(self.workers, int):
            raise ConfigError(f"--workers must be an integer, got {self.workers!r}")
        if self.workers < lowest:
            raise ConfigError(f"--workers must be >= {lowest}, got {self.workers}")
        if self.address is not None and self.kind != "ray":
            raise ConfigError("--address is for --executor ray only")
        if isinstance(self.retries, bool) or not isinstance(self.retries, int) or self.retries < 0:
            raise ConfigError(f"retries must be an integer >= 0, got {self.retries!r}")


def add_executor_arguments(
    parser: argparse.ArgumentParser, *, workers: int, workers_help: str, executor_help: str
) -> None:
    """``--workers``, ``--executor`` and ``--address``, the same on every command that fans
    out; :func:`executor_from_args` reads them back."""
    parser.add_argument("--workers", type=int, default=workers, help=workers_help)
    parser.add_argument("--executor", choices=KINDS, default="local", help=executor_help)
    parser.add_argument(
        "--address",
        help="ray: the cluster to join ('auto' = a running one; default: start a local one)",
    )


def executor_from_args(args: argparse.Namespace) -> ExecutorSpec:
    """The :class:`ExecutorSpec` of :func:`add_executor_arguments`' options."""
    return ExecutorSpec(kind=args.executor, workers=args.workers, address=args.address)


def fan_out(
    fn: Callable[[Any, Any], Any],
    items: Iterable[Any],
    *,
    spec: ExecutorSpec = ExecutorSpec(),
    shared: Any = None,
) -> Iterator[tuple[int, Any]]:
    """Run ``fn(shared, item)`` for every item; yield ``(index, result)`` as each finishes."""
    items = list(items)
    if not items:
        return
    if spec.kind == "ray":
        yield from _ray(fn, items, spec, shared)
    elif spec.workers == 1 or len(items) == 1:
        for i, item in enumerate(items):
            yield i, fn(shared, item)
    else:
        yield from _pool(fn, items, spec, shared)


# -- local process pool -------------------------------------------------------------------------

_SHARED: Any = None


def _set_shared(shared: Any) -> None:
    global _SHARED
    _SHARED = shared


def _call(fn: Callable[[Any, Any], Any], item: Any) -> Any:
    return fn(_SHARED, item)


def _pool(fn, items: list, spec: ExecutorSpec, shared: Any) -> Iterator[tuple[int, Any]]:
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool
    from multiprocessing import get_context

    ctx = get_context("spawn")
    todo = list(range(len(items)))
    attempts = dict.fromkeys(todo, 0)
    while todo:
        pool = ProcessPoolExecutor(
            max_workers=min(spec.workers, len(todo)),
            mp_context=ctx,
            initializer=_set_shared,
            initargs=(shared,),
        )
        broken: list[int] = []
        try:
            pending = {pool.submit(_call, fn, items[i]): i for i in todo}
            for i in todo:
                attempts[i] += 1
            while pending:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    i = pending.pop(fut)
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        broken.append(i)
                        continue
                    yield i, result
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
        for i in sorted(broken):
            if attempts[i] > spec.retries:
                raise ExecutorError(
                    f"task {i}: a worker process died while it ran, {attempts[i]} times; giving up"
                )
        todo = sorted(broken)


# -- Ray ----------------------------------------------------------------------------------------


def _ray_call(fn: Callable[[Any, Any], Any], shared: Any, item: Any) -> Any:
    return fn(shared, item)


def _init_ray(spec: ExecutorSpec):
    try:
        import ray
    except ImportError:
        raise ExecutorError(
            "--executor ray needs Ray: pip install 'navstack[ray]' (on every machine of the "
            "cluster)"
        ) from None
    if not ray.is_initialized():
        kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if spec.address is None:
            if spec.workers > 0:
                kw["num_cpus"] = spec.workers
        else:
            kw["address"] = spec.address
        try:
            ray.init(**kw)
        except (ConnectionError, RuntimeError, ValueError) as e:
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ExecutorError(f"--address {spec.address}: cannot join Ray: {first}") from None
    return ray


def _ray(fn, items: list, spec: ExecutorSpec, shared: Any) -> Iterator[tuple[int, Any]]:
    ray = _init_ray(spec)
    remote = ray.remote(max_retries=spec.retries, retry_exceptions=False)(_ray_call)
    shared_ref = ray.put(shared)  # once per batch; each node fetches it once
    limit = spec.workers if spec.workers > 0 else math.inf
    queue = list(range(len(items)))
    pending: dict[Any, int] = {}
    try:
        while queue or pending:
            while queue and len(pending) < limit:
                i = queue.pop(0)
                pending[remote.remote(fn, shared_ref, items[i])] = i
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                i = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayTaskError as e:
                    raise e.as_instanceof_cause() from None
                except ray.exceptions.WorkerCrashedError:
                    raise ExecutorError(
                        f"task {i}: its Ray worker died {spec.retries + 1} times; giving up"
                    ) from None
                yield i, result
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)


__all__ = [
    "KINDS",
    "ExecutorError",
    "ExecutorSpec",
    "add_executor_arguments",
    "executor_from_args",
    "fan_out",
]
