"""Job "drainage": quasi-static drainage with trapping on an infinite-acting (periodic) network and on the
same network made conventional (cut along x: inlet face, outlet face; the other axes stay periodic), and the
seed's Task 5 curves.

Algorithms and semantics: ``grainscale.drainage`` (stepped.py, invasion.py, curves.py).  The infinite-acting
network (Behseresht, Bryant & Sepehrnoori 2009): the gas enters where its cluster percolates (wraps the
periodic cell) and the wetting phase is displaceable only while its cluster wraps; the conventional network
has the gas enter at the inlet face and the water leave through the outlet face.  Boundaries distort both
ends of the capillary pressure curve (Moura et al. 2015); the report shows the infinite-acting curve's ends
flattened.

results.h5: ``/drainage`` attrs (network, pores, throats, algorithm); per variant (``infinite-acting``,
``conventional``) ``/drainage/<variant>/capillary_pressure_pa``, ``wetting_saturation``,
``connected_wetting_fraction``, ``interfacial_length_m`` (area in 3D), ``menisci``, ``menisci_percolating``,
``trapped_wetting_saturation_curve``, attr ``trapped_wetting_saturation`` (at the last step).
"""
from __future__ import annotations

import logging
import time

import numpy as np

from workflows.schema import Key, Section

log = logging.getLogger(__name__)

JOB_NAME = "drainage"

SECTIONS = [
    Section("drainage", [
        Key("network", "str", "lattice3d", "pore network: square / cubic lattice, or from a periodic disk packing",
            choices=("lattice2d", "lattice3d", "packing")),
        Key("size", "int", 30, "pores per axis (lattices) or number of grains (packing)", lo=2, hi=2000),
        Key("seed", "int", -1, "seed of the throat sizes / packing; -1: the [run] seed", lo=-1),
        Key("spacing_m", "float", 1e-4, "lattice pore spacing -- lattices only", unit="m", lo=0.0, lo_open=True),
        Key("throat_size_distribution", "str", "uniform", "throat aperture (2D) / radius (3D) distribution -- lattices only",
            choices=("uniform", "lognormal")),
        Key("throat_size_min_m", "float", 1e-5, "smallest throat size (uniform; lognormal clip) -- lattices only", unit="m",
            lo=0.0, lo_open=True),
        Key("throat_size_max_m", "float", 5e-5, "largest throat size (uniform; lognormal clip) -- lattices only", unit="m",
            lo=0.0, lo_open=True),
        Key("throat_size_median_m", "float", 2.5e-5, "median throat size (lognormal) -- lattices only", unit="m",
            lo=0.0, lo_open=True),
        Key("throat_size_sigma", "float", 0.5, "standard deviation of ln(size) (lognormal) -- lattices only", lo=0.0,
            lo_open=True, hi=5.0),
        Key("surface_tension_n_per_m", "float", 0.072, "gas-water surface tension", unit="N/m",
            lo=0.0, lo_open=True),
        Key("contact_angle_deg", "float", 0.0, "contact angle through the water", unit="deg", lo=0.0, hi=90.0,
            hi_open=True),
        Key("pressure_steps", "int", 80, "pressure steps (stepped) / samples of the curves (ip)", lo=2, hi=100000),
        Key("pressure_spacing", "str", "log", "log: steps log-spaced from half the smallest to twice the largest "
            "entry pressure (OpenPNM's default); saturation: steps at quantiles of the pores' access pressures "
            "(evenly spread in saturation)", choices=("log", "saturation")),
        Key("algorithm", "str", "stepped", "stepped: OpenPNM-like trapping between steps; continuous: "
            "trapping at every pressure (step-independent); ip: invasion percolation with trapping",
            choices=("stepped", "continuous", "ip")),
        Key("boundary", "str", "both", "which networks to run", choices=("infinite-acting", "conventional", "both")),
        Key("residual_gas_fraction", "float", 0.0, "fraction of pores (random, seeded) holding residual gas at the "
            "start", lo=0.0, hi=0.9),
        Key("residual_trapped_fraction", "float", 0.0, "fraction of pores (random, seeded) holding trapped "
            "residual water at the start (never drained)", lo=0.0, hi=0.9),
    ], doc="quasi-static drainage with trapping, infinite-acting and conventional networks"),
]
REQUIRED = ("drainage",)

