"""Gas clusters of the two-fluid model (``grainscale.two_phase``): labels, amounts of gas and pressures.

A gas cluster is a set of gas pores connected through gas-filled ("open") throats; the injector pores are joined
together whatever their throats (the injector is a manifold).  Cluster 0 is the one holding the injector pores.

State (``GasClusters``): ``label`` (Np,) cluster of each gas pore (-1 on water pores), ``amount`` (Nc,) amount of
gas of each cluster, ``open`` (Nth,) whether a throat between two gas pores is gas-filled.

Equations:

* isothermal ideal gas, uniform pressure over a cluster (gas inviscid): ``(p_ref + p_c) V_c = A_c``, with ``p_c``
  the gauge pressure (like the water pressures), ``p_ref`` the absolute reference pressure and ``V_c`` the sum of
  the current areas of the cluster's pores (m^2 per m), so ``A_c`` is in Pa m^2 per m.  A cluster not connected to
  the injector keeps ``A_c``: its pressure follows its volume as the grains move and as it invades pores;
* when the connectivity changes (a throat snaps off, a cluster invades a throat into another cluster, a network
  rebuild), the new clusters take their amounts from the old ones in proportion to the volume they inherit:
  ``A_new[C] = sum_o A_o V(C and o) / V(o)`` (``redistribute_amounts``).  A split (one old cluster, several new)
  thus leaves every piece at the pressure of the parent at that instant, a merge sums the amounts, and
  ``sum_C A_C = sum_o A_o`` to rounding, i.e. gas is conserved exactly where no injection acts.  An old cluster
  none of whose pores is gas any more would lose its amount: it is returned (``lost``) for the caller to book
  (only a network rebuild can do this: gas pores never revert to water).

Labels: union-find over the open gas-gas throats (``label_clusters``, numba; the path-compressing ``find_plain``
of ``grainscale.drainage.unionfind``), O(Nth alpha(Np)).

``ClusterSteps``: the cluster part of ``TwoPhaseEffect`` (pressures, the invasion sweep with merges, snap-off
with splits), whose equations are stated in ``grainscale.two_phase``'s docstring, items 3-5.
"""
from __future__ import annotations

import logging

import numba
import numpy as np

from .drainage.unionfind import find_plain
from .errors import InstabilityError

log = logging.getLogger(__name__)

__all__ = ["ClusterSteps", "GasClusters", "label_clusters", "redistribute_amounts", "water_side_pressure"]


@numba.njit(cache=True)
def label_clusters(th_tri, phase, gas_open, injector, labels):
    """Write the cluster of every gas pore into ``labels`` (-1 on water pores): connected components of the gas
    pores through throats with ``gas_open`` and both pores gas, the ``injector`` pores joined together.  The
    cluster holding the (gas) injector pores is 0; the others are numbered by their first pore.  Returns the
    number of clusters."""
    n = phase.shape[0]
    parent = np.empty(n, dtype=np.int64)
    for i in range(n):
        parent[i] = i
    for k in range(1, injector.shape[0]):
        ra = find_plain(parent, injector[0])
        rb = find_plain(parent, injector[k])
        if ra != rb:
            parent[rb] = ra
    for t in range(th_tri.shape[0]):
        if gas_open[t]:
            i = th_tri[t, 0]
            j = th_tri[t, 1]
            if phase[i] == 1 and phase[j] == 1:
                ra = find_plain(parent, i)
                rb = find_plain(parent, j)
                if ra != rb:
                    parent[rb] = ra
    root_label = np.full(n, -1, dtype=np.int64)
    nc = 0
    if injector.shape[0] > 0 and phase[injector[0]] == 1:
        root_label[find_plain(parent, injector[0])] = 0
        nc = 1
    for i in range(n):
        labels[i] = -1
        if phase[i] == 1:
            r = find_plain(parent, i)
            if root_label[r] < 0:
                root_label[r] = nc
                nc += 1
            labels[i] = root_label[r]
    return nc


