"""Time integration of the Biot u-p system: backward Euler and variable-step BDF2.

The mass balance is a first-order ODE in the fluid content Z = C u + Mp p (the momentum balance is algebraic).
With steps dt_n and ratio w = dt_n / dt_{n-1}, BDF2 reads (Hairer & Wanner II, sec. III.5; variable-step
coefficients of Grigorieff 1983):

    (a0 Z^{n+1} + a1 Z^n + a2 Z^{n-1}) / dt_n + Kp p^{n+1} = f_p,
    a0 = (1 + 2w)/(1 + w),  a1 = -(1 + w),  a2 = w^2/(1 + w)          (backward Euler: a0 = 1, a1 = -1, a2 = 0)

zero-stable for w < 1 + sqrt(2).  Start: the body is at rest before the load (Z = 0 for t < 0), and the
undrained response at t = 0+ keeps Z = 0 (Wang 2000 sec. 3.4), so the first BDF2 step uses the exact history
Z^0 = Z^{-1} = 0 (w = 1) and needs no special starter; its matrix is the constant-step one, so a uniform run
factors once.  The matrix depends on dt only through dt_eff = dt / a0; factorisations are cached by dt_eff.
Steps grow on a doubling ladder by default (each step held ``hold`` times, then doubled, mean growth
``growth``): a doubled step t_n - 2dt = t_{n-2} uses the constant-step formula with the stored state n-2, so a
level costs one factorisation; ``hold=1`` gives plain geometric growth.  Steps land exactly on the output
times (an output closer than two steps is reached by one or two equal steps).

Early-time cure (``first_step="auto"``).  When c dt / h^2 is small at a drained boundary, Taylor-Hood P2-P1
overshoots the pressure (by ~42 % at c dt/h^2 = 1e-4; BENCHMARKS.md; Murad & Loula 1994; Rodrigo, Gaspar, Hu &
Zikatanov 2016).  For such steps the mass equation gets the pressure-jump stabilisation
``beta int grad(p_t) . grad q`` with ``beta = b h^2 / (lam + 2G)`` per element (Aguilar, Gaspar, Lisbona &
Rodrigo 2008; Rodrigo et al. 2016 use b = 1/4 for P1-P1), discretised by the same BDF formula as Z with the
true pressure history (it moves fluid between nodes and sums to zero: no net source).  Measured on Terzaghi
(tests/verification/test_continuum_hardcases.py): plain P2-P1 overshoots 42 % for r = c dt/h^2 -> 0, 17-23 %
at r = 0.1, 3 % at r = 0.3 (BDF2) and nothing at r = 1; b = 1/4 keeps it below 0.2 % for all r <= 0.1 there,
but the layered bed (stiffness contrast 100, nearly incompressible water, drainage through a stiff permeable
layer) still overshoots 1.8 % with b = 1/4, 0.95 % with b = 1/2 and 0.03 % with b = 1, while b costs accuracy
later (Terzaghi L2 error at Tv = 0.01 after a stabilised start: 2.3e-4, 3.7e-4, 6.6e-4).  So b = 1/2 for
r <= 0.1, tapering linearly to 0 at r = 0.5 (``stabilisation_weight``), evaluated per element, so that only
elements with small c dt/h^2 (for example a soft clay layer next to a draining sand) are stabilised.
The overshoot is born in the sharp drained layer just after the load; once c t/h^2 = O(1) the layer spans
elements and plain steps stay bounded, while a cure kept on damps the physics: on Cryer's sphere (uniform
steps, c dt/h^2 ~ 0.04-0.13) it cut the centre-pressure (Mandel-Cryer) peak by 8.8 % on 3,072 DOFs and 2.5 %
on 20,604 DOFs.  So the weight also fades with the time since the load, per element: full while
c t/h^2 <= 0.05, tapering linearly to 0 at c t/h^2 = 0.4 (``STAB_T_ON``, ``STAB_T_OFF``), and the stabilised
content is written in conservative form, Zs^j = Z^j + L_{w_j} (p^j - p^0) with each level's own weights, so
that the fluid the stabilisation moved between nodes is handed back while the weight tapers (with the
stabilised form L_w dp/dt kept to the end, a stabilisation switched off leaves its redistribution in
place: a taper over c t/h^2 = 0.1-0.3 then still cut the Cryer peak by 3.5 %).  Measured (tests/verification):
Cryer peak -1.5 % (3,072 DOFs) and -0.0 % (20,604 DOFs) with this default; Terzaghi bounded within 0.1 %
for first steps c dt/h^2 = 1e-4 ... 0.3 (geometric and uniform steps); the layered bed 0.95 % above p0 as
before.  The cure is still visible early on coarse meshes (Cryer centre pressure 0.19 p0 too high at the
first output on 3,072 DOFs; within 2.4 % of the peak after half the peak time).  "Since the load" means
since t = 0: a load jump later in a run is not detected.  ``first_step="plain"`` switches the cure off.
A stabilised run starts from the computed undrained state.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from continuum.assembly import BiotProblem, BiotSystem
from continuum.errors import SolverError
from continuum.linear_solvers import StepSolver, choose_solver

log = logging.getLogger(__name__)

__all__ = ["solve", "Solution", "plan_steps", "bdf_coefficients"]

# stabilisation constants of the early-time cure (calibrated in tests/verification/test_continuum_hardcases.py)
STAB_C_BETA = 0.5
STAB_R_ON = 0.1     # full weight below this c dt / h^2
STAB_R_OFF = 0.5    # no stabilisation above it (plain P2-P1 overshoot < 0.5 % there)
# and it fades out with the time elapsed since the load: full weight while c t / h^2 <= STAB_T_ON, tapering
# linearly to 0 at STAB_T_OFF (calibrated on Cryer's sphere and Terzaghi, see the module docstring)
STAB_T_ON = 0.05
STAB_T_OFF = 0.4
# hold="auto" uses the doubling ladder on systems with at least this many DOFs (0: always; measured on
# Terzaghi, 160 cells: the same 4e-4 accuracy with 22 factorisations instead of 107 for plain geometric steps)
HOLD_AUTO_DOFS = 0
# default cap of the step: DT_MAX_FRACTION * L^2 / c (see default_dt_max)
DT_MAX_FRACTION = 0.01


@dataclass
class Solution:
    """Fields at the output times: pressure (nt, np) and displacement (nt, np, dim) at the mesh vertices,
    the full DOF vectors (u_dofs (nt, n_u), p_dofs (nt, n_p)), plate displacements {tag: (nt,)}, statistics and
    the per-step fluid volume balance ``volume_balance`` (arrays over steps [m^3 per unit thickness in 2D]):
    t, dt, storage_change (Z^{n+1} - Z^n summed), storage_rate_dt (the scheme's storage rate times dt),
    inflow_flux (Flux BCs and gravity), inflow_drained (consistent flux through Drained boundaries), residual
    (storage_rate_dt - inflows), relative (|residual| / the largest volume a step has moved so far),
    relative_step (|residual| / that step's own largest term; grows as rates fade) and cumulative_relative
    (|sum of residuals| / total volume moved so far)."""

    times: np.ndarray
    points: np.ndarray
    pressure: np.ndarray
    displacement: np.ndarray
    u_dofs: np.ndarray
    p_dofs: np.ndarray
    plate_displacement: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)
    volume_balance: dict = field(default_factory=dict)
    system: BiotSystem | None = field(default=None, repr=False)

    def pressure_at(self, x, it=-1):
        """Pressure interpolated (P1) at points x (n, dim) at output index ``it``."""
        return _probe(self.system.pb, self.p_dofs[it], x)

    def displacement_at(self, x, it=-1):
        """Displacement interpolated (P2) at points x (n, dim) at output index ``it`` -> (n, dim)."""
        return _vec_probe(self.system, self.u_dofs[it], x)


def _probe(basis, dofs, x):
    P = basis.probes(np.atleast_2d(np.asarray(x, float)).T)
    return P @ dofs


def _vec_probe(sysm, u, x):
    P = sysm.ub.probes(np.atleast_2d(np.asarray(x, float)).T)
    # probes of a vector basis return the components stacked: (dim * n, N)
    out = P @ u
    n = np.atleast_2d(x).shape[0]
    return out.reshape(sysm.dim, n).T


def bdf_coefficients(scheme, dt, dt_prev):
    if scheme == "backward-euler" or dt_prev is None:
        return 1.0, -1.0, 0.0
    w = dt / dt_prev
    return (1.0 + 2.0 * w) / (1.0 + w), -(1.0 + w), w * w / (1.0 + w)


def plan_steps(out_times, dt0=None, growth=1.2, n_steps=None, dt_max=np.inf, hold=1):
    """Step end times landing on every positive output time.

    ``hold == 1``: geometric steps growing by ``growth`` (capped at ``dt_max``).  ``hold >= 2``: a ladder:
    each step is held for ``hold`` steps and then doubled, so that BDF2 can double with the stored history
    (t_n - 2 dt = t_{n-2}) and every level costs one factorisation.  An output time closer than two steps is
    reached by one or two equal steps.  Consecutive step ratios stay below 2.4 (BDF2 is zero-stable below
    1 + sqrt(2)).  ``n_steps``: uniform steps over [0, times[-1]] with the output times added to the grid."""
    out = np.asarray(out_times, float)
    T = float(out[-1])
    if n_steps is not None:
        n = int(n_steps)
        if n < 1:
            raise ValueError(f"n_steps = {n_steps!r}: expected an integer >= 1")
        grid = np.linspace(0.0, T, n + 1)[1:]
        ends = np.union1d(grid, out)
        # drop grid points closer than 1e-9 T to an output time (keep the output time)
        keep = np.ones(len(ends), bool)
        for i in range(len(ends) - 1):
            if ends[i + 1] - ends[i] < 1e-9 * T and ends[i] not in out:
                keep[i] = False
        return ends[keep]
    hold = max(int(hold), 1)
    if hold == 1 and not 1.0 <= growth < 2.4:
        raise ValueError(f"growth = {growth!r}: expected 1 <= growth < 2.4 (BDF2 zero-stability needs step "
                         f"ratios below 1 + sqrt(2))")
    level = float(dt0) if dt0 is not None else out[0] / 8.0
    if not level > 0:
        raise ValueError(f"dt0 = {dt0!r}: expected > 0 s")
    ends, t, count, prev = [], 0.0, 0, None
    jump = growth if hold == 1 else 2.0
    for tout in out:
        while t < tout * (1 - 1e-12):
            if count >= hold:
                level = min(level * jump, max(dt_max, level))
                count = 0
            step = level if prev is None else min(level, jump * prev)
            rem = tout - t
            n = int(np.ceil(rem / step * (1 - 1e-9)))
            if n <= 2:
                h = rem / n
                for k in range(n):
                    t = tout if k == n - 1 else t + h
                    ends.append(t)
                prev = h
                count += n
            else:
                t += step
                ends.append(t)
                prev = step
                count += 1
    return np.asarray(ends)


def stabilisation_weight(r, rt=0.0):
    """Weight b of the pressure-jump stabilisation for an element with c dt / h^2 = r and c t / h^2 = rt
    (t: time elapsed since the load; arrays or scalars): STAB_C_BETA for r <= STAB_R_ON, tapering linearly
    to 0 at STAB_R_OFF, times a factor 1 for rt <= STAB_T_ON tapering linearly to 0 at STAB_T_OFF."""
    f = (STAB_R_OFF - np.asarray(r, float)) / (STAB_R_OFF - STAB_R_ON)
    g = (STAB_T_OFF - np.asarray(rt, float)) / (STAB_T_OFF - STAB_T_ON)
    return STAB_C_BETA * np.clip(f, 0.0, 1.0) * np.clip(g, 0.0, 1.0)


def _step_ratio(sysm, dt):
    """min over elements at drained boundaries of c dt / h^2 (inf without drained boundaries)."""
    e = sysm.drained_elements
    if len(e) == 0:
        return np.inf
    return float(np.min(sysm.coef["c"][e] * dt / sysm.h[e] ** 2))


def default_dt_max(sysm, fraction=DT_MAX_FRACTION):
    """fraction * L^2 / c_mean: L the largest extent of the mesh, c_mean the volume-mean consolidation
    coefficient (caps the geometric growth so that the slow late-time decay stays accurate)."""
    p = sysm.problem.mesh.mesh.p
    L = float(np.max(np.ptp(p, axis=1)))
    w = sysm.h ** sysm.dim
    c = float(np.sum(w * sysm.coef["c"]) / np.sum(w))
    return fraction * L * L / c


def solve(problem: BiotProblem, times, scheme="bdf2", dt0=None, growth=1.2, n_steps=None, initial="undrained",
          linear_solver="auto", first_step="auto", rtol=1e-10, dt_max="auto", start="be", hold="auto",
          progress=None):
    """Integrate the Biot problem to the output ``times`` [s] (t = 0 gives the initial state).

    problem: a BiotProblem, or an already assembled BiotSystem (reuses the assembly across solves).
    scheme: "bdf2" (default, variable-step, second order) or "backward-euler".
    dt0: first step [s] (default times[first > 0] / 8); growth: mean step growth (1 <= growth < 2.4);
    dt_max: cap of the growing steps ("auto": DT_MAX_FRACTION L^2 / c_mean, see default_dt_max; None: no cap);
    n_steps: uniform steps over [0, times[-1]] instead (output times are added to the grid).
    hold: 1 = geometric steps; >= 2 = a doubling ladder holding each step ``hold`` times (one factorisation
    per level, BDF2 doubling from the stored history); "auto" (default): round(log 2 / log growth), the same
    mean growth (1 below HOLD_AUTO_DOFS DOFs, currently 0).
    Accuracy (Terzaghi, 160 cells, outputs at Tv = 0.01, 0.1, 1): the defaults (dt0 = t1/8, growth 1.2)
    give relative L2 pressure errors 3e-3, 1.3e-3, 5e-4 with 109 steps and 9 factorisations; dt0 = t1/500
    with growth 1.07 gives 3.7e-4, 3.0e-4, 5.4e-4 with 181 steps and 22 factorisations (tests/verification).
    initial: "undrained" (t = 0 output = undrained response to the load at t = 0+) or "rest" (zeros).
    first_step: "auto" (early-time cure: elements with c dt/h^2 < STAB_R_OFF and c t/h^2 < STAB_T_OFF get
    the pressure-jump stabilisation, see module docstring; "stabilised" is an alias) or "plain" (no cure).
    start: how BDF2 starts: "be" (default; one backward-Euler step, ten times more accurate after a step load,
    one more factorisation in a uniform run) or "rest" (exact rest history Z = 0 for t < 0: the same matrix
    as the following constant steps, so a uniform run factors once).
    linear_solver: "auto" (direct unless continuum.iterative.fits_direct says the factor would not fit),
    "direct" or "iterative"; rtol: tolerance of the iterative solver and of the direct solver's refinement.
    progress: optional callable ``progress(i, t)`` called when output i (time t) is reached.
    Returns a :class:`Solution`; ``stats`` holds n_dofs, n_steps, n_factorisations, assembly_s, factor_s,
    solve_s, wall_s and more.
    """
    wall0 = time.perf_counter()
    if scheme not in ("bdf2", "backward-euler"):
        raise ValueError(f"scheme = {scheme!r}: expected 'bdf2' or 'backward-euler'")
    if initial not in ("undrained", "rest"):
        raise ValueError(f"initial = {initial!r}: expected 'undrained' or 'rest'")
    if start not in ("rest", "be"):
        raise ValueError(f"start = {start!r}: expected 'rest' (BDF2 with the exact rest history) or 'be' "
                         f"(one backward-Euler step)")
    if first_step not in ("auto", "stabilised", "plain"):
        raise ValueError(f"first_step = {first_step!r}: expected 'auto', 'stabilised' or 'plain'")
    times = np.atleast_1d(np.asarray(times, float))
    if times.size == 0 or np.any(~np.isfinite(times)) or np.any(times < 0) or np.any(np.diff(times) <= 0):
        raise ValueError(f"times = {times!r}: expected a non-empty increasing array of times >= 0 s")
    sysm = problem if isinstance(problem, BiotSystem) else BiotSystem(problem)
    out_pos = times[times > 0]
    if isinstance(dt_max, str):
        if dt_max != "auto":
            raise ValueError(f"dt_max = {dt_max!r}: expected 'auto', None or a time step > 0 s")
        dt_max = default_dt_max(sysm)
    elif dt_max is None:
        dt_max = np.inf
    if hold == "auto":   # a doubling ladder with the same mean growth (one factorisation per level)
        hold = 1 if (sysm.N < HOLD_AUTO_DOFS or growth <= 1.0) else max(2, int(round(np.log(2.0) /
                                                                                   np.log(growth))))
    ends = (plan_steps(out_pos, dt0=dt0, growth=growth, n_steps=n_steps, dt_max=dt_max, hold=hold)
            if out_pos.size else np.zeros(0))

    cond = sysm.condensed()
    nnz = sysm.M0.nnz
    kind = choose_solver(linear_solver, sysm.N, sysm.dim, nnz)
    solver = StepSolver(kind, cond.n_u, rtol=rtol)
    log.info("Biot solve: %d DOFs (%d fixed), %d steps, scheme %s, %s solver", sysm.N, len(cond.ci), len(ends),
             scheme, kind)

    def bweight(dt, t_end):
        """Element weights of the stabilisation for a step dt ending at t_end [s after the load at t = 0]
        (None: no stabilisation)."""
        if first_step == "plain" or len(sysm.drained_elements) == 0:
            return None
        ch2 = sysm.coef["c"] / sysm.h ** 2
        w = stabilisation_weight(ch2 * dt, ch2 * t_end)
        return w if np.any(w > 0) else None

    b_first = bweight(ends[0], ends[0]) is not None if len(ends) else False
    nt, npv = len(times), sysm.problem.mesh.mesh.nvertices
    P = np.zeros((nt, npv))
    U = np.zeros((nt, npv, sysm.dim))
    Ud = np.zeros((nt, sysm.n_uf))
    Pd = np.zeros((nt, sysm.n_p))
    plates = {bc.tag: np.zeros(nt) for bc, _ in sysm.plates}

    def record(i, x):
        if progress is not None:
            progress(i, float(times[i]))
        u, p = sysm.expand(x)
        Ud[i], Pd[i] = u, p
        U[i], P[i] = sysm.vertex_fields(u, p)
        for k, (bc, _) in enumerate(sysm.plates):
            plates[bc.tag][i] = x[sysm.plate_index[k]]

    # initial (undrained) state: needed for output at t = 0 and as the history of a stabilised first step
    x0 = np.zeros(sysm.N)
    need_undrained = initial == "undrained" and (times[0] == 0.0 or b_first)
    if need_undrained:
        fixed_u = sysm.fixed.copy()
        fixed_u[sysm.n_ur:] = False
        cu = sysm.condensed(fixed_u)
        fu, _ = sysm.loads(0.0)
        rhs = np.concatenate([fu, np.zeros(sysm.n_p)])
        xc = sysm.constrained_values(0.0, drained=False)[cu.ci]
        key = ("undrained",)
        solver_u = StepSolver(choose_solver(linear_solver, sysm.N, sysm.dim, nnz), cu.n_u, rtol=rtol)
        solver_u.prepare(key, lambda: cu.matrix(0.0))
        x0 = cu.unscale(solver_u.solve(key, cu.rhs(rhs, xc, 0.0)), xc)
        solver.n_factorisations += solver_u.n_factorisations
        solver.factor_s += solver_u.factor_s
        solver.solve_s += solver_u.solve_s
    if times[0] == 0.0:
        record(0, x0 if initial == "undrained" else np.zeros(sysm.N))

    # history: x^n, x^{n-1} (rest before t = 0) and their fluid contents
    x_n, x_nm1 = x0, x0.copy()
    Z_n = sysm.fluid_content(x_n)
    Z_nm1 = np.zeros_like(Z_n)
    x_nm2, Z_nm2 = x_nm1, Z_nm1
    nur = sysm.n_ur
    # stabilisation content S = L_w (p - p^0) of each history level (zero at and before t = 0)
    P0 = x0[nur:].copy()
    S_n = np.zeros_like(Z_n)
    S_nm1, S_nm2 = S_n, S_n
    t, dt_prev, dt_prev2 = 0.0, None, None
    n_doubling = 0
    bal = {k: np.zeros(len(ends)) for k in ("t", "dt", "storage_change", "storage_rate_dt", "inflow_flux",
                                             "inflow_drained", "residual", "relative")}
    out_index = {float(tt): i for i, tt in enumerate(times)}
    n_stab = 0
    for k, t_new in enumerate(ends):
        dt = t_new - t
        xh, Zh, Sh = x_nm1, Z_nm1, S_nm1                        # the second history level
        if scheme == "bdf2" and k == 0 and start == "rest":
            a0, a1, a2 = bdf_coefficients("bdf2", dt, dt)        # exact rest history Z^0 = Z^-1 = 0
        elif (scheme == "bdf2" and dt_prev2 is not None and abs(dt - 2.0 * dt_prev) <= 1e-9 * dt
              and abs(dt_prev - dt_prev2) <= 1e-9 * dt):
            # step doubling: t_n - dt = t_{n-2} exactly, so the constant-step BDF2 formula applies with the
            # stored state n-2 (same matrix as the following constant steps of the new level)
            a0, a1, a2 = bdf_coefficients("bdf2", dt, dt)
            xh, Zh, Sh = x_nm2, Z_nm2, S_nm2
            n_doubling += 1
        else:
            a0, a1, a2 = bdf_coefficients(scheme, dt, dt_prev)
        tau = dt / a0
        w = bweight(dt, t_new)
        Lw = None
        fu, fp = sysm.loads(t_new)
        # stabilised content Zs = Z + S, S^j = L_{w_j} (p^j - p^0) with each level's own weights; the new
        # level's S^{n+1} = L_w p^{n+1} - L_w p^0 (its first part is in the matrix, the second moves here)
        Zs_n, Zs_nm1 = Z_n + S_n, Zh + Sh
        if w is not None:
            n_stab += 1
            Lw = sysm.stab_matrix(w)
            LP0 = Lw @ P0
            Zs_n = Zs_n + LP0
            Zs_nm1 = Zs_nm1 + LP0
        rhs_p = -tau * fp + (a1 * Zs_n + a2 * Zs_nm1) / a0
        rhs = np.concatenate([fu, rhs_p])
        xc = sysm.constrained_values(t_new)[cond.ci]
        key = (float(f"{tau:.10e}"), w.tobytes() if w is not None else b"")
        solver.prepare(key, lambda: cond.matrix(tau, w))
        x = cond.unscale(solver.solve(key, cond.rhs(rhs, xc, tau, w),
                                      x0=cond.restrict(x_n) if kind == "iterative" else None), xc)
        if not np.all(np.isfinite(x)):
            raise SolverError(f"step {k} to t = {t_new:.6g} s produced non-finite values (dt = {dt:.3g} s)")
        Z = sysm.fluid_content(x)
        # volume balance in rate form: R = D_t Zs + Kp p - f_p per pressure row
        p = x[nur:]
        # differences first (a0 + a1 + a2 = 0), so that late small changes are not lost to round-off
        dZ, dZh = Z - Z_n, Z_n - Zh
        fixed_p = sysm.fixed[nur:]
        S = Lw @ (p - P0) if Lw is not None else np.zeros_like(Z)
        dZs = dZ + (S - S_n)
        dZsh = dZh + (S_n - Sh)
        R = (a0 * dZs - a2 * dZsh) / dt + sysm.Kp @ p - fp
        rate = (a0 * dZ.sum() - a2 * dZh.sum()) / dt
        q_in = fp.sum()
        d_in = R[fixed_p].sum()
        res = rate - q_in - d_in
        scale = max(abs(rate), abs(q_in) + abs(d_in), 1e-300)
        for name, v in (("t", t_new), ("dt", dt), ("storage_change", dZ.sum()),
                        ("storage_rate_dt", rate * dt), ("inflow_flux", q_in * dt), ("inflow_drained", d_in * dt),
                        ("residual", res * dt), ("relative", abs(res) / scale)):
            bal[name][k] = v
        x_nm2, x_nm1, x_n = x_nm1, x_n, x
        Z_nm2, Z_nm1, Z_n = Z_nm1, Z_n, Z
        S_nm2, S_nm1, S_n = S_nm1, S_n, S
        dt_prev2, dt_prev, t = dt_prev, dt, t_new
        i = out_index.get(float(t_new))
        if i is not None:
            record(i, x)
    moved = np.cumsum(np.abs(bal["inflow_flux"]) + np.abs(bal["inflow_drained"]))
    bal["cumulative_relative"] = np.abs(np.cumsum(bal["residual"])) / np.maximum(moved, 1e-300)
    # per step, relative to the largest volume any step has moved so far (scale-stable when rates fade)
    vmax = np.maximum.accumulate(np.maximum(np.abs(bal["storage_rate_dt"]),
                                            np.abs(bal["inflow_flux"]) + np.abs(bal["inflow_drained"])))
    bal["relative_step"] = bal["relative"]
    bal["relative"] = np.abs(bal["residual"]) / np.maximum(vmax, 1e-300)
    wall = time.perf_counter() - wall0
    stats = dict(n_dofs=int(sysm.n_uf + sysm.n_p), n_free=int(sysm.N - len(cond.ci)), n_u_dofs=int(sysm.n_uf),
                 n_p_dofs=int(sysm.n_p), n_steps=int(len(ends)), n_factorisations=int(solver.n_factorisations),
                 n_stabilised_steps=int(n_stab), n_doubling_steps=int(n_doubling), assembly_s=float(sysm.assembly_s), factor_s=float(solver.factor_s),
                 solve_s=float(solver.solve_s), wall_s=float(wall),
                 linear_solver=kind, scheme=scheme, assembly_parts=dict(sysm.timings),
                 condense_s=float(cond.setup_s), n_refinements=int(solver.n_refinements), first_step_ratio=float(_step_ratio(sysm, ends[0]))
                 if len(ends) else np.inf)
    log.info("Biot solve done: %s", stats)
    return Solution(times=times, points=sysm.problem.mesh.points, pressure=P, displacement=U, u_dofs=Ud,
                    p_dofs=Pd, plate_displacement=plates, stats=stats, volume_balance=bal, system=sysm)
