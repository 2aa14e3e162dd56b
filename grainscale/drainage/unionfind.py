"""Union-find (disjoint sets) kernels for trapping and access, with periodic wrap detection.

Plain union-find: union by size with path compression, amortised O(alpha(N)) per operation (Tarjan 1975).

Wrap detection on a periodic network: every node ``i`` stores ``off[i]``, the integer vector of periodic
cells between the image of ``i`` and the image of its parent; the offset of a node relative to its root is the
sum along its path (kept by path compression).  Joining ``u`` and ``v`` through a throat that takes ``u``'s
image to ``v``'s image shifted by ``s`` cells:

* different roots: link them, with ``off[root_v] = ou + s - ov`` (``ou``, ``ov``: offsets to the roots);
* same root: the throat closes a cycle with net shift ``ou + s - ov``; a nonzero net shift means the cluster
  reaches its own periodic image, i.e. it is infinite in the unfolded network -- it *wraps* (percolates).

Each root carries a ``flag`` (connected to the outlet / inlet, or wrapping); flags are OR-ed on union.
Members of every set are also kept on a circular linked list (``nxt``) so that when a set first gets its flag
its members can be visited once (each node is visited once over a whole sweep): this is how an event value
(pressure or time) is stamped on every pore of a cluster when it becomes connected.

Also here: the backward (reverse-time) sweep shared by IP and stepped drainage, in a CSR variant
(:func:`backward_sweep`) and the bucketed one the algorithms use (:func:`backward_sweep_buckets`, each throat
read once and sequentially; same result); a stable argsort; and a 64-ary hierarchical bitset priority queue over
integer keys (throat ranks) with de Bruijn count-trailing-zeros (Leiserson, Prokop & Randall 1998).

All kernels are ``numba.njit(cache=True)`` and work on arrays they are given.
"""
from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def find_plain(parent, i):
    r = i
    while parent[r] != r:
        r = parent[r]
    while parent[i] != r:
        nx = parent[i]
        parent[i] = r
        i = nx
    return r


@numba.njit(cache=True)
def find_offset(parent, off, i, acc):
    """Root of ``i``; ``acc`` (d,) receives the offset of ``i`` relative to the root.  Compresses the path."""
    d = off.shape[1]
    r = i
    for k in range(d):
        acc[k] = 0
    while parent[r] != r:
        for k in range(d):
            acc[k] += off[r, k]
        r = parent[r]
    # second pass: point every node of the path at the root, with its own offset to the root
    x = i
    cur0 = acc.copy()
    while parent[x] != r and x != r:
        nx = parent[x]
        tmp = off[x].copy()
        for k in range(d):
            off[x, k] = cur0[k]
            cur0[k] -= tmp[k]
        parent[x] = r
        x = nx
    return r


@numba.njit(cache=True, inline="always")
def splice(nxt, a, b):
    """Concatenate the circular member lists of ``a`` and ``b``."""
    na = nxt[a]
    nxt[a] = nxt[b]
    nxt[b] = na


def wrapping_clusters(n_nodes, edges, shifts, active=None):
    """Label connected clusters of the graph ``edges`` (E, 2) over the ``active`` nodes and say which wrap.

    Returns ``(root (N,), wraps (N,) bool per node)``; inactive nodes get root -1.  Helper for tests and
    the curves (O(E alpha)).
    """
    if active is None:
        active = np.ones(n_nodes, dtype=np.bool_)
    edges = np.ascontiguousarray(edges, dtype=np.int64)
    d = 1 if shifts is None else np.asarray(shifts).shape[1]
    sh = (np.zeros((edges.shape[0], d), dtype=np.int64) if shifts is None
          else np.ascontiguousarray(shifts, dtype=np.int64))
    root = np.empty(n_nodes, dtype=np.int64)
    wraps = np.zeros(n_nodes, dtype=np.bool_)
    _wrapping_kernel(edges, sh, np.ascontiguousarray(active, dtype=np.bool_), root, wraps)
    return root, wraps


