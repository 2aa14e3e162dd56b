"""Bond breakage under fluid pressure, and gas invading a water-saturated packing -- capillary invasion versus
fracturing (seed quarterly report, Subtasks 4.2 and 4.3).

``regime-map``: a sweep of grain size and confining stress (``workflows.ensemble.run_ensemble``) of small
gas-invasion runs (kn scaled with the stress, so the relative overlap is the same), with an optional
injection-rate axis (``rate_factors``: each point also run with ``injection = "rate"`` at each factor); regime
against the fracturing number N_f and in the (N_f, Ca*) plane (``grainscale.fracture.modified_capillary_number``
at the injection Darcy velocity: imposed Q / W for rate runs, the mean gas-volume growth for the ramp);
check, on the pressure-ramp runs: every run with N_f >= 1 fractures and none with N_f <= 0.02.

results.h5: ``/grainscale/fracture/regime/...`` and ``/checks/...``.
"""
from __future__ import annotations

import time

import numpy as np

from workflows.jobs.fluid_setup import PACKING
from workflows.jobs.gas_invasion_job import GAS, run_gas_invasion
from workflows.report import pyplot, report_checks
from workflows.schema import Key, Section

REGIME = Section("regime", [
    Key("radii_m", "floats", [1e-5, 1e-4, 1e-3], "mean grain radii of the sweep", unit="m"),
    Key("stresses_pa", "floats", [1e3, 1e4, 1e5], "confining stresses of the sweep", unit="Pa"),
    Key("grains", "int", 200, "grains per packing", lo=20, hi=5000),
    Key("steps", "int", 4000, "DEM steps of each ramp", lo=10),
    Key("stiffness_to_stress", "float", 1000.0, "kn / sigma' (m): the same relative overlap in every run",
        lo=1.0),
    Key("workers", "int", 0, "local processes (0: one per core)", lo=0),
    Key("rate_factors", "floats", [], "injection-rate axis: when given, every (radius, stress) point is run with "
        "injection = rate at each of these [gas] rate_factor values (empty: the pressure ramp only)", lo=0.0,
        lo_open=True),
    Key("pressure_ramp", "bool", True, "with rate_factors given, also run the pressure ramp at each point"),
], doc="sweep of grain size x confining stress (x injection rate) of small gas-invasion runs")


REGIME_KEYS = ("radius_m", "stress_pa", "fracturing", "fracturing_number", "modified_capillary_number",
               "opened_fraction", "reach_ratio", "entry_pressure_median", "steps_run", "breakthrough",
               "max_aperture_ratio", "run_time_s",
               # injection-rate axis and gas clusters (added with the rate axis; rate_factor 0: the pressure ramp)
               "rate_factor", "injection_rate_m2_s", "darcy_velocity", "n_clusters_max", "n_snapoffs",
               "gas_balance_rel")


def regime_task(radius_m, stress_pa, grains, steps, kn_ratio, gas, seed, rate_factor=None):
    """One point of the regime map (top-level: picklable for ``run_ensemble``); ``rate_factor`` None: the
    pressure ramp, else ``injection = "rate"`` at that factor.  Returns scalars."""
    packing = dict(PACKING.defaults(), grains=int(grains), radius_m=float(radius_m),
                   compaction_stress_pa=float(stress_pa), normal_stiffness_n_per_m=float(kn_ratio * stress_pa))
    g = dict(gas, confining_stress_pa=float(stress_pa), steps=int(steps), snapshots=1)
    if rate_factor is not None:
        g.update(injection="rate", rate_factor=float(rate_factor))
    out = run_gas_invasion(packing, g, seed=seed, snapshots=False)
    res = {k: float(out[k]) for k in REGIME_KEYS[2:]}
    res.update(radius_m=float(radius_m), stress_pa=float(stress_pa), regime=out["regime"])
    return res


