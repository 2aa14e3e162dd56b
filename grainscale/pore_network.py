"""Pore network of a 2D disk packing: regular (weighted, power) Delaunay triangulation, pores and throats.

Triangulation (EQUATIONS.md, "Pore network from a packing"): each centre is lifted to
``(x, y, x^2 + y^2 - r^2)`` (after centring and scaling to O(1) for precision) and the lower convex hull
(``scipy.spatial.ConvexHull``, Qhull, "Qt" triangulated output) projects to the regular triangulation with
weights r^2 (Edelsbrunner & Shah 1996).  Co-circular input (lattices) is triangulated by Qhull; if Qhull drops a
grain as coplanar the build is retried with joggled input ("QJ"), the geometry then still uses exact positions.

Walls (choice made here): the box is tiled exactly by adding *wall points* of radius 0 on the wall lines: the
foot of every grain within ``wall_band`` of a wall, plus the four corners.  Wall points move with their walls
(stored as wall id + fraction along the wall).  The hull of the point set is then the box, each hull edge lies on
one wall (``edge_wall``), and a pore next to a wall is a triangle with one or two wall points: its throat across
the edge grain-wall point has the grain-wall gap as aperture.  A wall point inside an overlapping grain is simply
hidden by the regular triangulation (its power is negative); the grain's sector beyond the wall is cut off
exactly (``pore_geometry``).  Hull edges of a walled box carry no flow (sealed) unless the flow boundary
conditions say otherwise (``fluid_flow``).

Periodic cell (columns of ``h`` are the cell vectors): the wrapped centres and their images within a margin are
triangulated together; a triangle is kept (folded) when the vertex with the smallest grain index is in the base
image, so each periodic triangle appears once.  Vertex coordinates are ``pos[g] + h @ shift``.  The kept
triangles must tile the cell (area = det h to 1e-9 relative) or the margin is doubled and the build retried.

Numbering (``spatial_sort=True``; the fluid coupling uses it): pores (triangles) are sorted along a Hilbert
curve of their centroids, throats by their pores, and vertices along the same curve (``vgrain`` maps a vertex to
its grain, ``vwall`` to its wall; ``spatial_order``), so that neighbours in space are neighbours in memory (cache
locality of every per-pore kernel and of the sparse solves; the order carries no meaning otherwise).

Pores are the triangles; throats the shared edges (``th_tri`` (Nth,2) pores, ``th_loc`` (Nth,2) the edge's local
index in each: edge j is opposite vertex j).

References: seed quarterly report (Subtask 4.1); Catalano, Chareyre & Barthelemy 2014; EQUATIONS.md.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numba
import numpy as np
from scipy.spatial import ConvexHull, QhullError

log = logging.getLogger(__name__)

__all__ = ["PoreNetwork", "regular_triangulation", "build_network", "wall_point_positions", "spatial_order"]


@dataclass
class PoreNetwork:
    n_grains: int
    vgrain: np.ndarray      # (Nv,) grain index of each vertex, -1 for wall points
    vwall: np.ndarray       # (Nv,) wall id a wall point lies on (0 x_min, 1 x_max, 2 y_min, 3 y_max), -1 grains
    vwall_s: np.ndarray     # (Nv,) fraction along its wall (0 at the lower/left end)
    tris: np.ndarray        # (Nt,3) vertex indices, CCW
    tshift: np.ndarray      # (Nt,3,2) integer periodic image of each vertex (zeros for walls)
    edge_wall: np.ndarray   # (Nt,3) wall id of the edge opposite each vertex, -1 interior
    th_tri: np.ndarray      # (Nth,2) the two pores of each throat
    th_loc: np.ndarray      # (Nth,2) local edge index in each pore
    th_verts: np.ndarray    # (Nth,2) the edge's two vertices
    th_shift: np.ndarray    # (Nth,2) pore-centroid periodic offset (cells) from pore 0 to pore 1 (zeros for walls)
    periodic: bool
    hidden: np.ndarray      # grains that are not vertices (redundant in the regular triangulation)
    tri_nbr: np.ndarray     # (Nt,3) pore across the edge opposite each vertex, -1 on a wall

    @property
    def n_pores(self) -> int:
        return self.tris.shape[0]

    @property
    def n_throats(self) -> int:
        return self.th_tri.shape[0]

    @property
    def n_vertices(self) -> int:
        return self.vgrain.shape[0]

    def vrad(self, radius: np.ndarray) -> np.ndarray:
        """Vertex radii: grain radius, 0 for wall points."""
        r = np.zeros(self.n_vertices)
        g = self.vgrain >= 0
        r[g] = radius[self.vgrain[g]]
        return r

    def wall_pores(self, wall: int) -> np.ndarray:
        """Pores with an edge on wall ``wall`` (0 x_min, 1 x_max, 2 y_min, 3 y_max)."""
        return np.nonzero(np.any(self.edge_wall == wall, axis=1))[0]

    def state_dict(self) -> dict:
        return {k: (np.asarray(getattr(self, k)) if k not in ("n_grains", "periodic") else int(getattr(self, k)))
                for k in self.__dataclass_fields__}

    @classmethod
    def from_state_dict(cls, d: dict) -> "PoreNetwork":
        kw = {k: np.asarray(d[k]) for k in cls.__dataclass_fields__ if k not in ("n_grains", "periodic")}
        return cls(n_grains=int(d["n_grains"]), periodic=bool(int(d["periodic"])), **kw)


def regular_triangulation(pts: np.ndarray, rad: np.ndarray, joggle: bool = False) -> np.ndarray:
    """CCW triangles (Nt,3) of the regular triangulation of points ``pts`` (n,2) with weights ``rad^2``."""
    c = pts.mean(axis=0)
    s = max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1]), 1e-300)
    q = (pts - c) / s
    z = (q ** 2).sum(axis=1) - (rad / s) ** 2
    lifted = np.column_stack([q, z])
    hull = ConvexHull(lifted, qhull_options="Qt QJ" if joggle else "Qt")
    low = hull.equations[:, 2] < -1e-12
    tris = hull.simplices[low].astype(np.int64)
    a = q[tris[:, 1]] - q[tris[:, 0]]
    b = q[tris[:, 2]] - q[tris[:, 0]]
    cw = (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]) < 0
    tris[cw] = tris[cw][:, [0, 2, 1]]
    return tris


def wall_point_positions(vwall, vs, wallpos, out):
    """Positions of wall points (rows of ``out`` where vwall >= 0) from wall positions [x_min,x_max,y_min,y_max]."""
    _wall_points(vwall, vs, np.asarray(wallpos, dtype=np.float64), out)


@numba.njit(cache=True)
def _wall_points(vwall, vs, wp, out):
    # (1 - s) a + s b is exact at s = 0 and s = 1 (corners lie exactly on both walls)
    for v in range(vwall.shape[0]):
        w = vwall[v]
        if w < 0:
            continue
        s = vs[v]
        if w == 0:
            out[v, 0] = wp[0]
            out[v, 1] = (1.0 - s) * wp[2] + s * wp[3]
        elif w == 1:
            out[v, 0] = wp[1]
            out[v, 1] = (1.0 - s) * wp[2] + s * wp[3]
        elif w == 2:
            out[v, 0] = (1.0 - s) * wp[0] + s * wp[1]
            out[v, 1] = wp[2]
        else:
            out[v, 0] = (1.0 - s) * wp[0] + s * wp[1]
            out[v, 1] = wp[3]


def spatial_order(xy: np.ndarray, bits: int = 16) -> np.ndarray:
    """Permutation that sorts points ``xy`` (n,2) along a Hilbert curve over their bounding box (2^bits cells
    per side; ties keep their order).  Pores numbered this way are neighbours in memory when they are
    neighbours in space, so the per-pore and per-throat kernels and the sparse solves stay in cache."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if len(xy) == 0:
        return np.zeros(0, dtype=np.int64)
    lo = xy.min(axis=0)
    ext = max(float(np.ptp(xy[:, 0])), float(np.ptp(xy[:, 1])), 1e-300)
    side = (1 << bits) - 1
    q = np.clip(((xy - lo) / ext * side).astype(np.int64), 0, side)
    key = np.empty(len(xy), dtype=np.int64)
    _hilbert_keys(q, bits, key)
    return np.argsort(key, kind="stable")


