r"""Job ``upscaled-seafloor``: a layered seafloor bed under its buoyant self-weight and a surface step load, each
layer's stress-dependent material upscaled from its own packing through the stress-path RVE tables.

The chain (every measurement lives in ``upscaling``, the column in ``continuum``; this module composes them):

1. ``rve``: for each sediment kind (its mean grain radius; friction, contact stiffness, polydispersity and grain
   density of ``[packing]``) the stress-path RVE protocol (``upscaling.stress_path.stress_path_sample``) on
   ``rve_seeds`` (kind j: seed + 1000 j, independent packings per kind), at ``stress_levels`` levels spaced
   geometrically over the kind's geostatic range: from ``max(min_stress_pa, gamma'_lo d_top)`` to
   ``gamma'_hi d_bottom + load`` over the kind's layers (d: depth below the seabed; ``gamma'_hi = (rho_s -
   rho_f) g``, porosity 0, and ``gamma'_lo = 0.6 (rho_s - rho_f) g``, porosity 0.4, bracket the buoyant unit
   weight ``gamma' = (1 - phi)(rho_s - rho_f) g`` of any jammed disc packing before its porosity is measured).
   Each level is a bed point at OCR ``ocr``: K0 loading to ``sigma'_v,max = ocr x level`` and unloading to the
   level (reloading branch), and the state where the K0 loading passes the level (virgin branch).  All kinds x
   seeds run as one ensemble -> ``/upscaling/tables/<kind>`` (``upscaling.tables``).
2. ``bed``: ``continuum.nonlinear_column.consolidate_column`` of the layers bottom up, each with its kind's
   table, from the geostatic state of the buoyant self-weight (sigma'_max,0 = ocr sigma'_v0), the step load
   ``load_pa`` at t = 0+, drained top, sealed base.

Time scale (schedule only): ``Tc = H^2 / c_min``, the whole bed at the smallest consolidation coefficient
``c = (k_yy / mu) / (b / E_oed + 1 / M)`` (``upscaling.handover.consolidation_coefficient``) of any layer at five
depths, before and after the load; ``Tv = t / Tc``.  A bed of layers that differ in permeability drains no slower
than that (the series equivalent thickness ``(sum_i h_i / sqrt(c_i))^2``, Palmer & Brown 1957, is too fast by a
factor ~2 for a fine layer over a coarse one: the coarse layer's water is stored behind the fine one).

Band: the 95 % confidence interval of the mean tables.  A bed layer holds ~1e10 grains, so the cell-to-cell
noise of the packing averages out; what remains is how well ``m`` seeds fix the mean: each kind's table moved by
``n = t_{0.975, m-1} / sqrt(m)`` seed standard deviations (``StressTable.shifted``; ``n =
upscaling.handover.prediction_factor(m) / sqrt(m + 1)``), the other kinds held, the kinds' deviations added in
quadrature (independent seeds).  The systematic error of the RVE size is not in the band.

Results and checks: ``workflows.jobs.upscaled_seafloor_results``.

References: Terzaghi 1943; Bjerrum 1967 (apparent preconsolidation of aged marine sediment); Palmer & Brown 1957,
Geotechnique 7:1-12; Wood 1990 ch. 3.
"""
from __future__ import annotations

import logging
import math
from dataclasses import asdict

import numpy as np

from workflows.jobs.fluid_setup import FLUID, PACKING, PLACEMENT_FRACTION, SEDIMENT_DAMPING
from workflows.schema import Key, SceneError, Section

log = logging.getLogger(__name__)

JOB_NAME = "upscaled-seafloor"
SEED_STRIDE = 1000          # kind j uses the seeds rve_seeds + 1000 j
G_EARTH = 9.81

SEDIMENT = Section("packing", [PACKING.key(k) for k in ("polydispersity", "normal_stiffness_n_per_m", "friction",
                                                        "density_kg_m3")],
                   doc="the grain model of every sediment kind (the radius is the kind's, [bed] kind_radius_m)")

