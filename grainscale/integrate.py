"""Velocity-Verlet (kick-drift-kick) integration of disks, with PFC local damping or viscous damping.

Per step (Allen & Tildesley 1987, velocity Verlet):
    v <- v + (dt/2) (F + F_d)/m ;  x <- x + dt (v + L x) ;  F <- F(x, v) ;  v <- v + (dt/2) (F + F_d)/m
and the same for (omega, theta) with the torque and the moment of inertia.  ``L`` is the velocity gradient of
a deforming periodic cell (zero otherwise); ``v`` is then the fluctuating velocity.

Damping (PFC manual, "local damping"): ``F_d,k = -a |F_k| sign(v_k)`` per component k, a ~ 0.7 for
quasi-static work; it dissipates ``a |F_k| |v_k| dt``.  Viscous (mass-proportional) damping: ``F_d = -c m v``.

Local damping relative to the neighbours (``LocalDamping(a, reference="neighbours")``, our variant):
``F_d,k = -a |F_k| sign(v_k - vbar_k)``, ``vbar`` the mean velocity of the grain and the grains touching it.
PFC's local damping opposes every motion, also the smooth one of an assembly that creeps as a whole: in a
consolidating column every grain moves down, so each grain's fluctuating unbalanced force ``F`` is passed on as
``(1 - a) F`` when it pushes down and ``(1 + a) F`` when it pushes up, and the damping force ``a |F|`` summed over
the column holds a part of the load (1.5-2 % of it at Tv = 0.05 in the multiscale column,
``benchmarks/results/multiscale.md``).  Taken relative to the neighbours, the sign of ``v - vbar`` follows the
grain-scale fluctuation, which is what the damping is there to remove, and the smooth motion pays nothing.  The
spins keep PFC's rule; the dissipation booked is the damping force's power on the true velocity.

The critical step of a linear spring-mass system is ``2 sqrt(m/k)``; with several contacts per grain the
effective stiffness is a few k, hence the PFC choice ``dt = safety * sqrt(m_min / k_max)`` with safety
0.1-0.2 (EQUATIONS.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

# OpenMP waiting of the parallel path (GOMP_SPINCOUNT) and the threading layer: grainscale.threads, applied
# when a Simulation is built (nothing is written to the environment at import).


DAMPING_REFERENCES = ("rest", "neighbours")


@dataclass
class LocalDamping:
    """PFC local damping, F_d = -a |F| sign(v - v_ref), 0 <= a < 1; ``reference`` "rest" (v_ref = 0, PFC) or
    "neighbours" (v_ref the mean velocity of the grain and the grains touching it; module docstring)."""
    a: float = 0.7
    reference: str = "rest"

    def __post_init__(self):
        if not (0 <= self.a < 1):
            raise ValueError(f"LocalDamping a = {self.a}; expected 0 <= a < 1")
        if self.reference not in DAMPING_REFERENCES:
            raise ValueError(f"LocalDamping reference = {self.reference!r}; expected one of {DAMPING_REFERENCES}")


@dataclass
class ViscousDamping:
    """Mass-proportional viscous damping F_d = -c m v, c in 1/s."""
    c: float = 1.0

    def __post_init__(self):
        if not (self.c >= 0):
            raise ValueError(f"ViscousDamping c = {self.c} 1/s; expected >= 0")


@njit(cache=True, error_model="numpy")
def reset_forces(force, torque, mass, gx, gy):
    for i in range(mass.shape[0]):
        force[i, 0] = mass[i] * gx
        force[i, 1] = mass[i] * gy
        torque[i] = 0.0


@njit(cache=True, parallel=True, error_model="numpy")
def reset_forces_parallel(force, torque, mass, gx, gy):
    for i in prange(mass.shape[0]):
        force[i, 0] = mass[i] * gx
        force[i, 1] = mass[i] * gy
        torque[i] = 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _kick1(i, vel, omega, force, torque, mass, inertia, hdt, a, c, rx=0.0, ry=0.0):
    """Half kick of grain i, local damping relative to the velocity (rx, ry); returns (dissipated energy,
    |v|^2 after)."""
    diss = 0.0
    for k in range(2):
        f = force[i, k]
        v = vel[i, k]
        if a > 0.0:
            u = v - (rx if k == 0 else ry)
            fd = -a * abs(f) * (1.0 if u > 0.0 else (-1.0 if u < 0.0 else 0.0))
            f += fd
            diss -= fd * v * hdt
        if c > 0.0:
            fd = -c * mass[i] * v
            f += fd
            diss -= fd * v * hdt
        vel[i, k] = v + hdt * f / mass[i]
    t = torque[i]
    w = omega[i]
    if a > 0.0:
        td = -a * abs(t) * (1.0 if w > 0.0 else (-1.0 if w < 0.0 else 0.0))
        t += td
        diss -= td * w * hdt
    if c > 0.0:
        td = -c * inertia[i] * w
        t += td
        diss -= td * w * hdt
    omega[i] = w + hdt * t / inertia[i]
    return diss, vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1]


@njit(cache=True, error_model="numpy")
def kick(vel, omega, force, torque, mass, inertia, fixed, hdt, a, c, out, vref=None):
    """Half-step velocity update; out = [damping dissipation, max |v|^2, argmax].  ``vref`` (N,2): the local
    damping relative to these velocities (``neighbour_velocity``); None: PFC's (relative to rest)."""
    diss = 0.0
    vmax = 0.0
    arg = -1
    for i in range(mass.shape[0]):
        if fixed[i]:
            continue
        if vref is None:
            d, v2 = _kick1(i, vel, omega, force, torque, mass, inertia, hdt, a, c)
        else:
            d, v2 = _kick1(i, vel, omega, force, torque, mass, inertia, hdt, a, c, vref[i, 0], vref[i, 1])
        diss += d
        if v2 > vmax or v2 != v2:
            vmax = v2
            arg = i
    out[0] = diss
    out[1] = vmax
    out[2] = arg


