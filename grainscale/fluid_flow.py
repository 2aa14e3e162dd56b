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

Linear solvers (``solver=``): ``"cholesky-pcg"`` (default): conjugate gradients warm-started from the last
increment, preconditioned by an exact L D L^T factor of an earlier matrix (``supernodal_cholesky``: the symmetric
fill-reducing ordering below and the factor's pattern are analysed once per topology, and each refactorisation is
a numeric left-looking supernodal Cholesky read straight from the throat form), refactored when CG needs more than
``refactor_iters`` iterations, or when the iterations beyond those of the first solve with the factor, summed since
the last factorisation, exceed the price of a factorisation counted in iterations, ``FlowSolver.refactor_price_iters()``
(the ski-rental rule: within a factor 2 of the best refactoring schedule, and the best one when the extra iterations
grow linearly with the age of the factor), or when the extra iterations of one solve times the solves left on the
same conductances exceed it (``step(..., horizon=)``; ``FluidEffect`` passes what is left of ``conductance_every``, so
a refresh of conductances frozen for 100 steps gets a new factor at once). The price is a count modelled on the
solver, size and ordering, not a timing, so that the schedule, and every result, is the same on every run and
machine (measured time ratios of a factorisation to one iteration: 7-25 for the built-in factor, 30-165 for SuperLU's,
benchmarks/results/flow.md, the supernodal Cholesky against SuperLU's LU). The factor is packed by supernodes (groups of
consecutive columns with the same rows below them store those rows once), float32 values and int32 indices, and both
sweeps read the same unit L (U = D L^T is not stored); CG corrects the single precision. At 2e5 pores a sweep costs
~1.7-2.1 ns per nonzero (the factor, ~35 MB, leaves the 2 MB L2). ``"lu-pcg"``: the same CG preconditioned by SuperLU's
LU factor (its L and U repacked in the same layout), 3-4x dearer to refactor (0.65-0.95 s against 0.21-0.23 s at 2e5
pores). The system itself is kept in throat form (diagonal + one coupling per throat; half the bytes of CSR per
matrix-vector product; CSR values are filled only for SuperLU and CHOLMOD), assembled together with the residuals of
both warm starts in one pass, and the CG vector operations are fused in pairs (``throat_system``).
``"cholmod-pcg"``: the same with CHOLMOD when scikit-sparse is importable (optional, needs libsuitesparse);
``"jacobi-pcg"``: diagonal preconditioner (about 1000 iterations with water at the DEM step: the storage term is
~1e-4..1e-3 of the diagonal); ``"direct"``: a fresh SuperLU factorisation every step (reference).