def run_regime(ctx):
    from workflows.ensemble import run_ensemble

    s = ctx.scene
    r = s.get("regime", REGIME.defaults())
    gas = s.get("gas", GAS.defaults())
    gas = dict(GAS.defaults(), **gas)
    rates = [None] if not r["rate_factors"] else ([None] if r["pressure_ramp"] else []) + list(r["rate_factors"])
    tasks = [dict(radius_m=R, stress_pa=S, grains=r["grains"], steps=r["steps"], kn_ratio=r["stiffness_to_stress"],
                  gas=gas, seed=ctx.seed, rate_factor=q) for q in rates for R in r["radii_m"] for S in r["stresses_pa"]]
    t0 = time.perf_counter()
    res = run_ensemble(regime_task, tasks, scheduler=ctx.scheduler, workers=r["workers"] or None,
                       progress=ctx.progress)
    wall = time.perf_counter() - t0
    store = ctx.results
    for k in REGIME_KEYS:
        store.put(f"/grainscale/fracture/regime/{k}", np.array([x[k] for x in res]))
    store.attrs("/grainscale/fracture/regime", wall_time_s=wall, runs=len(res))
    # the published trend (Holtzman, Szulczewski & Juanes 2012): fracturing at large N_f, capillary at small.
    # Check: every run with N_f >= 1 fractures and every run with N_f <= 0.02 is capillary invasion (the
    # boundary lies in between; its place is read off the map, not asserted).
    # The check is made on the pressure-ramp runs (the whole sweep without a rate axis; all runs when
    # pressure_ramp = false); the rate runs are otherwise reported, against N_f and Ca*, without a pass/fail
    # claim (benchmarks/results/fracture.md).
    nf = np.array([x["fracturing_number"] for x in res])
    fr = np.array([x["fracturing"] for x in res]) > 0.5
    ramp = np.array([x["rate_factor"] for x in res]) == 0.0
    sel = ramp if ramp.any() else np.ones_like(ramp)
    hi, lo = (nf >= 1.0) & sel, (nf <= 0.02) & sel
    ok = bool(hi.any() and lo.any() and fr[hi].all() and not fr[lo].any())
    store.check("regime_trend_fracturing_number", float(ok), 1.0, ok,
                f"{'pressure-ramp' if ramp.any() else 'rate'} runs: N_f >= 1: {int(fr[hi].sum())}/{int(hi.sum())} "
                f"fracture; N_f <= 0.02: {int(fr[lo].sum())}/{int(lo.sum())} fracture (expected all / none)",
                comparison=">=")
    if (~ramp).any():
        hr, lr = (nf >= 1.0) & ~ramp, (nf <= 0.02) & ~ramp
        store.attrs("/grainscale/fracture/regime", rate_runs=int((~ramp).sum()),
                    rate_runs_high_nf_fracturing=f"{int(fr[hr].sum())}/{int(hr.sum())}",
                    rate_runs_low_nf_fracturing=f"{int(fr[lr].sum())}/{int(lr.sum())}")
    store.flush()


