"""Export of a pore network built from a packing (``grainscale.pore_network``) to the generic drainage
``grainscale.drainage.network.Network`` (pores with volumes, throats with sizes and lengths, inlet/outlet
pores, periodic image offsets).

Pore volume = pore area per unit thickness (2D); throat size = aperture ``w`` (2D slit: Young-Laplace entry
pressure ``2 gamma cos(theta) / w``, EQUATIONS.md "Two fluids"); throat length = distance between pore
centroids.  Periodic networks carry ``throat_shift`` (Nt, 2): the cell images crossed from pore 0 to pore 1.
"""
from __future__ import annotations

import numpy as np

__all__ = ["to_drainage_network"]

_WALLS = {"x_min": 0, "x_max": 1, "y_min": 2, "y_max": 3}


def to_drainage_network(net, geo, inlet="x_min", outlet="x_max"):
    """``Network`` from a ``PoreNetwork`` and its current ``PoreGeometry`` (call ``geo.update_areas()`` and
    ``geo.update_conductances(mu)`` first).  ``inlet`` / ``outlet``: a wall name (walled box) whose pores are
    flagged, a boolean mask (Np,), or None.  In a periodic cell pass masks or None (infinite-acting)."""
    from .drainage.network import Network   # lazy: the drainage package may be absent

    n = net.n_pores

    def mask(spec):
        if spec is None:
            return np.zeros(n, dtype=bool)
        if isinstance(spec, str):
            if spec not in _WALLS:
                raise ValueError(f"inlet/outlet = {spec!r}; expected one of {tuple(_WALLS)}, a mask or None")
            if net.periodic:
                raise ValueError(f"inlet/outlet = {spec!r}: a periodic network has no walls; pass a mask or None")
            m = np.zeros(n, dtype=bool)
            m[net.wall_pores(_WALLS[spec])] = True
            return m
        m = np.asarray(spec, dtype=bool)
        if m.shape != (n,):
            raise ValueError(f"inlet/outlet mask shape {m.shape}; expected ({n},)")
        return m

    c = geo.centroids()
    if net.periodic:
        # fold centroids into the base cell
        hinv = np.linalg.inv(geo.h)
        f = c @ hinv.T
        c = (f - np.floor(f)) @ geo.h.T
        # pore-centroid images: throat_shift from the shared vertex images, corrected by the folding
        fl = np.floor(geo.centroids() @ hinv.T).astype(np.int64)
        t0, t1 = net.th_tri[:, 0], net.th_tri[:, 1]
        shift = net.th_shift + fl[t1] - fl[t0]
    else:
        shift = None
    netw = Network(pore_coords=c, pore_volume=geo.area.copy(), throat_conns=net.th_tri.astype(np.int64).copy(),
                   throat_size=geo.aperture.copy(), throat_length=geo.length.copy(), inlet=mask(inlet),
                   outlet=mask(outlet), throat_shift=shift,
                   cell=None if not net.periodic else np.array([geo.h[0, 0], geo.h[1, 1]]), dim=2)
    return netw.validate()
