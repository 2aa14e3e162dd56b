"""Invasion percolation (IP) with trapping, from an inlet, on any network (conventional or periodic).

Algorithm (Wilkinson & Willemsen 1983; Masson & Pride 2014 for the heap; Masson 2016 for trapping):

1. *Invasion without trapping.*  The gas cluster starts as the inlet pores (sequence 0, entry pressure 0).
   A priority queue holds the throats touching the gas cluster, keyed by (entry pressure, throat index) --
   the throat index breaks ties, so the order is fully determined.  The key is the throat's rank in one
   stable sort of the entry pressures, and the queue is a 64-ary hierarchical bitset over the ranks
   (push / pop-min in O(log_64 Nt) word operations; the sort-based equivalent of Masson & Pride's binary
   heap, with n/8 bytes of queue).  The queue holds exactly the throats between the gas cluster and a free pore
   (a throat whose far pore gets invaded through another throat is removed at once), so each pop invades one
   pore: one clock tick.  O(Nt log Nt) for the sort, O(Nt) after it.
2. *Trapping, backward in time.*  Just before pore ``i`` is invaded at tick ``t_i`` the wetting phase occupies
   ``{j : t_j >= t_i}``.  ``i`` is trapped iff its wetting cluster in that graph has lost its exit: no outlet
   pore (conventional) or, on an infinite-acting periodic network, it no longer wraps the periodic cell.
   Adding pores by decreasing tick into a union-find (``unionfind.backward_sweep_buckets``) gives for every pore the
   tick ``td_i`` at which its cluster (backward) first reaches an exit, and ``i`` is trapped iff
   ``td_i < t_i``.  Trapping does not change the order in which untrapped pores are invaded: a pore reachable
   only through a trapped pore belongs to the same trapped wetting cluster.  So the sequence with trapping is
   the sequence without trapping minus the trapped pores (Masson 2016), and the cost is one queue run plus one
   union-find sweep.

Semantics kept explicit:

* Outlet pores are never trapped (they are their own exit) but they *are* invaded in their turn; their sequence
  numbers are kept (OpenPNM overwrites them).
* The wetting phase is connected through any throat joining two wetting pores; it leaves through wetting outlet
  pores only (a gas-filled outlet pore is no exit).
* Residual phase (``initial``): ``1`` = residual gas: gas from the start (counted as gas in saturations and
  menisci), joined to the invading cluster when the queue reaches it; until then the wetting phase stays
  continuous through it (films and corners around an isolated bubble), so a bubble alone traps nothing.
  ``2`` = residual trapped wetting phase: never invaded, blocks the gas, out of the mobile wetting graph.
  Wetting clusters without exit in the initial state are trapped at once.
* Invasion pressure of a pore: the entry pressure of the throat that invaded it (``pore_pc``); the capillary
  pressure at that moment is the running maximum along the sequence (``pore_pressure``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .network import Network, ranked_csr, sorted_throats
from .unionfind import _DB_TABLE, backward_sweep_buckets, bitq_layout, bitq_pop, bitq_push, bitq_remove

__all__ = ["IPResult", "invasion_percolation", "resolve_trapping", "initial_state"]

WETTING, RESIDUAL_GAS, RESIDUAL_TRAPPED = 0, 1, 2


@numba.njit(cache=True)
def _ip_kernel(conns, indptr, adj, inlet, blocked, qwords, offs, table, order, inv_thr):
    """IP without trapping, on throats relabelled by rank (throat ``r`` is the r-th in the order (entry
    pressure, index)), so the priority-queue key of a throat is its label.  The queue holds exactly the
    throats between an invaded and a free pore: a throat is pushed by its first invaded pore and removed
    (O(1) in the bitset) when its second pore is invaded through another throat, so every pop invades a pore.
    ``adj[p] = (neighbour, throat rank)`` for ``indptr[i] <= p < indptr[i+1]``.  Writes ``order`` (pores in
    invasion order, inlet pores first) and ``inv_thr`` (the invading throat of each, -1 for inlet pores) --
    sequential writes only; returns the number of invaded pores."""
    npr = inlet.shape[0]
    state = np.zeros(npr, dtype=np.uint8)      # 0 free, 1 invaded, 2 blocked: 1 byte per pore, cache resident
    for i in range(npr):
        if blocked[i]:
            state[i] = 2
    for w in range(qwords.shape[0]):
        qwords[w] = 0
    nord = 0
    for i in range(npr):
        if inlet[i] and not blocked[i]:
            state[i] = 1
            order[nord] = i
            inv_thr[nord] = -1
            nord += 1
    for q in range(nord):
        i = order[q]
        for p in range(indptr[i], indptr[i + 1]):
            if state[adj[p, 0]] == 0:
                bitq_push(qwords, offs, adj[p, 1])
    while True:
        t = bitq_pop(qwords, offs, table)
        if t < 0:
            break
        j = conns[t, 0]
        if state[j] != 0:
            j = conns[t, 1]
        state[j] = 1
        order[nord] = j
        inv_thr[nord] = t
        nord += 1
        for p in range(indptr[j], indptr[j + 1]):
            st = state[adj[p, 0]]
            if st == 0:
                bitq_push(qwords, offs, adj[p, 1])
            elif st == 1:
                bitq_remove(qwords, offs, adj[p, 1])   # now between two gas pores (no-op if not queued)
    return nord


@numba.njit(cache=True)
def _unpack_kernel(order, inv_thr, nord, ninlet, pc, pore_seq, pore_pc, tick_r):
    """Ticks from the invasion order: inlet pores 0, then 1, 2, ...; ``tick_r[rank]`` = the tick of the pore
    a throat invaded (-1 for the others)."""
    for i in range(pore_seq.shape[0]):
        pore_seq[i] = -1
        pore_pc[i] = np.inf
    for r in range(tick_r.shape[0]):
        tick_r[r] = -1
    for k in range(nord):
        i = order[k]
        r = inv_thr[k]
        if r < 0:
            pore_seq[i] = 0
            pore_pc[i] = 0.0
        else:
            tick = k - ninlet + 1
            pore_seq[i] = tick
            pore_pc[i] = pc[r]
            tick_r[r] = tick


@numba.njit(cache=True)
def _throat_ticks_kernel(conns_r, pc_r, torder, tick_r, seq, cut, ticks, press, throat_seq):
    """Throat ticks with trapping, walking throats by rank (increasing entry pressure) so that the first tick
    at which the capillary pressure ``press`` (nondecreasing over ``ticks``) reaches a throat's entry pressure
    is found by one forward pointer.  Invading throats keep their pore's tick; throats touching a trapped /
    cut-off pore: -1; throats between two gas pores fill at the first tick at which both are gas and the
    capillary pressure reaches their entry pressure (-1 if never)."""
    m = ticks.shape[0]
    k = 0
    for r in range(conns_r.shape[0]):
        a = conns_r[r, 0]
        b = conns_r[r, 1]
        t = torder[r]
        while k < m and press[k] < pc_r[r]:
            k += 1
        if cut[a] or cut[b]:
            throat_seq[t] = -1
        elif tick_r[r] >= 0:
            throat_seq[t] = tick_r[r]
        else:
            sa = seq[a]
            sb = seq[b]
            if sa < 0 or sb < 0 or k >= m:
                throat_seq[t] = -1
            else:
                later = sa if sa > sb else sb
                throat_seq[t] = ticks[k] if ticks[k] > later else later


@numba.njit(cache=True)
def _finish_kernel(order, nord, pore_seq, wkey, init):
    """Fill the wetting keys and append never-invaded pores to ``order``."""
    npr = pore_seq.shape[0]
    for i in range(npr):
        if init[i] == 2:
            wkey[i] = -np.inf
        elif pore_seq[i] >= 0:
            wkey[i] = pore_seq[i]
        else:
            wkey[i] = np.inf
    k = nord
    for i in range(npr):
        if pore_seq[i] < 0:
            order[k] = i
            k += 1


@dataclass
class IPResult:
    """Outcome of :func:`invasion_percolation`.  Sequence numbers are ticks of the run without trapping: 0 for
    the inlet pores, then one per invaded pore (trapped pores leave gaps); -1 = never invaded (trapped, blocked
    or unreachable).  A throat's tick: the pore's for the throat it was invaded through; a throat between two
    gas pores fills at the first tick at which both are gas and the capillary pressure reaches its entry
    pressure."""

    pore_seq: np.ndarray          # (Np,) int64, with trapping
    throat_seq: np.ndarray        # (Nt,) int64, with trapping (throats touching a trapped pore: -1)
    pore_seq_untrapped: np.ndarray  # (Np,) sequence of IP without trapping
    pore_pc: np.ndarray           # (Np,) entry pressure of the invading throat, Pa (inf: never)
    pore_pressure: np.ndarray     # (Np,) capillary pressure when invaded (running max), Pa
    trapped: np.ndarray           # (Np,) bool: wetting phase trapped before invasion (or at the end)
    disconnect_key: np.ndarray    # (Np,) tick at which the pore's wetting cluster loses its exit (-inf never had one)
    wetting_key: np.ndarray       # (Np,) tick at which the pore leaves the wetting graph (+inf never, -inf never in)
    initial: np.ndarray           # (Np,) int8 initial state (0 wetting, 1 residual gas, 2 residual trapped)
    trapping: str                 # "outlet", "wrap" or "none"

    @property
    def order(self) -> np.ndarray:
        """Invaded pores in invasion order (with trapping)."""
        inv = np.flatnonzero(self.pore_seq >= 0)
        return inv[np.argsort(self.pore_seq[inv], kind="stable")]


def resolve_trapping(net: Network, trapping: str, outlet) -> str:
    if trapping == "auto":
        trapping = "outlet" if np.any(outlet) else "wrap"
    if trapping not in ("outlet", "wrap", "none"):
        raise ValueError(f"trapping = {trapping!r}: expected 'auto', 'outlet', 'wrap' or 'none'")
    if trapping == "wrap" and net.throat_shift is None:
        raise ValueError("trapping = 'wrap' needs a periodic network (throat_shift is None)")
    return trapping


def initial_state(net: Network, initial) -> np.ndarray:
    if initial is None:
        return np.zeros(net.n_pores, dtype=np.int8)
    init = np.asarray(initial).astype(np.int8)
    if init.shape != (net.n_pores,) or init.min(initial=0) < 0 or init.max(initial=0) > 2:
        raise ValueError(f"initial: expected ({net.n_pores},) values in {{0, 1, 2}} (wetting, residual gas, "
                         f"residual trapped wetting), got shape {init.shape}")
    return init


def invasion_percolation(net: Network, entry_pressure=None, *, inlet=None, outlet=None, trapping="auto",
                         initial=None, surface_tension=0.072, contact_angle_deg=0.0) -> IPResult:
    """Invasion percolation with trapping (see the module docstring for the semantics).

    ``entry_pressure``: per throat, Pa (default ``net.entry_pressure(surface_tension, contact_angle_deg)``);
    ``inlet``/``outlet``: bool per pore (default the network's); ``trapping``: ``"outlet"`` (conventional),
    ``"wrap"`` (infinite-acting: trapped when the wetting cluster stops wrapping the periodic cell), ``"none"``,
    or ``"auto"`` (outlet if there are outlet pores, else wrap); ``initial``: residual phase per pore.
    """
    net.validate()
    pc = (net.entry_pressure(surface_tension, contact_angle_deg) if entry_pressure is None
          else np.ascontiguousarray(entry_pressure, dtype=np.float64))
    if pc.shape != (net.n_throats,) or np.any(np.isnan(pc)):
        raise ValueError(f"entry_pressure: expected ({net.n_throats},) numbers (Pa), got shape {pc.shape}")
    inlet = np.ascontiguousarray(net.inlet if inlet is None else inlet, dtype=np.bool_)
    outlet = np.ascontiguousarray(net.outlet if outlet is None else outlet, dtype=np.bool_)
    if not inlet.any():
        raise ValueError("inlet: no inlet pore; invasion percolation needs at least one (pass inlet=...)")
    trapping = resolve_trapping(net, trapping, outlet)
    init = initial_state(net, initial)
    npr, nt = net.n_pores, net.n_throats
    use_wrap = trapping == "wrap"
    # work in rank space: throat r of the kernels is throat torder[r] (sorted by (entry pressure, index))
    torder, pc_r, conns_r, _ = sorted_throats(net, pc, False)
    indptr, adj = ranked_csr(net, torder)
    order = np.empty(npr, dtype=np.int32)
    inv_thr = np.empty(npr, dtype=np.int32)
    blocked = init == RESIDUAL_TRAPPED
    offs = bitq_layout(nt)
    qwords = np.empty(offs[-1], dtype=np.uint64)
    nord = _ip_kernel(conns_r, indptr, adj, inlet, blocked, qwords, offs, _DB_TABLE, order, inv_thr)
    del adj
    seq = np.empty(npr, dtype=np.int64)
    ppc = np.empty(npr, dtype=np.float64)
    tick_r = np.empty(nt, dtype=np.int64)
    _unpack_kernel(order, inv_thr, nord, int(np.count_nonzero(inlet & ~blocked)), pc_r, seq, ppc, tick_r)
    wkey = np.empty(npr, dtype=np.float64)
    _finish_kernel(order, nord, seq, wkey, init)
    pd = np.empty(npr, dtype=np.float64)
    if trapping == "none":
        pd[:] = np.where(init == RESIDUAL_TRAPPED, -np.inf, np.inf)
        trapped = np.zeros(npr, dtype=bool)
    else:
        target = outlet if not use_wrap else np.zeros(npr, dtype=np.bool_)
        shifts = (np.ascontiguousarray(net.throat_shift, dtype=np.int64) if use_wrap
                  else np.zeros((1, 1), dtype=np.int64))
        backward_sweep_buckets(order, wkey, np.ascontiguousarray(net.throat_conns), shifts, target, use_wrap, pd)
        trapped = (init == WETTING) & (pd < wkey)
    trapped |= init == RESIDUAL_TRAPPED
    # residual gas inside a trapped wetting cluster is never reached by the invading gas (it stays gas)
    cut = trapped | ((init == RESIDUAL_GAS) & (pd < wkey))
    seq_t = np.where(cut, -1, seq)
    # capillary pressure along the (untrapped) sequence: running max of the invading throats' entry pressures
    inv = order[:nord]
    inv = inv[~cut[inv]]
    press = np.full(npr, np.inf)
    run = np.maximum.accumulate(ppc[inv]) if inv.size else ppc[inv]
    press[inv] = run
    tseq_t = np.empty(nt, dtype=np.int64)
    _throat_ticks_kernel(conns_r, pc_r, torder, tick_r, seq_t, cut, seq_t[inv].astype(np.int64),
                         np.ascontiguousarray(run), tseq_t)
    return IPResult(pore_seq=seq_t, throat_seq=tseq_t, pore_seq_untrapped=seq, pore_pc=ppc,
                    pore_pressure=press, trapped=trapped, disconnect_key=pd, wetting_key=wkey, initial=init,
                    trapping=trapping)
