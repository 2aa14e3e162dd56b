"""Brute-force references for the drainage algorithms (tests only: O(N^2) and slower).

Written plainly, straight from the semantics, with none of the fast algorithms' tricks (no heap, no
union-find, no backward sweep): every step recomputes the wetting clusters by breadth-first search and traps
those without exit; wrap detection by BFS that assigns each reached pore its periodic image and reports a
cluster as wrapping when a throat reaches an already-visited pore in a different image.

Semantics shared with ``invasion.py`` / ``stepped.py`` (see their docstrings): the wetting graph holds the wetting
pores and the residual-gas pores not yet joined by the invading gas; residual trapped pores (initial state 2)
are out of it and block the gas.
"""
from __future__ import annotations

from collections import deque

import numpy as np

__all__ = ["clusters_bfs", "ip_reference", "stepped_reference"]


def _neighbours(net):
    nb = [[] for _ in range(net.n_pores)]
    sh = net.throat_shift
    for t, (a, b) in enumerate(np.asarray(net.throat_conns)):
        s = np.zeros(net.pore_coords.shape[1], dtype=int) if sh is None else np.asarray(sh[t], dtype=int)
        nb[a].append((b, t, s))
        nb[b].append((a, t, -s))
    return nb


def clusters_bfs(net, member, nb=None):
    """Clusters of the pores where ``member`` is True (joined by throats between members).  Returns a list of
    (pores list, wraps bool)."""
    nb = _neighbours(net) if nb is None else nb
    seen = {}
    out = []
    for s0 in range(net.n_pores):
        if not member[s0] or s0 in seen:
            continue
        d = net.pore_coords.shape[1]
        seen[s0] = np.zeros(d, dtype=int)
        q = deque([s0])
        pores = [s0]
        wraps = False
        while q:
            u = q.popleft()
            for v, _t, s in nb[u]:
                if not member[v]:
                    continue
                img = seen[u] + s
                if v in seen:
                    if np.any(seen[v] != img):
                        wraps = True
                else:
                    seen[v] = img
                    pores.append(v)
                    q.append(v)
        out.append((pores, wraps))
    return out


def _trap(net, wet_graph, trapped, outlet, trapping, nb):
    if trapping == "none":
        return
    for pores, wraps in clusters_bfs(net, wet_graph, nb):
        exit_ = wraps if trapping == "wrap" else any(outlet[p] for p in pores)
        if not exit_:
            for p in pores:
                trapped[p] = True
                wet_graph[p] = False


def ip_reference(net, pc, inlet, outlet, trapping="outlet", initial=None):
    """Invade the cheapest (entry pressure, throat index) throat from the invaded cluster to a pore neither
    invaded nor trapped; after every invasion recompute the wetting clusters and trap those without exit.
    Returns (order: invaded pores in order, trapped: bool array)."""
    npr = net.n_pores
    init = np.zeros(npr, dtype=int) if initial is None else np.asarray(initial)
    nb = _neighbours(net)
    trapped = init == 2
    wet_graph = init != 2            # wetting pores + residual gas not yet joined
    invaded = np.zeros(npr, dtype=bool)
    _trap(net, wet_graph, trapped, outlet, trapping, nb)
    order = []
    for i in range(npr):
        if inlet[i] and not trapped[i]:
            invaded[i] = True
            wet_graph[i] = False
            order.append(i)
    _trap(net, wet_graph, trapped, outlet, trapping, nb)
    conns = np.asarray(net.throat_conns)
    while True:
        best = None
        for t in range(conns.shape[0]):
            a, b = conns[t]
            if invaded[a] == invaded[b]:
                continue
            j = b if invaded[a] else a
            if trapped[j]:
                continue
            key = (pc[t], t)
            if best is None or key < best[0]:
                best = (key, j)
        if best is None:
            break
        j = best[1]
        invaded[j] = True
        wet_graph[j] = False
        order.append(j)
        _trap(net, wet_graph, trapped, outlet, trapping, nb)
    return np.asarray(order, dtype=int), trapped & (init == 0)


def stepped_reference(net, pc, pressures, inlet, outlet, access="inlet", trapping="outlet", initial=None):
    """At each pressure: invade every non-trapped pore joined to the gas source by throats of entry pressure
    <= P through non-trapped pores (source: invaded pores and inlet pores, or, with ``access="wrap"``, any
    such cluster that wraps); then trap the wetting clusters without exit.  The initial state is examined
    first.  Returns (wetting saturation per step, trapped bool array at the end, gas bool per step list)."""
    npr = net.n_pores
    init = np.zeros(npr, dtype=int) if initial is None else np.asarray(initial)
    nb = _neighbours(net)
    trapped = init == 2
    wet_graph = init != 2
    joined = np.zeros(npr, dtype=bool)      # reached by the invading gas
    _trap(net, wet_graph, trapped, outlet, trapping, nb)
    vol = np.asarray(net.pore_volume, dtype=float)
    sw, gas_steps = [], []
    for P in pressures:
        free = ~trapped
        # components of open throats over non-trapped pores
        d = net.pore_coords.shape[1]
        seen = {}
        for s0 in range(npr):
            if not free[s0] or s0 in seen:
                continue
            seen[s0] = np.zeros(d, dtype=int)
            q = deque([s0])
            comp = [s0]
            wraps = False
            while q:
                u = q.popleft()
                for v, t, s in nb[u]:
                    if not free[v] or pc[t] > P:
                        continue
                    img = seen[u] + s
                    if v in seen:
                        if np.any(seen[v] != img):
                            wraps = True
                    else:
                        seen[v] = img
                        comp.append(v)
                        q.append(v)
            src = any(joined[p] or (access == "inlet" and inlet[p]) for p in comp)
            if src or (access == "wrap" and wraps):
                for p in comp:
                    joined[p] = True
                    wet_graph[p] = False
        _trap(net, wet_graph, trapped, outlet, trapping, nb)
        gas = joined | (init == 1)
        gas_steps.append(gas.copy())
        sw.append(vol[~gas].sum() / vol.sum())
    return np.asarray(sw), trapped & (init == 0), gas_steps


