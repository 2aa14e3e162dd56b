"""Seeded square (2D) and cubic (3D) lattice networks, conventional or periodic.

Pores sit on a regular grid of spacing ``a``; throats join nearest neighbours.  Throat sizes (aperture in 2D,
radius in 3D) are drawn independently from a seeded distribution, in a fixed order (axis by axis, pores in C
order), so a given ``(shape, seed, distribution)`` always gives the same network:

* ``"uniform"``:   ``w ~ U(size_min, size_max)``
* ``"lognormal"``: ``ln w ~ N(ln size_median, sigma)``, clipped to ``[size_min, size_max]`` when given.

Pore volume (area in 2D): a cube (square) of side ``min(2 * max adjacent throat size, a)`` -- pores at least
as wide as their largest throat, as in the cubic networks OpenPNM benchmarks use.

Conventional networks: open faces; inlet = the pores of the face ``x = 0``, outlet = the face ``x = max``.
Periodic networks (``periodic=True``): every axis wraps; the throats across the cell carry ``throat_shift``
(+1 along their axis); inlet and outlet are empty (gas comes from "infinity" and the wetting phase leaves only
while its cluster wraps -- the infinite-acting network of Behseresht, Bryant & Sepehrnoori 2009).
Periodic axes need at least 2 pores (2 pores along an axis give two parallel throats with shifts 0 and 1, a
cycle that wraps).
"""
from __future__ import annotations

import numpy as np

from .network import Network

__all__ = ["lattice_network", "throat_sizes"]


def throat_sizes(n, rng, distribution="uniform", size_min=1e-5, size_max=5e-5, size_median=None, sigma=0.5):
    """Draw ``n`` throat sizes (m) from the named distribution (see module docstring)."""
    if distribution == "uniform":
        if not 0 < size_min < size_max:
            raise ValueError(f"size_min, size_max = {size_min!r}, {size_max!r}: expected 0 < size_min < size_max (m)")
        return rng.uniform(size_min, size_max, n)
    if distribution == "lognormal":
        med = size_median if size_median is not None else np.sqrt(size_min * size_max)
        if not med > 0 or not sigma > 0:
            raise ValueError(f"size_median, sigma = {med!r}, {sigma!r}: expected > 0 (m, -)")
        w = np.exp(rng.normal(np.log(med), sigma, n))
        lo = size_min if size_min is not None else 0.0
        hi = size_max if size_max is not None else np.inf
        return np.clip(w, lo, hi)
    raise ValueError(f"distribution = {distribution!r}: expected 'uniform' or 'lognormal'")


def lattice_network(shape, spacing=1e-4, seed=0, distribution="uniform", size_min=1e-5, size_max=5e-5,
                    size_median=None, sigma=0.5, periodic=False) -> Network:
    """Square (``len(shape) == 2``) or cubic (3) lattice network; see the module docstring.

    ``shape``: pores per axis; ``spacing``: pore spacing (m); ``seed``: numpy ``default_rng`` seed.
    """
    shape = tuple(int(s) for s in shape)
    d = len(shape)
    if d not in (2, 3):
        raise ValueError(f"shape = {shape!r}: expected 2 or 3 pore counts")
    if min(shape) < (2 if periodic else 1):
        raise ValueError(f"shape = {shape!r}: expected >= {2 if periodic else 1} pores per axis")
    if not spacing > 0:
        raise ValueError(f"spacing = {spacing!r}: expected > 0 m")
    npr = int(np.prod(shape))
    idx = np.arange(npr, dtype=np.int64).reshape(shape)
    conns, shifts = [], []
    for ax in range(d):
        if periodic:
            a = idx.reshape(-1)
            b = np.roll(idx, -1, axis=ax).reshape(-1)
            s = np.zeros((npr, d), dtype=np.int8)
            last = np.zeros(shape, dtype=bool)
            sl = [slice(None)] * d
            sl[ax] = -1
            last[tuple(sl)] = True
            s[last.reshape(-1), ax] = 1
        else:
            sa = [slice(None)] * d
            sb = [slice(None)] * d
            sa[ax] = slice(0, -1)
            sb[ax] = slice(1, None)
            a = idx[tuple(sa)].reshape(-1)
            b = idx[tuple(sb)].reshape(-1)
            s = None
        conns.append(np.stack([a, b], axis=1))
        shifts.append(s)
    conns = np.concatenate(conns).astype(np.int64)
    nt = conns.shape[0]
    rng = np.random.default_rng(seed)
    size = throat_sizes(nt, rng, distribution, size_min, size_max, size_median, sigma)
    grid = np.stack(np.unravel_index(np.arange(npr), shape), axis=1).astype(np.float64)
    coords = (grid + 0.5) * spacing
    big = np.zeros(npr)
    np.maximum.at(big, conns[:, 0], size)
    np.maximum.at(big, conns[:, 1], size)
    side = np.minimum(2.0 * big, spacing)
    vol = side ** d
    if periodic:
        inlet = np.zeros(npr, dtype=bool)
        outlet = np.zeros(npr, dtype=bool)
        shift = np.concatenate(shifts).astype(np.int64)
        cell = np.asarray(shape, dtype=np.float64) * spacing
    else:
        inlet = (grid[:, 0] == 0)
        outlet = (grid[:, 0] == shape[0] - 1)
        shift = None
        cell = None
    return Network(pore_coords=coords, pore_volume=vol, throat_conns=conns, throat_size=size,
                   throat_length=np.full(nt, spacing), inlet=inlet, outlet=outlet, throat_shift=shift,
                   cell=cell, dim=d).validate()