CURVES = ("capillary_pressure_pa", "wetting_saturation", "connected_wetting_fraction", "interfacial_length_m",
          "menisci", "menisci_percolating")


def _network(cfg: dict, seed: int):
    from grainscale.drainage.lattice import lattice_network

    n = cfg["size"]
    if cfg["network"] in ("lattice2d", "lattice3d"):
        shape = (n, n) if cfg["network"] == "lattice2d" else (n, n, n)
        return lattice_network(shape, spacing=cfg["spacing_m"], seed=seed,
                               distribution=cfg["throat_size_distribution"], size_min=cfg["throat_size_min_m"],
                               size_max=cfg["throat_size_max_m"], size_median=cfg["throat_size_median_m"],
                               sigma=cfg["throat_size_sigma"], periodic=True)
    # a periodic random packing of disks (random sequential addition, radii 1e-4 m +- 30 %), its regular
    # triangulation, and the exporter's drainage Network (pore areas, apertures = grain gaps)
    from grainscale.network_export import to_drainage_network
    from grainscale.pore_geometry import PoreGeometry
    from grainscale.pore_network import build_network, rsa_disks

    r = 1e-4
    side = float(np.sqrt(n * np.pi * r * r * (1 + 0.3 ** 2 / 3) / 0.40))
    box = [0.0, side, 0.0, side]
    pos, rad = rsa_disks(n, box, r, polydispersity=0.3, seed=seed)
    h = np.diag([side, side])
    pn = build_network(pos, rad, cell=h)
    geo = PoreGeometry(pn, rad, w0=0.01 * r, v_floor=0.0)
    geo.update_positions(pos, h=h, image=np.zeros((len(rad), 2), dtype=np.int64))
    geo.update_areas()
    geo.update_conductances(1e-3)
    return to_drainage_network(pn, geo, inlet=None, outlet=None)


def _variants(cfg, per):
    out = {}
    if cfg["boundary"] in ("infinite-acting", "both"):
        out["infinite-acting"] = per
    if cfg["boundary"] in ("conventional", "both"):
        out["conventional"] = per.conventional(axis=0) if per.throat_shift is not None else per
    return out


def _initial(cfg, n, seed):
    rng = np.random.default_rng(seed + 7919)
    u = rng.random(n)
    init = np.zeros(n, dtype=np.int8)
    init[u < cfg["residual_gas_fraction"]] = 1
    init[(u >= cfg["residual_gas_fraction"]) & (u < cfg["residual_gas_fraction"] + cfg["residual_trapped_fraction"])] = 2
    return init


def _run_variant(name, net, cfg, pressures, init):
    from grainscale.drainage.curves import ip_curves, stepped_curves
    from grainscale.drainage.invasion import invasion_percolation
    from grainscale.drainage.stepped import stepped_drainage

    gamma, theta = cfg["surface_tension_n_per_m"], cfg["contact_angle_deg"]
    infinite = name == "infinite-acting"
    if cfg["algorithm"] == "ip":
        inlet = net.inlet
        if infinite:      # a single seed pore near the centre of the infinite-acting network
            c = net.pore_coords
            inlet = np.zeros(net.n_pores, dtype=bool)
            inlet[np.argmin(((c - c.mean(axis=0)) ** 2).sum(axis=1))] = True
        init = np.where(inlet, 0, init).astype(np.int8)
        res = invasion_percolation(net, inlet=inlet, trapping="wrap" if infinite else "outlet", initial=init,
                                   surface_tension=gamma, contact_angle_deg=theta)
        curves = ip_curves(net, res, n_samples=cfg["pressure_steps"], surface_tension=gamma)
    else:
        mode = "step" if cfg["algorithm"] == "stepped" else "continuous"
        res = stepped_drainage(net, pressures, access="wrap" if infinite else "inlet",
                               trapping="wrap" if infinite else "outlet", trapping_mode=mode, initial=init,
                               surface_tension=gamma, contact_angle_deg=theta)
        curves = stepped_curves(net, res, gamma)
    return curves