@numba.njit(cache=True)
def _hilbert_keys(q, bits, key):
    # Hilbert index of integer cell (x, y) in a 2^bits grid (the classic rotate-and-flip loop)
    n = 1 << bits
    for i in range(q.shape[0]):
        x = q[i, 0]
        y = q[i, 1]
        d = 0
        s = n >> 1
        while s > 0:
            rx = 1 if (x & s) > 0 else 0
            ry = 1 if (y & s) > 0 else 0
            d += s * s * ((3 * rx) ^ ry)
            if ry == 0:
                if rx == 1:
                    x = n - 1 - x
                    y = n - 1 - y
                x, y = y, x
            s >>= 1
        key[i] = d


def _pair_edges(tris, tshift, sort_throats=False):
    """Pairs the edges of triangles: returns (throats (t1,j1,t2,j2) array, boundary (t, j) array)."""
    nt = tris.shape[0]
    t = np.repeat(np.arange(nt), 3)
    j = np.tile(np.arange(3), nt)
    a = tris[t, (j + 1) % 3]
    b = tris[t, (j + 2) % 3]
    ds = tshift[t, (j + 2) % 3] - tshift[t, (j + 1) % 3]
    sw = a > b
    lo = np.where(sw, b, a)
    hi = np.where(sw, a, b)
    ds = np.where(sw[:, None], -ds, ds)
    order = np.lexsort((ds[:, 1], ds[:, 0], hi, lo))
    keys = np.column_stack([lo, hi, ds])[order]
    same = np.all(keys[1:] == keys[:-1], axis=1)
    # groups: starts where not same as previous
    start = np.r_[True, ~same]
    gid = np.cumsum(start) - 1
    counts = np.bincount(gid)
    if counts.max() > 2:
        raise ValueError(f"triangulation has an edge shared by {counts.max()} triangles; expected at most 2 "
                         "(degenerate input: coincident centres?)")
    firsts = order[start]
    cnt_first = counts[gid[start]]
    pair_first = firsts[cnt_first == 2]
    pos_first = np.nonzero(start)[0][cnt_first == 2]
    pair_second = order[pos_first + 1]
    throats = np.column_stack([t[pair_first], j[pair_first], t[pair_second], j[pair_second]])
    # throat order follows the (spatially sorted) pores: local memory access in the throat kernels
    if sort_throats:
        throats = throats[np.lexsort((np.maximum(throats[:, 0], throats[:, 2]),
                                      np.minimum(throats[:, 0], throats[:, 2])))]
    single = firsts[cnt_first == 1]
    boundary = np.column_stack([t[single], j[single]])
    return throats, boundary