@numba.njit(cache=True)
def _wrapping_kernel(edges, shifts, active, root, wraps):
    n = active.shape[0]
    d = shifts.shape[1]
    parent = np.arange(n)
    size = np.ones(n, dtype=np.int64)
    off = np.zeros((n, d), dtype=np.int64)
    flag = np.zeros(n, dtype=np.bool_)
    ou = np.zeros(d, dtype=np.int64)
    ov = np.zeros(d, dtype=np.int64)
    for e in range(edges.shape[0]):
        u = edges[e, 0]
        v = edges[e, 1]
        if not (active[u] and active[v]):
            continue
        ru = find_offset(parent, off, u, ou)
        rv = find_offset(parent, off, v, ov)
        if ru == rv:
            for k in range(d):
                if ou[k] + shifts[e, k] - ov[k] != 0:
                    flag[ru] = True
        else:
            if size[ru] < size[rv]:
                # attach ru below rv: off[ru] = ov - s - ou
                parent[ru] = rv
                for k in range(d):
                    off[ru, k] = ov[k] - shifts[e, k] - ou[k]
                size[rv] += size[ru]
                flag[rv] = flag[rv] or flag[ru]
            else:
                parent[rv] = ru
                for k in range(d):
                    off[rv, k] = ou[k] + shifts[e, k] - ov[k]
                size[ru] += size[rv]
                flag[ru] = flag[ru] or flag[rv]
    acc = np.zeros(d, dtype=np.int64)
    for i in range(n):
        if active[i]:
            r = find_offset(parent, off, i, acc)
            root[i] = r
            wraps[i] = flag[r]
        else:
            root[i] = -1
            wraps[i] = False


@numba.njit(cache=True)
def _stamp(nxt, r, value, out):
    x = r
    while True:
        out[x] = value
        x = nxt[x]
        if x == r:
            break


@numba.njit(cache=True)
def backward_sweep(order, wkey, indptr, nbr, thr, conns, shifts, target, use_wrap, pd):
    """Reverse-time union-find over pores: the *disconnection key* of every pore.

    ``order`` lists pores by nondecreasing ``wkey`` (the time or pressure at which a pore leaves the wetting
    graph; ``-inf``: never in it, ``+inf``: never leaves).  Pores are added from the last to the first, so after
    adding pore ``i`` the union-find holds the wetting graph ``{j : wkey[j] >= wkey[i]}`` (throats join two
    wetting pores).  A cluster is *connected* when it contains a ``target`` pore (the outlet) or, with
    ``use_wrap``, when it wraps the periodic cell.  ``pd[i]`` receives the key at which ``i``'s cluster first
    becomes connected in that backward sweep, i.e. the max over paths from ``i`` to a connected structure of
    the min key along the path (a maximin / bottleneck value); ``-inf`` if never connected.

    Pore ``i`` is then wetting-connected at pressure (or time) ``P`` iff ``P < pd[i]`` and, since
    ``pd[i] <= wkey[i]``, it is trapped before it is invaded iff ``pd[i] < wkey[i]`` (continuous semantics).
    Ties in ``wkey`` may come in any order: ``pd`` is a maximin and does not depend on it.
    """
    n = wkey.shape[0]
    d = shifts.shape[1]
    parent = np.empty(n, dtype=np.int32)
    nxt = np.empty(n, dtype=np.int32)
    for i in range(n):
        parent[i] = i
        nxt[i] = i
    size = np.ones(n, dtype=np.int32)
    flag = np.zeros(n, dtype=np.bool_)
    added = np.zeros(n, dtype=np.bool_)
    off = np.zeros((n if use_wrap else 1, d), dtype=np.int64)
    oi = np.zeros(d, dtype=np.int64)
    oj = np.zeros(d, dtype=np.int64)
    ninf = -np.inf
    for i in range(n):
        pd[i] = ninf
    for idx in range(order.shape[0] - 1, -1, -1):
        i = order[idx]
        k = wkey[i]
        if k == ninf:
            continue
        added[i] = True
        if target[i]:
            flag[i] = True
            pd[i] = k
        for p in range(indptr[i], indptr[i + 1]):
            j = nbr[p]
            if not added[j]:
                continue
            t = thr[p]
            sgn = 1
            if use_wrap:
                ri = find_offset(parent, off, i, oi)
                rj = find_offset(parent, off, j, oj)
                sgn = 1 if conns[t, 0] == i else -1
                if ri == rj:
                    if not flag[ri]:
                        for q in range(d):
                            if oi[q] + sgn * shifts[t, q] - oj[q] != 0:
                                flag[ri] = True
                        if flag[ri]:
                            _stamp(nxt, ri, k, pd)
                    continue
            else:
                ri = find_plain(parent, i)
                rj = find_plain(parent, j)
                if ri == rj:
                    continue
            fi = flag[ri]
            fj = flag[rj]
            if fi and not fj:
                _stamp(nxt, rj, k, pd)
            elif fj and not fi:
                _stamp(nxt, ri, k, pd)
            if size[ri] < size[rj]:
                parent[ri] = rj
                if use_wrap:
                    for q in range(d):
                        off[ri, q] = oj[q] - sgn * shifts[t, q] - oi[q]
                size[rj] += size[ri]
                flag[rj] = fi or fj
            else:
                parent[rj] = ri
                if use_wrap:
                    for q in range(d):
                        off[rj, q] = oi[q] + sgn * shifts[t, q] - oj[q]
                size[ri] += size[rj]
                flag[ri] = fi or fj
            splice(nxt, ri, rj)



