"""Where parallel runs go: a process pool, a thread pool or a dask.distributed cluster.

Every kind is a :class:`concurrent.futures.Executor` (dask's through
``Client(address).get_executor()``), so studies, sweeps and gain searches submit work
the same way whichever runs it. dask is an optional extra: ``pip install "hydrahil[dask]"``.
"""
from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from contextlib import contextmanager
from typing import TYPE_CHECKING, TypeVar

from hydrahil.errors import ConfigError

if TYPE_CHECKING:
    from dask.distributed import Client

_Item = TypeVar("_Item")
_Result = TypeVar("_Result")

EXECUTORS = ("process", "thread", "dask")
#: How to install the dask extra.
DASK_INSTALL = 'pip install "hydrahil[dask]"'
#: Seconds to wait for a dask scheduler to answer.
CONNECT_TIMEOUT_S = 10.0


@contextmanager
def open_executor(kind: str = "process", workers: int | None = None,
                  scheduler: str | None = None) -> Iterator[Executor]:
    """An executor of ``kind`` for the duration of the block, shut down after it.

    Parameters
    ----------
    kind : {"process", "thread", "dask"}
        Pool on this machine, or the workers of the dask scheduler at ``scheduler``.
    workers : int, optional
        Workers of a local pool (default: one per CPU); a dask cluster has its own.
    scheduler : str, optional
        Address of the dask scheduler, e.g. ``tcp://host:8786`` (dask only, required there).
    """
    if kind not in EXECUTORS:
        raise ConfigError(f"executor must be one of {', '.join(EXECUTORS)}, got {kind!r}")
    if kind != "dask":
        if scheduler is not None:
            raise ConfigError("--scheduler is for --executor dask only")
        pool: Executor = (ProcessPoolExecutor if kind == "process" else ThreadPoolExecutor)(workers)
        try:
            yield pool
        finally:
            pool.shutdown()
        return
    if scheduler is None:
        raise ConfigError("--executor dask needs --scheduler ADDRESS (e.g. tcp://host:8786)")
    if workers is not None:
        raise ConfigError("--workers is for local pools; a dask cluster has the workers started on it")
    client = dask_client(scheduler)
    try:
        executor = client.get_executor()
        try:
            yield executor
        finally:
            executor.shutdown()
    finally:
        client.close()


def dask_client(scheduler: str) -> Client:
    """A ``dask.distributed.Client`` of the scheduler at ``scheduler`` (a :class:`ConfigError` when
    dask is missing or the scheduler does not answer within :data:`CONNECT_TIMEOUT_S`)."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise ConfigError(f"--executor dask needs dask.distributed, which is not installed: {DASK_INSTALL}") from None
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError(f"cannot reach the dask scheduler at {scheduler}: {exc}") from None


def map_counted(executor: Executor, fn: Callable[[_Item], _Result], items: Sequence[_Item],
                progress: Callable[[int], None] | None = None) -> list[_Result]:
    """``fn`` of every item through ``executor``, the results in the order of ``items``;
    ``progress(index)`` with the index of each item as it ends, whichever ends first, so a slow
    first item does not hold back the count of the others (as ``executor.map``'s ordered
    results would)."""
    futures = {executor.submit(fn, item): i for i, item in enumerate(items)}
    results: dict[int, _Result] = {}
    for future in as_completed(futures):
        results[futures[future]] = future.result()
        if progress is not None:
            progress(futures[future])
    return [results[i] for i in range(len(items))]
