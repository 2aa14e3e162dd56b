"""Two fluids on the pore network of a packing: gas invading water-saturated grains (``TwoPhaseEffect``, the
``grainscale.simulation.Effect`` protocol).  Seed quarterly report, Subtask 4.3; EQUATIONS.md "Two fluids"; Holtzman &
Juanes 2010 (PRE 82, 046305); Holtzman, Szulczewski & Juanes 2012 (PRL 108, 264504); Jain & Juanes 2009 (JGR 114,
B08101); Lenormand, Zarcone & Sarr 1983 (J. Fluid Mech. 135, 337) for snap-off.

State: one phase per pore (``phase``: 0 water, 1 gas), water contents ``m_i = V_i (1 + p_i / Kf)`` on water pores
(``fluid_flow``'s variable), and gas clusters (``grainscale.gas_clusters.GasClusters``): gas pores connected
through gas-filled ("open") throats, each with its amount of gas ``A_c`` and pressure ``p_c``; cluster 0 holds the
injector pores (joined together: the injector is a manifold).

Per mechanical step (``after_positions``):

1. geometry from the current grain positions: pore areas, throat apertures ``w`` and conductances (the same
   ``PoreGeometry`` as ``FluidEffect``; the network is built once, see "Rebuild");
2. capillary entry pressure of each throat from its CURRENT aperture (Young-Laplace, 2D slit):
   ``pc_t = 2 gamma cos(theta) / w_t``;
3. gas pressures.  Isothermal ideal gas, gas inviscid so its pressure is uniform over a cluster:
   ``(p_ref + p_c) V_c = A_c`` (``p_c`` gauge, like the water pressures; ``p_ref`` the absolute reference
   pressure; ``V_c`` the cluster's current pore area, plus for cluster 0 the ``upstream_volume`` of the
   injection line, a gas buffer like a syringe and its tubing).  Cluster 0 follows the injection:
   ``injection="pressure"``: ``p_0 = p_inj(t)`` imposed (its amount is reset to ``(p_ref + p_0) V_0`` and the
   change booked as injected gas); ``injection="rate"``: ``A_0`` raised by ``p_ref Q dt`` per step (``Q``:
   injected volume rate at ``p_ref``), so ``p_0 = A_0 / V_0 - p_ref`` drops when the cluster grows (Haines jumps).
   Every other cluster keeps its amount: its pressure follows its volume as the grains move and as it invades;
4. quasi-static invasion sweep: candidates are (a) throats between a gas pore of cluster c and a water pore j,
   excess ``p_c - p_w(j) - pc_t``, provided that a cluster of fixed amount can hold the pore, i.e. its pressure
   after filling it, ``A_c / (V_c + V_j) - p_ref``, still exceeds ``p_w(j)`` (else its meniscus would stop inside
   the pore: partial filling is not modelled, the meniscus stays in the throat), and (b) closed throats between two
   gas pores, excess ``max(p_c1, p_c2) - p_ws - pc_t`` (``p_ws``: water pressure at the throat, the largest of the
   water neighbours of its two pores, ``p_out`` where none: ``gas_clusters.water_side_pressure``).  The largest
   positive excess is taken first: (a) turns j to gas in cluster c and opens the throat, (b) opens the throat and
   merges the two clusters (amounts add; into cluster 0 under imposed pressure); the pressures are updated; repeat
   until no excess is positive.  With grains fixed, one cluster and a uniform water pressure the largest excess is
   the smallest entry pressure on the front, so the invasion order is that of invasion percolation without trapping
   (Wilkinson & Willemsen 1983), whatever the ramp rate (tested against
   ``grainscale.drainage.invasion_percolation``);
5. snap-off (withdrawal; ``snap_off_fraction`` ``f_s``, 0 switches it off): an open throat between two gas pores of
   cluster c (not both injector pores) fills with water and stops conducting gas when ``p_c - p_ws < f_s pc_t``: the
   gas thread in the throat cannot stand the lower capillary pressure (snap-off in a throat sets in at a capillary
   pressure below its entry pressure, Lenormand et al. 1983; the default 0.5 is of that order for angular throats, a
   stated choice, not a fit).  Because ``pc_t = 2 gamma cos(theta) / w_t``, the same criterion cuts a gas throat
   that grain motion closes below the aperture ``w* = f_s 2 gamma cos(theta) / (p_c - p_ws)``, in particular one
   closed to the residual aperture ``w0`` (``pc_t = 2 gamma cos(theta) / w0``).  A snap-off that disconnects the
   cluster splits it: the pieces share its amount in proportion to their volumes (equal pressures at the split,
   ``gas_clusters.redistribute_amounts``), then each follows its own ideal-gas law.  Throats carry no volume, so no
   water moves.  Steps 4-5 repeat until no throat snaps (at most ``max_rounds`` times); with ``0 <= f_s < 1`` a
   throat cannot be invaded and snapped at the same pressures;
   piston-type imbibition of pores (``imbibition_fraction`` ``f_i``, default 0: off): a gas pore i (not an injector
   pore, not the last pore of its cluster: the gas is insoluble, a bubble cannot vanish) with a water neighbour j
   (outlet-connected under ``water="flow"``) turns back to water when ``p_c - p_w(j) < f_i gamma cos(theta) /
   r_i``, ``r_i = sqrt(V_i / pi)`` (a meniscus of radius ``gamma / pc`` larger than the pore cannot be held in it;
   ``p_w(j)`` the largest such neighbour's).  The largest deficit goes first, one pore at a time; the pore takes
   the water content ``V_i (1 + p_w(j) / Kf)`` from the outlet reservoir (``displaced_to_reservoir`` decreases:
   water conserved exactly), its cluster keeps its amount in the remaining pores (its pressure rises; a cluster
   cut in two by the refilled pore splits as above).  A pore invaded in a step is not imbibed in the same step
   and vice versa;
6. water pressure: the implicit, mass-conservative solve of ``fluid_flow.FlowSolver`` on the water pores, with
   the gas pores as Dirichlet pores (eliminated) and zero water conductance across gas-water throats (a meniscus
   is pinned until its throat is invaded); the drained ``outlet`` wall holds the water pressure ``p_out``.  The
   water content of an invaded pore is moved, in the same step, into the outlet reservoir (through its
   outlet-connected water cluster, ``_escapes``), so the water volume is conserved exactly:
   ``sum_water m + drained + displaced_to_reservoir = const`` (``water_balance``).  Gas:
   ``sum_c A_c = A_start + injected - lost on rebuilds`` (``gas_balance``).

Forces (``add_forces``):

* pressures: the chord rule of ``fluid_forces.pressure_forces`` with ``p = p_c`` on the gas pores of cluster c and
  ``p_w`` on water pores (walls: ``p`` times their wetted length); with flowing water also the viscous shear of
  the water-water throats (``water_shear_forces``, as ``FluidEffect``'s throat shear);
* menisci.  Geometry (stated): the meniscus of a gas-water throat between vertices a and b (grains, or a wall
  point of radius 0) is a circular arc of radius ``R = gamma / pc``, ``pc = p_c - p_w(j)``, whose contact lines
  sit on the line of centres at ``A = x_a + r_a e`` and ``B = x_b - r_b e`` (``e`` the unit vector a->b), i.e. at
  the ends of the gap segment that the chord rule leaves uncovered; its chord is the signed gap
  ``c = |x_b - x_a| - r_a - r_b``, its half-angle ``sin(phi) = c pc / (2 gamma)`` (clipped to [-1, 1]).  It pulls
  each grain with a line force gamma along its tangent at the contact line: on a
  ``gamma (cos(phi) e + sin(phi) n)``, on b ``gamma (-cos(phi) e + sin(phi) n)``, ``n`` the unit normal to e
  pointing from the gas pore to the water pore (the arc bulges into the water), with the torque of that force
  about the grain centre.  Their sum ``2 gamma sin(phi) n = c pc n`` cancels exactly the unbalanced pressure
  ``-(p_c - p_w) c n`` that the chord rule leaves on the gap segment, so a meniscus in Young-Laplace equilibrium
  puts no net force on its pair of grains plus walls (tested), while its components along e pull the two grains
  together (capillary cohesion: the membrane effect of Holtzman & Juanes 2010).  A meniscus in a throat that
  closes (c -> 0 or c < 0, overlapping grains) keeps bounded forces (|f| = gamma per contact line) and its
  throat's entry pressure tends to ``2 gamma cos(theta) / w0``.  The contact angle enters the entry pressure only.

Rebuild: when a pore inverts or the regular-Delaunay violation exceeds ``rebuild_tol`` (checked every 10
steps), the network is rebuilt at the current positions and the phases carried over by nearest old centroid
(``rebuild``; approximate, unlike ``FluidEffect``'s exact carry-over: the water-content change is booked).  A new
throat between two gas pores is open if the same grain pair's old throat was open, or if both pores come from
the same old cluster; the clusters are relabelled and take their amounts from the old ones by volume (an old
cluster left without a pore books its amount as lost).

Limits: walled boxes only (no periodic cell); a pore is gas or water (no partial filling: imbibition and
invasion flip whole pores); gas is insoluble in the water; the gas has no viscosity (uniform pressure per
cluster); throats have no volume.

Code: the cluster pressures, the sweep and snap-off (items 3-5) are ``gas_clusters.ClusterSteps``, a base class
of ``TwoPhaseEffect``; labels and amounts are ``gas_clusters.GasClusters``.
"""
from __future__ import annotations

