"""Results and report of the ``blind`` job: the columns against the prediction on common times, the checks, and
the figure with the columns, the continuum and its band.

Layout (``/multiscale/blind``): ``time_s`` (nt) the first column's record times up to the shortest column's end,
``settlement_grain_m`` (ncol, nt) every column interpolated onto them (linear in t), ``settlement_continuum_m``
(nt), ``settlement_continuum_band_m`` (2, nt), ``profile_time_s`` (ntp), ``slab_depth_m`` (ns: depth of the slab
centres below the top platen), ``pressure_grain_pa`` (ncol, ntp, ns), ``pressure_continuum_pa`` (ntp, ns),
``pressure_continuum_band_pa`` (2, ntp, ns); attributes ``load_pa``, ``column_grains``, ``rve_seeds``,
``column_seeds``, ``boundary_seeds``, ``Tc_s``, ``s_final_m``, ``boundary_share``, ``tc_over_wave_transit``,
``band_factor_tables``, ``band_factor_ratios`` (the band's seed-sd factors, ``upscaling.handover``).
The upscaled tables are in ``/upscaling/tables`` (``upscaling.tables``) and the platen-layer tests in
``/upscaling/boundary_layers``.
"""
from __future__ import annotations

import logging

import numpy as np

from workflows.report import pyplot

log = logging.getLogger(__name__)

G = "/multiscale/blind"


def common_records(cols: list) -> tuple[np.ndarray, np.ndarray]:
    """The first column's record times up to the shortest column's end, and every column's settlement there."""
    t_end = min(float(np.asarray(c["time_s"])[-1]) for c in cols)
    t = np.asarray(cols[0]["time_s"], float)
    t = t[t <= t_end * (1 + 1e-12)]
    s = np.array([np.interp(t, np.asarray(c["time_s"], float), np.asarray(c["settlement_m"], float)) for c in cols])
    return t, s


def comparisons(t, s_cols, s_cont, band, p_cols, p_cont, c, H, load, s_final, tv_min, tol_mean, tol_worst) -> dict:
    """The four blind checks (``workflows.crosscheck``'s settlement and pressure errors, for the columns' mean and
    for each column) and the band fraction (module docstring of ``blind_job``).  ``s_cont`` and ``band`` are the
    prediction at the record times ``t``; c (m^2/s) and H (m) give the predicted Tv = c t / H^2."""
    from workflows.crosscheck import pressure_error, settlement_error

    sel = c * t / H ** 2 >= tv_min
    if not sel.any():
        raise ValueError(f"[blind] t_end_tc: no record with Tv >= tv_min = {tv_min}; expected a longer run")

    def e_s(s):
        return settlement_error(t, s, t, s_cont, s_final, c, H, tv_min=tv_min).value

    e_each = np.array([e_s(s) for s in s_cols])
    p_each = np.array([pressure_error(p, p_cont, load).value for p in p_cols])
    pm = np.nanmean(p_cols, axis=0)           # a slab without a pore in every column stays NaN: left out
    inside = (s_cols[:, sel] >= band[0][sel] - 1e-12) & (s_cols[:, sel] <= band[1][sel] + 1e-12)
    return dict(settlement_mean=e_s(s_cols.mean(axis=0)), pressure_mean=pressure_error(pm, p_cont, load).value,
                settlement_each=e_each, pressure_each=p_each, settlement_worst=float(e_each.max()),
                pressure_worst=float(p_each.max()), band_fraction=float(inside.mean()), n_selected=int(sel.sum()),
                tol_mean=tol_mean, tol_worst=tol_worst)


