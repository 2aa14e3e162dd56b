"""Pore fluid of a laterally periodic column: an x-periodic pore network closed by the two platens, drained at the
top platen, sealed at the bottom (``ColumnFluid``, a ``FluidEffect`` on ``grainscale.platens.Platens``).

Network (``build_column_network``): the regular triangulation of the grains plus *wall points* of radius 0 on the
two platen lines (the foot of every grain within ``band`` of a platen), periodic in x with period W.  The base
points (x wrapped into [0, W)) and their images shifted by -W and +W within a margin are triangulated together
(``pore_network.regular_triangulation``); a triangle is kept (folded) when its vertex of smallest index (grains
first, then wall points) is a base point, so each periodic triangle appears once (as ``pore_network`` does for
a fully periodic cell).  Vertex coordinates are ``vpos[v] + h @ shift`` with ``h`` the cell matrix and shifts
(k, 0); wall points are stored as platen id (2 bottom, 3 top) and fraction s of W (x = s W) and follow their
platen.  The kept triangles tile the strip [0, W] x [y_bottom, y_top] (area W H to 1e-9 relative), every edge is
shared by two triangles except those on a platen, or the margin is doubled and the build retried.  With this
layout every geometry, flow and force kernel of ``pore_geometry`` / ``fluid_flow`` / ``fluid_forces`` applies
unchanged (they take wall edges and periodic shifts together).

Boundary: pores with an edge on the top platen are drained (p = ``drained_pressure``, default 0), all others
sealed (no flow through the bottom platen; the x-seam is interior).  Fluid forces: the chord rule on the grains,
``p l`` on each platen edge along its outward normal and the throats' viscous shear (``fluid_forces``), the
platens' share added to ``Platens.external``, so the top platen carries ``q W = F_contacts + F_fluid``: at
t = 0+ the undrained fluid takes ``B q`` of a load step (``B = b M / (b M + E_oed)``), then the skeleton.
"""
from __future__ import annotations

import logging

import numpy as np
from scipy.spatial import QhullError

from .fluid_effect import FluidEffect
from .fluid_forces import pressure_forces
from .pore_network import _finish, _pair_edges, _signed_areas, regular_triangulation, spatial_order

log = logging.getLogger(__name__)

__all__ = ["build_column_network", "ColumnFluid"]


def build_column_network(pos, radius, width, y_bottom, y_top, band=None, margin=None, spatial_sort=False):
    """x-periodic pore network of disks between two platens (module docstring).  ``pos`` may be unwrapped in x
    (the shifts are measured from the positions given, as ``pore_network.build_network`` does in a cell)."""
    pos = np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 2)
    radius = np.ascontiguousarray(radius, dtype=np.float64).reshape(-1)
    n = len(radius)
    W, yb, yt = float(width), float(y_bottom), float(y_top)
    if np.any(pos[:, 1] <= yb) or np.any(pos[:, 1] >= yt):
        raise ValueError(f"build_column_network: a grain centre lies outside the platens [{yb}, {yt}] m; "
                         "expected all centres strictly between them")
    rmean = float(radius.mean())
    band = 2.0 * rmean if band is None else float(band)
    margin = 6.0 * rmean + 2.0 * float(radius.max()) if margin is None else float(margin)
    vwall, vwall_s, bx, by, vrad, gfl = _column_points(pos, radius, W, yb, yt, band)
    for attempt in range(4):
        tris, tshift, cen, area = _fold(bx, by, vrad, gfl, W, margin)
        if abs(area - W * (yt - yb)) <= 1e-9 * W * (yt - yb):
            if spatial_sort:
                srt = spatial_order(cen)
                tris, tshift = tris[srt], tshift[srt]
            try:
                throats, boundary = _pair_edges(tris, tshift, spatial_sort)
                bt, bj = boundary[:, 0], boundary[:, 1]
                wa = vwall[tris[bt, (bj + 1) % 3]]
                wb = vwall[tris[bt, (bj + 2) % 3]]
                if np.all((wa >= 0) & (wa == wb)):
                    break
            except ValueError:
                pass
        log.info("column network: margin %.3g m too small, doubling", margin)
        margin *= 2.0
    else:
        raise ValueError(f"column network failed to tile the strip of width {W} m between {yb} and {yt} m")
    edge_wall = np.full((len(tris), 3), -1, dtype=np.int64)
    edge_wall[bt, bj] = wa
    vgrain = np.where(vwall < 0, np.arange(len(vwall)), -1).astype(np.int64)
    return _finish(n, vgrain, vwall, vwall_s, tris, tshift, edge_wall, throats, True,
                   np.column_stack([bx, by]) if spatial_sort else None)



