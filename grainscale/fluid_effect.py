"""FluidEffect: the pore fluid coupled both ways to the DEM (``grainscale.simulation.Effect`` protocol).

Per mechanical step (seed quarterly report, Subtask 4.1; Catalano, Chareyre & Barthelemy 2014; EQUATIONS.md):

1. ``after_positions``: vertex positions from the grains (periodic: ``pos + h @ image``, with the wraps the DEM
   makes counted in ``image``) and the walls; pore areas ``V^{n+1}``; validity of the triangulation (inverted
   triangle, or regular-Delaunay violation beyond ``rebuild_tol``) -> rebuild with the fluid carried over;
   throat conductances every ``conductance_every`` steps; the implicit pressure solve (``fluid_flow``) every
   ``pressure_every`` steps with ``dt_f = pressure_every * dt``.
2. ``add_forces``: chord-rule pressure forces on grains and ``p * l_wet`` on walls, and the viscous shear of
   the throats, ``(p_i - p_j) * gap`` shared by the throat's two grains (``fluid_forces``; ``throat_shear=False``
   leaves it out, as the first version did: then a fraction gap/L of every pressure drop never reaches the
   skeleton and the base of a consolidating column carries ~1 % less than its top); in a periodic cell the
   area-weighted mean pore pressure goes to ``sim.cell_stress_extra`` (alpha = 1).

The coupling is explicit on the grain side (forces from the last pressures), so the DEM step must resolve the
fluid's grain-scale stiffness: ``stable_dt()`` estimates the largest stable step (the jobs set
``sim.dt = min(sim.dt, stable_dt())``).

The network is built with ``spatial_sort=True`` (pores, throats and vertices in Hilbert order: cache locality
of every kernel on large packings) and the solver gets the pore centroids for its nested-dissection ordering
(``fluid_flow``, used from ``ND_MIN_PORES`` pores on).

Rebuild and what is conserved: the new triangulation tiles the same domain with the same grains, so the total
pore area is unchanged.  Fluid contents ``m = V (1 + p / Kf)`` of triangles present in both triangulations (same
vertices) are copied exactly; each new triangle gets a pressure interpolated from the old pores around its grains
(area-weighted mean per grain, then the mean over its grains), plus one uniform correction over the new
triangles chosen so that their total content equals the total content of the old triangles they replace.  Total
fluid content is therefore conserved exactly (to rounding) through a rebuild; the pressure field is conserved
where the triangulation did not change and interpolated (smoothed) where it did.  The correction is reported as
``last_rebuild_shift_pa``.  Drained pores are reset to their boundary pressure; the difference goes to
``drained_volume``.

Boundary conditions per wall (walled box only): ``"sealed"`` (default), ``"drained"`` (pores with an edge on
the wall at ``drained_pressure[wall]`` Pa, a number or a function of time), ``"fed"`` (total imposed inflow
``fed_flux[wall]`` m^2/s per m of thickness, a number or a function of time, shared among the wall's pores in
proportion to their wall-edge length).
"""
from __future__ import annotations

import logging
import math

import numpy as np

from .fluid_flow import FlowSolver
from .fluid_forces import pressure_forces
from .pore_geometry import PoreGeometry
from .pore_network import PoreNetwork, build_network
from .state import WALL_NAMES, PeriodicCell, Walls

log = logging.getLogger(__name__)

__all__ = ["FluidEffect", "BOUNDARY_KINDS"]

BOUNDARY_KINDS = ("sealed", "drained", "fed")


def _val(x, t):
    return float(x(t)) if callable(x) else float(x)