def write_results(ctx, tables, bl: dict, up: dict, sched: dict, pred: dict, cols: list, wall: dict) -> None:
    from upscaling.tables import write_stress_tables

    s = ctx.scene
    b = s["blind"]
    res = ctx.results
    q = float(b["load_pa"])
    write_stress_tables(res, tables)
    for k in ("r_bottom", "r_top", "E_bottom_pa", "E_interior_pa", "E_top_pa", "E_column_pa", "solid_fraction", "k0"):
        res.put(f"/upscaling/boundary_layers/{k}", np.array([x[k] for x in up["boundary"]], float),
                unit="Pa" if k.endswith("_pa") else "-", doc=f"{k} of each platen-layer test column (seeds order)")
    res.attrs("/upscaling/boundary_layers", seeds=[int(x) for x in b["boundary_seeds"]],
              thickness_m=float(bl["thickness_m"]), layer_diameters=float(b["boundary_layer_diameters"]),
              **{k: float(bl[k]) for k in ("r_bottom", "r_top") if np.isfinite(bl[k])},
              **{k + "_std": float(bl[k + "_std"]) for k in ("r_bottom", "r_top") if np.isfinite(bl[k + "_std"])})
    t, s_cols = common_records(cols)
    s_cont = np.interp(t, pred["time_s"], pred["settlement_m"])
    band = np.vstack([np.interp(t, pred["time_s"], pred["band_m"][i]) for i in range(2)])
    p_cols = np.array([np.asarray(c["pressure_profiles_pa"], float) for c in cols])
    p_cont = np.asarray(pred["pressure_pa"], float)
    tv = pred["c_m2_s"] * t / pred["height_m"] ** 2
    cmp = comparisons(t, s_cols, s_cont, band, p_cols, p_cont, pred["c_m2_s"], pred["height_m"], q,
                      pred["s_final_m"], b["tv_min"], b["tolerance_mean"], b["tolerance_worst"])
    H = pred["height_m"]
    centres = 0.5 * (pred["slab_edges_m"][1:] + pred["slab_edges_m"][:-1])
    res.put(f"{G}/time_s", t, unit="s", doc="grain-column record times (the first column's)")
    res.put(f"{G}/tv", tv, unit="-", doc="predicted time factor c t / H^2")
    res.put(f"{G}/settlement_grain_m", s_cols, unit="m", doc="top-platen settlement of each column (ncol, nt)")
    res.put(f"{G}/settlement_continuum_m", s_cont, unit="m", doc="the continuum prediction")
    res.put(f"{G}/settlement_continuum_band_m", band, unit="m",
            doc="95 % prediction interval of one column (2, nt): the tables at -/+ "
                f"{pred['band_factor_tables']:.3g} seed sd and the platen ratios at -/+ "
                f"{pred['band_factor_ratios']:.3g} of theirs, added in quadrature (upscaling.handover)")
    res.put(f"{G}/profile_time_s", np.asarray(pred["profile_time_s"], float), unit="s")
    res.put(f"{G}/slab_depth_m", H - centres, unit="m", doc="slab centres below the top platen")
    res.put(f"{G}/pressure_grain_pa", p_cols, unit="Pa", nan_means="a slab without a pore at that time",
            doc="slab-mean excess pore pressure of each column (ncol, ntp, ns; slabs bottom up)")
    res.put(f"{G}/pressure_continuum_pa", p_cont, unit="Pa", doc="slab-mean excess pressure, predicted (ntp, ns)")
    res.put(f"{G}/pressure_continuum_band_pa", np.asarray(pred["pressure_band_pa"], float), unit="Pa",
            doc="95 % prediction interval of one column's slab pressures (2, ntp, ns), as the settlement band")
    res.put(f"{G}/settlement_error_each", cmp["settlement_each"], unit="-")
    res.put(f"{G}/pressure_error_each", cmp["pressure_each"], unit="-")
    res.put(f"{G}/continuum_iterations", pred["iterations"], unit="-", doc="Picard iterations per time step")
    # quasi-static: consolidation time against the compression-wave transit time H / sqrt(E_oed / rho_bulk)
    rl = tables["reloading"]
    rho = (1.0 - float(np.mean(rl["porosity"]))) * float(s["packing"]["density_kg_m3"])
    t_wave = H / np.sqrt(float(np.min(rl["constrained_modulus_pa"])) / rho)
    ratio = [float(pred["Tc_s"]) / t_wave]
    res.attrs(G, load_pa=q, column_grains=int(b["column_grains"]), rve_grains=int(b["rve_grains"]),
              rve_seeds=[int(x) for x in b["rve_seeds"]], column_seeds=[int(x) for x in b["column_seeds"]],
              boundary_seeds=[int(x) for x in b["boundary_seeds"]], Tc_s=float(pred["Tc_s"]),
              c_m2_s=float(pred["c_m2_s"]), height_m=float(H), s_final_m=float(pred["s_final_m"]),
              s_interior_m=float(pred["s_interior_m"]), boundary_share=float(pred["boundary_share"]),
              column_heights_m=[float(c["height_m"]) for c in cols],
              column_dt_s=[float(c["dt_s"]) for c in cols], column_steps=[int(c["steps"]) for c in cols],
              column_wall_s=[float(c["column_wall_s"]) for c in cols],
              band_factor_tables=float(pred["band_factor_tables"]),
              band_factor_ratios=float(pred["band_factor_ratios"]),
              **({"tc_over_wave_transit": min(ratio)} if ratio else {}),
              **{f"wall_{k}_s": v for k, v in wall.items()})
    sel = f"{cmp['n_selected']} record times with predicted Tv >= {b['tv_min']}"
    for name, key, tol in (("blind_settlement_mean", "settlement_mean", b["tolerance_mean"]),
                           ("blind_pressure_mean", "pressure_mean", b["tolerance_mean"]),
                           ("blind_settlement_worst", "settlement_worst", b["tolerance_worst"]),
                           ("blind_pressure_worst", "pressure_worst", b["tolerance_worst"])):
        what = ("max |s_grain - s_continuum| / s_final over " + sel) if "settlement" in key else \
            "max |p_grain - p_continuum| / q over the profile times and slabs"
        who = "the mean of the columns" if key.endswith("mean") else "the worst column"
        res.check(name, cmp[key], float(tol), cmp[key] <= tol, f"{who}: {what}", comparison="<=")
    res.check("blind_band", cmp["band_fraction"], 1.0, cmp["band_fraction"] >= 1.0,
              f"fraction of the columns' settlement records ({sel}) inside the continuum band", comparison=">=")
    log.info("blind: settlement mean %.2f %% worst %.2f %%; pressure mean %.2f %% worst %.2f %% (of s_final / q); "
             "band %.0f %%", 100 * cmp["settlement_mean"], 100 * cmp["settlement_worst"],
             100 * cmp["pressure_mean"], 100 * cmp["pressure_worst"], 100 * cmp["band_fraction"])