@numba.njit(cache=True)
def redistribute_amounts(old_label, old_amount, new_label, area, new_amount):
    """``new_amount[C] = sum_o old_amount[o] V(C and o) / V(o)`` with ``V(o)`` the area of the pores of old
    cluster ``o`` that are in some new cluster (module docstring).  ``new_amount`` is overwritten.  Returns the
    amount of the old clusters none of whose pores is in a new cluster."""
    no = old_amount.shape[0]
    vs = np.zeros(no)
    for p in range(old_label.shape[0]):
        o = old_label[p]
        if o >= 0 and new_label[p] >= 0:
            vs[o] += area[p]
    for c in range(new_amount.shape[0]):
        new_amount[c] = 0.0
    for p in range(old_label.shape[0]):
        o = old_label[p]
        c = new_label[p]
        if o >= 0 and c >= 0 and vs[o] > 0.0:
            new_amount[c] += old_amount[o] * (area[p] / vs[o])
    lost = 0.0
    for o in range(no):
        if not vs[o] > 0.0:
            lost += old_amount[o]
    return lost


@numba.njit(cache=True)
def water_side_pressure(th_tri, phase, p_w, p_default, out):
    """Water pressure seen by each gas-gas throat: the largest water pressure among the water neighbours of its
    two pores, ``p_default`` where neither has one (the water films of a water-wet medium).  Writes ``out``
    (Nth,)."""
    n = phase.shape[0]
    nb = np.full(n, -np.inf)
    for t in range(th_tri.shape[0]):
        i = th_tri[t, 0]
        j = th_tri[t, 1]
        if phase[i] == 1 and phase[j] == 0:
            if p_w[j] > nb[i]:
                nb[i] = p_w[j]
        elif phase[j] == 1 and phase[i] == 0:
            if p_w[i] > nb[j]:
                nb[j] = p_w[i]
    for t in range(th_tri.shape[0]):
        v = max(nb[th_tri[t, 0]], nb[th_tri[t, 1]])
        out[t] = v if v > -np.inf else p_default


class GasClusters:
    """Labels, amounts and open throats of the gas clusters (module docstring) on one network."""

    def __init__(self, th_tri, injector):
        self.th_tri = np.ascontiguousarray(th_tri, dtype=np.int64)
        self.injector = np.ascontiguousarray(injector, dtype=np.int64)
        n = int(self.th_tri.max()) + 1 if self.th_tri.size else 0
        self.label = np.full(n, -1, dtype=np.int64)
        self.amount = np.zeros(0)
        self.open = np.zeros(self.th_tri.shape[0], dtype=np.bool_)

    @property
    def n_clusters(self) -> int:
        """Number of labels (after ``merge``, an emptied label counts until the next ``relabel``)."""
        return int(self.amount.shape[0])

    def start(self, phase, area, p_ref, pressure):
        """Initial state: every throat between two gas pores open, one amount per cluster at ``pressure``."""
        a, b = self.th_tri[:, 0], self.th_tri[:, 1]
        self.label = np.full(phase.shape[0], -1, dtype=np.int64)
        self.open = (phase[a] == 1) & (phase[b] == 1)
        nc = label_clusters(self.th_tri, phase, self.open, self.injector, self.label)
        self.amount = (p_ref + pressure) * self.volumes(area, nc)

    def volumes(self, area, nc=None) -> np.ndarray:
        nc = self.n_clusters if nc is None else nc
        g = self.label >= 0
        return np.bincount(self.label[g], weights=area[g], minlength=nc)[:nc]

    def relabel(self, phase, area, old_label=None, old_amount=None) -> float:
        """Recompute the labels from ``phase`` and ``open``, and the amounts from the previous clusters
        (``old_label`` per current pore and ``old_amount``; default: the current ones) by
        ``redistribute_amounts``.  Returns the amount lost (old clusters left without a gas pore)."""
        old_label = self.label.copy() if old_label is None else np.asarray(old_label, dtype=np.int64)
        old_amount = self.amount.copy() if old_amount is None else np.asarray(old_amount, dtype=float)
        new = np.full(phase.shape[0], -1, dtype=np.int64)
        nc = label_clusters(self.th_tri, phase, self.open, self.injector, new)
        amt = np.zeros(nc)
        lost = redistribute_amounts(old_label, old_amount, new, np.asarray(area, dtype=float), amt)
        self.label = new
        self.amount = amt
        return float(lost)

    def merge(self, c1, c2) -> int:
        """Join clusters ``c1`` and ``c2`` (an open throat now links them): the smaller label survives (0, the
        injector cluster, always), the amounts add; the emptied label keeps amount 0 until the next
        ``relabel``.  Returns the surviving label."""
        keep, drop = (c1, c2) if c1 < c2 else (c2, c1)
        if keep == drop:
            return keep
        self.label[self.label == drop] = keep
        self.amount[keep] += self.amount[drop]
        self.amount[drop] = 0.0
        return keep

    def pressures(self, area, p_ref, extra0=0.0) -> np.ndarray:
        """``p_c = A_c / V_c - p_ref`` (gauge), 0 for empty labels; ``extra0``: volume added to cluster 0 (an
        upstream volume of the injector)."""
        V = self.volumes(area)
        if V.size:
            V[0] += extra0
        return np.where(V > 0, self.amount / np.where(V > 0, V, 1.0) - p_ref, 0.0)


