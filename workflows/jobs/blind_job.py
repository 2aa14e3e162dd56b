"""Job ``blind``: the continuum, fed only by RVE tests, predicts grain-scale consolidation columns it has never seen.

The chain (every measurement lives in ``upscaling``; this module composes the stages and writes the results):

1. ``rve``: the stress-path RVE protocol (``upscaling.stress_path``) on periodic cells of the column's sediment,
   seeds ``rve_seeds``: K0 loading to sigma'_v,max = base + preload, unloading to each of ``stress_levels`` levels
   between the base stress and base + load (``rve_path = "unload"``: a bed point at that stress and OCR), or to
   the base stress and reloading through the levels (``"reload"``: the path of a point under the surface load),
   drained uniaxial-strain increments at each ->
   ``/upscaling/tables`` (E_oed, K0, b, phi, M, k with their spreads).
2. ``boundary``: the compliance of the platen layers (``upscaling.boundary_layers``) on laterally periodic
   columns of seeds ``boundary_seeds``, other packings than the validation columns.
3. ``continuum``: the stress-dependent continuum column (``continuum.consolidate_column``) of the layers
   ``upscaling.handover.column_layers`` builds from 1 and 2, under the step load, from the uniform base stress
   (no gravity: the grain columns have none); its band is the 95 % prediction interval of one column, the seed
   spreads of the tables and of the platen ratios carried through (``upscaling.handover``).
4. ``columns``: grain-scale consolidation columns (``grainscale.periodic_column``) of seeds ``column_seeds``:
   laterally periodic, a dead load on the top platen, drained top, sealed base; settlement and slab pressures.
   Their times come from the prediction (Tc of the tables), never from the columns.  Stages 1, 2 and 4 share one
   pool (``stage_grains``): the columns start as soon as the RVE cells are done, beside the last platen tests.
5. the comparison: the mean of the columns and every column against the prediction.

Checks (``/checks``): ``blind_settlement_mean`` = max over the grain record times with Tv >= ``tv_min`` of
|mean_col s - s_cont| / s_final; ``blind_pressure_mean`` = max over profile times and slabs of |mean_col p - p_cont|
/ q; ``blind_settlement_worst``, ``blind_pressure_worst``: the same for the worst single column; ``blind_band``:
the fraction of the columns' settlement records (Tv >= tv_min) inside the continuum's band.
"""
from __future__ import annotations

import logging
import math
import time

import numpy as np

from workflows.jobs.fluid_setup import FLUID, PACKING, SEDIMENT_DAMPING, column_fluid_spec
from workflows.schema import Key, Section

log = logging.getLogger(__name__)

