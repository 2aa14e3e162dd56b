"""Pore-network geometry kernels (numba): pore areas, throat apertures and conductances, validity checks.

A pore is a triangle of the regular (power) triangulation of the disk centres (``grainscale.pore_network``).
Its vertices are grains (radius r > 0) or wall points (radius 0, on a wall line).  Per unit thickness:

* Pore area (EQUATIONS.md, "Pore network from a packing"):
  ``V = A_tri - sum_k (theta_k / 2) r_k^2 + sum_{edges ab, |ab| < ra + rb} Lens(ab) / 2 + sum_{wall edges} S_k``
  with theta_k the triangle's angle at vertex k.  A sector that overhangs the opposite edge (the disk crosses
  it) has its overhang (same segment formula as below) moved to the neighbour pore across that edge, so local
  areas stay right and the sum is unchanged.  Half of the lens of two overlapping disks lies on each side of
  the line of centres, so adding half a lens to each of the two triangles that share edge ab adds the lens back
  exactly once.  ``S_k`` is the part of vertex k's sector that lies beyond a wall edge (outside the domain):
  with ``h`` the distance from the centre to the wall line, ``alpha = acos(h / r)`` and the wedge [t1, t2]
  measured from the wall normal, ``S = (r^2 (u2 - u1) - h^2 (tan u2 - tan u1)) / 2`` over
  ``[u1, u2] = [t1, t2] ∩ [-alpha, alpha]``.  With these terms the areas of a walled or periodic box sum to the
  box area minus the area of the union of the grains (pairwise overlaps), exactly.  A positive floor
  ``v_floor`` keeps a collapsing pore's area > 0; the number of floored pores is returned as a diagnostic.
* Throat between the two pores sharing the edge ab: aperture ``w = max(|x_a - x_b| - r_a - r_b, 0) + w0``,
  parallel-plate conductance per unit thickness ``C = w^3 / (12 mu L)``, ``L`` the distance between the two
  pore centroids (floored at ``l_floor``).  Flux ``q = C (p_i - p_j)`` (m^2/s per m of thickness).
* Validity: a triangle is inverted when its signed area <= 0.  The regular-Delaunay condition across an interior
  edge ab with opposite vertices c (triangle abc) and d: the power of d with respect to the orthocircle of abc,
  ``pi_d = |o - x_d|^2 - r_d^2 - (|o - x_a|^2 - r_a^2)``, must be >= 0; the triangulation is flagged when
  ``-pi_d / |ab|^2 > tol``.

Vertex coordinates are ``vpos[v] + h @ shift`` (``shift`` integer periodic images; zero for walled boxes); all
differences are formed as ``(vpos[j] - vpos[k]) + h @ (s_j - s_k)`` so that the two triangles sharing an edge
see bit-identical edge vectors (this is what makes the chord-rule force of a uniform pressure vanish to
rounding, ``grainscale.fluid_forces``).

References: seed quarterly report (Subtask 4.1); Catalano, Chareyre & Barthelemy 2014 (IJNAMG 38, DEM-PFV);
Edelsbrunner & Shah 1996 (regular triangulations); EQUATIONS.md.
"""
from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["tri_local", "pore_areas", "throat_geometry", "conductances", "check_validity", "lens_area"]


@numba.njit(cache=True, inline="always")
def tri_local(t, tris, tshift, vpos, h):
    """Local coordinates (relative to vertex 0) of triangle t: returns (x1, y1, x2, y2)."""
    v0 = tris[t, 0]
    v1 = tris[t, 1]
    v2 = tris[t, 2]
    if h[0, 0] == 0.0 and h[0, 1] == 0.0 and h[1, 0] == 0.0 and h[1, 1] == 0.0:
        # walled box (h = 0): the shift terms are exact zeros; skip reading ``tshift`` (memory traffic)
        return (vpos[v1, 0] - vpos[v0, 0], vpos[v1, 1] - vpos[v0, 1], vpos[v2, 0] - vpos[v0, 0],
                vpos[v2, 1] - vpos[v0, 1])
    s1x = tshift[t, 1, 0] - tshift[t, 0, 0]
    s1y = tshift[t, 1, 1] - tshift[t, 0, 1]
    s2x = tshift[t, 2, 0] - tshift[t, 0, 0]
    s2y = tshift[t, 2, 1] - tshift[t, 0, 1]
    x1 = (vpos[v1, 0] - vpos[v0, 0]) + (h[0, 0] * s1x + h[0, 1] * s1y)
    y1 = (vpos[v1, 1] - vpos[v0, 1]) + (h[1, 0] * s1x + h[1, 1] * s1y)
    x2 = (vpos[v2, 0] - vpos[v0, 0]) + (h[0, 0] * s2x + h[0, 1] * s2y)
    y2 = (vpos[v2, 1] - vpos[v0, 1]) + (h[1, 0] * s2x + h[1, 1] * s2y)
    return x1, y1, x2, y2