def report_regime(h5, rep):
    plt = pyplot()

    g = h5.get("grainscale/fracture/regime")
    if g is None:
        rep.section("regime-map", "no results")
        return
    R = g["radius_m"][()]
    S = g["stress_pa"][()]
    fr = g["fracturing"][()] > 0.5
    nf = g["fracturing_number"][()]
    ca = g["modified_capillary_number"][()]
    n = R.size
    rf = g["rate_factor"][()] if "rate_factor" in g else np.zeros(n)        # 0: pressure ramp
    ncl = g["n_clusters_max"][()] if "n_clusters_max" in g else np.ones(n)
    nsn = g["n_snapoffs"][()] if "n_snapoffs" in g else np.zeros(n)
    ramp = rf == 0.0
    text = f"{int(g.attrs['runs'])} runs in {g.attrs['wall_time_s']:.1f} s wall time"
    if (~ramp).any():
        text += (f"; injection-rate runs (rate factors {sorted(set(rf[~ramp].tolist()))}): N_f >= 1 fracturing "
                 f"{g.attrs['rate_runs_high_nf_fracturing']}, N_f <= 0.02 fracturing "
                 f"{g.attrs['rate_runs_low_nf_fracturing']} (reported, not checked)")
    rep.section("regime-map", text)
    rep.table("runs", ["radius (m)", "sigma' (Pa)", "injection", "N_f", "Ca*", "regime", "opened fraction",
                       "reach ratio", "gas clusters (max)", "snap-offs"],
              [[f"{a:.3g}", f"{b:.3g}", "ramp" if q == 0 else f"rate x{q:g}", f"{c:.3g}", f"{k:.3g}",
                "fracturing" if d else "capillary", f"{e:.2f}", f"{f_:.2f}", f"{m:.0f}", f"{z:.0f}"]
               for a, b, q, c, k, d, e, f_, m, z in zip(R, S, rf, nf, ca, fr, g["opened_fraction"][()],
                                                         g["reach_ratio"][()], ncl, nsn)])
    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    ax[0].scatter(2 * R[fr & ramp], S[fr & ramp], marker="^", c="tab:red", s=60, label="fracturing")
    ax[0].scatter(2 * R[~fr & ramp], S[~fr & ramp], marker="o", c="tab:blue", s=60, label="capillary invasion")
    d = np.logspace(np.log10(2 * R.min()) - 0.5, np.log10(2 * R.max()) + 0.5, 50)
    for N in (0.1, 1.0, 10.0):
        ax[0].plot(d, 0.072 / (0.3 * N * d), "k:", lw=0.8)
        ax[0].text(d[0], 0.072 / (0.3 * N * d[0]), f"N_f={N:g}", fontsize=7, clip_on=True)
    ax[0].set_xscale("log")
    ax[0].set_yscale("log")
    ax[0].set_ylim(S.min() / 3, S.max() * 3)
    ax[0].set_xlabel("grain diameter d (m)")
    ax[0].set_ylabel("confining stress (Pa)")
    ax[0].set_title("pressure ramp", fontsize=9)
    ax[0].legend(fontsize=8)
    ax[1].semilogx(nf[ramp], g["reach_ratio"][()][ramp], "o", label="pressure ramp")
    if (~ramp).any():
        ax[1].semilogx(nf[~ramp], g["reach_ratio"][()][~ramp], "s", mfc="none", label="rate")
        ax[1].legend(fontsize=8)
    ax[1].set_xlabel("fracturing number N_f = gamma / (mu sigma' d)")
    ax[1].set_ylabel("opened-path reach / invaded extent")
    # the (N_f, Ca*) plane: marker shape = injection (ramp / rate factor), colour = regime
    cap = np.maximum(ca, 1e-3)        # Ca* = 0 (nothing invaded under the ramp) drawn at the floor
    shapes = ["o", "s", "D", "v", "P", "X"]
    for k, q in enumerate(sorted(set(rf.tolist()))):
        m = rf == q
        lab = "ramp" if q == 0 else f"rate x{q:g}"
        mk = shapes[k % len(shapes)]
        ax[2].scatter(nf[m & fr], cap[m & fr], marker=mk, c="tab:red", s=50, label=f"{lab}: fracturing")
        ax[2].scatter(nf[m & ~fr], cap[m & ~fr], marker=mk, facecolors="none", edgecolors="tab:blue", s=50,
                      label=f"{lab}: capillary")
    ax[2].set_xscale("log")
    ax[2].set_yscale("log")
    ax[2].set_xlabel("fracturing number N_f")
    ax[2].set_ylabel("modified capillary number Ca* = (mu u d / k) / delta pc")
    ax[2].legend(fontsize=6)
    rep.figure(fig, "regime_map", "Regime map: capillary invasion vs fracturing against the grain size and "
               "confining stress (pressure ramp), against N_f, and in the (N_f, Ca*) plane (all runs)")
    report_checks(h5, rep)


JOBS = {
    "regime-map": ([GAS, REGIME], (), run_regime, report_regime),
}
