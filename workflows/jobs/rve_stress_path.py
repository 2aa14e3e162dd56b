"""The stress-path protocol of the ``rve`` job (``[rve] protocol = "stress-path"`` or ``"both"``): the grain
columns' sediment preparation (``column_sediment``, read from ``fluid_setup``), the ensemble over seeds of
``upscaling.stress_path.stress_path_sample`` through ``workflows.ensemble.run_ensemble``, the tables written to
``/upscaling/tables`` (``upscaling.tables``), their physical checks and their report section.
"""
from __future__ import annotations

import json
import logging

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["column_sediment", "scene_sediment", "run_stress_path", "stress_path_checks", "report_tables"]


def column_sediment(packing: dict | None = None):
    """The grain columns' sediment preparation (``upscaling.stress_path.SedimentPreparation``): the ``[packing]``
    defaults of ``fluid_setup.PACKING`` (what ``multiscale``, ``consolidation`` and the other fluid jobs compact
    with ``fluid_setup.dense_packing``), overridden by ``packing`` (e.g. a multiscale scene's section), and the
    damping and placement fraction of ``dense_packing``."""
    from upscaling.stress_path import SedimentPreparation
    from workflows.jobs.fluid_setup import PACKING as COLUMN_PACKING
    from workflows.jobs.fluid_setup import PLACEMENT_FRACTION, SEDIMENT_DAMPING

    pk = {**COLUMN_PACKING.defaults(), **(packing or {})}
    return SedimentPreparation.from_packing_section(pk, damping=SEDIMENT_DAMPING, placement_fraction=PLACEMENT_FRACTION)


def scene_sediment(scene: dict):
    """The stress-path preparation from this scene's ``[packing]`` and ``[contacts]`` (``[rve] sediment = "scene"``)."""
    from upscaling.stress_path import SedimentPreparation

    pk, ct = scene["packing"], scene["contacts"]
    return SedimentPreparation(kn=ct["normal_stiffness_n_per_m"], ks_ratio=ct["stiffness_ratio"],
                               friction=ct["friction"], compaction_friction=pk["compaction_friction"],
                               radius=pk["radius_m"], polydispersity=pk["polydispersity"],
                               density=ct["density_kg_m3"], damping=scene["rve"]["damping"],
                               compaction_stress_pa=pk["confining_stress_pa"],
                               packing_fraction0=pk["initial_packing_fraction"])


def run_stress_path(ctx) -> None:
    """The stress-path protocol over ``[rve] seeds`` -> ``/upscaling/tables`` (``upscaling.tables`` layout)."""
    from upscaling.stress_path import run_stress_path_ensemble
    from upscaling.tables import summarize_stress_path, write_stress_tables
    from workflows.ensemble import run_ensemble

    scene = ctx.scene
    rv, fl = scene["rve"], scene["fluid"]
    if rv["sediment"] == "scene" and scene["packing"]["arrangement"] == "hex":
        raise ValueError("[packing] arrangement = 'hex' with [rve] protocol = stress-path and sediment = 'scene'; "
                         "expected 'random' (the stress path compacts a random periodic packing)")
    prep = column_sediment() if rv["sediment"] == "column" else scene_sediment(scene)
    n = rv["grains"] or scene["packing"]["grains"]
    levels = list(rv["stress_levels_pa"])
    if not levels:
        raise ValueError("[rve] stress_levels_pa = []; expected at least one effective stress (Pa)")
    pc = rv["preconsolidation_pa"]
    if pc and max(levels) > pc:
        raise ValueError(f"[rve] preconsolidation_pa = {pc} Pa: below the stress level {max(levels)} Pa; "
                         f"expected every [rve] stress_levels_pa <= preconsolidation_pa (or 0: use [rve] ocr)")
    iso = rv["isotropic_pa"]
    if iso and iso > min(levels):
        raise ValueError(f"[rve] isotropic_pa = {iso} Pa: above the smallest stress level {min(levels)} Pa; "
                         f"expected 0 (automatic) or <= the smallest level")
    workers = rv["workers"] or None
    runner = lambda fn, tasks: run_ensemble(fn, tasks, scheduler=ctx.scheduler, workers=workers,  # noqa: E731
                                            progress=ctx.progress)
    seeds = [ctx.seed + s for s in rv["seeds"]]
    log.info("rve stress path: %d grains, seeds %s, levels %s Pa", n, seeds, levels)
    samples = run_stress_path_ensemble(seeds, runner, prep=prep, n_grains=n, stress_levels_pa=levels,
                                       increment_pa=rv["increment_pa"], preconsolidation_pa=pc, ocr=rv["ocr"],
                                       isotropic_pa=iso, fluid={"bulk_modulus": fl["bulk_modulus_pa"],
                                                                "viscosity": fl["viscosity_pa_s"],
                                                                "residual_aperture": fl["residual_aperture_m"]})
    tables = summarize_stress_path(samples)
    tables.attrs.update(sediment=rv["sediment"], residual_aperture_m=float(fl["residual_aperture_m"]
                                                                          or 1e-3 * prep.radius),
                        fluid_bulk_modulus_pa=float(fl["bulk_modulus_pa"]),
                        preparation=json.dumps(samples[0]["prep"]))
    res = ctx.results
    write_stress_tables(res, tables)
    for i, s in enumerate(samples):
        for j, h in enumerate(s["history"]):
            res.put(f"/upscaling/tables/history/seed{s['seed']}_level{j}", np.asarray(h, dtype=np.float64),
                    columns=s["history_columns"])
    res.put("/upscaling/tables/wall_s", np.array([s["wall_s"] for s in samples]), unit="s", seeds=seeds)
    stress_path_checks(res, tables)


