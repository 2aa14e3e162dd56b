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
Tangential (shear-spring) history and other per-pair state survives rebuilds: old pairs are grouped by grain
``a`` (counting sort) and each new pair finds its old row among those of its grain (``transfer_history``, and
``transfer_history_parallel`` for the parallel path: the same result).  For the parallel block kernels the
pairs come in grain-block order directly from the parallel search (``build_pairs_blocks``, the same list as
``build_pairs`` + ``block_order``).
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
                cell_start, cell_items, out_a, out_b, start, fill, nblk, start_st):
    """Count (fill=False) or write (fill=True) the partners of grain i that rank below it.

    nblk = 0: every pair goes to the one output stream from index ``start``; returns (count, 0).
    nblk > 0 (grain blocks, block of grain g = g * nblk // N): pairs whose partner lies in grain i's block go
    from index ``start``, pairs straddling two blocks from ``start_st``; returns (interior count, straddling
    count).  Within each stream the pairs keep the scan order, so the output is that of the plain scan
    followed by a stable sort on the block label (``block_order``)."""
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
    N = pos.shape[0]
    bi = (np.int64(i) * nblk) // N if nblk > 0 else 0
    n = 0
    nst = 0
    for gy in range(lo1, hi1 + 1):
        yy = gy % ny
        for gx in range(lo0, hi0 + 1):
            xx = gx % nx
            cc = yy * nx + xx
            for q in range(cell_start[cc], cell_start[cc + 1]):
                j = cell_items[np.uint64(q)]
                ju = np.uint64(j)      # unsigned index: no negative-index test per access (contacts._fast_range)
                rj = radius[ju]
                if rj > ri or (rj == ri and j >= i):
                    continue
                dx = pos[ju, 0] - xi
                dy = pos[ju, 1] - yi
                if periodic:
                    s0 = hinv[0, 0] * dx + hinv[0, 1] * dy
                    s1 = hinv[1, 0] * dx + hinv[1, 1] * dy
                    s0 -= np.floor(s0 + 0.5)
                    s1 -= np.floor(s1 + 0.5)
                    dx = h[0, 0] * s0 + h[0, 1] * s1
                    dy = h[1, 0] * s0 + h[1, 1] * s1
                cut = ri + rj + skin
                if dx * dx + dy * dy < cut * cut:
                    inside = nblk == 0 or (np.int64(j) * nblk) // N == bi
                    if fill:
                        w = start + n if inside else start_st + nst
                        if j < i:
                            out_a[w] = j
                            out_b[w] = i
                        else:
                            out_a[w] = i
                            out_b[w] = j
                    if inside:
                        n += 1
                    else:
                        nst += 1
    return n, nst


@njit(cache=True, error_model="numpy")
def _pairs_serial(pos, radius, skin, cell_of, nx, ny, cw0, cw1, periodic, h, hinv, cell_start, cell_items):
    N = pos.shape[0]
    counts = np.zeros(N + 1, dtype=np.int64)
    dummy = np.zeros(1, dtype=np.int32)
    for i in range(N):
        counts[i + 1] = _scan_grain(i, pos, radius, skin, cell_of, nx, ny, cw0, cw1, periodic, h, hinv,
                                    cell_start, cell_items, dummy, dummy, 0, False, 0, 0)[0]
    for i in range(N):
        counts[i + 1] += counts[i]
    P = counts[N]
    a = np.empty(P, dtype=np.int32)
    b = np.empty(P, dtype=np.int32)
    for i in range(N):
        _scan_grain(i, pos, radius, skin, cell_of, nx, ny, cw0, cw1, periodic, h, hinv,
                    cell_start, cell_items, a, b, counts[i], True, 0, 0)
    return a, b


@njit(cache=True, parallel=True, error_model="numpy")
def _pairs_parallel(pos, radius, skin, cell_of, nx, ny, cw0, cw1, periodic, h, hinv, cell_start, cell_items):
    N = pos.shape[0]
    counts = np.zeros(N + 1, dtype=np.int64)
    dummy = np.zeros(1, dtype=np.int32)
    for i in prange(N):
        counts[i + 1] = _scan_grain(i, pos, radius, skin, cell_of, nx, ny, cw0, cw1, periodic, h, hinv,
                                    cell_start, cell_items, dummy, dummy, 0, False, 0, 0)[0]
    for i in range(N):
        counts[i + 1] += counts[i]
    P = counts[N]
    a = np.empty(P, dtype=np.int32)
    b = np.empty(P, dtype=np.int32)
    for i in prange(N):
        _scan_grain(i, pos, radius, skin, cell_of, nx, ny, cw0, cw1, periodic, h, hinv,
                    cell_start, cell_items, a, b, counts[i], True, 0, 0)
    return a, b


