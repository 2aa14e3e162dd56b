"""The pore-pressure system of ``fluid_flow.FlowSolver`` in throat form, and the kernels of its conjugate gradients.

The backward-Euler system for the pressure increment d (``fluid_flow``, module docstring),

    (V^{n+1}/Kf + dt L(C)) d = -dt L(C) p^n - (1 + p^n/Kf)(V^{n+1} - V^n) + dt s,

is stored as its diagonal ``dg`` (n) and one coupling ``off`` per throat (the matrix entry is ``-off[t]``; zero when
a pore of the throat is drained).  A matrix-vector product then reads one float and two indices per throat, half
the bytes of CSR; CSR values are filled (``fill_csr``) only to factorise.  Drained pores are eliminated
symmetrically: their row is the identity and their known increment moves to the neighbours' right-hand side.

The kernels fuse what the solver does in sequence, so that each step passes over the throat arrays as few times as
possible (at 2e5 pores they no longer fit the caches, and each pass costs memory traffic,
benchmarks/results/flow.md): ``assemble_start`` assembles the system and, in the same pass, the residuals of the
two warm starts (the last increment, and its linear extrapolation); the CG updates go in pairs (matrix-vector
product + dot, update + residual check); ``finish_step`` updates the pressures and the fluid contents with the
antisymmetric throat fluxes (mass-conservative whatever the solver tolerance).  Residuals are measured as the
pressure error ``|r_i| Kf / V_i`` (Pa).
"""
from __future__ import annotations

import numba
import numpy as np

__all__ = ["assemble_throats", "assemble_start", "fill_csr", "residual", "matvec_dot", "update_contents",
           "finish_step", "axpy2_check", "absmax", "extrapolate", "dot", "xpby"]


@numba.njit(cache=True)
def assemble_throats(conns, cond, dt, V_new, V_old, p, kf, fixed, p_fixed, source, dg, off, rhs):
    """The increment system (module docstring) in throat form: diagonal ``dg`` (n), off-diagonal coupling ``off``
    (Nth; the matrix entry is ``-off[t]``, zero when a pore of the throat is drained) and ``rhs``; drained pores
    are eliminated symmetrically (their row is the identity, their known increment moves to the neighbours'
    right-hand side).  ``assemble_start`` without the warm starts (the direct solver)."""
    n = V_new.shape[0]
    zero = np.zeros(n)
    r = np.empty(n)
    assemble_start(conns, cond, dt, V_new, V_old, p, kf, fixed, p_fixed, source, dg, off, rhs, zero, zero, zero,
                   r, r, False)


@numba.njit(cache=True)
def assemble_start(conns, cond, dt, V_new, V_old, p, kf, fixed, p_fixed, source, dg, off, rhs, x, prev, xe, r, z,
                   extrapolate_start):
    """The increment system (as ``assemble_throats``) and, in the same passes, the residuals of the warm starts:
    ``r = rhs - A x`` and, when ``extrapolate_start``, ``xe = 2 x - prev`` and ``z = rhs - A xe``.  Returns
    (max |p|, max_i |r_i| Kf / V_i, the same for z; inf when not extrapolating): one pass over the throats
    instead of three (assembly, two residuals)."""
    n = V_new.shape[0]
    pmax = 0.0
    for i in range(n):
        pa = abs(p[i])
        if pa > pmax:
            pmax = pa
        if fixed[i]:
            d = 1.0
            b = p_fixed[i] - p[i]
        else:
            d = V_new[i] / kf
            b = -(1.0 + p[i] / kf) * (V_new[i] - V_old[i]) + dt * source[i]
        dg[i] = d
        rhs[i] = b
        r[i] = b - d * x[i]
        if extrapolate_start:
            e = 2.0 * x[i] - prev[i]
            xe[i] = e
            z[i] = b - d * e
    for t in range(conns.shape[0]):
        i = conns[t, 0]
        j = conns[t, 1]
        c = dt * cond[t]
        fi = fixed[i]
        fj = fixed[j]
        dp = p[i] - p[j]
        off[t] = 0.0
        # row i: rhs -= c dp, dg += c, coupling -c to x_j (when j is free); as rhs - A x for both starts
        if not fi:
            bi = -c * dp
            if fj:
                bi += c * (p_fixed[j] - p[j])
            rhs[i] += bi
            dg[i] += c
            r[i] += bi - c * x[i]
            if extrapolate_start:
                z[i] += bi - c * xe[i]
        if not fj:
            bj = c * dp
            if fi:
                bj += c * (p_fixed[i] - p[i])
            rhs[j] += bj
            dg[j] += c
            r[j] += bj - c * x[j]
            if extrapolate_start:
                z[j] += bj - c * xe[j]
        if not fi and not fj:
            off[t] = c
            r[i] += c * x[j]
            r[j] += c * x[i]
            if extrapolate_start:
                z[i] += c * xe[j]
                z[j] += c * xe[i]
    wr = 0.0
    wz = np.inf
    if extrapolate_start:
        wz = 0.0
    for i in range(n):
        s = kf / V_new[i]
        e = abs(r[i]) * s
        if e > wr:
            wr = e
        if extrapolate_start:
            e = abs(z[i]) * s
            if e > wz:
                wz = e
    return pmax, wr, wz