@njit(cache=True, error_model="numpy")
def neighbour_velocity(a, b, fn, vel, count, out):
    """``out[i]`` = mean velocity of grain i and the grains touching it (pairs ``a, b`` with ``fn > 0``);
    ``count`` (N,) is work space."""
    n = vel.shape[0]
    for i in range(n):
        out[i, 0] = vel[i, 0]
        out[i, 1] = vel[i, 1]
        count[i] = 1.0
    for k in range(a.shape[0]):
        if fn[k] > 0.0:
            i = a[k]
            j = b[k]
            out[i, 0] += vel[j, 0]
            out[i, 1] += vel[j, 1]
            out[j, 0] += vel[i, 0]
            out[j, 1] += vel[i, 1]
            count[i] += 1.0
            count[j] += 1.0
    for i in range(n):
        out[i, 0] /= count[i]
        out[i, 1] /= count[i]


@njit(cache=True, parallel=True, error_model="numpy")
def kick_parallel(vel, omega, force, torque, mass, inertia, fixed, hdt, a, c, out, nchunk):
    N = mass.shape[0]
    chunk = (N + nchunk - 1) // nchunk
    cst = np.zeros((nchunk, 3))
    for ch in prange(nchunk):
        diss = 0.0
        vmax = 0.0
        arg = -1
        for i_ in range(ch * chunk, min(N, (ch + 1) * chunk)):
            i = np.uint64(i_)      # unsigned index: no negative-index test per access (see contacts._fast_range)
            if fixed[i]:
                continue
            d, v2 = _kick1(i, vel, omega, force, torque, mass, inertia, hdt, a, c)
            diss += d
            if v2 > vmax or v2 != v2:
                vmax = v2
                arg = i_
        cst[ch, 0] = diss
        cst[ch, 1] = vmax
        cst[ch, 2] = arg
    out[0] = 0.0
    out[1] = 0.0
    out[2] = -1
    for ch in range(nchunk):
        out[0] += cst[ch, 0]
        if cst[ch, 1] > out[1] or cst[ch, 1] != cst[ch, 1]:
            out[1] = cst[ch, 1]
            out[2] = cst[ch, 2]


