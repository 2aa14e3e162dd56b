"""The two columns of the multiscale cross-check and what they share (``multiscale_job``, ``cost_accuracy_job``,
``seafloor_job``): packing states (made, preloaded, restored), the parameters measured on a packing (oedometric
modulus and its layers, permeability, porosity, the pore-area coupling b), the time scales derived from them, the
continuum column (P2-P1 Biot, ``continuum``), the grain column (DEM + pore fluid, the same packing), slab means of
the pressure on both, and their comparison (``workflows.crosscheck``).

    c = (k / mu) / (b / E_oed + 1 / M),   Tc = H^2 / c,   s_final = q H_box / E_oed

Stages, checkpoints and results are ``multiscale_job``'s.
"""
from __future__ import annotations

import logging
import math

import numpy as np

from workflows.jobs.fluid_setup import SEDIMENT_DAMPING
from workflows.results import flatten

log = logging.getLogger(__name__)

__all__ = ["restore_packing", "make_packing", "preload", "measure_parameters", "layer_moduli", "layer_modulus_ratio", "_spread_sample", "derived", "schedule", "continuum_column", "continuum_times", "slab_edges", "grain_column", "compare", "_slab_pressures", "LAYER_RATIO_WARN"]


def restore_packing(state: dict, packing: dict):
    """A Simulation rebuilt from a packing's ``state_dict`` (nested or flat): the same classes and settings as
    ``fluid_setup.dense_packing``, so every stage starts from an identical state whether or not the run resumed."""
    from grainscale.contacts import ContactModel
    from grainscale.integrate import LocalDamping
    from grainscale.simulation import Simulation
    from grainscale.state import Grains, Walls

    # copies: Simulation.load_state_dict keeps contiguous arrays as they are, and the run would mutate the
    # caller's (checkpointed) packing state in place
    st = {k: (np.array(v, copy=True) if isinstance(v, np.ndarray) else v) for k, v in flatten(state).items()}
    gd = {k[7:]: np.asarray(v) for k, v in st.items() if k.startswith("grains/")}
    wd = {k[6:]: v for k, v in st.items() if k.startswith("walls/")}
    g = Grains.from_state_dict(gd)
    w = Walls.from_state_dict(wd)
    model = ContactModel(kn=packing["normal_stiffness_n_per_m"], friction=packing["friction"])
    sim = Simulation(g, w, model, gravity=(0.0, 0.0), damping=LocalDamping(SEDIMENT_DAMPING))
    sim.load_state_dict(st)
    sim._forces_valid = False
    return sim


def make_packing(packing: dict, seed: int, preload_pa: float = 0.0) -> dict:
    from workflows.jobs.fluid_setup import dense_packing

    return preload(dense_packing(**packing, seed=seed).state_dict(), packing, preload_pa)


def preload(pstate: dict, packing: dict, preload_pa: float) -> dict:
    """The packing ``pstate`` preloaded by ``preload_pa`` above its compaction stress on the top wall and unloaded
    (``fluid_setup.overconsolidate``); unchanged if ``preload_pa <= 0``."""
    if preload_pa <= 0:
        return pstate
    from workflows.jobs.fluid_setup import overconsolidate

    sim = restore_packing(pstate, packing)
    base = packing["compaction_stress_pa"]
    overconsolidate(sim, base, base + preload_pa)
    return sim.state_dict()


def measure_parameters(pstate: dict, packing: dict, fluid: dict, load_pa: float, layers: int = 1,
                       increments: int = 1) -> dict:
    """E_oed (dry load step in ``increments``), k (Darcy along y), phi, M = Kf/phi, H (base to the drained top-pore
    centroid layer), H_box and the fluid-coupled DEM step, on the packing ``pstate`` (as
    ``fluid_job.run_consolidation``); with ``layers > 1`` also the moduli ``E_layer{i}_pa`` of that many equal
    layers of the box (``layer_moduli``)."""
    from workflows.jobs.fluid_setup import add_fluid, drained_oedometric_modulus, network_permeability

    sim = restore_packing(pstate, packing)
    base = packing["compaction_stress_pa"]
    wl = sim.boundary
    y0, yb, h0 = sim.grains.pos[:, 1].copy(), float(wl.pos[2]), float(wl.height)
    E_oed, b = drained_oedometric_modulus(sim, base, load_pa, volume_coupling=True, increments=increments)
    extra = {}
    if layers > 1:
        E_l = layer_moduli(y0 - yb, sim.grains.pos[:, 1] - y0, h0, h0 - float(wl.height), load_pa, layers,
                           float(np.median(sim.grains.radius)))
        extra = {f"E_layer{i}_pa": float(e) for i, e in enumerate(E_l)}
        extra["stiffness_layers"] = float(layers)
    sim = restore_packing(pstate, packing)
    wl = sim.boundary
    fl = add_fluid(sim, fluid, boundary={"y_max": "drained"}, drained_pressure={"y_max": 0.0})
    k, _, _ = network_permeability(fl, axis=1)
    phi = float(fl.geo.area.sum() / wl.area)
    top = fl.fixed
    H = float(np.average(fl.geo.centroids()[top, 1], weights=fl.geo.area[top]) - wl.pos[2])
    return dict(E_oed_pa=float(E_oed), permeability_m2=float(k), porosity=phi, M_pa=float(fl.kf / phi),
                alpha=1.0, volume_coupling=float(b), H_m=H, H_box_m=float(wl.pos[3] - wl.pos[2]),
                W_m=float(wl.width), dt_s=float(sim.dt), viscosity_pa_s=float(fl.mu), **extra)


