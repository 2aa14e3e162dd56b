"""Jobs ``pack``, ``biaxial`` and ``oedometer``: the 2D DEM of grainscale.

* ``pack``: grain-size distribution -> random placement -> settling under gravity -> compaction by servo walls (seed
  quarterly report, Subtask 4.1).  Writes the packing, its contacts, Love-Weber vs wall stress, porosity, coordination.
* ``biaxial``: a packing (made as in ``pack``, isotropically to the confining stress), then compression at
  constant confining stress with load-unload cycles; deviator stress and volumetric strain vs axial strain.
* ``oedometer``: a packing (made by vertical compaction), then K0 loading/unloading/reloading; void ratio vs
  log effective stress, compression and recompression indices.

Sections: ``[packing]``, ``[contacts]``, ``[walls]``, ``[biaxial]``, ``[oedometer]``.  Results under
``/grainscale`` (see ``_write_packing`` and the job functions), contacts at the start and the end of each test
under ``/grainscale/contacts/<stage>``, ParaView files (legacy VTK) in ``OUT/paraview/``.
Checkpoints (``ctx.checkpoint_save``): the packing once made; in ``biaxial`` also the full DEM state and the
curves after every load/unload segment, so ``--resume`` continues from the last finished segment, bit for bit
(a test kills a run in its second segment and compares).  ``oedometer`` resumes from the packing (the test is
deterministic, so the result is the same).
"""
from __future__ import annotations

import logging
import math

import h5py
import numpy as np

from workflows.report import pyplot
from workflows.results import flatten
from workflows.schema import Key, Section

log = logging.getLogger(__name__)

_POS = dict(lo=0.0, lo_open=True)

PACKING = Section("packing", [
    Key("grains", "int", 1000, "number of grains", lo=1, hi=2_000_000),
    Key("radius_m", "dict", {"distribution": "lognormal", "median": 1.0e-3, "sigma": 0.25},
        "radius distribution: {distribution = 'lognormal', median, sigma} | {distribution = 'uniform', min, max} "
        "| {distribution = 'mono', radius} | {distribution = 'sieve', csv = PATH} (sieve sizes = diameters)",
        unit="m"),
    Key("layers", "int", 0, "alternating layers (0 = uniform); odd layers use radius x layer_radius_ratio", lo=0,
        hi=50),
    Key("layer_radius_ratio", "float", 0.5, "radius ratio of the odd layers", unit="-", **_POS),
    Key("aspect", "float", 1.0, "height / width of the final sample", unit="-", lo=0.1, hi=10.0),
    Key("density_kg_m3", "float", 2650.0, "grain density", unit="kg/m^3", **_POS),
    Key("compaction_stress_pa", "float", 1.0e5, "target stress of the servo compaction", unit="Pa", **_POS),
    Key("compaction_mode", "str", "isotropic", "servo walls: all four or the top one", choices=("isotropic",
                                                                                               "vertical")),
    Key("settle_tolerance", "float", 0.05, "unbalanced-force ratio that ends settling", unit="-", lo=1e-6, hi=1.0),
    Key("gravity_m_s2", "float", 9.81, "gravity", unit="m/s^2", lo=0.0),
    Key("gravity_boost", "float", 10.0, "gravity multiplier while settling (shortens the fall only)", unit="-",
        lo=1.0, hi=1000.0),
    Key("max_steps", "int", 400000, "step limit of each settling/compaction stage", lo=100),
    Key("load", "str", "", "HDF5 file of a saved packing to use instead of generating one"),
], doc="grain-size distribution, placement, settling and compaction")

