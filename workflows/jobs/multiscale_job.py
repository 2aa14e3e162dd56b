"""Jobs ``multiscale`` and ``crosscheck``: grains -> Biot parameters -> continuum column,
cross-checked against the grain-scale consolidation of the same column.

Stages (each checkpointed, so ``run --resume OUT`` continues after the last finished one):

1. ``packing``: a seeded, compacted packing in a walled box (``fluid_setup.dense_packing``).
2. ``parameters``: measured on that packing the way the grain-scale consolidation scene measures them
   (``fluid_job.run_consolidation``): the oedometric (constrained) modulus ``E_oed = q / (dH/H)`` from a drained
   (dry) load step of the same load, applied in ``oedometric_increments`` (10: the skeleton of a consolidating
   column takes the load gradually; this matches the coupled column's final settlement to 0.2 %), and the
   moduli of ``stiffness_layers`` (4) equal layers from the grain displacements of that step (``layer_moduli``:
   the grains under the loaded wall are softer than the interior); the permeability ``k`` from a steady Darcy
   solve on the pore network along y;
   porosity ``phi`` and ``M = Kf / phi`` (rigid grains: ``alpha = 1``).  In plane strain ``E_oed = lambda + 2G``;
   the column is laterally confined, so only ``E_oed`` enters: we take ``G = E_oed / 4``, ``K2D = lambda + G =
   3 E_oed / 4``.  Optional extra seeds (``[multiscale] spread_seeds``) give the parameters' spread (sample std)
   through ``workflows.ensemble.run_ensemble`` (local pool, or Dask with ``--scheduler``); the continuum runs on
   the packing's own values (the same packing as the grain-scale column).
3. ``grainscale``: the same packing with the pore fluid, the top pores drained, the load stepped on the top wall
   (load-controlled servo, ``fluid_setup.load_top``); settlement of the top wall, the wall's load every step, and
   area-weighted pore pressure in horizontal slabs at the profile times (the drained boundary pores left out).
4. ``continuum``: a P2-P1 column of the box height ``H_box`` (laterally confined, the load the grain column's
   wall applied on a drained top, ``[multiscale] continuum_load = "wall"``, or the ideal step ``"step"``), its
   layers carrying the measured layer moduli.
   The grain column's drained boundary is the centroid layer of the top pores, at height ``H`` (< ``H_box``), so
   the continuum column has two layers: the bulk ``[0, H]`` and a drained cap ``[H, H_box]`` (same stiffness,
   ``cap_permeability_factor`` times more permeable).  c = (k/mu) / (b/E_oed + 1/M), Tv = c t / H^2, with b the
   pore area lost per unit volumetric strain in the same dry step (``fluid_setup.drained_oedometric_modulus``: < 1,
   the contact lenses grow; the continuum gets alpha = 1, k/b and b M, the same c, B and s_final).

The cross-check (``workflows.crosscheck``): settlement within ``tolerance`` of the final settlement at every time with
Tv >= 0.02, slab pressures (slab means on both scales) within ``tolerance`` of the load (default 2 %).
The columns, the parameters and their comparison are in ``multiscale_columns``; this module holds the stages,
their checkpoints, the results and the report.  Both are reused by ``cost_accuracy_job`` (job ``cost-accuracy``)
and ``seafloor_job`` (job ``layered-seafloor``).

Resume is exact: every stage is deterministic, the grain-scale pressure solve included (``cholesky-pcg`` prices its
refactoring in CG iterations, not in measured time, so its schedule and results are the same on every run;
``direct`` is the 4x slower reference).

Writes ``/multiscale`` (attrs: parameters and their ``*_std``, H_m, H_box_m, c_m2_s, Tc_s, s_final_m, stage wall
times), ``/multiscale/settlement_difference``, ``/multiscale/pressure_difference``, ``/grainscale/consolidation/...``,
``/continuum/...`` (the results.h5 contract, plus ``settlement_m``), ``/checks/crosscheck_settlement`` and
``/checks/crosscheck_pressure``, ``OUT/continuum.xdmf``.
"""
from __future__ import annotations

