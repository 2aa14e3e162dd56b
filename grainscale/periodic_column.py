"""Laterally periodic consolidation column: grains in a strip periodic in x (fixed width W: uniaxial strain),
between a fixed bottom platen and a dead-loaded top platen (``grainscale.platens``), with a pore fluid drained
at the top platen and sealed at the bottom (``grainscale.column_fluid``).

Cell: ``PeriodicCell`` of width W and height 3 H0 (H0 the height of the loose deposit), the column between
``y = H0`` and the top platen: the y-images of the column are at least H0 away, so the y-periodicity never acts.

Preparation (``column_packing``, as ``workflows.jobs.fluid_setup.dense_packing`` with the side walls replaced by
the periodic seam): random sequential addition at a packing fraction of ~0.45 in [0, W] x [H0, 2 H0] (every disk
inside the strip, so none overlaps an image across the seam), then the top platen under a dead load equal to the
compaction stress with its speed clipped to ``0.05 r / dt`` (a gentle one-dimensional compaction: the lateral
strain is zero), contact friction as in the column, PFC local damping 0.7, no gravity; relaxed until the
unbalanced-force ratio is below ``1e-3`` and the platen has stopped, then started from rest.  ``overconsolidate``
preloads to a peak and unloads (``fluid_setup.overconsolidate``: the reloading branch is nearly elastic).

Consolidation (``consolidation_column``): the dead load is raised from the base (compaction) stress by q at t = 0
and held; the platen's speed is no longer clipped.  Recorded: the top-platen settlement vs time and the
area-weighted mean pore pressure in horizontal slabs of the column at given times.  One-dimensional
consolidation (Terzaghi; Biot with alpha = 1):

    c = (k / mu) / (b / E_oed + 1 / M),   Tc = H^2 / c,   B = b M / (b M + E_oed),   s_final = q H / E_oed

(M = Kf / phi, b the pore area lost per unit volumetric strain).  The grains stay quasi-static when the
consolidation time is long against the compression-wave transit time ``H / sqrt(E_oed / rho_bulk)``; the ratio
is reported.
"""
from __future__ import annotations

import logging
import math

import numpy as np

from .contacts import ContactModel
from .integrate import LocalDamping
from .platens import Platens
from .pore_network import rsa_disks
from .simulation import Simulation
from .state import Grains, PeriodicCell

log = logging.getLogger(__name__)

__all__ = ["column_packing", "relax", "overconsolidate", "dry_settlement", "consolidation_column", "copy_column"]


def column_packing(grains=1000, across=20, radius_m=1e-4, polydispersity=0.2, compaction_stress_pa=1e5,
                   normal_stiffness_n_per_m=1e7, friction=0.3, density_kg_m3=2650.0, seed=0, damping=0.7,
                   max_blocks=400, block_steps=500) -> Simulation:
    """A laterally periodic column of ``grains`` disks, ``across`` mean diameters wide, compacted by the dead
    load ``compaction_stress_pa`` on the top platen (module docstring).  Returns the Simulation; the platens
    effect is ``sim.effects[0]``, its load stays at the compaction stress."""
    if grains < 10:
        raise ValueError(f"[column] grains = {grains}; expected >= 10")
    if not across >= 2:
        raise ValueError(f"[column] across = {across}; expected >= 2 (mean diameters across the width)")
    R = float(radius_m)
    Wd = 2.0 * R * float(across)
    A = grains * math.pi * R * R * (1 + polydispersity ** 2 / 3) / 0.45
    H0 = A / Wd
    pos, rad = rsa_disks(grains, np.array([0.0, Wd, H0, 2.0 * H0]), R, polydispersity=polydispersity, seed=seed,
                         max_tries=5000)
    g = Grains.create(pos, rad, density=density_kg_m3)
    cell = PeriodicCell.rectangle(Wd, 3.0 * H0)
    pl = Platens(H0, 2.0 * H0, Wd, load_pa=compaction_stress_pa)
    model = ContactModel(kn=normal_stiffness_n_per_m, friction=friction)
    sim = Simulation(g, cell, model, gravity=None, damping=LocalDamping(damping), effects=[pl])
    pl.max_speed = 0.05 * R / sim.dt
    relax(sim, ratio=1e-3, max_blocks=max_blocks, block_steps=block_steps)
    pl.max_speed = None
    return sim