BED = Section("bed", [
    Key("kinds", "strs", ["coarse", "fine"], "names of the sediment kinds"),
    Key("kind_radius_m", "floats", [2e-4, 5e-5], "mean grain radius of each kind", unit="m", lo=0.0,
        lo_open=True),
    Key("layers", "strs", ["coarse", "fine"], "the kind of each layer, bottom up"),
    Key("layer_thickness_m", "floats", [2.0, 2.0], "thickness of each layer, bottom up", unit="m", lo=0.0,
        lo_open=True, hi=1e4),
    Key("load_pa", "float", 2e4, "surface step load at t = 0+", unit="Pa", lo=0.0, lo_open=True),
    Key("ocr", "float", 2.0, "overconsolidation ratio of the bed: sigma'_v,max = ocr x sigma'_v0", lo=1.0,
        hi=100.0),
    Key("fluid_density_kg_m3", "float", 1025.0, "pore-fluid density (seawater)", unit="kg/m^3", lo=0.0,
        lo_open=True),
    Key("gravity_m_s2", "float", G_EARTH, "gravitational acceleration", unit="m/s^2", lo=0.0, lo_open=True),
    Key("rve_grains", "int", 800, "grains of each periodic RVE cell", lo=50, hi=200000),
    Key("rve_seeds", "ints", [0, 1, 2, 3], "packing seeds of each kind's RVE cells (kind j: + 1000 j)", lo=0),
    Key("stress_levels", "int", 4, "RVE stress levels of each kind (geometric over its geostatic range)", lo=2,
        hi=20),
    Key("min_stress_pa", "float", 5e3, "lowest RVE level: the table holds its values below it (the top "
        "min_stress_pa / gamma' of the seabed)", unit="Pa", lo=0.0, lo_open=True),
    Key("increment_ratio", "float", 0.5, "RVE drained increment, in units of the smaller of load_pa and the "
        "reloading range (ocr - 1) x the kind's lowest level (load_pa when ocr = 1)", lo=0.0, lo_open=True,
        hi=1.0),
    Key("isotropic_ratio", "float", 0.2, "RVE isotropic jamming stress over the kind's lowest level (K0 "
        "loading from there)", lo=0.0, lo_open=True, hi=1.0),
    Key("t_end_tc", "float", 4.0, "duration in units of the series consolidation time Tc", lo=0.0, lo_open=True),
    Key("profile_tv", "floats", [0.01, 0.05, 0.2, 0.5, 1.0], "times of the pressure profiles (Tv = t / Tc)",
        lo=0.0, lo_open=True),
    Key("tolerance_drained", "float", 5e-3, "tolerance of |s(t_end) / s_drained - 1|", lo=0.0, lo_open=True),
    Key("tolerance_undrained", "float", 1e-5, "tolerance of max |p(z, 0+) - B(z) q| / q", lo=0.0, lo_open=True),
    Key("tolerance_geostatic", "float", 1e-5, "tolerance of max |sigma'_v0 - integral| / sigma'_v0(base)",
        lo=0.0, lo_open=True),
], doc="layered seafloor bed: sediment kinds, layers, load, history, RVE tables, checks")

CONT = Section("continuum", [
    Key("ny", "int", 40, "cells along the bed (shared by the layers in proportion to their thickness)", lo=4,
        hi=4096),
    Key("rtol", "float", 1e-8, "nonlinear tolerance of each time step", lo=0.0, lo_open=True, hi=0.1),
    Key("n_out", "int", 60, "geometric output times (plus the profile times)", lo=10, hi=5000),
    Key("growth", "float", 1.1, "step growth (<= 1.1 keeps the BDF2 overshoot out of sigma'_max: "
        "continuum.nonlinear)", lo=1.0, hi=2.3),
    Key("dt_max_tc", "float", 0.05, "largest time step in units of Tc (the solver's own cap, 0.01 H^2 / c of the "
        "mean c, is set by the faster layer: ~1500 steps to 4 Tc)", lo=0.0, lo_open=True, hi=1.0),
], doc="the stress-dependent continuum column (P2-P1, scikit-fem)")

SECTIONS = [SEDIMENT, FLUID, BED, CONT]
REQUIRED = ("packing", "fluid", "bed")


# ------------------------------------------------------------------------------------------- scene geometry
def layers_of(b: dict) -> list:
    """[(z0, z1, kind)] bottom up (z up from the base, m)."""
    z = np.concatenate([[0.0], np.cumsum(b["layer_thickness_m"])])
    return [(float(z[i]), float(z[i + 1]), k) for i, k in enumerate(b["layers"])]