import logging
import math

import numba
import numpy as np

from .errors import InstabilityError
from .fluid_flow import FlowSolver
from .fluid_forces import pressure_forces
from .gas_clusters import ClusterSteps, GasClusters
from .pore_geometry import PoreGeometry
from .pore_network import build_network
from .state import WALL_NAMES, Walls

log = logging.getLogger(__name__)

__all__ = ["TwoPhaseEffect", "meniscus_forces", "meniscus_forces_pores", "entry_pressure"]


def entry_pressure(aperture, surface_tension, contact_angle_deg=0.0):
    """``2 gamma cos(theta) / w`` per throat (Pa)."""
    return 2.0 * surface_tension * math.cos(math.radians(contact_angle_deg)) / np.asarray(aperture)


@numba.njit(cache=True)
def water_shear_forces(th_tri, th_verts, vpos, vrad, vgrain, vwall, centroids, phase, p_pore, grain_force,
                       wall_force):
    """Add the viscous shear of every water-water throat (``fluid_forces``: ``(p_i - p_j) * gap`` along the
    throat normal from pore i to pore j, half to each of its two vertices); with the chord rule and the menisci
    the fluids' forces on grains and walls then sum to zero for any pressures.  Gas-gas throats carry none (a
    cluster's pressure is uniform)."""
    for t in range(th_tri.shape[0]):
        i = th_tri[t, 0]
        j = th_tri[t, 1]
        if phase[i] != 0 or phase[j] != 0:
            continue
        va = th_verts[t, 0]
        vb = th_verts[t, 1]
        dx = vpos[vb, 0] - vpos[va, 0]
        dy = vpos[vb, 1] - vpos[va, 1]
        L = math.sqrt(dx * dx + dy * dy)
        nx = -dy / L
        ny = dx / L
        if nx * (centroids[j, 0] - centroids[i, 0]) + ny * (centroids[j, 1] - centroids[i, 1]) < 0.0:
            nx = -nx
            ny = -ny
        f = 0.5 * (p_pore[i] - p_pore[j]) * (L - vrad[va] - vrad[vb])
        for v in (va, vb):
            g = vgrain[v]
            if g >= 0:
                grain_force[g, 0] += f * nx
                grain_force[g, 1] += f * ny
            else:
                wall_force[vwall[v], 0] += f * nx
                wall_force[vwall[v], 1] += f * ny