BLIND = Section("blind", [
    Key("load_pa", "float", 2e4, "step (dead) load on the top platen, above the base (compaction) stress",
        unit="Pa", lo=0.0, lo_open=True),
    Key("preload_ratio", "float", 1.5, "preload above the base stress before the test, in units of load_pa "
        "(sigma'_v,max = base + ratio x load; the load then stays on the reloading branch when ratio >= 1)",
        lo=0.0, hi=100.0),
    Key("column_grains", "int", 1000, "grains of each validation column", lo=100, hi=200000),
    Key("across_diameters", "float", 20.0, "column width in mean grain diameters", lo=4.0, hi=1000.0),
    Key("column_seeds", "ints", [100, 101, 102, 103], "packing seeds of the validation columns", lo=0),
    Key("rve_grains", "int", 1000, "grains of each periodic RVE cell", lo=50, hi=200000),
    Key("rve_seeds", "ints", [0, 1, 2, 3, 4], "packing seeds of the RVE cells (none a column's)", lo=0),
    Key("stress_levels", "int", 3, "RVE stress levels from the base stress to base + load", lo=1, hi=20),
    Key("increment_ratio", "float", 0.5, "RVE drained increment, in units of load_pa / (stress_levels - 1) "
        "(or of load_pa with one level)", lo=0.0, lo_open=True, hi=2.0),
    Key("rve_path", "str", "unload", "the RVE states at the stress levels: 'unload' (each unloaded from "
        "sigma'_v,max straight to its level: a bed point at that stress and OCR) or 'reload' (unloaded to the base "
        "stress, then reloaded level by level: the path of a point under the surface load)",
        choices=("unload", "reload")),
    Key("rve_isotropic_ratio", "float", 0.01, "the RVE's isotropic jamming stress over the base stress; the "
        "rest of the compaction to the base stress is uniaxial (K0). The columns are compacted in uniaxial strain "
        "from a loose deposit, so the RVE is jammed at the smallest stress its strain control needs (1 %) and "
        "K0-compacted from there (at 10 % it comes out 2-3 % softer: a more isotropic fabric)",
        lo=0.0, lo_open=True, hi=1.0),
    Key("boundary_seeds", "ints", [200, 201, 202], "packing seeds of the platen-layer tests (none a column's)",
        lo=0),
    Key("boundary_grains", "int", 1000, "grains of each platen-layer test column (the validation columns' size: "
        "the platen layers are measured on columns of the same geometry)", lo=100, hi=200000),
    Key("boundary_layer_diameters", "float", 4.0, "thickness of the platen layers in mean grain diameters",
        lo=1.0, hi=50.0),
    Key("t_end_tc", "float", 1.0, "duration in units of the predicted H^2 / c", lo=0.0, lo_open=True),
    Key("column_dt_fraction", "float", 0.5, "DEM step of the columns' consolidation, as a fraction of the "
        "contact critical step (the preparation runs at 0.15; the consolidation is quasi-static: 0.5 moves the "
        "settlement by 6e-4 and the pressure by 5e-4 of the load in 0.31x the time, "
        "benchmarks/bench_column_step.py)", lo=0.0, lo_open=True, hi=1.0),
    Key("records", "int", 200, "settlement records of each grain column", lo=10, hi=100000),
    Key("profile_tv", "floats", [0.05, 0.1, 0.2, 0.5, 1.0], "times of the pressure profiles (predicted Tv)",
        lo=0.0, lo_open=True),
    Key("slabs", "int", 5, "horizontal slabs of the pressure profiles", lo=2, hi=200),
    Key("tv_min", "float", 0.02, "settlement compared for predicted Tv >= this", lo=0.0),
    Key("tolerance_mean", "float", 0.02, "tolerance of the columns' mean (fraction of s_final, of the load)",
        lo=0.0, lo_open=True),
    Key("tolerance_worst", "float", 0.05, "tolerance of the worst column", lo=0.0, lo_open=True),
], doc="blind prediction: RVE tables + platen-layer tests -> continuum column vs unseen grain columns")

CONT = Section("continuum", [
    Key("ny", "int", 40, "cells along the column", lo=2, hi=4096),
    Key("rtol", "float", 1e-5, "nonlinear (Picard) tolerance of each time step (1e-5 against 1e-8 moves the "
        "settlement by 4e-6 of s_final in half the time: benchmarks/bench_blind_budget.py)", lo=0.0, lo_open=True,
        hi=0.1),
    Key("n_out", "int", 60, "geometric output times of the continuum (plus the profile times)", lo=10, hi=5000),
    Key("growth", "float", 1.2, "step growth", lo=1.0, hi=2.3),
], doc="the stress-dependent continuum column (P2-P1, scikit-fem, Picard per step)")

SECTIONS = [PACKING, FLUID, BLIND, CONT]
REQUIRED = ("packing", "fluid", "blind")

def _task(kind: str, **kw):
    """One ensemble task of any stage (top-level: picklable for the process pool and Dask)."""
    if kind == "rve":
        from upscaling.stress_path import stress_path_record
        return stress_path_record(**kw)
    if kind == "boundary":
        from upscaling.boundary_layers import boundary_layer_sample
        return boundary_layer_sample(**kw)
    if kind == "column":
        return column_task(**kw)
    if kind in ("warm_dem", "warm_fluid"):
        from workflows.jobs import blind_warmup
        return getattr(blind_warmup, kind)(**kw)
    raise ValueError(f"unknown task kind {kind!r}")


