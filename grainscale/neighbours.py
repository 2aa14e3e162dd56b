"""Verlet neighbour list with a skin, built from a cell grid, robust to wide size ratios.

A pair (i, j) is listed when ``|x_j - x_i| < r_i + r_j + skin`` (minimum image in a periodic cell).  The list
is rebuilt only when a grain (or a wall, or the affine cell deformation) has moved by more than what the skin
allows: with every grain displaced by at most ``d_max`` since the build, no unlisted pair can touch while
``2 d_max < skin`` (Verlet 1967; Allen & Tildesley, "Computer simulation of liquids", 5.3).

Size ratios: binning by the largest diameter puts hundreds of small grains in one cell for a 10:1 ratio.  Here
the cell size follows the *median* diameter; each grain i scans only the cells within ``2 r_i + skin`` of it
and keeps the partners j that rank below it (``(r_j, j) < (r_i, i)``).  Every pair is then found exactly once,
from its larger grain, whose scan radius ``2 r_i + skin >= r_i + r_j + skin`` covers it; the total work is
proportional to the area the scans cover, so a few big grains cost little.

Pairs are stored as (a, b) with a < b, grouped by the grain that found them (spatially coherent), in int32.
Tangential (shear-spring) history and other per-pair state survives rebuilds: old pairs are keyed
``a * N + b`` and matched by binary search (``transfer_history``).
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, error_model="numpy")
def _bin(cell_of, ncell, cell_start, cell_items):
    """Counting sort of grains into cells: items of cell c are cell_items[cell_start[c]:cell_start[c+1]]."""
    cell_start[:] = 0
    for i in range(cell_of.shape[0]):
        cell_start[cell_of[i] + 1] += 1
    for c in range(ncell):
        cell_start[c + 1] += cell_start[c]
    fill = cell_start[:-1].copy()
    for i in range(cell_of.shape[0]):
        c = cell_of[i]
        cell_items[fill[c]] = i
        fill[c] += 1


@njit(cache=True, error_model="numpy")
def _scan_grain(i, pos, radius, skin, cell_of, nx, ny, cw0, cw1, periodic, h, hinv,
                cell_start, cell_items, out_a, out_b, start, fill):
    """Count (fill=False) or write (fill=True, from index start) the partners of grain i that rank below it."""
    ri = radius[i]
    xi = pos[i, 0]
    yi = pos[i, 1]
    R = 2.0 * ri + skin
    m0 = int(np.ceil(R / cw0))
    m1 = int(np.ceil(R / cw1))
    c = cell_of[i]
    cx = c % nx
    cy = c // nx
    if periodic:
        if 2 * m0 + 1 >= nx:
            lo0 = 0
            hi0 = nx - 1
        else:
            lo0 = cx - m0
            hi0 = cx + m0
        if 2 * m1 + 1 >= ny:
            lo1 = 0
            hi1 = ny - 1
        else:
            lo1 = cy - m1
            hi1 = cy + m1
    else:
        lo0 = max(cx - m0, 0)
        hi0 = min(cx + m0, nx - 1)
        lo1 = max(cy - m1, 0)
        hi1 = min(cy + m1, ny - 1)
    n = 0
    for gy in range(lo1, hi1 + 1):
        yy = gy % ny
        for gx in range(lo0, hi0 + 1):
            xx = gx % nx
            cc = yy * nx + xx
            for q in range(cell_start[cc], cell_start[cc + 1]):
                j = cell_items[q]
                rj = radius[j]
                if rj > ri or (rj == ri and j >= i):
                    continue
                dx = pos[j, 0] - xi
                dy = pos[j, 1] - yi
                if periodic:
                    s0 = hinv[0, 0] * dx + hinv[0, 1] * dy
                    s1 = hinv[1, 0] * dx + hinv[1, 1] * dy
                    s0 -= np.floor(s0 + 0.5)
                    s1 -= np.floor(s1 + 0.5)
                    dx = h[0, 0] * s0 + h[0, 1] * s1
                    dy = h[1, 0] * s0 + h[1, 1] * s1
                cut = ri + rj + skin
                if dx * dx + dy * dy < cut * cut:
                    if fill:
                        if j < i:
                            out_a[start + n] = j
                            out_b[start + n] = i
                        else:
                            out_a[start + n] = i
                            out_b[start + n] = j
                    n += 1
    return n


@njit(cache=True, error_model="numpy")
def _pairs_serial(pos, radius, skin, cell_of, nx, ny, cw0, cw1, periodic, h, hinv, cell_start, cell_items):
    N = pos.shape[0]
    counts = np.zeros(N + 1, dtype=np.int64)
    dummy = np.zeros(1, dtype=np.int32)
    for i in range(N):
        counts[i + 1] = _scan_grain(i, pos, radius, skin, cell_of, nx, ny, cw0, cw1, periodic, h, hinv,
                                    cell_start, cell_items, dummy, dummy, 0, False)
    for i in range(N):
        counts[i + 1] += counts[i]
    P = counts[N]
    a = np.empty(P, dtype=np.int32)
    b = np.empty(P, dtype=np.int32)
    for i in range(N):
        _scan_grain(i, pos, radius, skin, cell_of, nx, ny, cw0, cw1, periodic, h, hinv,
                    cell_start, cell_items, a, b, counts[i], True)
    return a, b


@njit(cache=True, parallel=True)
def _pairs_parallel(pos, radius, skin, cell_of, nx, ny, cw0, cw1, periodic, h, hinv, cell_start, cell_items):
    N = pos.shape[0]
    counts = np.zeros(N + 1, dtype=np.int64)
    dummy = np.zeros(1, dtype=np.int32)
    for i in prange(N):
        counts[i + 1] = _scan_grain(i, pos, radius, skin, cell_of, nx, ny, cw0, cw1, periodic, h, hinv,
                                    cell_start, cell_items, dummy, dummy, 0, False)
    for i in range(N):
        counts[i + 1] += counts[i]
    P = counts[N]
    a = np.empty(P, dtype=np.int32)
    b = np.empty(P, dtype=np.int32)
    for i in prange(N):
        _scan_grain(i, pos, radius, skin, cell_of, nx, ny, cw0, cw1, periodic, h, hinv,
                    cell_start, cell_items, a, b, counts[i], True)
    return a, b


@njit(cache=True, error_model="numpy")
def transfer_history(old_a, old_b, old_hist, new_a, new_b, N, new_hist):
    """Copy per-pair state rows of pairs present in both lists (keyed a*N+b); new pairs get zeros."""
    P0 = old_a.shape[0]
    keys = np.empty(P0, dtype=np.int64)
    for k in range(P0):
        keys[k] = np.int64(old_a[k]) * N + old_b[k]
    order = np.argsort(keys)
    sk = keys[order]
    nh = new_hist.shape[1]
    for k in range(new_a.shape[0]):
        key = np.int64(new_a[k]) * N + new_b[k]
        p = np.searchsorted(sk, key)
        if p < P0 and sk[p] == key:
            src = order[p]
            for c in range(nh):
                new_hist[k, c] = old_hist[src, c]
        else:
            for c in range(nh):
                new_hist[k, c] = 0.0


@njit(cache=True, error_model="numpy")
def grain_csr(a, b, N):
    """Per-grain list of its pairs for race-free gathering: entries 2k (grain is a) or 2k+1 (grain is b)."""
    off = np.zeros(N + 1, dtype=np.int64)
    for k in range(a.shape[0]):
        off[a[k] + 1] += 1
        off[b[k] + 1] += 1
    for i in range(N):
        off[i + 1] += off[i]
    fill = off[:-1].copy()
    ent = np.empty(2 * a.shape[0], dtype=np.int32)
    for k in range(a.shape[0]):
        ent[fill[a[k]]] = 2 * k
        fill[a[k]] += 1
        ent[fill[b[k]]] = 2 * k + 1
        fill[b[k]] += 1
    return off, ent


def build_pairs(pos, radius, skin, h=None, parallel=False):
    """Verlet pairs (a, b) int32 arrays for disks (pos, radius) with the given skin (m).

    ``h`` (2,2): periodic cell matrix (positions must be wrapped into it); None for an open domain/box.
    """
    N = len(radius)
    if N == 0:
        return np.zeros(0, np.int32), np.zeros(0, np.int32)
    rmed = float(np.median(radius))
    rmax = float(radius.max())
    c = 2.0 * rmed + skin
    periodic = h is not None
    if periodic:
        h = np.ascontiguousarray(h, dtype=np.float64)
        hinv = np.linalg.inv(h)
        A = abs(np.linalg.det(h))
        perp = np.array([A / np.linalg.norm(h[:, 1]), A / np.linalg.norm(h[:, 0])])
        if 2.0 * rmax + skin >= 0.5 * perp.min():
            raise ValueError(f"periodic cell too small: largest search radius 2*r_max+skin = "
                             f"{2 * rmax + skin:.3g} m must be < half the cell width {0.5 * perp.min():.3g} m")
        s = pos @ hinv.T
        s -= np.floor(s)
        nx = max(1, int(perp[0] / c))
        ny = max(1, int(perp[1] / c))
        while nx * ny > 4 * N + 16:
            nx = max(1, nx // 2)
            ny = max(1, ny // 2)
        cw0, cw1 = perp[0] / nx, perp[1] / ny
        cx = np.minimum((s[:, 0] * nx).astype(np.int64), nx - 1)
        cy = np.minimum((s[:, 1] * ny).astype(np.int64), ny - 1)
    else:
        h = np.eye(2)
        hinv = np.eye(2)
        lo = pos.min(axis=0)
        hi = pos.max(axis=0)
        ext = np.maximum(hi - lo, c)
        # cap the number of cells (a grain far away must not make the grid huge): coarser cells stay correct
        while (ext[0] / c) * (ext[1] / c) > 4 * N + 16:
            c *= 2.0
        nx = max(1, int(ext[0] / c))
        ny = max(1, int(ext[1] / c))
        cw0, cw1 = ext[0] / nx, ext[1] / ny
        cx = np.clip(((pos[:, 0] - lo[0]) / cw0).astype(np.int64), 0, nx - 1)
        cy = np.clip(((pos[:, 1] - lo[1]) / cw1).astype(np.int64), 0, ny - 1)
    cell_of = cy * nx + cx
    ncell = nx * ny
    cell_start = np.zeros(ncell + 1, dtype=np.int64)
    cell_items = np.zeros(N, dtype=np.int64)
    _bin(cell_of, ncell, cell_start, cell_items)
    fn = _pairs_parallel if parallel else _pairs_serial
    return fn(pos, radius, float(skin), cell_of, nx, ny, float(cw0), float(cw1), periodic, h, hinv,
              cell_start, cell_items)


def brute_force_pairs(pos, radius, skin, h=None):
    """O(N^2) reference for tests."""
    d = pos[None, :, :] - pos[:, None, :]
    if h is not None:
        hinv = np.linalg.inv(h)
        s = d @ hinv.T
        s -= np.round(s)
        d = s @ np.asarray(h).T
    dist = np.sqrt((d ** 2).sum(-1))
    cut = radius[:, None] + radius[None, :] + skin
    a, b = np.nonzero(np.triu(dist < cut, 1))
    return a.astype(np.int32), b.astype(np.int32)


def block_order(a, b, N, nblk):
    """Order pairs by grain block for ``contacts.forces_blocks_parallel``: block of a grain = i * nblk // N;
    pairs inside block t first (t = 0..nblk-1), then the straddling pairs.  Returns (order, boff) with
    boff of length nblk + 2."""
    ba = (a.astype(np.int64) * nblk) // max(N, 1)
    bb = (b.astype(np.int64) * nblk) // max(N, 1)
    blk = np.where(ba == bb, ba, nblk)
    order = np.argsort(blk, kind="stable")
    counts = np.bincount(blk, minlength=nblk + 1)
    boff = np.zeros(nblk + 2, dtype=np.int64)
    boff[1:] = np.cumsum(counts)
    return order, boff