def _column_points(pos, radius, W, yb, yt, band):
    """Base points: grains (x wrapped into [0, W), ``gfl`` the wraps) then wall points on the bottom (2) and top
    (3) platens at the feet of the grains within ``band``; returns (vwall, vwall_s, x, y, radius, gfl)."""
    n = len(radius)
    f = pos[:, 0] / W
    fl = np.floor(f)
    fw = f - fl
    vw, vs = [np.full(n, -1)], [np.zeros(n)]
    for w, near in ((2, pos[:, 1] - radius - yb < band), (3, yt - pos[:, 1] - radius < band)):
        s = np.sort(fw[near])
        if len(s) == 0:
            s = np.array([0.0])
        s = s[np.r_[True, np.diff(s) > 1e-9]]
        vw.append(np.full(len(s), w))
        vs.append(s)
    vwall = np.concatenate(vw).astype(np.int64)
    vwall_s = np.concatenate(vs)
    nw = len(vwall) - n
    bx = np.r_[fw * W, vwall_s[n:] * W]
    by = np.r_[pos[:, 1], np.where(vwall[n:] == 2, yb, yt)]
    return vwall, vwall_s, bx, by, np.r_[radius, np.zeros(nw)], np.r_[fl, np.zeros(nw)].astype(np.int64)


def _fold(bx, by, vrad, gfl, W, margin):
    """Triangulate the base points with their x-images within ``margin`` and keep each periodic triangle once
    (its smallest vertex index in the base image).  Returns (tris, tshift, centroids, total area; NaN when a
    kept triangle is not positive)."""
    m = min(margin / W, 1.0)
    ids, sh = [], []
    for k in (-1, 0, 1):
        xk = bx / W + k
        sel = np.nonzero((xk > -m) & (xk < 1.0 + m))[0]
        ids.append(sel)
        sh.append(np.full(len(sel), k))
    ids = np.concatenate(ids)
    sh = np.concatenate(sh)
    xy = np.column_stack([bx[ids] + sh * W, by[ids]])
    try:
        tr = regular_triangulation(xy, vrad[ids])
    except QhullError:
        tr = regular_triangulation(xy, vrad[ids], joggle=True)
    vt = ids[tr]
    st = sh[tr]
    keep = st[np.arange(len(tr)), np.argmin(vt, axis=1)] == 0
    tris = vt[keep]
    tshift = np.zeros((len(tris), 3, 2), dtype=np.int64)
    tshift[:, :, 0] = st[keep] - gfl[tris]
    sa = _signed_areas(xy, tr[keep])
    return tris, tshift, xy[tr[keep]].mean(axis=1), float(sa.sum()) if np.all(sa > 0) else np.nan