def _pressures(cfg, per, pc):
    from grainscale.drainage.stepped import access_pressure, default_pressures

    K = cfg["pressure_steps"]
    if cfg["pressure_spacing"] == "log":
        return default_pressures(pc, K)
    cands = []
    for name, net in _variants(cfg, per).items():
        p = net.entry_pressure(cfg["surface_tension_n_per_m"], cfg["contact_angle_deg"])
        inlet = net.inlet if name == "conventional" else np.zeros(net.n_pores, dtype=bool)
        pa, _ = access_pressure(net, p, inlet, "inlet" if name == "conventional" else "wrap",
                                np.zeros(net.n_pores, dtype=bool))
        cands.append(pa[np.isfinite(pa) & (pa > 0)])
    cands = np.concatenate(cands)
    P = np.unique(np.quantile(cands, np.linspace(0.0, 1.0, max(K - 2, 1))))
    return np.unique(np.concatenate([[0.5 * pc.min()], P, [2.0 * pc.max()]]))


def _flat_span(P, sw, eps=1e-9):
    """log10 of the pressure range over which the saturation changes (the curve's non-flat part)."""
    ch = np.flatnonzero((np.abs(np.diff(sw)) > eps) & (P[:-1] > 0))
    if ch.size == 0:
        return 0.0
    return float(np.log10(P[ch[-1] + 1] / P[ch[0]]))


def run(ctx) -> None:
    cfg = ctx.scene["drainage"]
    seed = ctx.seed if cfg["seed"] < 0 else cfg["seed"]
    t0 = time.perf_counter()
    per = _network(cfg, seed)
    pc = per.entry_pressure(cfg["surface_tension_n_per_m"], cfg["contact_angle_deg"])
    pressures = _pressures(cfg, per, pc)
    ctx.results.attrs("/drainage", network=cfg["network"], pores=per.n_pores, throats=per.n_throats,
                      algorithm=cfg["algorithm"], dim=per.dim, seed=seed)
    if cfg["residual_gas_fraction"] + cfg["residual_trapped_fraction"] > 0.9:
        from workflows.schema import SceneError

        raise SceneError("[drainage] residual_gas_fraction + residual_trapped_fraction",
                         cfg["residual_gas_fraction"] + cfg["residual_trapped_fraction"], "<= 0.9")
    init = _initial(cfg, per.n_pores, seed)
    spans = {}
    for name, net in ctx.progress(list(_variants(cfg, per).items()), desc="drainage"):
        t = time.perf_counter()
        curves = _run_variant(name, net, cfg, pressures, init)
        base = f"/drainage/{name}"
        for key in CURVES:
            ctx.results.put(f"{base}/{key}", getattr(curves, key))
        ctx.results.put(f"{base}/trapped_wetting_saturation_curve", curves.trapped_wetting_saturation)
        ctx.results.attrs(base, trapped_wetting_saturation=float(curves.trapped_wetting_saturation[-1]),
                          residual_wetting_saturation=float(curves.wetting_saturation[-1]),
                          pores=net.n_pores, throats=net.n_throats, time_s=time.perf_counter() - t)
        spans[name] = _flat_span(curves.capillary_pressure_pa, curves.wetting_saturation)
        log.info("drainage %s: Sw end %.4f, trapped %.4f, %.2f s", name, curves.wetting_saturation[-1],
                 curves.trapped_wetting_saturation[-1], time.perf_counter() - t)
        if name == "infinite-acting" and cfg["algorithm"] != "ip":
            # no boundary: nothing enters below the percolation pressure (Sw = initial Sw at the first step)
            sw0 = 1.0 - float(net.pore_volume[init == 1].sum() / net.pore_volume.sum())
            gap = float(sw0 - curves.wetting_saturation[0])
            ctx.results.check("drainage_infinite_acting_no_entry_before_percolation", abs(gap), 1e-9,
                              abs(gap) < 1e-9, "initial Sw - Sw at the lowest pressure step", comparison="<")
    if len(spans) == 2 and cfg["algorithm"] != "ip" and spans["conventional"] > 0:
        ratio = spans["infinite-acting"] / spans["conventional"]
        ctx.results.check("drainage_infinite_acting_flattens_ends", ratio, 1.0, ratio < 1.0,
                          "decades of Pc over which Sw changes: infinite-acting / conventional", comparison="<")
    log.info("drainage done in %.2f s", time.perf_counter() - t0)


