"""Jobs for the seed's four validation scenes of the pore fluid coupled to the grains (issue 4; seed quarterly
report, Subtask 4.1, Figures 4-7).  Each builds a compacted packing (random placement + servo-wall compaction,
``grainscale.packing.compact``), adds ``grainscale.fluid_effect.FluidEffect`` and checks an analytic expectation:

* ``isochoric-pressurization``: fixed walls, pore pressure raised in stages (uniform injection); the total wall
  stress rises by ``alpha dp`` with ``alpha = 1`` (rigid grains, EQUATIONS.md: Biot with incompressible grains)
  while the effective (contact) stress is unchanged.  Check: fitted slope d sigma_wall / d p within 2 % of 1.
* ``inflow-outflow``: sealed sample with fixed walls (grains held: a rigid skeleton, the seed's "rigid grains"
  storage) fed then drained through the bottom wall in volume steps;
  each plateau ``dp = M dVf / V`` with ``M = Kf / phi`` (rigid grains, fixed walls: the pore volume is fixed), and
  the outflow returns the sample to its start.  Checks: plateaus within 2 %, return within 1 % of the peak.
* ``uniaxial-pressurization``: grains held fixed, pressure stepped on the x_min face; width-averaged p(x, t)
  against the 1D diffusion series ``p/p1 = 1 - sum 4/((2n+1) pi) sin((2n+1) pi x/(2L)) exp(-(2n+1)^2 pi^2 D t/(4L^2))``
  (sealed far end), ``D = k M / mu`` with k from a steady Darcy solve on the same network and ``M = Kf / phi``.
  Check: relative L2 error <= 5 %.
* ``consolidation``: the packing is first preloaded to ``base + preload_ratio * load`` and unloaded
  (``overconsolidate``: the test then runs on the nearly elastic reloading branch); drained top, step load on the
  top wall (load-controlled by a PI servo whose gain is set by the contact stiffness of the wall's grains),
  Terzaghi with ``c = (k/mu) / (b/E_oed + 1/M)`` from E_oed measured by a drained load step on the same packing
  and k from a steady Darcy solve.  ``b = d(pore area) / d(box area)`` is measured in
  the same dry step: the network's pore area is the void (overlap lenses added back), so a compression shrinks the
  box by more than the pore space (the lenses grow; ~11 % at kn/p = 100, upscaling.rve), while the fluid force
  (chord rule + throat shear) keeps alpha = 1 on the stress side.  The fluid expelled per unit strain is
  therefore b, not 1.  Terzaghi is superposed over the load the servo wall applied (``terzaghi_history``; the PI
  wall overshoots the step by up to 5 % for a few hundred steps).  Checks: settlement error <= 5 % of the final
  settlement for Tv >= 0.02; deep pore pressure (area average over the lowest 15 % of the drainage length) right
  after loading within 2.5 % of the load of Terzaghi's, "right after" being the window where Terzaghi's
  band-averaged pressure for the step is still >= 0.99 B q (Tv < ~0.06), and the two plateaus (maxima) in it
  compared.  The whole pressure curve (``p_analytic``) is stored and its largest deviation over Tv >= 0.02
  reported (``p_curve_err``), and the step-load references too (``analytic_step``, ``p_analytic_step``,
  ``err_step``).

The coupled runs take their local damping relative to the neighbours' mean velocity (``[fluid]
damping_reference``, set by ``add_fluid``): PFC's rule holds part of the load against a creeping column.
"""
from __future__ import annotations

import logging
import math

import numpy as np

from workflows.schema import Key, Section

log = logging.getLogger(__name__)

PACKING = Section("packing", [
    Key("grains", "int", 300, "number of grains", lo=10, hi=200000),
    Key("radius_m", "float", 1e-4, "mean grain radius", unit="m", lo=0.0, lo_open=True),
    Key("polydispersity", "float", 0.2, "radii uniform in r (1 +- this)", lo=0.0, hi=0.9),
    Key("aspect", "float", 1.0, "box height / width", lo=0.05, hi=20.0),
    Key("compaction_stress_pa", "float", 1e5, "isotropic compaction stress", unit="Pa", lo=0.0, lo_open=True),
    Key("normal_stiffness_n_per_m", "float", 1e7, "contact normal stiffness kn", unit="N/m", lo=0.0,
        lo_open=True),
    Key("friction", "float", 0.3, "Coulomb friction coefficient", lo=0.0, hi=10.0),
    Key("density_kg_m3", "float", 2650.0, "grain density", unit="kg/m^3", lo=0.0, lo_open=True),
], doc="random placement + servo-wall compaction (gravity off)")