def build_network(pos, radius, walls=None, cell=None, wall_band: float | None = None,
                  margin: float | None = None, spatial_sort: bool = False) -> PoreNetwork:
    """Pore network of disks (``pos`` (N,2) m, ``radius`` (N,) m) in a walled box (``walls``: a
    ``grainscale.state.Walls`` or [x_min, x_max, y_min, y_max] in m) or a periodic cell (``cell``: a
    ``PeriodicCell`` or its (2,2) matrix ``h``, columns = cell vectors).  ``spatial_sort``: number pores,
    throats and vertices along a Hilbert curve (module docstring; faster kernels on large packings); off by
    default, which keeps Qhull's numbering."""
    pos = np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 2)
    radius = np.ascontiguousarray(radius, dtype=np.float64).reshape(-1)
    n = len(radius)
    if n < 1:
        raise ValueError("pos: expected at least one grain")
    if (walls is None) == (cell is None):
        raise ValueError("build_network: give exactly one of walls (box, m) or cell (periodic h, m)")
    rmean = float(radius.mean())
    if cell is not None:
        h = np.asarray(getattr(cell, "h", cell), dtype=np.float64).reshape(2, 2)
        return _build_periodic(pos, radius, h, margin if margin is not None else 6.0 * rmean + 2 * radius.max(),
                               spatial_sort)
    wp = np.asarray(getattr(walls, "pos", walls), dtype=np.float64).reshape(4)
    if not (wp[1] > wp[0] and wp[3] > wp[2]):
        raise ValueError(f"walls = {wp.tolist()} m; expected x_min < x_max and y_min < y_max")
    if np.any(pos[:, 0] <= wp[0]) or np.any(pos[:, 0] >= wp[1]) or np.any(pos[:, 1] <= wp[2]) or \
            np.any(pos[:, 1] >= wp[3]):
        raise ValueError("pos: a grain centre lies on or outside the walls "
                         f"{wp.tolist()} m; expected all centres strictly inside the box")
    band = 2.0 * rmean if wall_band is None else float(wall_band)
    return _build_walled(pos, radius, wp, band, spatial_sort)