@numba.njit(cache=True, inline="always")
def edge_vec(t, k, j, tris, tshift, vpos, h):
    """Vector from local vertex k to local vertex j of triangle t (bit-identical across triangles)."""
    vk = tris[t, k]
    vj = tris[t, j]
    if h[0, 0] == 0.0 and h[0, 1] == 0.0 and h[1, 0] == 0.0 and h[1, 1] == 0.0:
        return vpos[vj, 0] - vpos[vk, 0], vpos[vj, 1] - vpos[vk, 1]
    sx = tshift[t, j, 0] - tshift[t, k, 0]
    sy = tshift[t, j, 1] - tshift[t, k, 1]
    ex = (vpos[vj, 0] - vpos[vk, 0]) + (h[0, 0] * sx + h[0, 1] * sy)
    ey = (vpos[vj, 1] - vpos[vk, 1]) + (h[1, 0] * sx + h[1, 1] * sy)
    return ex, ey


@numba.njit(cache=True)
def lens_area(d, ra, rb):
    """Area of the intersection of two disks of radii ra, rb at centre distance d (0 if apart)."""
    if d >= ra + rb:
        return 0.0
    if d <= abs(ra - rb):
        rm = min(ra, rb)
        return math.pi * rm * rm
    ca = (d * d + ra * ra - rb * rb) / (2.0 * d * ra)
    cb = (d * d + rb * rb - ra * ra) / (2.0 * d * rb)
    ca = min(1.0, max(-1.0, ca))
    cb = min(1.0, max(-1.0, cb))
    # segment areas r^2 (a - sin a cos a) with sin a = sqrt(1 - cos^2 a)
    return (ra * ra * (math.acos(ca) - ca * math.sqrt(1.0 - ca * ca))
            + rb * rb * (math.acos(cb) - cb * math.sqrt(1.0 - cb * cb)))


@numba.njit(cache=True, inline="always")
def beyond_line(e1x, e1y, e2x, e2y, r):
    """Part of the sector (radius r, wedge from e1 to e2 CCW, centre at origin) beyond the line through the
    points e1 and e2.  Returns (area, u1, u2, nx, ny, hdist): the clipped angular range [u1, u2] measured from
    the unit normal (nx, ny) towards the line (u1 >= u2 means nothing is clipped)."""
    dx = e2x - e1x
    dy = e2y - e1y
    L = math.sqrt(dx * dx + dy * dy)
    # unit normal pointing from the origin to the line (the edge is CCW-opposite: outward = (dy, -dx))
    nx = dy / L
    ny = -dx / L
    hdist = e1x * nx + e1y * ny
    if hdist >= r or hdist <= 0.0:
        return 0.0, 0.0, 0.0, nx, ny, hdist
    alpha = math.acos(hdist / r)
    t1 = math.atan2(nx * e1y - ny * e1x, nx * e1x + ny * e1y)
    t2 = math.atan2(nx * e2y - ny * e2x, nx * e2x + ny * e2y)
    u1 = max(t1, -alpha)
    u2 = min(t2, alpha)
    if u2 <= u1:
        return 0.0, u1, u1, nx, ny, hdist
    area = 0.5 * (r * r * (u2 - u1) - hdist * hdist * (math.tan(u2) - math.tan(u1)))
    return area, u1, u2, nx, ny, hdist


@numba.njit(cache=True, inline="always")
def _lens_half(d2, ra, rb):
    if ra > 0.0 and rb > 0.0 and d2 < (ra + rb) * (ra + rb):
        return 0.5 * lens_area(math.sqrt(d2), ra, rb)
    return 0.0