def layer_moduli(y, uy, height, settlement, load_pa, layers, radius):
    """Oedometric moduli of ``layers`` equal horizontal layers of a column of ``height`` from a drained load step.

    ``y``: grain heights above the base before the step, ``uy`` their vertical displacements; the base wall is
    fixed and the top wall moved down by ``settlement``.  The displacements at the inner layer boundaries are
    the nodal values of the piecewise-linear field (hat functions on the boundaries, the walls' values fixed)
    fitted by least squares to all grains' displacements at once (exact for a piecewise-linear field, robust to
    single rattling grains); the strain of layer i is ``-(u_{i+1} - u_i) / t_i`` and its modulus
    ``load / strain``.  Their series sum reproduces the measured settlement exactly (the top and bottom values
    are the walls').  Why layers: the grains next to the loaded wall are less well packed than the interior (a
    wall layer takes 4-9 % of the settlement of a 200-grain column whose interior is 6-11 % stiffer than the
    column's mean modulus) and in a consolidation the soft drained top layer and the stiff interior act in
    different places of the pressure profile."""
    from upscaling.boundary_layers import piecewise_layer_moduli

    try:
        return piecewise_layer_moduli(y, uy, np.linspace(0.0, height, layers + 1), settlement, load_pa)
    except ValueError as exc:
        raise ValueError(f"[multiscale] stiffness_layers = {layers}: {exc}; expected fewer, thicker layers") \
            from None


LAYER_RATIO_WARN = 3.0   # max / min layer modulus above which the dry step is taken to have slipped (10 seeds of
                         # the default scene: 1.3-2.3, and 6.0 on the one whose cross-check missed by 19 %)


def layer_modulus_ratio(par: dict) -> float:
    """Largest over smallest layer modulus of the dry load step (1 with one layer)."""
    n = int(par.get("stiffness_layers", 1))
    if n <= 1:
        return 1.0
    E = [par[f"E_layer{i}_pa"] for i in range(n)]
    return float(max(E) / min(E))


def _spread_sample(packing, fluid, load_pa, seed, preload_pa=0.0, layers=1, increments=1):
    """One extra seed's parameters (a top-level function: picklable for the process pool and Dask)."""
    return measure_parameters(make_packing(packing, seed, preload_pa), packing, fluid, load_pa, layers, increments)


def derived(par: dict) -> dict:
    """c = (k/mu) / (b/E_oed + 1/M), Tc = H^2/c, B = b M/(b M + E_oed) of the measured parameters (b: pore area
    lost per unit volumetric strain, ``volume_coupling``; 1 where not measured)."""
    E, M = par["E_oed_pa"], par["M_pa"]
    b = par.get("volume_coupling", 1.0)
    c = (par["permeability_m2"] / par["viscosity_pa_s"]) / (b / E + 1.0 / M)
    return dict(c_m2_s=c, Tc_s=par["H_m"] ** 2 / c, B=b * M / (b * M + E))