CONTACTS = Section("contacts", [
    Key("normal_stiffness_n_per_m", "float", 1.0e7, "linear normal stiffness kn", unit="N/m", **_POS),
    Key("stiffness_ratio", "float", 0.5, "ks / kn", unit="-", lo=0.0, lo_open=True, hi=10.0),
    Key("friction", "float", 0.5, "Coulomb friction coefficient", unit="-", lo=0.0, hi=10.0),
    Key("restitution", "float", 1.0, "restitution (viscous contact damping; 1 = none)", unit="-", lo=0.0,
        lo_open=True, hi=1.0),
    Key("rolling_friction", "float", 0.0, "rolling resistance coefficient (0 = off)", unit="-", lo=0.0),
    Key("bond_normal_strength_n_per_m", "float", 0.0, "contact-bond normal strength (0 = no bonds)", unit="N/m",
        lo=0.0),
    Key("bond_shear_strength_n_per_m", "float", 0.0, "contact-bond shear strength (0 = no bonds)", unit="N/m",
        lo=0.0),
    Key("local_damping", "float", 0.7, "PFC local damping coefficient", unit="-", lo=0.0, hi=1.0, hi_open=True),
    Key("safety", "float", 0.15, "time step = safety * sqrt(m_min / k_max)", unit="-", lo=0.0, lo_open=True,
        hi=1.0),
], doc="linear spring + Coulomb contact model (PFC)")

WALLS = Section("walls", [
    Key("servo_alpha", "float", 0.5, "servo relaxation factor (PFC)", unit="-", lo=0.0, lo_open=True, hi=1.0),
    Key("max_speed_m_s", "float", 0.0, "servo speed limit (0 = 0.05 median radius per critical step)",
        unit="m/s", lo=0.0),
], doc="servo-controlled rigid walls")

BIAXIAL = Section("biaxial", [
    Key("confining_stress_pa", "float", 1.0e5, "constant lateral stress", unit="Pa", **_POS),
    Key("cycles", "floats", [0.02, 0.01, 0.05], "axial-strain turning points (load, unload, reload, ...)",
        unit="-", lo=0.0, hi=0.5, hi_open=True),
    Key("inertial_number", "float", 1e-3, "loading rate as inertial number eps_dot d sqrt(rho/p)", unit="-",
        lo=0.0, lo_open=True, hi=0.1),
    Key("samples", "int", 200, "curve points", lo=10, hi=100000),
], doc="biaxial compression at constant confining stress")

OEDOMETER = Section("oedometer", [
    Key("stresses_pa", "floats", [2e4, 5e4, 1e5, 2e5, 4e5, 8e5], "vertical effective stress levels (loading)",
        unit="Pa", lo=0.0, lo_open=True),
    Key("unload_to_pa", "float", 1e5, "unload down to this stress, then reload (0 = no cycle)", unit="Pa", lo=0.0),
    Key("tolerance", "float", 0.01, "relative stress tolerance of each level", unit="-", lo=1e-5, hi=0.5),
], doc="K0 (oedometric) compression")

COMMON = [PACKING, CONTACTS, WALLS]


# ------------------------------------------------------------------------------------------------- helpers
def _model(sc):
    from grainscale.contacts import ContactModel

    c = sc.get("contacts") or CONTACTS.defaults()
    bn = c["bond_normal_strength_n_per_m"] or None
    bs = c["bond_shear_strength_n_per_m"] or None
    if (bn is None) != (bs is None):
        bn = bn or 1e300
        bs = bs or 1e300
    return ContactModel(kn=c["normal_stiffness_n_per_m"], ks_ratio=c["stiffness_ratio"], friction=c["friction"],
                        restitution=c["restitution"], rolling_friction=c["rolling_friction"],
                        bond_normal_strength=bn, bond_shear_strength=bs)


def _gsd(p):
    from grainscale.gsd import GSD

    spec = p["radius_m"]
    try:
        return GSD.from_spec(spec)
    except (TypeError, KeyError, ValueError, OSError) as exc:
        from workflows.schema import SceneError
        raise SceneError("[packing] radius_m", spec, f"a valid radius distribution ({exc})") from exc


def validate(scene: dict) -> None:
    """What the run builds before its first DEM step: the packing file or the grain-size distribution, and the
    contact model; a SceneError naming the key otherwise (``grain2biot check`` and ``run`` call this)."""
    from pathlib import Path

    from workflows.schema import SceneError

    p = scene["packing"]
    if p["load"]:
        if not Path(p["load"]).is_file():
            raise SceneError("[packing] load", p["load"], "an existing HDF5 packing file (grainscale.io)",
                             message=f"scene key [packing] load = {p['load']!r}: no such file; expected an HDF5 "
                                     "packing written by grainscale.io.save_packing")
    else:
        _gsd(p)
    try:
        _model(scene)
    except ValueError as exc:
        raise SceneError("[contacts]", None, "", message=f"scene section [contacts]: {exc}") from exc


