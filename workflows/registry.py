"""Job registry: which module runs a scene's ``[run] job``.

A job module in ``workflows/jobs`` either defines ``SECTIONS``, ``REQUIRED``, ``run(ctx)`` and ``report(h5, rep)``
(one job named after the module, minus a ``_job`` suffix), or a dict ``JOBS = {name: (SECTIONS, REQUIRED, run,
report)}`` for several jobs.  Modules are imported lazily so that a dry DEM scene never imports the FEM stack.
"""
from __future__ import annotations

import importlib
import logging
import pkgutil
from dataclasses import dataclass
from typing import Callable, Sequence

from .schema import Section

log = logging.getLogger(__name__)

__all__ = ["Job", "get_job", "job_names"]


@dataclass(frozen=True)
class Job:
    name: str
    sections: Sequence[Section]
    required: Sequence[str]
    run: Callable
    report: Callable
    module: str


def _job_modules() -> list[str]:
    from . import jobs

    return sorted(m.name for m in pkgutil.iter_modules(jobs.__path__) if not m.name.startswith("_"))


def _jobs_of(modname: str) -> dict[str, Job]:
    mod = importlib.import_module(f"workflows.jobs.{modname}")
    found: dict[str, Job] = {}
    if hasattr(mod, "JOBS"):
        for name, (sections, required, run, report) in mod.JOBS.items():
            found[name] = Job(name, tuple(sections), tuple(required), run, report, mod.__name__)
    elif hasattr(mod, "run"):
        name = getattr(mod, "JOB_NAME", modname.removesuffix("_job"))
        found[name] = Job(name, tuple(mod.SECTIONS), tuple(getattr(mod, "REQUIRED", ())), mod.run,
                          getattr(mod, "report", lambda h5, rep: None), mod.__name__)
    return found


def _all_jobs() -> dict[str, Job]:
    jobs: dict[str, Job] = {}
    for modname in _job_modules():
        try:
            jobs.update(_jobs_of(modname))
        except ImportError as exc:  # a job whose optional dependency is missing is simply not offered
            log.warning("job module %s not available: %s", modname, exc)
    return jobs


_CACHE: dict[str, Job] | None = None


def get_job(name: str) -> Job:
    """The job called ``name``; a ValueError listing the known jobs otherwise."""
    global _CACHE
    # fast path: the module named after the job
    for modname in (f"{name.replace('-', '_')}_job", name.replace("-", "_")):
        if modname in _job_modules():
            found = _jobs_of(modname)
            if name in found:
                return found[name]
    if _CACHE is None:
        _CACHE = _all_jobs()
    if name not in _CACHE:
        from .schema import SceneError

        raise SceneError("[run] job", name, "one of " + ", ".join(repr(j) for j in sorted(_CACHE)))
    return _CACHE[name]


def job_names() -> list[str]:
    global _CACHE
    if _CACHE is None:
        _CACHE = _all_jobs()
    return sorted(_CACHE)
