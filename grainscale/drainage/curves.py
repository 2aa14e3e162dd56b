"""Drainage curves against capillary pressure and saturation (the seed's Task 5 figure).

At each sampled state ``k`` (a pressure step, or a moment of an invasion-percolation run), with every pore
either gas or wetting and every wetting pore either connected to an exit (outlet, or a cluster wrapping the
periodic cell) or not:

* wetting saturation ``Sw = V_wetting / V_total``; trapped (disconnected) wetting saturation;
* fraction of the wetting phase on the percolating cluster ``V_wetting,connected / V_wetting``;
* menisci: one per throat joining a gas pore and a wetting pore; "percolating" when that wetting pore is
  connected;
* gas-water interfacial length (2D) / area (3D), summed over the menisci.  Young-Laplace at capillary pressure
  ``P``: 2D arc of radius ``R = gamma / P`` spanning the aperture ``w``, length ``2 R asin(w / 2R)``; 3D spherical
  cap of radius ``R = 2 gamma / P`` spanning a throat of radius ``r``, area ``2 pi R^2 (1 - sqrt(1 - (r/R)^2))``.
  Where ``P`` exceeds what the throat can hold (``R < w/2``: a meniscus pinned at the mouth of a trapped pore)
  it keeps its tightest shape, a half circle of diameter ``w`` (``pi w / 2``) / a hemisphere of radius ``r``
  (``2 pi r^2``).  ``P <= 0``: a flat meniscus (``w``, ``pi r^2``).

Per pore the states are encoded by two integers over ``K`` samples: ``gas_step`` (gas for ``k >= gas_step``)
and ``connected_until`` (connected for ``k < connected_until <= gas_step``).  Each throat's meniscus lives on
an interval of samples; the kernel visits only those intervals.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .invasion import RESIDUAL_GAS, WETTING, IPResult
from .network import Network
from .stepped import SteppedResult

__all__ = ["DrainageCurves", "curves_from_states", "stepped_curves", "ip_curves", "meniscus_size"]


@numba.njit(cache=True)
def meniscus_size(size, P, gamma, dim):
    """Arc length (2D, aperture ``size``) or cap area (3D, radius ``size``) of one meniscus at pressure P."""
    if P <= 0.0:
        return size if dim == 2 else np.pi * size * size
    if dim == 2:
        R = max(gamma / P, 0.5 * size)
        return 2.0 * R * np.arcsin(min(1.0, size / (2.0 * R)))
    R = max(2.0 * gamma / P, size)
    x = min(1.0, size / R)
    return 2.0 * np.pi * R * R * (1.0 - np.sqrt(1.0 - x * x))


@numba.njit(cache=True)
def _menisci_kernel(conns, size, gas_step, conn_until, P, gamma, dim, count, perc, length):
    K = P.shape[0]
    for k in range(K):
        count[k] = 0
        perc[k] = 0
        length[k] = 0.0
    for t in range(conns.shape[0]):
        a = conns[t, 0]
        b = conns[t, 1]
        ga = gas_step[a]
        gb = gas_step[b]
        if ga == gb:
            continue
        if ga < gb:
            lo = ga
            hi = gb
            w = b
        else:
            lo = gb
            hi = ga
            w = a
        if hi > K:
            hi = K
        cw = conn_until[w]
        for k in range(lo, hi):
            count[k] += 1
            if k < cw:
                perc[k] += 1
            length[k] += meniscus_size(size[t], P[k], gamma, dim)


@dataclass
class DrainageCurves:
    capillary_pressure_pa: np.ndarray       # (K,)
    wetting_saturation: np.ndarray          # (K,)
    connected_wetting_fraction: np.ndarray  # (K,) connected wetting volume / wetting volume
    trapped_wetting_saturation: np.ndarray  # (K,) disconnected wetting volume / total volume
    interfacial_length_m: np.ndarray        # (K,) 2D: m (per unit depth); 3D: area, m^2
    menisci: np.ndarray                     # (K,) int
    menisci_percolating: np.ndarray         # (K,) int

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def _suffix(step, vol, K):
    """``out[k] = sum(vol[step > k])`` for k < K, summed from the top (no cancellation)."""
    h = np.bincount(step, weights=vol, minlength=K + 1)
    return np.cumsum(h[::-1])[::-1][1:K + 1]


def curves_from_states(net: Network, gas_step, connected_until, pressures, surface_tension=0.072):
    """Curves from the per-pore encoding (see the module docstring)."""
    P = np.ascontiguousarray(pressures, dtype=np.float64)
    K = P.size
    g = np.ascontiguousarray(gas_step, dtype=np.int64)
    c = np.ascontiguousarray(connected_until, dtype=np.int64)
    if g.shape != (net.n_pores,) or c.shape != (net.n_pores,) or np.any(c > np.maximum(g, 0)):
        raise ValueError("gas_step / connected_until: expected (Np,) ints with connected_until <= gas_step")
    vol = np.asarray(net.pore_volume, dtype=np.float64)
    vt = vol.sum()
    vw = _suffix(np.minimum(g, K), vol, K)          # volume with g > k: wetting at sample k
    vconn = _suffix(np.minimum(c, K), vol, K)       # volume with c > k: wetting and connected
    vtrap = np.maximum(vw - vconn, 0.0)
    frac = np.where(vw > 0, vconn / np.where(vw > 0, vw, 1.0), 0.0)
    count = np.empty(K, dtype=np.int64)
    perc = np.empty(K, dtype=np.int64)
    length = np.empty(K, dtype=np.float64)
    _menisci_kernel(np.ascontiguousarray(net.throat_conns, dtype=np.int64),
                    np.ascontiguousarray(net.throat_size, dtype=np.float64), g, c, P,
                    float(surface_tension), int(net.dim), count, perc, length)
    return DrainageCurves(capillary_pressure_pa=P, wetting_saturation=np.minimum(vw / vt, 1.0),
                          connected_wetting_fraction=np.minimum(frac, 1.0),
                          trapped_wetting_saturation=vtrap / vt, interfacial_length_m=length,
                          menisci=count, menisci_percolating=perc)


def stepped_curves(net: Network, res: SteppedResult, surface_tension=0.072) -> DrainageCurves:
    """Curves at the pressure steps of a stepped-drainage result."""
    return curves_from_states(net, res.gas_step, res.connected_until, res.pressures, surface_tension)


def ip_curves(net: Network, res: IPResult, n_samples=100, surface_tension=0.072) -> DrainageCurves:
    """Curves sampled at ``n_samples`` moments of an IP run, evenly spaced in the number of invaded pores;
    the capillary pressure of a sample is the running maximum of the invading entry pressures."""
    order = res.order
    if order.size == 0:
        raise ValueError("ip_curves: nothing was invaded")
    m = np.unique(np.linspace(0, order.size - 1, int(n_samples)).round().astype(np.int64))
    tau = res.pore_seq[order[m]].astype(np.float64)
    P = res.pore_pressure[order[m]]
    K = tau.size
    joined = res.pore_seq >= 0
    g = np.full(net.n_pores, K, dtype=np.int64)
    g[joined] = np.searchsorted(tau, res.pore_seq[joined].astype(np.float64), side="left")
    g[res.initial == RESIDUAL_GAS] = 0
    c = np.searchsorted(tau, res.disconnect_key, side="left").astype(np.int64)
    c = np.minimum(c, g)
    c[res.initial != WETTING] = 0
    return curves_from_states(net, g, c, P, surface_tension)