import json
import logging

import numpy as np

from workflows.jobs.fluid_setup import FLUID, PACKING, SEDIMENT_DAMPING
from workflows.jobs.multiscale_columns import (LAYER_RATIO_WARN, _slab_pressures, _spread_sample, column_layers,
                                               continuum_column, continuum_times, derived, grain_column,
                                               layer_modulus_ratio, make_packing, measure_parameters, preload,
                                               schedule, slab_edges)
from workflows.report import pyplot
from workflows.schema import Key, Section

log = logging.getLogger(__name__)

MULTI = Section("multiscale", [
    Key("load_pa", "float", 2e4, "step load on the top of the column", unit="Pa", lo=0.0, lo_open=True),
    Key("t_end_tc", "float", 1.0, "duration in units of H^2 / c", lo=0.0, lo_open=True),
    Key("max_steps", "int", 60000, "cap on grain-scale DEM steps", lo=100),
    Key("records", "int", 400, "grain-scale settlement records over the run", lo=10, hi=100000),
    Key("profile_tv", "floats", [0.05, 0.1, 0.2, 0.5, 1.0], "times of the pressure profiles (Tv = c t/H^2)",
        lo=0.0, lo_open=True),
    Key("slabs", "int", 6, "horizontal slabs of the grain-scale pressure profile", lo=2, hi=200),
    Key("spread_seeds", "ints", [], "extra packing seeds for the parameters' spread (std); [] = none", lo=0),
    Key("tolerance", "float", 0.02, "cross-check tolerance (fraction of s_final, of the load)", lo=0.0,
        lo_open=True),
    Key("stiffness_layers", "int", 4, "layers of the continuum column, each with the oedometric modulus measured "
        "from the grain displacements of the dry load step (1 = one modulus for the whole column)", lo=1, hi=64),
    Key("oedometric_increments", "int", 10, "increments of the dry load step that measures E_oed (the skeleton "
        "takes the load gradually in a consolidation)", lo=1, hi=1000),
    Key("preload_ratio", "float", 1.5, "preload of the packing above its compaction stress before the tests, in "
        "units of load_pa (0 = none; fluid_setup.overconsolidate: the tests then run on the reloading branch)",
        lo=0.0, hi=100.0),
    Key("tv_min", "float", 0.02, "settlement compared for Tv >= this", lo=0.0),
    Key("continuum_load", "str", "wall", "the continuum's top load: 'wall' (the load history the grain column's "
        "servo wall carried, the same load on both scales) or 'step' (load_pa from t = 0)",
        choices=("wall", "step")),
    Key("parameters", "str", "column", "which parameters feed the continuum: 'column' (measured on the column's "
        "packing: load step + Darcy) or 'rve' (small-strain RVE tests on periodic packings, K + G and k_yy)",
        choices=("column", "rve")),
    Key("rve_strain", "float", 1e-4, "RVE strain amplitude (the second is twice it); ~1 % of p/kn", lo=0.0,
        lo_open=True, hi=0.05),
    Key("packing_file", "str", "", "'' = generate from [packing]; else your packing: an HDF5 file in the "
        "grainscale.io layout (/packing/pos, radius, box), compacted in a walled box to [packing] "
        "compaction_stress_pa (relative paths: beside the scene file)"),
], doc="grains -> parameters -> continuum column vs grain-scale column")

CONT = Section("continuum", [
    Key("ny", "int", 80, "cells along the bulk of the column", lo=2, hi=4096),
    Key("nx", "int", 2, "cells across", lo=1, hi=64),
    Key("cap_cells", "int", 2, "cells across the drained cap", lo=1, hi=64),
    Key("cap_permeability_factor", "float", 100.0, "cap permeability / bulk permeability", lo=1.0),
    Key("n_out", "int", 120, "geometric output times (plus the profile times)", lo=10, hi=5000),
    Key("scheme", "str", "bdf2", "time scheme", choices=("bdf2", "backward-euler")),
    Key("growth", "float", 1.2, "step growth", lo=1.0, hi=2.3),
], doc="the continuum column (P2-P1, scikit-fem)")