@numba.njit(cache=True)
def pore_areas(tris, tshift, vpos, vrad, h, edge_wall, tri_nbr, th_tri, th_loc, v_floor, area_out, tri_area_out):
    """Pore areas (m^2 per m) into ``area_out`` (floored at v_floor) and signed triangle areas into
    ``tri_area_out``.  A sector that overhangs its opposite edge: beyond a wall it is cut off; beyond an
    interior edge (neighbour ``tri_nbr[t, k]``) it is moved to the neighbour pore, where it lies.  Returns
    (number of floored pores, number of inverted triangles, raw sum of areas)."""
    nt = tris.shape[0]
    nfloor = 0
    ninv = 0
    raw_sum = 0.0
    for t in range(nt):
        area_out[t] = 0.0
    # half lenses, once per edge (every grain-grain edge is a throat: wall edges have a radius-0 vertex)
    for i in range(th_tri.shape[0]):
        t1 = th_tri[i, 0]
        j1 = th_loc[i, 0]
        a1 = (j1 + 1) % 3
        b1 = (j1 + 2) % 3
        ra = vrad[tris[t1, a1]]
        rb = vrad[tris[t1, b1]]
        if ra > 0.0 and rb > 0.0:
            ex, ey = edge_vec(t1, a1, b1, tris, tshift, vpos, h)
            hl = _lens_half(ex * ex + ey * ey, ra, rb)
            if hl > 0.0:
                area_out[t1] += hl
                area_out[th_tri[i, 1]] += hl
    for t in range(nt):
        x1, y1, x2, y2 = tri_local(t, tris, tshift, vpos, h)
        cr = x1 * y2 - y1 * x2
        A = 0.5 * cr
        tri_area_out[t] = A
        if A <= 0.0:
            ninv += 1
        r0 = vrad[tris[t, 0]]
        r1 = vrad[tris[t, 1]]
        r2 = vrad[tris[t, 2]]
        ex = x2 - x1
        ey = y2 - y1
        # interior angles: at 0 between e01, e02; at 1 between e12, e10; at 2 the rest (sum = pi)
        th0 = math.atan2(cr, x1 * x2 + y1 * y2)
        th1 = math.atan2(cr, -(ex * x1 + ey * y1))
        th2 = math.pi - th0 - th1
        V = A - 0.5 * (th0 * r0 * r0 + th1 * r1 * r1 + th2 * r2 * r2)
        # overhang test: distance from vertex k to its opposite edge (2A / |edge|) below r_k
        l01 = x1 * x1 + y1 * y1
        l12 = ex * ex + ey * ey
        l20 = x2 * x2 + y2 * y2
        if (r0 > 0.0 and cr * cr < r0 * r0 * l12) or (r1 > 0.0 and cr * cr < r1 * r1 * l20) or \
                (r2 > 0.0 and cr * cr < r2 * r2 * l01):
            px = (0.0, x1, x2)
            py = (0.0, y1, y2)
            for k in range(3):
                r = vrad[tris[t, k]]
                if r > 0.0:
                    k1 = (k + 1) % 3
                    k2 = (k + 2) % 3
                    a, u1, u2, nx, ny, hd = beyond_line(px[k1] - px[k], py[k1] - py[k], px[k2] - px[k],
                                                        py[k2] - py[k], r)
                    if a > 0.0:
                        V += a
                        nb = tri_nbr[t, k]
                        if edge_wall[t, k] < 0 and nb >= 0:
                            area_out[nb] -= a
        area_out[t] += V
    for t in range(nt):
        V = area_out[t]
        raw_sum += V
        if V < v_floor:
            V = v_floor
            nfloor += 1
        area_out[t] = V
    return nfloor, ninv, raw_sum