def _build_walled(pos, radius, wp, band, spatial_sort=False):
    n = len(radius)
    W = wp[1] - wp[0]
    H = wp[3] - wp[2]
    vw = []
    vs = []
    gaps = [pos[:, 0] - radius - wp[0], wp[1] - pos[:, 0] - radius, pos[:, 1] - radius - wp[2],
            wp[3] - pos[:, 1] - radius]
    tang = [(pos[:, 1] - wp[2]) / H, (pos[:, 1] - wp[2]) / H, (pos[:, 0] - wp[0]) / W, (pos[:, 0] - wp[0]) / W]
    for w in range(4):
        s = np.sort(tang[w][gaps[w] < band])
        L = H if w < 2 else W
        tol = 1e-6 * _rmean(radius) / L
        s = s[(s > tol) & (s < 1 - tol)]
        if len(s):
            keep = np.r_[True, np.diff(s) > tol]
            s = s[keep]
        vw.append(np.full(len(s), w))
        vs.append(s)
    # corners on the bottom / top walls
    vw.append(np.array([2, 2, 3, 3]))
    vs.append(np.array([0.0, 1.0, 0.0, 1.0]))
    vwall = np.concatenate([np.full(n, -1)] + vw).astype(np.int64)
    vwall_s = np.concatenate([np.zeros(n)] + vs)
    nv = len(vwall)
    vpos = np.zeros((nv, 2))
    vpos[:n] = pos
    _wall_points(vwall, vwall_s, wp, vpos)
    vrad = np.zeros(nv)
    vrad[:n] = radius
    tris = None
    for jog in (False, True):
        try:
            tris = regular_triangulation(vpos, vrad, joggle=jog)
        except QhullError as exc:
            if jog:
                raise ValueError(f"regular triangulation failed (Qhull: {exc}); expected distinct grain centres "
                                 "inside the box") from exc
            continue
        a = _signed_areas(vpos, tris)
        if np.all(a > 0) and abs(a.sum() - W * H) <= 1e-9 * W * H:
            break
        log.warning("regular triangulation: degenerate output (min area %.3g, area error %.3g); retrying "
                    "with joggled input", a.min(), a.sum() - W * H)
    else:
        raise ValueError("regular triangulation failed to tile the box even with joggled input")
    if spatial_sort:
        tris = tris[spatial_order(vpos[tris].mean(axis=1))]
    tshift = np.zeros((len(tris), 3, 2), dtype=np.int64)
    throats, boundary = _pair_edges(tris, tshift, spatial_sort)
    # wall membership bitmask of each vertex (corners on two walls)
    mask = np.zeros(nv, dtype=np.int64)
    wv = vwall >= 0
    for w, (k, val) in enumerate([(0, wp[0]), (0, wp[1]), (1, wp[2]), (1, wp[3])]):
        mask[wv & (vpos[:, k] == val)] |= 1 << w
    edge_wall = np.full((len(tris), 3), -1, dtype=np.int64)
    if len(boundary):
        bt, bj = boundary[:, 0], boundary[:, 1]
        common = mask[tris[bt, (bj + 1) % 3]] & mask[tris[bt, (bj + 2) % 3]]
        if np.any(common == 0):
            raise ValueError("a hull edge of the triangulation does not lie on a wall; expected the box hull")
        wall_of = np.zeros(len(common), dtype=np.int64)
        for w in (3, 2, 1, 0):
            wall_of[(common >> w) & 1 == 1] = w
        edge_wall[bt, bj] = wall_of
    return _finish(n, np.where(vwall < 0, np.arange(nv), -1).astype(np.int64), vwall, vwall_s, tris, tshift,
                   edge_wall, throats, False, vpos if spatial_sort else None)


def _rmean(radius):
    return float(radius.mean()) if len(radius) else 1.0


def _signed_areas(vpos, tris):
    a = vpos[tris[:, 1]] - vpos[tris[:, 0]]
    b = vpos[tris[:, 2]] - vpos[tris[:, 0]]
    return 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


