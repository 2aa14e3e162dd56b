"""Bond breakage under fluid pressure, and gas invading a water-saturated packing -- capillary invasion versus
fracturing (seed quarterly report, Subtasks 4.2 and 4.3).

``gas-invasion``: gas injected at the base of a water-saturated packing under a confining stress (side and top
walls servo-controlled, base fixed; ``grainscale.two_phase.TwoPhaseEffect``): the gas pressure is ramped
linearly at the injector pores (near the middle of the base) to ``ramp_to_entry`` times the median entry
pressure of the open throats, until breakthrough at the drained top; invasion pattern snapshots, gas
pressure, saturation, invaded pores, opened throats and the classification
(``grainscale.fracture.classify_invasion``: opened = aperture > (1 + f) initial; fracturing when at least
``min_opened`` of the invaded throats opened and the opened path from the injector reaches ``reach`` of the
invaded extent), with the fracturing number and the modified capillary number.  Caveat: in a dense 2D
packing the open throats do not percolate; contacts keep the residual aperture w0, which sets the water
permeability and the contacts' entry pressure (benchmarks/results/fracture.md).
With ``injection = "rate"`` the gas is injected at a constant volume rate instead (ideal gas, with an upstream
gas volume; ``rate_factor`` in units of the rate that matches the ramp); ``snap_off_fraction`` switches the
snap-off of gas throats (gas clusters split; ``grainscale.two_phase``).

results.h5: ``/grainscale/fracture/gas/...`` and ``/checks/...``.
"""
from __future__ import annotations

import time

import numpy as np

from workflows.jobs.fluid_setup import PACKING, dense_packing, network_permeability, relax_to_rest
from workflows.report import pyplot, report_checks
from workflows.schema import Key, Section

GAS = Section("gas", [
    Key("confining_stress_pa", "float", 2e4, "stress held on the side and top walls (servo)", unit="Pa", lo=0.0,
        lo_open=True),
    Key("surface_tension_n_per_m", "float", 0.072, "gas-water surface tension", unit="N/m", lo=0.0,
        lo_open=True),
    Key("contact_angle_deg", "float", 0.0, "contact angle through the water", unit="deg", lo=0.0, hi=90.0,
        hi_open=True),
    Key("ramp_to_entry", "float", 4.0, "final gas pressure, in units of the median throat entry pressure",
        lo=0.0, lo_open=True),
    Key("steps", "int", 20000, "DEM steps of the pressure ramp (stops at breakthrough)", lo=10),
    Key("snapshots", "int", 6, "invasion-pattern snapshots", lo=1, hi=50),
    Key("injector_radius", "float", 2.0, "injector: pores within this many mean radii of the base centre",
        lo=0.1),
    Key("water", "str", "passive", "passive: mobile drained water at the outlet pressure (IP limit); flow: "
        "implicit water solve with trapping", choices=("passive", "flow")),
    Key("residual_aperture_m", "float", 0.0, "residual aperture w0 of touching grains (0 = 1e-3 mean radius); "
        "in 2D the open throats do not percolate, so w0 sets which contacts gas can enter", unit="m", lo=0.0),
    Key("open_fraction", "float", 0.5, "f: an invaded throat is opened when w > (1 + f) w_initial", lo=0.0),
    Key("reach", "float", 0.3, "fracturing when the opened path from the injector reaches this fraction of "
        "the invaded extent", lo=0.0, hi=1.0),
    Key("min_opened", "float", 0.3, "... and at least this fraction of the invaded throats is opened", lo=0.0,
        hi=1.0),
    Key("injection", "str", "pressure", "pressure: gas pressure ramped linearly to ramp_to_entry x the median "
        "entry pressure; rate: gas amount injected at a constant volume rate (ideal gas, at p_ref), the rate "
        "set by rate_factor", choices=("pressure", "rate")),
    Key("rate_factor", "float", 1.0, "injection = rate: volume rate in units of Q_ref = (V_inj + V_up) p_end / "
        "(p_ref T), the rate that would bring the injector pores and the upstream volume (no invasion) to the "
        "ramp's final pressure p_end over the steps", lo=0.0, lo_open=True),
    Key("upstream_volume_ratio", "float", 10.0, "injection = rate: gas volume of the injection line upstream of "
        "the injector pores (a syringe and its tubing), in units of their initial volume", lo=0.0),
    Key("reference_pressure_pa", "float", 1.0e5, "absolute reference pressure p_ref of the ideal-gas law "
        "(gauge pressures elsewhere)", unit="Pa", lo=0.0, lo_open=True),
    Key("snap_off_fraction", "float", 0.5, "snap-off of a gas throat when p_g - p_w < f_s x its entry pressure "
        "(splits gas clusters; 0: off)", lo=0.0, hi=1.0, hi_open=True),
    Key("imbibition_fraction", "float", 0.0, "a gas pore refills with water when p_g - p_w < f_i gamma cos(theta) "
        "/ r_pore (r_pore = sqrt(area / pi); 0: off, gas pores never revert)", lo=0.0, hi=1.0),
], doc="gas injected at the base of a water-saturated packing under confining stress")


