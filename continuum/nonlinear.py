"""Stress-dependent Biot consolidation: Taylor-Hood P2-P1, BDF2, Picard iteration on the material state.

Unknowns: the displacement u from the initial (geostatic) state and the excess pore pressure p.  Tension
positive in the solver; the tables (:mod:`continuum.tables`) use the vertical effective stress sigma'_v
(compression positive, vertical = the last coordinate).  Per integration point the state is sigma'_v, the
largest sigma'_v seen (sigma'_max) and the effective-stress increment tensor since the initial state.

Constitutive law (incremental, hypoelastic; Wood 1990 ch. 3): over a step the effective-stress increment is

    d sigma' = lam_s tr(d eps) I + 2 G_s d eps,   lam_s = K' E_s,  2 G_s = (1 - K') E_s,

so that an oedometric increment gives d sigma'_v = E_s e and d sigma'_h = K' d sigma'_v, with the vertical strain
measure e = -(K' sum_h d eps_hh + d eps_vv) (compression positive) and K' = dk0 of the table (k0 without dk0),
evaluated at the start of the step (explicit: a K' jumping between the branches would stall the iteration; K'
only sets the lateral stress of an oedometric column).  E_s is the *secant* modulus of the step, (sigma'_v,n+1 - sigma'_v,n) / e, with
sigma'_v,n+1 the exact integral of d sigma'_v / d eps = E_oed(sigma'_v) over the step on the reloading branch
up to sigma'_max and the virgin branch beyond (``StressTable.update_stress``).  A converged step therefore
satisfies the table's tangent law d sigma'_v / d eps = E_oed(sigma'_v) exactly (no step-size error in the
constitutive integration); a tangent E_oed(sigma'_n) would be first order in the strain increment.  The
tangent at the step midpoint replaces the secant when |d sigma'_v| <= 1e-6 |sigma'_v| (0/0).

Fluid (rigid grains: the stress side carries the full pore pressure, alpha = 1; a volumetric strain expels the
storage factor b of fluid):

    Z^{n+1} = Z^n + int q (b_mid div(u^{n+1} - u^n) + (p^{n+1} - p^n) / M_mid)
    (a0 Z^{n+1} + a1 Z^n + a2 Z^{n-1}) / dt + int (k(sigma'^{n+1}) / mu) grad p^{n+1} . grad q = f_p

(b and M at the step midpoint: the content increment is second order; k at the end of the step: BDF2 evaluates
the flux implicitly), with the variable-step BDF2 coefficients of ``continuum.timestepping`` and one backward
Euler step after the undrained start, as the linear solver does.  Momentum:
int sigma'(u) : eps(v) - int p div v = f(t).v.  With a constant table this is the linear solver's system (the
mass rows are b times those of the symmetric material alpha = 1, M' = b M, k' = k / b).

Iteration (Zienkiewicz & Taylor vol. 1 ch. 3; Crisfield 1991 ch. 9): with the material m(x) evaluated at the
current iterate x, the residual r(x) of the step's equations (momentum with the exactly integrated stress; the
BDF2 mass balance with b, M, k of x) is formed element by element; until ||r_u|| / scale_u and ||r_p|| / scale_p
(the norms of the terms of each block, free rows) are below ``rtol``, x += J^-1 r with J the Newton matrix of the
solid (elasticity with the tangent E_oed(sigma'_n+1): the derivative of the integrated stress, exact in
oedometric strain; the secant where a step ends within KINK_BAND of sigma'_max from below, where E_oed jumps
between the branches) and of the Darcy term through k(sigma'_n+1), and Picard in b and M.  A step that raises
the residual is halved (backtracking, up to 6 times).  Near a branch kink convergence is linear (up to ~100
iterations in the first steps of a load beyond sigma'_max).  Iteration counts and residual histories are kept
per step.  J is not symmetric; it is solved by SuperLU after Dirichlet elimination and the pressure scaling of
the linear solver.  The early-time stabilisation of the linear solver is not applied: keep c dt0 / h^2 >~ 0.3
at a drained face (the P2-P1 pressure overshoot is below 3 % there; ``continuum.timestepping``).

History and BDF2: variable-step BDF2 is not monotone; after a load jump taken with a large step (or with step
growth 1.3) it overshoots sigma' transiently, and a history-dependent material keeps the overshoot as a larger
sigma'_max (measured: 0.5 % extra settlement with growth 1.3, 4e-5 with growth 1.1 and dt_max = 0.01 H^2/c;
0.15 % when a reload beyond sigma'_max starts with a step of 0.1 H^2/c).  Use growth <= 1.1, small steps after
load changes, or backward Euler when the history matters.

Initial state: sigma'_v0 from ``TableProblem.initial_stress`` (a geostatic profile: the excess formulation, in
which the initial stress balances the buoyant self-weight and the initial surcharge, so neither appears as a
load), sigma'_max,0 from ``initial_max`` (default: the table's preconsolidation or OCR), u = 0, p = 0.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

from continuum.assembly import BiotProblem, BiotSystem
from continuum.boundary import RigidPlate
from continuum.errors import MaterialError, SolverError
from continuum.material import BiotMaterial
from continuum.meshes import TaggedMesh
from continuum.nonlinear_kernel import _Kernel, _State
from continuum.tables import StressTable
from continuum.timestepping import DT_MAX_FRACTION, bdf_coefficients, plan_steps

log = logging.getLogger(__name__)

__all__ = ["TableProblem", "NonlinearSolution", "solve_nonlinear"]



@dataclass
class TableProblem:
    """A Biot problem with stress-table materials: ``tables`` {region: StressTable} (or {"all": table}),
    ``bcs`` (Displacement, Traction, Drained, Flux), ``initial_stress`` sigma'_v0 [Pa] as a number or a callable
    of the vertical coordinate (array, m), ``initial_max`` the same for sigma'_max,0 (None: the table's
    ``initial_max``), fluid ``viscosity_pa_s``."""

    mesh: TaggedMesh
    tables: dict
    bcs: list
    initial_stress: object = 0.0
    initial_max: object = None
    viscosity_pa_s: float = 1e-3

    def __post_init__(self):
        if isinstance(self.tables, StressTable):
            self.tables = {"all": self.tables}
        for name, t in self.tables.items():
            if not isinstance(t, StressTable):
                raise MaterialError(f"tables[{name!r}] = {t!r}: expected a continuum.StressTable")
            if t.dim not in (1, self.mesh.dim):
                raise MaterialError(f"tables[{name!r}] ({t.source}) has a {t.dim}D permeability on a "
                                    f"{self.mesh.dim}D mesh: expected (n,), (n, 1, 1) or (n, {self.mesh.dim}, "
                                    f"{self.mesh.dim})")
        if any(isinstance(bc, RigidPlate) for bc in self.bcs):
            raise MaterialError("TableProblem: RigidPlate is not supported by the nonlinear solver")
        if not (np.isfinite(self.viscosity_pa_s) and self.viscosity_pa_s > 0):
            raise MaterialError(f"viscosity_pa_s = {self.viscosity_pa_s!r}: expected > 0 Pa s")

    def placeholder(self) -> BiotProblem:
        """A linear BiotProblem with each table's values at its lowest level (DOF and load bookkeeping only)."""
        mats = {}
        for name, t in self.tables.items():
            E, k0 = float(t.constrained_modulus_pa[0]), float((t.dk0 if t.dk0 is not None else t.k0)[0])
            b = float(t.storage_factor[0])
            kk = float(np.trace(t.permeability_m2[0]) / t.dim)
            mats[name] = BiotMaterial.from_lame(k0 * E, 0.5 * (1 - k0) * E, alpha=1.0, M=b * t.biot_modulus_pa[0],
                                                permeability=kk / b, viscosity=self.viscosity_pa_s,
                                                dim=self.mesh.dim, check=False)
        return BiotProblem(self.mesh, mats, self.bcs)