class FluidEffect:
    """Pore fluid on the regular-triangulation network of the packing (see the module docstring)."""

    name = "fluid"

    def __init__(self, bulk_modulus=2.2e9, viscosity=1.0e-3, residual_aperture=None, boundary=None,
                 drained_pressure=None, fed_flux=None, initial_pressure=0.0, solver="cholesky-pcg",
                 pressure_every=1, conductance_every=1, rebuild_tol=0.05, check_every=10, v_floor_frac=1e-4,
                 rtol=1e-6, atol=1e-3, refactor_iters=8, wall_band=None, throat_shear=True):
        if not bulk_modulus > 0:
            raise ValueError(f"bulk_modulus = {bulk_modulus} Pa; expected > 0 Pa")
        if not viscosity > 0:
            raise ValueError(f"viscosity = {viscosity} Pa s; expected > 0 Pa s")
        for nm, v in (("pressure_every", pressure_every), ("conductance_every", conductance_every),
                      ("check_every", check_every)):
            if int(v) < 1:
                raise ValueError(f"{nm} = {v}; expected an integer >= 1 (steps)")
        if not rebuild_tol >= 0:
            raise ValueError(f"rebuild_tol = {rebuild_tol}; expected >= 0 (relative power violation)")
        self.kf = float(bulk_modulus)
        self.mu = float(viscosity)
        self.w0_arg = residual_aperture
        bnd = {w: "sealed" for w in WALL_NAMES}
        for k, v in (boundary or {}).items():
            if k not in WALL_NAMES:
                raise ValueError(f"boundary key {k!r}; expected one of {WALL_NAMES}")
            if v not in BOUNDARY_KINDS:
                raise ValueError(f"boundary[{k!r}] = {v!r}; expected one of {BOUNDARY_KINDS}")
            bnd[k] = v
        self.boundary = bnd
        self.drained_pressure = dict(drained_pressure or {})
        self.fed_flux = dict(fed_flux or {})
        self.p0 = float(initial_pressure)
        self.solver_name = solver
        self.pressure_every = int(pressure_every)
        self.conductance_every = int(conductance_every)
        self.check_every = int(check_every)
        self.rebuild_tol = float(rebuild_tol)
        self.v_floor_frac = float(v_floor_frac)
        self.rtol = float(rtol)
        self.atol = float(atol)
        self.refactor_iters = int(refactor_iters)
        self.wall_band = wall_band
        self.throat_shear = bool(throat_shear)
        # diagnostics
        self.n_rebuilds = 0
        self.last_rebuild_shift_pa = 0.0
        self.drained_volume = 0.0
        self.source_volume = 0.0
        self.n_solves = 0
        self._count = 0
        self.timers = {"geometry": 0.0, "conductance": 0.0, "solve": 0.0, "forces": 0.0, "rebuild": 0.0}

    # ------------------------------------------------------------------ set-up
    def setup(self, sim):
        g = sim.grains
        self.sim = sim
        self.walled = isinstance(sim.boundary, Walls)
        self.periodic = isinstance(sim.boundary, PeriodicCell)
        if not (self.walled or self.periodic):
            raise ValueError("FluidEffect: the simulation needs walls or a periodic cell (boundary=None given)")
        if self.periodic and any(v != "sealed" for v in self.boundary.values()):
            raise ValueError("FluidEffect: drained/fed boundaries need walls; a periodic cell has none")
        rmean = float(g.radius.mean())
        self.w0 = float(self.w0_arg) if self.w0_arg is not None else 1e-3 * rmean
        self.v_floor = self.v_floor_frac * rmean ** 2
        self.image = np.zeros((g.n, 2), dtype=np.int64)
        self._pos_prev = g.pos.copy()
        self._build(first=True)

    def _net_build(self):
        g = self.sim.grains
        if self.walled:
            return build_network(g.pos, g.radius, walls=self.sim.boundary.pos, wall_band=self.wall_band,
                                 spatial_sort=True)
        pos = g.pos + self.image @ self.sim.boundary.h.T
        return build_network(pos, g.radius, cell=self.sim.boundary.h, spatial_sort=True)

    def _build(self, first=False):
        # periodic: build_network measures the image shifts from the unwrapped positions it is given
        net = self._net_build()
        geo = PoreGeometry(net, self.sim.grains.radius, self.w0, self.v_floor)
        self._update_geo_positions(geo)
        geo.update_areas()
        geo.update_conductances(self.mu)
        if first:
            self.p = np.full(net.n_pores, self.p0)
            self.m = geo.area * (1.0 + self.p / self.kf)
        self.net, self.geo = net, geo
        self._setup_boundary()
        self.V_old = geo.area.copy()
        self.solver = FlowSolver(net.n_pores, net.th_tri, self.kf, self.mu, solver=self.solver_name,
                                 rtol=self.rtol, atol=self.atol, refactor_iters=self.refactor_iters,
                                 xy=geo.centroids())
        self._since_cond = 0

    def _update_geo_positions(self, geo):
        sim = self.sim
        if self.walled:
            geo.update_positions(sim.grains.pos, wallpos=sim.boundary.pos)
        else:
            geo.update_positions(sim.grains.pos, h=sim.boundary.h, image=self.image)

    def _setup_boundary(self):
        net = self.net
        n = net.n_pores
        self.fixed = np.zeros(n, dtype=np.bool_)
        self.p_fixed = np.zeros(n)
        self.source = np.zeros(n)
        self._drained_walls = []
        self._fed = []
        if not self.walled:
            return
        for w, nm in enumerate(WALL_NAMES):
            kind = self.boundary[nm]
            if kind == "sealed":
                continue
            on = net.edge_wall == w
            pores = np.nonzero(on.any(axis=1))[0]
            if kind == "drained":
                self.fixed[pores] = True
                self._drained_walls.append((w, pores))
            else:
                # share of the wall: wall-edge length fraction (edges between wall points: their s-difference)
                t, j = np.nonzero(on)
                va = net.tris[t, (j + 1) % 3]
                vb = net.tris[t, (j + 2) % 3]
                frac = np.abs(net.vwall_s[va] - net.vwall_s[vb])
                share = np.zeros(n)
                np.add.at(share, t, frac)
                share /= share.sum()
                self._fed.append((w, share))
        self._apply_boundary_values(self.sim.time)

    def _apply_boundary_values(self, t):
        for w, pores in self._drained_walls:
            self.p_fixed[pores] = _val(self.drained_pressure.get(WALL_NAMES[w], 0.0), t)
        if self._fed:
            self.source[:] = 0.0
            for w, share in self._fed:
                self.source += share * _val(self.fed_flux.get(WALL_NAMES[w], 0.0), t)

    # ------------------------------------------------------------------ per step
    def _track_images(self):
        if not self.periodic:
            return
        pos = self.sim.grains.pos
        jump = pos - self._pos_prev
        hi = self.sim.boundary.hinv
        k = np.rint(np.column_stack([hi[0, 0] * jump[:, 0] + hi[0, 1] * jump[:, 1],
                                     hi[1, 0] * jump[:, 0] + hi[1, 1] * jump[:, 1]])).astype(np.int64)
        if k.any():
            self.image -= k
        self._pos_prev[:] = pos

    def after_positions(self, sim, dt):
        import time as _t
        t0 = _t.perf_counter()
        self._track_images()
        self._count += 1
        geo = self.geo
        self._update_geo_positions(geo)
        geo.update_areas()
        t1 = _t.perf_counter()
        self.timers["geometry"] += t1 - t0
        if geo.n_inverted > 0 or (self.rebuild_tol > 0 and self._count % self.check_every == 0
                                  and not geo.validity(self.rebuild_tol)[0]):
            self.rebuild()
            geo = self.geo
        t2 = _t.perf_counter()
        self.timers["rebuild"] += t2 - t1
        if self._count % self.pressure_every:
            return
        self._since_cond += 1
        if self._since_cond >= self.conductance_every:
            geo.update_conductances(self.mu)
            self._since_cond = 0
        t3 = _t.perf_counter()
        self.timers["conductance"] += t3 - t2
        self._apply_boundary_values(sim.time)
        dtf = dt * self.pressure_every
        self.solver.step(dtf, self.p, self.m, self.V_old, geo.area, geo.cond, self.fixed, self.p_fixed,
                         self.source, horizon=self.conductance_every - self._since_cond)
        self.V_old[:] = geo.area
        self.drained_volume = self._drained_base + self.solver.drained_volume
        self.source_volume = self._source_base + self.solver.source_volume
        self.n_solves += 1
        self.timers["solve"] += _t.perf_counter() - t3

    _drained_base = 0.0
    _source_base = 0.0

    def add_forces(self, sim):
        import time as _t
        t0 = _t.perf_counter()
        geo = self.geo
        net = self.net
        wf = sim.wall_force if self.walled else self._dummy_wf()
        pressure_forces(net.tris, net.tshift, geo.vpos, geo.vrad, net.vgrain, geo.h, net.edge_wall, self.p,
                        sim.grains.force, wf, False, net.vwall if self.throat_shear else None)
        if self.periodic:
            pm = float((self.p * geo.tri_area).sum() / geo.tri_area.sum())
            sim.cell_stress_extra[:] = pm * np.eye(2)
        self.timers["forces"] += _t.perf_counter() - t0

    def _dummy_wf(self):
        if not hasattr(self, "_wf0"):
            self._wf0 = np.zeros((4, 2))
        self._wf0[:] = 0.0
        return self._wf0

    # ------------------------------------------------------------------ rebuild with exact carry-over
    def rebuild(self):
        """New triangulation at the current positions; fluid contents carried over exactly (module doc)."""
        old_net, old_geo = self.net, self.geo
        m_old, p_old = self.m, self.p
        base_drained = self.drained_volume
        base_source = self.source_volume
        self._build()
        net, geo = self.net, self.geo
        m_new, p_new, shift = carry_over(old_net, old_geo, m_old, p_old, net, geo, self.kf)
        # drained pores take their boundary pressure; the difference goes to the reservoir
        self._apply_boundary_values(self.sim.time)
        f = self.fixed
        m_fix = geo.area[f] * (1.0 + self.p_fixed[f] / self.kf)
        base_drained += float((m_new[f] - m_fix).sum())
        m_new[f] = m_fix
        p_new[f] = self.p_fixed[f]
        self.m, self.p = m_new, p_new
        self.V_old = geo.area.copy()
        self._drained_base = base_drained
        self._source_base = base_source
        self.drained_volume = base_drained
        self.n_rebuilds += 1
        self.last_rebuild_shift_pa = shift
        log.info("fluid: rebuilt the pore network (%d pores, %d throats), carry-over shift %.3g Pa",
                 net.n_pores, net.n_throats, shift)

    # ------------------------------------------------------------------ queries / control
    def stable_dt(self, sim=None, safety: float = 0.3, iterations: int = 4) -> float:
        """Largest DEM step that resolves the fluid coupling's stiffness (``fluid_forces.fluid_stiffness``):
        ``safety * min_i 2 sqrt(m_i / k_i(dt))``, iterated because drainage within a step softens k.  With
        water in a tight packing (residual aperture 1e-3 r) this is ~100x below the contact step: the grain-scale
        undrained stiffness Kf |chord|^2 / V dwarfs kn.  (Drainage over ``pressure_every`` steps is not credited:
        the forces lag the volume changes in between.  No step makes a held pressure stable by itself: for a grain
        on the fluid's spring k (omega^2 = k / m) with the pressure held over n >= 2 velocity-Verlet steps, one
        block of n steps amplifies by ~1 + n (n - 1) (omega dt)^2 / 4 > 1 (spectral radius of the block's update,
        computed for n = 2-16), so the coupling gains energy every block and runs only where the local damping
        and the drainage remove more.  ``interval_omega_t`` measures how far: max omega T over the grains, with k
        for a solve over the interval T = n dt.  On the 200-grain consolidation column it is 0.67 / 0.95 / 1.16 /
        1.34 for n = 4 / 8 / 12 / 16, and n = 4 and 8 run (deep-pressure error 0.2 % and 1.2 % of the load), 12
        runs with 22 %, 16 goes unstable; ``add_fluid`` warns above 1.  Tried and not kept: each pore updated
        between solves with its own volume change (no change: the unstable modes span the column, water
        diffuses over ~18 pores in one step), and the pressure extrapolated linearly from the last two solves
        (0.06 % / 0.17 % at n = 4 / 8, but unstable from 12).)"""
        from .fluid_forces import fluid_stiffness
        sim = sim or self.sim
        g = sim.grains
        k = np.zeros(g.n)
        dt = sim.dt
        geo, net = self.geo, self.net
        for _ in range(int(iterations)):
            fluid_stiffness(net.tris, net.tshift, geo.vpos, geo.vrad, net.vgrain, geo.h, geo.area, net.th_tri,
                            geo.cond, self.kf, dt, k)
            ok = k > 0
            if not ok.any():
                return math.inf
            dt_new = safety * 2.0 * float(np.sqrt(g.mass[ok] / k[ok]).min())
            if dt_new >= dt:
                return dt_new
            dt = dt_new
        return dt

    def interval_omega_t(self, sim=None) -> float:
        """max_i omega_i T of the fluid coupling over one pressure interval T = pressure_every * dt, with the
        stiffness of a solve over T (``fluid_forces.fluid_stiffness``, drainage over T credited): the number that
        sets whether a pressure held over the interval runs (``stable_dt``; measured: <= 0.95 ran, 1.16 lost
        accuracy, 1.34 went unstable)."""
        from .fluid_forces import fluid_stiffness
        sim = sim or self.sim
        g = sim.grains
        T = sim.dt * self.pressure_every
        k = np.zeros(g.n)
        geo, net = self.geo, self.net
        fluid_stiffness(net.tris, net.tshift, geo.vpos, geo.vrad, net.vgrain, geo.h, geo.area, net.th_tri, geo.cond,
                        self.kf, T, k)
        ok = k > 0
        if not ok.any():
            return 0.0
        return float(np.sqrt(k[ok] / g.mass[ok]).max() * T)

    def total_fluid(self) -> float:
        """Total fluid content sum m_i (m^2 per m at the reference pressure)."""
        return float(self.m.sum())

    def mean_pressure(self) -> float:
        return float((self.p * self.geo.area).sum() / self.geo.area.sum())

    def set_uniform_pressure(self, p):
        """Set every pore to pressure p (Pa) by changing its fluid content (an injection)."""
        m_new = self.geo.area * (1.0 + float(p) / self.kf)
        self.source_volume += float((m_new - self.m).sum())
        self._source_base += float((m_new - self.m).sum())
        self.m = m_new
        self.p[:] = float(p)
        self.V_old[:] = self.geo.area

    def state_dict(self) -> dict:
        d = {"net/" + k: v for k, v in self.net.state_dict().items()}
        d.update({"m": self.m.copy(), "p": self.p.copy(), "V_old": self.V_old.copy(), "image": self.image.copy(),
                  "pos_prev": self._pos_prev.copy(), "count": self._count, "since_cond": self._since_cond,
                  "n_rebuilds": self.n_rebuilds, "drained_base": self.drained_volume,
                  "source_base": self.source_volume, "cond": self.geo.cond.copy()})
        return d

    def load_state_dict(self, d):
        net = PoreNetwork.from_state_dict({k[4:]: v for k, v in d.items() if k.startswith("net/")})
        self.image = np.asarray(d["image"]).astype(np.int64).copy()
        self._pos_prev = np.asarray(d["pos_prev"], dtype=np.float64).copy()
        geo = PoreGeometry(net, self.sim.grains.radius, self.w0, self.v_floor)
        self._update_geo_positions(geo)
        geo.update_areas()
        geo.cond[:] = d["cond"]
        self.net, self.geo = net, geo
        self._setup_boundary()
        self.m = np.asarray(d["m"], dtype=np.float64).copy()
        self.p = np.asarray(d["p"], dtype=np.float64).copy()
        self.V_old = np.asarray(d["V_old"], dtype=np.float64).copy()
        self._count = int(d["count"])
        self._since_cond = int(d["since_cond"])
        self.n_rebuilds = int(d["n_rebuilds"])
        self._drained_base = self.drained_volume = float(d["drained_base"])
        self._source_base = self.source_volume = float(d["source_base"])
        self.solver = FlowSolver(net.n_pores, net.th_tri, self.kf, self.mu, solver=self.solver_name,
                                 rtol=self.rtol, atol=self.atol, refactor_iters=self.refactor_iters,
                                 xy=geo.centroids())