def schedule(par: dict, cfg: dict) -> dict:
    """The grain-scale step count, record interval and the steps of the pressure profiles."""
    d = derived(par)
    dt = par["dt_s"]
    n = int(min(cfg["max_steps"], int(math.ceil(cfg["t_end_tc"] * d["Tc_s"] / dt))))
    every = max(1, n // cfg["records"])
    prof_steps = sorted({min(n - 1, max(0, int(math.ceil(tv * d["Tc_s"] / dt)) - 1)) for tv in cfg["profile_tv"]})
    return dict(n=n, every=every, profile_steps=np.asarray(prof_steps, np.int64),
                profile_times=(np.asarray(prof_steps, float) + 1.0) * dt, t_end=n * dt)


def column_layers(par: dict, cfg: dict, ny=None):
    """The continuum column's layers: ``{region: BiotMaterial}``, thicknesses (m, bottom up) and cells per layer
    (``continuum_column``: the bulk ``[0, H]`` split at the ``E_layer{i}_pa`` layers, then the drained cap)."""
    from continuum import BiotMaterial

    H, Hb = par["H_m"], par["H_box_m"]
    n_l = int(par.get("stiffness_layers", 1))
    E_l = [par[f"E_layer{i}_pa"] for i in range(n_l)] if n_l > 1 else [par["E_oed_pa"]]
    edges = np.linspace(0.0, Hb, len(E_l) + 1)
    # pieces between the layer boundaries and the cap boundary H; each takes its layer's modulus
    cuts = np.unique(np.concatenate([edges, [H]]))
    cuts = cuts[np.concatenate([[True], np.diff(cuts) > 1e-9 * Hb])]
    # the grain model expels b (volume_coupling) of fluid per unit strain while its stress side keeps alpha = 1;
    # a symmetric Biot material with the same consolidation (c = (k/mu)/(b/E + 1/M), B = b M/(b M + E), same
    # s_final) is alpha = 1 with k/b and b M
    b = par.get("volume_coupling", 1.0)
    n_bulk = ny or cfg["ny"]
    mats, th, nys = {}, [], []
    for j in range(len(cuts) - 1):
        lo, hi = cuts[j], cuts[j + 1]
        E = E_l[min(len(E_l) - 1, int(np.searchsorted(edges, 0.5 * (lo + hi)) - 1))]
        G = E / 4.0
        in_cap = lo >= H - 1e-9 * Hb
        kk = par["permeability_m2"] / b * (cfg["cap_permeability_factor"] if in_cap else 1.0)
        mats[f"layer{j}"] = BiotMaterial.from_moduli(K=E - G, G=G, alpha=par["alpha"], M=par["M_pa"] * b,
                                                     viscosity=par["viscosity_pa_s"], dim=2, permeability=kk)
        th.append(hi - lo)
        nys.append(cfg["cap_cells"] if in_cap else max(2, int(round(n_bulk * (hi - lo) / H))))
    return mats, th, nys


def continuum_column(par: dict, load_pa: float, cfg: dict, ny=None, growth=None, times=None, load_history=None):
    """Solve the layered continuum column on the measured parameters: the bulk ``[0, H]`` and the drained cap
    ``[H, H_box]``, with the layer moduli ``E_layer{i}_pa`` where measured (else ``E_oed_pa`` throughout).

    ``load_history = (t, q)``: the top load as the grain column's wall carried it (``grain_column``: its PI
    servo overshoots the target by a few % over the first ~2 % of Tc and holds it within 1 % from Tv = 0.03 on),
    linear between the samples, 0 at t = 0 and the last value after them; default the step load ``load_pa``.
    ``s_final`` is the step load's."""
    from continuum import BiotProblem, Displacement, Drained, Traction, meshes
    from continuum.timestepping import solve
    from workflows.jobs.consolidation_reference import load_history as _load_fn

    mats, th, nys = column_layers(par, cfg, ny)
    mesh = meshes.layered_bed(par["W_m"], th, nx=cfg["nx"], ny_per_layer=nys)
    bcs = [Displacement("bottom", 1, 0.0), Displacement("left", 0, 0.0), Displacement("right", 0, 0.0),
           Traction("top", normal=-load_pa if load_history is None else _load_fn(*load_history, -1.0)),
           Drained("top", 0.0)]
    problem = BiotProblem(mesh, materials=mats, bcs=bcs)
    d = derived(par)
    sol = solve(problem, times, scheme=cfg["scheme"], growth=growth or cfg["growth"], dt_max=0.02 * d["Tc_s"])
    top = np.isclose(sol.points[:, 1], par["H_box_m"])
    settle = -np.asarray(sol.displacement)[:, top, 1].mean(axis=1)
    s_final = float(sum(load_pa * t / (m.lam + 2 * m.G) for t, m in zip(th, mats.values())))
    return problem, sol, settle, s_final


def continuum_times(par: dict, sch: dict, cfg: dict) -> np.ndarray:
    d = derived(par)
    t_end = sch["t_end"] * (1 + 1e-6)
    geo = np.geomspace(min(1e-4 * d["Tc_s"], sch["profile_times"][0] / 2), t_end, cfg["n_out"])
    return np.unique(np.concatenate([[0.0], geo, sch["profile_times"]]))


def slab_edges(par: dict, slabs: int) -> np.ndarray:
    return np.linspace(0.0, par["H_m"], slabs + 1)


def grain_column(pstate: dict, packing: dict, fluid: dict, load_pa: float, par: dict, sch: dict, slabs: int,
                 tick=None) -> dict:
    """The grain-scale consolidation: settlement every ``every`` steps, slab pressures at the profile steps."""
    from workflows.jobs.fluid_setup import add_fluid, load_top

    sim = restore_packing(pstate, packing)
    wl = sim.boundary
    fl = add_fluid(sim, fluid, boundary={"y_max": "drained"}, drained_pressure={"y_max": 0.0})
    y0, yb = float(wl.pos[3]), float(wl.pos[2])
    edges = slab_edges(par, slabs) + yb
    rec = {"t": [], "settle": []}
    prof, prof_t = [], []
    want = set(int(s) for s in sch["profile_steps"])
    t0 = sim.time
    n, every = sch["n"], sch["every"]
    counter = {"s": 0}
    tick_every = max(1, n // 50)
    base = packing["compaction_stress_pa"]
    top_load = np.zeros(n)

    def cb():
        s = counter["s"]
        counter["s"] += 1
        top_load[s] = wl.stress()[3] - base
        if s % every == 0:
            rec["t"].append(sim.time - t0)
            rec["settle"].append(y0 - wl.pos[3])
        if s in want:
            c = fl.geo.centroids()[:, 1]
            which = np.searchsorted(edges, c) - 1
            # the drained pores are the boundary (p = 0 at y = H in the continuum), not part of the top slab:
            # half of them by area have their centroid below H and would pull its mean down by ~2 % of the load
            ok = (which >= 0) & (which < slabs) & ~fl.fixed
            w = fl.geo.area[ok]
            num = np.bincount(which[ok], weights=w * fl.p[ok], minlength=slabs)
            den = np.bincount(which[ok], weights=w, minlength=slabs)
            if np.any(den <= 0):
                raise ValueError(f"[multiscale] slabs = {slabs}: a slab of the {par['H_m']:.4g} m column holds no "
                                 f"pore; expected fewer slabs (each at least a pore layer, ~2 grain radii thick)")
            prof.append(num / den)
            prof_t.append(sim.time - t0)
        if tick is not None and s % tick_every == 0:
            tick()

    load_top(sim, base + load_pa, cb, n, every=1)
    if not np.all(np.isfinite(rec["settle"])):
        from grainscale.errors import InstabilityError

        raise InstabilityError("grain-scale column: settlement is not finite (the fluid-coupled step is unstable)")
    return dict(time_s=np.asarray(rec["t"]), settlement_m=np.asarray(rec["settle"]),
                profile_time_s=np.asarray(prof_t), pressure_profiles_pa=np.asarray(prof),
                slab_centre_m=0.5 * (edges[1:] + edges[:-1]) - yb, n_rebuilds=float(fl.n_rebuilds),
                load_time_s=(np.arange(n) + 1.0) * sim.dt, top_load_pa=top_load,
                steps=float(n), dt_s=float(sim.dt))


def compare(grain: dict, t_c, settle_c, slab_p, par: dict, s_final: float, load: float, tol: float, tv_min: float):
    """Both cross-checks; ``slab_p(times, slab_centres)`` gives the continuum's slab pressures."""
    from workflows.crosscheck import pressure_error, settlement_error

    d = derived(par)
    cs = settlement_error(grain["time_s"], grain["settlement_m"], t_c, settle_c, s_final, d["c_m2_s"], par["H_m"],
                          tv_min=tv_min, tolerance=tol)
    pc = slab_p(grain["profile_time_s"], grain["slab_centre_m"])
    cp = pressure_error(grain["pressure_profiles_pa"], pc, load, tolerance=tol)
    return cs, cp, pc


def _slab_pressures(sol, W, n_gauss=6):
    """``at(times, y)``: the continuum pressure averaged over each slab (equal slabs centred on ``y``; Gauss-
    Legendre in y on the centre line), at the solution times nearest ``times``: the same quantity as the grain
    column's area-weighted slab means (a centre value differs from the mean by the profile's curvature, up to
    0.7 % of the load next to the drained top at Tv = 0.05)."""
    times = np.asarray(sol.times)
    xg, wg = np.polynomial.legendre.leggauss(n_gauss)

    def at(tp, y):
        y = np.asarray(y, float)
        half = 0.5 * (y[1] - y[0]) if len(y) > 1 else y[0]
        ys = (y[:, None] + half * xg[None, :]).ravel()
        x = np.column_stack([np.full(len(ys), 0.5 * W), ys])
        out = []
        for t in tp:
            i = int(np.argmin(np.abs(times - t)))
            out.append(np.asarray(sol.pressure_at(x, i), float).reshape(len(y), n_gauss) @ wg / 2.0)
        return np.asarray(out)
    return at