@njit(cache=True, error_model="numpy")
def drift(pos, vel, theta, omega, disp, dt, periodic, L):
    """x += dt (v + L x); theta += dt omega; disp += dt v.  Returns max |disp|^2."""
    m = 0.0
    for i in range(pos.shape[0]):
        vx = vel[i, 0]
        vy = vel[i, 1]
        dxv = vx * dt
        dyv = vy * dt
        if periodic:
            x = pos[i, 0]
            y = pos[i, 1]
            pos[i, 0] = x + dxv + dt * (L[0, 0] * x + L[0, 1] * y)
            pos[i, 1] = y + dyv + dt * (L[1, 0] * x + L[1, 1] * y)
        else:
            pos[i, 0] += dxv
            pos[i, 1] += dyv
        theta[i] += dt * omega[i]
        disp[i, 0] += dxv
        disp[i, 1] += dyv
        d2 = disp[i, 0] * disp[i, 0] + disp[i, 1] * disp[i, 1]
        if d2 > m or d2 != d2:
            m = d2
    return m


@njit(cache=True, parallel=True, error_model="numpy")
def drift_parallel(pos, vel, theta, omega, disp, dt, periodic, L, nchunk):
    N = pos.shape[0]
    chunk = (N + nchunk - 1) // nchunk
    cm = np.zeros(nchunk)
    for ch in prange(nchunk):
        m = 0.0
        for i_ in range(ch * chunk, min(N, (ch + 1) * chunk)):
            i = np.uint64(i_)      # unsigned index: no negative-index test per access (see contacts._fast_range)
            vx = vel[i, 0]
            vy = vel[i, 1]
            dxv = vx * dt
            dyv = vy * dt
            if periodic:
                x = pos[i, 0]
                y = pos[i, 1]
                pos[i, 0] = x + dxv + dt * (L[0, 0] * x + L[0, 1] * y)
                pos[i, 1] = y + dyv + dt * (L[1, 0] * x + L[1, 1] * y)
            else:
                pos[i, 0] += dxv
                pos[i, 1] += dyv
            theta[i] += dt * omega[i]
            disp[i, 0] += dxv
            disp[i, 1] += dyv
            d2 = disp[i, 0] * disp[i, 0] + disp[i, 1] * disp[i, 1]
            if d2 > m or d2 != d2:
                m = d2
        cm[ch] = m
    m = 0.0
    for ch in range(nchunk):
        if cm[ch] > m or cm[ch] != cm[ch]:
            m = cm[ch]
    return m


@njit(cache=True, parallel=True, error_model="numpy")
def kick_drift_reset_parallel(vel, omega, force, torque, mass, inertia, fixed, hdt, a, c, pos, theta, disp, dt,
                              periodic, L, gx, gy, kout, nchunk):
    """``kick_parallel`` + ``drift_parallel`` + ``reset_forces_parallel`` in one parallel region (one fork-join
    instead of three: each wakes the sleeping OpenMP threads, which costs ~0.1 ms on some machines).  Per grain
    the same arithmetic in the same order; the same chunks, so the same reductions.  kout = [dissipation, max
    |v|^2, argmax]; returns max |disp|^2."""
    N = mass.shape[0]
    chunk = (N + nchunk - 1) // nchunk
    cst = np.zeros((nchunk, 4))
    for ch in prange(nchunk):
        diss = 0.0
        vmax = 0.0
        arg = -1
        m = 0.0
        for i_ in range(ch * chunk, min(N, (ch + 1) * chunk)):
            i = np.uint64(i_)      # unsigned index: no negative-index test per access (see contacts._fast_range)
            if not fixed[i]:
                d, v2 = _kick1(i, vel, omega, force, torque, mass, inertia, hdt, a, c)
                diss += d
                if v2 > vmax or v2 != v2:
                    vmax = v2
                    arg = i_
            dxv = vel[i, 0] * dt
            dyv = vel[i, 1] * dt
            if periodic:
                x = pos[i, 0]
                y = pos[i, 1]
                pos[i, 0] = x + dxv + dt * (L[0, 0] * x + L[0, 1] * y)
                pos[i, 1] = y + dyv + dt * (L[1, 0] * x + L[1, 1] * y)
            else:
                pos[i, 0] += dxv
                pos[i, 1] += dyv
            theta[i] += dt * omega[i]
            disp[i, 0] += dxv
            disp[i, 1] += dyv
            d2 = disp[i, 0] * disp[i, 0] + disp[i, 1] * disp[i, 1]
            if d2 > m or d2 != d2:
                m = d2
            force[i, 0] = mass[i] * gx
            force[i, 1] = mass[i] * gy
            torque[i] = 0.0
        cst[ch, 0] = diss
        cst[ch, 1] = vmax
        cst[ch, 2] = arg
        cst[ch, 3] = m
    kout[0] = 0.0
    kout[1] = 0.0
    kout[2] = -1
    m = 0.0
    for ch in range(nchunk):
        kout[0] += cst[ch, 0]
        if cst[ch, 1] > kout[1] or cst[ch, 1] != cst[ch, 1]:
            kout[1] = cst[ch, 1]
            kout[2] = cst[ch, 2]
        if cst[ch, 3] > m or cst[ch, 3] != cst[ch, 3]:
            m = cst[ch, 3]
    return m


