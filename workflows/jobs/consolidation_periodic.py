"""The ``consolidation`` scene on a laterally periodic column (``[consolidation] column = "periodic"``): free grains
in a strip periodic in x (no side walls: uniaxial strain without wall friction), a dead load on the top platen,
drained top, sealed base (``grainscale.periodic_column``, ``grainscale.column_fluid``), against 1D Terzaghi for
that load and the column's own parameters.

Parameters (``periodic_column.measure_parameters`` on the column itself, dry, at rest after the preload):
``E_oed = q H / s_final`` from a drained (dry) load step q on a copy, so E_oed includes the compliance of the
platen layers; b = pore area lost / column area lost in that step; k from a steady Darcy solve on the network;
``M = Kf / phi``.  Terzaghi (one drained face, Biot with alpha = 1; Verruijt 2013 ch. 15):

    c = (k / mu) / (b / E_oed + 1 / M),   Tv = c t / H^2,   B = b M / (b M + E_oed),   p0 = B q
    s(t) = s_u + (s_final - s_u) U(Tv),   s_u = q H / (E_oed + b M)   (undrained, instantaneous)
    p_slab(t) = p0 mean_{slab} sum_m 2/M_m sin(M_m z/H) exp(-M_m^2 Tv),   M_m = (2m + 1) pi / 2

(z from the drained top, ``consolidation_reference.terzaghi_pressure``).  The slabs are equal slabs of the initial
column height (``ColumnFluid.slab_pressures``: area-weighted, the drained pores excluded), sampled at every record
time, so the whole p(z, t) is compared, not an early window.  Checks (``/checks``): ``terzaghi_settlement`` =
max over records with Tv >= 0.02 of |s - s_T| / s_final, ``terzaghi_pressure`` = max over records with Tv >= 0.02
and slabs of |p - p_T| / q, both against ``[consolidation] terzaghi_tolerance``.  Before Tv = 0.02 the compression
wave (transit ``t_wave = H / sqrt(E_oed / rho_bulk)``, reported with ``Tc / t_wave``) is still crossing the column.

Stress-strain curves (the seed's Figure 7): vertical total stress = the platen's dead load (base + q), effective
stress = total - the mean pore pressure of the column (area-weighted over every pore), both against the vertical
strain ``s / H``; the drained skeleton line ``sigma' = base + E_oed eps`` is stored with them.

The single-modulus Terzaghi is an approximation of this column: the layers within a few diameters of the platens
are softer than the interior (``upscaling.boundary_layers``).  The strain profile of the same dry step is measured
here too (``strain_profile``: the grains' vertical displacement fitted per slab) and its top and bottom slab
moduli over the column's mean are stored (``E_slab_pa``, ``platen_softness_top``, ``platen_softness_bottom``).
"""
from __future__ import annotations

import logging

import numpy as np

from workflows.jobs.consolidation_reference import terzaghi_degree, terzaghi_pressure
from workflows.jobs.fluid_setup import SEDIMENT_DAMPING, column_fluid_spec

log = logging.getLogger(__name__)

__all__ = ["run_periodic_consolidation", "periodic_checks", "store_periodic", "strain_profile", "TV_MIN"]

TV_MIN = 0.02          # the comparison window starts here (the undrained wave has crossed the column)


def _column_spec(packing: dict, across: float) -> dict:
    return dict(grains=int(packing["grains"]), across=float(across), radius_m=packing["radius_m"],
                polydispersity=packing.get("polydispersity", 0.2),
                normal_stiffness_n_per_m=packing.get("normal_stiffness_n_per_m", 1e7),
                friction=packing.get("friction", 0.3), density_kg_m3=packing.get("density_kg_m3", 2650.0),
                compaction_stress_pa=float(packing["compaction_stress_pa"]), damping=SEDIMENT_DAMPING)


def strain_profile(sim, load_pa: float, slabs: int) -> np.ndarray:
    """Modulus of each of ``slabs`` equal slabs of the dry column ``sim`` in a drained step ``load_pa`` on a
    copy: the grains' vertical displacement u(y) is fitted by a line in each slab (least squares), strain =
    -du/dy, ``E_slab = load / strain`` (Pa)."""
    from grainscale.periodic_column import copy_column, relax

    c = copy_column(sim)
    pl = c.effects[0]
    yb, H = float(pl.y[0]), float(pl.height)
    y0 = c.grains.pos[:, 1].copy()
    pl.load_pa += float(load_pa)
    relax(c)
    u = c.grains.pos[:, 1] - y0
    edges = np.linspace(0.0, H, int(slabs) + 1)
    which = np.clip(np.searchsorted(edges, y0 - yb) - 1, 0, int(slabs) - 1)
    E = np.empty(int(slabs))
    for i in range(int(slabs)):
        sel = which == i
        slope = np.polyfit(y0[sel], u[sel], 1)[0]
        E[i] = float(load_pa) / max(-slope, 1e-300)
    return E