FLUID = Section("fluid", [
    Key("bulk_modulus_pa", "float", 2.2e9, "fluid bulk modulus Kf", unit="Pa", lo=0.0, lo_open=True),
    Key("viscosity_pa_s", "float", 1e-3, "fluid viscosity", unit="Pa s", lo=0.0, lo_open=True),
    Key("residual_aperture_m", "float", 0.0, "residual aperture w0 (0 = 1e-3 mean radius)", unit="m", lo=0.0),
    Key("solver", "str", "lu-pcg", "linear solver", choices=("lu-pcg", "cholmod-pcg", "jacobi-pcg", "direct")),
    Key("pressure_every", "int", 1, "pressure solve every n mechanical steps (held in between; a held pressure "
        "gains energy every interval: 4-8 run, 16 went unstable on the consolidation column)", lo=1),
    Key("conductance_every", "int", 1, "conductances refreshed every m pressure solves", lo=1),
    Key("rebuild_tol", "float", 0.05, "regular-Delaunay violation that triggers a rebuild", lo=0.0),
    Key("solver_rtol", "float", 1e-6, "pressure solve tolerance, relative to max |p|", lo=0.0, lo_open=True,
        hi=1.0),
    Key("dt_safety", "float", 0.3, "fraction of the fluid-coupling critical step", lo=0.01, hi=1.0),
    Key("damping_reference", "str", "neighbours", "local damping of the coupled run relative to: the mean velocity "
        "of each grain's touching neighbours, or rest (PFC)", choices=("neighbours", "rest")),
], doc="pore fluid on the regular-triangulation network")

ISO = Section("isochoric", [
    Key("stages_pa", "floats", [2e4, 4e4, 6e4, 8e4, 1e5], "pore pressure of each stage", unit="Pa"),
    Key("steps_per_stage", "int", 1500, "DEM steps to relax each stage", lo=1),
    Key("tolerance", "float", 0.02, "relative tolerance on d sigma / d p = 1", lo=0.0),
])
INOUT = Section("inflow_outflow", [
    Key("volume_steps", "floats", [1e-6, 1e-6, -1e-6, -1e-6], "injected fluid per step, fraction of pore area",
        unit="-"),
    Key("injection_steps", "int", 400, "DEM steps over which each volume is injected", lo=1),
    Key("rest_steps", "int", 600, "DEM steps of each plateau", lo=1),
    Key("tolerance", "float", 0.02, "relative tolerance of the plateaus", lo=0.0),
])
UNI = Section("uniaxial", [
    Key("pressure_pa", "float", 1e4, "pressure step on the x_min face", unit="Pa"),
    Key("t_end_tc", "float", 0.5, "duration in units of L^2 / D", lo=0.0, lo_open=True),
    Key("n_steps", "int", 2000, "time steps (grains fixed, so the step is the flow's)", lo=10),
    Key("tolerance", "float", 0.05, "relative L2 tolerance", lo=0.0),
])
CONS = Section("consolidation", [
    Key("load_pa", "float", 2e4, "step load on the top wall", unit="Pa", lo=0.0, lo_open=True),
    Key("t_end_tc", "float", 1.0, "duration in units of H^2 / c", lo=0.0, lo_open=True),
    Key("max_steps", "int", 60000, "cap on DEM steps", lo=100),
    Key("tolerance", "float", 0.05, "settlement error tolerance (fraction of the final settlement)", lo=0.0),
    Key("preload_ratio", "float", 1.5, "preload above the base stress before the test, in units of the load "
        "(0 = none: the test then starts on the virgin compression branch)", lo=0.0, hi=100.0),
    Key("pressure_tolerance", "float", 0.025, "deep pore pressure after loading vs B * load, fraction of the "
        "load", lo=0.0),
])


# ---------------------------------------------------------------------------------------------- building blocks
def dense_packing(grains=300, radius_m=1e-4, polydispersity=0.2, aspect=1.0, compaction_stress_pa=1e5,
                  normal_stiffness_n_per_m=1e7, friction=0.3, density_kg_m3=2650.0, seed=0):
    """A compacted packing in a walled box: RSA at ~0.45 then servo walls to the stress (no gravity).
    Returns the Simulation (walls fixed afterwards)."""
    from grainscale.contacts import ContactModel
    from grainscale.integrate import LocalDamping
    from grainscale.packing import compact
    from grainscale.pore_network import rsa_disks
    from grainscale.simulation import Simulation
    from grainscale.state import Grains, Walls

    R = radius_m
    A = grains * math.pi * R * R * (1 + polydispersity ** 2 / 3) / 0.45
    W = math.sqrt(A / aspect)
    box = np.array([0.0, W, 0.0, W * aspect])
    pos, rad = rsa_disks(grains, box, R, polydispersity=polydispersity, seed=seed, max_tries=5000)
    g = Grains.create(pos, rad, density=density_kg_m3)
    w = Walls.box(*box)
    model = ContactModel(kn=normal_stiffness_n_per_m, friction=friction)
    sim = Simulation(g, w, model, gravity=(0.0, 0.0), damping=LocalDamping(0.7))
    w.max_speed = 0.05 * R / sim.dt
    compact(sim, compaction_stress_pa)
    return fix_walls_and_rest(sim)


def fix_walls_and_rest(sim, blocks: int = 20, block_steps: int = 200, ratio: float = 1e-3):
    """Stop all four walls, relax in blocks of ``block_steps`` until the unbalanced-force ratio is below
    ``ratio`` (at most ``blocks``), then start from rest: a fluid added later sees no residual motion."""
    for k in range(4):
        sim.boundary.set_velocity(k, 0.0)
    return relax_to_rest(sim, blocks, block_steps, ratio)