@dataclass
class NonlinearSolution:
    """Fields at the output times: vertex ``pressure`` (nt, np), ``displacement`` (nt, np, dim); element means of
    sigma'_v (``sigma_v`` (nt, E)) and of sigma'_max (``sigma_max`` (nt, E)), their initial values
    ``sigma_v0`` (E,); per step: ``step_times``, ``iterations`` (linear solves) and ``residuals`` (list of the
    residual histories); ``stats``."""

    times: np.ndarray
    points: np.ndarray
    pressure: np.ndarray
    displacement: np.ndarray
    sigma_v: np.ndarray
    sigma_max: np.ndarray
    sigma_v0: np.ndarray
    step_times: np.ndarray
    iterations: np.ndarray
    residuals: list
    initial_iterations: int = 0
    stats: dict = field(default_factory=dict)
    system: BiotSystem | None = field(default=None, repr=False)


def _norm(v, free):
    return float(np.linalg.norm(v[free]))


class _Stepper:
    """One nonlinear step (or the undrained start) by Picard iteration; holds the committed state."""

    def __init__(self, ker: _Kernel, state: _State, rtol, max_iterations):
        self.k, self.st, self.rtol, self.max_it = ker, state, rtol, max_iterations
        self.Fint = np.zeros(ker.sysm.n_uf)

    def run(self, t_new, tau, hist, Z_n, x_n, x_guess, fixed, drained):
        """Solve the step to t_new: the mass rows read Z^{n+1} + tau Kp p = tau f_p - hist.  Returns
        (x, Z^{n+1}, material, residual history)."""
        k, sysm = self.k, self.k.sysm
        nu = sysm.n_uf
        free = ~fixed
        fu_, fp = sysm.loads(t_new)
        fu = np.asarray(fu_)[:nu]
        x = x_guess.copy()
        ci = np.nonzero(fixed)[0]
        x[ci] = sysm.constrained_values(t_new, drained=drained)[ci]
        fi = np.nonzero(free)[0]
        Df = k.D[fi]
        un_el, pn_el = x_n[:nu][k.ud], x_n[nu:][k.pd]
        s_prev = self.st.s
        hist_res = []
        res_prev, step, x_prev, delta, s_keep = np.inf, 1.0, None, None, s_prev
        for it in range(8 * (self.max_it + 1)):
            du = x[:nu] - x_n[:nu]
            mat = k.material(self.st, k.grad_u(du), s_prev)
            s_prev = mat["s_new"]
            KA, KCb, KM, KK, J = k.blocks(mat, x[nu:], tau)
            u_el, p_el = x[:nu][k.ud], x[nu:][k.pd]
            A_du = k.internal_force(k.stress_increment(mat, k.grad_u(du)))
            Ct_p = k.apply(k.KC1.transpose(0, 2, 1), p_el, k.ud, nu)
            Cb_du = k.apply(KCb, u_el - un_el, k.pd, sysm.n_p)
            M_dp = k.apply(KM, p_el - pn_el, k.pd, sysm.n_p)
            Kp_p = tau * k.apply(KK, p_el, k.pd, sysm.n_p)
            r_u = fu - self.Fint - A_du + Ct_p
            Z = Z_n + Cb_du + M_dp
            r_p = Z + Kp_p - tau * fp + hist
            fu_free, fp_free = free[:nu], free[nu:]
            su = _norm(fu, fu_free) + _norm(self.Fint, fu_free) + _norm(A_du, fu_free) + _norm(Ct_p, fu_free)
            sp_ = (_norm(Z_n, fp_free) + _norm(Cb_du, fp_free) + _norm(M_dp, fp_free) + _norm(Kp_p, fp_free)
                   + _norm(tau * fp, fp_free) + _norm(hist, fp_free))
            res = max(_norm(r_u, fu_free) / max(su, 1e-300), _norm(r_p, fp_free) / max(sp_, 1e-300))
            if res > self.rtol and res > res_prev and step > 1.0 / 64:
                # backtracking: the full step raised the residual (a kink of E_oed at sigma'_max, strong
                # stiffening): halve it and re-evaluate (not counted as an iteration)
                step *= 0.5
                x = x_prev + step * delta
                s_prev = s_keep
                continue
            n_solves = len(hist_res)
            hist_res.append(res)
            if res <= self.rtol:
                return x, Z, mat, hist_res, A_du
            if n_solves == self.max_it:
                break
            if getattr(k, "ff_fixed", None) is None or not np.array_equal(k.ff_fixed, fixed):
                k.set_free(fixed)
            r = np.concatenate([r_u, r_p])[fi]
            try:
                y = spla.splu(k.matrix(KA, KCb, KM, KK, J, tau)).solve(Df * r)
            except RuntimeError as exc:
                raise SolverError(f"step to t = {t_new:.6g} s: singular step matrix ({exc})") from None
            x_prev, delta, res_prev, step, s_keep = x.copy(), np.zeros_like(x), res, 1.0, s_prev
            delta[fi] = Df * y
            x = x + delta
            if not np.all(np.isfinite(x)):
                raise SolverError(f"step to t = {t_new:.6g} s produced non-finite values")
        raise SolverError(f"step to t = {t_new:.6g} s: Picard iteration did not converge in {self.max_it} "
                          f"iterations (residuals {', '.join(f'{r:.2e}' for r in hist_res[-5:])}; rtol = "
                          f"{self.rtol:g}); try smaller steps (dt0, growth, dt_max)")

    def commit(self, x, x_n, mat, A_du):
        k, nu = self.k, self.k.sysm.n_uf
        deps = k.grad_u(x[:nu] - x_n[:nu])
        self.st.dsig = self.st.dsig + k.stress_increment(mat, deps)
        self.st.s = mat["s_new"]
        self.st.smax = np.maximum(self.st.smax, mat["s_new"])
        self.Fint = self.Fint + A_du