def run_periodic_consolidation(packing: dict, fluid: dict, cfg: dict, seed: int = 0, tick=None) -> dict:
    """Prepare the column, measure its parameters, consolidate under the dead load and compare with Terzaghi
    (module docstring).  ``cfg``: the ``[consolidation]`` section."""
    from grainscale.periodic_column import (column_packing, consolidation_column, copy_column,
                                            measure_parameters, overconsolidate)
    from workflows.jobs.fluid_start import check_step_budget

    q = float(cfg["load_pa"])
    base = float(packing["compaction_stress_pa"])
    sim = column_packing(**_column_spec(packing, cfg["across_diameters"]), seed=int(seed))
    overconsolidate(sim, base, base + float(cfg["preload_ratio"]) * q)
    ufr0 = float(sim.unbalanced_force_ratio())
    fl_spec = column_fluid_spec(fluid, packing["radius_m"])
    par = measure_parameters(sim, q, fl_spec)
    slabs = int(cfg["slabs"])
    E_slab = strain_profile(sim, q, slabs)
    Tc, H = par["Tc_s"], par["H_m"]
    t_end = float(cfg["t_end_tc"]) * Tc
    check_step_budget(float(cfg["t_end_tc"]), Tc, float(cfg["dt_fraction"]) * sim.dt_crit, int(cfg["max_steps"]),
                      par["permeability_m2"], fluid)
    col = copy_column(sim)
    ticks = []

    def on_tick():
        fl, pl = col.effects[-1], col.effects[0]
        ticks.append((col.time, float(pl.y[1]), fl.mean_pressure(), float(pl.load_pa)))
        if tick is not None:
            tick()

    records = int(cfg["records"])
    times = t_end * np.arange(1, records + 1) / records
    y_top0, t0 = float(col.effects[0].y[1]), col.time
    out = consolidation_column(col, q, fl_spec, t_end, profile_times=times, slabs=slabs, records=records,
                               dt_fraction=float(cfg["dt_fraction"]), tick=on_tick)
    tk = np.asarray(ticks)
    res = dict(out, **{k: v for k, v in par.items()}, E_slab_pa=E_slab, unbalanced_force_ratio_at_start=ufr0,
               load=q, base_pa=base, grains=int(sim.grains.n))
    res.update(_against_terzaghi(out, par, q, slabs))
    # stress-strain (Figure 7): t = 0 before the load, then every tick
    eps = np.concatenate([[0.0], (y_top0 - tk[:, 1]) / H])
    total = np.concatenate([[base], tk[:, 3]])
    pm = np.concatenate([[0.0], tk[:, 2]])
    res.update(stress_time_s=np.concatenate([[0.0], tk[:, 0] - t0]), vertical_strain=eps,
               total_stress_pa=total, mean_pore_pressure_pa=pm, effective_stress_pa=total - pm,
               drained_skeleton_stress_pa=base + par["E_oed_pa"] * eps,
               platen_softness_top=float(E_slab[-1] / par["E_oed_pa"]),
               platen_softness_bottom=float(E_slab[0] / par["E_oed_pa"]))
    return res


def _against_terzaghi(out: dict, par: dict, q: float, slabs: int) -> dict:
    Tc, H, B, E, bM = par["Tc_s"], par["H_m"], par["B"], par["E_oed_pa"], par["volume_coupling"] * par["M_pa"]
    s_f = par["s_final_m"]
    s_u = q * H / (E + bM)
    Tv = out["time_s"] / Tc
    s_T = s_u + (s_f - s_u) * terzaghi_degree(Tv)
    s_T[0] = 0.0                                        # before the load
    e = np.linspace(0.0, 1.0, slabs + 1)                # slab edges / H above the base; z/H = 1 - y/H
    Tvp = out["profile_time_s"] / Tc
    p_T = np.stack([B * q * terzaghi_pressure(Tvp, 1.0 - e[i + 1], 1.0 - e[i]) for i in range(slabs)], axis=1)
    P = out["pressure_profiles_pa"]
    sel, selp = Tv >= TV_MIN, Tvp >= TV_MIN
    ds = np.abs(out["settlement_m"] - s_T)
    dp = np.abs(P - p_T)
    # the deep (base) slab right after loading: the window where Terzaghi's base-slab pressure is >= 0.99 B q
    early = p_T[:, 0] >= 0.99 * B * q
    deep = float(abs(P[early, 0].max() - p_T[early, 0].max()) / q) if early.any() else float("nan")
    return dict(Tv=Tv, settlement_terzaghi_m=s_T, Tv_profile=Tvp, pressure_terzaghi_pa=p_T,
                terzaghi_settlement=float(ds[sel].max() / s_f), terzaghi_pressure=float(dp[selp].max() / q),
                settlement_rms=float(np.sqrt(np.mean(ds[sel] ** 2)) / s_f),
                pressure_rms=float(np.sqrt(np.mean(dp[selp] ** 2)) / q),
                settlement_final_ratio=float(out["settlement_m"][-1] / s_T[-1]),
                deep_pressure_early=deep, tv_early_end=float(Tvp[early].max()) if early.any() else 0.0,
                s_undrained_m=s_u, p0_pa=B * q)