def column_spec(s: dict) -> dict:
    """The keyword arguments of ``grainscale.periodic_column.column_packing`` for the scene's sediment."""
    pk, b = s["packing"], s["blind"]
    return dict(grains=int(b["column_grains"]), across=float(b["across_diameters"]), radius_m=pk["radius_m"],
                polydispersity=pk["polydispersity"], normal_stiffness_n_per_m=pk["normal_stiffness_n_per_m"],
                friction=pk["friction"], density_kg_m3=pk["density_kg_m3"], damping=SEDIMENT_DAMPING)


def fluid_spec(s: dict) -> dict:
    return column_fluid_spec(s["fluid"], s["packing"]["radius_m"])


def stresses(s: dict) -> dict:
    pk, b = s["packing"], s["blind"]
    base = float(pk["compaction_stress_pa"])
    q = float(b["load_pa"])
    return dict(base=base, load=q, peak=base + float(b["preload_ratio"]) * q)


def column_task(column: dict, seed: int, base_pa: float, peak_pa: float, load_pa: float, fluid: dict,
                t_end: float, profile_times, slabs: int, records: int, dt_fraction: float | None = None) -> dict:
    """One validation column: prepared as the platen-layer columns (compacted to the base stress, preloaded,
    unloaded), then consolidated under the step load."""
    from grainscale.periodic_column import column_packing, consolidation_column, overconsolidate

    t0 = time.perf_counter()
    sim = column_packing(**dict(column, compaction_stress_pa=base_pa), seed=int(seed))
    overconsolidate(sim, base_pa, peak_pa)
    pl = sim.effects[0]
    H, W = float(pl.height), float(pl.width)
    out = consolidation_column(sim, load_pa, fluid, t_end, profile_times=profile_times, slabs=slabs,
                               records=records, dt_fraction=dt_fraction)
    out.update(height_m=H, width_m=W, seed=int(seed), n_grains=int(sim.grains.n),
               column_wall_s=time.perf_counter() - t0)
    return out


# ------------------------------------------------------------------------------------------------ stages
def _ensemble(ctx, tasks):
    return _ensemble_of(ctx, _task, tasks, progress=ctx.progress)


def _ensemble_of(ctx, fn, tasks, progress=None):
    from workflows.ensemble import run_ensemble
    return run_ensemble(fn, tasks, scheduler=ctx.scheduler, progress=progress)


def rve_levels(s: dict) -> tuple[np.ndarray, float]:
    st, n = stresses(s), int(s["blind"]["stress_levels"])
    levels = np.linspace(st["base"], st["base"] + st["load"], n) if n > 1 else np.array([st["base"]])
    step = st["load"] / (n - 1) if n > 1 else st["load"]
    return levels, float(s["blind"]["increment_ratio"]) * step


def upscaling_tasks(s: dict) -> tuple[list, list]:
    """The ensemble tasks of the RVE tables and of the platen-layer tests (independent of each other)."""
    from dataclasses import asdict

    from upscaling.stress_path import SedimentPreparation

    b, st = s["blind"], stresses(s)
    prep = SedimentPreparation.from_packing_section(s["packing"], damping=SEDIMENT_DAMPING,
                                                    placement_fraction=0.45)
    levels, inc = rve_levels(s)
    fl = fluid_spec(s)
    rve = [dict(kind="rve", prep=asdict(prep), n_grains=int(b["rve_grains"]), seed=int(sd),
                stress_levels_pa=levels.tolist(), increment_pa=inc, preconsolidation_pa=st["peak"],
                isotropic_pa=float(b["rve_isotropic_ratio"]) * st["base"],
                fluid={"bulk_modulus": fl["bulk_modulus"], "viscosity": fl["viscosity"],
                       "residual_aperture": fl["residual_aperture"]}, branches=("reloading", "unloading"),
                reload_from_pa=st["base"] if b["rve_path"] == "reload" else 0.0)
           for sd in b["rve_seeds"]]
    col = dict(column_spec(s), grains=int(b["boundary_grains"]))
    bnd = [dict(kind="boundary", column=col, seed=int(sd), base_pa=st["base"], peak_pa=st["peak"],
                load_pa=st["load"], thickness_diameters=float(b["boundary_layer_diameters"]))
           for sd in b["boundary_seeds"]]
    return rve, bnd


