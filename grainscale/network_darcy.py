"""Steady Darcy flow through a pore network between two walls: the permeability measurement of a packing.

Pores touching the inlet wall are held at p = 1 Pa, pores touching the outlet wall at p = 0, every other boundary
is sealed; the throat conductances ``C`` (m^2/(Pa s) per m, ``grainscale.pore_geometry``) give the network
Laplacian ``L``, and the free pores solve ``L_ff p_f = -L_fb p_b``.  The inflow ``Q = sum_inlet (L p)_i`` and the
area-weighted centroid positions of the two sets of boundary pores along the flow axis give the effective length
``L_eff = x_out - x_in``, so that ``k = Q mu L_eff / (dp W)`` for a cross-section W (Darcy's law, dp = 1 Pa).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["wall_to_wall_flow"]


def wall_to_wall_flow(net, geo, inlet: int, outlet: int, axis: int) -> tuple[float, float, float]:
    """``(Q, x_in, x_out)`` of the unit pressure drop from wall ``inlet`` to wall ``outlet`` (wall indices of
    ``net.wall_pores``: 0 x_min, 1 x_max, 2 y_min / bottom, 3 y_max / top); Q in m^2/s per unit viscosity
    conductance, x_in / x_out (m) the boundary pores' centroid layers along ``axis`` (module docstring)."""
    a = np.zeros(net.n_pores, bool)
    b = np.zeros(net.n_pores, bool)
    a[net.wall_pores(inlet)] = True
    b[net.wall_pores(outlet)] = True
    b &= ~a
    i, j = net.th_tri[:, 0], net.th_tri[:, 1]
    C = geo.cond
    n = net.n_pores
    Lap = sp.coo_matrix((np.r_[-C, -C, C, C], (np.r_[i, j, i, j], np.r_[j, i, i, j])), shape=(n, n)).tocsr()
    fixed = a | b
    p = np.where(a, 1.0, 0.0)
    free = ~fixed
    p[free] = spla.spsolve(Lap[free][:, free].tocsc(), -Lap[free][:, fixed] @ p[fixed])
    Q = float((Lap @ p)[a].sum())
    c = geo.centroids()[:, axis]
    return Q, float(np.average(c[a], weights=geo.area[a])), float(np.average(c[b], weights=geo.area[b]))