def buoyant_weight(s: dict) -> float:
    """(rho_s - rho_f) g [Pa/m]: the buoyant unit weight of solid grains (porosity 0)."""
    b = s["bed"]
    return (float(s["packing"]["density_kg_m3"]) - float(b["fluid_density_kg_m3"])) * float(b["gravity_m_s2"])


def kind_levels(s: dict) -> dict:
    """{kind: (levels (Pa), increment (Pa))}: the RVE levels over the kind's geostatic range (module docstring)."""
    b = s["bed"]
    lay, q, ocr = layers_of(b), float(b["load_pa"]), float(b["ocr"])
    H, g_hi = lay[-1][1], buoyant_weight(s)
    out = {}
    for kind in b["kinds"]:
        mine = [(z0, z1) for z0, z1, k in lay if k == kind]
        lo = max(float(b["min_stress_pa"]), min(0.6 * g_hi * (H - z1) for _, z1 in mine))
        hi = max(g_hi * (H - z0) for z0, _ in mine) + q
        levels = np.geomspace(lo, hi, int(b["stress_levels"]))
        span = q if ocr <= 1.0 else min(q, (ocr - 1.0) * lo)
        out[kind] = (levels, float(b["increment_ratio"]) * span)
    return out


def validate(scene: dict) -> None:
    """Kinds, layers and the RVE levels, before any output."""
    b = scene["bed"]
    kinds, radii, lay, th = b["kinds"], b["kind_radius_m"], b["layers"], b["layer_thickness_m"]
    if not kinds or len(set(kinds)) != len(kinds):
        raise SceneError("[bed] kinds", kinds, "a non-empty list of distinct names")
    if len(radii) != len(kinds):
        raise SceneError("[bed] kind_radius_m", radii, f"one radius (m) per kind: {len(kinds)} values for "
                         f"[bed] kinds = {kinds}")
    if not lay:
        raise SceneError("[bed] layers", lay, "at least one layer (a kind of [bed] kinds)")
    for k in lay:
        if k not in kinds:
            raise SceneError("[bed] layers", lay, f"kinds among [bed] kinds = {kinds}; {k!r} is none")
    unused = [k for k in kinds if k not in lay]
    if unused:
        raise SceneError("[bed] kinds", kinds, f"kinds that some layer uses; {unused} in none of [bed] layers")
    if len(th) != len(lay):
        raise SceneError("[bed] layer_thickness_m", th, f"one thickness (m) per layer: {len(lay)} values for "
                         f"[bed] layers = {lay}")
    if not buoyant_weight(scene) > 0:
        raise SceneError("[bed] fluid_density_kg_m3", b["fluid_density_kg_m3"],
                         f"a density below [packing] density_kg_m3 = {scene['packing']['density_kg_m3']} kg/m^3 "
                         f"(a bed that sinks)")
    if len(set(int(x) for x in b["rve_seeds"])) != len(b["rve_seeds"]) or len(b["rve_seeds"]) < 3:
        raise SceneError("[bed] rve_seeds", b["rve_seeds"], "at least 3 distinct seeds (the tables' spread and "
                         "their band: the 95 % factor of 2 seeds is 9 sd)")
    if max(int(x) for x in b["rve_seeds"]) >= SEED_STRIDE:
        raise SceneError("[bed] rve_seeds", b["rve_seeds"], f"seeds < {SEED_STRIDE} (kind j adds {SEED_STRIDE} j)")
    for kind, (lv, _) in kind_levels(scene).items():
        if not lv[0] < lv[-1]:
            raise SceneError("[bed] min_stress_pa", b["min_stress_pa"], f"a stress below {lv[-1]:.6g} Pa, the "
                             f"largest of kind {kind!r} (the stress at the base of its layers plus the load)")
        ratio = (lv[-1] / lv[0]) ** (1.0 / (len(lv) - 1))
        if ratio < 1.03:
            raise SceneError("[bed] stress_levels", b["stress_levels"],
                             f"fewer levels: kind {kind!r} spans {lv[0]:.4g} to {lv[-1]:.4g} Pa, levels must be "
                             f">= 3 % apart (the RVE servo reaches each within 0.5 %)")