@numba.njit(cache=True)
def throat_geometry(tris, tshift, vpos, vrad, h, th_tri, th_loc, w0, l_floor, aperture_out, length_out):
    """Aperture and length of each throat.  ``th_tri`` (Nth,2) the two pores, ``th_loc`` (Nth,2) the local
    index of the edge in each (edge j is opposite vertex j, from vertex j+1 to j+2 in the first pore)."""
    n = th_tri.shape[0]
    for i in range(n):
        t1 = th_tri[i, 0]
        j1 = th_loc[i, 0]
        t2 = th_tri[i, 1]
        j2 = th_loc[i, 1]
        a1 = (j1 + 1) % 3
        b1 = (j1 + 2) % 3
        ex, ey = edge_vec(t1, a1, b1, tris, tshift, vpos, h)
        d = math.sqrt(ex * ex + ey * ey)
        gap = d - vrad[tris[t1, a1]] - vrad[tris[t1, b1]]
        aperture_out[i] = max(gap, 0.0) + w0
        # centroids relative to the shared vertex a (= local a1 in t1, local (j2+2)%3 in t2)
        x1, y1, x2, y2 = tri_local(t1, tris, tshift, vpos, h)
        cx1 = (x1 + x2) / 3.0
        cy1 = (y1 + y2) / 3.0
        if a1 == 1:
            cx1 -= x1
            cy1 -= y1
        elif a1 == 2:
            cx1 -= x2
            cy1 -= y2
        a2 = (j2 + 2) % 3
        x1, y1, x2, y2 = tri_local(t2, tris, tshift, vpos, h)
        cx2 = (x1 + x2) / 3.0
        cy2 = (y1 + y2) / 3.0
        if a2 == 1:
            cx2 -= x1
            cy2 -= y1
        elif a2 == 2:
            cx2 -= x2
            cy2 -= y2
        L = math.sqrt((cx1 - cx2) ** 2 + (cy1 - cy2) ** 2)
        length_out[i] = max(L, l_floor)


@numba.njit(cache=True)
def conductances(aperture, length, mu, cond_out):
    """Parallel-plate conductance per unit thickness ``C = w^3 / (12 mu L)`` (m^3/(Pa s) per m)."""
    for i in range(aperture.shape[0]):
        w = aperture[i]
        cond_out[i] = w * w * w / (12.0 * mu * length[i])


@numba.njit(cache=True)
def check_validity(tris, tshift, vpos, vrad, h, th_tri, th_loc, tol):
    """Returns (number of inverted triangles, worst normalised Delaunay violation max(-pi_d/|ab|^2), throat
    index of the worst violation).  Invalid when inverted > 0 or worst > tol."""
    ninv = 0
    for t in range(tris.shape[0]):
        x1, y1, x2, y2 = tri_local(t, tris, tshift, vpos, h)
        if x1 * y2 - y1 * x2 <= 0.0:
            ninv += 1
    worst = -np.inf
    iworst = -1
    for i in range(th_tri.shape[0]):
        t1 = th_tri[i, 0]
        j1 = th_loc[i, 0]
        t2 = th_tri[i, 1]
        j2 = th_loc[i, 1]
        # orthocentre of t1 in its local frame (vertex 0 at origin)
        x1, y1, x2, y2 = tri_local(t1, tris, tshift, vpos, h)
        r0 = vrad[tris[t1, 0]]
        r1 = vrad[tris[t1, 1]]
        r2 = vrad[tris[t1, 2]]
        b1 = 0.5 * (x1 * x1 + y1 * y1 - r1 * r1 + r0 * r0)
        b2 = 0.5 * (x2 * x2 + y2 * y2 - r2 * r2 + r0 * r0)
        det = x1 * y2 - y1 * x2
        if det <= 0.0:
            continue
        ox = (b1 * y2 - b2 * y1) / det
        oy = (x1 * b2 - x2 * b1) / det
        pw0 = ox * ox + oy * oy - r0 * r0
        # the opposite vertex d of t2 (local j2), expressed relative to t1's vertex 0 through the shared
        # vertex a (local (j1+1)%3 in t1 == local (j2+2)%3 in t2)
        a1 = (j1 + 1) % 3
        a2 = (j2 + 2) % 3
        if a1 == 0:
            ax = 0.0
            ay = 0.0
        elif a1 == 1:
            ax = x1
            ay = y1
        else:
            ax = x2
            ay = y2
        dx, dy = edge_vec(t2, a2, j2, tris, tshift, vpos, h)
        dx += ax
        dy += ay
        rd = vrad[tris[t2, j2]]
        pw = (ox - dx) ** 2 + (oy - dy) ** 2 - rd * rd - pw0
        ex, ey = edge_vec(t1, a1, (j1 + 2) % 3, tris, tshift, vpos, h)
        viol = -pw / (ex * ex + ey * ey)
        if viol > worst:
            worst = viol
            iworst = i
    return ninv, worst, iworst


