"""Implicit (backward Euler) pore-pressure equation on the pore network, mass-conservative.

The seed's pore equation ``dp_i = Kf / V_i (-dV_i - sum_j q_ij dt)`` (EQUATIONS.md, "Pore pressure") is written
for the fluid content of a pore, ``m_i = V_i (1 + p_i / Kf)`` (volume at the reference pressure: the mass of a
linearly compressible fluid divided by its reference density), whose exact discrete balance is

    m_i^{n+1} - m_i^n = (V_i^{n+1} / Kf)(p_i^{n+1} - p_i^n) + (1 + p_i^n / Kf)(V_i^{n+1} - V_i^n)
                      = -dt sum_j C_ij (p_i^{n+1} - p_j^{n+1}) + dt s_i

(``q_ij = C_ij (p_i - p_j)`` out of pore i, ``s_i`` an imposed source, m^2/s per m).  To first order in p/Kf this
is the seed's equation integrated by backward Euler: the SPD system, for the increment ``d = p^{n+1} - p^n``,

    (V^{n+1}/Kf + dt L(C)) d = -dt L(C) p^n - (1 + p^n/Kf)(V^{n+1} - V^n) + dt s,

stable for any dt (Yade's FlowEngine solves the same implicit equation; Catalano, Chareyre & Barthelemy 2014).
After the solve the fluid contents are updated with the antisymmetric throat fluxes, so the total fluid content
is conserved to rounding whatever the solver tolerance, and ``p = Kf (m / V - 1)``; the linear solver stops when
this pressure differs from the solved one by less than ``max(atol, rtol * max|p|)`` Pa.

Boundary pores: drained (``fixed`` mask: p = p_fixed, Dirichlet, eliminated symmetrically; the flow into the
reservoir is accumulated in ``FlowSolver.drained_volume``), sealed (no flow: the default on every wall), fed
(imposed source ``s``).

Linear solvers (``solver=``): ``"lu-pcg"`` (default): conjugate gradients warm-started from the last increment,
preconditioned by a SuperLU factorisation (symmetric ordering MMD(A^T+A), no pivoting) of an earlier matrix,
refactored when CG needs more than ``refactor_iters`` iterations, or when the iterations beyond the first, summed
since the last factorisation and priced at the measured time of one iteration, exceed the measured time of a
factorisation (the ski-rental rule: within a factor 2 of the best refactoring schedule); ``"cholmod-pcg"``: the same with CHOLMOD when
scikit-sparse is importable (optional, needs libsuitesparse); ``"jacobi-pcg"``: diagonal preconditioner (about
1000 iterations with water at the DEM step: the storage term is ~1e-4..1e-3 of the diagonal); ``"direct"``: a
fresh SuperLU factorisation every step (reference).
"""
from __future__ import annotations

import logging

import numba
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import InstabilityError

log = logging.getLogger(__name__)

__all__ = ["FlowSolver", "SOLVERS", "csr_pattern"]

SOLVERS = ("lu-pcg", "cholmod-pcg", "jacobi-pcg", "direct")


def csr_pattern(n, conns):
    """CSR pattern (indptr, indices) of the pore graph with diagonal, and the data positions of each throat's
    entries (Nth,4): (i,i), (j,j), (i,j), (j,i)."""
    i, j = conns[:, 0], conns[:, 1]
    rows = np.concatenate([np.arange(n), i, j])
    cols = np.concatenate([np.arange(n), j, i])
    M = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    M.sum_duplicates()
    M.sort_indices()
    indptr = M.indptr.astype(np.int64)
    indices = M.indices.astype(np.int64)
    pos = np.empty((len(i), 4), dtype=np.int64)
    diag = np.empty(n, dtype=np.int64)
    _positions(indptr, indices, conns.astype(np.int64), pos, diag)
    return indptr, indices, pos, diag


@numba.njit(cache=True)
def _find(indptr, indices, r, c):
    lo = indptr[r]
    hi = indptr[r + 1]
    while lo < hi:
        mid = (lo + hi) // 2
        if indices[mid] < c:
            lo = mid + 1
        else:
            hi = mid
    return lo


