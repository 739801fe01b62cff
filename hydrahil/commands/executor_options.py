"""``--executor``, ``--workers``, ``--scheduler``: where ``study``, ``sweep`` and ``tune`` run their work."""
from __future__ import annotations

import argparse
from concurrent.futures import Executor
from contextlib import AbstractContextManager

from hydrahil.commands import common
from hydrahil.executors import DASK_INSTALL, EXECUTORS, open_executor
from hydrahil.run_spec import RANGES


def add_executor_arguments(parser: argparse.ArgumentParser, default: str = "process") -> None:
    """The three options; :func:`executor` reads them."""
    group = parser.add_argument_group("parallel runs")
    group.add_argument("--executor", default=default, choices=EXECUTORS,
                       help="process or thread pool on this machine, or a dask.distributed cluster "
                            f"(optional extra: {DASK_INSTALL}) (default: %(default)s)")
    group.add_argument("--workers", type=common.in_range("workers"), default=None, metavar="N",
                       help=f"workers of a local pool, {RANGES['workers'].text()} (default: one per CPU)")
    group.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="dask scheduler of --executor dask, e.g. tcp://host:8786")


def executor(args: argparse.Namespace) -> AbstractContextManager[Executor]:
    """Context manager: the executor the options ask for."""
    return open_executor(args.executor, args.workers, args.scheduler)