# ---------------------------------------------------------------------------------------------- the job
def _stage(ctx, state, name, fn):
    """A checkpointed stage (``RunContext.stage``)."""
    return ctx.stage(state, name, fn)


def _preload_pa(m: dict) -> float:
    return float(m.get("preload_ratio", 0.0)) * float(m["load_pa"])


def stage_packing(ctx):
    m, pk = ctx.scene["multiscale"], ctx.scene["packing"]
    f = m.get("packing_file", "")
    if f:
        return preload(packing_from_file(_scene_file_path(ctx, f), pk), pk, _preload_pa(m))
    return make_packing(pk, ctx.seed, _preload_pa(m))


def packing_from_file(path, packing: dict) -> dict:
    """A user's packing (grainscale.io HDF5) in a walled box around its ``box``, compacted like
    ``fluid_setup.dense_packing`` (servo walls to the compaction stress, relaxed, at rest)."""
    from grainscale.contacts import ContactModel
    from grainscale.integrate import LocalDamping
    from grainscale.io import load_packing
    from grainscale.packing import compact
    from grainscale.simulation import Simulation
    from grainscale.state import Grains, Walls
    from workflows.jobs.fluid_setup import fix_walls_and_rest

    if not path.exists():
        raise ValueError(f"[multiscale] packing_file = {str(path)!r}: no such file; expected an HDF5 packing "
                         f"(grainscale.io.save_packing)")
    pk = load_packing(path)
    g = Grains.create(pk.pos, pk.radius, density=packing["density_kg_m3"])
    w = Walls.box(*np.asarray(pk.box, float))
    sim = Simulation(g, w, ContactModel(kn=packing["normal_stiffness_n_per_m"], friction=packing["friction"]),
                     gravity=(0.0, 0.0), damping=LocalDamping(SEDIMENT_DAMPING))
    w.max_speed = 0.05 * float(np.mean(pk.radius)) / sim.dt
    compact(sim, packing["compaction_stress_pa"])
    return fix_walls_and_rest(sim).state_dict()


def stage_parameters(ctx, pstate):
    s = ctx.scene
    m = s["multiscale"]
    par = measure_parameters(pstate, s["packing"], s["fluid"], m["load_pa"], m["stiffness_layers"],
                             m["oedometric_increments"])
    seeds = [ctx.seed + 1 + int(x) for x in m["spread_seeds"]]
    if seeds:
        from workflows.ensemble import run_ensemble

        tasks = [dict(packing=s["packing"], fluid=s["fluid"], load_pa=m["load_pa"], seed=sd,
                      preload_pa=_preload_pa(m), layers=m["stiffness_layers"],
                      increments=m["oedometric_increments"]) for sd in seeds]
        extra = run_ensemble(_spread_sample, tasks, scheduler=ctx.scheduler, progress=ctx.progress)
        for key in ("E_oed_pa", "permeability_m2", "porosity", "M_pa"):
            vals = np.array([par[key]] + [e[key] for e in extra])
            par[key + "_std"] = float(vals.std(ddof=1))
            par[key + "_mean_seeds"] = float(vals.mean())
        par["n_seeds"] = float(1 + len(seeds))
    else:       # one packing: no spread (write_results notes it; never a stand-in value)
        par["n_seeds"] = 1.0
    return par


def _rve_task(**kw):
    from upscaling.ensemble import rve_sample

    r = rve_sample(**kw)
    v = r["values"]
    return {"K_pa": float(np.mean(v["K"])), "G_pa": float(np.mean(v["G"])), "k_m2": float(np.mean(v["k"])),
            "warnings": len(r["warnings"])}