def periodic_checks(res: dict, tol: float) -> list:
    return [("terzaghi_settlement", res["terzaghi_settlement"], tol, res["terzaghi_settlement"] <= tol,
             f"max |s - s_Terzaghi| / s_final over the records with Tv >= {TV_MIN} (dead load, periodic column, "
             f"E_oed {res['E_oed_pa']:.4g} Pa from the column's dry step, s_final {res['s_final_m']:.4g} m; the "
             f"column's settlement at the end is {res['settlement_final_ratio']:.4f} x Terzaghi's)"),
            ("terzaghi_pressure", res["terzaghi_pressure"], tol, res["terzaghi_pressure"] <= tol,
             f"max |p_slab - p_Terzaghi| / q over the records with Tv >= {TV_MIN} and the "
             f"{res['pressure_profiles_pa'].shape[1]} slabs (p0 = B q, B = {res['B']:.4f})")]


_UNITS = {"time_s": "s", "settlement_m": "m", "settlement_terzaghi_m": "m", "profile_time_s": "s",
          "pressure_profiles_pa": "Pa", "pressure_terzaghi_pa": "Pa", "slab_centre_m": "m", "top_fluid_share": "-",
          "Tv": "-", "Tv_profile": "-", "E_slab_pa": "Pa", "stress_time_s": "s", "vertical_strain": "-",
          "total_stress_pa": "Pa", "mean_pore_pressure_pa": "Pa", "effective_stress_pa": "Pa",
          "drained_skeleton_stress_pa": "Pa"}
_DOCS = {"time_s": "record times from the load step", "settlement_m": "settlement of the top platen",
         "settlement_terzaghi_m": "Terzaghi settlement for the dead load (s_u + (s_final - s_u) U(Tv))",
         "profile_time_s": "times of the slab pressures (every record)",
         "pressure_profiles_pa": "area-weighted pore pressure of each slab (times, slabs; slab 0 at the base)",
         "pressure_terzaghi_pa": "Terzaghi's slab-averaged pressure, p0 = B q (times, slabs)",
         "slab_centre_m": "slab centres above the base platen", "Tv": "c t / H^2 at the records",
         "Tv_profile": "c t / H^2 at the slab-pressure times",
         "top_fluid_share": "fluid share of the top platen's load at the slab-pressure times",
         "E_slab_pa": "drained modulus of each slab in the dry step (grain displacements; slab 0 at the base)",
         "stress_time_s": "times of the stress-strain samples (0 = before the load)",
         "vertical_strain": "settlement / column height", "total_stress_pa": "vertical total stress (platen load)",
         "mean_pore_pressure_pa": "area-weighted mean pore pressure of the column",
         "effective_stress_pa": "vertical effective stress = total - mean pore pressure",
         "drained_skeleton_stress_pa": "drained skeleton line base + E_oed strain"}


def store_periodic(ctx, res: dict, tol: float) -> None:
    """Curves under /grainscale/fluid/consolidation_periodic, scalars as its attributes, the two checks."""
    g = "/grainscale/fluid/consolidation_periodic"
    store = ctx.results
    for k, unit in _UNITS.items():
        store.put(f"{g}/{k}", np.asarray(res[k], float), unit=unit, doc=_DOCS[k])
    scal = {k: float(v) for k, v in res.items() if isinstance(v, (int, float, np.floating, np.integer))
            and not isinstance(v, bool)}
    store.attrs(g, **scal, grains_free=True, load_control="dead", column="periodic")
    for c in periodic_checks(res, tol):
        store.check(*c, comparison="<=")
    store.flush()
    log.info("consolidation (periodic column, %d grains, dead load): settlement %.2f %% of s_final, p(z, t) %.2f %% "
             "of the load over Tv >= %.2f (tolerance %.1f %%); Tc / t_wave = %.0f; platen slabs E / E_oed = %.3f "
             "(top), %.3f (base)", res["grains"], 100 * res["terzaghi_settlement"], 100 * res["terzaghi_pressure"],
             TV_MIN, 100 * tol, res["Tc_over_t_wave"], res["platen_softness_top"], res["platen_softness_bottom"])


