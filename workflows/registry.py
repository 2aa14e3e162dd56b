"""Job registry: which module runs a scene's ``[run] job``.

A job module in ``workflows/jobs`` either defines ``SECTIONS``, ``REQUIRED``, ``run(ctx)`` and ``report(h5, rep)``
(one job named after the module, minus a ``_job`` suffix), or a dict ``JOBS = {name: (SECTIONS, REQUIRED, run,
report)}`` for several jobs.  An optional module function ``validate(scene)`` checks a resolved scene beyond its
schema (files exist, the grain-size distribution and the materials can be built); ``check`` and ``run`` both call
it before any output is written.  Modules are imported lazily so that a dry DEM scene never imports the FEM stack;
a job module that fails to import is an error naming the module and the cause (never a job silently missing).
"""
from __future__ import annotations

import importlib
import logging
import pkgutil
from dataclasses import dataclass
from typing import Callable, Sequence

from .schema import Section

log = logging.getLogger(__name__)

__all__ = ["Job", "JobImportError", "get_job", "job_names"]


@dataclass(frozen=True)
class Job:
    name: str
    sections: Sequence[Section]
    required: Sequence[str]
    run: Callable
    report: Callable
    module: str
    validate: Callable | None = None  # validate(resolved scene): raises SceneError / ValueError; None = schema only


class JobImportError(ImportError):
    """A job module that cannot be imported (a missing dependency or a broken module)."""


def _job_modules() -> list[str]:
    from . import jobs

    return sorted(m.name for m in pkgutil.iter_modules(jobs.__path__) if not m.name.startswith("_"))


def _import(modname: str):
    full = f"workflows.jobs.{modname}"
    try:
        return importlib.import_module(full)
    except ImportError as exc:
        ours = (exc.name or "").split(".")[0] in ("workflows", "grainscale", "continuum", "upscaling")
        missing = f" (module {exc.name!r} is missing: install it, e.g. `pip install {exc.name.split('.')[0]}`)" \
            if exc.name and not ours else ""
        raise JobImportError(f"job module {full} cannot be imported: {type(exc).__name__}: {exc}{missing}",
                             name=exc.name) from exc


def _jobs_of(modname: str) -> dict[str, Job]:
    mod = _import(modname)
    found: dict[str, Job] = {}
    validate = getattr(mod, "validate", None)
    if hasattr(mod, "JOBS"):
        for name, (sections, required, run, report) in mod.JOBS.items():
            found[name] = Job(name, tuple(sections), tuple(required), run, report, mod.__name__, validate)
    elif hasattr(mod, "run"):
        name = getattr(mod, "JOB_NAME", modname.removesuffix("_job"))
        found[name] = Job(name, tuple(mod.SECTIONS), tuple(getattr(mod, "REQUIRED", ())), mod.run,
                          getattr(mod, "report", lambda h5, rep: None), mod.__name__, validate)
    return found


def _all_jobs() -> dict[str, Job]:
    jobs: dict[str, Job] = {}
    for modname in _job_modules():
        jobs.update(_jobs_of(modname))  # a module that fails to import raises JobImportError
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