def stage_rve(ctx):
    """RVE tests (upscaling: drained K, G and the Darcy k) on periodic packings with the column's grain and
    contact settings, one per seed (the column's seed plus ``spread_seeds``): mean and sample std."""
    from workflows.ensemble import run_ensemble

    s = ctx.scene
    pk, m, fl = s["packing"], s["multiscale"], s["fluid"]
    seeds = [ctx.seed] + [ctx.seed + 1 + int(x) for x in m["spread_seeds"]]
    a = m["rve_strain"]
    tasks = [dict(n_grains=int(pk["grains"]), seed=int(sd),
                  packing={"radius": pk["radius_m"], "polydispersity": pk["polydispersity"],
                           "confining_pa": pk["compaction_stress_pa"]},
                  settings={"kn": pk["normal_stiffness_n_per_m"], "friction": pk["friction"],
                            "density": pk["density_kg_m3"], "amplitudes": (a, 2 * a)},
                  tests=["K", "G", "k"],
                  fluid={"residual_aperture": fl["residual_aperture_m"] or 1e-3 * pk["radius_m"]},
                  viscosity=fl["viscosity_pa_s"]) for sd in seeds]
    out = run_ensemble(_rve_task, tasks, scheduler=ctx.scheduler, progress=ctx.progress)
    res = {}
    for key in ("K_pa", "G_pa", "k_m2"):
        v = np.array([o[key] for o in out])
        res[key] = float(v.mean())
        if len(v) > 1:      # one sample has no spread: absent (write_results notes it)
            res[key + "_std"] = float(v.std(ddof=1))
    c = np.array([o["K_pa"] + o["G_pa"] for o in out])
    res["constrained_pa"] = float(c.mean())
    if len(c) > 1:
        res["constrained_pa_std"] = float(c.std(ddof=1))
    res["n_samples"] = float(len(out))
    res["linear_warnings"] = float(sum(o["warnings"] for o in out))
    return res


def feed(par: dict, rve: dict, which: str) -> dict:
    """The parameters the continuum runs on: the column's, or the RVE's constrained modulus and k_yy.

    With ``"rve"`` the continuum gets one modulus for the whole column (the RVE's ``K + G``): the column's layer
    moduli are dropped, so that what is fed is exactly what ``/multiscale/used`` records."""
    if which == "rve":
        used = {k: v for k, v in par.items() if not (k.startswith("E_layer") and k.endswith("_pa"))}
        used.update(E_oed_pa=rve["constrained_pa"], permeability_m2=rve["k_m2"], stiffness_layers=1.0)
        return used
    return par


def wall_load(grain: dict, m: dict):
    """The continuum's load history from the grain column (``[multiscale] continuum_load``): None = step load."""
    return (grain["load_time_s"], grain["top_load_pa"]) if m["continuum_load"] == "wall" else None


def stage_continuum(ctx, used, par, grain):
    """The continuum column on the parameters ``used``, output at the grain column's times (``par``), under the
    load the grain column carried (``wall_load``)."""
    s = ctx.scene
    m, cfg = s["multiscale"], s["continuum"]
    sch = schedule(par, m)
    times = continuum_times(par, sch, cfg)
    problem, sol, settle, s_final = continuum_column(used, m["load_pa"], cfg, times=times,
                                                     load_history=wall_load(grain, m))
    slab_y = 0.5 * (slab_edges(par, m["slabs"])[1:] + slab_edges(par, m["slabs"])[:-1])
    p_prof = _slab_pressures(sol, par["W_m"])(sch["profile_times"], slab_y)
    return dict(time_s=np.asarray(sol.times, float), points=np.asarray(sol.points, float),
                pressure=np.asarray(sol.pressure, float), displacement=np.asarray(sol.displacement, float),
                cells=np.asarray(problem.mesh.mesh.t.T, np.int64), settlement_m=settle, s_final_m=float(s_final),
                profile_time_s=sch["profile_times"], profile_pressure_pa=p_prof,
                n_steps=float(sol.stats.get("n_steps", -1)), solve_wall_s=float(sol.stats.get("wall_s", -1)))


