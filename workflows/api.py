"""Programmatic entry points: what the CLI calls, usable from scripts and tests.

``run_scene("terzaghi", "out/terzaghi", overrides={"continuum": {"ny": 20}})`` resolves the scene, validates it
(the schema, then the job's ``validate``: files, grain-size distribution, materials; the same as ``check_scene``),
and only then creates OUT, runs its job there, writes ``results.h5`` (atomically, ``status`` = complete at the
end), ``scene.resolved.json`` and, unless the scene says otherwise, the report.  ``resume=True`` continues a killed
run from its last checkpoint; a completed run is not resumed (rerun into it with ``force=True``).  An exception
out of the job carries ``exc.grain2biot_out`` (the output folder) so that callers can tell whether a checkpoint
was kept; when it is bad input (a ValueError) raised before the job wrote anything, the folder is removed if
this call created it.
"""
from __future__ import annotations

import datetime as _dt
import json
import logging
import shutil
import time
from pathlib import Path

from . import __version__
from .context import RunContext
from .registry import get_job
from .report import build_report
from .results import ResultsStore
from .scenes import apply_overrides, load_scene, resolve_scene, to_json
from .schema import SceneError

log = logging.getLogger(__name__)

__all__ = ["run_scene", "check_scene", "resolve"]


def resolve(scene=None, overrides=None) -> dict:
    """The resolved scene for a path, built-in name or None (the default scene), with overrides applied."""
    raw, origin = load_scene(scene)
    resolved = resolve_scene(apply_overrides(raw, overrides))
    resolved["run"]["origin"] = origin
    return resolved


def validate(resolved: dict) -> None:
    """Every check a run makes before its first physics step: the job's ``validate(scene)`` (if it has one)."""
    job = get_job(resolved["run"]["job"])
    if job.validate is not None:
        job.validate(resolved)


def check_scene(scene=None, overrides=None) -> dict:
    """Validate a scene without running it (CLI ``check``): the same checks as ``run_scene`` makes before its first
    step; returns the resolved scene."""
    resolved = resolve(scene, overrides)
    validate(resolved)
    return resolved


def _completed(out: Path) -> bool:
    """Whether OUT holds a run that finished (``status`` = complete in results.h5)."""
    import h5py

    try:
        with h5py.File(out / "results.h5", "r") as f:
            status = f.attrs.get("status", "")
    except OSError:
        return False
    return (status.decode() if isinstance(status, bytes) else str(status)) == "complete"


def _make_out(out: Path) -> bool:
    """Create the output folder; returns whether it existed.  A clear SceneError when it cannot be a folder."""
    if out.exists() and not out.is_dir():
        raise SceneError("-o", str(out), "a folder", message=f"output folder {out}: exists and is not a folder "
                         "(give -o a new or existing folder)")
    existed = out.is_dir()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SceneError("-o", str(out), "a folder that can be created", message=f"output folder {out}: cannot "
                         f"be created ({exc.strerror or exc}); give -o a writable folder") from None
    return existed


def _resumed_scene(out, overrides, force: bool) -> tuple[Path, dict]:
    if out is None:
        raise SceneError("--resume", None, "an output folder of an earlier run")
    out = Path(out)
    saved = out / "scene.resolved.json"
    if not saved.exists():
        raise FileNotFoundError(f"cannot resume: {saved} does not exist (is {out} a run folder?)")
    if overrides:
        raise SceneError("--set", overrides, "no overrides with --resume (the run resumes its own scene)")
    completed = _completed(out)
    if completed and not force:
        raise SceneError("--resume", str(out), "a killed or failed run", message=f"cannot resume {out}: that run "
                         "is complete (status = complete in results.h5); add --force to run it again and overwrite "
                         "its results, or choose a new -o")
    return out, json.loads(saved.read_text()), not completed


def run_scene(scene=None, out=None, overrides=None, *, resume: bool = False, progress: bool = True,
              scheduler: str | None = None, force: bool = False) -> Path:
    """Run a scene; return the path of its ``results.h5``.  ``force``: resume a completed run all the same (it
    runs again from its start and overwrites the results)."""
    if resume:
        out, resolved, resume = _resumed_scene(out, overrides, force)  # a forced completed run starts afresh
    else:
        resolved = resolve(scene, overrides)
        if out is None:
            out = Path("runs") / resolved["run"]["name"]
        out = Path(out)
    validate(resolved)  # before OUT exists: a rejected scene leaves no folder behind
    existed = _make_out(out)
    job = get_job(resolved["run"]["job"])
    try:
        return _run_in(job, resolved, out, resume, progress, scheduler)
    except BaseException as exc:
        exc.grain2biot_out = out  # the CLI says whether a checkpoint was kept
        if isinstance(exc, ValueError) and not existed and _nothing_written(out):
            # bad input the job found itself before it wrote anything: remove the folder this call created
            shutil.rmtree(out, ignore_errors=True)
        raise


def _nothing_written(out: Path) -> bool:
    """OUT holds only what ``run_scene`` writes before the job starts (no checkpoint, no output, not complete)."""
    names = {p.name for p in out.iterdir()} if out.is_dir() else set()
    return names <= {"scene.resolved.json", "results.h5"} and not _completed(out)


def _run_in(job, resolved: dict, out: Path, resume: bool, progress: bool, scheduler) -> Path:
    (out / "scene.resolved.json").write_text(to_json(resolved))

    store = ResultsStore(out / "results.h5")
    if resume:
        store.load_existing()
    store.attrs("/", grain2biot_version=__version__, job=job.name, scene_json=to_json(resolved),
                created_utc=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), status="running")
    ctx = RunContext(scene=resolved, out=out, results=store, resume=resume, show_progress=progress,
                     scheduler=scheduler)
    t0 = time.perf_counter()
    log.info("running job %s -> %s", job.name, out)
    job.run(ctx)
    store.attrs("/", status="complete", wall_time_s=time.perf_counter() - t0)
    store.flush()
    if ctx.checkpoint_path.exists():
        ctx.checkpoint_path.unlink()
    if resolved["run"].get("report", True):
        build_report(out)
    log.info("done in %.1f s: %s", time.perf_counter() - t0, out / "results.h5")
    return out / "results.h5"
