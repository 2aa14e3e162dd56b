"""Ensembles: run the same function over many parameter sets (seeds, sizes, regime sweeps).

``run_ensemble(fn, tasks)`` maps a picklable top-level function over a list of keyword dicts and returns the
results in task order.  By default it uses a local process pool (one worker per core); given a Dask scheduler
address (CLI ``--scheduler tcp://...``), or a ``dask.distributed.Client``, it submits the same tasks to that
cluster instead.  Both paths give identical results for deterministic tasks: each task carries its own seed.

``run_two_phase(fn, first, ready, then)`` runs two dependent ensembles on one pool: the second phase's tasks,
``then(results of first[ready])``, are submitted as soon as those ``ready`` tasks are done, while the rest of the
first phase still runs (no worker idles at the end of the first phase).
"""
from __future__ import annotations

import contextlib
import logging
import os
from concurrent.futures import ProcessPoolExecutor, as_completed, wait
from typing import Any, Callable, Iterable, Sequence

log = logging.getLogger(__name__)

__all__ = ["run_ensemble", "run_two_phase", "default_workers"]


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
        from dask.distributed import as_completed as dask_completed

        with _dask_client(scheduler) as client:
            futures = [client.submit(fn, **t, pure=False) for t in tasks]
            index = {f.key: i for i, f in enumerate(futures)}
            results: list = [None] * len(tasks)
            for fut in wrap(dask_completed(futures), total=len(tasks), desc="ensemble (dask)"):
                results[index[fut.key]] = fut.result()
            return results
    workers = default_workers() if workers is None else workers
    if workers <= 1 or len(tasks) <= 1:
        return [fn(**t) for t in wrap(tasks, total=len(tasks), desc="ensemble")]
    with ProcessPoolExecutor(max_workers=min(workers, len(tasks))) as pool:
        return list(wrap(pool.map(_call, [(fn, t) for t in tasks]), total=len(tasks), desc="ensemble"))


def run_two_phase(fn: Callable[..., Any], first: Sequence[dict], ready: Sequence[int],
                  then: Callable[[list], Sequence[dict]], *, scheduler=None, workers: int | None = None,
                  progress: Callable[[Iterable], Iterable] | None = None,
                  on_first: Callable[[list], None] | None = None) -> tuple[list, list]:
    """``(r1, r2)`` with ``r1 = [fn(**t) for t in first]`` and ``r2 = [fn(**t) for t in then([r1[i] for i in
    ready])]``, both in task order; the second phase starts when its ``ready`` inputs are done.  ``on_first(r1)``
    is called once the whole first phase is done (e.g. to checkpoint it) while the second may still run.
    ``scheduler``, ``workers``, ``progress``: as :func:`run_ensemble`."""
    first = list(first)
    ready = sorted({int(i) for i in ready})
    if any(not 0 <= i < len(first) for i in ready):
        raise ValueError(f"run_two_phase: ready = {ready}: expected indices into the {len(first)} first tasks")
    wrap = progress or (lambda it, **_: it)
    workers = default_workers() if workers is None else workers
    if scheduler is None and workers <= 1:
        r1 = [fn(**t) for t in wrap(first, total=len(first), desc="ensemble")]
        if on_first is not None:
            on_first(r1)
        second = list(then([r1[i] for i in ready]))
        return r1, [fn(**t) for t in wrap(second, total=len(second), desc="ensemble")]
    if scheduler is not None:
        return _two_phase_dask(fn, first, ready, then, scheduler, wrap, on_first)
    with ProcessPoolExecutor(max_workers=workers) as pool:
        f1 = [pool.submit(_call, (fn, t)) for t in first]
        wait([f1[i] for i in ready])
        second = list(then([f1[i].result() for i in ready]))
        f2 = [pool.submit(_call, (fn, t)) for t in second]
        pending = set(f1)
        for fut in wrap(as_completed(f1 + f2), total=len(f1) + len(f2), desc="ensemble"):
            fut.result()                                  # raises a task's error as it completes
            pending.discard(fut)
            if on_first is not None and not pending:
                on_first([f.result() for f in f1])
                on_first = None
        return [f.result() for f in f1], [f.result() for f in f2]


@contextlib.contextmanager
def _dask_client(scheduler):
    """A ``dask.distributed.Client``: the one given, or one connected to the address given (closed after)."""
    from dask.distributed import Client

    if not isinstance(scheduler, str):
        yield scheduler
        return
    client = Client(scheduler)
    try:
        yield client
    finally:
        client.close()


def _two_phase_dask(fn, first, ready, then, scheduler, wrap, on_first):
    from dask.distributed import as_completed as dask_completed

    with _dask_client(scheduler) as client:
        f1 = [client.submit(fn, **t, pure=False) for t in first]
        second = list(then(client.gather([f1[i] for i in ready])))
        f2 = [client.submit(fn, **t, pure=False) for t in second]
        for _ in wrap(dask_completed(f1 + f2), total=len(f1) + len(f2), desc="ensemble (dask)"):
            pass
        r1 = client.gather(f1)
        if on_first is not None:
            on_first(r1)
        return r1, client.gather(f2)