@numba.njit(cache=True)
def fill_csr(pos, diag, dg, off, data):
    """CSR values of the system from its throat form (``assemble_throats``)."""
    data[:] = 0.0
    for i in range(diag.shape[0]):
        data[diag[i]] = dg[i]
    for t in range(off.shape[0]):
        data[pos[t, 2]] -= off[t]
        data[pos[t, 3]] -= off[t]


@numba.njit(cache=True)
def residual(conns, off, dg, rhs, x, r, V, kf):
    """r = rhs - A x (throat form); returns max_i |r_i| Kf / V_i (Pa)."""
    n = rhs.shape[0]
    for i in range(n):
        r[i] = rhs[i] - dg[i] * x[i]
    for t in range(conns.shape[0]):
        i = conns[t, 0]
        j = conns[t, 1]
        o = off[t]
        r[i] += o * x[j]
        r[j] += o * x[i]
    worst = 0.0
    for i in range(n):
        e = abs(r[i]) * kf / V[i]
        if e > worst:
            worst = e
    return worst


@numba.njit(cache=True)
def matvec_dot(conns, off, dg, x, y):
    """y = A x (throat form); returns x.y."""
    n = x.shape[0]
    for i in range(n):
        y[i] = dg[i] * x[i]
    for t in range(conns.shape[0]):
        i = conns[t, 0]
        j = conns[t, 1]
        o = off[t]
        y[i] -= o * x[j]
        y[j] -= o * x[i]
    d = 0.0
    for i in range(n):
        d += x[i] * y[i]
    return d


@numba.njit(cache=True)
def update_contents(conns, cond, dt, p_new, fixed, source, m, drained):
    """m_i -= dt sum_j C_ij (p_i - p_j) (+ dt s_i) for free pores; the net flow into fixed pores is returned
    in ``drained`` (per pore), positive when fluid leaves the sample into the reservoir."""
    for i in range(m.shape[0]):
        drained[i] = 0.0
        if not fixed[i]:
            m[i] += dt * source[i]
    for t in range(conns.shape[0]):
        i = conns[t, 0]
        j = conns[t, 1]
        f = dt * cond[t] * (p_new[i] - p_new[j])
        if fixed[i]:
            drained[i] -= f
        else:
            m[i] -= f
        if fixed[j]:
            drained[j] += f
        else:
            m[j] += f


@numba.njit(cache=True)
def finish_step(conns, cond, dt, delta, p, fixed, p_fixed, source, m, V_new, kf, drained, pn):
    """After the solve, in place: ``pn = p + delta``; contents updated with the throat fluxes of ``pn``
    (``update_contents``); drained pores reset to ``p_fixed`` with content ``V (1 + p_fixed / Kf)``, what they
    do not keep going to ``drained``; ``p = Kf (m / V - 1)`` on free pores.  Returns (total drained volume,
    total imposed inflow over free pores, ok); ok is False (and nothing is changed) if ``pn`` is not finite."""
    n = p.shape[0]
    for i in range(n):
        v = p[i] + delta[i]
        if not np.isfinite(v):
            return 0.0, 0.0, False
        pn[i] = v
    update_contents(conns, cond, dt, pn, fixed, source, m, drained)
    dsum = 0.0
    ssum = 0.0
    for i in range(n):
        if fixed[i]:
            m_new = V_new[i] * (1.0 + p_fixed[i] / kf)
            # fluid to the reservoir: what flowed into the drained pore minus what it keeps
            drained[i] -= m_new - m[i]
            m[i] = m_new
            p[i] = p_fixed[i]
            dsum += drained[i]
        else:
            ssum += source[i]
            p[i] = kf * (m[i] / V_new[i] - 1.0)
    return dsum, dt * ssum, True


@numba.njit(cache=True)
def axpy2_check(x, r, pp, q, a, V, kf):
    """x += a pp; r -= a q; returns max_i |r_i| Kf / V_i."""
    worst = 0.0
    for i in range(x.shape[0]):
        x[i] += a * pp[i]
        ri = r[i] - a * q[i]
        r[i] = ri
        e = abs(ri) * kf / V[i]
        if e > worst:
            worst = e
    return worst


@numba.njit(cache=True)
def absmax(a):
    s = 0.0
    for i in range(a.shape[0]):
        v = abs(a[i])
        if v > s:
            s = v
    return s


@numba.njit(cache=True)
def extrapolate(x, prev, xe):
    """xe = 2 x - prev."""
    for i in range(x.shape[0]):
        xe[i] = 2.0 * x[i] - prev[i]


@numba.njit(cache=True)
def dot(a, b):
    """Serial dot product (numpy's BLAS dot spins threads on a busy machine: 1000x slower here)."""
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


@numba.njit(cache=True)
def xpby(pp, z, beta):
    """pp = z + beta pp."""
    for i in range(pp.shape[0]):
        pp[i] = z[i] + beta * pp[i]

