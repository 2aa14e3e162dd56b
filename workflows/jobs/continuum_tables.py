"""The ``continuum`` job on stress-dependent tables: ``[continuum] material = "upscaled:PATH/results.h5"`` whose
file holds ``/upscaling/tables`` (``continuum.tables.StressTable``) runs the nonlinear column
(``continuum.consolidate_column``) of ``problem = "terzaghi"``: the bed ``height_m`` starts from its buoyant
geostatic state (``self_weight``, ``grain_density_kg_m3``; water 1000 kg/m^3) and takes ``load_pa`` at t = 0+.

Writes the ``/continuum`` datasets of the linear job (time_s, points, pressure, displacement, cells, settlement_m,
material attributes of the table's lowest level, for the report) and ``/continuum/nonlinear``: the per-step
Picard iteration counts and final residuals, sigma'_v, sigma'_max and sigma'_v0 per cell row (z_cells_m).
Check ``nonlinear_final_settlement_rel``: when t_end reaches 3 consolidation times of the slowest state, the last
settlement against the drained two-branch integral sum of int d sigma' / E_oed over the column (exact at t -> oo
for a laterally confined column; 1 % covers U(3 Tc) > 0.999 and the coarse mesh).
"""
from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["run_tables"]


def _time_scale(table, H, s_lo, s_hi, visc):
    """H^2 / c_min over [s_lo, s_hi] on either branch, c = (k_vv/mu) / (b/E_oed + 1/M)."""
    s = np.geomspace(max(s_lo, table.effective_stress_pa[0]), max(s_hi, s_lo * 1.0001), 32)
    cs = []
    for br in (table, table.virgin):
        if br is None:
            continue
        pr = br.evaluate(s)
        cs.append(pr["permeability_m2"][:, -1, -1] / visc / (pr["storage_factor"] / pr["constrained_modulus_pa"]
                                                               + 1.0 / pr["biot_modulus_pa"]))
    return H * H / float(np.min(np.concatenate(cs)))


def run_tables(ctx, cfg: dict, path) -> None:
    from continuum import StressTable, consolidate_column
    from workflows.jobs.continuum_job import _write_xdmf

    if cfg["problem"] != "terzaghi":
        raise ValueError(f"[continuum] material = 'upscaled:{path}' holds stress tables (/upscaling/tables): "
                         f"expected problem = 'terzaghi' (the oedometric column), not {cfg['problem']!r}")
    table = StressTable.from_results(path)
    H, q = cfg["height_m"], cfg["load_pa"]
    visc = table.viscosity_pa_s or cfg["viscosity_pa_s"]
    tc = _time_scale(table, H, 1.0, q + 1.0, visc)
    t_end = cfg["t_end_s"] or cfg["t_end_tc"] * tc
    if cfg["output_times_s"]:
        times = np.unique(np.asarray(cfg["output_times_s"], float))
    else:
        times = np.geomspace(cfg["t_first_tc"] * t_end, t_end, cfg["n_out"])
    times = np.concatenate([[0.0], times])
    bar = ctx.progress(range(len(times)), total=len(times), desc="continuum stress tables")

    def advance(*_):
        try:
            next(bar)
        except StopIteration:
            pass
    r = consolidate_column(table, H, q, times, ny=cfg["ny"], nx=cfg["nx"], width_m=cfg["width_m"],
                           self_weight=cfg["self_weight"], grain_density_kg_m3=cfg["grain_density_kg_m3"],
                           viscosity_pa_s=visc, scheme=cfg["scheme"], growth=cfg["growth"],
                           dt0=cfg["dt0_s"] or None, n_steps=cfg["n_steps"] or None,
                           dt_max=(cfg["dt_max_tc"] or 0.02) * tc, progress=advance)
    sol = r.solution
    store = ctx.results
    mesh = sol.system.problem.mesh
    store.put("/continuum/time_s", sol.times, unit="s")
    store.put("/continuum/points", sol.points, unit="m")
    store.put("/continuum/pressure", sol.pressure, unit="Pa", doc="excess pore pressure (over hydrostatic)")
    store.put("/continuum/displacement", sol.displacement, unit="m", doc="displacement from the geostatic state")
    store.put("/continuum/cells", np.asarray(mesh.mesh.t.T, np.int64), cell_type="triangle")
    store.put("/continuum/settlement_m", r.settlement, unit="m")
    g = "/continuum/nonlinear"
    store.put(f"{g}/step_time_s", r.step_times, unit="s")
    store.put(f"{g}/iterations", r.iterations, unit="-", doc="linear solves per step (Picard/Newton)")
    store.put(f"{g}/final_residual", np.array([h[-1] for h in r.residuals]), unit="-")
    store.put(f"{g}/z_cells_m", r.z_cells, unit="m")
    store.put(f"{g}/sigma_v_pa", r.sigma_v, unit="Pa", doc="vertical effective stress per cell row")
    store.put(f"{g}/sigma_max_pa", r.sigma_max, unit="Pa", doc="largest sigma'_v seen per cell row")
    store.put(f"{g}/sigma_v0_pa", r.sigma_v0, unit="Pa", doc="geostatic sigma'_v per cell row")
    store.attrs(g, table_file=str(path), self_weight=bool(cfg["self_weight"]), consolidation_time_s=tc)
    stats = {k: v for k, v in r.stats.items() if np.isscalar(v) or isinstance(v, str)}
    stats.update(problem="terzaghi", dim=2, scheme=cfg["scheme"], material="stress-tables")
    store.attrs("/continuum", **stats)
    for name, mat in sol.system.problem.materials.items():
        store.attrs(f"/continuum/material/{name}", **mat.as_attrs(), note="the table's lowest level (report only)")
    if t_end >= 3.0 * tc:
        s0 = r.sigma_v0
        smax0 = table.initial_max(s0)
        dz = np.diff(np.concatenate([[0.0], 0.5 * (r.z_cells[1:] + r.z_cells[:-1]), [H]]))
        s_inf = float(np.sum(table.strain_between(s0, s0 + q, smax0) * dz))
        err = abs(r.settlement[-1] / s_inf - 1.0)
        store.check("nonlinear_final_settlement_rel", err, 0.01, err <= 0.01,
                    "|s(t_end) / s_drained - 1|, s_drained = sum over cell rows of the two-branch strain integral",
                    comparison="<=")
    _write_xdmf(ctx, sol, mesh)
    store.flush()
