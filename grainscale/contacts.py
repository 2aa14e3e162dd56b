"""Linear contact model for disks (PFC linear model; Cundall & Strack 1979), serial and parallel kernels.

For a pair (i, j), unit normal ``n = (x_j - x_i)/|x_j - x_i|`` (minimum image in a periodic cell), tangent
``t = (-n_y, n_x)``, overlap ``delta = r_i + r_j - |x_j - x_i|``:

* normal force (repulsive magnitude) ``F_n = k_n delta - c_n v_n`` with ``v_n = (v_j - v_i).n``;
  viscous contact damping ``c_n = 2 beta sqrt(m* k_n)``, ``m* = m_i m_j / (m_i + m_j)``, and
  ``beta = -ln e / sqrt(pi^2 + ln^2 e)`` for a coefficient of restitution e (linear spring-dashpot:
  duration ``pi / sqrt(k_n/m* (1 - beta^2))``, restitution ``exp(-beta pi / sqrt(1 - beta^2))``).
* shear force, incremental: ``F_s <- F_s + k_s v_t dt`` with the relative tangential velocity of the
  contact point ``v_t = (v_j - v_i).t - (omega_i r_i + omega_j r_j)`` (plus ``(L d).t`` in a deforming
  periodic cell), then Coulomb: ``|F_s| <= mu k_n delta``.  ``k_s = ratio * k_n``.
* force on i: ``f_i = -F_n n + F_s t``; on j: ``-f_i``; torques ``r_i F_s`` on i and ``r_j F_s`` on j.
* optional rolling resistance (Iwashita & Oda 1998 type): moment ``M_r <- M_r - k_r (omega_i - omega_j) dt``,
  ``k_r = f_r k_s rbar^2``, ``rbar = r_i r_j/(r_i + r_j)``, capped at ``mu_r rbar F_n``; +M_r on i, -M_r on j.
* contact bonds (PFC "contact bond"): a bonded pair carries tension (``F_n = k_n delta`` for delta < 0) and an
  uncapped shear force; it breaks for good when ``-F_n >= T_n`` (normal strength, N/m) or
  ``|F_s| >= T_s`` (shear strength), and is frictional from then on.  Bonded kernels are separate functions:
  a scene without bonds never calls them and allocates no bond columns.

Per-pair state ``hist`` (P, nh): column 0 shear force F_s; column 1 rolling moment (when rolling is on);
then bond normal and shear strengths (when bonds are on; 0 = no bond / broken).

Stats returned through ``stats`` (length 8): [friction dissipation (J/m) this step, viscous dissipation,
max overlap / min radius, pair index of it, number of touching contacts, elastic energy in contacts,
bonds broken this step, unused].

Kernels: ``forces_serial`` (flat fast loop ``_fast_range`` for the plain model; the general per-pair helper
``_pair`` when rolling resistance is on), ``forces_bonded_serial``; parallel variants are separate functions
and avoid write races without atomics: ``forces_blocks_parallel`` (plain model) groups pairs by grain block
(contiguous grain indices) so that blocks run concurrently with direct scatter and the few pairs straddling
two blocks run afterwards (``neighbours.block_order``); in the fused parallel time loop
(``integrate.run_fused_parallel``) the straddling pairs run inside the parallel region instead, evaluated by
the threads of both their blocks, each adding the force to its own grain (``_fast_straddle``), so that no
serial pass remains; ``forces_parallel`` / ``forces_bonded_parallel``
(rolling, bonds) run the pair pass in chunks storing each pair's force and torques, then gather per grain
through a CSR list (``neighbours.grain_csr``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange


@dataclass
class ContactModel:
    """Linear spring + Coulomb contact model parameters (per unit thickness)."""
    kn: float = 1.0e7                 # normal stiffness, N/m (per metre of thickness)
    ks_ratio: float = 0.5             # k_s / k_n
    friction: float = 0.5             # Coulomb coefficient mu
    restitution: float = 1.0          # e in (0, 1]; 1 = no viscous contact damping
    rolling_friction: float = 0.0     # mu_r (0 = off)
    rolling_stiffness: float = 1.0    # f_r in k_r = f_r k_s rbar^2
    bond_normal_strength: float | None = None   # N/m; None = no bonds
    bond_shear_strength: float | None = None    # N/m
    wall_kn: float | None = None      # wall normal stiffness (default kn)
    skin: float = 0.2                 # Verlet skin as a fraction of the median radius

    def __post_init__(self):
        if not (self.kn > 0 and math.isfinite(self.kn)):
            raise ValueError(f"kn = {self.kn} N/m; expected a finite value > 0 N/m")
        if not (0 < self.ks_ratio <= 10):
            raise ValueError(f"ks_ratio = {self.ks_ratio}; expected 0 < ks/kn <= 10")
        if not (0 <= self.friction <= 10):
            raise ValueError(f"friction = {self.friction}; expected 0 <= mu <= 10")
        if not (0 < self.restitution <= 1):
            raise ValueError(f"restitution = {self.restitution}; expected 0 < e <= 1")
        if not (self.rolling_friction >= 0):
            raise ValueError(f"rolling_friction = {self.rolling_friction}; expected >= 0")
        if not (0 < self.skin <= 5):
            raise ValueError(f"skin = {self.skin} (fraction of median radius); expected 0 < skin <= 5")
        for name in ("bond_normal_strength", "bond_shear_strength"):
            v = getattr(self, name)
            if v is not None and not (v > 0):
                raise ValueError(f"{name} = {v} N/m; expected > 0 N/m or None")

    @property
    def ks(self) -> float:
        return self.kn * self.ks_ratio

    @property
    def beta(self) -> float:
        """Damping ratio of the normal dashpot from the restitution coefficient."""
        if self.restitution >= 1.0:
            return 0.0
        le = math.log(self.restitution)
        return -le / math.sqrt(math.pi ** 2 + le * le)

    @property
    def rolling(self) -> bool:
        return self.rolling_friction > 0

    @property
    def bonded(self) -> bool:
        return self.bond_normal_strength is not None or self.bond_shear_strength is not None

    def hist_columns(self) -> int:
        return 1 + (1 if self.rolling else 0) + (2 if self.bonded else 0)

    def bond_column(self) -> int:
        return 2 if self.rolling else 1

    def params(self) -> np.ndarray:
        return np.array([self.kn, self.ks, self.friction, self.beta, self.rolling_friction,
                         self.rolling_stiffness, 0.0, 0.0])


@njit(cache=True, inline="always", error_model="numpy")
def _pair(i, j, k, pos, vel, omega, radius, mass, hist, par, periodic, h, hinv, L, dt, rolling, bonded, bcol):
    """Force on i (fx, fy), torques (ti, tj), Fn, friction & viscous dissipation, overlap ratio, touching,
    elastic energy, bond broken flag.  Updates hist[k]."""
    kn = par[0]
    ks = par[1]
    mu = par[2]
    beta = par[3]
    dx = pos[j, 0] - pos[i, 0]
    dy = pos[j, 1] - pos[i, 1]
    # minimum image, branch-free: d -= h round(h^-1 d); callers pass hinv = 0 (and L = 0) outside a
    # periodic cell, which leaves d unchanged (a branch here cost a factor of several in speed)
    n0 = np.floor(hinv[0, 0] * dx + hinv[0, 1] * dy + 0.5)
    n1 = np.floor(hinv[1, 0] * dx + hinv[1, 1] * dy + 0.5)
    dx -= h[0, 0] * n0 + h[0, 1] * n1
    dy -= h[1, 0] * n0 + h[1, 1] * n1
    ri = radius[i]
    rj = radius[j]
    rsum = ri + rj
    d2 = dx * dx + dy * dy
    is_bond = False
    if bonded:
        is_bond = hist[k, bcol] > 0.0
    if d2 >= rsum * rsum and not is_bond:
        hist[k, 0] = 0.0
        if rolling:
            hist[k, 1] = 0.0
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.0, 0
    dist = math.sqrt(d2)
    inv = 1.0 / dist
    nx = dx * inv
    ny = dy * inv
    ov = rsum - dist
    dvx = vel[j, 0] - vel[i, 0] + L[0, 0] * dx + L[0, 1] * dy
    dvy = vel[j, 1] - vel[i, 1] + L[1, 0] * dx + L[1, 1] * dy
    vn = dvx * nx + dvy * ny
    vt = -dvx * ny + dvy * nx - (omega[i] * ri + omega[j] * rj)
    fel = kn * ov
    fdamp = 0.0
    ddamp = 0.0
    if beta > 0.0:
        mi = mass[i]
        mj = mass[j]
        cn = 2.0 * beta * math.sqrt(mi * mj / (mi + mj) * kn)
        fdamp = -cn * vn
        ddamp = cn * vn * vn * dt
    fs = hist[k, 0] + ks * vt * dt
    dfric = 0.0
    broke = 0
    if is_bond:
        tn = hist[k, bcol]
        ts = hist[k, bcol + 1]
        if -fel >= tn or abs(fs) >= ts:
            hist[k, bcol] = 0.0
            hist[k, bcol + 1] = 0.0
            is_bond = False
            broke = 1
            if ov <= 0.0:
                hist[k, 0] = 0.0
                if rolling:
                    hist[k, 1] = 0.0
                return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.0, broke
    if not is_bond:
        cap = mu * fel
        if fs > cap:
            dfric = cap * (fs - cap) / ks
            fs = cap
        elif fs < -cap:
            dfric = cap * (-cap - fs) / ks
            fs = -cap
    hist[k, 0] = fs
    fn = fel + fdamp
    fx = -fn * nx - fs * ny
    fy = -fn * ny + fs * nx
    ti = ri * fs
    tj = rj * fs
    eel = 0.5 * fel * fel / kn + 0.5 * fs * fs / ks
    if rolling:
        rbar = ri * rj / rsum
        kr = par[5] * ks * rbar * rbar
        mr = hist[k, 1] - kr * (omega[i] - omega[j]) * dt
        cap_r = par[4] * rbar * max(fel, 0.0)
        if mr > cap_r:
            dfric += cap_r * (mr - cap_r) / kr
            mr = cap_r
        elif mr < -cap_r:
            dfric += cap_r * (-cap_r - mr) / kr
            mr = -cap_r
        hist[k, 1] = mr
        ti += mr
        tj -= mr
        eel += 0.5 * mr * mr / kr
    ratio = ov / min(ri, rj)
    return fx, fy, ti, tj, fn, dfric, ddamp, ratio, 1, eel, broke


@njit(cache=True, error_model="numpy")
def _serial_body(pos, vel, omega, radius, mass, a, b, hist, fn_out, par, periodic, h, hinv, L, dt,
                 force, torque, stats, rolling, bonded, bcol):
    dfr = 0.0
    dda = 0.0
    mx = 0.0
    worst = -1
    nc = 0
    eel = 0.0
    nb = 0
    for k in range(a.shape[0]):
        i = a[k]
        j = b[k]
        fx, fy, ti, tj, fn, df, dd, r, t, e, br = _pair(i, j, k, pos, vel, omega, radius, mass, hist, par,
                                                        periodic, h, hinv, L, dt, rolling, bonded, bcol)
        fn_out[k] = fn
        if t:
            force[i, 0] += fx
            force[i, 1] += fy
            force[j, 0] -= fx
            force[j, 1] -= fy
            torque[i] += ti
            torque[j] += tj
            dfr += df
            dda += dd
            nc += 1
            eel += e
            if r > mx or r != r:
                mx = r
                worst = k
        nb += br
    stats[0] = dfr
    stats[1] = dda
    stats[2] = mx
    stats[3] = worst
    stats[4] = nc
    stats[5] = eel
    stats[6] = nb


@njit(cache=True, error_model="numpy")
def _fast_range(lo, hi, pos, vel, omega, radius, mass, a, b, hist, fn_out, par, h, hinv, L, dt, force, torque,
                stats):
    """Fast path of ``_serial_body`` over pairs lo..hi-1 for the plain frictional model (no rolling, no bonds):
    the same physics written as one flat loop, about twice as fast as the general per-pair helper (a test
    checks that both give the same forces).  Scatters into force/torque: callers guarantee that no other
    thread touches the grains of these pairs."""
    kn = par[0]
    ks = par[1]
    mu = par[2]
    beta = par[3]
    dfr = 0.0
    dda = 0.0
    mx = 0.0
    worst = -1
    nc = 0
    eel = 0.0
    for ks_ in range(lo, hi):
        # unsigned indices: numba then skips the negative-index wrap-around test on every array access (the
        # loop starts at a run-time lo and i, j are loaded values, so LLVM cannot drop it), ~1/4 of the time
        k = np.uint64(ks_)
        i = np.uint64(a[k])
        j = np.uint64(b[k])
        dx = pos[j, 0] - pos[i, 0]
        dy = pos[j, 1] - pos[i, 1]
        n0 = np.floor(hinv[0, 0] * dx + hinv[0, 1] * dy + 0.5)
        n1 = np.floor(hinv[1, 0] * dx + hinv[1, 1] * dy + 0.5)
        dx -= h[0, 0] * n0 + h[0, 1] * n1
        dy -= h[1, 0] * n0 + h[1, 1] * n1
        ri = radius[i]
        rj = radius[j]
        rsum = ri + rj
        d2 = dx * dx + dy * dy
        if d2 >= rsum * rsum:
            hist[k, 0] = 0.0
            fn_out[k] = 0.0
            continue
        dist = math.sqrt(d2)
        inv = 1.0 / dist
        nx = dx * inv
        ny = dy * inv
        ov = rsum - dist
        dvx = vel[j, 0] - vel[i, 0] + L[0, 0] * dx + L[0, 1] * dy
        dvy = vel[j, 1] - vel[i, 1] + L[1, 0] * dx + L[1, 1] * dy
        vt = -dvx * ny + dvy * nx - (omega[i] * ri + omega[j] * rj)
        fel = kn * ov
        fn = fel
        if beta > 0.0:
            vn = dvx * nx + dvy * ny
            mi = mass[i]
            mj = mass[j]
            cn = 2.0 * beta * math.sqrt(mi * mj / (mi + mj) * kn)
            fn -= cn * vn
            dda += cn * vn * vn * dt
        fs = hist[k, 0] + ks * vt * dt
        cap = mu * fel
        if fs > cap:
            dfr += cap * (fs - cap) / ks
            fs = cap
        elif fs < -cap:
            dfr += cap * (-cap - fs) / ks
            fs = -cap
        hist[k, 0] = fs
        fn_out[k] = fn
        fx = -fn * nx - fs * ny
        fy = -fn * ny + fs * nx
        force[i, 0] += fx
        force[i, 1] += fy
        force[j, 0] -= fx
        force[j, 1] -= fy
        torque[i] += ri * fs
        torque[j] += rj * fs
        nc += 1
        eel += fel * fel + fs * fs * (kn / ks)
        r = ov / min(ri, rj)
        if r > mx or r != r:
            mx = r
            worst = ks_
    stats[0] = dfr
    stats[1] = dda
    stats[2] = mx
    stats[3] = worst
    stats[4] = nc
    stats[5] = 0.5 * eel / kn
    stats[6] = 0


@njit(cache=True, error_model="numpy")
def _fast_straddle(t, lo, hi, slist, nblk, base, pos, vel, omega, radius, mass, a, b, sh_old, sh_new, fn_out, par,
                   h, hinv, L, dt, force, torque, stats):
    """The pairs straddling two grain blocks, as seen from block t (``slist[lo:hi]``: indices of the pairs that
    touch block t, ascending): the arithmetic of ``_fast_range``, but each pair adds its force only to its
    grain in block t, so that the threads of both blocks can evaluate the pair concurrently (each pair is
    computed twice, once per side).  The shear force is read from ``sh_old[k - base]``, which nobody writes
    during the step; the thread of the block of grain a (the pair's owner) writes the new one to
    ``sh_new[k - base]``, writes ``fn_out[k]`` and counts the pair in ``stats`` (so that each pair is counted
    once).  With pairs taken in ascending order, a grain's forces are summed in the order of a serial pass
    over the straddling pairs after the block's own pairs."""
    kn = par[0]
    ks = par[1]
    mu = par[2]
    beta = par[3]
    N = pos.shape[0]
    dfr = 0.0
    dda = 0.0
    mx = 0.0
    worst = -1
    nc = 0
    eel = 0.0
    for q in range(lo, hi):
        ks_ = slist[q]
        k = np.uint64(ks_)               # unsigned indices: see _fast_range
        i = np.uint64(a[k])
        j = np.uint64(b[k])
        own = (np.int64(a[k]) * nblk) // N == t
        dx = pos[j, 0] - pos[i, 0]
        dy = pos[j, 1] - pos[i, 1]
        n0 = np.floor(hinv[0, 0] * dx + hinv[0, 1] * dy + 0.5)
        n1 = np.floor(hinv[1, 0] * dx + hinv[1, 1] * dy + 0.5)
        dx -= h[0, 0] * n0 + h[0, 1] * n1
        dy -= h[1, 0] * n0 + h[1, 1] * n1
        ri = radius[i]
        rj = radius[j]
        rsum = ri + rj
        d2 = dx * dx + dy * dy
        if d2 >= rsum * rsum:
            if own:
                sh_new[ks_ - base] = 0.0
                fn_out[k] = 0.0
            continue
        dist = math.sqrt(d2)
        inv = 1.0 / dist
        nx = dx * inv
        ny = dy * inv
        ov = rsum - dist
        dvx = vel[j, 0] - vel[i, 0] + L[0, 0] * dx + L[0, 1] * dy
        dvy = vel[j, 1] - vel[i, 1] + L[1, 0] * dx + L[1, 1] * dy
        vt = -dvx * ny + dvy * nx - (omega[i] * ri + omega[j] * rj)
        fel = kn * ov
        fn = fel
        if beta > 0.0:
            vn = dvx * nx + dvy * ny
            mi = mass[i]
            mj = mass[j]
            cn = 2.0 * beta * math.sqrt(mi * mj / (mi + mj) * kn)
            fn -= cn * vn
            if own:
                dda += cn * vn * vn * dt
        fs = sh_old[ks_ - base] + ks * vt * dt
        cap = mu * fel
        if fs > cap:
            if own:
                dfr += cap * (fs - cap) / ks
            fs = cap
        elif fs < -cap:
            if own:
                dfr += cap * (-cap - fs) / ks
            fs = -cap
        fx = -fn * nx - fs * ny
        fy = -fn * ny + fs * nx
        if own:
            sh_new[ks_ - base] = fs
            fn_out[k] = fn
            force[i, 0] += fx
            force[i, 1] += fy
            torque[i] += ri * fs
            nc += 1
            eel += fel * fel + fs * fs * (kn / ks)
            r = ov / min(ri, rj)
            if r > mx or r != r:
                mx = r
                worst = ks_
        else:
            force[j, 0] -= fx
            force[j, 1] -= fy
            torque[j] += rj * fs
    stats[0] = dfr
    stats[1] = dda
    stats[2] = mx
    stats[3] = worst
    stats[4] = nc
    stats[5] = 0.5 * eel / kn
    stats[6] = 0


@njit(cache=True, error_model="numpy")
def _fast_serial_body(pos, vel, omega, radius, mass, a, b, hist, fn_out, par, h, hinv, L, dt, force, torque, stats):
    """All pairs through ``_fast_range``."""
    _fast_range(0, a.shape[0], pos, vel, omega, radius, mass, a, b, hist, fn_out, par, h, hinv, L, dt, force,
                torque, stats)


@njit(cache=True)
def reduce_block_stats(cst, n, stats):
    """Combine per-block contact statistics: sums of columns 0, 1, 4, 5; the largest column 2 (NaN wins, so a
    blow-up is never hidden) with its grain index from column 3."""
    stats[:] = 0.0
    stats[3] = -1
    for c in range(n):
        stats[0] += cst[c, 0]
        stats[1] += cst[c, 1]
        if cst[c, 2] > stats[2] or cst[c, 2] != cst[c, 2]:
            stats[2] = cst[c, 2]
            stats[3] = cst[c, 3]
        stats[4] += cst[c, 4]
        stats[5] += cst[c, 5]


@njit(cache=True, parallel=True, error_model="numpy")
def _fast_blocks_parallel(pos, vel, omega, radius, mass, a, b, hist, fn_out, par, h, hinv, L, dt, force, torque,
                          stats, boff, nblk):
    """Parallel fast path by blocks of grains (atomic-free, no gather): pairs [boff[t], boff[t+1]) have both
    grains in grain block t, so blocks run concurrently with direct scatter; the pairs that straddle two
    blocks, [boff[nblk], boff[nblk+1]), run serially afterwards.  With spatially ordered grains the straddling
    pairs are a few per cent (block boundaries are lines through the sample)."""
    cst = np.zeros((nblk + 1, 8))
    for t in prange(nblk):
        _fast_range(boff[t], boff[t + 1], pos, vel, omega, radius, mass, a, b, hist, fn_out, par, h, hinv, L, dt,
                    force, torque, cst[t])
    _fast_range(boff[nblk], boff[nblk + 1], pos, vel, omega, radius, mass, a, b, hist, fn_out, par, h, hinv, L, dt,
                force, torque, cst[nblk])
    reduce_block_stats(cst, nblk + 1, stats)


@njit(cache=True, error_model="numpy")
def forces_serial(pos, vel, omega, radius, mass, a, b, hist, fn_out, par, periodic, h, hinv, L, dt,
                  force, torque, stats, rolling):
    """Frictional contacts (no bonds), serial: adds into force/torque."""
    if rolling:
        _serial_body(pos, vel, omega, radius, mass, a, b, hist, fn_out, par, periodic, h, hinv, L, dt,
                     force, torque, stats, rolling, False, 0)
    else:
        _fast_serial_body(pos, vel, omega, radius, mass, a, b, hist, fn_out, par, h, hinv, L, dt, force, torque,
                          stats)


@njit(cache=True, error_model="numpy")
def forces_bonded_serial(pos, vel, omega, radius, mass, a, b, hist, fn_out, par, periodic, h, hinv, L, dt,
                         force, torque, stats, rolling, bcol):
    """Contacts with contact bonds (bond strengths in hist[:, bcol:bcol+2]), serial."""
    _serial_body(pos, vel, omega, radius, mass, a, b, hist, fn_out, par, periodic, h, hinv, L, dt,
                 force, torque, stats, rolling, True, bcol)


@njit(cache=True, parallel=True, error_model="numpy")
def _parallel_body(pos, vel, omega, radius, mass, a, b, hist, fn_out, par, periodic, h, hinv, L, dt,
                   force, torque, stats, rolling, bonded, bcol, cf, off, ent, nchunk):
    P = a.shape[0]
    cst = np.zeros((nchunk, 8))
    chunk = (P + nchunk - 1) // nchunk
    for c in prange(nchunk):
        lo = c * chunk
        hi = min(P, lo + chunk)
        dfr = 0.0
        dda = 0.0
        mx = 0.0
        worst = -1
        nc = 0
        eel = 0.0
        nb = 0
        for k in range(lo, hi):
            fx, fy, ti, tj, fn, df, dd, r, t, e, br = _pair(a[k], b[k], k, pos, vel, omega, radius, mass, hist,
                                                            par, periodic, h, hinv, L, dt, rolling, bonded, bcol)
            fn_out[k] = fn
            cf[k, 0] = fx
            cf[k, 1] = fy
            cf[k, 2] = ti
            cf[k, 3] = tj
            dfr += df
            dda += dd
            nc += t
            eel += e
            nb += br
            if r > mx or r != r:
                mx = r
                worst = k
        cst[c, 0] = dfr
        cst[c, 1] = dda
        cst[c, 2] = mx
        cst[c, 3] = worst
        cst[c, 4] = nc
        cst[c, 5] = eel
        cst[c, 6] = nb
    N = force.shape[0]
    for g in prange(N):
        fx = 0.0
        fy = 0.0
        tq = 0.0
        for q in range(off[g], off[g + 1]):
            e = ent[q]
            k = e >> 1
            if e & 1:
                fx -= cf[k, 0]
                fy -= cf[k, 1]
                tq += cf[k, 3]
            else:
                fx += cf[k, 0]
                fy += cf[k, 1]
                tq += cf[k, 2]
        force[g, 0] += fx
        force[g, 1] += fy
        torque[g] += tq
    stats[:] = 0.0
    stats[3] = -1
    for c in range(nchunk):
        stats[0] += cst[c, 0]
        stats[1] += cst[c, 1]
        if cst[c, 2] > stats[2] or cst[c, 2] != cst[c, 2]:
            stats[2] = cst[c, 2]
            stats[3] = cst[c, 3]
        stats[4] += cst[c, 4]
        stats[5] += cst[c, 5]
        stats[6] += cst[c, 6]


@njit(cache=True, error_model="numpy")
def forces_parallel(pos, vel, omega, radius, mass, a, b, hist, fn_out, par, periodic, h, hinv, L, dt,
                    force, torque, stats, rolling, cf, off, ent, nchunk):
    """Frictional contacts with rolling resistance, parallel (pair pass + per-grain gather; no write races)."""
    _parallel_body(pos, vel, omega, radius, mass, a, b, hist, fn_out, par, periodic, h, hinv, L, dt,
                   force, torque, stats, rolling, False, 0, cf, off, ent, nchunk)


@njit(cache=True, error_model="numpy")
def forces_blocks_parallel(pos, vel, omega, radius, mass, a, b, hist, fn_out, par, h, hinv, L, dt, force, torque,
                           stats, boff, nblk):
    """Plain frictional contacts, parallel by grain blocks (see ``_fast_blocks_parallel``)."""
    _fast_blocks_parallel(pos, vel, omega, radius, mass, a, b, hist, fn_out, par, h, hinv, L, dt, force, torque,
                          stats, boff, nblk)


@njit(cache=True, error_model="numpy")
def forces_bonded_parallel(pos, vel, omega, radius, mass, a, b, hist, fn_out, par, periodic, h, hinv, L, dt,
                           force, torque, stats, rolling, bcol, cf, off, ent, nchunk):
    """Bonded contacts, parallel."""
    _parallel_body(pos, vel, omega, radius, mass, a, b, hist, fn_out, par, periodic, h, hinv, L, dt,
                   force, torque, stats, rolling, True, bcol, cf, off, ent, nchunk)


def contact_vectors(pos, radius, a, b, hist, fn, h=None):
    """Per-pair branch vectors l = x_b - x_a (min image), unit normals and the force on b (P,2) (numpy)."""
    d = pos[b] - pos[a]
    if h is not None:
        hinv = np.linalg.inv(h)
        s = d @ hinv.T
        s -= np.floor(s + 0.5)
        d = s @ np.asarray(h).T
    dist = np.sqrt((d ** 2).sum(1))
    n = d / np.where(dist > 0, dist, 1.0)[:, None]
    t = np.stack([-n[:, 1], n[:, 0]], axis=1)
    fs = hist[:, 0] if hist.shape[0] else np.zeros(0)
    f_on_b = fn[:, None] * n - fs[:, None] * t
    return d, n, f_on_b
