"""Programmatic entry points: what the CLI calls, usable from scripts and tests.

``run_scene("terzaghi", "out/terzaghi", overrides={"continuum": {"nz": 20}})`` resolves the scene, runs its job in
OUT, writes ``results.h5`` (atomically, ``status`` = complete at the end), ``scene.resolved.json`` and, unless the
scene says otherwise, the report.  ``resume=True`` continues a killed run from its last checkpoint.
"""
from __future__ import annotations

import datetime as _dt
import json
import logging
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


def check_scene(scene=None, overrides=None) -> dict:
    """Validate a scene without running it (CLI ``check``); returns the resolved scene."""
    return resolve(scene, overrides)


def run_scene(scene=None, out=None, overrides=None, *, resume: bool = False, progress: bool = True,
              scheduler: str | None = None) -> Path:
    """Run a scene; return the path of its ``results.h5``."""
    if resume:
        if out is None:
            raise SceneError("--resume", None, "an output folder of an earlier run")
        out = Path(out)
        saved = out / "scene.resolved.json"
        if not saved.exists():
            raise FileNotFoundError(f"cannot resume: {saved} does not exist (is {out} a run folder?)")
        resolved = json.loads(saved.read_text())
        if overrides:
            raise SceneError("--set", overrides, "no overrides with --resume (the run resumes its own scene)")
    else:
        resolved = resolve(scene, overrides)
        if out is None:
            out = Path("runs") / resolved["run"]["name"]
        out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    job = get_job(resolved["run"]["job"])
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