def stage_grainscale(ctx, pstate, par):
    s = ctx.scene
    m = s["multiscale"]
    sch = schedule(par, m)
    bar = ctx.progress(range(52), total=52, desc="grain-scale column")

    def tick():
        try:
            next(bar)
        except StopIteration:
            pass
    return grain_column(pstate, s["packing"], s["fluid"], m["load_pa"], par, sch, m["slabs"], tick=tick)


def run(ctx) -> None:
    s = ctx.scene
    m = s["multiscale"]
    state = ctx.checkpoint_load() or {}
    steps = ctx.progress(range(5), total=5, desc="multiscale stages")
    pstate = _stage(ctx, state, "packing", lambda: stage_packing(ctx))
    next(steps, None)
    par = _stage(ctx, state, "parameters", lambda: stage_parameters(ctx, pstate))
    par = {k: float(v) for k, v in par.items()}
    next(steps, None)
    rve = {k: float(v) for k, v in _stage(ctx, state, "rve", lambda: stage_rve(ctx)).items()}
    used = feed(par, rve, m["parameters"])
    next(steps, None)
    # the grain column first: the continuum carries the load history of its wall
    grain = _stage(ctx, state, "grainscale", lambda: stage_grainscale(ctx, pstate, par))
    next(steps, None)
    cont = _stage(ctx, state, "continuum", lambda: stage_continuum(ctx, used, par, grain))
    next(steps, None)
    wall = {k: float(v) for k, v in state.get("wall", {}).items()}
    write_results(ctx, par, cont, grain, wall, rve, used)