def report(h5, rep) -> None:
    g = h5[G]
    plt = pyplot()
    t, tv = g["time_s"][()], g["tv"][()]
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    sc, band = g["settlement_continuum_m"][()], g["settlement_continuum_band_m"][()]
    for i, s in enumerate(g["settlement_grain_m"][()]):
        ax[0].plot(tv, s * 1e6, lw=0.8, alpha=0.7, label="grain columns" if i == 0 else None)
    ax[0].fill_between(tv, band[0] * 1e6, band[1] * 1e6, color="k", alpha=0.15, label="continuum band")
    ax[0].plot(tv, sc * 1e6, "k-", lw=2, label="continuum (blind)")
    ax[0].set_xscale("log")
    ax[0].set_xlabel("predicted Tv = c t / H^2")
    ax[0].set_ylabel("settlement (um)")
    ax[0].legend()
    q = float(g.attrs["load_pa"])
    depth = g["slab_depth_m"][()]
    pg, pc = g["pressure_grain_pa"][()], g["pressure_continuum_pa"][()]
    c, H = float(g.attrs["c_m2_s"]), float(g.attrs["height_m"])
    for k, tp in enumerate(g["profile_time_s"][()]):
        line, = ax[1].plot(pc[k] / q, depth * 1e3, "-", lw=2, label=f"Tv = {c * tp / H ** 2:.2g}")
        ax[1].plot(np.nanmean(pg[:, k], axis=0) / q, depth * 1e3, "o", color=line.get_color())
    ax[1].invert_yaxis()
    ax[1].set_xlabel("excess pore pressure / q (lines: continuum, dots: mean of the columns)")
    ax[1].set_ylabel("depth below the top platen (mm)")
    ax[1].legend()
    rep.section("Blind prediction", "The continuum runs on the RVE tables and the platen-layer tests only "
                "(other seeds); the columns are never read by it.  Boundary share of the final settlement: "
                f"{100 * float(g.attrs['boundary_share']):.1f} % (a seabed has no platen).")
    rep.figure(fig, "blind", "Grain columns against the blind continuum prediction and its band")
    rows = [[name, float(h5["checks"][name].attrs["value"]), float(h5["checks"][name].attrs["tolerance"]),
             bool(h5["checks"][name].attrs["passed"])] for name in sorted(h5["checks"]) if name.startswith("blind")]
    rep.table("Blind checks", ["check", "value", "tolerance", "passed"], rows)
