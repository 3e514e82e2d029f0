"""Dask ``distributed`` glue, imported only when a cluster is used."""

from __future__ import annotations

import os
import time

from distributed import Client, WorkerPlugin

from ..errors import MissingDependencyError, ParallelError  # noqa: F401
from . import shared as _shared

__all__ = ["connect", "run_task", "OneThreadBLAS"]


class OneThreadBLAS(WorkerPlugin):
    """Each worker process runs BLAS / OpenMP single-threaded, as the local pool's do."""

    name = "orient-opt-one-thread-blas"

    def setup(self, worker):
        from .executors import _limit_threads
        _limit_threads()


def connect(address: str, timeout: float) -> Client:
    """A client of the scheduler at ``address``, workers set to one BLAS thread."""
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ParallelError(f"cluster: cannot reach the Dask scheduler at {address!r}: {exc}") from None
    client.register_plugin(OneThreadBLAS(), name=OneThreadBLAS.name)
    return client


def run_task(fn, item, recipe=None):
    """A task on a cluster worker: the shared object built (once per worker) from its recipe."""
    t, w = time.thread_time(), time.monotonic()
    out = fn(_shared.adopt(recipe), item) if recipe is not None else fn(item)
    return out, os.getpid(), time.thread_time() - t, w, time.monotonic()