def _finish(n, vgrain, vwall, vwall_s, tris, tshift, edge_wall, throats, periodic, vxy):
    if vxy is not None:
        # vertices renumbered along the Hilbert curve of their positions ``vxy`` (grains keep their index in
        # ``vgrain``): the vertex gathers of the per-pore kernels stay local whatever the grains' numbering
        perm = spatial_order(vxy)
        inv = np.empty(len(perm), dtype=np.int64)
        inv[perm] = np.arange(len(perm))
        vgrain = np.ascontiguousarray(vgrain[perm])
        vwall = np.ascontiguousarray(vwall[perm])
        vwall_s = np.ascontiguousarray(vwall_s[perm])
        tris = inv[tris]
    th_tri = np.ascontiguousarray(throats[:, [0, 2]])
    th_loc = np.ascontiguousarray(throats[:, [1, 3]])
    t1, j1 = th_tri[:, 0], th_loc[:, 0]
    th_verts = np.column_stack([tris[t1, (j1 + 1) % 3], tris[t1, (j1 + 2) % 3]])
    # centroid offset in cells from pore 0 to pore 1: shift of the shared vertex in t1 minus in t2
    t2, j2 = th_tri[:, 1], th_loc[:, 1]
    th_shift = tshift[t1, (j1 + 1) % 3] - tshift[t2, (j2 + 2) % 3]
    present = np.zeros(len(vgrain), dtype=bool)
    present[tris.ravel()] = True
    hidden = np.nonzero((vgrain >= 0) & ~present)[0]
    if len(hidden):
        log.warning("pore network: %d grains are hidden (redundant in the regular triangulation; strongly "
                    "overlapping?): they get no fluid force", len(hidden))
    tri_nbr = np.full((len(tris), 3), -1, dtype=np.int64)
    tri_nbr[t1, j1] = t2
    tri_nbr[t2, j2] = t1
    return PoreNetwork(n_grains=n, vgrain=vgrain, vwall=vwall, vwall_s=vwall_s, tri_nbr=tri_nbr,
                       tris=np.ascontiguousarray(tris), tshift=np.ascontiguousarray(tshift),
                       edge_wall=edge_wall, th_tri=th_tri, th_loc=th_loc, th_verts=th_verts,
                       th_shift=np.ascontiguousarray(th_shift), periodic=periodic,
                       hidden=vgrain[hidden] if len(hidden) else np.zeros(0, dtype=np.int64))


def _build_periodic(pos, radius, h, margin, spatial_sort=False):
    n = len(radius)
    hinv = np.linalg.inv(h)
    area = float(np.linalg.det(h))
    f = pos @ hinv.T
    fl = np.floor(f)
    fw = f - fl
    widths = np.array([area / np.linalg.norm(h[:, 1]), area / np.linalg.norm(h[:, 0])])
    for attempt in range(4):
        m = np.minimum(margin / widths, 1.0)
        gs, ss, fs = [], [], []
        for i in (-1, 0, 1):
            for j in (-1, 0, 1):
                fi = fw + np.array([i, j])
                sel = np.all((fi > -m) & (fi < 1 + m), axis=1)
                gs.append(np.nonzero(sel)[0])
                ss.append(np.tile([i, j], (sel.sum(), 1)))
                fs.append(fi[sel])
        g = np.concatenate(gs)
        s = np.concatenate(ss)
        x = np.concatenate(fs) @ h.T
        tr = regular_triangulation(x, radius[g])
        gt = g[tr]
        st = s[tr]
        kmin = np.argmin(gt, axis=1)
        base = np.all(st[np.arange(len(tr)), kmin] == 0, axis=1)
        tris = gt[base]
        # shift relative to the grain's actual (unwrapped) position: image shift - floor(f)
        tshift = (st[base] - fl[tris].astype(np.int64)).astype(np.int64)
        xt = x[tr[base]]
        a = xt[:, 1] - xt[:, 0]
        b = xt[:, 2] - xt[:, 0]
        sa = 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
        if abs(sa.sum() - area) <= 1e-9 * area and np.all(sa > 0):
            if spatial_sort:
                srt = spatial_order(xt.mean(axis=1))
                tris, tshift = tris[srt], tshift[srt]
            try:
                throats, boundary = _pair_edges(tris, tshift, spatial_sort)
            except ValueError:
                boundary = np.zeros((1, 2))
            if len(boundary) == 0:
                break
        log.info("periodic triangulation: margin %.3g m too small, doubling", margin)
        margin *= 2.0
    else:
        raise ValueError(f"periodic triangulation failed to tile the cell h = {h.tolist()} m")
    edge_wall = np.full((len(tris), 3), -1, dtype=np.int64)
    return _finish(n, np.arange(n, dtype=np.int64), np.full(n, -1, dtype=np.int64), np.zeros(n), tris, tshift,
                   edge_wall, throats, True, fw @ h.T if spatial_sort else None)