Fill-reducing ordering of the factor (``ordering=``; the ordering and the factor sweeps are in ``sparse_factor``):
``"mmd"`` (SuperLU's MMD(A^T+A), taken once from SuperLU for "cholesky-pcg"), ``"nd"`` (geometric nested dissection
of the pore centroids ``xy``, ``nested_dissection``, computed once per topology), ``"auto"`` (default: ``"nd"`` from
``ND_MIN_PORES`` pores on when ``xy`` is given, else ``"mmd"``).  At 2e5 pores both give ~44 nonzeros of L+U per
row, but SuperLU's MMD factorisation takes 10-37 s there and its nested-dissection one ~1 s (measured,
benchmarks/results/flow.md), which is what makes refactoring affordable when conductances change every step.
"""
from __future__ import annotations

import logging

import numba
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import InstabilityError
from .sparse_factor import ND_LEAF, ND_MIN_PORES, LUSolve, PackedSolve, nested_dissection
from .supernodal_cholesky import CholeskySolve, analyse
from .throat_system import (absmax, assemble_start, assemble_throats, axpy2_check, dot, extrapolate, fill_csr,
                            finish_step, matvec_dot, residual, xpby)

log = logging.getLogger(__name__)

__all__ = ["FlowSolver", "SOLVERS", "ORDERINGS", "csr_pattern", "nested_dissection", "assemble_throats"]

SOLVERS = ("cholesky-pcg", "lu-pcg", "cholmod-pcg", "jacobi-pcg", "direct")
ORDERINGS = ("auto", "mmd", "nd")
# the price of a factorisation in CG iterations (refactor_price_iters): with nested dissection, and with MMD at
# 2e3 pores (times sqrt(n / 2000) above)
CHOLESKY_PRICE_ITERS = (12.0, 7.0)
SUPERLU_PRICE_ITERS = (40.0, 40.0)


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



class FlowSolver:
    """Pressure solver on a fixed network topology (``n`` pores, ``conns`` (Nth,2))."""

    def __init__(self, n, conns, kf, mu, solver="cholesky-pcg", rtol=1e-6, atol=1e-3, maxiter=2000,
                 refactor_iters=8, xy=None, ordering="auto", refactor_price_iters=None):
        if solver not in SOLVERS:
            raise ValueError(f"solver = {solver!r}; expected one of {SOLVERS}")
        if ordering not in ORDERINGS:
            raise ValueError(f"ordering = {ordering!r}; expected one of {ORDERINGS}")
        if ordering == "nd" and xy is None:
            raise ValueError("ordering = 'nd' needs xy (pore centroids, m)")
        if not kf > 0:
            raise ValueError(f"bulk_modulus = {kf} Pa; expected > 0 Pa")
        if not mu > 0:
            raise ValueError(f"viscosity = {mu} Pa s; expected > 0 Pa s")
        if solver == "cholmod-pcg":
            try:
                from sksparse.cholmod import cholesky  # noqa: F401
            except ImportError:
                log.warning("scikit-sparse (CHOLMOD) not importable; using the built-in factor ('cholesky-pcg')")
                solver = "cholesky-pcg"
        self.solver = solver
        self.n = int(n)
        # int32: fewer bytes per pass over the throats, which leave the caches at 2e5 pores (matrix-vector
        # product 8.3 -> 7.0 ns per pore there, cold caches; benchmarks/results/flow.md, where the cost per pore grows)
        self.conns = np.ascontiguousarray(conns, dtype=np.int32).reshape(-1, 2)
        self.kf = float(kf)
        self.mu = float(mu)
        self.rtol = float(rtol)
        self.atol = float(atol)
        self.maxiter = int(maxiter)
        self.refactor_iters = int(refactor_iters)
        self._price = None if refactor_price_iters is None else float(refactor_price_iters)
        self.indptr, self.indices, self.pos, self.diag = csr_pattern(self.n, self.conns)
        if ordering == "auto":
            ordering = "nd" if (xy is not None and self.n >= ND_MIN_PORES) else "mmd"
        self.ordering = ordering
        self._xy = None if xy is None else np.array(xy, dtype=np.float64).reshape(-1, 2)
        self._pre = None           # nested-dissection permutation (new -> old), computed at the first factor
        self._chol = None          # "cholesky-pcg": the factor object, its pattern analysed once per topology
        self.t_order = 0.0
        self.data = np.zeros(len(self.indices))
        self.dg = np.zeros(self.n)
        self.off = np.zeros(len(self.conns))
        self._csr_stale = True
        self.rhs = np.zeros(self.n)
        self.delta = np.zeros(self.n)
        self.drained = np.zeros(self.n)
        self.drained_volume = 0.0      # cumulative fluid volume (at reference pressure) to the reservoirs
        self.source_volume = 0.0       # cumulative imposed inflow
        self._fac = None
        self._excess = 0.0
        self._it_fresh = None
        self._horizon = 1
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
        self._xe = np.zeros(self.n)
        self._pn = np.zeros(self.n)
        self._have_prev = False

    # ---------------------------------------------------------------- linear algebra
    def matrix(self):
        """The assembled system as a CSR matrix."""
        if self._csr_stale:
            fill_csr(self.pos, self.diag, self.dg, self.off, self.data)
            self._csr_stale = False
        return sp.csr_matrix((self.data, self.indices, self.indptr), shape=(self.n, self.n))

    def _factor(self):
        import time
        t0 = time.perf_counter()
        self._excess = 0.0
        if self.solver == "cholmod-pcg":
            from sksparse.cholmod import cholesky
            f = cholesky(self.matrix().tocsc())
            self._fac = f
        elif self.solver == "cholesky-pcg":
            if self._chol is None:
                t1 = time.perf_counter()
                if self.ordering == "nd":
                    pre = nested_dissection(self.indptr, self.indices, self._xy, leaf=ND_LEAF)
                else:
                    # SuperLU's MMD(A^T+A) without pivoting is symmetric (perm_r = perm_c, old -> new)
                    lu = spla.splu(self.matrix().tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                   options=dict(SymmetricMode=True))
                    pre = np.argsort(lu.perm_c)
                pattern = analyse(self.n, self.conns, pre)
                self.t_order = time.perf_counter() - t1
                t0 += self.t_order       # once per topology: not part of the refactoring price
                self._chol = CholeskySolve(pattern, self.dg, self.off)
            else:
                self._chol.refactor(self.dg, self.off)
            self._fac = self._chol
        elif self.ordering == "nd":
            if self._pre is None:
                self._setup_nd()
                t0 += self.t_order       # once per topology: not part of the refactoring price
            # the CSR pattern is symmetric: the permuted CSR arrays are those of the permuted CSC matrix
            self.matrix()
            Ap = sp.csc_matrix((self.data[self._pmap], self._pidx, self._pptr), shape=(self.n, self.n))
            lu = spla.splu(Ap, permc_spec="NATURAL", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
            self._fac = LUSolve(lu, self._pre)
        else:
            lu = spla.splu(self.matrix().tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options=dict(SymmetricMode=True))
            self._fac = LUSolve(lu)
        self.n_factor += 1
        self._t_factor = time.perf_counter() - t0
        self._it_fresh = None      # set by the first solve with this factor

    def _setup_nd(self):
        """Nested-dissection permutation of the pore graph and the map from CSR data to the permuted matrix
        (the pattern is fixed for this solver's topology, so this is done once)."""
        import time
        t0 = time.perf_counter()
        pre = nested_dissection(self.indptr, self.indices, self._xy, leaf=ND_LEAF)
        nnz = len(self.indices)
        M = sp.csr_matrix((np.arange(1, nnz + 1, dtype=np.float64), self.indices, self.indptr),
                          shape=(self.n, self.n))
        Mp = M[pre][:, pre].tocsc()
        Mp.sort_indices()
        self._pmap = (Mp.data - 1.0).astype(np.int64)
        self._pidx = Mp.indices.copy()
        self._pptr = Mp.indptr.copy()
        self._pre = pre
        self.t_order = time.perf_counter() - t0

    def refactor_price_iters(self) -> float:
        """The price of a factorisation in CG iterations (module docstring): the ``refactor_price_iters`` given,
        else a model of the measured ratio of a factorisation to one iteration (benchmarks/results/flow.md: spatial
        numbering and nested dissection; the supernodal Cholesky against SuperLU's LU).  For the built-in supernodal
        Cholesky ("cholesky-pcg") 12 with the nested-dissection ordering and 7 sqrt(n / 2000) (at least 7) with MMD
        (measured 6.9 at 2e3 pores, 25 at 2e4 with MMD, 12 at 2e5 with nested dissection);
        for SuperLU ("lu-pcg") 40 and 40 sqrt(n / 2000) (measured 40-55 at 2e3, 120-165 at 2e4, 30-52 at 2e5).
        Depends on the solver, size and ordering only, so the refactoring schedule is the same on every run."""
        if self._price is not None:
            return self._price
        if self.solver == "cholesky-pcg":
            nd, mmd = CHOLESKY_PRICE_ITERS
        else:
            nd, mmd = SUPERLU_PRICE_ITERS
        if self.ordering == "nd":
            return nd
        return mmd * max(1.0, (self.n / 2000.0) ** 0.5)

    def _precond(self, r, out):
        if self.solver == "jacobi-pcg":
            np.divide(r, self.dg, out=out)
        elif isinstance(self._fac, PackedSolve):
            self._fac(r, out)
        else:
            out[:] = self._fac(r)

    def solve(self, V, start=None):
        """Solve the assembled system for the increment (warm start: the last increment, or its extrapolation).
        ``start``: the warm starts' residual norms when the caller computed them with the system
        (``assemble_start``, as ``step`` does)."""
        if self.solver == "direct":
            lu = spla.splu(self.matrix().tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options=dict(SymmetricMode=True))
            self.delta[:] = lu.solve(self.rhs)
            self.n_factor += 1
            self.last_iters = 1
            return
        if self.solver != "jacobi-pcg" and self._fac is None:
            self._factor()
        it = self._pcg(V, start)
        if self.solver != "jacobi-pcg" and it > 0:
            # ski rental, priced in iterations (deterministic: the schedule, and so every result, must not depend
            # on the machine's timing, or a resumed or repeated run would differ in the last digits)
            # the extra iterations are those beyond what the fresh factor needed on its first solve (at this
            # tolerance and single-precision factor that is often 2, not 1: counting from 1 would refactor a
            # factor that has not aged at all)
            # With a known horizon (the conductances stay as they are for ``horizon`` solves, this one included),
            # a factor whose extra iterations over the solves left would already pay for a new one is replaced
            # at once instead of after the excess has accumulated: after a refresh of conductances frozen for
            # 100 steps, the old factor costs 5-6 iterations a step at 2e5 pores.
            if self._it_fresh is None:
                self._it_fresh = it
            extra = max(it - self._it_fresh, 0)
            self._excess += extra
            price = self.refactor_price_iters()
            if it > self.refactor_iters or self._excess > price or extra * (self._horizon - 1) > price:
                self._fac = None     # degraded preconditioner: refactor at the next step
        self.last_iters = it
        self.total_iters += it

    def _precond_dot(self, r, out):
        """out = M^{-1} r; returns r.out."""
        if isinstance(self._fac, PackedSolve):
            return self._fac.solve_dot(r, out)
        self._precond(r, out)
        return dot(r, out)

    def _pcg(self, V, start=None):
        # fused kernels: one pass over the vectors per operation pair (matvec + residual check, matvec + dot,
        # update + residual check, preconditioner + dot)
        A = (self.conns, self.off, self.dg)
        x = self.delta
        r, z, q, pp = self._r, self._z, self._q, self._pp
        tol = max(self.atol, self.rtol * self._pscale)
        # warm start: the last increment, or its linear extrapolation 2 d1 - d2 when that fits better
        # (smooth transients); residuals into r and z (and xe), here or by assemble_start with the system
        if start is None:
            res = residual(*A, self.rhs, x, r, V, self.kf)
            if self._have_prev:
                extrapolate(x, self._prev, self._xe)
                rese = residual(*A, self.rhs, self._xe, z, V, self.kf)
        else:
            res, rese = start
        if self._have_prev:
            xe = self._xe
            if rese < res:
                # rotate buffers: prev <- x, x <- xe, r <- z (no copies)
                self._prev, self.delta, self._xe = x, xe, self._prev
                self._r, self._z = z, r
                x, r, z = xe, z, r
                res = rese
            else:
                self._prev[:] = x
        else:
            self._prev[:] = x
            self._have_prev = True
        if res <= tol:
            return 0
        rz = self._precond_dot(r, z)
        pp[:] = z
        for it in range(1, self.maxiter + 1):
            pq = matvec_dot(*A, pp, q)
            if not pq > 0:
                raise InstabilityError("pressure solve: matrix not positive definite (p.Ap <= 0)", iteration=it,
                                       pAp=float(pq))
            a = rz / pq
            if axpy2_check(x, r, pp, q, a, V, self.kf) <= tol:
                return it
            rz_new = self._precond_dot(r, z)
            xpby(pp, z, rz_new / rz)
            rz = rz_new
        raise InstabilityError("pressure solve did not converge", iterations=self.maxiter,
                               solver=self.solver, tol_pa=tol)

    # ---------------------------------------------------------------- one time step
    def step(self, dt, p, m, V_old, V_new, cond, fixed, p_fixed, source, horizon=1):
        """Advance pressures ``p`` and contents ``m`` (in place) over dt.  Returns the pressure increment.
        ``horizon``: the number of solves, this one included, that will use these conductances (1: unknown or
        refreshed every step); it lets the refactoring rule replace a stale factor at once (``solve``)."""
        self._horizon = max(int(horizon), 1)
        sig = (id(fixed), int(np.count_nonzero(fixed)))
        if sig != self._fixed_sig:
            self._fac = None
            self._fixed_sig = sig
        self._csr_stale = True
        if self.solver == "direct":
            assemble_throats(self.conns, cond, dt, V_new, V_old, p, self.kf, fixed, p_fixed, source, self.dg,
                             self.off, self.rhs)
            self._pscale = absmax(p)
            self.solve(V_new)
        else:
            # the system and the warm starts' residuals in one pass over the throats
            self._pscale, res, rese = assemble_start(
                self.conns, cond, dt, V_new, V_old, p, self.kf, fixed, p_fixed, source, self.dg, self.off,
                self.rhs, self.delta, self._prev, self._xe, self._r, self._z, self._have_prev)
            self.solve(V_new, (res, rese))
        dsum, ssum, ok = finish_step(self.conns, cond, dt, self.delta, p, fixed, p_fixed, source, m, V_new,
                                      self.kf, self.drained, self._pn)
        if not ok:
            raise InstabilityError("pore pressure became non-finite", dt=dt, max_abs_delta=float(
                np.nanmax(np.abs(self.delta))))
        self.drained_volume += dsum
        self.source_volume += ssum
        return self.delta

    def invalidate(self):
        """Forget the preconditioner (topology, fixed set or conductances changed a lot)."""
        self._fac = None
