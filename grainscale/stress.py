"""Average (Love-Weber) stress of a granular sample, wall stresses, fabric and coordination.

Love-Weber (Love 1927; Weber 1966; Christoffersen, Mehrabadi & Nemat-Nasser 1981), compression positive:

    sigma_ij = -(1/A) sum_p sum_{c in p} (x^c - x^p)_i f^c_j

For a grain-grain contact the two terms combine into ``(1/A) l_i f_j`` with the branch ``l = x_b - x_a`` and
``f`` the force on b; for a grain-wall contact the contact point is taken on the wall line.  With every grain
in equilibrium the sum equals the boundary (wall) stress exactly (the internal contact terms cancel and the
wall terms give ``F_wall / L_wall``), so in a static packing Love-Weber and the wall stress agree to the
unbalanced-force level.  In a periodic cell A = det h and only the pair sum appears.
"""
from __future__ import annotations

import numpy as np

from . import contacts as C
from .state import PeriodicCell, Walls


def love_weber(sim) -> np.ndarray:
    """(2,2) average stress (Pa, compression positive) of the grains of ``sim`` from its contacts."""
    g = sim.grains
    if not sim._forces_valid:
        sim._compute_forces()
    h = sim.boundary.h if isinstance(sim.boundary, PeriodicCell) else None
    d, n, fb = C.contact_vectors(g.pos, g.radius, sim.a, sim.b, sim.hist, sim.fn, h)
    s = d.T @ fb          # sum_c l_i f_j
    if isinstance(sim.boundary, Walls):
        wl = sim.boundary
        A = wl.area
        s = s + _wall_terms(sim)
    elif isinstance(sim.boundary, PeriodicCell):
        A = sim.boundary.area
    else:
        lo = (g.pos - g.radius[:, None]).min(0)
        hi = (g.pos + g.radius[:, None]).max(0)
        A = float(np.prod(hi - lo))
    return s / A


def _wall_terms(sim) -> np.ndarray:
    g = sim.grains
    wl = sim.boundary
    cand = sim._cand
    s = np.zeros((2, 2))
    if len(cand) == 0:
        return s
    x = g.pos[cand]
    r = g.radius[cand]
    kw = sim._kw
    for w in range(4):
        ax = 0 if w < 2 else 1
        sgn = 1.0 if w in (0, 2) else -1.0
        gap = sgn * (x[:, ax] - wl.pos[w])
        ov = r - gap
        sel = ov > 0
        if not sel.any():
            continue
        f = kw * ov[sel]   # elastic part (the dashpot part vanishes in a static packing)
        # -(x_c - x_p)_ax * f_ax with x_c - x_p = -sgn*gap e_ax and f_ax = sgn*f
        s[ax, ax] += float((gap[sel] * f).sum())
    return s


def wall_stress(walls: Walls) -> np.ndarray:
    """(2,2) diagonal stress from the walls (Pa, compression positive): mean of opposite walls."""
    s = walls.stress()
    return np.diag([0.5 * (s[0] + s[1]), 0.5 * (s[2] + s[3])])


def coordination_number(sim) -> float:
    """Mean number of grain-grain contacts per grain (2 Nc / N)."""
    return 2.0 * sim.n_contacts / max(sim.grains.n, 1)


def fabric_tensor(sim) -> np.ndarray:
    """Satake fabric tensor (1/Nc) sum n_i n_j over touching contacts."""
    cl = sim.contacts()
    if len(cl.i) == 0:
        return np.zeros((2, 2))
    return cl.normal.T @ cl.normal / len(cl.i)


def porosity(sim) -> float:
    """Void fraction of the box/cell (2D: disk areas over the domain area)."""
    g = sim.grains
    if isinstance(sim.boundary, Walls):
        A = sim.boundary.area
    elif isinstance(sim.boundary, PeriodicCell):
        A = sim.boundary.area
    else:
        lo = (g.pos - g.radius[:, None]).min(0)
        hi = (g.pos + g.radius[:, None]).max(0)
        A = float(np.prod(hi - lo))
    return 1.0 - float(np.pi * (g.radius ** 2).sum()) / A


def void_ratio(sim) -> float:
    phi = porosity(sim)
    return phi / (1.0 - phi)