@numba.njit(cache=True)
def meniscus_forces_pores(th_tri, th_verts, vpos, vrad, vgrain, vwall, centroids, phase, p_pore, gamma,
                          grain_force, grain_torque, wall_force):
    """Add the meniscus line forces (module docstring) of every gas-water throat, ``pc = p_pore[gas pore] -
    p_pore[water pore]`` (each gas pore at its cluster's pressure).  Returns the number of menisci whose
    half-angle was clipped (pc beyond 2 gamma / c)."""
    nclip = 0
    for t in range(th_tri.shape[0]):
        i = th_tri[t, 0]
        j = th_tri[t, 1]
        if phase[i] == phase[j]:
            continue
        if phase[i] == 1:
            ig = i
            iw = j
        else:
            ig = j
            iw = i
        va = th_verts[t, 0]
        vb = th_verts[t, 1]
        dx = vpos[vb, 0] - vpos[va, 0]
        dy = vpos[vb, 1] - vpos[va, 1]
        L = math.sqrt(dx * dx + dy * dy)
        ex = dx / L
        ey = dy / L
        nx = -ey
        ny = ex
        # orient n from the gas pore to the water pore
        sx = centroids[iw, 0] - centroids[ig, 0]
        sy = centroids[iw, 1] - centroids[ig, 1]
        if nx * sx + ny * sy < 0.0:
            nx = -nx
            ny = -ny
        c = L - vrad[va] - vrad[vb]
        pc = p_pore[ig] - p_pore[iw]
        s = c * pc / (2.0 * gamma)
        if s > 1.0:
            s = 1.0
            nclip += 1
        elif s < -1.0:
            s = -1.0
            nclip += 1
        co = math.sqrt(1.0 - s * s)
        fax = gamma * (co * ex + s * nx)
        fay = gamma * (co * ey + s * ny)
        fbx = gamma * (-co * ex + s * nx)
        fby = gamma * (-co * ey + s * ny)
        ga = vgrain[va]
        gb = vgrain[vb]
        if ga >= 0:
            grain_force[ga, 0] += fax
            grain_force[ga, 1] += fay
            # lever arm r_a e
            grain_torque[ga] += vrad[va] * (ex * fay - ey * fax)
        else:
            w = vwall[va]
            wall_force[w, 0] += fax
            wall_force[w, 1] += fay
        if gb >= 0:
            grain_force[gb, 0] += fbx
            grain_force[gb, 1] += fby
            grain_torque[gb] += vrad[vb] * (-ex * fby + ey * fbx)
        else:
            w = vwall[vb]
            wall_force[w, 0] += fbx
            wall_force[w, 1] += fby
    return nclip