def _initial_state(ker: _Kernel, problem: TableProblem) -> _State:
    z = ker.zq
    s0 = problem.initial_stress(z) if callable(problem.initial_stress) else np.full(z.shape,
                                                                                     float(problem.initial_stress))
    s0 = np.asarray(s0, float) * np.ones(z.shape)
    if not np.all(np.isfinite(s0)):
        raise MaterialError("initial_stress: non-finite sigma'_v0 at some integration points")
    if problem.initial_max is not None:
        im = problem.initial_max
        smax = np.asarray(im(z) if callable(im) else np.full(z.shape, float(im)), float) * np.ones(z.shape)
        smax = np.maximum(smax, s0)
    else:
        smax = np.empty_like(s0)
        for table, idx in ker.groups:
            smax[idx] = table.initial_max(s0[idx])
    d = ker.dim
    return _State(s=s0, smax=smax, dsig=np.zeros((z.shape[0], d, d, z.shape[1])))


def _default_dt_max(ker, st):
    """DT_MAX_FRACTION L^2 / c_mean with c = (k_vv / mu) / (b / E_oed + 1 / M) at the initial state."""
    c = np.empty(st.s.shape)
    for table, idx in ker.groups:
        pr = table.properties(st.s[idx].ravel(), st.smax[idx].ravel())
        kvv = pr["permeability_m2"][..., -1, -1] / ker.problem.viscosity_pa_s
        c[idx] = (kvv / (pr["storage_factor"] / pr["constrained_modulus_pa"]
                         + 1.0 / pr["biot_modulus_pa"])).reshape(len(idx), -1)
    L = float(np.max(np.ptp(ker.sysm.problem.mesh.mesh.p, axis=1)))
    return DT_MAX_FRACTION * L * L / float(np.sum(c * ker.w) / np.sum(ker.w))


