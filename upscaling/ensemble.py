"""Ensembles of RVE tests over seeds and RVE sizes: mean, spread, RVE-size convergence, cost.

One *sample* is a packing (``upscaling.rve.random_periodic_packing`` for a seed and a grain count, or the
regular hexagonal packing) followed by the RVE suite (``upscaling.rve.run_suite``).  :func:`rve_sample` is a
top-level, picklable function of plain keyword arguments, returning plain data, so that any map over tasks runs
it: ``workflows.ensemble.run_ensemble`` (a local process pool, or Dask given a scheduler) in the job, or the
serial map here.  (``upscaling`` does not import ``workflows``: the runner is passed in.)

Statistics: for each RVE size the mean and the sample standard deviation (ddof = 1) over seeds of each
parameter (``EffectiveProperties.from_samples``), and the standard error ``std / sqrt(n)``.  The RVE-size
convergence is the change of the mean with size and the decrease of the spread (for uncorrelated
fluctuations the spread of an areal average falls like ``N^-1/2``; :func:`convergence_table` reports the fitted
exponent of the spread against N).
"""
from __future__ import annotations

import logging
import math
import time
from typing import Callable, Sequence

import numpy as np

from .properties import EffectiveProperties

log = logging.getLogger(__name__)

__all__ = ["rve_sample", "make_tasks", "run_rve_ensemble", "summarize", "convergence_table", "PARAMETERS"]

PARAMETERS = ("K", "G", "alpha", "M", "B", "Ku", "porosity")


def rve_sample(n_grains: int, seed: int, packing: dict | None = None, settings: dict | None = None,
               fluid: dict | None = None, tests: Sequence[str] = ("K", "G", "Ku", "alpha", "M", "k"),
               viscosity: float = 1e-3, hex_lattice: bool = False) -> dict:
    """Prepare one packing and run the RVE suite on it.  Returns a dict of plain data:

    ``properties`` (the attrs of :meth:`EffectiveProperties.to_attrs`), ``curves`` {test: {name: array}},
    ``values`` {test: [value per amplitude]}, ``warnings`` [str], ``wall_s`` {"packing", "suite", test...},
    ``steps`` {test: int}, ``n_grains``, ``seed``.
    """
    from . import rve

    st = rve.RVESettings(**(settings or {}))
    t0 = time.perf_counter()
    packing = dict(packing or {})
    if hex_lattice:
        nx = max(2, int(round(math.sqrt(n_grains))))
        ny = nx + (nx % 2)
        sim = rve.hex_packing_rve(nx, ny, packing.get("radius", 1e-4), st, packing.get("overlap", 1e-4))
    else:
        sim = rve.random_periodic_packing(int(n_grains), seed=int(seed), settings=st, **packing)
    t1 = time.perf_counter()
    props, results = rve.run_suite(sim, tests=tests, settings=st, fluid_kw=fluid, viscosity=viscosity)
    t2 = time.perf_counter()
    out = {"n_grains": int(sim.grains.n), "seed": int(seed), "properties": props.to_attrs(),
           "curves": {}, "values": {}, "warnings": [], "wall_s": {"packing": t1 - t0, "suite": t2 - t1},
           "steps": {}, "extra": {}, "linear": {}, "test_warning": {}}
    for name, r in results.items():
        out["curves"][name] = {k: np.asarray(v) for k, v in r.curves.items()}
        out["values"][name] = list(r.values)
        out["wall_s"][name] = r.wall_s
        out["steps"][name] = int(r.steps)
        out["extra"][name] = {k: v for k, v in r.extra.items() if isinstance(v, (int, float, str, list, np.ndarray))}
        out["linear"][name] = bool(r.linear)
        out["test_warning"][name] = r.warning
        if r.warning:
            out["warnings"].append(r.warning)
    return out


def make_tasks(sizes: Sequence[int], seeds: Sequence[int], **common) -> list[dict]:
    """One task per (size, seed): keyword dicts for :func:`rve_sample`."""
    if not sizes or not seeds:
        raise ValueError(f"sizes = {list(sizes)}, seeds = {list(seeds)}; expected at least one of each")
    return [dict(common, n_grains=int(n), seed=int(s)) for n in sizes for s in seeds]


def _serial(fn, tasks):
    return [fn(**t) for t in tasks]


def run_rve_ensemble(sizes: Sequence[int], seeds: Sequence[int], runner: Callable | None = None,
                     **common) -> list[dict]:
    """Run :func:`rve_sample` over sizes x seeds with ``runner(fn, tasks) -> list`` (default: serial; the job
    passes ``workflows.ensemble.run_ensemble``)."""
    tasks = make_tasks(sizes, seeds, **common)
    return (runner or _serial)(rve_sample, tasks)


def summarize(samples: Sequence[dict]) -> dict[int, dict]:
    """Per RVE size: ``properties`` (EffectiveProperties mean and spread over seeds), ``wall_s`` (mean suite
    time), ``n`` (samples), ``warnings``.  Sizes are the requested grain counts of the samples."""
    by_size: dict[int, list[dict]] = {}
    for s in samples:
        by_size.setdefault(int(s["n_grains"]), []).append(s)
    out = {}
    for n, group in sorted(by_size.items()):
        props = EffectiveProperties.from_samples([EffectiveProperties.from_attrs(g["properties"]) for g in group])
        out[n] = {"properties": props, "n": len(group),
                  "wall_s": float(np.mean([g["wall_s"]["suite"] for g in group])),
                  "packing_s": float(np.mean([g["wall_s"]["packing"] for g in group])),
                  "warnings": [w for g in group for w in g["warnings"]]}
    return out


def convergence_table(summary: dict[int, dict]) -> tuple[list[str], list[list]]:
    """Header and rows: per size and parameter, mean, std, relative spread (std/mean), mean suite wall time;
    the last rows give the fitted exponent of the relative spread against N (about -0.5 expected)."""
    header = ["grains", "parameter", "mean", "std", "rel. spread", "suite wall s", "samples"]
    rows = []
    sizes = sorted(summary)
    for n in sizes:
        p = summary[n]["properties"]
        for name in PARAMETERS:
            m, s = getattr(p, name), getattr(p, name + "_std")
            rows.append([n, name, m, s, abs(s / m) if m else float("nan"), summary[n]["wall_s"], summary[n]["n"]])
        kxx, kyy = p.permeability[0, 0], p.permeability[1, 1]
        rows.append([n, "k_xx", kxx, p.permeability_std[0, 0], abs(p.permeability_std[0, 0] / kxx) if kxx else
                     float("nan"), summary[n]["wall_s"], summary[n]["n"]])
        rows.append([n, "k_yy", kyy, p.permeability_std[1, 1], abs(p.permeability_std[1, 1] / kyy) if kyy else
                     float("nan"), summary[n]["wall_s"], summary[n]["n"]])
    if len(sizes) >= 2:
        for name in ("K", "G", "M", "porosity"):
            spreads = [abs(getattr(summary[n]["properties"], name + "_std") /
                           getattr(summary[n]["properties"], name)) for n in sizes]
            if all(np.isfinite(spreads)) and all(x > 0 for x in spreads):
                e = float(np.polyfit(np.log(sizes), np.log(spreads), 1)[0])
                rows.append(["fit", name, float("nan"), float("nan"), e, float("nan"), len(sizes)])
    return header, rows