def rsa_disks(n: int, box, r_mean: float, polydispersity: float = 0.2, seed: int = 0, overlap: float = 0.0,
              max_tries: int = 200):
    """Random non-overlapping disks (random sequential addition) in ``box`` [x_min,x_max,y_min,y_max] (m),
    radii uniform in r_mean (1 +- polydispersity); a test/benchmark packing (packing fraction up to ~0.5).
    ``overlap`` > 0 then inflates all radii by that fraction (creates overlaps).  Returns (pos, radius)."""
    rng = np.random.default_rng(seed)
    box = np.asarray(box, dtype=np.float64)
    rad = r_mean * (1 + polydispersity * (2 * rng.random(n) - 1))
    rad = np.sort(rad)[::-1].copy()
    pos = _rsa(box, rad, rng.random((n * max_tries, 2)), max_tries)
    ok = np.isfinite(pos[:, 0])
    if not ok.all():
        raise ValueError(f"rsa_disks: placed only {ok.sum()} of n = {n} disks; expected a larger box")
    return pos, rad * (1 + overlap)


@numba.njit(cache=True)
def _rsa(box, rad, u, max_tries):
    n = rad.shape[0]
    rmax = rad.max()
    cs = 2 * rmax
    nx = max(1, int((box[1] - box[0]) / cs))
    ny = max(1, int((box[3] - box[2]) / cs))
    csx = (box[1] - box[0]) / nx
    csy = (box[3] - box[2]) / ny
    cap = 8
    cells = -np.ones((nx, ny, cap), dtype=np.int64)
    cnt = np.zeros((nx, ny), dtype=np.int64)
    pos = np.full((n, 2), np.nan)
    k = 0
    for i in range(n):
        r = rad[i]
        for _ in range(max_tries):
            x = box[0] + r + u[k, 0] * (box[1] - box[0] - 2 * r)
            y = box[2] + r + u[k, 1] * (box[3] - box[2] - 2 * r)
            k += 1
            cx = min(nx - 1, int((x - box[0]) / csx))
            cy = min(ny - 1, int((y - box[2]) / csy))
            ok = True
            for a in range(max(0, cx - 1), min(nx, cx + 2)):
                for b in range(max(0, cy - 1), min(ny, cy + 2)):
                    for m in range(cnt[a, b]):
                        j = cells[a, b, m]
                        if (pos[j, 0] - x) ** 2 + (pos[j, 1] - y) ** 2 < (r + rad[j]) ** 2:
                            ok = False
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok and cnt[cx, cy] < cap:
                pos[i, 0] = x
                pos[i, 1] = y
                cells[cx, cy, cnt[cx, cy]] = i
                cnt[cx, cy] += 1
                break
    return pos


def hex_lattice(nx: int, ny: int, r: float, gap: float = 0.0):
    """Hexagonal lattice of ``nx * ny`` disks of radius r with centre spacing ``2 r + gap``, in a box with a
    clearance of ``gap / 2`` to the walls; returns (pos, radius, box [x_min,x_max,y_min,y_max])."""
    d = 2 * r + gap
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    x = (ix + 0.5 * (iy % 2)) * d + r + 0.5 * gap
    y = iy * d * np.sqrt(3) / 2 + r + 0.5 * gap
    pos = np.column_stack([x.ravel(), y.ravel()])
    box = np.array([0.0, (nx + 0.5) * d, 0.0, (ny - 1) * d * np.sqrt(3) / 2 + 2 * r + gap])
    return pos, np.full(len(pos), r), box