@njit(cache=True, parallel=True, error_model="numpy")
def _pairs_blocks_parallel(pos, radius, skin, cell_of, nx, ny, cw0, cw1, periodic, h, hinv, cell_start, cell_items,
                           nblk):
    """``_pairs_parallel`` with the pairs already in grain-block order (``block_order``): the pairs found by
    grain i inside its block are counted apart from those straddling two blocks, and both streams are laid
    out by prefix sums over i.  Blocks are contiguous in i, so the interior pairs of block t are one
    contiguous range.  Returns (a, b, boff) with boff of length nblk + 2, equal to
    ``build_pairs`` + ``block_order`` + reindexing, without the sort."""
    N = pos.shape[0]
    cin = np.zeros(N + 1, dtype=np.int64)
    cst = np.zeros(N + 1, dtype=np.int64)
    dummy = np.zeros(1, dtype=np.int32)
    for i in prange(N):
        n_in, n_st = _scan_grain(i, pos, radius, skin, cell_of, nx, ny, cw0, cw1, periodic, h, hinv,
                                 cell_start, cell_items, dummy, dummy, 0, False, nblk, 0)
        cin[i + 1] = n_in
        cst[i + 1] = n_st
    for i in range(N):
        cin[i + 1] += cin[i]
        cst[i + 1] += cst[i]
    P_in = cin[N]
    P = P_in + cst[N]
    a = np.empty(P, dtype=np.int32)
    b = np.empty(P, dtype=np.int32)
    for i in prange(N):
        _scan_grain(i, pos, radius, skin, cell_of, nx, ny, cw0, cw1, periodic, h, hinv,
                    cell_start, cell_items, a, b, cin[i], True, nblk, P_in + cst[i])
    boff = np.empty(nblk + 2, dtype=np.int64)
    for t in range(nblk):
        boff[t] = cin[(t * N + nblk - 1) // nblk]     # first grain of block t: ceil(t N / nblk)
    boff[nblk] = P_in
    boff[nblk + 1] = P
    return a, b, boff


@njit(cache=True, error_model="numpy")
def _old_by_grain(old_a, N):
    """Old pairs grouped by their first grain a (counting sort): pairs of grain g are
    ord_[off[g]:off[g+1]]."""
    off = np.zeros(N + 1, dtype=np.int64)
    for k in range(old_a.shape[0]):
        off[old_a[k] + 1] += 1
    for g in range(N):
        off[g + 1] += off[g]
    fill = off[:-1].copy()
    ord_ = np.empty(old_a.shape[0], dtype=np.int64)
    for k in range(old_a.shape[0]):
        g = old_a[k]
        ord_[fill[g]] = k
        fill[g] += 1
    return off, ord_


@njit(cache=True, inline="always", error_model="numpy")
def _transfer_one(k, old_b, old_hist, off, ord_, new_a, new_b, new_hist):
    g = new_a[k]
    j = new_b[k]
    nh = new_hist.shape[1]
    for q in range(off[g], off[g + 1]):
        src = ord_[q]
        if old_b[src] == j:
            for c in range(nh):
                new_hist[k, c] = old_hist[src, c]
            return
    for c in range(nh):
        new_hist[k, c] = 0.0


@njit(cache=True, error_model="numpy")
def transfer_history(old_a, old_b, old_hist, new_a, new_b, N, new_hist):
    """Copy per-pair state rows of pairs present in both lists (the pair (a, b), a < b); new pairs get zeros.

    Old pairs are grouped by grain a (counting sort, O(P + N)); each new pair looks among the few old pairs of
    its grain a for its b.  Pairs are unique, so the result does not depend on the order of either list."""
    off, ord_ = _old_by_grain(old_a, N)
    for k in range(new_a.shape[0]):
        _transfer_one(k, old_b, old_hist, off, ord_, new_a, new_b, new_hist)


@njit(cache=True, parallel=True, error_model="numpy")
def transfer_history_parallel(old_a, old_b, old_hist, new_a, new_b, N, new_hist):
    """``transfer_history`` with the lookups of the new pairs in parallel (each writes only its own row: the
    same result as the serial function, whatever the thread count)."""
    off, ord_ = _old_by_grain(old_a, N)
    for k in prange(new_a.shape[0]):
        _transfer_one(k, old_b, old_hist, off, ord_, new_a, new_b, new_hist)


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


def _grid(pos, radius, skin, h):
    """Cell grid for the pair search: (cell_of, nx, ny, cw0, cw1, periodic, h, hinv, cell_start, cell_items)."""
    N = len(radius)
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
    return cell_of, nx, ny, float(cw0), float(cw1), periodic, h, hinv, cell_start, cell_items


def build_pairs(pos, radius, skin, h=None, parallel=False):
    """Verlet pairs (a, b) int32 arrays for disks (pos, radius) with the given skin (m).

    ``h`` (2,2): periodic cell matrix (positions must be wrapped into it); None for an open domain/box.
    """
    if len(radius) == 0:
        return np.zeros(0, np.int32), np.zeros(0, np.int32)
    cell_of, nx, ny, cw0, cw1, periodic, h, hinv, cell_start, cell_items = _grid(pos, radius, skin, h)
    fn = _pairs_parallel if parallel else _pairs_serial
    return fn(pos, radius, float(skin), cell_of, nx, ny, cw0, cw1, periodic, h, hinv, cell_start, cell_items)


def build_pairs_blocks(pos, radius, skin, nblk, h=None):
    """Verlet pairs in grain-block order for the parallel block kernels, built in parallel: (a, b, boff),
    identical to ``build_pairs`` followed by ``block_order`` and reindexing (a test checks it)."""
    N = len(radius)
    if N == 0:
        boff = np.zeros(nblk + 2, dtype=np.int64)
        return np.zeros(0, np.int32), np.zeros(0, np.int32), boff
    cell_of, nx, ny, cw0, cw1, periodic, h, hinv, cell_start, cell_items = _grid(pos, radius, skin, h)
    return _pairs_blocks_parallel(pos, radius, float(skin), cell_of, nx, ny, cw0, cw1, periodic, h, hinv,
                                  cell_start, cell_items, int(nblk))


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