@numba.njit(cache=True)
def _positions(indptr, indices, conns, pos, diag):
    for r in range(diag.shape[0]):
        diag[r] = _find(indptr, indices, r, r)
    for t in range(conns.shape[0]):
        i = conns[t, 0]
        j = conns[t, 1]
        pos[t, 0] = diag[i]
        pos[t, 1] = diag[j]
        pos[t, 2] = _find(indptr, indices, i, j)
        pos[t, 3] = _find(indptr, indices, j, i)


@numba.njit(cache=True)
def assemble(conns, pos, diag, cond, dt, V_new, V_old, p, kf, fixed, p_fixed, source, data, rhs):
    """Fill ``data`` (CSR values) and ``rhs`` of the increment system (module docstring)."""
    n = V_new.shape[0]
    data[:] = 0.0
    for i in range(n):
        if fixed[i]:
            data[diag[i]] = 1.0
            rhs[i] = p_fixed[i] - p[i]
        else:
            data[diag[i]] = V_new[i] / kf
            rhs[i] = -(1.0 + p[i] / kf) * (V_new[i] - V_old[i]) + dt * source[i]
    for t in range(conns.shape[0]):
        i = conns[t, 0]
        j = conns[t, 1]
        c = dt * cond[t]
        fi = fixed[i]
        fj = fixed[j]
        dp = p[i] - p[j]
        if not fi:
            rhs[i] -= c * dp
            data[pos[t, 0]] += c
        if not fj:
            rhs[j] += c * dp
            data[pos[t, 1]] += c
        if not fi and not fj:
            data[pos[t, 2]] -= c
            data[pos[t, 3]] -= c
        elif fi and not fj:
            rhs[j] += c * (p_fixed[i] - p[i])
        elif fj and not fi:
            rhs[i] += c * (p_fixed[j] - p[j])


@numba.njit(cache=True)
def csr_matvec(indptr, indices, data, x, y):
    for r in range(y.shape[0]):
        s = 0.0
        for k in range(indptr[r], indptr[r + 1]):
            s += data[k] * x[indices[k]]
        y[r] = s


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
def _dot(a, b):
    """Serial dot product (numpy's BLAS dot spins threads on a busy machine: 1000x slower here)."""
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


@numba.njit(cache=True)
def _axpy2(x, r, pp, q, a):
    """x += a pp; r -= a q."""
    for i in range(x.shape[0]):
        x[i] += a * pp[i]
        r[i] -= a * q[i]


@numba.njit(cache=True)
def _xpby(pp, z, beta):
    """pp = z + beta pp."""
    for i in range(pp.shape[0]):
        pp[i] = z[i] + beta * pp[i]


@numba.njit(cache=True)
def _resid_check(r, V, kf, tol):
    """max_i |r_i| Kf / V_i (the pressure error of the content update) <= tol ?"""
    worst = 0.0
    for i in range(r.shape[0]):
        e = abs(r[i]) * kf / V[i]
        if e > worst:
            worst = e
    return worst


@numba.njit(cache=True)
def _lu_solve(Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c, b, w, x):
    """x = A^{-1} b from SuperLU factors ``Pr A Pc = L U`` (CSC L unit-lower, CSC U upper): column sweeps
    (streaming, serial), accumulated in float64 whatever the factors' precision."""
    n = b.shape[0]
    for i in range(n):
        w[perm_r[i]] = b[i]
    for j in range(n):
        wj = w[j]
        if wj != 0.0:
            for k in range(Lp[j], Lp[j + 1]):
                i = Li[k]
                if i > j:
                    w[i] -= Lx[k] * wj
    for j in range(n - 1, -1, -1):
        # diagonal of U is the last entry of column j (sorted indices)
        d = Ux[Up[j + 1] - 1]
        wj = w[j] / d
        w[j] = wj
        if wj != 0.0:
            for k in range(Up[j], Up[j + 1] - 1):
                w[Ui[k]] -= Ux[k] * wj
    for i in range(n):
        x[i] = w[perm_c[i]]