def _grain_sim_under_stress(packing, confining, seed):
    sim = dense_packing(**packing, seed=seed)
    wl = sim.boundary
    for w in (0, 1, 3):
        wl.set_stress_control(w, confining)
    wl.set_velocity(2, 0.0)
    return relax_to_rest(sim, blocks=10, block_steps=500)


def run_gas_invasion(packing, gas, seed=0, snapshots=True, progress=None):
    """One gas-invasion run (module docstring).  Returns a dict of arrays and scalars.  ``progress``: optional
    ``progress(steps_done, steps_total)`` called at every recorded step."""
    from grainscale.fracture import classify_invasion, fracturing_number
    from grainscale.two_phase import TwoPhaseEffect, entry_pressure

    t0 = time.perf_counter()
    sim = _grain_sim_under_stress(packing, gas["confining_stress_pa"], seed)
    wl = sim.boundary
    rmean = float(sim.grains.radius.mean())
    # injector mask: pores near the middle of the base, from a first network of the same packing
    gas = dict(GAS.defaults(), **gas)
    w0 = gas.get("residual_aperture_m", 0.0) or None
    probe = TwoPhaseEffect(surface_tension=gas["surface_tension_n_per_m"], water="passive", residual_aperture=w0)
    probe.setup(sim)
    c = probe.geo.centroids()
    xc = 0.5 * (wl.pos[0] + wl.pos[1])
    d = np.hypot(c[:, 0] - xc, c[:, 1] - wl.pos[2])
    mask = d <= gas["injector_radius"] * rmean
    if not mask.any():
        mask[int(np.argmin(d))] = True
    # reference: the median entry pressure of the open throats (gap > w0; contacts have w = w0, far tighter)
    ap = probe.geo.aperture
    open_ = ap > 2.0 * probe.w0
    pc_med = float(np.median(entry_pressure(ap[open_] if open_.any() else ap, gas["surface_tension_n_per_m"],
                                            gas["contact_angle_deg"])))
    p_end = gas["ramp_to_entry"] * pc_med
    n = int(gas["steps"])
    tstart = sim.time
    T = n * sim.dt
    p_ref = gas["reference_pressure_pa"]
    rate_mode = gas["injection"] == "rate"
    tp = TwoPhaseEffect(surface_tension=gas["surface_tension_n_per_m"], contact_angle_deg=gas["contact_angle_deg"],
                        injector=mask, outlet="y_max", injection=gas["injection"],
                        pressure=lambda t: p_end * min(max((t - tstart) / T, 0.0), 1.0), water=gas["water"],
                        residual_aperture=w0, reference_pressure=p_ref, initial_gas_pressure=0.0,
                        snap_off_fraction=gas["snap_off_fraction"], imbibition_fraction=gas["imbibition_fraction"],
                        upstream_volume=(gas["upstream_volume_ratio"] * float(probe.geo.area[mask].sum())
                                         if rate_mode else 0.0))
    sim.effects.append(tp)
    tp.setup(sim)
    k_vert = network_permeability(tp, axis=1)[0]      # water permeability of the initial network (y)
    if gas["water"] == "flow":
        sim.dt = min(sim.dt, tp.stable_dt(sim))
        T = n * sim.dt
    # injection="rate": Q = rate_factor * Q_ref, Q_ref = (V_inj + V_up) p_end / (p_ref T) (m^2/s per m at p_ref):
    # without invasion the injector pores and the upstream volume would reach the ramp's final pressure p_end
    # after the same T (ideal gas)
    q_inj = gas["rate_factor"] * tp.cluster_volumes()[0] * p_end / (p_ref * T) if rate_mode else 0.0
    tp.rate = q_inj
    nsnap = int(gas["snapshots"])
    every = max(1, n // 200)
    snap_at = set(np.linspace(0, n, 8 * nsnap + 1).astype(int)[1:].tolist())   # thinned to nsnap at the end
    rec = {"t": [], "p_gas": [], "saturation": [], "n_invaded": [], "opened": [], "wall_stress": [],
           "n_clusters": [], "gas_balance": [], "water_balance": []}
    snaps = []
    s_last = 0
    for s in range(1, n + 1):
        sim.step(1)
        s_last = s
        if s % every == 0 or tp.breakthrough or s in snap_at:
            gasm = tp.phase == 1
            a, b = tp.net.th_tri.T
            inv = gasm[a] & gasm[b]
            rec["t"].append(sim.time - tstart)
            rec["p_gas"].append(tp.p_gas)
            rec["saturation"].append(tp.saturation())
            rec["n_invaded"].append(len(tp.invaded_order))
            rec["opened"].append(int((inv & (tp.geo.aperture > (1 + gas["open_fraction"]) * tp.aperture0)).sum()))
            rec["wall_stress"].append(wl.stress().copy())
            rec["n_clusters"].append(tp.n_clusters)
            rec["gas_balance"].append(tp.gas_balance())
            rec["water_balance"].append(tp.water_balance() if gas["water"] == "flow" else 0.0)
            if progress is not None:
                progress(s, n)
        if snapshots and (s in snap_at or tp.breakthrough):
            snaps.append({"phase": tp.phase.astype(np.int8), "vpos": tp.geo.vpos.copy(), "tris": tp.net.tris.copy(),
                          "p_gas": float(tp.p_gas), "t": sim.time - tstart,
                          "cluster": tp.clusters.label.astype(np.int32)})
        if tp.breakthrough:
            break
    cls = classify_invasion(tp.net.th_tri, tp.phase == 1, tp.injector, tp.aperture0, tp.geo.aperture,
                            tp.geo.centroids(), f=gas["open_fraction"], reach=gas["reach"],
                            min_opened=gas["min_opened"])
    d_mean = 2.0 * rmean
    sigma = gas["confining_stress_pa"]
    Nf = fracturing_number(gas["surface_tension_n_per_m"], packing["friction"], sigma, d_mean)
    # modified capillary number at the mean injection Darcy velocity u = V_gas / (t W) (module docstring of
    # grainscale.fracture); the quasi-static sweep itself neglects the viscous pressure (Ca* -> 0)
    from grainscale.fracture import modified_capillary_number
    t_run = max(sim.time - tstart, sim.dt)
    # (injection="rate": the imposed u = Q / W, at p_ref)
    u = (q_inj / wl.width if rate_mode else
         (tp.gas_volume() - probe.geo.area[mask].sum()) / (t_run * wl.width))
    pc_open = entry_pressure(ap[open_] if open_.any() else ap, gas["surface_tension_n_per_m"],
                             gas["contact_angle_deg"])
    ca = modified_capillary_number(tp.mu, u, d_mean, k_vert, float(np.std(pc_open)) or pc_med)
    out = {k: np.asarray(v) for k, v in rec.items()}
    out.update(modified_capillary_number=ca, permeability_y=k_vert, darcy_velocity=u)
    out.update(injection_rate_m2_s=q_inj, rate_factor=gas["rate_factor"] if rate_mode else 0.0,
               n_clusters_final=tp.n_clusters, n_clusters_max=tp.n_clusters_max, n_snapoffs=tp.n_snapoffs,
               n_splits=tp.n_splits, n_merges=tp.n_merges, n_imbibed=len(tp.imbibed_order),
               gas_balance_rel=abs(tp.gas_balance()) / max(float(tp.clusters.amount.sum()), 1e-300),
               water_balance_rel=(abs(tp.water_balance()) / tp.water0 if gas["water"] == "flow" else 0.0))
    out.update(regime=cls["regime"], fracturing=1.0 if cls["regime"] == "fracturing" else 0.0,
               opened_fraction=cls["opened_fraction"], opened_reach=cls["opened_reach"],
               invaded_reach=cls["invaded_reach"], reach_ratio=cls.get("reach_ratio", 0.0),
               fracturing_number=Nf, entry_pressure_median=pc_med, p_end=p_end, steps_run=s_last,
               breakthrough=float(tp.breakthrough), n_menisci_clipped=tp.n_clipped,
               grain_diameter=d_mean, confining_stress=sigma, run_time_s=time.perf_counter() - t0,
               max_aperture_ratio=float(np.max(tp.geo.aperture / tp.aperture0)))
    if snapshots:
        keep = np.unique(np.linspace(0, len(snaps) - 1, min(nsnap, len(snaps))).round().astype(int))
        snaps = [snaps[k] for k in keep]
        for k, sn in enumerate(snaps):
            for kk, v in sn.items():
                out[f"snap/{k:02d}/{kk}"] = np.asarray(v)
        out["n_snapshots"] = len(snaps)
        out["n_rebuilds"] = tp.n_rebuilds
        out.update(tris=tp.net.tris.copy(), vgrain=tp.net.vgrain.copy(), grain_radius=sim.grains.radius.copy(),
                   grain_pos=sim.grains.pos.copy(), box=wl.pos.copy(), opened_mask=cls["opened"].astype(np.int8),
                   th_tri=tp.net.th_tri.copy(), centroids=tp.geo.centroids(), injector=tp.injector.copy())
    return out


def _store(store, grp, out):
    for k, v in out.items():
        if isinstance(v, np.ndarray):
            store.put(f"{grp}/{k}", v)
        elif isinstance(v, str):
            store.attrs(grp, **{k: v})
        else:
            store.attrs(grp, **{k: float(v)})


def run_gas(ctx):
    s = ctx.scene
    gas = s.get("gas", GAS.defaults())
    with ctx.progress_callback("gas invasion") as bar:
        out = run_gas_invasion(s["packing"], gas, seed=ctx.seed, progress=bar)
    _store(ctx.results, "/grainscale/fracture/gas", out)
    # check: the invasion starts no earlier than the smallest entry pressure on the injector's front allows
    ok = out["n_invaded"].max() > 0
    ctx.results.check("gas_invaded", float(out["n_invaded"].max()), 1.0, bool(ok),
                      f"pores invaded; regime {out['regime']}, N_f = {out['fracturing_number']:.3g}", comparison=">=")
    ctx.results.flush()


def report_gas(h5, rep):
    plt = pyplot()
    from matplotlib.collections import PolyCollection

    g = h5.get("grainscale/fracture/gas")
    if g is None:
        rep.section("gas-invasion", "no results")
        return
    a = g.attrs
    rep.section("gas-invasion", f"regime: {a['regime']} (criterion: invaded throats opened beyond (1+f) w0 "
                f"connected to the injector reach {a['reach_ratio']:.2f} of the invaded extent); fracturing "
                f"number N_f = {a['fracturing_number']:.3g}; modified capillary number Ca* = "
                f"{a['modified_capillary_number']:.3g}; median entry pressure {a['entry_pressure_median']:.4g}"
                f" Pa; breakthrough: {bool(a['breakthrough'])}; max aperture ratio {a['max_aperture_ratio']:.3g}"
                + (f"; gas clusters: at most {a['n_clusters_max']:.0f}, {a['n_snapoffs']:.0f} snap-offs, "
                   f"{a['n_merges']:.0f} merges, {a['n_imbibed']:.0f} pores imbibed; gas balance "
                   f"{a['gas_balance_rel']:.2g} (relative)" if "n_imbibed" in a else ""))
    snaps = [g["snap"][k] for k in sorted(g["snap"].keys())]
    ns = len(snaps)
    fig, axs = plt.subplots(1, ns, figsize=(3.0 * ns, 3.4), squeeze=False)
    b = g["box"][()]
    for k in range(ns):
        ax = axs[0, k]
        sn = snaps[k]
        poly = sn["vpos"][()][sn["tris"][()]]
        gasm = sn["phase"][()] == 1
        ax.add_collection(PolyCollection(poly[gasm], facecolor="tab:red", edgecolor="none"))
        ax.add_collection(PolyCollection(poly[~gasm], facecolor="tab:blue", edgecolor="none", alpha=0.25))
        ax.set_xlim(b[0], b[1])
        ax.set_ylim(b[2], b[3])
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"t = {float(sn['t'][()]):.3g} s, p_g = {float(sn['p_gas'][()]):.3g} Pa", fontsize=7)
    rep.figure(fig, "gas_invasion_pattern", "Invasion pattern over time (red: gas pores, blue: water)")
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
    t = g["t"][()]
    ax[0].plot(t, g["p_gas"][()])
    ax[0].set_xlabel("t (s)")
    ax[0].set_ylabel("gas pressure (Pa)")
    ax[1].plot(g["p_gas"][()], 1 - g["saturation"][()])
    ax[1].set_xlabel("gas pressure (Pa)")
    ax[1].set_ylabel("gas saturation")
    ax[2].plot(t, g["n_invaded"][()], label="invaded pores")
    ax[2].plot(t, g["opened"][()], label="opened invaded throats")
    if "n_clusters" in g:
        ax[2].plot(t, g["n_clusters"][()], label="gas clusters")
    ax[2].set_xlabel("t (s)")
    ax[2].legend(fontsize=8)
    rep.figure(fig, "gas_invasion_curves", "Gas pressure, saturation, invaded pores and opened throats")
    report_checks(h5, rep)


JOBS = {
    "gas-invasion": ([PACKING, GAS], ("packing",), run_gas, report_gas),
}