@numba.njit(cache=True)
def _tie_fix_kernel(x, order):
    """Within runs of equal x[order], sort the indices increasingly (makes an unstable argsort stable)."""
    n = order.shape[0]
    i = 0
    while i < n:
        j = i + 1
        while j < n and x[order[j]] == x[order[i]]:
            j += 1
        if j - i > 1:
            order[i:j] = np.sort(order[i:j])
        i = j


def stable_argsort(x: np.ndarray) -> np.ndarray:
    """Argsort of a float64 array with ties in index order (as int64): numpy's introsort, then the runs of
    equal values sorted by index.  Faster here than a stable merge sort or an LSD radix sort."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    order = np.argsort(x)
    _tie_fix_kernel(x, order)
    return order


# ---------------------------------------------------------------- hierarchical bitset priority queue
# Keys are distinct integers in [0, n) (throat ranks).  Level 0 holds one bit per key, level l+1 one bit per
# nonzero word of level l, up to a single word.  push / pop-min cost O(log_64 n) word operations and the
# whole queue is n/8 bytes (375 kB for 3 M throats): far fewer cache misses than a binary heap.

_DB_TABLE = np.array([0, 1, 48, 2, 57, 49, 28, 3, 61, 58, 50, 42, 38, 29, 17, 4, 62, 55, 59, 36, 53, 51, 43, 22,
                      45, 39, 33, 30, 24, 18, 12, 5, 63, 47, 56, 27, 60, 41, 37, 16, 54, 35, 52, 21, 44, 32, 23,
                      11, 46, 26, 40, 15, 34, 20, 31, 10, 25, 14, 19, 9, 13, 8, 7, 6], dtype=np.int64)


@numba.njit(cache=True, inline="always")
def _ctz(x, table):
    low = x & (~x + np.uint64(1))
    return table[np.int64((low * np.uint64(0x03F79D71B4CB0A89)) >> np.uint64(58))]


def bitq_layout(n):
    """Offsets of the levels in one flat uint64 array; returns (offsets (L+1,), total words)."""
    offs = [0]
    w = max(1, (n + 63) // 64)
    while True:
        offs.append(offs[-1] + w)
        if w == 1:
            break
        w = (w + 63) // 64
    return np.asarray(offs, dtype=np.int64)


@numba.njit(cache=True)
def bitq_push(q, offs, key):
    nlev = offs.shape[0] - 1
    k = key
    for lev in range(nlev):
        w = offs[lev] + (k >> 6)
        bit = np.uint64(1) << np.uint64(k & 63)
        was = q[w]
        q[w] = was | bit
        if was != 0:
            break          # the levels above already mark this word
        k >>= 6


@numba.njit(cache=True)
def bitq_remove(q, offs, key):
    """Remove ``key`` if present (removing an absent key changes nothing)."""
    nlev = offs.shape[0] - 1
    k = key
    for lev in range(nlev):
        w = offs[lev] + (k >> 6)
        q[w] &= ~(np.uint64(1) << np.uint64(k & 63))
        if q[w] != 0:
            break
        k >>= 6


@numba.njit(cache=True)
def bitq_pop(q, offs, table):
    """Remove and return the smallest key; -1 if empty."""
    nlev = offs.shape[0] - 1
    top = q[offs[nlev - 1]]
    if top == 0:
        return -1
    k = _ctz(top, table)
    for lev in range(nlev - 2, -1, -1):
        k = k * 64 + _ctz(q[offs[lev] + k], table)
    key = k
    for lev in range(nlev):
        w = offs[lev] + (k >> 6)
        q[w] &= ~(np.uint64(1) << np.uint64(k & 63))
        if q[w] != 0:
            break
        k >>= 6
    return key


@numba.njit(cache=True)
def backward_sweep_buckets(order, wkey, conns, shifts, target, use_wrap, pd):
    """Same result as :func:`backward_sweep`, without a pore adjacency: each throat is bucketed once (a
    counting sort) under the position in ``order`` of its endpoint that the backward sweep adds *last*
    (the one earlier in ``order``), so the sweep reads its throats sequentially.  ``conns`` in any order."""
    n = wkey.shape[0]
    nt = conns.shape[0]
    d = shifts.shape[1]
    ninf = -np.inf
    pos = np.empty(n, dtype=np.int32)
    for k in range(order.shape[0]):
        pos[order[k]] = k
    start = np.zeros(n + 1, dtype=np.int64)
    for t in range(nt):
        u = conns[t, 0]
        v = conns[t, 1]
        if wkey[u] == ninf or wkey[v] == ninf:
            continue
        pu = pos[u]
        pv = pos[v]
        start[(pu if pu < pv else pv) + 1] += 1
    for k in range(n):
        start[k + 1] += start[k]
    fill = start[:-1].copy()
    b_other = np.empty(start[n], dtype=np.int32)
    b_thr = np.empty(start[n] if use_wrap else 0, dtype=np.int32)
    for t in range(nt):
        u = conns[t, 0]
        v = conns[t, 1]
        if wkey[u] == ninf or wkey[v] == ninf:
            continue
        pu = pos[u]
        pv = pos[v]
        if pu <= pv:
            m = pu
            o = v
        else:
            m = pv
            o = u
        e = fill[m]
        fill[m] = e + 1
        b_other[e] = o
        if use_wrap:
            b_thr[e] = t
    parent = np.empty(n, dtype=np.int32)
    nxt = np.empty(n, dtype=np.int32)
    for i in range(n):
        parent[i] = i
        nxt[i] = i
        pd[i] = ninf
    size = np.ones(n, dtype=np.int32)
    flag = np.zeros(n, dtype=np.bool_)
    off = np.zeros((n if use_wrap else 1, d), dtype=np.int64)
    oi = np.zeros(d, dtype=np.int64)
    oj = np.zeros(d, dtype=np.int64)
    for idx in range(order.shape[0] - 1, -1, -1):
        i = order[idx]
        k = wkey[i]
        if k == ninf:
            continue
        if target[i]:
            flag[i] = True
            pd[i] = k
        for e in range(start[idx], start[idx + 1]):
            j = b_other[e]
            sgn = 1
            t = 0
            if use_wrap:
                t = b_thr[e]
                sgn = 1 if conns[t, 0] == i else -1
                ri = find_offset(parent, off, i, oi)
                rj = find_offset(parent, off, j, oj)
                if ri == rj:
                    if not flag[ri]:
                        for q in range(d):
                            if oi[q] + sgn * shifts[t, q] - oj[q] != 0:
                                flag[ri] = True
                        if flag[ri]:
                            _stamp(nxt, ri, k, pd)
                    continue
            else:
                ri = find_plain(parent, i)
                rj = find_plain(parent, j)
                if ri == rj:
                    continue
            fi = flag[ri]
            fj = flag[rj]
            if fi and not fj:
                _stamp(nxt, rj, k, pd)
            elif fj and not fi:
                _stamp(nxt, ri, k, pd)
            if size[ri] < size[rj]:
                parent[ri] = rj
                if use_wrap:
                    for q in range(d):
                        off[ri, q] = oj[q] - sgn * shifts[t, q] - oi[q]
                size[rj] += size[ri]
                flag[rj] = fi or fj
            else:
                parent[rj] = ri
                if use_wrap:
                    for q in range(d):
                        off[rj, q] = oi[q] + sgn * shifts[t, q] - oj[q]
                size[ri] += size[rj]
                flag[ri] = fi or fj
            splice(nxt, ri, rj)
