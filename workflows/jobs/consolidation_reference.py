"""Analytic references of the grain-scale fluid scenes: the 1D diffusion series of ``uniaxial-pressurization``,
Terzaghi's degree of consolidation and band-averaged pressure of ``consolidation``, and their superposition
over the load a servo wall applied (Duhamel).

    U(Tv) = 1 - sum_m 2/M^2 exp(-M^2 Tv),   M = (2m + 1) pi / 2          (one drained face)
    p/p0 over z_lo <= z/H <= z_hi = mean_z sum_m 2/M sin(M z/H) exp(-M^2 Tv)  (z from the drained face)
    response to a load history q(t): sum_k dq_k f(Tv - Tv_k)

Verruijt 2013 ch. 15; Carslaw & Jaeger 1959 sec. 3.3.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["diffusion_1d", "terzaghi_degree", "load_history", "terzaghi_history", "terzaghi_pressure",
           "profile_against_terzaghi"]


def diffusion_1d(x, t, L, D):
    """p/p1 for p(0)=p1, dp/dx(L)=0, p(x,0)=0 (Carslaw & Jaeger; the Terzaghi series in another variable)."""
    x = np.asarray(x, dtype=float)[None, :]
    t = np.asarray(t, dtype=float)[:, None]
    s = np.zeros((t.shape[0], x.shape[1]))
    for n in range(200):
        k = (2 * n + 1) * math.pi / (2 * L)
        s += 4 / ((2 * n + 1) * math.pi) * np.sin(k * x) * np.exp(-k * k * D * t)
    return 1.0 - s


def terzaghi_degree(Tv):
    """Degree of consolidation U(Tv) (one drained face).  ``continuum.analytic.terzaghi_degree`` is the same series
    in dimensional time; importing it would load the FEM stack into grain-scale scenes."""
    Tv = np.asarray(Tv, dtype=float)
    U = np.zeros_like(Tv)
    for m in range(200):
        M = math.pi * (2 * m + 1) / 2
        U += 2 / M ** 2 * np.exp(-M * M * Tv)
    return 1.0 - U


def load_history(t, q, scale=1.0):
    """``f(time)``: ``scale * q`` linear in the samples ``(t, q)`` of a load history, from 0 at time 0, held after
    the last sample (numbers or arrays of times)."""
    tt = np.concatenate([[0.0], np.asarray(t, float)])
    qq = scale * np.concatenate([[0.0], np.asarray(q, float)])
    return lambda time: np.interp(time, tt, qq)


def terzaghi_history(Tv, Tv_load, q_load, step_response, max_increments=1000):
    """Linear superposition of a step response over a load history (Duhamel): ``sum_k dq_k f(Tv - Tv_k)``.

    ``Tv_load, q_load``: the load applied (samples, e.g. every DEM step; 0 before the first); it is taken in
    at most ``max_increments`` increments ``dq_k`` at the ends ``Tv_k`` of equal blocks of samples.
    ``step_response(x)``: the response to a unit step at x = 0 (``terzaghi_degree`` or ``terzaghi_pressure``),
    called for x > 0 only (it is 0 before the step).  Used because a servo wall brings a load within ~1-2 % of
    Tc, not instantly, and overshoots it by a few % meanwhile; the checks compare with the solution for the
    load actually applied."""
    Tv = np.atleast_1d(np.asarray(Tv, float))
    Tv_load = np.asarray(Tv_load, float)
    q_load = np.asarray(q_load, float)
    block = max(1, int(math.ceil(len(q_load) / max_increments)))
    ends = np.arange(block - 1, len(q_load), block)
    if ends[-1] != len(q_load) - 1:
        ends = np.append(ends, len(q_load) - 1)
    dq = np.diff(np.concatenate([[0.0], q_load[ends]]))
    out = np.zeros(len(Tv))
    for tk, d in zip(Tv_load[ends], dq):
        later = Tv > tk
        if d != 0.0 and later.any():
            out[later] += d * np.asarray(step_response(Tv[later] - tk), float)
    return out


def terzaghi_pressure(Tv, z_lo, z_hi, n_z=31, n_terms=200):
    """Terzaghi's excess pore pressure / initial pressure, averaged over the depth band ``z_lo <= z/H <= z_hi``
    (z from the drained face, sealed base at z = H): ``sum 2/M sin(M z/H) exp(-M^2 Tv)``, ``M = (2m+1) pi/2``."""
    Tv = np.atleast_1d(np.asarray(Tv, dtype=float))
    zs = np.linspace(z_lo, z_hi, n_z)
    m = (2 * np.arange(n_terms) + 1) * math.pi / 2
    band = np.sin(np.outer(zs, m)).mean(axis=0) * 2 / m            # (n_terms,)
    return np.exp(-np.outer(Tv, m * m)) @ band


def profile_against_terzaghi(profile, z_edges, H, Tv, Tv_load, top_load, B, load_pa, load_control, settle, s_u,
                              s_inf, ana_history):
    """p(z, t) in depth bands against Terzaghi's band averages, and the settlement, over Tv >= 0.02 (the window of
    the settlement check: before it the load is still being applied and the undrained wave, ~260 DEM steps down the
    column, has not settled).  Dead load: the step solution (the load is the target from the first step);
    servo: the solution for the load the wall applied (``terzaghi_history``, 200 increments per band)."""
    prof = np.asarray(profile)
    zc = 0.5 * (z_edges[1:] + z_edges[:-1]) / H
    n_bands = len(zc)
    bands = [(z_edges[i] / H, z_edges[i + 1] / H) for i in range(n_bands)]
    if load_control == "dead":
        p_ana = np.stack([B * load_pa * terzaghi_pressure(Tv, lo, hi) for lo, hi in bands], axis=1)
        s_ana = s_u + (s_inf - s_u) * terzaghi_degree(Tv)
    else:
        p_ana = np.stack([B * terzaghi_history(Tv, Tv_load, top_load, lambda x, lo=lo, hi=hi:
                                               terzaghi_pressure(x, lo, hi), max_increments=200)
                          for lo, hi in bands], axis=1)
        s_ana = ana_history
    sel = Tv >= 0.02
    if not sel.any():
        return prof, zc, p_ana, float("nan"), float("nan")
    tz_settle = float(np.max(np.abs(settle[sel] - s_ana[sel])) / s_inf)
    tz_press = float(np.max(np.abs(prof[sel] - p_ana[sel])) / load_pa)
    return prof, zc, p_ana, tz_settle, tz_press