def relax(sim, ratio=1e-3, max_blocks=200, block_steps=500, stress_tol=0.01) -> int:
    """Step in blocks until the unbalanced-force ratio is below ``ratio``, the top platen's contact stress is
    within ``stress_tol`` of its load and the platen moved less than 1e-4 of the mean radius in the block;
    then start from rest (grain and platen velocities zeroed).  Returns the blocks run."""
    pl = sim.effects[0]
    r = float(sim.grains.radius.mean())
    for k in range(int(max_blocks)):
        y0 = float(pl.y[1])
        sim.step(int(block_steps))
        ok_s = abs(pl.stress()[1] - pl.load_pa) <= stress_tol * max(abs(pl.load_pa), 1e-300)
        if sim.unbalanced_force_ratio() < ratio and ok_s and abs(pl.y[1] - y0) < 1e-4 * r:
            break
    else:
        log.warning("column relax: not at rest after %d blocks (ratio %.3g)", max_blocks,
                    sim.unbalanced_force_ratio())
    sim.grains.vel[:] = 0.0
    sim.grains.omega[:] = 0.0
    pl.vel = 0.0
    return k + 1


def overconsolidate(sim, base_pa: float, peak_pa: float, **kw) -> Simulation:
    """Dead load raised to ``peak_pa``, relaxed, lowered to ``base_pa``, relaxed (module docstring)."""
    pl = sim.effects[0]
    if peak_pa > base_pa:
        pl.load_pa = float(peak_pa)
        relax(sim, **kw)
        pl.load_pa = float(base_pa)
        relax(sim, **kw)
    return sim


def copy_column(sim) -> Simulation:
    """An independent copy of a dry column (grains, cell, contact history, platens)."""
    from .state import Grains as G_

    g = G_.from_state_dict(sim.grains.state_dict())
    cell = PeriodicCell.from_state_dict(sim.boundary.state_dict())
    pl0 = sim.effects[0]
    pl = Platens(pl0.y[0], pl0.y[1], pl0.width, load_pa=pl0.load_pa, mass=pl0.mass, damping=pl0.damping)
    new = Simulation(g, cell, sim.model, gravity=sim.gravity, damping=sim.damping, dt=sim.dt, effects=[pl])
    st = sim.state_dict()
    new.load_state_dict(st)
    new._forces_valid = False
    return new


def dry_settlement(sim, load_pa: float, **kw) -> float:
    """Drained settlement (m) of a copy of the dry column ``sim`` under the dead load raised by ``load_pa``."""
    c = copy_column(sim)
    pl = c.effects[0]
    y0 = float(pl.y[1])
    pl.load_pa += float(load_pa)
    relax(c, **kw)
    return y0 - float(pl.y[1])


def attach_fluid(sim, bulk_modulus=2.2e9, viscosity=1e-3, residual_aperture=None, top="drained",
                 dt_safety=0.3, damping_reference="neighbours", **kw):
    """A ``ColumnFluid`` appended to the column ``sim`` (after its platens), the DEM step reduced to the
    coupling's stable step (``FluidEffect.stable_dt``), the local damping taken relative to the neighbours
    (as ``workflows.jobs.fluid_setup.add_fluid``).  Returns the effect."""
    from .column_fluid import ColumnFluid

    r = float(sim.grains.radius.mean())
    fl = ColumnFluid(bulk_modulus=bulk_modulus, viscosity=viscosity, top=top,
                     residual_aperture=residual_aperture or 1e-3 * r, **kw)
    if isinstance(sim.damping, LocalDamping):
        sim.damping = LocalDamping(sim.damping.a, reference=damping_reference)
    sim.effects.append(fl)
    fl.setup(sim)
    sim._forces_valid = False
    sim.dt = min(sim.dt, fl.stable_dt(sim, safety=dt_safety))
    return fl


def measure_parameters(sim, load_pa: float, fluid: dict) -> dict:
    """Parameters of the column ``sim`` (dry, at rest) for a load step ``load_pa``: E_oed = q / strain of a dry
    copy (``dry_settlement``), b = pore area lost / column area lost over that step, k (``darcy_permeability``),
    phi, M = Kf / phi, and the derived c, Tc, B, s_final = q H / E_oed, the wave transit time
    ``H / sqrt(E_oed / rho_bulk)`` (rho_bulk = grain mass / column area) and Tc over it."""
    from .column_fluid import ColumnFluid, darcy_permeability

    pl = sim.effects[0]
    H, Wd = pl.height, pl.width
    probe_sim = copy_column(sim)
    probe = ColumnFluid(bulk_modulus=fluid.get("bulk_modulus", 2.2e9), viscosity=fluid.get("viscosity", 1e-3),
                        residual_aperture=fluid.get("residual_aperture") or 1e-3 * float(sim.grains.radius.mean()))
    probe.setup(probe_sim)          # geometry only: not attached
    k = darcy_permeability(probe)
    vp0, a0 = float(probe.geo.area.sum()), H * Wd
    ppl = probe_sim.effects[0]
    ppl.load_pa += float(load_pa)
    relax(probe_sim)
    s = H - ppl.height
    probe._track_images()
    probe._update_geo_positions(probe.geo)
    probe.geo.update_areas()
    b = (vp0 - float(probe.geo.area.sum())) / (a0 - ppl.height * Wd)
    E = load_pa / (s / H)
    phi = vp0 / a0
    M = probe.kf / phi
    c = (k / probe.mu) / (b / E + 1.0 / M)
    rho = float(sim.grains.mass.sum()) / a0
    t_wave = H / math.sqrt(E / rho)
    Tc = H * H / c
    return dict(E_oed_pa=E, volume_coupling=b, permeability_m2=k, porosity=phi, M_pa=M, c_m2_s=c, Tc_s=Tc,
                B=b * M / (b * M + E), s_final_m=s, H_m=H, W_m=Wd, t_wave_s=t_wave, Tc_over_t_wave=Tc / t_wave)


