"""Ensembles: run the same function over many parameter sets (seeds, sizes, regime sweeps).

``run_ensemble(fn, tasks)`` maps a picklable top-level function over a list of keyword dicts and returns the
results in task order.  By default it uses a local process pool (one worker per core); given a Dask scheduler
address (CLI ``--scheduler tcp://...``), or a ``dask.distributed.Client``, it submits the same tasks to that
cluster instead.  Both paths give identical results for deterministic tasks: each task carries its own seed.
"""
from __future__ import annotations

import logging
import os
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Callable, Iterable, Sequence

log = logging.getLogger(__name__)

__all__ = ["run_ensemble", "default_workers"]


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def _call(args):
    fn, kwargs = args
    return fn(**kwargs)


def run_ensemble(fn: Callable[..., Any], tasks: Sequence[dict], *, scheduler=None, workers: int | None = None,
                 progress: Callable[[Iterable], Iterable] | None = None) -> list:
    """``[fn(**t) for t in tasks]``, in parallel.

    scheduler: None (local process pool), a Dask scheduler address string, or a ``dask.distributed.Client``.
    workers: local pool size (default: one per core; 1 runs in this process, which is easiest to debug).
    progress: optional wrapper (e.g. ``ctx.progress``) around the iterator of completed results.
    """
    tasks = list(tasks)
    wrap = progress or (lambda it, **_: it)
    if scheduler is not None:
        from dask.distributed import Client, as_completed

        own = isinstance(scheduler, str)
        client = Client(scheduler) if own else scheduler
        try:
            futures = [client.submit(fn, **t, pure=False) for t in tasks]
            index = {f.key: i for i, f in enumerate(futures)}
            results: list = [None] * len(tasks)
            for fut in wrap(as_completed(futures), total=len(tasks), desc="ensemble (dask)"):
                results[index[fut.key]] = fut.result()
            return results
        finally:
            if own:
                client.close()
    workers = default_workers() if workers is None else workers
    if workers <= 1 or len(tasks) <= 1:
        return [fn(**t) for t in wrap(tasks, total=len(tasks), desc="ensemble")]
    with ProcessPoolExecutor(max_workers=min(workers, len(tasks))) as pool:
        return list(wrap(pool.map(_call, [(fn, t) for t in tasks]), total=len(tasks), desc="ensemble"))