def _tri_keys(net):
    """Canonical keys of triangles whose vertices are all grains: (g0, g1, g2, relative shifts) rotated so
    that the smallest grain comes first (orientation kept).  Rows of wall triangles are -1."""
    tris = net.vgrain[net.tris]
    sh = net.tshift
    nt = len(tris)
    k = np.argmin(tris, axis=1)
    idx = (k[:, None] + np.arange(3)[None, :]) % 3
    rows = np.arange(nt)[:, None]
    g = tris[rows, idx]
    s = sh[rows, idx] - sh[np.arange(nt), k][:, None, :]
    key = np.column_stack([g, s.reshape(nt, 6)])
    key[np.any(tris < 0, axis=1)] = -1
    return key


def carry_over(old_net, old_geo, m_old, p_old, net, geo, kf):
    """Fluid contents on the new network (see the module docstring).  Returns (m_new, p_new, shift_pa)."""
    ko = _tri_keys(old_net)
    kn = _tri_keys(net)
    valid_o = ko[:, 0] >= 0
    valid_n = kn[:, 0] >= 0
    # match rows by a structured view
    dt = np.dtype((np.void, ko.dtype.itemsize * ko.shape[1]))
    vo = np.ascontiguousarray(ko).view(dt).ravel()
    vn = np.ascontiguousarray(kn).view(dt).ravel()
    order = np.argsort(vo)
    pos = np.searchsorted(vo[order], vn)
    pos = np.minimum(pos, len(vo) - 1)
    cand = order[pos]
    matched = valid_n & (vo[cand] == vn) & valid_o[cand]
    src = np.where(matched, cand, -1)
    used_old = np.zeros(len(ko), dtype=bool)
    used_old[src[matched]] = True
    m_new = np.zeros(net.n_pores)
    p_new = np.zeros(net.n_pores)
    m_new[matched] = m_old[src[matched]]
    p_new[matched] = kf * (m_new[matched] / geo.area[matched] - 1.0)
    new = ~matched
    shift = 0.0
    if new.any():
        # grain pressures: area-weighted mean over the old pores around each grain
        ng = old_net.n_grains
        vg = old_net.vgrain[old_net.tris]
        wsum = np.zeros(ng)
        psum = np.zeros(ng)
        a = old_geo.area
        for k in range(3):
            ok = vg[:, k] >= 0
            np.add.at(wsum, vg[ok, k], a[ok])
            np.add.at(psum, vg[ok, k], a[ok] * p_old[ok])
        removed = ~used_old
        p_removed = float((p_old[removed] * a[removed]).sum() / max(a[removed].sum(), 1e-300))
        pg = np.where(wsum > 0, psum / np.where(wsum > 0, wsum, 1.0), p_removed)
        vgn = net.vgrain[net.tris[new]]
        has = vgn >= 0
        cnt = has.sum(axis=1)
        pin = np.where(has, pg[np.maximum(vgn, 0)], 0.0).sum(axis=1)
        p_est = np.where(cnt > 0, pin / np.maximum(cnt, 1), p_removed)
        V = geo.area[new]
        target = float(m_old[removed].sum())
        est = float((V * (1.0 + p_est / kf)).sum())
        shift = kf * (target - est) / float(V.sum())
        p_new[new] = p_est + shift
        m_new[new] = V * (1.0 + p_new[new] / kf)
        # exact: remove the rounding remainder of the (large) contents on the biggest new pore
        i = np.nonzero(new)[0][np.argmax(V)]
        m_new[i] += target - float(m_new[new].sum())
        p_new[i] = kf * (m_new[i] / geo.area[i] - 1.0)
    return m_new, p_new, float(shift)