# ------------------------------------------------------------------------------------------- stages
def _ensemble(ctx, fn, tasks):
    from workflows.ensemble import run_ensemble
    return run_ensemble(fn, tasks, scheduler=ctx.scheduler, progress=ctx.progress)


def rve_tasks(s: dict) -> list:
    from upscaling.stress_path import SedimentPreparation

    b, pk, fl = s["bed"], s["packing"], s["fluid"]
    tasks = []
    for j, (kind, R) in enumerate(zip(b["kinds"], b["kind_radius_m"])):
        levels, inc = kind_levels(s)[kind]
        iso = float(b["isotropic_ratio"]) * float(levels[0])
        prep = SedimentPreparation.from_packing_section(dict(pk, radius_m=float(R), compaction_stress_pa=iso),
                                                        damping=SEDIMENT_DAMPING,
                                                        placement_fraction=PLACEMENT_FRACTION)
        fluid = {"bulk_modulus": fl["bulk_modulus_pa"], "viscosity": fl["viscosity_pa_s"],
                 "residual_aperture": fl["residual_aperture_m"] or 1e-3 * float(R)}
        tasks += [dict(prep=asdict(prep), n_grains=int(b["rve_grains"]), seed=int(sd) + SEED_STRIDE * j,
                       stress_levels_pa=levels.tolist(), increment_pa=inc, ocr=float(b["ocr"]), isotropic_pa=iso,
                       fluid=fluid, branches=("reloading", "virgin")) for sd in b["rve_seeds"]]
    return tasks


def stage_upscaling(ctx) -> dict:
    """Every kind's RVE seeds, in one ensemble: {kind: {"0": sample, ...}} (the checkpoint stores dicts)."""
    from upscaling.stress_path import stress_path_record

    s = ctx.scene
    out = _ensemble(ctx, stress_path_record, rve_tasks(s))
    m = len(s["bed"]["rve_seeds"])
    return {kind: {str(i): out[j * m + i] for i in range(m)} for j, kind in enumerate(s["bed"]["kinds"])}


def materials(s: dict, up: dict) -> tuple[dict, dict]:
    """{kind: StressPathTables}, {kind: StressTable} of the RVE stage."""
    from upscaling.tables import summarize_stress_path, to_stress_table

    summ = {k: summarize_stress_path([v[i] for i in sorted(v, key=int)]) for k, v in up.items()}
    return summ, {k: to_stress_table(t, source=f"upscaled-seafloor {k}") for k, t in summ.items()}


def schedule(s: dict, tables: dict) -> dict:
    """Tc of the layers in series, the output and profile times (module docstring)."""
    from continuum.nonlinear_column import geostatic_stress
    from upscaling.handover import consolidation_coefficient

    b, cfg = s["bed"], s["continuum"]
    q, ocr, mu = float(b["load_pa"]), float(b["ocr"]), float(s["fluid"]["viscosity_pa_s"])
    lay = [(z0, z1, tables[k]) for z0, z1, k in layers_of(b)]
    H = lay[-1][1]
    s0 = geostatic_stress(lay, H, 0.0, s["packing"]["density_kg_m3"], b["fluid_density_kg_m3"],
                          b["gravity_m_s2"], True, lambda x: ocr * np.asarray(x, float))
    c_min = np.inf
    for z0, z1, t in lay:
        for sm in s0(np.linspace(z0, z1, 5)):
            sm = max(float(sm), float(t.effective_stress_pa[0]))
            c_min = min(c_min, consolidation_coefficient(t, sm, ocr * sm, mu),
                        consolidation_coefficient(t, sm + q, max(ocr * sm, sm + q), mu))
    Tc = H * H / c_min
    t_end = float(b["t_end_tc"]) * Tc
    prof = np.asarray(sorted(b["profile_tv"]), float) * Tc
    prof = prof[prof <= t_end * (1 + 1e-12)]
    times = np.unique(np.concatenate([[0.0], np.geomspace(1e-4 * Tc, t_end, int(cfg["n_out"])), prof]))
    return dict(Tc_s=Tc, t_end_s=t_end, time_s=times, profile_time_s=prof, height_m=H)