def write_results(ctx, par, cont, grain, wall, rve=None, used=None):
    from workflows.crosscheck import pressure_error, settlement_error

    s = ctx.scene
    m = s["multiscale"]
    res = ctx.results
    d = derived(par)      # Tv of the grain column (its measured c), whichever parameters fed the continuum
    tol, load = m["tolerance"], m["load_pa"]
    par, rve = _without_stand_ins(par), _without_stand_ins(rve)
    if rve is not None:
        res.attrs("/multiscale/rve", **rve, source="upscaling.ensemble.rve_sample: periodic packings, tests K, G, k",
                  **_spread_note(rve, ("K_pa", "G_pa", "k_m2", "constrained_pa"), "n_samples"))
        res.attrs("/multiscale/used", **(used or par), parameters=m["parameters"])
    cs = settlement_error(grain["time_s"], grain["settlement_m"], cont["time_s"], cont["settlement_m"],
                          float(cont["s_final_m"]), d["c_m2_s"], par["H_m"], tv_min=m["tv_min"], tolerance=tol)
    cp = pressure_error(grain["pressure_profiles_pa"], cont["profile_pressure_pa"], load, tolerance=tol)
    ratio = layer_modulus_ratio(par)
    if ratio > LAYER_RATIO_WARN:
        log.warning("multiscale: the layer moduli of the dry load step differ %.1f x (%s MPa): a contact slip "
                    "event in that step, which the coupled column need not repeat; the cross-check then measures "
                    "the event, not the column's parameters", ratio,
                    ", ".join(f"{par[f'E_layer{i}_pa'] / 1e6:.2f}" for i in range(int(par["stiffness_layers"]))))
    res.attrs("/multiscale", **par, **d, s_final_m=float(cont["s_final_m"]), load_pa=load, tolerance=tol,
              layer_modulus_ratio=ratio,
              tv_min=m["tv_min"], **{f"wall_{k}_s": v for k, v in wall.items()},
              parameter_source="measured on the packing (oedometric load step + Darcy solve)",
              **_spread_note(par, ("E_oed_pa", "permeability_m2", "porosity", "M_pa"), "n_seeds"))
    res.put("/multiscale/settlement_difference", cs.difference, unit="-", selected=cs.selected.astype(np.int8),
            doc="(s_grain - s_continuum) / s_final at /grainscale/consolidation/time_s")
    res.put("/multiscale/pressure_difference", cp.difference, unit="-",
            doc="(p_grain - p_continuum) / q at the profile times (rows) and slabs (columns)")
    res.put("/multiscale/pressure_difference_max", np.max(np.abs(cp.difference), axis=1), unit="-",
            doc="max over slabs of |p_grain - p_continuum| / q per profile time")
    res.put("/multiscale/tv", d["c_m2_s"] * np.asarray(grain["time_s"]) / par["H_m"] ** 2, unit="-",
            doc="Tv = c t / H^2 at /grainscale/consolidation/time_s")
    for k, unit, doc in _GRAIN_COLUMN:
        res.put(f"/grainscale/consolidation/{k}", np.asarray(grain[k], float), unit=unit, doc=doc)
    res.attrs("/grainscale/consolidation", n_rebuilds=float(grain["n_rebuilds"]), steps=float(grain["steps"]),
              dt_s=float(grain["dt_s"]))
    res.put("/continuum/time_s", cont["time_s"], unit="s")
    res.put("/continuum/points", cont["points"], unit="m")
    res.put("/continuum/pressure", cont["pressure"], unit="Pa")
    res.put("/continuum/displacement", cont["displacement"], unit="m")
    res.put("/continuum/cells", cont["cells"], cell_type="triangle")
    res.put("/continuum/settlement_m", cont["settlement_m"], unit="m")
    res.put("/continuum/profile_time_s", cont["profile_time_s"], unit="s")
    res.put("/continuum/profile_pressure_pa", cont["profile_pressure_pa"], unit="Pa")
    res.attrs("/continuum", n_steps=float(cont["n_steps"]), solve_wall_s=float(cont["solve_wall_s"]),
              problem="multiscale column (bulk + drained cap)")
    # every region of the column the continuum solved (multiscale_columns.column_layers), bottom up
    mats, th, _ = column_layers(used or par, s["continuum"])
    for (region, mat), h in zip(mats.items(), th):
        res.attrs(f"/continuum/material/{region}", **mat.as_attrs(), thickness_m=float(h))
    for c in (cs, cp):
        res.check(c.name, c.value, c.tolerance, c.passed, c.detail, comparison=c.comparison)
    _xdmf(ctx, cont)
    res.flush()


_GRAIN_COLUMN = (
    ("time_s", "s", "record times of the grain-scale column (from the load step)"),
    ("settlement_m", "m", "settlement of the top wall"),
    ("profile_time_s", "s", "times of the pressure profiles"),
    ("pressure_profiles_pa", "Pa", "area-weighted pore pressure per slab (profile times x slabs)"),
    ("slab_centre_m", "m", "slab centres above the base"),
    ("load_time_s", "s", "times of the wall's load record (every DEM step)"),
    ("top_load_pa", "Pa", "load the top wall carried above the base stress"))


def _without_stand_ins(d):
    """``d`` without the -1 spreads that checkpoints of earlier versions hold for 'not measured'."""
    return None if d is None else {k: v for k, v in d.items() if not (k.endswith("_std") and v == -1.0)}


def _spread_note(d: dict, keys, count: str) -> dict:
    """``spread_not_measured`` (JSON list) and ``spread_note`` for the spreads of ``keys`` that ``d`` lacks."""
    absent = [k + "_std" for k in keys if k + "_std" not in d]
    if not absent:
        return {}
    return dict(spread_not_measured=json.dumps(absent),
                spread_note=f"{count} = {int(d.get(count, 1))}: one sample has no spread")


def _xdmf(ctx, cont):
    pts = np.hstack([cont["points"], np.zeros((len(cont["points"]), 1))])
    with ctx.xdmf("continuum") as w:
        w.write_points_cells(pts, [("triangle", cont["cells"])])
        for i, t in enumerate(cont["time_s"]):
            u = np.hstack([cont["displacement"][i], np.zeros((len(pts), 1))])
            w.write_data(float(t), point_data={"pressure": cont["pressure"][i], "displacement": u})