def _by_kind(order, results) -> dict:
    """The first phase's results by kind, each in seed order (``order`` lists each kind's indices ascending)."""
    got: dict = {"rve": [], "boundary": []}
    for (k, _), res in zip(order, results):
        if k in got:
            got[k].append(res)
    return {k: _as_dict(v) for k, v in got.items()}


def _as_dict(items: list) -> dict:
    """A list as a dict keyed by position (the checkpoint stores nested dicts of arrays)."""
    return {str(i): v for i, v in enumerate(items)}


def _as_list(d: dict) -> list:
    return [d[k] for k in sorted(d, key=int)]


def materials(s: dict, up: dict):
    """The RVE tables (summary and continuum table) and the platen-layer summary of the upscaling stage."""
    from upscaling.boundary_layers import summarize_boundary_layers
    from upscaling.tables import summarize_stress_path, to_stress_table

    tables = summarize_stress_path(up["rve"])
    return tables, to_stress_table(tables, source="blind RVE tables"), summarize_boundary_layers(up["boundary"])


def predicted_height(s: dict, table) -> float:
    """Column height of ``column_grains`` grains ``across_diameters`` wide at the RVE's porosity (base stress):
    used only to schedule the columns before they exist."""
    pk, b, st = s["packing"], s["blind"], stresses(s)
    R, poly = float(pk["radius_m"]), float(pk["polydispersity"])
    solid = int(b["column_grains"]) * math.pi * R * R * (1.0 + poly ** 2 / 3.0)
    phi = float(table.properties(np.array([st["base"]]), np.array([st["peak"]]))["porosity"][0])
    return solid / (1.0 - phi) / (2.0 * R * float(b["across_diameters"]))


def column_tasks(s: dict, sched: dict) -> list:
    b, st = s["blind"], stresses(s)
    return [dict(kind="column", column=column_spec(s), seed=int(sd), base_pa=st["base"], peak_pa=st["peak"],
                  load_pa=st["load"], fluid=fluid_spec(s), t_end=float(sched["t_end_s"]),
                  profile_times=[float(t) for t in sched["profile_time_s"]], slabs=int(b["slabs"]),
                  records=int(b["records"]), dt_fraction=float(b["column_dt_fraction"]))
             for sd in b["column_seeds"]]


def stage_columns(ctx, sched: dict) -> dict:
    return _as_dict(_ensemble(ctx, column_tasks(ctx.scene, sched)))


def column_schedule(s: dict, rve_results: list) -> dict:
    """The columns' times from the RVE tables alone (Tc of a column of the predicted height)."""
    from upscaling.handover import schedule
    from upscaling.tables import summarize_stress_path, to_stress_table

    b, st = s["blind"], stresses(s)
    table = to_stress_table(summarize_stress_path(rve_results), source="blind RVE tables")
    H_pred = predicted_height(s, table)
    sched = schedule(table, H_pred, st["base"], st["peak"], s["fluid"]["viscosity_pa_s"],
                     b["t_end_tc"], b["profile_tv"], s["continuum"]["n_out"])
    sched["height_m"] = H_pred
    return sched