@numba.njit(cache=True)
def vertex_positions(vgrain, pos, vpos):
    """vpos[v] = pos[vgrain[v]] for the grain vertices (wall points, vgrain < 0, are left alone)."""
    for v in range(vgrain.shape[0]):
        g = vgrain[v]
        if g >= 0:
            vpos[v, 0] = pos[g, 0]
            vpos[v, 1] = pos[g, 1]


@numba.njit(cache=True)
def vertex_positions_image(vgrain, pos, h, image, vpos):
    """vpos[v] = pos[g] + h @ image[g], g = vgrain[v] (periodic cell: unwrapped grain positions)."""
    for v in range(vgrain.shape[0]):
        g = vgrain[v]
        if g >= 0:
            vpos[v, 0] = pos[g, 0] + (h[0, 0] * image[g, 0] + h[0, 1] * image[g, 1])
            vpos[v, 1] = pos[g, 1] + (h[1, 0] * image[g, 0] + h[1, 1] * image[g, 1])


class PoreGeometry:
    """Per-step geometry of a ``PoreNetwork``: vertex positions, pore areas, apertures, lengths, conductances.

    ``update(pos, wallpos=None, h=None, image=None)`` recomputes vertex positions (``pos + h @ image`` for a
    periodic cell, wall points from the wall positions) and pore areas; ``update_conductances(mu)`` the throats.
    """

    def __init__(self, net, radius, w0: float, v_floor: float, l_floor: float | None = None):
        from .pore_network import wall_point_positions  # noqa: F401  (import check)
        self.net = net
        self.vrad = net.vrad(np.asarray(radius, dtype=np.float64))
        self.w0 = float(w0)
        self.v_floor = float(v_floor)
        self.l_floor = float(l_floor) if l_floor is not None else 1e-3 * float(np.mean(radius))
        self.vpos = np.zeros((net.n_vertices, 2))
        self.h = np.zeros((2, 2))
        self.area = np.zeros(net.n_pores)
        self.tri_area = np.zeros(net.n_pores)
        self.aperture = np.zeros(net.n_throats)
        self.length = np.zeros(net.n_throats)
        self.cond = np.zeros(net.n_throats)
        self.n_floor = 0
        self.n_inverted = 0
        self.raw_area_sum = 0.0

    def update_positions(self, pos, wallpos=None, h=None, image=None):
        from .pore_network import wall_point_positions
        net = self.net
        ng = net.n_grains
        if h is not None:
            self.h[:] = h
        pos = np.asarray(pos, dtype=np.float64)
        if pos.shape != (ng, 2):
            raise ValueError(f"pos shape {pos.shape}; expected ({ng}, 2) (one row per grain, m)")
        if image is not None:
            image = np.asarray(image, dtype=np.int64)
            vertex_positions_image(net.vgrain, pos, self.h, image, self.vpos)
        else:
            vertex_positions(net.vgrain, pos, self.vpos)
        if wallpos is not None:
            wall_point_positions(net.vwall, net.vwall_s, wallpos, self.vpos)

    def update_areas(self):
        net = self.net
        self.n_floor, self.n_inverted, self.raw_area_sum = pore_areas(
            net.tris, net.tshift, self.vpos, self.vrad, self.h, net.edge_wall, net.tri_nbr, net.th_tri, net.th_loc,
            self.v_floor, self.area, self.tri_area)

    def update_conductances(self, mu):
        net = self.net
        throat_geometry(net.tris, net.tshift, self.vpos, self.vrad, self.h, net.th_tri, net.th_loc, self.w0,
                        self.l_floor, self.aperture, self.length)
        conductances(self.aperture, self.length, float(mu), self.cond)

    def validity(self, tol):
        """(ok, n_inverted, worst Delaunay violation)."""
        net = self.net
        ninv, worst, _ = check_validity(net.tris, net.tshift, self.vpos, self.vrad, self.h, net.th_tri,
                                        net.th_loc, float(tol))
        return (ninv == 0 and worst <= tol), ninv, worst

    def centroids(self):
        """Pore centroids (Nt,2) in absolute coordinates (periodic: in the frame of each pore's vertex 0)."""
        net = self.net
        x0 = self.vpos[net.tris[:, 0]] + net.tshift[:, 0] @ self.h.T
        x1 = self.vpos[net.tris[:, 1]] + net.tshift[:, 1] @ self.h.T
        x2 = self.vpos[net.tris[:, 2]] + net.tshift[:, 2] @ self.h.T
        return (x0 + x1 + x2) / 3.0
