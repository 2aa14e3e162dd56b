"""Pressure-stepped (quasi-static) drainage with trapping: one sort, one forward and one backward union-find.

Semantics (what is computed, at step pressures ``P_0 < P_1 < ... < P_{K-1}``):

* **Access.**  A pore is *accessible* at pressure ``P`` when it is joined to the gas source by throats of entry
  pressure ``<= P``.  The gas source is the inlet pores (``access="inlet"``, conventional; inlet pores are
  accessible at any ``P >= 0``) or "infinity" on a periodic network (``access="wrap"``: a cluster of open throats
  is accessible once it wraps the periodic cell -- the infinite-acting network of Behseresht, Bryant &
  Sepehrnoori 2009; Moura et al. 2015 show how boundaries distort both ends of the Pc-S curve).  The access
  pressure ``pa_i`` is a minimax path value, found by adding throats by increasing entry pressure to a
  union-find (Kruskal); a cluster that becomes accessible stamps its pores once.
* **A step.**  At ``P_k`` every accessible pore not yet trapped is invaded *simultaneously*; *then* the wetting
  clusters (pores joined by throats between two wetting pores) are examined and every cluster without an exit
  (a wetting outlet pore, or wrapping the cell with ``trapping="wrap"``) is trapped for good.  Before the first
  step the initial state is examined too.  Trapped pores never invade, and -- since a pore reachable only
  through a trapped pore lies in the same trapped cluster -- trapping never changes the access of the others.
* **One backward sweep.**  Adding pores by decreasing ``pa`` to a union-find (reverse time,
  ``unionfind.backward_sweep_buckets``) gives the pressure ``pd_i`` (a maximin) above which pore ``i``'s wetting
  cluster has no exit.  Then, with ``g_i`` the first step with ``P_k >= pa_i``:
    ``trapping_mode="step"``:       trapped iff some examined state ``P_k`` (k < g_i, or the start) has
                                    ``P_k >= pd_i``;
    ``trapping_mode="continuous"``: trapped iff ``pd_i < pa_i`` (the pressure is raised continuously and
                                    trapping is examined at every pressure; the steps only sample the curves).
  Cost: one argsort of the throats, two O(N alpha) sweeps and an O(N log K) binning: independent of K.
* **Residual phase** (``initial``, as in ``invasion.py``): 1 = residual gas (gas from the start, the wetting
  phase stays continuous through it until the invading gas reaches it), 2 = residual trapped wetting phase
  (never invaded, blocks the gas, out of the mobile wetting graph).

How this differs from invasion percolation (IP, ``invasion.py``): IP invades one throat at a time, so inside a
burst of pores with the same access pressure it can trap wetting clusters *during* the burst (access and
trapping are ordered in time); stepped drainage invades everything accessible at ``P_k`` at once and traps only
between steps (access first, then trapping, at equal pressure).  Hence, as sets,
``trapped(step, K steps) <= trapped(step, refined steps) <= trapped(continuous) <= trapped(IP)`` (IP from
the same inlet);
``step`` mode with steps at every distinct ``pa`` equals ``continuous``; ``continuous`` does not depend on
the steps at all (OpenPNM's ``Drainage`` uses the ``step`` semantics: its trapped saturation changes with the
number of steps, BENCHMARKS.md).  Step-independent quantities: ``pa``, ``pd`` per pore, the continuous-mode
trapped set, and the untrapped-drainage saturation at any given pressure.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .invasion import RESIDUAL_GAS, RESIDUAL_TRAPPED, WETTING, initial_state, resolve_trapping
from .network import Network, sorted_throats
from .unionfind import backward_sweep_buckets, find_offset, find_plain, splice

__all__ = ["SteppedResult", "stepped_drainage", "access_pressure", "default_pressures"]


@numba.njit(cache=True)
def _stamp_append(nxt, r, value, pa, order, nord):
    x = r
    while True:
        pa[x] = value
        order[nord] = x
        nord += 1
        x = nxt[x]
        if x == r:
            break
    return nord


@numba.njit(cache=True)
def _access_kernel(pc, conns, shifts, inlet, blocked, use_wrap, pa, order):
    """Kruskal over the throats, given sorted by increasing entry pressure (``pc``, ``conns``, ``shifts`` in
    that order).  ``pa`` receives the access pressure (inf: never); ``order`` lists the pores by nondecreasing
    ``pa`` (never-accessible and blocked pores last)."""
    npr = inlet.shape[0]
    d = shifts.shape[1]
    parent = np.empty(npr, dtype=np.int32)
    nxt = np.empty(npr, dtype=np.int32)
    for i in range(npr):
        parent[i] = i
        nxt[i] = i
    size = np.ones(npr, dtype=np.int32)
    flag = np.zeros(npr, dtype=np.bool_)
    off = np.zeros((npr if use_wrap else 1, d), dtype=np.int64)
    ou = np.zeros(d, dtype=np.int64)
    ov = np.zeros(d, dtype=np.int64)
    nactive = 0
    nord = 0
    for i in range(npr):
        pa[i] = np.inf
        if not blocked[i]:
            nactive += 1
            if inlet[i]:
                flag[i] = True
                pa[i] = 0.0
                order[nord] = i
                nord += 1
    for t in range(pc.shape[0]):
        if nord == nactive:
            break
        u = conns[t, 0]
        v = conns[t, 1]
        if blocked[u] or blocked[v]:
            continue
        p = pc[t]
        if use_wrap:
            ru = find_offset(parent, off, u, ou)
            rv = find_offset(parent, off, v, ov)
            if ru == rv:
                if not flag[ru]:
                    for k in range(d):
                        if ou[k] + shifts[t, k] - ov[k] != 0:
                            flag[ru] = True
                    if flag[ru]:
                        nord = _stamp_append(nxt, ru, p, pa, order, nord)
                continue
        else:
            ru = find_plain(parent, u)
            rv = find_plain(parent, v)
            if ru == rv:
                continue
        fu = flag[ru]
        fv = flag[rv]
        if fu and not fv:
            nord = _stamp_append(nxt, rv, p, pa, order, nord)
        elif fv and not fu:
            nord = _stamp_append(nxt, ru, p, pa, order, nord)
        if size[ru] < size[rv]:
            parent[ru] = rv
            if use_wrap:
                for k in range(d):
                    off[ru, k] = ov[k] - shifts[t, k] - ou[k]
            size[rv] += size[ru]
            flag[rv] = fu or fv
        else:
            parent[rv] = ru
            if use_wrap:
                for k in range(d):
                    off[rv, k] = ou[k] + shifts[t, k] - ov[k]
            size[ru] += size[rv]
            flag[ru] = fu or fv
        splice(nxt, ru, rv)
    k = nord
    for i in range(npr):
        if pa[i] == np.inf:
            order[k] = i
            k += 1
    return nord


def access_pressure(net: Network, pc, inlet, access: str, blocked, sorted_=None):
    """Access pressure per pore (Pa, inf: never) and the pores ordered by it; see the module docstring."""
    use_wrap = access == "wrap"
    if sorted_ is None:
        sorted_ = sorted_throats(net, pc, use_wrap, stable=False)
    _, pc_r, conns_r, shifts_r = sorted_
    pa = np.empty(net.n_pores)
    order = np.empty(net.n_pores, dtype=np.int32)
    _access_kernel(pc_r, conns_r, shifts_r, inlet, blocked, use_wrap, pa, order)
    return pa, order


def default_pressures(pc, n_steps: int) -> np.ndarray:
    """OpenPNM's default: ``n_steps`` pressures log-spaced from half the smallest to twice the largest entry
    pressure."""
    if int(n_steps) < 1:
        raise ValueError(f"pressure_steps = {n_steps!r}: expected an integer >= 1")
    if np.size(pc) == 0 or not np.all(np.asarray(pc) > 0):
        raise ValueError("entry pressures: default steps need at least one throat and entry pressures > 0 Pa; "
                         "pass the step pressures explicitly")
    return np.logspace(np.log10(0.5 * np.min(pc)), np.log10(2.0 * np.max(pc)), int(n_steps))


@dataclass
class SteppedResult:
    """Outcome of :func:`stepped_drainage`.  Per pore: ``gas_step`` = first step index at which it is gas
    (``K``: never; residual gas: 0), ``connected_until`` = first step at which it is no longer wetting-connected
    to an exit (it is connected at step ``k`` iff ``k < connected_until``)."""

    pressures: np.ndarray          # (K,) Pa
    access_pressure: np.ndarray    # (Np,) pa, Pa
    disconnect_pressure: np.ndarray  # (Np,) pd, Pa
    trapped: np.ndarray            # (Np,) bool: never invaded because trapped (incl. residual trapped)
    gas_step: np.ndarray           # (Np,) int64
    connected_until: np.ndarray    # (Np,) int64
    wetting_saturation: np.ndarray  # (K,)
    trapped_saturation: np.ndarray  # (K,) volume fraction of wetting phase without exit at each step
    initial: np.ndarray
    trapping: str
    trapping_mode: str
    access: str


def stepped_drainage(net: Network, pressures=25, entry_pressure=None, *, inlet=None, outlet=None,
                     access="auto", trapping="auto", trapping_mode="step", initial=None,
                     surface_tension=0.072, contact_angle_deg=0.0) -> SteppedResult:
    """Pressure-stepped drainage with trapping (semantics in the module docstring).

    ``pressures``: increasing step pressures (Pa) or a step count (``default_pressures``); ``access``:
    ``"inlet"``, ``"wrap"`` or ``"auto"`` (inlet if there are inlet pores, else wrap); ``trapping``: as in
    :func:`invasion.invasion_percolation`; ``trapping_mode``: ``"step"`` (OpenPNM-like) or ``"continuous"``.
    """
    net.validate()
    pc = (net.entry_pressure(surface_tension, contact_angle_deg) if entry_pressure is None
          else np.ascontiguousarray(entry_pressure, dtype=np.float64))
    if pc.shape != (net.n_throats,) or np.any(np.isnan(pc)):
        raise ValueError(f"entry_pressure: expected ({net.n_throats},) numbers (Pa), got shape {pc.shape}")
    if np.isscalar(pressures):
        P = default_pressures(pc, pressures)
    else:
        P = np.asarray(pressures, dtype=np.float64)
        if P.ndim != 1 or P.size < 1 or np.any(np.diff(P) <= 0) or np.any(~np.isfinite(P)):
            raise ValueError("pressures: expected a strictly increasing 1D list of finite pressures (Pa)")
    inlet = np.ascontiguousarray(net.inlet if inlet is None else inlet, dtype=np.bool_)
    outlet = np.ascontiguousarray(net.outlet if outlet is None else outlet, dtype=np.bool_)
    if access == "auto":
        access = "inlet" if inlet.any() else "wrap"
    if access not in ("inlet", "wrap"):
        raise ValueError(f"access = {access!r}: expected 'auto', 'inlet' or 'wrap'")
    if access == "wrap" and net.throat_shift is None:
        raise ValueError("access = 'wrap' needs a periodic network (throat_shift is None)")
    if access == "inlet" and not inlet.any():
        raise ValueError("inlet: no inlet pore for access = 'inlet'")
    if trapping_mode not in ("step", "continuous"):
        raise ValueError(f"trapping_mode = {trapping_mode!r}: expected 'step' or 'continuous'")
    init = initial_state(net, initial)
    blocked = np.ascontiguousarray(init == RESIDUAL_TRAPPED)
    trapping = resolve_trapping(net, trapping, outlet)
    srt = sorted_throats(net, pc, access == "wrap", stable=False)
    pa, order = access_pressure(net, pc, inlet, access, blocked, srt)
    wkey = np.where(init == RESIDUAL_TRAPPED, -np.inf, pa)   # residual gas: wetting-continuous until reached
    npr = net.n_pores
    if trapping == "none":
        pd = np.where(init == RESIDUAL_TRAPPED, -np.inf, np.inf)
    else:
        use_wrap = trapping == "wrap"
        conns = np.ascontiguousarray(net.throat_conns)
        shifts = (np.ascontiguousarray(net.throat_shift, dtype=np.int64) if use_wrap
                  else np.zeros((1, 1), dtype=np.int64))
        target = outlet if not use_wrap else np.zeros(npr, dtype=np.bool_)
        pd = np.empty(npr)
        backward_sweep_buckets(order, wkey, conns, shifts, target, use_wrap, pd)
    K = P.size
    g = np.searchsorted(P, pa, side="left")            # first step with P_k >= pa
    c = np.searchsorted(P, pd, side="left")            # first step with P_k >= pd (disconnected from then on)
    wet = init == WETTING
    if trapping_mode == "continuous":
        trapped = wet & (pd < pa)
    else:
        # examined states: the start (P = -inf) and every step k < g
        trapped = wet & ((pd == -np.inf) | ((g >= 1) & (P[np.maximum(g - 1, 0)] >= pd)))
    trapped |= init == RESIDUAL_TRAPPED
    gas_step = np.where(trapped, K, g).astype(np.int64)
    gas_step[init == RESIDUAL_GAS] = 0
    conn = np.minimum(c, gas_step).astype(np.int64)
    conn[~wet] = 0
    vol = np.asarray(net.pore_volume, dtype=np.float64)
    vt = vol.sum()
    vw = np.cumsum(np.bincount(gas_step, weights=vol, minlength=K + 1)[::-1])[::-1][1:K + 1]   # g > k
    vc = np.cumsum(np.bincount(conn, weights=vol, minlength=K + 1)[::-1])[::-1][1:K + 1]       # c > k
    sw = np.minimum(vw / vt, 1.0)          # a suffix sum may exceed the total by an ulp
    strap = np.maximum(vw - vc, 0.0) / vt
    return SteppedResult(pressures=P, access_pressure=pa, disconnect_pressure=pd, trapped=trapped,
                         gas_step=gas_step, connected_until=conn, wetting_saturation=sw,
                         trapped_saturation=strap, initial=init, trapping=trapping,
                         trapping_mode=trapping_mode, access=access)