class _LUSolve:
    """Callable x = A^{-1} r with the factors of a SuperLU object in numba column sweeps."""

    def __init__(self, lu):
        L = lu.L.tocsc()
        U = lu.U.tocsc()
        L.sort_indices()
        U.sort_indices()
        # int32 indices and float32 values: half the memory traffic of the (bandwidth-bound) sweeps; CG
        # corrects the preconditioner's single precision
        self.L = (L.indptr.astype(np.int64), L.indices.astype(np.int32), L.data.astype(np.float32))
        self.U = (U.indptr.astype(np.int64), U.indices.astype(np.int32), U.data.astype(np.float32))
        self.perm_r = lu.perm_r.astype(np.int64)
        self.perm_c = lu.perm_c.astype(np.int64)
        self.w = np.zeros(lu.shape[0])
        self.nnz = L.nnz + U.nnz

    def __call__(self, r, out=None):
        if out is None:
            out = np.empty_like(r)
        _lu_solve(*self.L, *self.U, self.perm_r, self.perm_c, r, self.w, out)
        return out


class FlowSolver:
    """Pressure solver on a fixed network topology (``n`` pores, ``conns`` (Nth,2))."""

    def __init__(self, n, conns, kf, mu, solver="lu-pcg", rtol=1e-6, atol=1e-3, maxiter=2000,
                 refactor_iters=8):
        if solver not in SOLVERS:
            raise ValueError(f"solver = {solver!r}; expected one of {SOLVERS}")
        if not kf > 0:
            raise ValueError(f"bulk_modulus = {kf} Pa; expected > 0 Pa")
        if not mu > 0:
            raise ValueError(f"viscosity = {mu} Pa s; expected > 0 Pa s")
        if solver == "cholmod-pcg":
            try:
                from sksparse.cholmod import cholesky  # noqa: F401
            except ImportError:
                log.warning("scikit-sparse (CHOLMOD) not importable; using SuperLU ('lu-pcg')")
                solver = "lu-pcg"
        self.solver = solver
        self.n = int(n)
        self.conns = np.ascontiguousarray(conns, dtype=np.int64)
        self.kf = float(kf)
        self.mu = float(mu)
        self.rtol = float(rtol)
        self.atol = float(atol)
        self.maxiter = int(maxiter)
        self.refactor_iters = int(refactor_iters)
        self.indptr, self.indices, self.pos, self.diag = csr_pattern(self.n, self.conns)
        self.data = np.zeros(len(self.indices))
        self.rhs = np.zeros(self.n)
        self.delta = np.zeros(self.n)
        self.drained = np.zeros(self.n)
        self.drained_volume = 0.0      # cumulative fluid volume (at reference pressure) to the reservoirs
        self.source_volume = 0.0       # cumulative imposed inflow
        self._fac = None
        self._excess = 0.0
        self._t_factor = 0.0
        self._fixed_sig = None
        self.n_factor = 0
        self.last_iters = 0
        self.total_iters = 0
        self._r = np.zeros(self.n)
        self._z = np.zeros(self.n)
        self._q = np.zeros(self.n)
        self._pp = np.zeros(self.n)
        self._prev = np.zeros(self.n)
        self._have_prev = False

    # ---------------------------------------------------------------- linear algebra
    def matrix(self):
        return sp.csr_matrix((self.data, self.indices, self.indptr), shape=(self.n, self.n))

    def _factor(self):
        import time
        t0 = time.perf_counter()
        self._excess = 0.0
        A = self.matrix()
        if self.solver == "cholmod-pcg":
            from sksparse.cholmod import cholesky
            f = cholesky(A.tocsc())
            self._fac = f
        else:
            lu = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options=dict(SymmetricMode=True))
            self._fac = _LUSolve(lu)
        self.n_factor += 1
        self._t_factor = time.perf_counter() - t0

    def _precond(self, r, out):
        if self.solver == "jacobi-pcg":
            np.divide(r, self.data[self.diag], out=out)
        elif isinstance(self._fac, _LUSolve):
            self._fac(r, out)
        else:
            out[:] = self._fac(r)

    def solve(self, V):
        """Solve the assembled system for the increment (warm start: the last increment)."""
        if self.solver == "direct":
            lu = spla.splu(self.matrix().tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options=dict(SymmetricMode=True))
            self.delta[:] = lu.solve(self.rhs)
            self.n_factor += 1
            self.last_iters = 1
            return
        import time
        if self.solver != "jacobi-pcg" and self._fac is None:
            self._factor()
        t0 = time.perf_counter()
        it = self._pcg(V)
        if self.solver != "jacobi-pcg" and it > 0:
            t_it = (time.perf_counter() - t0) / it
            self._excess += (it - 1) * t_it
            if it > self.refactor_iters or self._excess > self._t_factor:
                self._fac = None     # degraded preconditioner: refactor at the next step
        self.last_iters = it
        self.total_iters += it

    def _pcg(self, V):
        x = self.delta
        r, z, q, pp = self._r, self._z, self._q, self._pp
        csr_matvec(self.indptr, self.indices, self.data, x, q)
        np.subtract(self.rhs, q, out=r)
        tol = max(self.atol, self.rtol * self._pscale)
        res = _resid_check(r, V, self.kf, tol)
        # warm start: the last increment, or its linear extrapolation 2 d1 - d2 when that fits better
        # (smooth transients); one extra matvec
        if self._have_prev:
            xe = 2.0 * x - self._prev
            csr_matvec(self.indptr, self.indices, self.data, xe, q)
            np.subtract(self.rhs, q, out=z)
            rese = _resid_check(z, V, self.kf, tol)
            if rese < res:
                self._prev[:] = x
                x[:] = xe
                r[:] = z
                res = rese
            else:
                self._prev[:] = x
        else:
            self._prev[:] = x
            self._have_prev = True
        if res <= tol:
            return 0
        self._precond(r, z)
        pp[:] = z
        rz = _dot(r, z)
        for it in range(1, self.maxiter + 1):
            csr_matvec(self.indptr, self.indices, self.data, pp, q)
            pq = _dot(pp, q)
            if not pq > 0:
                raise InstabilityError("pressure solve: matrix not positive definite (p.Ap <= 0)", iteration=it,
                                       pAp=float(pq))
            a = rz / pq
            _axpy2(x, r, pp, q, a)
            if _resid_check(r, V, self.kf, tol) <= tol:
                return it
            self._precond(r, z)
            rz_new = _dot(r, z)
            _xpby(pp, z, rz_new / rz)
            rz = rz_new
        raise InstabilityError("pressure solve did not converge", iterations=self.maxiter,
                               solver=self.solver, tol_pa=tol)

    # ---------------------------------------------------------------- one time step
    def step(self, dt, p, m, V_old, V_new, cond, fixed, p_fixed, source):
        """Advance pressures ``p`` and contents ``m`` (in place) over dt.  Returns the pressure increment."""
        sig = (id(fixed), int(np.count_nonzero(fixed)))
        if sig != self._fixed_sig:
            self._fac = None
            self._fixed_sig = sig
        assemble(self.conns, self.pos, self.diag, cond, dt, V_new, V_old, p, self.kf, fixed, p_fixed, source,
                 self.data, self.rhs)
        self._pscale = float(np.abs(p).max()) if p.size else 0.0
        self.solve(V_new)
        pn = p + self.delta
        if not np.all(np.isfinite(pn)):
            raise InstabilityError("pore pressure became non-finite", dt=dt, max_abs_delta=float(
                np.nanmax(np.abs(self.delta))))
        update_contents(self.conns, cond, dt, pn, fixed, source, m, self.drained)
        free = ~fixed
        m_fix_old = m[fixed]
        m_fix_new = V_new[fixed] * (1.0 + p_fixed[fixed] / self.kf)
        # fluid to the reservoir: what flowed into the drained pores minus what they keep
        self.drained[fixed] -= m_fix_new - m_fix_old
        self.drained_volume += float(self.drained.sum())
        self.source_volume += dt * float(source[free].sum())
        p[free] = self.kf * (m[free] / V_new[free] - 1.0)
        p[fixed] = p_fixed[fixed]
        m[fixed] = m_fix_new
        return self.delta

    def invalidate(self):
        """Forget the preconditioner (topology, fixed set or conductances changed a lot)."""
        self._fac = None