def stress_path_checks(res, tables) -> None:
    """Physical checks of the tables: E_oed > 0 (reloading); at levels at least a factor 2 above the isotropic
    compaction, the reloading branch stiffer than the virgin at the same stress (elastoplastic granular media)
    and 0 < K0 < 1 on the virgin branch (a frictional packing loaded vertically pushes less sideways than down)."""
    rel, vir = tables["reloading"], tables.branches.get("virgin")
    E = rel["constrained_modulus_pa"]
    res.check("stress_path_modulus_positive", float(E.min()), 0.0, bool(np.all(E > 0)),
              f"E_oed (reloading) = {np.array2string(E, precision=4)} Pa", comparison=">")
    # virgin states within a factor 2 of the isotropic compaction keep its memory (K0 = 1 at the isotropic stress)
    ocr = np.broadcast_to(np.asarray(tables.attrs["ocr"], dtype=np.float64), E.shape)
    far = rel["target_stress_pa"] >= 2.0 * float(tables.attrs["isotropic_pa"])
    if vir is None or not np.any(far):
        return
    sel = far & (ocr > 1)                                      # OCR = 1: the reloading state is the virgin one
    if np.any(sel):
        ratio = (E / vir["constrained_modulus_pa"])[sel]
        res.check("stress_path_reloading_stiffer", float(ratio.min()), 1.0, bool(np.all(ratio > 1)),
                  f"E_oed reloading / virgin at the same stress (OCR > 1, levels >= 2 x the isotropic stress) = "
                  f"{np.array2string(ratio, precision=3)}", comparison=">")
    k0 = vir["k0"][far]
    res.check("stress_path_virgin_k0", float(k0.max()), 1.0, bool(np.all((k0 > 0) & (k0 < 1))),
              f"K0 (virgin, levels >= 2 x the isotropic {float(tables.attrs['isotropic_pa']):.4g} Pa) = "
              f"{np.array2string(k0, precision=3)}; expected 0 < K0 < 1", comparison="<")


def report_tables(t, rep) -> None:
    from upscaling.tables import read_stress_tables

    tab = read_stress_tables(t)
    a = tab.attrs
    rep.section("Stress-path tables", f"Periodic cells of {int(a['rve_grains'])} grains prepared as the columns' "
                f"sediment, mean +- std over {int(a['rve_seeds'])} seeds; increments of {float(a['increment_pa']):.4g}"
                f" Pa; OCR {a['ocr']}; B = b M / (E_oed + b M) (uniaxial strain, rigid grains) and B of a sealed "
                f"1e-6 strain step.")
    for b, rows_of in tab.branches.items():
        rows = []
        for i, s in enumerate(rows_of["effective_stress_pa"]):
            k = rows_of["permeability_m2"][i]
            rows.append([s, rows_of["constrained_modulus_pa"][i], rows_of["constrained_modulus_pa_std"][i],
                         rows_of["k0"][i], rows_of["k0_std"][i], rows_of["storage_factor"][i],
                         rows_of["porosity"][i], rows_of["skempton_b"][i], rows_of["skempton_b_measured"][i],
                         k[0, 0], k[1, 1]])
        rep.table(f"{b} branch", ["sigma'_v (Pa)", "E_oed (Pa)", "std", "K0", "std", "b", "porosity", "B",
                                  "B (sealed step)", "k_xx (m^2)", "k_yy (m^2)"], rows)