class ClusterSteps:
    """The gas-cluster part of ``grainscale.two_phase.TwoPhaseEffect`` (a mixin; its module docstring, items 3-5,
    states the equations): cluster pressures, the invasion sweep over gas-water and closed gas-gas throats,
    snap-off and imbibition.  Uses the effect's ``clusters`` (``GasClusters``), ``phase``, ``p_w``, ``m``,
    ``source``, ``geo``, ``net``, ``pc_entry``, ``p_ref``, ``v_up``, ``injection``, ``snap_f``, ``imb_f``,
    ``gamma``, ``theta``, ``kf`` and its water-side methods."""

    def _update_pressures(self):
        """Cluster pressures from the ideal-gas law at the current pore areas; cluster 0 under imposed pressure
        takes ``p_inj`` and the amount that goes with it (the change is booked in ``gas_injected``)."""
        cl = self.clusters
        if self.injection == "pressure":
            V0 = float(self.geo.area[cl.label == 0].sum()) + self.v_up
            a0 = (self.p_ref + self._p_imposed) * V0
            self.gas_injected += a0 - cl.amount[0]
            cl.amount[0] = a0
        self.cl_p = cl.pressures(self.geo.area, self.p_ref, self.v_up)
        if self.injection == "pressure":
            self.cl_p[0] = self._p_imposed
        if not np.all(np.isfinite(self.cl_p)):
            raise InstabilityError("two-phase: a gas-cluster pressure is not finite",
                                   n_clusters=cl.n_clusters)
        self.p_gas = float(self.cl_p[0])

    @property
    def amount(self) -> float:
        """Amount of gas ``(p_ref + p_0) V_0`` of the injector's cluster (Pa m^2 per m)."""
        return float(self.clusters.amount[0])

    @property
    def n_clusters(self) -> int:
        """Number of gas clusters (labels emptied by merges not counted)."""
        lab = self.clusters.label
        return int(np.unique(lab[lab >= 0]).size)

    def cluster_volumes(self) -> np.ndarray:
        """Volume of each cluster (m^2 per m); cluster 0 with the upstream volume."""
        V = self.clusters.volumes(self.geo.area)
        V[0] += self.v_up
        return V

    def _relabel(self, area=None):
        """``GasClusters.relabel`` with the upstream gas ``(p_ref + p_0) V_up`` held out of the sharing (it stays
        with cluster 0, the injector's).  Returns the amount lost."""
        cl = self.clusters
        a_up = (self.p_ref + float(self.cl_p[0])) * self.v_up
        cl.amount[0] -= a_up
        lost = cl.relabel(self.phase, self.geo.area if area is None else area)
        cl.amount[0] += a_up
        return lost

    def cluster_pressures(self) -> np.ndarray:
        return self.cl_p.copy()

    def gas_balance(self) -> float:
        """``sum_c A_c + lost on rebuilds - A_start - injected`` (Pa m^2 per m; 0 when gas is conserved)."""
        return float(self.clusters.amount.sum()) + self.rebuild_gas_lost - self.gas0 - self.gas_injected

    def gas_pore_pressure(self) -> np.ndarray:
        """Pressure of each gas pore's cluster (-inf on water pores)."""
        lab = self.clusters.label
        return np.where(lab >= 0, self.cl_p[np.maximum(lab, 0)], -np.inf)

    def _water_side(self):
        """``p_ws`` of every throat (module docstring, item 4)."""
        if self.water == "passive":
            self._p_ws[:] = self.p_out
        else:
            water_side_pressure(self.net.th_tri, self.phase, self.p_w, self.p_out, self._p_ws)
        return self._p_ws

    def sweep(self):
        """Invasion (module docstring, item 4), snap-off and imbibition (item 5), repeated until no throat snaps
        off and no pore is imbibed (at most ``max_rounds`` rounds).  Returns the number of pores invaded."""
        ninv = 0
        self._flipped = np.zeros(self.net.n_pores, dtype=np.bool_)     # pores that changed phase this step
        for _ in range(self.max_rounds):
            ninv += self._invasion_sweep()
            nsnap = self.snap_off() if self.snap_f > 0.0 else 0
            nimb = self.imbibe() if self.imb_f > 0.0 else 0
            if nsnap == 0 and nimb == 0:
                break
        return ninv

    def imbibe(self):
        """Piston-type imbibition of gas pores (module docstring, item 5), one pore at a time, the largest
        deficit first.  Returns the number of pores turned back to water."""
        net = self.net
        a, b = net.th_tri[:, 0], net.th_tri[:, 1]
        cl = self.clusters
        n = net.n_pores
        r_in = np.sqrt(self.geo.area / np.pi)
        pc_imb = self.imb_f * self.gamma * np.cos(np.radians(self.theta)) / r_in
        nimb = 0
        while True:
            ph = self.phase
            esc = self._escapes() if self.water == "flow" else ph == 0
            nbw = np.full(n, -np.inf)
            m = (ph[a] == 1) & esc[b]
            np.maximum.at(nbw, a[m], self.p_w[b[m]])
            m = (ph[b] == 1) & esc[a]
            np.maximum.at(nbw, b[m], self.p_w[a[m]])
            lab = cl.label
            size = np.bincount(lab[lab >= 0], minlength=cl.n_clusters)
            ok = (ph == 1) & ~self._is_inj & np.isfinite(nbw) & ~self._flipped & (size[np.maximum(lab, 0)] > 1)
            deficit = np.where(ok, pc_imb - (self.gas_pore_pressure() - np.where(ok, nbw, 0.0)), -np.inf)
            ok &= deficit > 0.0
            if not ok.any():
                return nimb
            i = int(np.argmax(np.where(ok, deficit, -np.inf)))
            pw = float(nbw[i])
            ph[i] = 0
            self._flipped[i] = True
            self.p_w[i] = pw
            self.m[i] = self.geo.area[i] * (1.0 + pw / self.kf)
            self.source[i] = 0.0
            self.displaced_to_reservoir -= self.m[i]
            cl.open[(a == i) | (b == i)] = False
            nc_before = int(np.unique(lab[lab >= 0]).size)
            lost = self._relabel()
            if lost != 0.0:     # cannot happen: the cluster keeps at least one pore
                raise InstabilityError("two-phase: gas lost in an imbibition relabelling", lost=lost)
            self.n_splits += max(0, cl.n_clusters - nc_before)
            self.n_clusters_max = max(self.n_clusters_max, cl.n_clusters)
            self._update_pressures()
            self.imbibed_order.append(i)
            self.imbibed_step.append(self._count)
            nimb += 1

    def _invasion_sweep(self):
        net = self.net
        a, b = net.th_tri[:, 0], net.th_tri[:, 1]
        ph = self.phase
        cl = self.clusters
        ninv = 0
        nops = 0
        while ninv < self.max_inv and nops < self.max_inv + net.n_throats:
            pg = self.gas_pore_pressure()
            ga, gb = ph[a] == 1, ph[b] == 1
            front = ga != gb
            gp = np.where(ga, a, b)
            wp = np.where(ga, b, a)
            ok = front & self._escapes()[wp] if self.water == "flow" else front
            if cl.n_clusters > 1 or self.injection == "rate":
                ok = ok & self._can_hold(gp, wp)
            if self.imb_f > 0.0:
                ok = ok & ~self._flipped[wp]
            ex = np.where(ok, pg[gp] - self.p_w[wp] - self.pc_entry, -np.inf)
            t = int(np.argmax(ex))
            closed_gg = ga & gb & ~cl.open
            if closed_gg.any():
                exb = np.where(closed_gg, np.maximum(pg[a], pg[b]) - self._water_side() - self.pc_entry, -np.inf)
                tb = int(np.argmax(exb))
                if exb[tb] > ex[t]:
                    if not exb[tb] > 0.0:
                        break
                    # (b) gas enters a closed gas-gas throat: it opens, its two clusters merge
                    cl.open[tb] = True
                    if cl.label[a[tb]] != cl.label[b[tb]]:
                        cl.merge(cl.label[a[tb]], cl.label[b[tb]])
                        self.n_merges += 1
                    self._update_pressures()
                    nops += 1
                    continue
            if not ex[t] > 0.0:
                break
            # (a) the water pore j of throat t turns gas, in the cluster of the gas pore
            j = int(wp[t])
            c = int(cl.label[gp[t]])
            self.invaded_order.append(j)
            self.invaded_throat.append(t)
            self.invaded_pc.append(float(self.pc_entry[t]))
            self.invaded_dp.append(float(pg[gp[t]] - self.p_w[j]))
            self.invaded_step.append(self._count)
            self.invaded_cluster.append(c)
            self._invade(j)
            self._flipped[j] = True
            cl.label[j] = c
            cl.open[t] = True
            self._update_pressures()
            ninv += 1
            nops += 1
        return ninv

    def _can_hold(self, gp, wp):
        """Per throat (gas pore ``gp``, water pore ``wp``): whether the gas pore's cluster, if its amount is fixed,
        would still be above the water pressure of ``wp`` after filling it, ``A_c / (V_c + V_wp) - p_ref >
        p_w(wp)`` (module docstring, item 4); always true for cluster 0 under imposed pressure."""
        cl = self.clusters
        lab = np.maximum(cl.label[gp], 0)
        V = self.cluster_volumes()
        p_after = cl.amount[lab] / (V[lab] + self.geo.area[wp]) - self.p_ref
        hold = p_after > self.p_w[wp]
        if self.injection == "pressure":
            hold |= lab == 0
        return hold

    def snap_off(self):
        """Snap-off (module docstring, item 5): close every open gas-gas throat with ``p_c - p_ws < f_s pc_t``
        and relabel the clusters (splits share the amount by volume).  Returns the number of throats snapped."""
        net = self.net
        a, b = net.th_tri[:, 0], net.th_tri[:, 1]
        cl = self.clusters
        gg = cl.open & (self.phase[a] == 1) & (self.phase[b] == 1) & ~(self._is_inj[a] & self._is_inj[b])
        if not gg.any():
            return 0
        pg = self.gas_pore_pressure()
        snap = gg & (pg[a] - self._water_side() < self.snap_f * self.pc_entry)
        k = int(snap.sum())
        if k == 0:
            return 0
        cl.open[snap] = False
        nc_before = int(np.unique(cl.label[cl.label >= 0]).size)
        lost = self._relabel()
        if lost != 0.0:     # cannot happen: a snap-off leaves every gas pore in some cluster
            raise InstabilityError("two-phase: gas lost in a snap-off relabelling", lost=lost)
        self.n_snapoffs += k
        self.n_splits += max(0, cl.n_clusters - nc_before)
        self.n_clusters_max = max(self.n_clusters_max, cl.n_clusters)
        self._update_pressures()
        log.debug("two-phase: %d throats snapped off, %d gas clusters", k, cl.n_clusters)
        return k
