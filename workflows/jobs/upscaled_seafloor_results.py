r"""Results, checks and report of the ``upscaled-seafloor`` job.

Layout (``/multiscale/seafloor``; z up from the base of the bed, depth = H - z below the seabed): ``time_s`` (nt)
with ``tv`` = t / Tc, ``settlement_m`` (nt) and ``settlement_band_m`` (2, nt); ``profile_time_s`` (ntp),
``z_nodes_m`` (nz), ``pressure_pa`` (ntp, nz) excess pore pressure with ``pressure_band_pa`` (2, ntp, nz),
``pressure_initial_pa`` (nz, t = 0+) and ``undrained_b`` (nz, the tables' B there); ``z_cells_m`` (nr, cell
rows), ``layer_index`` (nr), ``sigma_v0_pa``, ``sigma_max_initial_pa``, ``sigma_max_final_pa`` and
``constrained_modulus_initial_pa`` (nr).  The tables of each kind are in ``/upscaling/tables/<kind>``
(``upscaling.tables``; attribute ``radius_m``).

Checks (``/checks``), each against an independent computation from the tables:

* ``seafloor_drained_settlement`` = |s(t_end) / s_drained - 1|, ``s_drained = int_0^H strain_between(sigma'_v0,
  sigma'_v0 + q, ocr sigma'_v0) dz`` (the drained end state of a laterally confined bed: sigma'_v = sigma'_v0 +
  q everywhere, each point's strain the two-branch integral of d sigma' / E_oed; trapezoid on 4000 points per
  layer, the sigma'_v0 of the reference integration below);
* ``seafloor_undrained_pressure`` = max_z |p(z, 0+) - B(z) q| / q with ``B = b M / (E_oed + b M)`` of the tables
  at (sigma'_v0, ocr sigma'_v0) (uniaxial undrained response of the rigid-grain model, ``upscaling.stress_path``),
  over the nodes two or more cells from a layer interface: B jumps there, and the P1 pressure of the undrained
  start spreads the jump over the nodes next to it (the projection of a step onto P1 overshoots by a fraction of
  the jump that falls ~4-fold per node);
* ``seafloor_geostatic_stress`` = max over the cell rows of |sigma'_v0 - reference| / sigma'_v0(base), the
  reference ``d sigma'_v0 / d depth = (1 - phi(sigma'_v0)) (rho_s - rho_f) g`` from 0 at the seabed by classical
  RK4 (2000 fixed steps per layer), averaged over each row as the continuum averages its integration points (the
  continuum's own integral is its RK45 dense output between error-controlled step ends: ~1e-5 of the base).
"""
from __future__ import annotations

import logging

import numpy as np

from upscaling.handover import quadrature_band
from workflows.report import pyplot

log = logging.getLogger(__name__)

G = "/multiscale/seafloor"
RK4_STEPS = 2000
DRAINED_POINTS = 4001


def reference_geostatic(layers, density, fluid_density, gravity, ocr):
    """(z (m, increasing), sigma'_v0 (Pa)) of the buoyant self-weight by RK4 from the seabed down, per layer
    (the layers' z0 / z1 are grid points); the porosity on the branch of sigma'_max = ocr sigma'_v."""
    g = (float(density) - float(fluid_density)) * float(gravity)
    zs, ss, s = [], [], 0.0
    for z0, z1, t in sorted(layers, key=lambda x: -x[1]):
        def f(x):
            return (1.0 - float(t.properties(np.array([x]), np.array([ocr * x]))["porosity"][0])) * g
        z = np.linspace(z1, z0, RK4_STEPS + 1)
        h = (z1 - z0) / RK4_STEPS
        out = [s]
        for _ in range(RK4_STEPS):
            k1 = f(s)
            k2 = f(s + 0.5 * h * k1)
            k3 = f(s + 0.5 * h * k2)
            k4 = f(s + h * k3)
            s = s + h * (k1 + 2 * k2 + 2 * k3 + k4) / 6.0
            out.append(s)
        zs.append(z[::-1])
        ss.append(np.asarray(out)[::-1])
    return np.concatenate(zs[::-1]), np.concatenate(ss[::-1])


def _row_edges(z_cells: np.ndarray) -> np.ndarray:
    """Edges of the cell rows that tile [0, H] with these centres."""
    e = [0.0]
    for zc in z_cells:
        e.append(2.0 * float(zc) - e[-1])
    return np.asarray(e)


def _row_means(z, f, edges) -> np.ndarray:
    """Means of the piecewise-linear f(z) over the rows between ``edges``."""
    zz = np.union1d(z, edges)
    ff = np.interp(zz, z, f)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (ff[1:] + ff[:-1]) * np.diff(zz))])
    return np.diff(np.interp(edges, zz, cum)) / np.diff(edges)