def meniscus_forces(th_tri, th_verts, vpos, vrad, vgrain, vwall, centroids, phase, p_gas, p_w, gamma,
                    grain_force, grain_torque, wall_force):
    """``meniscus_forces_pores`` with every gas pore at ``p_gas`` (a number, or an array over the pores) and every
    water pore at ``p_w``.  Returns the number of clipped menisci."""
    pg = np.broadcast_to(np.asarray(p_gas, dtype=float), phase.shape)
    p_pore = np.ascontiguousarray(np.where(phase == 1, pg, p_w), dtype=float)
    return meniscus_forces_pores(th_tri, th_verts, vpos, vrad, vgrain, vwall, centroids, phase, p_pore, gamma,
                                 grain_force, grain_torque, wall_force)


class TwoPhaseEffect(ClusterSteps):
    """Gas invading a water-saturated packing (module docstring).

    ``injector``: a wall name whose pores start as gas (``"y_min"``), or a boolean mask over the pores of the
    network built at ``setup``; ``outlet``: the drained wall for the water (``"y_max"``, or None: sealed);
    ``injection``: ``"pressure"`` (``pressure``: Pa, a number or a function of time) or ``"rate"``
    (``rate``: m^2/s per m at ``reference_pressure``, a number or a function of time; ``initial_gas_pressure``
    Pa; ``upstream_volume``: m^2 per m of gas upstream of the injector pores, part of cluster 0);
    ``snap_off_fraction``: ``f_s`` in [0, 1) of the snap-off criterion ``p_c - p_ws < f_s pc_t`` (0: off);
    ``imbibition_fraction``: ``f_i`` in [0, 1] of the pore imbibition criterion ``p_c - p_w < f_i gamma
    cos(theta) / r_i`` (0, the default: gas pores never turn back to water);
    ``menisci``: apply the meniscus line forces; ``pressure_forces_on``: apply the pressure (chord-rule)
    forces."""

    name = "two_phase"

    def __init__(self, surface_tension=0.072, contact_angle_deg=0.0, injector="y_min", outlet="y_max",
                 injection="pressure", pressure=0.0, rate=0.0, reference_pressure=1.0e5, initial_gas_pressure=None,
                 bulk_modulus=2.2e9, viscosity=1.0e-3, residual_aperture=None, outlet_pressure=0.0,
                 solver="direct", water="flow", menisci=True, pressure_forces_on=True, max_invasions_per_step=100000,
                 v_floor_frac=1e-4, rebuild_tol=0.05, snap_off_fraction=0.5, max_rounds=50, upstream_volume=0.0,
                 imbibition_fraction=0.0):
        if not surface_tension > 0:
            raise ValueError(f"surface_tension = {surface_tension} N/m; expected > 0 N/m")
        if not 0.0 <= contact_angle_deg < 90.0:
            raise ValueError(f"contact_angle_deg = {contact_angle_deg}; expected 0 <= theta < 90 deg (water wets)")
        if injection not in ("pressure", "rate"):
            raise ValueError(f"injection = {injection!r}; expected 'pressure' or 'rate'")
        if outlet is not None and outlet not in WALL_NAMES:
            raise ValueError(f"outlet = {outlet!r}; expected one of {WALL_NAMES} or None")
        if not reference_pressure > 0:
            raise ValueError(f"reference_pressure = {reference_pressure} Pa; expected > 0 Pa (absolute)")
        if water not in ("flow", "passive"):
            raise ValueError(f"water = {water!r}; expected 'flow' or 'passive'")
        if not 0.0 <= snap_off_fraction < 1.0:
            raise ValueError(f"snap_off_fraction = {snap_off_fraction}; expected 0 <= f_s < 1 (fraction of the "
                             "throat entry pressure; 0: no snap-off)")
        if not upstream_volume >= 0:
            raise ValueError(f"upstream_volume = {upstream_volume} m^2 (per m); expected >= 0 m^2")
        if not 0.0 <= imbibition_fraction <= 1.0:
            raise ValueError(f"imbibition_fraction = {imbibition_fraction}; expected 0 <= f_i <= 1 (fraction of the "
                             "pore's withdrawal pressure gamma cos(theta) / r_i; 0: no imbibition)")
        if int(max_rounds) < 1:
            raise ValueError(f"max_rounds = {max_rounds}; expected an integer >= 1")
        self.water = water
        self.gamma = float(surface_tension)
        self.theta = float(contact_angle_deg)
        self.injector_spec = injector
        self.outlet = outlet
        self.injection = injection
        self.pressure = pressure
        self.rate = rate
        self.p_ref = float(reference_pressure)
        self.p_gas0 = initial_gas_pressure
        self.kf = float(bulk_modulus)
        self.mu = float(viscosity)
        self.w0_arg = residual_aperture
        self.p_out = float(outlet_pressure)
        self.solver_name = solver
        self.menisci = bool(menisci)
        self.pforces = bool(pressure_forces_on)
        self.max_inv = int(max_invasions_per_step)
        self.v_floor_frac = float(v_floor_frac)
        self.rebuild_tol = float(rebuild_tol)
        self.snap_f = float(snap_off_fraction)
        self.max_rounds = int(max_rounds)
        self.v_up = float(upstream_volume)
        self.imb_f = float(imbibition_fraction)
        # records
        self.invaded_order: list[int] = []     # pores in invasion order (injector pores not included)
        self.invaded_throat: list[int] = []
        self.invaded_pc: list[float] = []      # entry pressure of the invading throat, at invasion
        self.invaded_dp: list[float] = []      # p_c - p_w(j) at invasion
        self.invaded_step: list[int] = []
        self.invaded_cluster: list[int] = []   # label of the invading cluster (labels change on relabelling)
        self.displaced_to_reservoir = 0.0
        self.rebuild_water_adjust = 0.0
        self.rebuild_gas_lost = 0.0
        self.gas_injected = 0.0
        self.n_rebuilds = 0
        self.n_clipped = 0
        self.n_snapoffs = 0                    # throats snapped off
        self.n_splits = 0                      # clusters created by snap-off splits
        self.n_merges = 0                      # clusters joined by invasion of a gas-gas throat
        self.imbibed_order: list[int] = []     # pores that turned back to water (piston-type imbibition)
        self.imbibed_step: list[int] = []
        self.n_clusters_max = 1
        self.breakthrough = False
        self._count = 0
        self._p_imposed = 0.0

    # ------------------------------------------------------------------ set-up
    def setup(self, sim):
        if not isinstance(sim.boundary, Walls):
            raise ValueError("TwoPhaseEffect: the simulation needs Walls (periodic cells are not supported)")
        self.sim = sim
        g = sim.grains
        rmean = float(g.radius.mean())
        self.w0 = float(self.w0_arg) if self.w0_arg is not None else 1e-3 * rmean
        self.net = net = build_network(g.pos, g.radius, walls=sim.boundary.pos)
        self.geo = geo = PoreGeometry(net, g.radius, self.w0, self.v_floor_frac * rmean ** 2)
        geo.update_positions(g.pos, wallpos=sim.boundary.pos)
        geo.update_areas()
        geo.update_conductances(self.mu)
        self.aperture0 = geo.aperture.copy()
        n = net.n_pores
        self.phase = np.zeros(n, dtype=np.int8)
        if isinstance(self.injector_spec, str):
            if self.injector_spec not in WALL_NAMES:
                raise ValueError(f"injector = {self.injector_spec!r}; expected one of {WALL_NAMES} or a mask")
            inj = net.wall_pores(WALL_NAMES.index(self.injector_spec))
        else:
            m = np.asarray(self.injector_spec, dtype=bool)
            if m.shape != (n,):
                raise ValueError(f"injector mask shape {m.shape}; expected ({n},) pores")
            inj = np.nonzero(m)[0]
        if inj.size == 0:
            raise ValueError("injector: no pore selected")
        self.injector = inj
        self.phase[inj] = 1
        self._boundary_arrays()
        self.p_w = np.full(n, self.p_out)
        self.m = geo.area * (1.0 + self.p_w / self.kf)
        self.m[self.phase == 1] = 0.0
        self.water0 = float(self.m.sum())
        self._p_imposed = self._imposed(sim.time)
        p0 = self._p_imposed if self.injection == "pressure" else float(
            self.p_gas0 if self.p_gas0 is not None else self.p_ref)
        self.clusters = GasClusters(net.th_tri, inj)
        self.clusters.start(self.phase, geo.area, self.p_ref, p0)
        self.clusters.amount[0] += (self.p_ref + p0) * self.v_up
        self.gas0 = float(self.clusters.amount.sum())
        self._update_pressures()
        self.solver = FlowSolver(n, net.th_tri, self.kf, self.mu, solver=self.solver_name)
        self._work_arrays()
        self.pc_entry = entry_pressure(geo.aperture, self.gamma, self.theta)
        self._wall_dummy = np.zeros((4, 2))

    def _boundary_arrays(self):
        net = self.net
        self.outlet_pores = (net.wall_pores(WALL_NAMES.index(self.outlet)) if self.outlet is not None
                             else np.zeros(0, dtype=np.int64))
        self._is_outlet = np.zeros(net.n_pores, dtype=bool)
        self._is_outlet[self.outlet_pores] = True
        self._is_inj = np.zeros(net.n_pores, dtype=bool)
        self._is_inj[self.injector] = True

    def _work_arrays(self):
        n, nt = self.net.n_pores, self.net.n_throats
        self.V_old = self.geo.area.copy()
        self.fixed = np.zeros(n, dtype=np.bool_)
        self.p_fixed = np.zeros(n)
        self.source = np.zeros(n)
        self.cond_w = np.zeros(nt)
        self._p_ws = np.full(nt, self.p_out)
        self.nbr = self._neighbours()

    def _neighbours(self):
        net = self.net
        n = net.n_pores
        a, b = net.th_tri[:, 0], net.th_tri[:, 1]
        order = np.argsort(np.r_[a, b], kind="stable")
        src = np.r_[a, b][order]
        dst = np.r_[b, a][order]
        thr = np.r_[np.arange(len(a)), np.arange(len(a))][order]
        ptr = np.searchsorted(src, np.arange(n + 1))
        return ptr, dst, thr

    def _imposed(self, t):
        v = self.pressure
        return float(v(t)) if callable(v) else float(v)

    # ------------------------------------------------------------------ queries
    def gas_volume(self) -> float:
        return float(self.geo.area[self.phase == 1].sum())

    def water_volume(self) -> float:
        """Water content (m^2 per m at the reference pressure) held in the water pores."""
        return float(self.m[self.phase == 0].sum())

    def water_balance(self) -> float:
        """``water now + drained + displaced to the reservoir - water at the start`` (0 when conserved)."""
        return (self.water_volume() + self.solver.drained_volume + self.displaced_to_reservoir
                + self.rebuild_water_adjust - self.water0)

    def saturation(self) -> float:
        return 1.0 - self.gas_volume() / float(self.geo.area.sum())

    def pore_pressure(self) -> np.ndarray:
        lab = self.clusters.label
        return np.where(lab >= 0, self.cl_p[np.maximum(lab, 0)], self.p_w)

    def centroids(self):
        return self.geo.centroids()

    # ------------------------------------------------------------------ the step
    def after_positions(self, sim, dt):
        geo = self.geo
        self._count += 1
        geo.update_positions(sim.grains.pos, wallpos=sim.boundary.pos)
        geo.update_areas()
        if geo.n_inverted > 0 or (self.rebuild_tol > 0 and self._count % 10 == 0
                                  and not geo.validity(self.rebuild_tol)[0]):
            self.rebuild()
            geo = self.geo
            if geo.n_inverted > 0:
                raise InstabilityError("two-phase: a pore triangle inverted right after a rebuild",
                                       n_inverted=int(geo.n_inverted))
        geo.update_conductances(self.mu)
        self.pc_entry = entry_pressure(geo.aperture, self.gamma, self.theta)
        if self.injection == "pressure":
            self._p_imposed = self._imposed(sim.time)
        else:
            da = self.p_ref * float(self.rate(sim.time) if callable(self.rate) else self.rate) * dt
            self.clusters.amount[0] += da
            self.gas_injected += da
        self._update_pressures()
        self.sweep()
        if self.water == "flow":
            self.solve_water(dt)
        else:
            self.p_w[:] = self.p_out
            self.m[self.phase == 0] = self.geo.area[self.phase == 0] * (1.0 + self.p_out / self.kf)

    def rebuild(self):
        """New regular triangulation at the current positions.  Each new pore takes the phase of the old pore
        whose centroid (at the current positions) is nearest to its own; a water pore takes that pore's water
        pressure, and the water-content difference this makes is booked in ``rebuild_water_adjust`` (so that
        ``water_balance`` stays exact); throats between grain pairs that existed keep their initial aperture,
        new ones take their current aperture as initial.  Gas clusters: module docstring, "Rebuild"."""
        from scipy.spatial import cKDTree

        sim = self.sim
        g = sim.grains
        old_net, old_geo = self.net, self.geo
        c_old = old_geo.centroids()
        key_old = self._pair_keys(old_net)
        ap0 = dict(zip(key_old.tolist(), self.aperture0.tolist()))
        oa, ob = old_net.th_tri[:, 0], old_net.th_tri[:, 1]
        old_lab = self.clusters.label
        was_open = self.clusters.open & (self.phase[oa] == 1) & (self.phase[ob] == 1)
        open_old = dict(zip(key_old.tolist(), was_open.tolist()))
        old_amount = self.clusters.amount.copy()
        a_up = (self.p_ref + float(self.cl_p[0])) * self.v_up    # upstream gas: stays with cluster 0
        old_amount[0] -= a_up
        inj_old = np.zeros(old_net.n_pores, dtype=bool)
        inj_old[self.injector] = True
        water_before = self.water_volume()
        net = build_network(g.pos, g.radius, walls=sim.boundary.pos)
        geo = PoreGeometry(net, g.radius, self.w0, self.v_floor_frac * float(g.radius.mean()) ** 2)
        geo.update_positions(g.pos, wallpos=sim.boundary.pos)
        geo.update_areas()
        geo.update_conductances(self.mu)
        _, near = cKDTree(c_old).query(geo.centroids())
        self.phase = self.phase[near].copy()
        self.p_w = np.where(self.phase == 0, self.p_w[near], 0.0)
        self.m = np.where(self.phase == 0, geo.area * (1.0 + self.p_w / self.kf), 0.0)
        self.injector = np.nonzero(inj_old[near])[0]
        if self.injector.size == 0:
            raise InstabilityError("two-phase: the injector lost all its pores in a network rebuild")
        key = self._pair_keys(net)
        self.aperture0 = np.array([ap0.get(k, a) for k, a in zip(key.tolist(), geo.aperture.tolist())])
        self.net, self.geo = net, geo
        # gas clusters: open throats carried over by grain pair, else open inside one old cluster
        guess = np.where(self.phase == 1, old_lab[near], -1)
        a, b = net.th_tri[:, 0], net.th_tri[:, 1]
        gg = (self.phase[a] == 1) & (self.phase[b] == 1)
        same = gg & (guess[a] == guess[b]) & (guess[a] >= 0)
        cl = GasClusters(net.th_tri, self.injector)
        cl.open = np.array([open_old.get(k, s) for k, s in zip(key.tolist(), same.tolist())], dtype=np.bool_) & gg
        cl.label = guess
        cl.amount = old_amount
        self.rebuild_gas_lost += cl.relabel(self.phase, geo.area)
        cl.amount[0] += a_up
        self.clusters = cl
        self._boundary_arrays()
        drained = self.solver.drained_volume
        self.solver = FlowSolver(net.n_pores, net.th_tri, self.kf, self.mu, solver=self.solver_name)
        self.solver.drained_volume = drained
        self._work_arrays()
        self.rebuild_water_adjust += water_before - self.water_volume()
        self.n_rebuilds += 1
        self.n_clusters_max = max(self.n_clusters_max, cl.n_clusters)
        self._update_pressures()
        log.info("two-phase: rebuilt the network (%d pores, %d gas clusters), water adjust %.3g", net.n_pores,
                 cl.n_clusters, self.rebuild_water_adjust)

    @staticmethod
    def _pair_keys(net):
        v = net.th_verts
        ga = np.where(net.vgrain[v[:, 0]] >= 0, net.vgrain[v[:, 0]], -1 - net.vwall[v[:, 0]])
        gb = np.where(net.vgrain[v[:, 1]] >= 0, net.vgrain[v[:, 1]], -1 - net.vwall[v[:, 1]])
        lo = np.minimum(ga, gb) + 8
        hi = np.maximum(ga, gb) + 8
        return lo * (net.n_grains + 16) + hi

    def _escapes(self):
        """Water pores whose water cluster (water-water throats) holds a drained outlet pore: the only ones
        whose water can be displaced (incompressible-water trapping; every pore when there is no outlet)."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        water = self.phase == 0
        if self.outlet is None:
            return water
        a, b = self.net.th_tri[:, 0], self.net.th_tri[:, 1]
        sel = water[a] & water[b]
        n = self.net.n_pores
        _, lab = connected_components(coo_matrix((np.ones(int(sel.sum())), (a[sel], b[sel])), shape=(n, n)),
                                      directed=False)
        out = self.outlet_pores[water[self.outlet_pores]]
        good = np.zeros(lab.max() + 1, dtype=bool)
        good[lab[out]] = True
        return water & good[lab]

    def _invade(self, j):
        self.phase[j] = 1
        mj = self.m[j] + self.source[j] * self.sim.dt     # with what it was to receive this step
        self.m[j] = 0.0
        self.source[j] = 0.0
        # quasi-static sweep: the displaced water leaves through its (outlet-connected, see ``_escapes``) water
        # cluster to the outlet reservoir within the sweep; the viscous pressure of that flow is neglected here
        # (the water solve resolves the flow driven by pore-volume changes of the moving grains)
        self.displaced_to_reservoir += mj
        if self._is_outlet[j]:
            self.breakthrough = True

    def solve_water(self, dt):
        geo = self.geo
        net = self.net
        gas = self.phase == 1
        a, b = net.th_tri[:, 0], net.th_tri[:, 1]
        self.cond_w[:] = np.where(gas[a] | gas[b], 0.0, geo.cond)
        self.fixed[:] = gas
        self.p_fixed[:] = 0.0
        out = self.outlet_pores[~gas[self.outlet_pores]]
        self.fixed[out] = True
        self.p_fixed[out] = self.p_out
        # gas pores: a water content consistent with their (irrelevant) Dirichlet value, so that the solver's
        # reservoir balance sees nothing from them; reset to 0 afterwards
        self.m[gas] = geo.area[gas] * (1.0 + self.p_fixed[gas] / self.kf)
        self.V_old[gas] = geo.area[gas]
        self.p_w[gas] = 0.0
        self.solver.step(dt, self.p_w, self.m, self.V_old, geo.area, self.cond_w, self.fixed, self.p_fixed,
                         self.source)
        self.m[gas] = 0.0
        self.p_w[gas] = 0.0
        self.V_old[:] = geo.area
        self.source[:] = 0.0

    def add_forces(self, sim):
        geo, net = self.geo, self.net
        p = np.ascontiguousarray(self.pore_pressure())
        if self.pforces:
            pressure_forces(net.tris, net.tshift, geo.vpos, geo.vrad, net.vgrain, geo.h, net.edge_wall, p,
                            sim.grains.force, sim.wall_force)
            if self.water == "flow":
                water_shear_forces(net.th_tri, net.th_verts, geo.vpos, geo.vrad, net.vgrain, net.vwall,
                                   geo.centroids(), self.phase, p, sim.grains.force, sim.wall_force)
        if self.menisci:
            self.n_clipped = meniscus_forces_pores(net.th_tri, net.th_verts, geo.vpos, geo.vrad, net.vgrain,
                                                   net.vwall, geo.centroids(), self.phase, p, self.gamma,
                                                   sim.grains.force, sim.grains.torque, sim.wall_force)

    def stable_dt(self, sim=None, safety=0.3):
        """As ``FluidEffect.stable_dt``: the water's grain-scale stiffness (gas pores counted as water:
        conservative)."""
        from .fluid_forces import fluid_stiffness
        sim = sim or self.sim
        g = sim.grains
        k = np.zeros(g.n)
        geo, net = self.geo, self.net
        fluid_stiffness(net.tris, net.tshift, geo.vpos, geo.vrad, net.vgrain, geo.h, geo.area, net.th_tri,
                        geo.cond, self.kf, sim.dt, k)
        ok = k > 0
        return safety * 2.0 * float(np.sqrt(g.mass[ok] / k[ok]).min()) if ok.any() else math.inf

    def state_dict(self) -> dict:
        cl = self.clusters
        return {"phase": self.phase.copy(), "m": self.m.copy(), "p_w": self.p_w.copy(),
                "p_gas": float(self.p_gas), "amount": float(self.amount), "count": self._count,
                "displaced": self.displaced_to_reservoir, "drained": self.solver.drained_volume,
                "cluster_label": cl.label.copy(), "cluster_amount": cl.amount.copy(),
                "throat_open": cl.open.astype(np.int8), "gas_injected": self.gas_injected, "gas0": self.gas0}

    def load_state_dict(self, d) -> None:
        self.phase = np.asarray(d["phase"]).astype(np.int8).copy()
        self.m = np.asarray(d["m"], dtype=float).copy()
        self.p_w = np.asarray(d["p_w"], dtype=float).copy()
        self._count = int(d["count"])
        self.displaced_to_reservoir = float(d["displaced"])
        self.solver.drained_volume = float(d["drained"])
        cl = self.clusters
        if "cluster_label" in d:
            cl.label = np.asarray(d["cluster_label"], dtype=np.int64).copy()
            cl.amount = np.atleast_1d(np.asarray(d["cluster_amount"], dtype=float)).copy()
            cl.open = np.asarray(d["throat_open"]).astype(np.bool_)
            self.gas_injected = float(d["gas_injected"])
            self.gas0 = float(d["gas0"])
        else:       # a checkpoint of the one-cluster model: every gas-gas throat open, one amount
            a, b = self.net.th_tri[:, 0], self.net.th_tri[:, 1]
            cl.open = (self.phase[a] == 1) & (self.phase[b] == 1)
            cl.label = np.where(self.phase == 1, 0, -1).astype(np.int64)
            cl.amount = np.array([float(d["amount"])])
            self.cl_p = np.array([float(d["amount"]) / (self.gas_volume() + self.v_up) - self.p_ref])
            self._relabel()
        if self.injection == "pressure":
            self._p_imposed = float(d["p_gas"])
        self._update_pressures()
