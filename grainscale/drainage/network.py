"""Pore-network container for quasi-static drainage.

A :class:`Network` is a graph of pores (nodes, with a volume) joined by throats (edges, with a size that sets
the capillary entry pressure).  Young-Laplace gives the entry pressure of a throat:

* 2D (slit of aperture ``w``, one curvature):   ``pc = 2 gamma cos(theta) / w``
* 3D (tube of radius ``r``, two curvatures):    ``pc = 2 gamma cos(theta) / r``

Periodic networks carry ``throat_shift``: throat ``t`` joins pore ``throat_conns[t, 0]`` in the base cell to
the image of pore ``throat_conns[t, 1]`` displaced by ``throat_shift[t]`` periodic cells.  A cluster of pores
"wraps" the periodic cell (is infinite in the unfolded network) when one of its cycles has a nonzero net shift
(Behseresht, Bryant & Sepehrnoori 2009, SPE J 14(4), infinite-acting networks).

The dataclass is the contract that ``grainscale.network_export.to_drainage_network`` fills.  Nothing here
modifies its arrays in place (OpenPNM's ``pc_curve`` normalises pore volumes in place: we never do).
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .unionfind import stable_argsort

__all__ = ["Network", "adjacency", "ranked_adjacency", "ranked_csr", "sorted_throats"]


@dataclass
class Network:
    pore_coords: np.ndarray   # (Np, d)
    pore_volume: np.ndarray   # (Np,)  (area in 2D)
    throat_conns: np.ndarray  # (Nt, 2) int
    throat_size: np.ndarray   # (Nt,) aperture (2D) or radius (3D), m
    throat_length: np.ndarray  # (Nt,)
    inlet: np.ndarray         # (Np,) bool
    outlet: np.ndarray        # (Np,) bool
    throat_shift: np.ndarray | None = None   # (Nt, d) int: periodic image offset crossed by the throat
    cell: np.ndarray | None = None           # (d,) periodic cell lengths
    dim: int = 2

    # ------------------------------------------------------------------ derived sizes
    @property
    def n_pores(self) -> int:
        return int(self.pore_volume.shape[0])

    @property
    def n_throats(self) -> int:
        return int(self.throat_conns.shape[0])

    @property
    def periodic(self) -> bool:
        return self.throat_shift is not None

    def entry_pressure(self, surface_tension=0.072, contact_angle_deg=0.0) -> np.ndarray:
        """Capillary entry pressure per throat, Pa: ``2 gamma cos(theta) / w`` (2D aperture ``w``) or
        ``2 gamma cos(theta) / r`` (3D radius ``r``).  Both read the same expression on ``throat_size``."""
        if not surface_tension > 0:
            raise ValueError(f"surface_tension = {surface_tension!r}: expected > 0 N/m")
        if not 0.0 <= contact_angle_deg < 90.0:
            raise ValueError(f"contact_angle_deg = {contact_angle_deg!r}: expected in [0, 90) degrees "
                             "(drainage of the wetting phase)")
        c = 2.0 * surface_tension * np.cos(np.deg2rad(contact_angle_deg))
        return c / np.asarray(self.throat_size, dtype=np.float64)

    def conventional(self, axis: int = 0) -> "Network":
        """The same pores and throats with the periodic boundary cut along ``axis``: throats crossing it are
        removed, pores they touched become the inlet (low side) and the outlet (high side); other axes stay
        periodic.  Arrays are copied, ``self`` is not modified."""
        if self.throat_shift is None:
            raise ValueError("conventional(): the network has no throat_shift (it is not periodic)")
        d = self.throat_shift.shape[1]
        if not 0 <= axis < d:
            raise ValueError(f"axis = {axis!r}: expected in [0, {d - 1}]")
        s = self.throat_shift[:, axis]
        cut = s != 0
        c = self.throat_conns
        inlet = np.zeros(self.n_pores, dtype=bool)
        outlet = np.zeros(self.n_pores, dtype=bool)
        # shift +1 from u to v: u is on the high side of the cell, v's image lies beyond it (v is on the low side)
        inlet[c[s > 0, 1]] = True
        inlet[c[s < 0, 0]] = True
        outlet[c[s > 0, 0]] = True
        outlet[c[s < 0, 1]] = True
        keep = ~cut
        rest = self.throat_shift[keep].copy()
        rest[:, axis] = 0
        periodic_left = bool(np.any(rest != 0))
        return Network(pore_coords=self.pore_coords.copy(), pore_volume=self.pore_volume.copy(),
                       throat_conns=c[keep].copy(), throat_size=self.throat_size[keep].copy(),
                       throat_length=self.throat_length[keep].copy(), inlet=inlet, outlet=outlet,
                       throat_shift=rest if periodic_left else None,
                       cell=None if self.cell is None else self.cell.copy(), dim=self.dim)

    def validate(self) -> "Network":
        """Check shapes, index ranges and signs; raise ValueError naming the field.  Returns self."""
        npr = self.n_pores
        if self.dim not in (2, 3):
            raise ValueError(f"dim = {self.dim!r}: expected 2 or 3")
        pc = np.asarray(self.pore_coords)
        if pc.ndim != 2 or pc.shape[0] != npr:
            raise ValueError(f"pore_coords shape {pc.shape}: expected ({npr}, d)")
        if np.any(~np.isfinite(self.pore_volume)) or np.any(self.pore_volume < 0):
            raise ValueError("pore_volume: expected finite values >= 0 m^d")
        tc = np.asarray(self.throat_conns)
        if tc.ndim != 2 or tc.shape[1] != 2:
            raise ValueError(f"throat_conns shape {tc.shape}: expected (Nt, 2)")
        if tc.size and (tc.min() < 0 or tc.max() >= npr):
            raise ValueError(f"throat_conns: indices in [{tc.min()}, {tc.max()}], expected in [0, {npr - 1}]")
        nt = tc.shape[0]
        for name in ("throat_size", "throat_length"):
            a = np.asarray(getattr(self, name))
            if a.shape != (nt,):
                raise ValueError(f"{name} shape {a.shape}: expected ({nt},)")
        ts = np.asarray(self.throat_size)
        if np.any(~(ts > 0)) or np.any(~np.isfinite(ts)):
            raise ValueError("throat_size: expected finite values > 0 m")
        for name in ("inlet", "outlet"):
            a = np.asarray(getattr(self, name))
            if a.shape != (npr,) or a.dtype != np.bool_:
                raise ValueError(f"{name}: expected a bool array of shape ({npr},), got {a.dtype} {a.shape}")
        if self.throat_shift is not None:
            sh = np.asarray(self.throat_shift)
            if sh.shape != (nt, pc.shape[1]):
                raise ValueError(f"throat_shift shape {sh.shape}: expected ({nt}, {pc.shape[1]})")
        return self


@numba.njit(cache=True)
def _csr_kernel(conns, n_pores, indptr, nbr, thr):
    nt = conns.shape[0]
    for i in range(n_pores + 1):
        indptr[i] = 0
    for t in range(nt):
        indptr[conns[t, 0] + 1] += 1
        indptr[conns[t, 1] + 1] += 1
    for i in range(n_pores):
        indptr[i + 1] += indptr[i]
    fill = indptr[:-1].copy()
    for t in range(nt):
        a = conns[t, 0]
        b = conns[t, 1]
        k = fill[a]
        nbr[k] = b
        thr[k] = t
        fill[a] = k + 1
        k = fill[b]
        nbr[k] = a
        thr[k] = t
        fill[b] = k + 1


def adjacency(throat_conns: np.ndarray, n_pores: int):
    """CSR pore -> (neighbour pore, throat) lists: ``indptr (Np+1,)``, ``nbr (2 Nt,)``, ``thr (2 Nt,)``
    (int64 / int32).  Throat ``thr[k]`` joins pore ``i`` to ``nbr[k]`` for ``indptr[i] <= k < indptr[i+1]``."""
    conns = np.ascontiguousarray(throat_conns)
    if conns.dtype not in (np.int32, np.int64):
        conns = conns.astype(np.int64)
    indptr = np.empty(n_pores + 1, dtype=np.int64)
    nbr = np.empty(2 * conns.shape[0], dtype=np.int32)
    thr = np.empty(2 * conns.shape[0], dtype=np.int32)
    _csr_kernel(conns, n_pores, indptr, nbr, thr)
    return indptr, nbr, thr


@numba.njit(cache=True)
def _gather_kernel(order, pc, conns, pc_r, conns_r):
    for r in range(order.shape[0]):
        t = order[r]
        pc_r[r] = pc[t]
        conns_r[r, 0] = conns[t, 0]
        conns_r[r, 1] = conns[t, 1]


@numba.njit(cache=True)
def _ranked_csr_kernel(conns, rank, n_pores, indptr, adj):
    nt = conns.shape[0]
    for i in range(n_pores + 1):
        indptr[i] = 0
    for t in range(nt):
        indptr[conns[t, 0] + 1] += 1
        indptr[conns[t, 1] + 1] += 1
    for i in range(n_pores):
        indptr[i + 1] += indptr[i]
    fill = indptr[:-1].copy()
    for t in range(nt):
        a = conns[t, 0]
        b = conns[t, 1]
        r = rank[t]
        k = fill[a]
        adj[k, 0] = b
        adj[k, 1] = r
        fill[a] = k + 1
        k = fill[b]
        adj[k, 0] = a
        adj[k, 1] = r
        fill[b] = k + 1


def ranked_csr(net: Network, torder):
    """Pore adjacency with throats labelled by rank, interleaved: ``adj[p] = (neighbour, rank)`` for
    ``indptr[i] <= p < indptr[i+1]``; built in the network's own throat order (spatially coherent)."""
    nt = torder.size
    rank = np.empty(nt, dtype=np.int32)
    rank[torder] = np.arange(nt, dtype=np.int32)
    indptr = np.empty(net.n_pores + 1, dtype=np.int64)
    adj = np.empty((2 * nt, 2), dtype=np.int32)
    _ranked_csr_kernel(np.ascontiguousarray(net.throat_conns), rank, net.n_pores, indptr, adj)
    return indptr, adj