def report(h5, rep) -> None:
    import matplotlib.pyplot as plt

    if "drainage" not in h5:
        return
    g = h5["drainage"]
    names = [n for n in ("infinite-acting", "conventional") if n in g]
    a = g.attrs
    rep.section("Drainage with trapping",
                f"network {a.get('network')}, {int(a.get('pores', 0))} pores, {int(a.get('throats', 0))} throats, "
                f"algorithm {a.get('algorithm')}.  Infinite-acting: periodic network, gas enters where it "
                "percolates and water is trapped once its cluster stops wrapping the cell; conventional: the "
                "same network cut along x (other axes still periodic), gas from the inlet face, water out "
                "through the outlet face.")
    if int(a.get("dim", 3)) == 2:
        rep.text("In 2D a gas cluster that wraps the cell in two directions leaves no room for a wrapping water "
                 "cluster, and that happens close to the gas percolation pressure: the infinite-acting 2D network "
                 "drains in one burst near that pressure and the water left is trapped at once.")
    fig, axes = plt.subplots(1, len(names), figsize=(5.2 * len(names), 3.8), squeeze=False)
    for ax, name in zip(axes[0], names):
        d = g[name]
        sw = d["wetting_saturation"][()]
        ch = np.flatnonzero(np.abs(np.diff(sw)) > 1e-9)
        end = (ch[-1] + 2) if ch.size else sw.size       # drop the tail at constant Sw (pressure still rising)
        sw = sw[:end]
        il = d["interfacial_length_m"][:end]
        mp = d["menisci_percolating"][:end].astype(float)
        ax.plot(sw, d["connected_wetting_fraction"][:end], "r.-", ms=3, label="wetting fraction on percolating cluster")
        ax.plot(sw, il / max(il.max(), 1e-300), "b.-", ms=3, label="gas-water interfacial length (/ max)")
        ax.plot(sw, mp / max(mp.max(), 1.0), "k--", label="menisci on percolating cluster (/ max)")
        ax.set_xlim(1.0, 0.0)
        ax.set_xlabel("wetting saturation Sw (drainage proceeds to the right)")
        ax.set_title(name)
        ax.set_ylim(-0.02, 1.05)
    axes[0][0].legend(fontsize=7, loc="lower left")
    rep.figure(fig, "drainage_task5", "Seed Task 5: red = fraction of the water connected to the percolating "
                                      "cluster, blue = gas-water interfacial length (area in 3D), dashed black = "
                                      "menisci on the percolating water cluster, against saturation (up to the "
                                      "last change of saturation).")
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for name, style in zip(names, ("r-", "b--")):
        d = g[name]
        ax.semilogy(d["wetting_saturation"][()], d["capillary_pressure_pa"][()], style, drawstyle="steps-post",
                    label=name)
    lo, hi = [], []
    for name in names:
        d = g[name]
        sw, P = d["wetting_saturation"][()], d["capillary_pressure_pa"][()]
        ch = np.flatnonzero((np.abs(np.diff(sw)) > 1e-9) & (P[:-1] > 0))
        if ch.size:
            lo.append(P[ch[0]])
            hi.append(P[ch[-1] + 1])
    if lo:
        ax.set_ylim(0.7 * min(lo), 1.5 * max(hi))
    ax.set_xlabel("wetting saturation Sw")
    ax.set_ylabel("capillary pressure, Pa")
    ax.set_xlim(0, 1)
    ax.legend()
    rep.figure(fig, "drainage_pc_sw", "Capillary pressure against saturation: the infinite-acting network "
                                      "has flat ends (no entry before the gas percolates, no drainage after "
                                      "the water stops percolating), the conventional one rounded ends.")
    rows = []
    for name in names:
        d = g[name]
        sw = d["wetting_saturation"][()]
        P = d["capillary_pressure_pa"][()]
        first = P[np.argmax(sw < 1 - 1e-9)] if np.any(sw < 1 - 1e-9) else float("nan")
        rows.append([name, float(d.attrs["trapped_wetting_saturation"]), float(sw[-1]), float(first),
                     int(d["menisci"][()].max()), float(d.attrs.get("time_s", 0.0))])
    rep.table("Drainage summary", ["network", "trapped Sw (end)", "Sw (end)", "first-invasion Pc (Pa)",
                                   "max menisci", "time (s)"], rows)