def bed_run(layers, height_m, load_pa, times, profile_times, options) -> dict:
    """One continuum bed (top-level: picklable): settlement, nodal pressures at t = 0 and the profile times,
    sigma'_v0, sigma'_max at the start and the end, Picard iterations."""
    from continuum.nonlinear_column import consolidate_column

    r = consolidate_column(layers, height_m, load_pa, times, **options)
    at = np.searchsorted(np.asarray(r.times, float), np.asarray(profile_times, float))
    return dict(time_s=np.asarray(r.times, float), settlement_m=np.asarray(r.settlement, float),
                z_nodes_m=np.asarray(r.z_nodes, float), pressure_initial_pa=np.asarray(r.pressure[0], float),
                pressure_pa=np.asarray(r.pressure[at], float), pressure_final_pa=np.asarray(r.pressure[-1], float),
                z_cells_m=np.asarray(r.z_cells, float), sigma_v0_pa=np.asarray(r.sigma_v0, float),
                sigma_max_initial_pa=np.asarray(r.sigma_max[0], float),
                sigma_max_final_pa=np.asarray(r.sigma_max[-1], float),
                iterations=np.asarray(r.iterations, float))


def shifted_vertical(table, n_std: float):
    """``table.shifted(n_std)`` with K0 and dK0 held: they set only the lateral stress of a laterally confined
    bed (its settlement and pressures do not depend on them), and a dK0 moved up to its clip at 1 leaves the
    incremental law no shear stiffness (2 G = (1 - dK0) E_oed)."""
    import dataclasses

    t = table.shifted(n_std)
    virgin = None if t.virgin is None else dataclasses.replace(t.virgin, k0=table.virgin.k0, dk0=table.virgin.dk0)
    return dataclasses.replace(t, k0=table.k0, dk0=table.dk0, virgin=virgin)


def band_factor(seeds: int) -> float:
    """t_{0.975, m-1} / sqrt(m): the 95 % confidence factor of a mean of m seeds (0 for one seed)."""
    from upscaling.handover import prediction_factor

    return prediction_factor(seeds) / math.sqrt(seeds + 1.0)


def stage_bed(ctx, tables: dict, sched: dict) -> dict:
    """The bed with the mean tables, and with each kind's table at -/+ n sd: {"mid": run, "band": {kind: [lo,
    hi]}, "band_factor": n}."""
    s = ctx.scene
    b, cfg = s["bed"], s["continuum"]
    n = band_factor(len(b["rve_seeds"]))
    opts = dict(ny=int(cfg["ny"]), self_weight=True, grain_density_kg_m3=float(s["packing"]["density_kg_m3"]),
                fluid_density_kg_m3=float(b["fluid_density_kg_m3"]), gravity_m_s2=float(b["gravity_m_s2"]),
                ocr=float(b["ocr"]), viscosity_pa_s=float(s["fluid"]["viscosity_pa_s"]), drainage="top",
                growth=float(cfg["growth"]), rtol=float(cfg["rtol"]),
                dt_max=float(cfg["dt_max_tc"]) * sched["Tc_s"])
    cases = [dict(tables)] + [dict(tables, **{k: shifted_vertical(tables[k], sg * n)})
                              for k in b["kinds"] for sg in (-1, 1)]
    tasks = [dict(layers=[(z0, z1, tab[k]) for z0, z1, k in layers_of(b)], height_m=sched["height_m"],
                  load_pa=float(b["load_pa"]), times=sched["time_s"], profile_times=sched["profile_time_s"],
                  options=opts) for tab in cases]
    runs = _ensemble(ctx, bed_run, tasks)
    return {"mid": runs[0], "band": {k: runs[1 + 2 * j: 3 + 2 * j] for j, k in enumerate(b["kinds"])},
            "band_factor": n}


def run(ctx) -> None:
    s = ctx.scene
    validate(s)
    state = ctx.checkpoint_load() or {}
    up = ctx.stage(state, "upscaling", lambda: stage_upscaling(ctx))
    summ, tables = materials(s, up)
    sched = schedule(s, tables)
    bed = stage_bed(ctx, tables, sched)          # deterministic and cheap against the RVEs: recomputed on resume
    from workflows.jobs.upscaled_seafloor_results import write_results
    write_results(ctx, summ, tables, up, sched, bed, {k: float(v) for k, v in state.get("wall", {}).items()})


def report(h5, rep) -> None:
    from workflows.jobs.upscaled_seafloor_results import report as _report
    _report(h5, rep)