def relax_to_rest(sim, blocks: int = 20, block_steps: int = 200, ratio: float = 1e-3):
    """Step in blocks until the unbalanced-force ratio is below ``ratio`` (at most ``blocks`` blocks), then zero
    the grain velocities and spins.  The walls keep their modes (servo or fixed)."""
    for _ in range(int(blocks)):
        sim.step(int(block_steps))
        if sim.unbalanced_force_ratio() < ratio:
            break
    sim.grains.vel[:] = 0.0
    sim.grains.omega[:] = 0.0
    return sim


def overconsolidate(sim, base_pa: float, peak_pa: float, steps: int = 3000):
    """Preload the top wall of a packing made by ``dense_packing`` to ``peak_pa``, unload to ``base_pa`` (servo
    of ``_load_top``, ``steps`` DEM steps each), fix the walls, relax and start from rest.

    Why: a freshly compacted packing sits on its virgin compression branch, where a small load increment makes
    contacts slide and the skeleton contract at constant effective stress; under undrained loading that
    contraction pressurises the pore fluid beyond the load (observed: deep pressure 1.09-1.15 x the load on the
    default consolidation packing), which no elastic theory (Terzaghi, Biot) describes.  On the reloading branch
    below a previous peak the skeleton responds nearly elastically, as in a laboratory oedometer test on a
    preconsolidated sample."""
    if peak_pa <= base_pa:
        return sim
    _load_top(sim, peak_pa, None, steps)
    _load_top(sim, base_pa, None, steps)
    return fix_walls_and_rest(sim)


PRESSURE_INTERVAL_LIMIT = 1.0   # omega T above which a held pressure was measured to lose accuracy (stable_dt)


def add_fluid(sim, fluid: dict, **kw):
    """Attach a FluidEffect to an existing Simulation (calls setup), set a stable step and the reference of its
    local damping (``fluid["damping_reference"]``, default "neighbours": a creeping, consolidating skeleton is not
    held back by the damping; ``grainscale.integrate``)."""
    from grainscale.fluid_effect import FluidEffect
    from grainscale.integrate import LocalDamping

    r = float(sim.grains.radius.mean())
    w0 = fluid.get("residual_aperture_m", 0.0) or 1e-3 * r
    fl = FluidEffect(bulk_modulus=fluid["bulk_modulus_pa"], viscosity=fluid["viscosity_pa_s"], residual_aperture=w0,
                     solver=fluid.get("solver", "lu-pcg"), pressure_every=fluid.get("pressure_every", 1),
                     conductance_every=fluid.get("conductance_every", 1), rebuild_tol=fluid.get("rebuild_tol", 0.05),
                     rtol=fluid.get("solver_rtol", 1e-6), **kw)
    if isinstance(sim.damping, LocalDamping):
        sim.damping = LocalDamping(sim.damping.a, reference=fluid.get("damping_reference", "neighbours"))
    sim.effects.append(fl)
    fl.setup(sim)
    sim._forces_valid = False
    dts = fl.stable_dt(sim, safety=fluid.get("dt_safety", 0.3))
    if dts < sim.dt:
        log.info("fluid: DEM step reduced from %.3g s to %.3g s (fluid-coupling stiffness)", sim.dt, dts)
        sim.dt = dts
    if fl.pressure_every > 1:
        wt = fl.interval_omega_t(sim)
        if wt > PRESSURE_INTERVAL_LIMIT:
            log.warning("fluid.pressure_every = %d: the fluid coupling over one interval has omega T = %.2f "
                        "(> %.1f: the held pressure gains energy faster than the damping takes it; measured on "
                        "the consolidation column: 1.16 lost accuracy, 1.34 went unstable); use a smaller "
                        "pressure_every", fl.pressure_every, wt, PRESSURE_INTERVAL_LIMIT)
    return fl