def consolidation_column(sim, load_pa: float, fluid: dict, t_end: float, profile_times=(), slabs: int = 5,
                         records: int = 200, top: str = "drained", tick=None, dt_fraction: float | None = None) -> dict:
    """Consolidation of the dry column ``sim`` (at rest under its base load; it is changed: pass a
    ``copy_column``): the fluid attached (``attach_fluid(**fluid)``, ``top`` drained or sealed), the dead load
    raised by ``load_pa`` at t = 0 and held to ``t_end`` (s).  Returns the settlement of the top platen every
    ``t_end / records``, the area-weighted slab pressures (``ColumnFluid.slab_pressures``, ``slabs`` equal
    slabs of the initial height) at the steps nearest ``profile_times`` (s), the top platen's fluid share
    of the load at the same times, fluid volumes and the run's step, steps and wall time.

    ``dt_fraction``: the DEM step of the consolidation as this fraction of the contact critical step
    ``Simulation.dt_crit`` (still capped by the coupling's ``stable_dt``); None keeps the preparation's step.  The
    consolidation is quasi-static (the load held, the motion set by the drainage), so the step needs stability,
    not the resolution of the packing's dynamics: on a 1000-grain column to Tv = 0.35, 0.3 and 0.5 of dt_crit
    move the settlement by 3.1e-4 and 5.8e-4 of its value at Tv = 0.35 and the slab pressures by 2.2e-4 and
    5.4e-4 of the load against the preparation's 0.15, in 0.59x and 0.31x the wall time
    (``benchmarks/bench_column_step.py``)."""
    import time as _time

    if not (load_pa > 0):
        raise ValueError(f"[column] load_pa = {load_pa} Pa; expected > 0 Pa")
    if not (t_end > 0):
        raise ValueError(f"[column] t_end = {t_end} s; expected > 0 s")
    pl = sim.effects[0]
    if dt_fraction is not None:
        if not (0.0 < dt_fraction <= 1.0):
            raise ValueError(f"[column] dt_fraction = {dt_fraction}; expected 0 < dt_fraction <= 1 (of the "
                             f"critical step sqrt(m_min / k_max))")
        sim.dt = float(dt_fraction) * sim.dt_crit
    fl = attach_fluid(sim, top=top, **fluid)
    H0, y0 = pl.height, float(pl.y[1])
    edges = np.linspace(0.0, H0, int(slabs) + 1)
    n = int(math.ceil(t_end / sim.dt))
    every = max(1, n // int(records))
    want = sorted({min(n, max(1, int(round(t / sim.dt)))) for t in profile_times})
    m0 = fl.total_fluid()
    pl.load_pa += float(load_pa)
    t0 = sim.time
    rec_t, rec_s, prof, prof_t, share = [0.0], [0.0], [], [], []
    wall = _time.perf_counter()
    done = 0
    stops = sorted(set(range(every, n + 1, every)) | set(want) | {n})
    for stop in stops:
        sim.step(stop - done)
        done = stop
        if stop % every == 0 or stop == n:
            rec_t.append(sim.time - t0)
            rec_s.append(y0 - float(pl.y[1]))
        if stop in want:
            prof.append(fl.slab_pressures(edges))
            prof_t.append(sim.time - t0)
            share.append(float(pl.external[1, 1]) / (pl.width * load_pa))
        if tick is not None:
            tick()
    if not np.all(np.isfinite(rec_s)):
        from .errors import InstabilityError
        raise InstabilityError("periodic column: settlement is not finite (the fluid-coupled step is unstable)")
    return dict(time_s=np.asarray(rec_t), settlement_m=np.asarray(rec_s), profile_time_s=np.asarray(prof_t),
                pressure_profiles_pa=np.asarray(prof), slab_centre_m=0.5 * (edges[1:] + edges[:-1]),
                top_fluid_share=np.asarray(share), fluid_balance_m2=fl.total_fluid() + fl.drained_volume - m0,
                drained_volume_m2=fl.drained_volume, dt_s=sim.dt, steps=n, n_rebuilds=fl.n_rebuilds,
                wall_s=_time.perf_counter() - wall, unbalanced_force_ratio=sim.unbalanced_force_ratio())