# ------------------------------------------------------------------------------------------------------------
# Baselines for the benchmark (moderate sizes): the same semantics, implemented the simple way.

def stepped_relabel(net, pc, pressures, inlet, outlet):
    """Stepped drainage with trapping (conventional network, ``step`` semantics) by relabelling clusters with
    ``scipy.sparse.csgraph.connected_components`` at every step -- the way OpenPNM's ``Drainage`` works, whose
    cost grows with the number of steps.  Returns (wetting saturation per step, trapped bool array)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    npr = net.n_pores
    c = np.asarray(net.throat_conns)
    vol = np.asarray(net.pore_volume, dtype=float)
    invaded = np.zeros(npr, dtype=bool)
    trapped = np.zeros(npr, dtype=bool)

    def labels(mask_t):
        a, b = c[mask_t, 0], c[mask_t, 1]
        g = coo_matrix((np.ones(a.size, dtype=np.int8), (a, b)), shape=(npr, npr))
        return connected_components(g, directed=False)[1]

    def trap():
        wet = ~invaded
        lab = labels(wet[c[:, 0]] & wet[c[:, 1]])
        good = np.zeros(npr + 1, dtype=bool)
        good[lab[wet & outlet]] = True
        trapped[wet & ~good[lab]] = True

    trap()
    sw = []
    for P in pressures:
        free = ~trapped
        lab = labels((pc <= P) & free[c[:, 0]] & free[c[:, 1]])
        src = np.zeros(npr + 1, dtype=bool)
        src[lab[(invaded | inlet) & free]] = True
        invaded |= src[lab] & free
        trap()
        sw.append(vol[~invaded].sum() / vol.sum())
    return np.asarray(sw), trapped


def ip_python(net, pc, inlet, outlet):
    """Invasion percolation with trapping (conventional) in plain Python: a ``heapq`` binary heap of
    (entry pressure, throat) tuples (Masson & Pride 2014) and a backward union-find (Masson 2016), no numba.
    Returns (invaded pores in order, trapped bool array)."""
    import heapq

    npr = net.n_pores
    c = np.asarray(net.throat_conns).tolist()
    pcl = np.asarray(pc, dtype=float).tolist()
    adj = [[] for _ in range(npr)]
    for t, (a, b) in enumerate(c):
        adj[a].append((b, t))
        adj[b].append((a, t))
    seq = [-1] * npr
    order = []
    heap = []
    for i in np.flatnonzero(inlet).tolist():
        seq[i] = 0
        order.append(i)
    pushed = [False] * len(c)
    for i in list(order):
        for j, t in adj[i]:
            if not pushed[t]:
                pushed[t] = True
                heapq.heappush(heap, (pcl[t], t))
    clock = 1
    while heap:
        _, t = heapq.heappop(heap)
        a, b = c[t]
        j = a if seq[a] < 0 else (b if seq[b] < 0 else -1)
        if j >= 0:
            seq[j] = clock
            order.append(j)
            for k, s in adj[j]:
                if not pushed[s]:
                    pushed[s] = True
                    heapq.heappush(heap, (pcl[s], s))
        clock += 1
    inf = float("inf")
    key = [float(s) if s >= 0 else inf for s in seq]
    full = order + [i for i in range(npr) if seq[i] < 0]
    parent = list(range(npr))
    good = [False] * npr
    added = [False] * npr
    members = [[i] for i in range(npr)]
    pd = [-inf] * npr
    out = outlet.tolist()

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for i in reversed(full):
        k = key[i]
        added[i] = True
        if out[i]:
            good[i] = True
            pd[i] = k
        for j, _t in adj[i]:
            if not added[j]:
                continue
            ri, rj = find(i), find(j)
            if ri == rj:
                continue
            if good[ri] != good[rj]:
                for x in members[rj if good[ri] else ri]:
                    pd[x] = k
            if len(members[ri]) < len(members[rj]):
                ri, rj = rj, ri
            parent[rj] = ri
            members[ri].extend(members[rj])
            members[rj] = []
            good[ri] = good[ri] or good[rj]
    trapped = np.array([pd[i] < key[i] for i in range(npr)])
    inv = [i for i in order if not trapped[i]]
    return np.asarray(inv, dtype=int), trapped