def validate(scene: dict) -> None:
    """Before any stage: the user's packing file exists (``[multiscale] packing_file``)."""
    f = scene["multiscale"].get("packing_file", "")
    if f:
        path = _scene_file_path(scene, f)
        if not path.exists():
            raise ValueError(f"[multiscale] packing_file = {f!r}: no such file ({str(path)!r}); expected an HDF5 "
                             f"packing (grainscale.io.save_packing), relative paths beside the scene file")


def _scene_file_path(ctx_or_scene, name):
    from pathlib import Path

    scene = ctx_or_scene if isinstance(ctx_or_scene, dict) else ctx_or_scene.scene
    p = Path(name)
    if p.is_absolute() and p.exists():
        return p
    origin = scene["run"].get("origin", "")
    if origin and not origin.startswith("builtin:") and (Path(origin).parent / p).exists():
        return Path(origin).parent / p
    if p.exists():
        return p
    import importlib.resources

    return Path(str(importlib.resources.files("workflows") / "scenes" / name))


# ---------------------------------------------------------------------------------------------- reports
def report(h5, rep) -> None:
    plt = pyplot()

    if "multiscale" not in h5 or "grainscale/consolidation" not in h5:
        rep.section("Multiscale", "no /multiscale results in results.h5")
        return
    a = h5["multiscale"].attrs
    g = h5["grainscale/consolidation"]
    c = h5["continuum"]
    rep.section("Grains -> Biot parameters -> continuum column vs grain column",
                f"Parameters {a['parameter_source']}; the continuum column has the box height with a drained cap "
                f"above the drained-pore layer (see the job's docstring).")
    na = "not measured"
    rows = [["E_oed (constrained modulus, lambda + 2G)", a["E_oed_pa"], a.get("E_oed_pa_std", na), "Pa"],
            ["permeability k_yy", a["permeability_m2"], a.get("permeability_m2_std", na), "m^2"],
            ["porosity", a["porosity"], a.get("porosity_std", na), "-"],
            ["M = Kf/phi", a["M_pa"], a.get("M_pa_std", na), "Pa"],
            ["alpha (rigid grains)", a["alpha"], "n/a", "-"],
            ["b (pore area lost per unit strain)", a.get("volume_coupling", 1.0), "n/a", "-"],
            ["c = (k/mu)/(b/E_oed + 1/M)", a["c_m2_s"], "n/a", "m^2/s"],
            ["H (drainage length)", a["H_m"], "n/a", "m"], ["H_box", a["H_box_m"], "n/a", "m"],
            ["s_final (sum over layers of q t_i / E_i)", a["s_final_m"], "n/a", "m"],
            ["load q", a["load_pa"], "n/a", "Pa"]]
    n_l = int(a.get("stiffness_layers", 1))
    rows[1:1] = [[f"E_oed of layer {i} (of {n_l}, from the base; grain displacements of the dry step)",
                  a[f"E_layer{i}_pa"], "n/a", "Pa"] for i in range(n_l) if f"E_layer{i}_pa" in a]
    rep.table(f"Parameters measured on the column's packing (std over {int(a['n_seeds'])} packing seeds)",
              ["parameter", "value", "std", "unit"], rows)
    if "multiscale/rve" in h5:
        r = h5["multiscale/rve"].attrs
        u = h5["multiscale/used"].attrs
        rep.table(f"RVE tests (periodic packings, small strain; {int(r['n_samples'])} samples) against the column's "
                  f"load step; the continuum ran on: {u['parameters']}",
                  ["parameter", "RVE mean", "RVE std", "column", "continuum used"],
                  [["K2D = lambda + G (Pa)", r["K_pa"], r.get("K_pa_std", na), "n/a", "n/a"],
                   ["G (Pa)", r["G_pa"], r.get("G_pa_std", na), "n/a", "n/a"],
                   ["constrained modulus lambda + 2G = K2D + G (Pa)", r["constrained_pa"],
                    r.get("constrained_pa_std", na), a["E_oed_pa"], u["E_oed_pa"]],
                   ["permeability k_yy (m^2)", r["k_m2"], r.get("k_m2_std", na), a["permeability_m2"],
                    u["permeability_m2"]]])
    Tc = float(a["Tc_s"])
    tg, sg = g["time_s"][()], g["settlement_m"][()]
    tc, sc = c["time_s"][()], c["settlement_m"][()]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8))
    a1.plot(tg / Tc, sg * 1e6, "-", label="grain scale")
    a1.plot(tc[1:] / Tc, sc[1:] * 1e6, "--", label="continuum (upscaled)")
    a1.set_xscale("log")
    a1.set_xlabel("Tv = c t / H^2")
    a1.set_ylabel("settlement (um)")
    a1.legend()
    d = h5["multiscale/settlement_difference"][()]
    a2.plot(tg / Tc, d * 100, "-")
    tol = float(a["tolerance"])
    for sgn in (-1, 1):
        a2.axhline(sgn * tol * 100, color="k", ls=":")
    a2.axvline(float(a["tv_min"]), color="gray", ls=":")
    a2.set_xscale("log")
    a2.set_xlabel("Tv")
    a2.set_ylabel("(s_grain - s_cont)/s_final (%)")
    fig.tight_layout()
    rep.figure(fig, "settlement", "Settlement against time, both scales (left) and their difference relative to "
                                  "the final settlement (right; dotted: tolerance and Tv_min).")
    pt, pg = g["profile_time_s"][()], g["pressure_profiles_pa"][()]
    pc = c["profile_pressure_pa"][()]
    y = g["slab_centre_m"][()]
    q = float(a["load_pa"])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8))
    for i in range(len(pt)):
        a1.plot(pg[i] / q, y * 1e3, "o-", color=f"C{i}", label=f"Tv = {pt[i] / Tc:.3g}")
        a1.plot(pc[i] / q, y * 1e3, "--", color=f"C{i}")
        a2.plot(h5["multiscale/pressure_difference"][i] * 100, y * 1e3, "o-", color=f"C{i}")
    a1.set_xlabel("p / q (grain: markers, continuum: dashed)")
    a1.set_ylabel("height (mm)")
    a1.legend(fontsize=7)
    a2.set_xlabel("(p_grain - p_cont)/q (%)")
    for sgn in (-1, 1):
        a2.axvline(sgn * tol * 100, color="k", ls=":")
    fig.tight_layout()
    rep.figure(fig, "pressure_profiles", "Pore-pressure profiles at several times, both scales (left), and their "
                                         "difference relative to the load (right).")
    rows = []
    for i in range(len(pt)):
        rows.append([pt[i], float(h5["multiscale/pressure_difference_max"][i])])
    rep.table("Pressure difference per profile time", ["time (s)", "max |p_grain - p_cont| / q"], rows)
    rows = []
    for name in ("crosscheck_settlement", "crosscheck_pressure"):
        if f"checks/{name}" in h5:
            ch = h5[f"checks/{name}"].attrs
            rows.append([name, float(ch["value"]), float(ch["tolerance"]), "PASS" if bool(ch["passed"]) else "FAIL"])
    rep.table("Cross-check", ["check", "value", "tolerance", "result"], rows)
    walls = [[k[5:-2], float(v)] for k, v in a.items() if k.startswith("wall_") and k.endswith("_s")]
    if walls:
        rep.table("Stage wall times (s; a resumed run keeps the first run's)", ["stage", "wall s"], walls)


SECTIONS = [PACKING, FLUID, MULTI, CONT]
JOBS = {
    "multiscale": (SECTIONS, ("packing", "fluid", "multiscale", "continuum"), run, report),
    "crosscheck": (SECTIONS, ("packing", "fluid", "multiscale", "continuum"), run, report),
}