def ranked_adjacency(net: Network, torder):
    """:func:`adjacency` with throats labelled by rank (``rank[torder] = arange``): built from the network's own
    throat order (spatially coherent, so the CSR fill is cache friendly), then relabelled."""
    indptr, nbr, thr = adjacency(net.throat_conns, net.n_pores)
    rank = np.empty(torder.size, dtype=np.int32)
    rank[torder] = np.arange(torder.size, dtype=np.int32)
    return indptr, nbr, rank[thr]


def sorted_throats(net: Network, pc, need_shifts: bool, stable: bool = True):
    """Throats relabelled by rank of entry pressure: ``(torder, pc_r, conns_r, shifts_r)`` with
    ``pc_r = pc[torder]`` etc.  Kernels then walk throats in memory order (the one sort of the method).
    ``stable``: ties in index order (IP's tie-break); stepped drainage does not depend on the order of ties."""
    torder = stable_argsort(pc) if stable else np.argsort(pc)
    conns = np.asarray(net.throat_conns)
    pc_r = np.empty(torder.size)
    conns_r = np.empty((torder.size, 2), dtype=np.int32)
    _gather_kernel(torder, np.ascontiguousarray(pc, dtype=np.float64), np.ascontiguousarray(conns), pc_r, conns_r)
    shifts_r = (np.ascontiguousarray(np.asarray(net.throat_shift)[torder], dtype=np.int64) if need_shifts
                else np.zeros((1, 1), dtype=np.int64))
    return torder, pc_r, conns_r, shifts_r
