"""Linear solvers for the symmetric quasi-definite Biot step matrix.

Direct path: SuperLU in symmetric mode (``permc_spec="MMD_AT_PLUS_A"``, ``diag_pivot_thresh=0``,
``SymmetricMode=True``): a symmetric quasi-definite matrix (SPD (1,1) block, negative definite (2,2) block)
has an LDL^T factorisation for any symmetric permutation (Vanderbei 1995), so no pivoting is needed and the
fill is about 5 times smaller than scipy's default (BENCHMARKS.md).  Factorisations are cached by key (the
effective step dt_eff and the stabilisation weight) and reused while the step is unchanged.

Iterative path: ``continuum.iterative.solve_block_iterative`` (block-preconditioned GMRES with AMG), used when
``linear_solver="iterative"`` or, with ``"auto"``, when ``continuum.iterative.fits_direct`` says the direct
factor would not fit in memory.
"""
from __future__ import annotations

import logging
import time
from collections import OrderedDict

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from continuum.errors import SolverError

log = logging.getLogger(__name__)

__all__ = ["StepSolver", "choose_solver"]


def choose_solver(kind: str, n: int, dim: int, nnz: int) -> str:
    if kind not in ("auto", "direct", "iterative"):
        raise ValueError(f"linear_solver = {kind!r}: expected 'auto', 'direct' or 'iterative'")
    if kind != "auto":
        return kind
    try:
        from continuum.iterative import fits_direct
    except ImportError:  # pragma: no cover - iterative path not installed
        return "direct"
    try:
        return "direct" if fits_direct(n, dim, nnz) else "iterative"
    except Exception as exc:  # pragma: no cover - a broken estimate must not stop a solve
        log.warning("fits_direct failed (%s); using the direct solver", exc)
        return "direct"


class StepSolver:
    """Cache of factorisations (direct) or preconditioners (iterative) keyed by an arbitrary hashable key."""

    def __init__(self, kind: str, n_u: int, max_cached: int = 3, rtol: float = 1e-10, near_nullspace=None):
        self.kind = kind
        self.n_u = n_u
        self.max_cached = max_cached
        self.rtol = rtol
        self.near_nullspace = near_nullspace
        self._cache: OrderedDict = OrderedDict()
        self.n_factorisations = 0
        self.factor_s = 0.0
        self.solve_s = 0.0
        self.n_solves = 0
        self.iterations = 0
        self.n_refinements = 0

    def has(self, key) -> bool:
        return key in self._cache

    def prepare(self, key, build_matrix):
        """Factor (or precondition) the matrix that ``build_matrix()`` returns unless ``key`` is cached."""
        if key in self._cache:
            self._cache.move_to_end(key)
            return
        A = build_matrix()
        t0 = time.perf_counter()
        if self.kind == "direct":
            # the step matrix is symmetric: its CSR arrays are the CSC arrays of the same matrix
            A = sp.csr_matrix(A)
            A = sp.csc_matrix((A.data, A.indices, A.indptr), shape=A.shape)
            try:
                lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                               options=dict(SymmetricMode=True))
            except RuntimeError as exc:
                raise SolverError(f"SuperLU factorisation of the {A.shape[0]}-DOF Biot matrix failed ({exc}); "
                                  f"check that every displacement component is constrained against rigid "
                                  f"motion") from None
            entry = [A, lu, False]   # False: residual not yet checked for this factor
        else:
            from continuum.iterative import BlockPreconditioner
            A = sp.csr_matrix(A)
            entry = [A, BlockPreconditioner(A, self.n_u, near_nullspace=self.near_nullspace), False]
        self.factor_s += time.perf_counter() - t0
        self.n_factorisations += 1
        self._cache[key] = entry
        while len(self._cache) > self.max_cached:
            self._cache.popitem(last=False)

    def solve(self, key, b, x0=None):
        entry = self._cache[key]
        A, fac, trusted = entry
        t0 = time.perf_counter()
        if self.kind == "direct":
            x = fac.solve(b)
            if not trusted:
                # check the residual of a new factor; refine (a second solve) while it is above rtol, and
                # trust the factor for later right-hand sides once one solve met rtol unrefined
                r = b - A @ x
                nb = np.linalg.norm(b)
                if nb > 0 and np.linalg.norm(r) > self.rtol * nb:
                    x += fac.solve(r)
                    self.n_refinements += 1
                    res = np.linalg.norm(b - A @ x) / nb
                    if not res <= 1e-6:
                        raise SolverError(f"direct solve residual {res:.3g} (relative) after refinement for a "
                                          f"{len(b)}-DOF system: the matrix is singular or nearly so (is the "
                                          f"body held against rigid motion?)")
                else:
                    entry[2] = True
        else:
            x, st = fac.solve(b, x0=x0, rtol=self.rtol, K=A)
            self.iterations += int(getattr(st, "iterations", 0) or 0)
        self.solve_s += time.perf_counter() - t0
        self.n_solves += 1
        if not np.all(np.isfinite(x)):
            raise SolverError(f"linear solve ({self.kind}) returned non-finite values for a {len(b)}-DOF system; "
                              f"the matrix is singular or the data are not finite")
        return x