def _keys():
    from workflows.schema import Key
    return [
        Key("column", "str", "walled", "the column: 'walled' (a walled box, the top wall load-controlled by "
            "load_control) or 'periodic' (laterally periodic strip, free grains, dead-loaded top platen, "
            "workflows.jobs.consolidation_periodic; [packing] grains sets its size, aspect is not read)",
            choices=("walled", "periodic")),
        Key("across_diameters", "float", 20.0, "periodic column: width in mean grain diameters", lo=4.0, hi=1000.0),
        Key("slabs", "int", 5, "periodic column: horizontal slabs of p(z, t)", lo=2, hi=200),
        Key("records", "int", 200, "periodic column: settlement and slab-pressure records", lo=10, hi=100000),
        Key("dt_fraction", "float", 0.5, "periodic column: DEM step of the consolidation over the contact critical "
            "step (quasi-static: 0.5 moves settlement and pressure by < 6e-4, benchmarks/bench_column_step.py)",
            lo=0.0, lo_open=True, hi=1.0),
        # 3 % of s_final / of q: the budget of a 600-1000-grain column against a single-modulus Terzaghi.  Its
        # parts: the step (dt_fraction 0.5: < 6e-4), the slab sampling (5 slabs of ~100-200 pores: the pressure of
        # a slab fluctuates by ~1e-3 q at rest, the sealed-drift bound of the walled scenes), the parameters
        # measured once on the same column (E_oed, b, k from one step: exact for this packing up to the dry
        # step's path, no seed scatter), leaving ~2 % for the 1D single-modulus idealisation (the platen layers).
        Key("terzaghi_tolerance", "float", 0.03, "periodic column: tolerance of terzaghi_settlement (fraction of "
            "s_final) and terzaghi_pressure (fraction of the load) over Tv >= 0.02", lo=0.0, lo_open=True),
    ]


PERIODIC_KEYS = _keys()


def run_periodic_job(ctx, c: dict) -> None:
    """``_run_cons`` of ``fluid_job`` with ``column = "periodic"``."""
    s = ctx.scene
    res = run_periodic_consolidation(s["packing"], s["fluid"], c, seed=ctx.seed)
    store_periodic(ctx, res, float(c["terzaghi_tolerance"]))


def with_periodic(report):
    """The consolidation report ``report`` followed by the periodic column's figures (settlement, p(z, t) and the
    stress-strain curves against Terzaghi) when the run has them."""
    def both(h5, rep):
        g = h5.get("grainscale/fluid/consolidation_periodic")
        if g is None:
            return report(h5, rep)
        from workflows.report import pyplot, report_checks
        plt = pyplot()
        rep.section("consolidation (periodic column)", ", ".join(
            f"{k} = {v:.4g}" for k, v in g.attrs.items() if isinstance(v, float)))
        fig, ax = plt.subplots(1, 3, figsize=(15, 4))
        ax[0].plot(g["Tv"][()], g["settlement_m"][()], "-", label="grains")
        ax[0].plot(g["Tv"][()], g["settlement_terzaghi_m"][()], "--", label="Terzaghi")
        ax[0].set_xlabel("Tv")
        ax[0].set_ylabel("settlement (m)")
        tvp, P, PT = g["Tv_profile"][()], g["pressure_profiles_pa"][()], g["pressure_terzaghi_pa"][()]
        for i in range(P.shape[1]):
            ax[1].plot(tvp, P[:, i], "-", color=f"C{i}", label=f"slab {i}")
            ax[1].plot(tvp, PT[:, i], "--", color=f"C{i}")
        ax[1].set_xlabel("Tv")
        ax[1].set_ylabel("slab pressure (Pa), Terzaghi dashed")
        eps = g["vertical_strain"][()]
        for k, st in (("total_stress_pa", "-"), ("effective_stress_pa", "-"), ("drained_skeleton_stress_pa", ":")):
            ax[2].plot(eps, g[k][()], st, label=k)
        ax[2].set_xlabel("vertical strain")
        ax[2].set_ylabel("vertical stress (Pa)")
        for a in ax:
            a.legend(fontsize=8)
        rep.figure(fig, "consolidation_periodic", "settlement, p(z, t) and stress-strain vs Terzaghi (Fig. 7)")
        report_checks(h5, rep)
    return both