def _make_packing(ctx, mode, progress=None):
    """The scene's packing, from the checkpoint when resuming, else loaded or generated."""
    from grainscale.io import load_packing
    from grainscale.packing import Packing, make_packing

    sc = ctx.scene
    p = sc["packing"]
    ck = ctx.checkpoint_load()
    if ck and "packing" in ck:
        d = ck["packing"]
        log.info("resuming: packing from the checkpoint")
        return Packing(pos=np.asarray(d["pos"]), radius=np.asarray(d["radius"]), box=np.asarray(d["box"]),
                       density=float(d["density"]), seed=int(d["seed"]),
                       meta={k: float(v) for k, v in d.get("meta", {}).items()})
    if p["load"]:
        pk = load_packing(p["load"])
    else:
        gsd = _gsd(p)
        layers = None
        if p["layers"] > 0:
            from grainscale.gsd import GSD
            fine = GSD(gsd.kind, dict(gsd.params))
            for k in ("median_m", "radius_m", "r_min_m", "r_max_m"):
                if k in fine.params:
                    fine.params[k] *= p["layer_radius_ratio"]
            layers = [(gsd if i % 2 == 0 else fine, 1.0) for i in range(p["layers"])]
        stress = p["compaction_stress_pa"]
        pk = make_packing(p["grains"], gsd, seed=ctx.seed, model=_model(sc), aspect=p["aspect"],
                          stress_pa=stress, mode=mode, layers=layers, density=p["density_kg_m3"],
                          gravity=p["gravity_m_s2"], settle_tol=p["settle_tolerance"], max_steps=p["max_steps"],
                          damping=(sc.get("contacts") or CONTACTS.defaults())["local_damping"],
                          gravity_boost=p["gravity_boost"], progress=progress)
    ctx.checkpoint_save({"packing": _pk_state(pk)})
    return pk


def _pk_state(pk):
    meta = {k: float(v) for k, v in pk.meta.items() if isinstance(v, (int, float))}
    return {"pos": pk.pos, "radius": pk.radius, "box": np.asarray(pk.box, float), "density": pk.density,
            "seed": pk.seed, "meta": meta}


def _write_packing(store, pk, prefix="/grainscale/packing"):
    store.put(f"{prefix}/pos", pk.pos, unit="m")
    store.put(f"{prefix}/radius", pk.radius, unit="m")
    store.put(f"{prefix}/box", np.asarray(pk.box, float), unit="m", order="x_min x_max y_min y_max")
    store.attrs(prefix, n=int(pk.n), porosity=float(pk.porosity()), seed=int(pk.seed),
                **{k: float(v) for k, v in pk.meta.items() if isinstance(v, (int, float))})


def _write_state(ctx, sim, stage):
    from grainscale.io import export_vtk
    from grainscale.stress import coordination_number, love_weber, porosity, wall_stress

    store = ctx.results
    g = sim.grains
    store.put(f"/grainscale/{stage}/pos", g.pos, unit="m")
    store.put(f"/grainscale/{stage}/radius", g.radius, unit="m")
    store.put(f"/grainscale/{stage}/theta", g.theta, unit="rad")
    cl = sim.contacts()
    base = f"/grainscale/contacts/{stage}"
    store.put(f"{base}/i", cl.i)
    store.put(f"{base}/j", cl.j)
    store.put(f"{base}/normal_force_n_per_m", cl.normal_force, unit="N/m")
    store.put(f"{base}/shear_force_n_per_m", cl.shear_force, unit="N/m")
    store.put(f"{base}/branch_m", cl.branch, unit="m")
    lw = love_weber(sim)
    ws = wall_stress(sim.boundary)
    store.put(f"/grainscale/{stage}/love_weber_stress_pa", lw, unit="Pa", convention="compression positive")
    store.put(f"/grainscale/{stage}/wall_stress_pa", ws, unit="Pa")
    store.attrs(f"/grainscale/{stage}", step=int(sim.step_count), time_s=float(sim.time),
                porosity=float(porosity(sim)), coordination=float(coordination_number(sim)),
                unbalanced_force_ratio=float(sim.unbalanced_force_ratio()), n_contacts=int(len(cl.i)))
    (ctx.out / "paraview").mkdir(parents=True, exist_ok=True)
    export_vtk(ctx.out / "paraview" / stage, sim)
    return lw, ws