def drained_settlement(layers, z_ref, s_ref, q, ocr) -> float:
    """int over the layers of strain_between(sigma'_v0, sigma'_v0 + q, ocr sigma'_v0) dz (trapezoid)."""
    total = 0.0
    for z0, z1, t in layers:
        z = np.linspace(z0, z1, DRAINED_POINTS)
        s0 = np.interp(z, z_ref, s_ref)
        e = t.strain_between(s0, s0 + q, ocr * s0)
        total += float(np.sum(0.5 * (e[1:] + e[:-1]) * np.diff(z)))
    return total


def undrained_b(layers, z_nodes, z_ref, s_ref, ocr, H) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) B = b M / (E_oed + b M) at the nodes: the tables of the layers that hold each node."""
    lo, hi = np.full(z_nodes.shape, np.inf), np.full(z_nodes.shape, -np.inf)
    # at the seabed sigma'_v0 = 0: the limit from below, on the reloading branch when ocr > 1
    s0 = np.maximum(np.interp(z_nodes, z_ref, s_ref), 1e-6)
    for z0, z1, t in layers:
        m = (z_nodes >= z0 - 1e-9 * H) & (z_nodes <= z1 + 1e-9 * H)
        p = t.properties(s0[m], ocr * s0[m])
        bm = p["storage_factor"] * p["biot_modulus_pa"]
        B = bm / (p["constrained_modulus_pa"] + bm)
        lo[m], hi[m] = np.minimum(lo[m], B), np.maximum(hi[m], B)
    return lo, hi


def interface_distance(z_nodes, b: dict) -> np.ndarray:
    """Distance of each node from the nearest interior layer interface, in nodes (cells); large without one."""
    from workflows.jobs.upscaled_seafloor_job import layers_of

    inner = [z1 for _, z1, _ in layers_of(b)[:-1]]
    idx = [int(np.argmin(np.abs(z_nodes - zi))) for zi in inner]
    k = np.arange(z_nodes.size)
    return np.min([np.abs(k - i) for i in idx], axis=0) if idx else np.full(k.shape, k.size)


def _put_tables(res, s, summ):
    from upscaling.tables import write_stress_tables

    b = s["bed"]
    for j, (kind, R) in enumerate(zip(b["kinds"], b["kind_radius_m"])):
        p = f"/upscaling/tables/{kind}"
        write_stress_tables(res, summ[kind], prefix=p)
        for br, t in summ[kind].branches.items():
            sub = p if br == "reloading" else f"{p}/{br}"
            for name in t:
                what = "sample std over the seeds of " + name[:-4] if name.endswith("_std") else name + " (seed mean)"
                res.attrs(f"{sub}/{name}", doc=f"kind {kind}, {br} branch: {what} at the stress levels")
        res.attrs(p, radius_m=float(R), kind=kind, layers=[i for i, k in enumerate(b["layers"]) if k == kind])


def write_results(ctx, summ: dict, tables: dict, up: dict, sched: dict, bed: dict, wall: dict) -> None:
    from workflows.jobs.upscaled_seafloor_job import layers_of

    s = ctx.scene
    b, res, mid = s["bed"], ctx.results, bed["mid"]
    q, ocr, H, Tc = float(b["load_pa"]), float(b["ocr"]), float(sched["height_m"]), float(sched["Tc_s"])
    lay_k = layers_of(b)
    lay = [(z0, z1, tables[k]) for z0, z1, k in lay_k]
    _put_tables(res, s, summ)
    t = mid["time_s"]
    pairs = list(bed["band"].values())
    band = quadrature_band(mid["settlement_m"], [(lo["settlement_m"], hi["settlement_m"]) for lo, hi in pairs])
    p_band = quadrature_band(mid["pressure_pa"], [(lo["pressure_pa"], hi["pressure_pa"]) for lo, hi in pairs])
    z_ref, s_ref = reference_geostatic(lay, s["packing"]["density_kg_m3"], b["fluid_density_kg_m3"],
                                       b["gravity_m_s2"], ocr)
    zc, zn = mid["z_cells_m"], mid["z_nodes_m"]
    rows = np.clip(np.searchsorted([z1 for _, z1, _ in lay], zc), 0, len(lay) - 1)
    s0, m0 = mid["sigma_v0_pa"], mid["sigma_max_initial_pa"]
    E0 = np.empty_like(s0)
    for i, (_, _, tab) in enumerate(lay):
        r = rows == i
        E0[r] = tab.properties(s0[r], m0[r])["constrained_modulus_pa"]
    B_lo, B_hi = undrained_b(lay, zn, z_ref, s_ref, ocr, H)
    put = res.put
    put(f"{G}/time_s", t, unit="s", doc="output times (0 = the undrained state at 0+)")
    put(f"{G}/tv", t / Tc, unit="-", doc="t / Tc, Tc = (sum_i h_i / sqrt(c_i))^2 of the layers in series")
    put(f"{G}/settlement_m", mid["settlement_m"], unit="m", doc="seabed settlement (downward positive)")
    put(f"{G}/settlement_band_m", band, unit="m", doc=f"95 % confidence band of the mean tables (2, nt): each "
        f"kind's table at -/+ {bed['band_factor']:.3g} seed sd, the kinds added in quadrature")
    put(f"{G}/profile_time_s", np.asarray(sched["profile_time_s"], float), unit="s")
    put(f"{G}/z_nodes_m", zn, unit="m", doc="height of the pressure nodes above the base of the bed")
    put(f"{G}/pressure_pa", mid["pressure_pa"], unit="Pa", doc="excess pore pressure at the profile times "
        "(ntp, nz)")
    put(f"{G}/pressure_band_pa", p_band, unit="Pa", doc="confidence band of the pressure profiles (2, ntp, nz)")
    put(f"{G}/pressure_initial_pa", mid["pressure_initial_pa"], unit="Pa", doc="excess pressure at t = 0+ (nz)")
    put(f"{G}/undrained_b", 0.5 * (B_lo + B_hi), unit="-", doc="B = b M / (E_oed + b M) of the tables at the "
        "nodes (at an interface the mean of the two layers')")
    put(f"{G}/z_cells_m", zc, unit="m", doc="height of the cell rows' centres")
    put(f"{G}/layer_index", rows.astype(np.int64), unit="-", doc="layer of each cell row (bottom up)")
    put(f"{G}/sigma_v0_pa", s0, unit="Pa", doc="initial (geostatic) vertical effective stress per cell row")
    put(f"{G}/sigma_max_initial_pa", m0, unit="Pa", doc="initial sigma'_max = ocr sigma'_v0 per cell row")
    put(f"{G}/sigma_max_final_pa", mid["sigma_max_final_pa"], unit="Pa", doc="sigma'_max at the end per cell row")
    put(f"{G}/constrained_modulus_initial_pa", E0, unit="Pa", doc="E_oed of the layer's table at the start "
        "(sigma'_v0, sigma'_max,0) per cell row")
    put(f"{G}/continuum_iterations", mid["iterations"], unit="-", doc="nonlinear iterations per time step")
    s_dr = drained_settlement(lay, z_ref, s_ref, q, ocr)
    low = {k: float(tables[k].effective_stress_pa[0]) for k in tables}
    clamped = [float(np.sum(np.diff(_row_edges(zc))[(rows == i) & (s0 < low[k])])) for i, (_, _, k) in
               enumerate(lay_k)]
    res.attrs(G, load_pa=q, ocr=ocr, kinds=list(b["kinds"]), kind_radius_m=[float(x) for x in b["kind_radius_m"]],
              layer_kinds=list(b["layers"]), layer_bottom_m=[z0 for z0, _, _ in lay_k],
              layer_top_m=[z1 for _, z1, _ in lay_k], clamped_thickness_m=clamped, height_m=H,
              rve_grains=int(b["rve_grains"]), rve_seeds=[int(x) for x in b["rve_seeds"]], Tc_s=Tc,
              t_end_s=float(sched["t_end_s"]), s_drained_m=s_dr, band_factor=float(bed["band_factor"]),
              **{f"wall_{k}_s": v for k, v in wall.items()})
    _checks(res, b, mid, s_dr, q, B_lo, B_hi, z_ref, s_ref)


def _checks(res, b, mid, s_dr, q, B_lo, B_hi, z_ref, s_ref) -> None:
    s_end = float(mid["settlement_m"][-1])
    e_dr = abs(s_end / s_dr - 1.0)
    p_end = float(np.max(np.abs(mid["pressure_final_pa"]))) / q
    tol = float(b["tolerance_drained"])
    res.check("seafloor_drained_settlement", e_dr, tol, e_dr <= tol,
              f"|s(t_end) / s_drained - 1|: s(t_end) = {s_end:.6g} m, drained integral of the tables' strain "
              f"{s_dr:.6g} m (max |p(t_end)| / q = {p_end:.2g})", comparison="<=")
    p0, zn = mid["pressure_initial_pa"] / q, mid["z_nodes_m"]
    dev = np.maximum(np.maximum(B_lo - p0, p0 - B_hi), 0.0)
    far = interface_distance(zn, b) >= 2                  # two or more cells from every layer interface
    e_u = float(dev[far].max())
    tol = float(b["tolerance_undrained"])
    res.check("seafloor_undrained_pressure", e_u, tol, e_u <= tol,
              f"max over the nodes two or more cells from a layer interface ({int(far.sum())} of {far.size}) of "
              f"|p(z, 0+) - B(z) q| / q, B = b M / (E_oed + b M) of the tables in [{B_lo.min():.6f}, "
              f"{B_hi.max():.6f}] (1 - B: the skeleton's share; next to an interface {float(dev.max()):.2g}: the "
              f"P1 pressure smooths the jump of B)", comparison="<=")
    edges = _row_edges(mid["z_cells_m"])
    ref = _row_means(z_ref, s_ref, edges)
    e_g = float(np.max(np.abs(mid["sigma_v0_pa"] - ref)) / s_ref[0])
    tol = float(b["tolerance_geostatic"])
    res.check("seafloor_geostatic_stress", e_g, tol, e_g <= tol,
              f"max over the cell rows of |sigma'_v0 - RK4 buoyant self-weight integral| / sigma'_v0(base) = "
              f"{s_ref[0]:.6g} Pa", comparison="<=")
    log.info("upscaled-seafloor: s_end %.4g m against the drained %.4g m (%.2e); undrained %.2e; geostatic %.2e",
             s_end, s_dr, e_dr, e_u, e_g)


def report(h5, rep) -> None:
    g = h5[G]
    a = g.attrs
    plt = pyplot()
    q, H, Tc = float(a["load_pa"]), float(a["height_m"]), float(a["Tc_s"])
    kinds = [str(k) for k in np.atleast_1d(_list(a["layer_kinds"]))]
    tops, bots = np.atleast_1d(a["layer_top_m"]), np.atleast_1d(a["layer_bottom_m"])
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    tv, s, band = g["tv"][()], g["settlement_m"][()], g["settlement_band_m"][()]
    sel = tv > 0
    ax[0].fill_between(tv[sel], band[0][sel] * 1e3, band[1][sel] * 1e3, color="k", alpha=0.15,
                       label="95 % band (mean tables)")
    ax[0].plot(tv[sel], s[sel] * 1e3, "k-", lw=2, label="continuum")
    ax[0].axhline(float(a["s_drained_m"]) * 1e3, color="C3", ls="--", label="drained integral")
    ax[0].set_xscale("log")
    ax[0].set_xlabel(f"Tv = t / Tc (Tc = {Tc / 3.15576e7:.3g} years)")
    ax[0].set_ylabel("settlement (mm)")
    ax[0].legend(loc="lower right")
    depth = H - g["z_nodes_m"][()]
    ax[1].plot(g["pressure_initial_pa"][()] / q, depth, "k:", label="t = 0+")
    for k, tp in enumerate(g["profile_time_s"][()]):
        ax[1].plot(g["pressure_pa"][()][k] / q, depth, "-", label=f"Tv = {tp / Tc:.2g}")
    dc = H - g["z_cells_m"][()]
    ax[2].plot(g["sigma_v0_pa"][()] / 1e3, dc, "k-", label="sigma'_v0")
    ax[2].plot(g["sigma_max_initial_pa"][()] / 1e3, dc, "k--", label="sigma'_max at start")
    ax[2].plot(g["sigma_max_final_pa"][()] / 1e3, dc, "C3-", label="sigma'_max at end")
    top = ax[2].twiny()
    top.plot(g["constrained_modulus_initial_pa"][()] / 1e6, dc, "C0-", label="E_oed at start")
    top.set_xlabel("E_oed at start (MPa)", color="C0")
    top.tick_params(axis="x", colors="C0")
    for axis in ax[1:]:
        for z0, z1, k in zip(bots, tops, kinds):
            axis.axhline(H - z1, color="0.6", lw=0.8)
            axis.text(0.98, H - 0.5 * (z0 + z1), k, ha="right", va="center", color="0.4",
                      transform=axis.get_yaxis_transform())
        axis.set_ylim(H, 0.0)
        axis.set_ylabel("depth below the seabed (m)")
        axis.legend(fontsize=8, loc="lower left")
    ax[1].set_xlabel("excess pore pressure / q")
    ax[2].set_xlabel("vertical effective stress (kPa)")
    rep.section("Upscaled seafloor", f"A {H:g} m bed of layers {', '.join(kinds)} (bottom up) under its buoyant "
                f"self-weight (OCR {float(a['ocr']):g}) and a {q / 1e3:g} kPa surface load; each kind's material "
                f"is the stress-path RVE tables of its own packing ({int(a['rve_grains'])} grains, "
                f"{len(np.atleast_1d(a['rve_seeds']))} seeds).")
    rep.figure(fig, "upscaled_seafloor", "Settlement with its band, excess-pressure profiles, initial stresses and "
               "E_oed (grey lines: layer interfaces)")


def _list(v):
    """An attribute list (stored as JSON text when it holds strings)."""
    import json
    if isinstance(v, (bytes, str)):
        return json.loads(v.decode() if isinstance(v, bytes) else v)
    return list(v)