def critical_dt(mass, inertia, radius, kn, ks, beta=0.0) -> float:
    """sqrt(m_min / k_max) over translation (k_n) and rotation (I/(k_s r^2)), reduced for viscous damping
    by (sqrt(1 + beta^2) - beta) (Hughes 1987 / Belytschko: critical step of a damped oscillator)."""
    if len(mass) == 0:
        return math.inf
    t_tr = math.sqrt(float(mass.min()) / kn)
    t_rot = math.sqrt(float((inertia / (radius ** 2)).min()) / ks)
    return min(t_tr, t_rot) * (math.sqrt(1.0 + beta * beta) - beta)


# ---------------------------------------------------------------------------------------------------------
# Fused time loop (serial): many steps in one compiled call, for scenes without Python-side effects.
# Python dispatch of ~10 kernels per step costs ~100 us, which dominates small systems; this loop returns to
# Python only when it is done, when the Verlet list must be rebuilt, or when the run went unstable.
# ---------------------------------------------------------------------------------------------------------
from .contacts import (_fast_range, _fast_serial_body, _fast_straddle, _serial_body,  # noqa: E402
                       reduce_block_stats)
from .walls import servo_wall_velocities, wall_forces  # noqa: E402


@njit(cache=True, error_model="numpy")
def run_fused(nsteps, pos, vel, force, radius, mass, inertia, theta, omega, torque, fixed, disp,
              a, b, hist, fn, par, periodic, h, hdot, dt, gx, gy, damp_a, damp_c,
              has_walls, cand, wpos, wvel, wmode, wtarget, walpha, wmaxspeed, kw, wforce, wcount,
              skin, moved, stats, wstats, kout, energy, rolling, bonded, bcol, max_ratio, rmin, rmax):
    """Returns (steps done, status): status 0 = done, 1 = rebuild needed (after a full step), 2 = unstable.

    moved = [wall displacement since rebuild, affine strain since rebuild, time]; energy = [friction, viscous,
    damping, wall work, cell work]."""
    hdt = 0.5 * dt
    hinv = np.zeros((2, 2))      # stays 0 outside a periodic cell: the pair kernel's minimum image is then off
    L = np.zeros((2, 2))
    lengths = np.empty(4)
    for s in range(nsteps):
        kick(vel, omega, force, torque, mass, inertia, fixed, hdt, damp_a, damp_c, kout)
        energy[2] += kout[0]
        if periodic:
            det = h[0, 0] * h[1, 1] - h[0, 1] * h[1, 0]
            hinv[0, 0] = h[1, 1] / det
            hinv[0, 1] = -h[0, 1] / det
            hinv[1, 0] = -h[1, 0] / det
            hinv[1, 1] = h[0, 0] / det
            for i in range(2):
                for j in range(2):
                    L[i, j] = hdot[i, 0] * hinv[0, j] + hdot[i, 1] * hinv[1, j]
        md2 = drift(pos, vel, theta, omega, disp, dt, periodic, L)
        if periodic:
            lmax = max(max(abs(L[0, 0]), abs(L[0, 1])), max(abs(L[1, 0]), abs(L[1, 1])))
            moved[1] += lmax * dt
            for i in range(2):
                for j in range(2):
                    h[i, j] += hdot[i, j] * dt
            det = h[0, 0] * h[1, 1] - h[0, 1] * h[1, 0]
            hinv[0, 0] = h[1, 1] / det
            hinv[0, 1] = -h[0, 1] / det
            hinv[1, 0] = -h[1, 0] / det
            hinv[1, 1] = h[0, 0] / det
        if has_walls:
            vm = 0.0
            for w in range(4):
                ax = 0 if w < 2 else 1
                energy[3] -= wforce[w, ax] * wvel[w] * dt
                wpos[w] += wvel[w] * dt
                vm = max(vm, abs(wvel[w]))
            moved[0] += vm * dt
        moved[2] += dt
        # forces at the new positions
        for i in range(pos.shape[0]):
            force[i, 0] = mass[i] * gx
            force[i, 1] = mass[i] * gy
            torque[i] = 0.0
        if rolling or bonded:
            _serial_body(pos, vel, omega, radius, mass, a, b, hist, fn, par, periodic, h, hinv, L, dt,
                         force, torque, stats, rolling, bonded, bcol)
        else:
            _fast_serial_body(pos, vel, omega, radius, mass, a, b, hist, fn, par, h, hinv, L, dt, force, torque,
                              stats)
        energy[0] += stats[0]
        energy[1] += stats[1]
        if has_walls:
            wall_forces(pos, vel, radius, mass, cand, wpos, wvel, kw, par[3], force, wforce, wcount, wstats)
            energy[1] += wstats[1] * dt
            servo_wall_velocities(wpos, wvel, wmode, wtarget, walpha, wmaxspeed, kw, wforce, wcount, dt, lengths)
        kick(vel, omega, force, torque, mass, inertia, fixed, hdt, damp_a, damp_c, kout)
        energy[2] += kout[0]
        ratio = stats[2]
        if has_walls and wstats[2] > ratio:
            ratio = wstats[2]
        vmax = math.sqrt(kout[1])
        if not (ratio <= max_ratio) or not (vmax * dt <= 0.5 * rmin):
            return s + 1, 2
        # rebuild now if the *next* step could exceed the skin (one step of look-ahead, factor 2 margin),
        # so that forces are never computed with a stale list
        md = math.sqrt(md2) + 2.0 * vmax * dt
        if periodic:
            if 2.0 * md + moved[1] * (2.0 * rmax + skin) >= skin:
                return s + 1, 1
        else:
            wv = 0.0
            if has_walls:
                for w in range(4):
                    wv = max(wv, abs(wvel[w]))
            if 2.0 * md >= skin or md + moved[0] + 2.0 * wv * dt >= skin:
                return s + 1, 1
    return nsteps, 0