def _lw_check(ctx, name, lw, ws):
    rel = max(abs(lw[k, k] - ws[k, k]) / abs(ws[k, k]) for k in range(2))
    # Love-Weber equals the wall stress within 1 % in a static packing (the forces on every
    # grain balance, so the contact stresses add up to the boundary tractions)
    ctx.results.check(name, float(rel), 0.01, bool(rel < 0.01),
                      "max relative difference of the diagonal Love-Weber and wall stresses", comparison="<")


def _energy(ctx, sim):
    from grainscale.energy import energy_report
    ctx.results.attrs("/grainscale/energy", **{k: float(v) for k, v in energy_report(sim).items()})


# ------------------------------------------------------------------------------------------------- pack
def run_pack(ctx) -> None:
    from grainscale.labtests import _sim_from_packing
    from grainscale.packing import compact

    sc = ctx.scene
    with ctx.progress_callback("pack") as bar:
        pk = _make_packing(ctx, sc["packing"]["compaction_mode"], bar)
        store = ctx.results
        _write_packing(store, pk)
        sim = _sim_from_packing(pk, _model(sc), damping=sc.get("contacts", CONTACTS.defaults())["local_damping"])
        # bring the reloaded packing back to its compaction stress (walls reload their servos)
        compact(sim, sc["packing"]["compaction_stress_pa"], mode=sc["packing"]["compaction_mode"], tol=0.005,
                ratio_tol=1e-3, max_steps=sc["packing"]["max_steps"], progress=bar)
    lw, ws = _write_state(ctx, sim, "final")
    _lw_check(ctx, "dem_love_weber_vs_walls", lw, ws)
    _energy(ctx, sim)
    store.flush()


def report_pack(h5: h5py.File, rep) -> None:
    plt = pyplot()
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    if "grainscale/final" not in h5:
        rep.section("Packing", "no /grainscale/final in results.h5")
        return
    g = h5["grainscale/final"]
    pos, rad = g["pos"][()], g["radius"][()]
    at = dict(g.attrs)
    rep.section("Packing", f"{len(rad)} grains, porosity {at.get('porosity', float('nan')):.4f}, coordination "
                f"{at.get('coordination', float('nan')):.3f}, unbalanced-force ratio "
                f"{at.get('unbalanced_force_ratio', float('nan')):.2e}")
    fig, ax = plt.subplots(figsize=(6, 6))
    fn = None
    if "grainscale/contacts/final" in h5:
        c = h5["grainscale/contacts/final"]
        i, j, fn = c["i"][()], c["j"][()], c["normal_force_n_per_m"][()]
        br = c["branch_m"][()]
        if len(i):
            w = 0.3 + 3.0 * np.clip(fn / max(fn.max(), 1e-30), 0, 1)
            from matplotlib.collections import LineCollection
            segs = np.stack([pos[i], pos[i] + br], 1)
            ax.add_collection(LineCollection(segs, linewidths=w, colors="crimson", zorder=3))
    ax.add_collection(PatchCollection([Circle(p, r) for p, r in zip(pos, rad)], facecolor="wheat",
                                      edgecolor="k", linewidths=0.2))
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_title("grains and contact normal forces (line width)")
    rep.figure(fig, "packing", "Final packing with force chains")
    fig, ax = plt.subplots(figsize=(5, 3.5))
    d = np.sort(2 * rad)
    ax.semilogx(d, np.cumsum(d ** 2) / np.sum(d ** 2), "-")
    ax.set_xlabel("diameter (m)")
    ax.set_ylabel("fraction passing (by area)")
    rep.figure(fig, "gsd", "Grain-size distribution of the packing")
    plt.close("all")
    lw = g["love_weber_stress_pa"][()]
    ws = g["wall_stress_pa"][()]
    rep.table("Stress (Pa, compression positive)", ["component", "Love-Weber", "walls"],
              [["xx", lw[0, 0], ws[0, 0]], ["yy", lw[1, 1], ws[1, 1]], ["xy", lw[0, 1], 0.0]])


