"""The run context handed to every job: resolved scene, output folder, results store, checkpoints, progress.

Jobs never open files of their own in OUT except through this object, so that every run has the same layout::

    OUT/results.h5            single source of truth (atomic writes)
    OUT/scene.resolved.json   the resolved scene
    OUT/checkpoint.h5         last good state of a long run (atomic), removed when the run completes
    OUT/<name>.xdmf + .h5     ParaView time series
    OUT/report/index.html     report rebuilt from results.h5 alone
"""
from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

from .results import ResultsStore, load_flat, save_flat

log = logging.getLogger(__name__)

__all__ = ["RunContext"]


@dataclass
class RunContext:
    scene: dict
    out: Path
    results: ResultsStore
    resume: bool = False
    show_progress: bool = True
    scheduler: str | None = None  # a Dask scheduler address for ensembles; None = local process pool
    _last_checkpoint: float = field(default=0.0, repr=False)

    @property
    def seed(self) -> int:
        return int(self.scene["run"]["seed"])

    @property
    def checkpoint_path(self) -> Path:
        return self.out / "checkpoint.h5"

    # -- checkpoints -------------------------------------------------------------------------------------------
    def checkpoint_save(self, state: dict, force: bool = True) -> bool:
        """Atomically save ``state`` (nested dict of arrays/scalars).  With ``force=False`` only when
        ``[run] checkpoint_every_s`` has passed since the last one.  Returns whether it wrote."""
        now = time.monotonic()
        if not force and now - self._last_checkpoint < float(self.scene["run"].get("checkpoint_every_s", 60.0)):
            return False
        save_flat(self.checkpoint_path, state)
        self._last_checkpoint = now
        log.debug("checkpoint written to %s", self.checkpoint_path)
        return True

    def stage(self, state: dict, name: str, fn):
        """``state[name] = fn()`` unless the checkpoint already holds it (a resumed run), then checkpoint; the
        stage's wall time goes to ``state["wall"][name]``.  ``state`` is the dict ``checkpoint_load`` returned."""
        if name in state:
            log.info("stage %s restored from the checkpoint", name)
            return state[name]
        import time

        t0 = time.perf_counter()
        state[name] = fn()
        state.setdefault("wall", {})[name] = time.perf_counter() - t0
        self.checkpoint_save(state)
        return state[name]

    def checkpoint_load(self) -> dict | None:
        """The last checkpoint when this run resumes, else None."""
        if self.resume and self.checkpoint_path.exists():
            log.info("resuming from %s", self.checkpoint_path)
            return load_flat(self.checkpoint_path)
        return None

    # -- progress ---------------------------------------------------------------------------------------------
    def _bar(self, iterable=None, total=None, desc="", unit="it"):
        from tqdm.auto import tqdm

        return tqdm(iterable, total=total, desc=desc, file=sys.stderr, leave=False, unit=unit,
                    disable=None if not os.environ.get("GRAIN2BIOT_PROGRESS") else False, mininterval=0.5)

    def progress(self, iterable: Iterable | None = None, total: int | None = None, desc: str = "") -> Iterator:
        """A progress bar on stderr (tqdm) when enabled and attached to a terminal or forced, else plain."""
        if not self.show_progress:
            return iter(iterable) if iterable is not None else iter(range(total or 0))
        return iter(self._bar(iterable, total, desc))

    @contextlib.contextmanager
    def progress_callback(self, desc: str = "", unit: str = "step"):
        """A callback ``update(done, total=None, stage=None)`` for library loops that report their own progress
        (the grainscale DEM stages): ``done`` units out of ``total`` (None: an open-ended loop that stops on
        convergence, shown as a counter); a new ``stage`` text (or a count that starts again) restarts the bar.
        The bar closes on exit."""
        if not self.show_progress:
            yield lambda done, total=None, stage=None: None
            return
        state = {"bar": None, "stage": None}

        def update(done, total=None, stage=None):
            bar = state["bar"]
            if (bar is None or stage != state["stage"] or int(done) < bar.n
                    or (total is not None and bar.total != total)):
                if bar is not None:
                    bar.close()
                label = f"{desc}: {stage}" if stage else desc
                bar = state["bar"] = self._bar(total=total, desc=label, unit=unit)
                state["stage"] = stage
            bar.update(int(done) - bar.n)

        try:
            yield update
        finally:
            if state["bar"] is not None:
                state["bar"].close()

    # -- ParaView output --------------------------------------------------------------------------------------
    @contextlib.contextmanager
    def xdmf(self, name: str):
        """A meshio TimeSeriesWriter for ``OUT/<name>.xdmf``, its ``.h5`` beside it (``continuum.xdmf``)."""
        from continuum.xdmf import time_series_writer

        with time_series_writer(self.out / f"{name}.xdmf") as writer:
            yield writer