@njit(cache=True, parallel=True, error_model="numpy")
def _blocks_kick_parallel(pos, vel, omega, radius, mass, inertia, fixed, a, b, hist, fn_out, par, h, hinv, L, dt,
                          force, torque, stats, boff, nblk, slo, slist, sh_old, sh_new, do_kick, hdt, damp_a, damp_c,
                          kout, edge, edge_idx):
    """All contacts, and with ``do_kick`` the closing half kick, in one parallel region without a serial part:
    the thread of grain block t takes the pairs inside block t (``contacts._fast_range``, direct scatter),
    then the pairs straddling block t and another block (``contacts._fast_straddle``: each such pair is
    evaluated by both blocks' threads, each adding the force to its own grain only; shear history
    double-buffered in sh_old/sh_new), and then -- its grains' forces being final -- kicks its grains that
    no straddling pair touches (``edge[i]`` False: the other block's thread may still read the velocities of
    the others); those few (``edge_idx``) are kicked after the region.  ``do_kick`` only where the forces are
    complete after the contacts (no walls).  Per grain the same arithmetic as ``kick`` and the same summation
    order as the block pass followed by a serial pass over the straddling pairs; kout = [dissipation,
    max |v|^2, argmax]."""
    N = mass.shape[0]
    base = boff[nblk]
    cst = np.zeros((2 * nblk, 8))
    kst = np.zeros((nblk + 1, 3))
    for t in prange(nblk):
        _fast_range(boff[t], boff[t + 1], pos, vel, omega, radius, mass, a, b, hist, fn_out, par, h, hinv, L, dt,
                    force, torque, cst[t])
        _fast_straddle(t, slo[t], slo[t + 1], slist, nblk, base, pos, vel, omega, radius, mass, a, b, sh_old,
                       sh_new, fn_out, par, h, hinv, L, dt, force, torque, cst[nblk + t])
        if do_kick:
            diss = 0.0
            vmax = 0.0
            arg = -1
            for i_ in range((t * N + nblk - 1) // nblk, ((t + 1) * N + nblk - 1) // nblk):
                i = np.uint64(i_)      # unsigned index: no negative-index test per access (see contacts._fast_range)
                if fixed[i] or edge[i]:
                    continue
                d, v2 = _kick1(i, vel, omega, force, torque, mass, inertia, hdt, damp_a, damp_c)
                diss += d
                if v2 > vmax or v2 != v2:
                    vmax = v2
                    arg = i_
            kst[t, 0] = diss
            kst[t, 1] = vmax
            kst[t, 2] = arg
    reduce_block_stats(cst, 2 * nblk, stats)
    if do_kick:
        diss = 0.0
        vmax = 0.0
        arg = -1
        for q in range(edge_idx.shape[0]):
            i = edge_idx[q]
            if fixed[i]:
                continue
            d, v2 = _kick1(i, vel, omega, force, torque, mass, inertia, hdt, damp_a, damp_c)
            diss += d
            if v2 > vmax or v2 != v2:
                vmax = v2
                arg = i
        kst[nblk, 0] = diss
        kst[nblk, 1] = vmax
        kst[nblk, 2] = arg
        kout[0] = 0.0
        kout[1] = 0.0
        kout[2] = -1
        for c in range(nblk + 1):
            kout[0] += kst[c, 0]
            if kst[c, 1] > kout[1] or kst[c, 1] != kst[c, 1]:
                kout[1] = kst[c, 1]
                kout[2] = kst[c, 2]


@njit(cache=True, error_model="numpy")
def straddle_lists(a, b, boff, nblk, N):
    """For each grain block t, the straddling pairs that touch it, ascending: slist[slo[t]:slo[t+1]]."""
    slo = np.zeros(nblk + 1, dtype=np.int64)
    for k in range(boff[nblk], boff[nblk + 1]):
        slo[(np.int64(a[k]) * nblk) // N + 1] += 1
        slo[(np.int64(b[k]) * nblk) // N + 1] += 1
    for t in range(nblk):
        slo[t + 1] += slo[t]
    fill = slo[:-1].copy()
    slist = np.empty(slo[nblk], dtype=np.int64)
    for k in range(boff[nblk], boff[nblk + 1]):
        ta = (np.int64(a[k]) * nblk) // N
        tb = (np.int64(b[k]) * nblk) // N
        slist[fill[ta]] = k
        fill[ta] += 1
        slist[fill[tb]] = k
        fill[tb] += 1
    return slo, slist


@njit(cache=True)
def _put_history(hist, shc, base):
    for q in range(shc.shape[0]):
        hist[base + q, 0] = shc[q]


@njit(cache=True, error_model="numpy")
def run_fused_parallel(nsteps, pos, vel, force, radius, mass, inertia, theta, omega, torque, fixed, disp,
              a, b, hist, fn, par, periodic, h, hdot, dt, gx, gy, damp_a, damp_c,
              has_walls, cand, wpos, wvel, wmode, wtarget, walpha, wmaxspeed, kw, wforce, wcount,
              skin, moved, stats, wstats, kout, energy, rolling, bonded, bcol, max_ratio, rmin, rmax, boff, nblk,
              nchunk):
    """``run_fused`` with the parallel kernels (plain frictional model, grain-block contact kernel): one
    compiled call for many steps, so that no Python runs between the parallel regions of a step.

    Two parallel regions per step without walls: ``kick_drift_reset_parallel`` and ``_blocks_kick_parallel``
    (contacts inside and across the grain blocks, then the closing kick); between them only scalar
    bookkeeping, and after the second the kick of the grains next to a block boundary (a few per cent).
    With walls the wall forces, the servo and the closing kick (a third region) follow the contacts.
    Per grain the arithmetic and the summation order depend on the number of grain blocks ``nblk`` (the
    thread count when the simulation was made), not on the threads that run the call: results are
    reproducible for a given ``nblk``, and equal to the serial ones to round-off."""
    hdt = 0.5 * dt
    hinv = np.zeros((2, 2))      # stays 0 outside a periodic cell: the pair kernel's minimum image is then off
    L = np.zeros((2, 2))
    lengths = np.empty(4)
    # straddling pairs per block, and their shear history double-buffered (rows cur / 1 - cur) for the
    # concurrent evaluation from both sides; written back to hist on return
    N = mass.shape[0]
    slo, slist = straddle_lists(a, b, boff, nblk, N)
    base = boff[nblk]
    S = boff[nblk + 1] - base
    sh = np.empty((2, S))
    for q in range(S):
        sh[0, q] = hist[base + q, 0]
    cur = 0
    # grains touched by a straddling pair: kicked after the contact region
    edge = np.zeros(N, dtype=np.bool_)
    for k in range(base, base + S):
        edge[a[k]] = True
        edge[b[k]] = True
    edge_idx = np.nonzero(edge)[0]
    for s in range(nsteps):
        if periodic:
            det = h[0, 0] * h[1, 1] - h[0, 1] * h[1, 0]
            hinv[0, 0] = h[1, 1] / det
            hinv[0, 1] = -h[0, 1] / det
            hinv[1, 0] = -h[1, 0] / det
            hinv[1, 1] = h[0, 0] / det
            for i in range(2):
                for j in range(2):
                    L[i, j] = hdot[i, 0] * hinv[0, j] + hdot[i, 1] * hinv[1, j]
        # opening half kick, drift and force reset in one parallel region
        md2 = kick_drift_reset_parallel(vel, omega, force, torque, mass, inertia, fixed, hdt, damp_a, damp_c, pos,
                                        theta, disp, dt, periodic, L, gx, gy, kout, nchunk)
        energy[2] += kout[0]
        if periodic:
            lmax = max(max(abs(L[0, 0]), abs(L[0, 1])), max(abs(L[1, 0]), abs(L[1, 1])))
            moved[1] += lmax * dt
            for i in range(2):
                for j in range(2):
                    h[i, j] += hdot[i, j] * dt
            det = h[0, 0] * h[1, 1] - h[0, 1] * h[1, 0]
            hinv[0, 0] = h[1, 1] / det
            hinv[0, 1] = -h[0, 1] / det
            hinv[1, 0] = -h[1, 0] / det
            hinv[1, 1] = h[0, 0] / det
        if has_walls:
            vm = 0.0
            for w in range(4):
                ax = 0 if w < 2 else 1
                energy[3] -= wforce[w, ax] * wvel[w] * dt
                wpos[w] += wvel[w] * dt
                vm = max(vm, abs(wvel[w]))
            moved[0] += vm * dt
        moved[2] += dt
        # forces at the new positions; without walls the closing half kick in the same region (forces are final
        # after the contacts)
        _blocks_kick_parallel(pos, vel, omega, radius, mass, inertia, fixed, a, b, hist, fn, par, h, hinv, L,
                              dt, force, torque, stats, boff, nblk, slo, slist, sh[cur], sh[1 - cur], not has_walls,
                              hdt, damp_a, damp_c, kout, edge, edge_idx)
        cur = 1 - cur
        energy[0] += stats[0]
        energy[1] += stats[1]
        if has_walls:
            wall_forces(pos, vel, radius, mass, cand, wpos, wvel, kw, par[3], force, wforce, wcount, wstats)
            energy[1] += wstats[1] * dt
            servo_wall_velocities(wpos, wvel, wmode, wtarget, walpha, wmaxspeed, kw, wforce, wcount, dt, lengths)
            kick_parallel(vel, omega, force, torque, mass, inertia, fixed, hdt, damp_a, damp_c, kout, nchunk)
        energy[2] += kout[0]
        ratio = stats[2]
        if has_walls and wstats[2] > ratio:
            ratio = wstats[2]
        vmax = math.sqrt(kout[1])
        if not (ratio <= max_ratio) or not (vmax * dt <= 0.5 * rmin):
            _put_history(hist, sh[cur], base)
            return s + 1, 2
        # rebuild now if the *next* step could exceed the skin (one step of look-ahead, factor 2 margin),
        # so that forces are never computed with a stale list
        md = math.sqrt(md2) + 2.0 * vmax * dt
        if periodic:
            if 2.0 * md + moved[1] * (2.0 * rmax + skin) >= skin:
                _put_history(hist, sh[cur], base)
                return s + 1, 1
        else:
            wv = 0.0
            if has_walls:
                for w in range(4):
                    wv = max(wv, abs(wvel[w]))
            if 2.0 * md >= skin or md + moved[0] + 2.0 * wv * dt >= skin:
                _put_history(hist, sh[cur], base)
                return s + 1, 1
    _put_history(hist, sh[cur], base)
    return nsteps, 0