def stage_grains(ctx, state: dict) -> tuple[dict, dict]:
    """The grain work of the chain on one pool (``workflows.ensemble.run_two_phase``): the RVE cells and the
    platen tests, and the validation columns, submitted as soon as the RVE cells (whose tables set the columns'
    times) are done, beside the last platen tests.  The first phase is checkpointed when it is done; a run
    resumed after it runs only the columns.  Returns (schedule, columns)."""
    import time as _time

    from workflows.ensemble import run_two_phase

    s = ctx.scene
    if "upscaling" in state:
        up = {k: _as_list(v) for k, v in state["upscaling"].items()}
        sched = column_schedule(s, up["rve"])
        return sched, ctx.stage(state, "columns", lambda: stage_columns(ctx, sched))
    rve, bnd = upscaling_tasks(s)
    # the two JIT families first, one per worker (workflows.jobs.blind_warmup: ~16 s each with a cold cache)
    warm = [dict(kind="warm_fluid", column=column_spec(s), fluid=fluid_spec(s)),
            dict(kind="warm_dem", prep=rve[0]["prep"], column=column_spec(s))] if rve else []
    # the RVE cells, which the columns wait for, before the platen tests
    order = ([("warm", i) for i in range(len(warm))] + [("rve", i) for i in range(len(rve))]
             + [("boundary", i) for i in range(len(bnd))])
    ready = [j for j, (k, _) in enumerate(order) if k == "rve"]
    pick = {"rve": rve, "boundary": bnd, "warm": warm}
    box: dict = {}
    t0 = _time.perf_counter()

    def then(rve_results):
        box["sched"] = column_schedule(s, rve_results)
        box["t_columns"] = _time.perf_counter()
        return column_tasks(s, box["sched"])

    def on_first(results):
        state["upscaling"] = _by_kind(order, results)
        state.setdefault("wall", {})["upscaling"] = _time.perf_counter() - t0
        ctx.checkpoint_save(state)

    first, cols = run_two_phase(_task, [pick[k][i] for k, i in order], ready, then,
                                scheduler=ctx.scheduler, progress=ctx.progress, on_first=on_first)
    state["columns"] = _as_dict(cols)
    state.setdefault("wall", {})["columns"] = _time.perf_counter() - box["t_columns"]
    ctx.checkpoint_save(state)
    return box["sched"], state["columns"]


def stage_prediction(ctx, table, bl: dict, cols: list, sched: dict) -> dict:
    """The continuum at the columns' mean height (the problem's geometry, as a bed's thickness is; their
    material is never read), output at the columns' record and profile times."""
    from upscaling.handover import column_prediction

    s = ctx.scene
    b, st, cfg = s["blind"], stresses(s), s["continuum"]
    H = float(np.mean([c["height_m"] for c in cols]))
    t_end = max(float(np.asarray(c["time_s"])[-1]) for c in cols)
    Tc = sched["Tc_s"] * (H / sched["height_m"]) ** 2
    # geometric output times (the settlement is smooth in log t; the comparison interpolates onto the records)
    t_out = np.geomspace(min(1e-4 * Tc, 0.5 * float(np.min(cols[0]["time_s"][1:]))), t_end, int(cfg["n_out"]))
    return column_prediction(table, bl, H, st["load"], st["base"], st["peak"], t_out, sched["profile_time_s"],
                             int(b["slabs"]), cfg, viscosity_pa_s=s["fluid"]["viscosity_pa_s"],
                             rve_seeds=len(b["rve_seeds"]), rve_grains=int(b["rve_grains"]),
                             column_grains=int(b["column_grains"]),
                             runner=lambda fn, tasks: _ensemble_of(ctx, fn, tasks))


def _check_seed_sets(b: dict) -> None:
    sets = {k: set(int(x) for x in b[k]) for k in ("column_seeds", "rve_seeds", "boundary_seeds")}
    if len(sets["column_seeds"]) < 1:
        raise ValueError("[blind] column_seeds = []: expected at least one validation column")
    for other in ("rve_seeds", "boundary_seeds"):
        common = sets["column_seeds"] & sets[other]
        if common:
            raise ValueError(f"[blind] column_seeds and {other} share {sorted(common)}: expected disjoint seeds "
                             f"(a blind prediction uses no packing of the columns it is compared with)")


def validate(scene: dict) -> None:
    _check_seed_sets(scene["blind"])


def run(ctx) -> None:
    s = ctx.scene
    _check_seed_sets(s["blind"])
    state = ctx.checkpoint_load() or {}
    sched, cols = stage_grains(ctx, state)
    cols = _as_list(cols)
    up = {k: _as_list(v) for k, v in state["upscaling"].items()}
    tables, table, bl = materials(s, up)
    pred = stage_prediction(ctx, table, bl, cols, sched)          # deterministic and cheap: recomputed on resume
    from workflows.jobs.blind_results import write_results
    write_results(ctx, tables, bl, up, sched, pred, cols, {k: float(v) for k, v in state.get("wall", {}).items()})


def report(h5, rep) -> None:
    from workflows.jobs.blind_results import report as _report
    _report(h5, rep)
