"""Pore-pressure forces on grains and walls (numba kernels).

A pore at pressure p pushes on the arc of each of its grains that lies inside it (EQUATIONS.md, "Fluid forces"):
``F = -p ∫_arc n ds``.  For the arc of a disk of radius r from direction e1 to direction e2 (CCW),
``∫ n ds = r (sin a2 - sin a1, cos a1 - cos a2) = -rot90(c)`` with the chord ``c = r (e2 - e1)`` and
``rot90(x, y) = (-y, x)``; hence ``F = p rot90(c)``: p times the chord, rotated.  Around an interior grain the
chords of its pores form a closed polygon (consecutive pores share the edge direction, computed bit-identically),
so a uniform pressure gives zero net force to rounding.  Pressure acts on the centre line, so no torque.

Walls: a pore with an edge on a wall pushes on it with ``p * l_wet`` along the wall's outward normal.  By
default (point contacts, Terzaghi's convention, the same as the chord rule between overlapping grains, whose
lens is not excluded) ``l_wet`` is the whole edge: a uniform pressure loads every wall with exactly p times its
length and puts no net force on any grain, so the effective (contact) stress is unchanged (alpha = 1).  With
``dry_walls=True`` the wall segment inside a grain that overlaps the wall is dry: the wall gets ``p (l - l_dry)``
and that grain's force excludes the dry arc (it is pushed towards the wall by ``p * dry chord`` and passes it on
through the contact); the total wall load is again p times its length, but part of it goes through contacts.

Throats (``pressure_forces(..., vwall=net.vwall)``): the chords and the fluid segments of a pore's edges close
its contour, so what the chord rule leaves out is the pressure on the fluid segments; across a throat it is the
pressure drop times the gap, which the fluid passes to the throat's two grains by viscous shear (Catalano et al.
2014, the throat force F^v), half to each.  With it the fluid's forces on grains and walls sum to zero for any
pressure field (the fluid carries no net force), so a pressure gradient pushes the skeleton with the whole
seepage force; without it the part gap / L of every pressure drop never reaches the skeleton.

References: seed quarterly report (Subtask 4.1); Catalano, Chareyre & Barthelemy 2014; EQUATIONS.md.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from .pore_geometry import beyond_line, tri_local

__all__ = ["pressure_forces"]


@numba.njit(cache=True)
def pressure_forces(tris, tshift, vpos, vrad, vgrain, h, edge_wall, p, grain_force, wall_force, dry_walls=False,
                    vwall=None):
    """Add the pressure forces of pores (pressures ``p``, Pa) into ``grain_force`` (N,2) and ``wall_force``
    (4,2) (N/m).  ``vgrain[v]`` is the grain index of vertex v (-1 for wall points).  ``dry_walls``: exclude
    the wall segment under a grain that overlaps the wall (see the module docstring); default False, the
    point-contact convention that the grain-grain chord rule also follows (lenses are not excluded either).
    ``vwall`` (the network's wall id of each vertex): also add the viscous shear of the throats (module
    docstring), a wall point passing its half to its wall; None: the chord rule alone."""
    nt = tris.shape[0]
    # forces gathered per vertex first (vertices are numbered along the pores' Hilbert curve, grains are not) and
    # passed to grains and walls in one pass at the end: local adds instead of three scattered ones per pore
    vf = np.zeros((vgrain.shape[0], 2))
    for t in range(nt):
        pt = p[t]
        x1, y1, x2, y2 = tri_local(t, tris, tshift, vpos, h)
        px = (0.0, x1, x2)
        py = (0.0, y1, y2)
        # the three edges k -> k+1 and their lengths, once per pore: a corner's two edges are edge k and the
        # reverse of edge k+2 (bit for bit what px[k2] - px[k] gives: IEEE subtraction is antisymmetric)
        dx0 = x1
        dy0 = y1
        dx1 = x2 - x1
        dy1 = y2 - y1
        dx2 = 0.0 - x2
        dy2 = 0.0 - y2
        dxs = (dx0, dx1, dx2)
        dys = (dy0, dy1, dy2)
        ls = (math.sqrt(dx0 * dx0 + dy0 * dy0), math.sqrt(dx1 * dx1 + dy1 * dy1), math.sqrt(dx2 * dx2 + dy2 * dy2))
        for k in range(3):
            k1 = (k + 1) % 3
            k2 = (k + 2) % 3
            v = tris[t, k]
            r = vrad[v]
            e1x = dxs[k]
            e1y = dys[k]
            e2x = -dxs[k2]
            e2y = -dys[k2]
            l1 = ls[k]
            l2 = ls[k2]
            w = edge_wall[t, k]
            dry = 0.0
            fx = 0.0
            fy = 0.0
            if r > 0.0:
                cx = r * (e2x / l2 - e1x / l1)
                cy = r * (e2y / l2 - e1y / l1)
                if w >= 0 and dry_walls:
                    a, u1, u2, nx, ny, hd = beyond_line(e1x, e1y, e2x, e2y, r)
                    if u2 > u1:
                        # dry chord r (e(u2) - e(u1)), e(u) = cos u n + sin u rot90(n)
                        c2 = math.cos(u2)
                        s2 = math.sin(u2)
                        c1 = math.cos(u1)
                        s1 = math.sin(u1)
                        dxc = r * ((c2 - c1) * nx - (s2 - s1) * ny)
                        dyc = r * ((c2 - c1) * ny + (s2 - s1) * nx)
                        cx -= dxc
                        cy -= dyc
                        # wetted wall length lost: the wall segment inside the disk, h (tan u2 - tan u1)
                        dry = hd * (math.tan(u2) - math.tan(u1))
                fx = -pt * cy
                fy = pt * cx
            if vwall is not None:
                # throat shear: this vertex's half of the fluid segments of its two edges in the pore (if they
                # are interior), p rot90(seg) / 2 with seg = -gap e1 / l1 on edge k-k1 and gap e2 / l2 on edge
                # k-k2 as the contour runs, gap = l - r - r_other (signed)
                if edge_wall[t, k2] < 0:
                    s1 = 0.5 * pt * (l1 - r - vrad[tris[t, k1]]) / l1
                    fx += s1 * e1y
                    fy -= s1 * e1x
                if edge_wall[t, k1] < 0:
                    s2 = 0.5 * pt * (l2 - r - vrad[tris[t, k2]]) / l2
                    fx -= s2 * e2y
                    fy += s2 * e2x
            vf[v, 0] += fx
            vf[v, 1] += fy
            if w >= 0:
                dx = e2x - e1x
                dy = e2y - e1y
                L = math.sqrt(dx * dx + dy * dy)
                lw = L - dry
                # outward normal of the domain at this edge (CCW triangle): (dy, -dx) / L
                wall_force[w, 0] += pt * lw * dy / L
                wall_force[w, 1] += pt * lw * (-dx) / L
    for v in range(vgrain.shape[0]):
        g = vgrain[v]
        if g >= 0:
            grain_force[g, 0] += vf[v, 0]
            grain_force[g, 1] += vf[v, 1]
        elif vwall is not None:
            wall_force[vwall[v], 0] += vf[v, 0]
            wall_force[vwall[v], 1] += vf[v, 1]


@numba.njit(cache=True)
def fluid_stiffness(tris, tshift, vpos, vrad, vgrain, h, area, th_tri, cond, kf, dt, k_out):
    """Per-grain stiffness of the fluid coupling (N/m per m), ``k_i = sum_t |c_it|^2 / (V_t/Kf + dt sum_j C_tj)``:
    moving grain i by u changes pore t by ``-rot90(c_it).u`` and its pressure by that over the pore's
    implicit storage-plus-drainage coefficient, which pushes back with ``p rot90(c_it)``.  The explicit DEM step
    must resolve it: ``dt < 2 sqrt(m_i / k_i)`` (use a safety factor)."""
    nt = tris.shape[0]
    csum = np.zeros(nt)
    for i in range(th_tri.shape[0]):
        csum[th_tri[i, 0]] += cond[i]
        csum[th_tri[i, 1]] += cond[i]
    k_out[:] = 0.0
    for t in range(nt):
        S = area[t] / kf + dt * csum[t]
        x1, y1, x2, y2 = tri_local(t, tris, tshift, vpos, h)
        px = (0.0, x1, x2)
        py = (0.0, y1, y2)
        for k in range(3):
            v = tris[t, k]
            r = vrad[v]
            g = vgrain[v]
            if r <= 0.0 or g < 0:
                continue
            k1 = (k + 1) % 3
            k2 = (k + 2) % 3
            e1x = px[k1] - px[k]
            e1y = py[k1] - py[k]
            e2x = px[k2] - px[k]
            e2y = py[k2] - py[k]
            l1 = math.sqrt(e1x * e1x + e1y * e1y)
            l2 = math.sqrt(e2x * e2x + e2y * e2y)
            cx = r * (e2x / l2 - e1x / l1)
            cy = r * (e2y / l2 - e1y / l1)
            k_out[g] += (cx * cx + cy * cy) / S