def solve_nonlinear(problem: TableProblem, times, *, scheme="bdf2", dt0=None, growth=1.2, n_steps=None,
                    dt_max="auto", rtol=1e-8, max_iterations=300, progress=None) -> NonlinearSolution:
    """Integrate a :class:`TableProblem` to the output ``times`` [s] (t = 0: the undrained state at 0+).

    Steps as ``continuum.timestepping.plan_steps`` with ``hold = 1`` (geometric growth ``growth`` from ``dt0``,
    default the first positive output / 8, capped at ``dt_max``: "auto" = DT_MAX_FRACTION L^2 / c_mean at the
    initial state, None = no cap), or ``n_steps`` uniform steps.  ``scheme``: "bdf2" (one backward-Euler step
    after the undrained start, then variable-step BDF2) or "backward-euler".  ``rtol``: Picard tolerance on the
    relative residual of each block; ``max_iterations`` per step (SolverError beyond).  ``progress(i, t)`` is
    called at each output."""
    wall0 = time.perf_counter()
    if scheme not in ("bdf2", "backward-euler"):
        raise ValueError(f"scheme = {scheme!r}: expected 'bdf2' or 'backward-euler'")
    times = np.atleast_1d(np.asarray(times, float))
    if times.size == 0 or np.any(~np.isfinite(times)) or np.any(times < 0) or np.any(np.diff(times) <= 0):
        raise ValueError(f"times = {times!r}: expected a non-empty increasing array of times >= 0 s")
    ker = _Kernel(problem)
    sysm = ker.sysm
    st = _initial_state(ker, problem)
    s_init = st.s.copy()
    if dt_max == "auto":
        dt_max = _default_dt_max(ker, st)
    elif dt_max is None:
        dt_max = np.inf
    out_pos = times[times > 0]
    ends = plan_steps(out_pos, dt0=dt0, growth=growth, n_steps=n_steps, dt_max=dt_max, hold=1) \
        if out_pos.size else np.zeros(0)
    nt, npv, E = len(times), sysm.problem.mesh.mesh.nvertices, len(ker.w)
    P, U = np.zeros((nt, npv)), np.zeros((nt, npv, ker.dim))
    SV, SM = np.zeros((nt, E)), np.zeros((nt, E))
    wsum = ker.w.sum(axis=1)

    def record(i, x):
        u, p = sysm.expand(x)
        U[i], P[i] = sysm.vertex_fields(u, p)
        SV[i] = (st.s * ker.w).sum(axis=1) / wsum
        SM[i] = (st.smax * ker.w).sum(axis=1) / wsum
        if progress is not None:
            progress(i, float(times[i]))

    stepper = _Stepper(ker, st, rtol, max_iterations)
    # undrained start: Z = 0 at 0+, pressure free everywhere, loads at t = 0
    fixed_u = sysm.fixed.copy()
    fixed_u[sysm.n_ur:] = False
    x0 = np.zeros(ker.N)
    Zr = np.zeros(sysm.n_p)
    x0, Z0, mat, h0, A_du = stepper.run(0.0, 0.0, -Zr, Zr, x0, x0, fixed_u, drained=False)
    stepper.commit(x0, np.zeros(ker.N), mat, A_du)
    if times[0] == 0.0:
        record(0, x0)
    x_n, x_nm1, Z_n, Z_nm1 = x0, x0.copy(), Z0, np.zeros_like(Z0)
    t, dt_prev = 0.0, None
    iters, resid = np.zeros(len(ends), int), []
    out_index = {float(tt): i for i, tt in enumerate(times)}
    for k, t_new in enumerate(ends):
        dt = t_new - t
        a0, a1, a2 = bdf_coefficients(scheme, dt, dt_prev)
        tau = dt / a0
        hist = (a1 * Z_n + a2 * Z_nm1) / a0
        guess = x_n + (dt / dt_prev) * (x_n - x_nm1) if k >= 2 else x_n
        x, Z, mat, hres, A_du = stepper.run(t_new, tau, hist, Z_n, x_n, guess, sysm.fixed, drained=True)
        stepper.commit(x, x_n, mat, A_du)
        iters[k] = len(hres) - 1
        resid.append(np.asarray(hres))
        x_nm1, x_n, Z_nm1, Z_n = x_n, x, Z_n, Z
        dt_prev, t = dt, t_new
        i = out_index.get(float(t_new))
        if i is not None:
            record(i, x)
    stats = dict(n_dofs=int(ker.N), n_steps=int(len(ends)), n_iterations=int(iters.sum()),
                 max_iterations=int(iters.max()) if len(iters) else 0, initial_iterations=int(len(h0) - 1),
                 wall_s=float(time.perf_counter() - wall0), scheme=scheme, rtol=float(rtol),
                 dt_max_s=float(dt_max))
    log.info("nonlinear Biot solve: %d DOFs, %d steps, %d Picard iterations (max %d per step) in %.2f s",
             stats["n_dofs"], stats["n_steps"], stats["n_iterations"], stats["max_iterations"], stats["wall_s"])
    return NonlinearSolution(times=times, points=sysm.problem.mesh.points, pressure=P, displacement=U, sigma_v=SV,
                             sigma_max=SM, sigma_v0=(s_init * ker.w).sum(axis=1) / wsum, step_times=ends,
                             iterations=iters, residuals=resid, initial_iterations=int(len(h0) - 1), stats=stats,
                             system=sysm)