class ColumnFluid(FluidEffect):
    """``FluidEffect`` of a laterally periodic column (module docstring).  Needs a ``PeriodicCell`` boundary and
    a ``Platens`` effect earlier in ``sim.effects``; ``boundary``: ``{"y_max": "drained"}`` (default) or
    ``{"y_max": "sealed"}``."""

    name = "fluid"

    def __init__(self, *args, top="drained", **kw):
        if top not in ("drained", "sealed"):
            raise ValueError(f"ColumnFluid top = {top!r}; expected 'drained' or 'sealed'")
        kw.setdefault("drained_pressure", {"y_max": 0.0})
        super().__init__(*args, boundary={"y_max": top}, **kw)

    def setup(self, sim):
        from .state import PeriodicCell
        if not isinstance(sim.boundary, PeriodicCell):
            raise ValueError("ColumnFluid: the simulation needs a PeriodicCell boundary (x-periodic column)")
        pl = [e for e in sim.effects if getattr(e, "name", "") == "platens"]
        if not pl:
            raise ValueError("ColumnFluid: the simulation has no Platens effect")
        if self in sim.effects and sim.effects.index(self) < sim.effects.index(pl[0]):
            raise ValueError("ColumnFluid must come after Platens in sim.effects (it adds to Platens.external)")
        self.platens = pl[0]
        g = sim.grains
        self.sim = sim
        self.walled = False
        self.periodic = True
        rmean = float(g.radius.mean())
        self.w0 = float(self.w0_arg) if self.w0_arg is not None else 1e-3 * rmean
        self.v_floor = self.v_floor_frac * rmean ** 2
        self.image = np.zeros((g.n, 2), dtype=np.int64)
        self._pos_prev = g.pos.copy()
        self._wf = np.zeros((4, 2))
        self._build(first=True)

    def _wallpos(self):
        pl = self.platens
        return np.array([0.0, self.sim.boundary.h[0, 0], pl.y[0], pl.y[1]])

    def _net_build(self):
        g = self.sim.grains
        h = self.sim.boundary.h
        pos = g.pos + self.image @ h.T
        pl = self.platens
        return build_column_network(pos, g.radius, h[0, 0], pl.y[0], pl.y[1], band=self.wall_band,
                                    spatial_sort=True)

    def _update_geo_positions(self, geo):
        geo.update_positions(self.sim.grains.pos, wallpos=self._wallpos(), h=self.sim.boundary.h, image=self.image)

    def _setup_boundary(self):
        n = self.net.n_pores
        self.fixed = np.zeros(n, dtype=np.bool_)
        self.p_fixed = np.zeros(n)
        self.source = np.zeros(n)
        self._drained_walls = []
        self._fed = []
        if self.boundary["y_max"] == "drained":
            pores = self.net.wall_pores(3)
            self.fixed[pores] = True
            self._drained_walls.append((3, pores))
        self._apply_boundary_values(self.sim.time)

    def add_forces(self, sim):
        import time as _t
        t0 = _t.perf_counter()
        geo, net = self.geo, self.net
        self._wf[:] = 0.0
        pressure_forces(net.tris, net.tshift, geo.vpos, geo.vrad, net.vgrain, geo.h, net.edge_wall, self.p,
                        sim.grains.force, self._wf, False, net.vwall if self.throat_shear else None)
        self.platens.external += self._wf[2:4]
        self.timers["forces"] += _t.perf_counter() - t0

    def slab_pressures(self, edges) -> np.ndarray:
        """Area-weighted mean pressure of the non-drained pores in the slabs between ``edges`` (heights above
        the bottom platen, m): the drained pores are the boundary, not part of the top slab."""
        c = self.geo.centroids()[:, 1] - self.platens.y[0]
        which = np.searchsorted(edges, c) - 1
        ok = (which >= 0) & (which < len(edges) - 1) & ~self.fixed
        w = self.geo.area[ok]
        num = np.bincount(which[ok], weights=w * self.p[ok], minlength=len(edges) - 1)
        den = np.bincount(which[ok], weights=w, minlength=len(edges) - 1)
        if np.any(den <= 0):
            raise ValueError(f"[column] slabs = {len(edges) - 1}: a slab holds no pore; expected fewer slabs")
        return num / den


def darcy_permeability(fl) -> float:
    """Steady Darcy permeability (m^2) of the column network along y: p = 1 Pa on the pores at the bottom
    platen, 0 at the top, ``k = Q mu L_eff / (dp W)`` with L_eff the distance between the area-weighted
    centroid layers of the two sets of boundary pores (``grainscale.network_darcy``)."""
    from .network_darcy import wall_to_wall_flow

    Q, y_in, y_out = wall_to_wall_flow(fl.net, fl.geo, 2, 3, 1)
    L_eff = y_out - y_in
    return Q * fl.mu * L_eff / fl.platens.width