def network_permeability(fl, axis=0):
    """Steady Darcy permeability (m^2) of the current network along ``axis``: p = 1 on the pores at the low
    wall, 0 at the high wall, others sealed; ``k = Q mu L_eff / (dp W)`` with L_eff the distance between the
    centroid layers of the two sets of boundary pores.  Also returns (L_eff, x_in)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    net, geo = fl.net, fl.geo
    lo, hi = (0, 1) if axis == 0 else (2, 3)
    a = np.zeros(net.n_pores, bool)
    b = np.zeros(net.n_pores, bool)
    a[net.wall_pores(lo)] = True
    b[net.wall_pores(hi)] = True
    b &= ~a
    i, j = net.th_tri[:, 0], net.th_tri[:, 1]
    C = geo.cond
    n = net.n_pores
    Lap = sp.coo_matrix((np.r_[-C, -C, C, C], (np.r_[i, j, i, j], np.r_[j, i, i, j])), shape=(n, n)).tocsr()
    fixed = a | b
    pf = np.where(a, 1.0, 0.0)
    free = ~fixed
    A = Lap[free][:, free]
    rhs = -Lap[free][:, fixed] @ pf[fixed]
    p = pf.copy()
    p[free] = spla.spsolve(A.tocsc(), rhs)
    q = Lap @ p
    Q = float(q[a].sum())
    c = geo.centroids()
    x_in = float(np.average(c[a, axis], weights=geo.area[a]))
    x_out = float(np.average(c[b, axis], weights=geo.area[b]))
    wp = fl.sim.boundary.pos
    Wd = (wp[3] - wp[2]) if axis == 0 else (wp[1] - wp[0])
    L_eff = x_out - x_in
    return Q * fl.mu * L_eff / (1.0 * Wd), L_eff, x_in


def diffusion_1d(x, t, L, D):
    """p/p1 for p(0)=p1, dp/dx(L)=0, p(x,0)=0 (Carslaw & Jaeger; the Terzaghi series in another variable)."""
    x = np.asarray(x, dtype=float)[None, :]
    t = np.asarray(t, dtype=float)[:, None]
    s = np.zeros((t.shape[0], x.shape[1]))
    for n in range(200):
        k = (2 * n + 1) * math.pi / (2 * L)
        s += 4 / ((2 * n + 1) * math.pi) * np.sin(k * x) * np.exp(-k * k * D * t)
    return 1.0 - s


def terzaghi_degree(Tv):
    """Degree of consolidation U(Tv) (one drained face)."""
    Tv = np.asarray(Tv, dtype=float)
    U = np.zeros_like(Tv)
    for m in range(200):
        M = math.pi * (2 * m + 1) / 2
        U += 2 / M ** 2 * np.exp(-M * M * Tv)
    return 1.0 - U


def load_history(t, q, scale=1.0):
    """``f(time)``: ``scale * q`` linear in the samples ``(t, q)`` of a load history, from 0 at time 0, held after
    the last sample (numbers or arrays of times)."""
    tt = np.concatenate([[0.0], np.asarray(t, float)])
    qq = scale * np.concatenate([[0.0], np.asarray(q, float)])
    return lambda time: np.interp(time, tt, qq)


def terzaghi_history(Tv, Tv_load, q_load, step_response, max_increments=1000):
    """Linear superposition of a step response over a load history (Duhamel): ``sum_k dq_k f(Tv - Tv_k)``.

    ``Tv_load, q_load``: the load applied (samples, e.g. every DEM step; 0 before the first); it is taken in
    at most ``max_increments`` increments ``dq_k`` at the ends ``Tv_k`` of equal blocks of samples.
    ``step_response(x)``: the response to a unit step at x = 0 (``terzaghi_degree`` or ``terzaghi_pressure``),
    called for x > 0 only (it is 0 before the step).  Used because a servo wall brings a load within ~1-2 % of
    Tc, not instantly, and overshoots it by a few % meanwhile; the checks compare with the solution for the
    load actually applied."""
    Tv = np.atleast_1d(np.asarray(Tv, float))
    Tv_load = np.asarray(Tv_load, float)
    q_load = np.asarray(q_load, float)
    block = max(1, int(math.ceil(len(q_load) / max_increments)))
    ends = np.arange(block - 1, len(q_load), block)
    if ends[-1] != len(q_load) - 1:
        ends = np.append(ends, len(q_load) - 1)
    dq = np.diff(np.concatenate([[0.0], q_load[ends]]))
    out = np.zeros(len(Tv))
    for tk, d in zip(Tv_load[ends], dq):
        later = Tv > tk
        if d != 0.0 and later.any():
            out[later] += d * np.asarray(step_response(Tv[later] - tk), float)
    return out


# ---------------------------------------------------------------------------------------------- the four runs
def run_isochoric(packing: dict, fluid: dict, stages_pa, steps_per_stage, seed=0):
    sim = dense_packing(**packing, seed=seed)
    wl = sim.boundary
    sim.step(200)
    s0 = wl.stress().copy()
    fl = add_fluid(sim, fluid)
    out = {"p": [0.0], "wall_stress": [s0], "eff_stress": [s0]}
    for ps in stages_pa:
        fl.set_uniform_pressure(ps)
        sim._forces_valid = False
        sim.step(int(steps_per_stage))
        pm = fl.mean_pressure()
        s = wl.stress().copy()
        # effective (contact) part: total minus the fluid load on the walls, p times the wall lengths
        out["p"].append(pm)
        out["wall_stress"].append(s)
        out["eff_stress"].append(s - pm)
    out = {k: np.asarray(v) for k, v in out.items()}
    mean_s = out["wall_stress"].mean(axis=1)
    slope = float(np.polyfit(out["p"], mean_s, 1)[0])
    out["slope"] = slope
    out["porosity"] = float(fl.geo.area.sum() / wl.area)
    out["n_rebuilds"] = fl.n_rebuilds
    return out


def run_inflow_outflow(packing: dict, fluid: dict, volume_steps, injection_steps, rest_steps, seed=0,
                       rigid=True):
    sim = dense_packing(**packing, seed=seed)
    if rigid:
        # a rigid skeleton (grains held): the pore volume is fixed, so the storage is exactly phi / Kf
        sim.grains.fixed[:] = True
        sim.grains.vel[:] = 0.0
    fl = add_fluid(sim, fluid, boundary={"y_min": "fed"})
    Vp = float(fl.geo.area.sum())
    phi = Vp / sim.boundary.area
    M = fl.kf / phi
    rate = {"q": 0.0}
    fl.fed_flux["y_min"] = lambda t: rate["q"]
    probe = np.linspace(0, fl.net.n_pores - 1, 4).astype(int)
    th = int(np.argmax(fl.geo.cond))
    rec = {"t": [], "p_mean": [], "p_probe": [], "V_probe": [], "q_throat": [], "injected": []}

    t0 = sim.time

    def record():
        rec["t"].append(sim.time - t0)
        rec["p_mean"].append(fl.mean_pressure())
        rec["p_probe"].append(fl.p[probe].copy())
        rec["V_probe"].append(fl.geo.area[probe].copy())
        i, j = fl.net.th_tri[th]
        rec["q_throat"].append(fl.geo.cond[th] * (fl.p[i] - fl.p[j]))
        rec["injected"].append(fl.source_volume)

    record()
    plateaus = []
    expected = []
    cum = 0.0
    for dv in volume_steps:
        vol = dv * Vp
        rate["q"] = vol / (injection_steps * sim.dt)
        for _ in range(injection_steps // 10):
            sim.step(10)
            record()
        rate["q"] = 0.0
        for _ in range(rest_steps // 10):
            sim.step(10)
            record()
        cum += vol
        plateaus.append(fl.mean_pressure())
        expected.append(M * cum / sim.boundary.area)
    rec = {k: np.asarray(v) for k, v in rec.items()}
    rec.update(plateaus=np.asarray(plateaus), expected=np.asarray(expected), M=M, phi=phi,
               spread=float(fl.p.max() - fl.p.min()))
    return rec


def run_uniaxial(packing: dict, fluid: dict, pressure_pa, t_end_tc, n_steps, seed=0):
    sim = dense_packing(**packing, seed=seed)
    sim.grains.fixed[:] = True
    sim.grains.vel[:] = 0.0
    fl = add_fluid(sim, fluid, boundary={"x_min": "drained"}, drained_pressure={"x_min": 0.0})
    k, L_eff, x_in = network_permeability(fl, axis=0)
    phi = float(fl.geo.area.sum() / sim.boundary.area)
    M = fl.kf / phi
    D = k * M / fl.mu
    L = float(sim.boundary.pos[1] - x_in)
    T = L * L / D
    fl.drained_pressure["x_min"] = pressure_pa
    sim.dt = t_end_tc * T / n_steps
    c = fl.geo.centroids()
    nb = 12
    edges = np.linspace(x_in, sim.boundary.pos[1], nb + 1)
    which = np.clip(np.searchsorted(edges, c[:, 0]) - 1, 0, nb - 1)
    xb = 0.5 * (edges[1:] + edges[:-1]) - x_in
    out_t = t_end_tc * T * np.array([0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0])
    prof = []
    times = []
    k_out = 0
    t0 = sim.time
    for s in range(n_steps):
        sim.step(1)
        while k_out < len(out_t) and sim.time - t0 >= out_t[k_out] * (1 - 1e-9):
            w = fl.geo.area
            num = np.bincount(which, weights=w * fl.p, minlength=nb)
            den = np.bincount(which, weights=w, minlength=nb)
            prof.append(num / den / pressure_pa)
            times.append(sim.time - t0)
            k_out += 1
    prof = np.asarray(prof)
    times = np.asarray(times)
    ana = diffusion_1d(xb, times, L, D)
    l2 = float(np.sqrt(((prof - ana) ** 2).sum() / (ana ** 2).sum()))
    return dict(x=xb, t=times, profile=prof, analytic=ana, l2=l2, k=k, D=D, L=L, M=M, phi=phi, T=T)


def drained_oedometric_modulus(sim, base_pa: float, load_pa: float, volume_coupling: bool = False,
                               increments: int = 1):
    """E_oed = load / vertical strain of a dry load step ``base -> base + load`` on the top wall of ``sim``.

    The load is raised in ``increments`` equal steps, each held in blocks of 1000 steps until the settlement
    changes by less than 0.2 % per block (at most 60 blocks; with the PI servo of ``_load_top`` about 3).  One
    increment is the seed's "drained load step"; in a consolidation the skeleton takes up the load gradually as
    the fluid drains, and a gradual dry loading slides fewer contacts than a sudden one: on the default
    consolidation packing 10 increments give a 2.5 % stiffer modulus, which matches the final settlement of the
    coupled column to 0.2 % (the multiscale job uses 10; the ``consolidation`` scene keeps the single step, its
    Terzaghi check being stated for "a drained load step").  Moves ``sim``: pass a copy or restore its state
    afterwards.

    ``volume_coupling=True`` returns ``(E_oed, b)`` with ``b = -d(pore area) / -d(box area)`` over the same step,
    the pore area of the fluid's pore network (``FluidEffect`` geometry, the void with the overlap lenses added
    back) on the network of the start state: the fluid volume expelled per unit volumetric strain (< 1: the
    contact lenses grow under the load).
    """
    wl = sim.boundary
    H0 = wl.height
    probe = None
    if volume_coupling:
        from grainscale.fluid_effect import FluidEffect

        probe = FluidEffect(residual_aperture=1e-3 * float(sim.grains.radius.mean()))
        probe.setup(sim)              # geometry only: not attached to sim.effects
        vp0, a0 = float(probe.geo.area.sum()), float(wl.area)
    for i in range(1, int(increments) + 1):
        prev = None
        for _ in range(60):
            _load_top(sim, base_pa + load_pa * i / increments, None, 1000)
            s_now = H0 - wl.height
            if prev is not None and abs(s_now - prev) <= 2e-3 * abs(s_now):
                break
            prev = s_now
    E_oed = load_pa / ((H0 - wl.height) / H0)
    if probe is None:
        return E_oed
    probe._update_geo_positions(probe.geo)
    probe.geo.update_areas()
    b = (vp0 - float(probe.geo.area.sum())) / (a0 - float(wl.area))
    return E_oed, b


def terzaghi_pressure(Tv, z_lo, z_hi, n_z=31, n_terms=200):
    """Terzaghi's excess pore pressure / initial pressure, averaged over the depth band ``z_lo <= z/H <= z_hi``
    (z from the drained face, sealed base at z = H): ``sum 2/M sin(M z/H) exp(-M^2 Tv)``, ``M = (2m+1) pi/2``."""
    Tv = np.atleast_1d(np.asarray(Tv, dtype=float))
    zs = np.linspace(z_lo, z_hi, n_z)
    m = (2 * np.arange(n_terms) + 1) * math.pi / 2
    band = np.sin(np.outer(zs, m)).mean(axis=0) * 2 / m            # (n_terms,)
    return np.exp(-np.outer(Tv, m * m)) @ band


def run_consolidation(packing: dict, fluid: dict, load_pa, t_end_tc, max_steps, seed=0, preload_ratio=1.5):
    sim = dense_packing(**packing, seed=seed)
    wl = sim.boundary
    base = packing["compaction_stress_pa"]
    overconsolidate(sim, base, base + preload_ratio * load_pa)
    # oedometric modulus: a drained (dry) load step of the same size on a copy of the state
    state = sim.state_dict()
    E_oed, b = drained_oedometric_modulus(sim, base, load_pa, volume_coupling=True)
    sim.load_state_dict(state)
    sim._forces_valid = False
    fl = add_fluid(sim, fluid, boundary={"y_max": "drained"}, drained_pressure={"y_max": 0.0})
    k, L_eff, y_in = network_permeability(fl, axis=1)
    phi = float(fl.geo.area.sum() / wl.area)
    M = fl.kf / phi
    H_box = float(wl.pos[3] - wl.pos[2])
    # drainage length: from the base to the centroid layer of the drained (Dirichlet) top pores
    top = fl.fixed
    H = float(np.average(fl.geo.centroids()[top, 1], weights=fl.geo.area[top]) - wl.pos[2])
    # storage: the pore area lost per unit strain is b (not 1: overlap lenses), fluid compressibility 1/M
    c = (k / fl.mu) / (b / E_oed + 1.0 / M)
    Tc = H * H / c
    s_inf = load_pa * H_box / E_oed
    B = b * M / (b * M + E_oed)
    y0 = wl.pos[3]
    y_deep = wl.pos[2] + 0.15 * H
    rec = {"t": [], "settle": [], "p_deep": [], "sigma_total": [], "pore_area": [], "box_area": []}
    n = min(max_steps, int(math.ceil(t_end_tc * Tc / sim.dt)))
    every = max(1, n // 400)
    top_load = np.zeros(n)          # the load the wall applied, every step
    count = [0]

    t0 = sim.time

    def cb():
        top_load[count[0]] = wl.stress()[3] - base
        count[0] += 1
        if (count[0] - 1) % every:
            return
        rec["t"].append(sim.time - t0)
        rec["settle"].append(y0 - wl.pos[3])
        deep = fl.geo.centroids()[:, 1] < y_deep      # recomputed: the network may have been rebuilt
        rec["p_deep"].append(float(np.average(fl.p[deep], weights=fl.geo.area[deep])))
        rec["sigma_total"].append(float(wl.stress()[3]))
        rec["pore_area"].append(float(fl.geo.area.sum()))
        rec["box_area"].append(float(wl.area))

    _load_top(sim, base + load_pa, cb, n, every=1)
    rec = {kk: np.asarray(v) for kk, v in rec.items()}
    Tv = rec["t"] / Tc
    Tv_load = (np.arange(n) + 1.0) * sim.dt / Tc
    # Terzaghi for the load the wall applied (terzaghi_history; the step-load figures are kept as *_step):
    # instantaneous (undrained) settlement s_u = q H / (E_oed + b M), then Terzaghi between s_u and s_inf
    s_u = load_pa * H_box / (E_oed + b * M)
    q_now = load_history(Tv_load, top_load)(Tv)
    ana = (s_u * q_now + (s_inf - s_u) * terzaghi_history(Tv, Tv_load, top_load, terzaghi_degree)) / load_pa
    ana_step = s_u + (s_inf - s_u) * terzaghi_degree(Tv)
    sel = Tv >= 0.02

    def max_dev(x, ref, scale):
        return float(np.max(np.abs(x[sel] - ref[sel])) / scale) if sel.any() else float("nan")

    err, err_step = max_dev(rec["settle"], ana, s_inf), max_dev(rec["settle"], ana_step, s_inf)
    # deep pressure: Terzaghi averaged over the same band (the lowest 15 % of the drainage length)
    def band(x):
        return terzaghi_pressure(x, 0.85, 1.0)

    p_ana = B * terzaghi_history(Tv, Tv_load, top_load, band)
    p_ana_step = B * load_pa * band(Tv)
    # "right after loading": the window in which Terzaghi's deep pressure for the step is still >= 99 % of B q
    # (Tv < ~0.06); both the DEM pressure and the applied-load solution rise over the loading transient, so the
    # plateaus (maxima) in that window are compared
    early = (Tv > 0.0) & (p_ana_step >= 0.99 * B * load_pa)
    p_deep0 = float(rec["p_deep"][early].max()) if early.any() else float("nan")
    p_ana0 = float(p_ana[early].max()) if early.any() else float("nan")
    return dict(rec, Tv=Tv, analytic=ana, p_analytic=p_ana, analytic_step=ana_step, p_analytic_step=p_ana_step,
                Tv_load=Tv_load, top_load=top_load, err=err, err_step=err_step, E_oed=E_oed, k=k, M=M, phi=phi,
                c=c, Tc=Tc, s_inf=s_inf, B=B, p_deep0=p_deep0, p_ana0=p_ana0,
                p_curve_err=max_dev(rec["p_deep"], p_ana, load_pa), load=load_pa, H=H, volume_coupling=b,
                preload_ratio=preload_ratio, tv_early_end=float(Tv[early].max()) if early.any() else 0.0)


def _load_top(sim, target_pa, cb, n_steps, k_total=None, every=100, gain=0.2, integral_steps=50.0):
    """Load control of the top wall (a PI servo): its velocity from the stress error ``e = sigma - target``,

        v = gain W / (k_total dt) * (e + (1 / integral_steps) * sum over past steps of e),

    ``k_total`` (N/m) the stiffness the wall sees (default: the contact stiffness of one row of grains).  The
    proportional part closes a fraction ``gain`` of the gap per step; the integral part removes the steady lag
    of a purely proportional servo while the sample keeps settling (under consolidation that lag was 5 % of the
    load for most of the run, so the load applied was not the step load of Terzaghi's solution).  The integral
    is clamped so that it alone never asks for more than the wall's ``max_speed`` (no wind-up).  It overshoots
    the target by 2.5-5 % for a few hundred steps after a step (the integral gathers the loading transient);
    starting the integral only near the target removes the overshoot but brings the wall to the load 2-3 x
    later, which measured worse on the multiscale cross-check, so the checks compare with Terzaghi's solution
    for the load the wall applied (``terzaghi_history``)."""
    wl = sim.boundary
    wl.set_velocity(3, 0.0)
    W = wl.width
    if k_total is None:
        k_total = sim.model.kn * max(1, int(W / (2 * float(sim.grains.radius.mean())))) / W * W
    kp = gain * W / (k_total * sim.dt)
    i_max = wl.max_speed / kp if integral_steps > 0 else 0.0
    acc = 0.0
    for s in range(int(n_steps)):
        err = wl.stress()[3] - target_pa
        if integral_steps > 0:
            acc = min(i_max, max(-i_max, acc + err / integral_steps))
        v = kp * (err + acc)
        wl.vel[3] = float(np.clip(v, -wl.max_speed, wl.max_speed))
        sim.step(1)
        if cb is not None and s % every == 0:
            cb()


# ---------------------------------------------------------------------------------------------- job glue
def _store_run(ctx, name, out, checks):
    store = ctx.results
    for k, v in out.items():
        if isinstance(v, np.ndarray):
            store.put(f"/grainscale/fluid/{name}/{k}", v)
        elif isinstance(v, (int, float, np.floating, np.integer)):
            store.attrs(f"/grainscale/fluid/{name}", **{k: float(v)})
    for c in checks:
        store.check(*c)
    store.flush()


def _run_iso(ctx):
    s = ctx.scene
    c = s.get("isochoric", ISO.defaults())
    out = run_isochoric(s["packing"], s["fluid"], c["stages_pa"], c["steps_per_stage"], seed=ctx.seed)
    err = abs(out["slope"] - 1.0)
    _store_run(ctx, "isochoric", out, [("isochoric_wall_stress_slope", err, c["tolerance"], err <= c["tolerance"],
                                        f"fitted d sigma_wall/d p = {out['slope']:.4f}, expected alpha = 1")])


def _run_inout(ctx):
    s = ctx.scene
    c = s.get("inflow_outflow", INOUT.defaults())
    out = run_inflow_outflow(s["packing"], s["fluid"], c["volume_steps"], c["injection_steps"], c["rest_steps"],
                             seed=ctx.seed)
    pl, ex = out["plateaus"], out["expected"]
    peak = float(np.abs(ex).max())
    nz = np.abs(ex) > 1e-12 * peak
    err = float(np.max(np.abs(pl[nz] - ex[nz]) / np.abs(ex[nz]))) if nz.any() else 0.0
    ret = float(abs(pl[-1]) / peak)
    _store_run(ctx, "inflow_outflow", out, [
        ("inflow_plateaus_rel", err, c["tolerance"], err <= c["tolerance"], "plateau mean p vs M dVf / V"),
        ("outflow_return_rel", ret, 0.01, ret <= 0.01, "final pressure / peak plateau")])


def _run_uni(ctx):
    s = ctx.scene
    c = s.get("uniaxial", UNI.defaults())
    out = run_uniaxial(s["packing"], s["fluid"], c["pressure_pa"], c["t_end_tc"], c["n_steps"], seed=ctx.seed)
    _store_run(ctx, "uniaxial", out, [("uniaxial_l2_rel", out["l2"], c["tolerance"], out["l2"] <= c["tolerance"],
                                       f"width-averaged p(x,t) vs 1D diffusion, D = {out['D']:.4g} m^2/s")])


def _run_cons(ctx):
    s = ctx.scene
    c = s.get("consolidation", CONS.defaults())
    out = run_consolidation(s["packing"], s["fluid"], c["load_pa"], c["t_end_tc"], c["max_steps"], seed=ctx.seed,
                            preload_ratio=c["preload_ratio"])
    dp = abs(out["p_deep0"] - out["p_ana0"]) / out["load"]
    tol_p = c["pressure_tolerance"]
    _store_run(ctx, "consolidation", out, [
        ("consolidation_settlement_err", out["err"], c["tolerance"], out["err"] <= c["tolerance"],
         "max |s - s_Terzaghi| / s_inf over Tv >= 0.02 (Terzaghi for the load the wall applied)"),
        ("consolidation_deep_pressure", dp, tol_p, dp <= tol_p,
         f"deep pore pressure after loading (max over Tv <= {out['tv_early_end']:.3f}, where Terzaghi's is still "
         f">= 0.99 B q) vs Terzaghi's for the load the wall applied (max {out['p_ana0'] / out['load']:.4f} q), "
         f"B = {out['B']:.4f}")])
    log.info("consolidation: against the step load instead: settlement %.2f %%, deep plateau %+.2f %% of B q; deep "
             "pressure curve over Tv >= 0.02: max deviation %.2f %% of the load (reported, not checks)",
             100 * out["err_step"], 100 * (out["p_deep0"] / (out["B"] * out["load"]) - 1.0), 100 * out["p_curve_err"])


def _report(name, plots):
    """Report builder: ``plots`` = [(x key, [y keys], title)]; 2D y arrays (nt, nx) against x (nx) are drawn as
    one line per row, the second key dashed (the analytic solution)."""
    def report(h5, rep):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        g = h5.get(f"grainscale/fluid/{name}")
        if g is None:
            rep.section(name, "no results")
            return
        rep.section(name, ", ".join(f"{k} = {v:.4g}" for k, v in g.attrs.items() if isinstance(v, float)))
        for xk, yks, title in plots:
            if xk not in g or not all(y in g for y in yks):
                continue
            fig, ax = plt.subplots(figsize=(6.5, 4))
            x = g[xk][()]
            for n, yk in enumerate(yks):
                y = g[yk][()]
                style = "-" if n == 0 else "--"
                if y.ndim == 2 and y.shape[0] != len(x):
                    for r, row in enumerate(y):
                        ax.plot(x, row, style, color=f"C{r % 10}", label=yk if r == 0 else None)
                else:
                    ax.plot(x, y, style, label=yk)
            ax.set_xlabel(xk)
            ax.set_title(title)
            ax.legend(fontsize=8)
            rep.figure(fig, f"{name}_{yks[0]}", title)
        if "checks" in h5:
            for cn, cg in h5["checks"].items():
                rep.check(cn, float(cg.attrs["value"]), float(cg.attrs["tolerance"]), bool(cg.attrs["passed"]),
                          str(cg.attrs.get("detail", "")))
    return report


JOBS = {
    "isochoric-pressurization": ([PACKING, FLUID, ISO], ("packing", "fluid"), _run_iso,
                                 _report("isochoric", [("p", ["wall_stress"], "total wall stress vs pore pressure "
                                                        "(Fig. 4); slope 1 expected"),
                                                       ("p", ["eff_stress"], "effective wall stress vs p")])),
    "inflow-outflow": ([PACKING, FLUID, INOUT], ("packing", "fluid"), _run_inout,
                       _report("inflow_outflow", [("t", ["p_probe"], "pressure at four pores (Fig. 5)"),
                                                  ("t", ["q_throat"], "pore-to-pore flow in one throat"),
                                                  ("t", ["V_probe"], "pore volumes"),
                                                  ("t", ["injected"], "injected volume")])),
    "uniaxial-pressurization": ([PACKING, FLUID, UNI], ("packing", "fluid"), _run_uni,
                                _report("uniaxial", [("x", ["profile", "analytic"],
                                                      "p(x,t)/p1, network (solid) vs 1D diffusion (dashed), Fig. 6")])),
    "consolidation": ([PACKING, FLUID, CONS], ("packing", "fluid"), _run_cons,
                      _report("consolidation", [("Tv", ["settle", "analytic"], "settlement vs Terzaghi (Fig. 7)"),
                                                ("Tv", ["p_deep", "p_analytic"],
                                                 "deep pore pressure vs Terzaghi (band average)"),
                                                ("settle", ["sigma_total"], "total stress vs settlement")])),
}