# ------------------------------------------------------------------------------------------------- biaxial
def run_biaxial(ctx) -> None:
    with ctx.progress_callback("biaxial") as bar:
        _biaxial(ctx, bar)


def _biaxial(ctx, bar) -> None:
    from grainscale.labtests import _sim_from_packing, biaxial
    from grainscale.packing import compact

    sc = ctx.scene
    b = sc["biaxial"]
    pk = _make_packing(ctx, "isotropic", bar)
    _write_packing(ctx.results, pk)
    model = _model(sc)
    sim = _sim_from_packing(pk, model, damping=(sc.get("contacts") or CONTACTS.defaults())["local_damping"])
    _walls(sim, sc, model)
    from grainscale.labtests import BiaxialResult, default_strain_rate
    rate = default_strain_rate(pk, b["confining_stress_pa"], b["inertial_number"])
    cycles = tuple(b["cycles"])
    # one checkpoint per load/unload segment: --resume continues from the last finished segment
    ck = ctx.checkpoint_load() or {}
    seg0 = int(ck.get("biaxial", {}).get("segment", -1)) + 1 if "biaxial" in ck else 0
    curves = {k: list(np.atleast_1d(ck["biaxial"][k])) for k in ("ea", "q", "ev", "p", "s3")} if seg0 else \
        {k: [] for k in ("ea", "q", "ev", "p", "s3")}
    if seg0:
        sim.load_state_dict({k: (v.item() if isinstance(v, np.ndarray) and v.ndim == 0 else v)
                             for k, v in flatten(ck["biaxial"]["sim"]).items()})
        ref = tuple(np.asarray(ck["biaxial"]["reference"], float))
        log.info("resuming the biaxial test after segment %d", seg0 - 1)
    else:
        compact(sim, b["confining_stress_pa"], mode="isotropic", tol=0.005, ratio_tol=1e-3,
                max_steps=sc["packing"]["max_steps"], progress=bar)
        lw, ws = _write_state(ctx, sim, "initial")
        _lw_check(ctx, "dem_love_weber_vs_walls", lw, ws)
        ref = (sim.boundary.height, sim.boundary.area)
    per_seg = max(2, b["samples"] // len(cycles))
    for k in range(seg0, len(cycles)):
        seg = f"segment {k + 1}/{len(cycles)} to axial strain {cycles[k]:g}"
        r = biaxial(pk, model, b["confining_stress_pa"], cycles=(cycles[k],), strain_rate=rate, samples=per_seg,
                    sim=sim, reference=ref, record_start=(k == 0), progress=lambda d, t, seg=seg: bar(d, t, seg))
        for key, arr in zip(("ea", "q", "ev", "p", "s3"), (r.axial_strain, r.deviator_stress_pa,
                                                           r.volumetric_strain, r.mean_stress_pa,
                                                           r.lateral_stress_pa)):
            curves[key].extend(arr.tolist())
        ctx.checkpoint_save({"packing": _pk_state(pk), "biaxial": {
            "segment": k, "reference": np.asarray(ref), "sim": sim.state_dict(),
            **{key: np.asarray(v) for key, v in curves.items()}}})
    res = BiaxialResult(*(np.asarray(curves[k]) for k in ("ea", "q", "ev", "p", "s3")), b["confining_stress_pa"])
    store = ctx.results
    base = "/grainscale/biaxial"
    store.put(f"{base}/axial_strain", res.axial_strain, unit="-")
    store.put(f"{base}/deviator_stress_pa", res.deviator_stress_pa, unit="Pa")
    store.put(f"{base}/volumetric_strain", res.volumetric_strain, unit="-", convention="contraction positive")
    store.put(f"{base}/mean_stress_pa", res.mean_stress_pa, unit="Pa")
    store.put(f"{base}/lateral_stress_pa", res.lateral_stress_pa, unit="Pa")
    store.attrs(base, confining_stress_pa=float(b["confining_stress_pa"]), strain_rate_1_s=float(rate),
                peak_deviator_pa=res.peak_deviator_pa, peak_friction_angle_deg=res.peak_friction_angle_deg)
    # the servo keeps the confining stress: mean lateral stress within 2 % of the target over the test
    dev = float(np.abs(res.lateral_stress_pa[1:] / b["confining_stress_pa"] - 1).mean())
    store.check("dem_biaxial_confinement", dev, 0.02, bool(dev < 0.02), "mean relative error of sigma_xx",
                comparison="<")
    _write_state(ctx, sim, "final")
    _energy(ctx, sim)
    store.flush()


def _walls(sim, sc, model):
    w = sc.get("walls") or WALLS.defaults()
    sim.boundary.servo_alpha = w["servo_alpha"]
    if w["max_speed_m_s"] > 0:
        sim.boundary.max_speed = w["max_speed_m_s"]


def report_biaxial(h5: h5py.File, rep) -> None:
    plt = pyplot()

    if "grainscale/biaxial" not in h5:
        rep.section("Biaxial", "no /grainscale/biaxial in results.h5")
        return
    g = h5["grainscale/biaxial"]
    ea, q, ev = g["axial_strain"][()], g["deviator_stress_pa"][()], g["volumetric_strain"][()]
    at = dict(g.attrs)
    rep.section("Biaxial test", f"confining stress {at['confining_stress_pa']:.4g} Pa, peak deviator "
                f"{at['peak_deviator_pa']:.4g} Pa, peak friction angle {at['peak_friction_angle_deg']:.2f} deg")
    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    axs[0].plot(100 * ea, q / 1e3, "-")
    axs[0].set_xlabel("axial strain (%)")
    axs[0].set_ylabel("deviator stress q (kPa)")
    axs[1].plot(100 * ea, 100 * ev, "-")
    axs[1].set_xlabel("axial strain (%)")
    axs[1].set_ylabel("volumetric strain (%, contraction +)")
    rep.figure(fig, "biaxial", "Deviator stress and volumetric strain against axial strain")
    plt.close("all")
    report_pack_initial(h5, rep)


def report_pack_initial(h5, rep):
    if "grainscale/initial" in h5:
        at = dict(h5["grainscale/initial"].attrs)
        rep.table("Sample before shearing", ["porosity", "coordination", "unbalanced ratio"],
                  [[at.get("porosity"), at.get("coordination"), at.get("unbalanced_force_ratio")]])


# ------------------------------------------------------------------------------------------------- oedometer
def run_oedometer(ctx) -> None:
    with ctx.progress_callback("oedometer") as bar:
        _oedometer(ctx, bar)


def _oedometer(ctx, bar) -> None:
    from grainscale.labtests import _sim_from_packing

    sc = ctx.scene
    o = sc["oedometer"]
    pk = _make_packing(ctx, "vertical", bar)
    _write_packing(ctx.results, pk)
    model = _model(sc)
    sim = _sim_from_packing(pk, model, damping=(sc.get("contacts") or CONTACTS.defaults())["local_damping"])
    _walls(sim, sc, model)
    from grainscale.labtests import OedometerResult, oedometer_indices, oedometer_level, oedometer_levels
    levels = oedometer_levels(o["stresses_pa"], o["unload_to_pa"] or None)
    # one checkpoint per stress level: --resume continues after the last finished level, bit for bit
    ck = ctx.checkpoint_load() or {}
    cur = {k: [] for k in ("sig", "e", "k0", "br")}
    n0 = 0
    if "oedometer" in ck:
        n0 = int(ck["oedometer"]["level"]) + 1
        cur = {k: list(np.atleast_1d(ck["oedometer"][k])) for k in cur}
        sim.load_state_dict({k: (v.item() if isinstance(v, np.ndarray) and v.ndim == 0 else v)
                             for k, v in flatten(ck["oedometer"]["sim"]).items()})
        log.info("resuming the oedometer test after level %d", n0 - 1)
    for n in range(n0, len(levels)):
        s_, b_ = levels[n]
        stage = f"level {n + 1}/{len(levels)}, {s_:.3g} Pa"
        a, e, k0 = oedometer_level(sim, s_, o["tolerance"], 1e-2, sc["packing"]["max_steps"],
                                   progress=lambda d, t, _s, stage=stage: bar(d, t, stage))
        for k, v in zip(("sig", "e", "k0", "br"), (a, e, k0, b_)):
            cur[k].append(v)
        ctx.checkpoint_save({"packing": _pk_state(pk), "oedometer": {
            "level": n, "sim": sim.state_dict(), **{k: np.asarray(v) for k, v in cur.items()}}})
    cc, cr = oedometer_indices(cur["sig"], cur["e"], cur["br"])
    res = OedometerResult(*(np.asarray(cur[k]) for k in ("sig", "e", "k0", "br")), cc, cr)
    store = ctx.results
    base = "/grainscale/oedometer"
    store.put(f"{base}/void_ratio", res.void_ratio, unit="-")
    store.put(f"{base}/effective_stress_pa", res.effective_stress_pa, unit="Pa")
    store.put(f"{base}/k0", res.k0, unit="-")
    store.put(f"{base}/branch", res.branch, names="0 loading, 1 unloading, 2 reloading")
    store.put(f"{base}/compression_index", np.asarray(res.compression_index), unit="-")
    store.attrs(base, compression_index=res.compression_index)
    if math.isfinite(res.recompression_index):  # none without an unload-reload cycle ([oedometer] unload_to_pa = 0)
        store.put(f"{base}/recompression_index", np.asarray(res.recompression_index), unit="-")
        store.attrs(base, recompression_index=res.recompression_index)
    # virgin compression includes irreversible rearrangement, recompression is mostly elastic: Cc > Cr
    # (any granular soil; Terzaghi, Peck & Mesri 1996)
    if math.isfinite(res.recompression_index):
        store.check("dem_oedometer_cc_gt_cr", res.compression_index - res.recompression_index, 0.0,
                    bool(res.compression_index > res.recompression_index), "Cc - Cr", comparison=">")
    # final equilibrium at the last level before the stress check (tighter than the level tolerance)
    from grainscale.packing import compact
    compact(sim, float(o["stresses_pa"][-1]), mode="vertical", tol=0.005, ratio_tol=1e-3,
            max_steps=sc["packing"]["max_steps"], progress=lambda d, t, _s: bar(d, t, "final equilibrium"))
    lw, ws = _write_state(ctx, sim, "final")
    _lw_check(ctx, "dem_love_weber_vs_walls", lw, ws)
    _energy(ctx, sim)
    store.flush()


def report_oedometer(h5: h5py.File, rep) -> None:
    plt = pyplot()

    if "grainscale/oedometer" not in h5:
        rep.section("Oedometer", "no /grainscale/oedometer in results.h5")
        return
    g = h5["grainscale/oedometer"]
    s, e, br = g["effective_stress_pa"][()], g["void_ratio"][()], g["branch"][()]
    at = dict(g.attrs)
    rep.section("Oedometer (K0) test", f"compression index Cc = {at['compression_index']:.4g}, recompression "
                f"index Cr = {at.get('recompression_index', float('nan')):.4g}")
    fig, ax = plt.subplots(figsize=(6, 4))
    for b, lab in ((0, "loading"), (1, "unloading"), (2, "reloading")):
        sel = br == b
        if sel.any():
            ax.semilogx(s[sel], e[sel], "o-", label=lab)
    ax.set_xlabel("vertical effective stress (Pa)")
    ax.set_ylabel("void ratio e")
    ax.legend()
    rep.figure(fig, "oedometer", "Void ratio against log effective stress")
    k0 = g["k0"][()]
    rep.table("Levels", ["sigma'_v (Pa)", "e", "K0", "branch"],
              [[float(a), float(b_), float(c), int(d)] for a, b_, c, d in zip(s, e, k0, br)])
    plt.close("all")


JOBS = {
    "pack": (COMMON, ("packing",), run_pack, report_pack),
    "biaxial": (COMMON + [BIAXIAL], ("packing", "biaxial"), run_biaxial, report_biaxial),
    "oedometer": (COMMON + [OEDOMETER], ("packing", "oedometer"), run_oedometer, report_oedometer),
}
