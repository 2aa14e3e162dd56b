"""Block-preconditioned Krylov solver for the Biot u-p saddle-point system, and the direct-solver memory estimate.

The discrete Biot step (Taylor-Hood P2-P1, any sign convention) reads

    [ A    X ] [u]   [f]          A  = elasticity stiffness (SPD once Dirichlet rows are set),
    [ Y    Z ] [p] = [g],         X, Y = +-alpha * coupling  (X ~ Y^T up to sign and scale),
                                  Z  = -+ (S/dt * Mp + kappa * Lp)   (storage mass + mobility Laplacian).

Preconditioner (Murphy, Golub & Wathen 2000; for Biot: White & Borja 2011, Castelletto et al. 2016, "fixed-stress"
Schur approximation of Kim, Tchelepi & Juanes 2011): the block lower-triangular operator

    P = [ A~   0  ]    with  A~^-1 = one smoothed-aggregation AMG V-cycle on A (pyamg, rigid-body near-nullspace
        [ Y   S~  ]          when the DOF coordinates are known) and S~ = Z - Y diag(A)^-1 X,

an algebraic Schur-complement approximation.  For P2-P1 Biot, ``Y diag(A)^-1 X`` is a spectrally equivalent
stand-in for the fixed-stress term ``alpha^2 / K_dr * Mp`` (both are alpha^2/(stiffness) times a pressure mass),
so S~ ~ storage/dt * Mp + mobility * Lp + alpha^2/(K + ...) * Mp as in the design notes, without needing the
mass matrix from the caller (a caller that has a better S~ may pass it as ``schur``).  S~ is applied by one AMG
V-cycle.  The outer Krylov method is restarted GMRES (the preconditioner is a fixed linear operator, so GMRES
rather than FGMRES suffices); MINRES would require a symmetric positive preconditioner and a symmetric sign
convention, which is not assumed here.

Scaling (BENCHMARKS.md: unscaled blocks make MINRES report convergence while 5 % wrong).  The system is first
equilibrated symmetrically, ``D K D y = D b``, ``x = D y``, with ``D_uu = diag(A)^-1/2`` and
``D_pp = diag(|S~|)^-1/2`` so that both diagonal blocks have unit diagonal whatever the units (Pa vs m) and
dt.  Convergence is judged on the TRUE residual r = b - K x recomputed from the unscaled matrix, measured as
``max(||D r|| / ||D b||, ||r|| / ||b||)`` (the plain norm alone lets force-sized rows hide the pressure rows):
the Krylov solve is repeated
from its last iterate with a tighter inner tolerance until the true residual meets ``rtol``, and
:class:`continuum.errors.SolverError` is raised if it does not.

:func:`fits_direct` estimates the memory of a SuperLU factorisation in symmetric mode (MMD on A^T + A, no
pivoting) from the matrix size and density: ``nnz(L+U) ~ c2 * nnz(A) * log2(n)`` in 2D (nested-dissection-like
fill, George 1973) and ``~ c3 * nnz(A) * n^(1/3)`` in 3D, with constants calibrated on measured factors (see
``_FILL_2D``; consistent with BENCHMARKS.md: about 1 M DOFs of 2D P2-P1 fit in 24 GB).
"""
from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

try:  # the core defines the error type; keep this module importable on its own
    from continuum.errors import SolverError
except ImportError:  # pragma: no cover - only while the core is not there
    class SolverError(RuntimeError):
        """Raised when a linear solve does not reach its tolerance."""

log = logging.getLogger(__name__)

__all__ = ["solve_block_iterative", "BlockPreconditioner", "IterativeStats", "fits_direct",
           "estimate_direct_bytes", "rigid_body_modes", "SolverError"]

# bytes per stored factor entry (value 8 + row index 4 + supernode/column overhead), and fill constants
_BYTES_PER_ENTRY = 16.0
# measured (SuperLU symmetric mode, MMD on A^T + A): 2D P2-P1 at 148k DOFs: nnz(L+U) = 3.25e7 = 0.44 nnz(A) log2 n;
# 3D P2-P1 tets: 0.50 / 0.58 / 0.65 nnz(A) n^(1/3) at 6.4k / 14.5k / 27.7k DOFs (factor 1.9 / 10.9 / 28.6 s)
_FILL_2D = 0.6
_FILL_3D = 0.8
# 3D factor time grows ~ n^2 (28.6 s at 27.7k DOFs on 2 cores): beyond this size the iterative path is faster
_DIRECT_3D_MAX = 60_000


def estimate_direct_bytes(n_dofs: int, dim: int, nnz: int) -> float:
    """Estimated peak bytes of a symmetric-mode SuperLU factorisation (factor + matrix copies)."""
    n = max(int(n_dofs), 2)
    if dim == 2:
        fill = _FILL_2D * nnz * np.log2(n)
    elif dim == 3:
        fill = _FILL_3D * nnz * n ** (1.0 / 3.0)
    else:
        raise ValueError(f"estimate_direct_bytes: dim = {dim!r}; expected 2 or 3")
    return _BYTES_PER_ENTRY * fill + 3 * 12.0 * nnz


def _available_bytes() -> float:
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        return 8e9


def fits_direct(n_dofs: int, dim: int, nnz: int, mem_bytes: float | None = None, fraction: float = 0.8) -> bool:
    """True when a direct factorisation is expected to fit in ``fraction`` of ``mem_bytes``.

    ``mem_bytes`` defaults to the currently available physical memory.  3D problems above ``_DIRECT_3D_MAX``
    DOFs go to the iterative path regardless (their factor time grows as n^2 and loses to the iterative solve
    long before memory runs out).
    """
    if n_dofs <= 0 or nnz <= 0:
        raise ValueError(f"fits_direct: n_dofs = {n_dofs!r}, nnz = {nnz!r}; expected positive integers")
    mem = _available_bytes() if mem_bytes is None else float(mem_bytes)
    if dim == 3 and n_dofs > _DIRECT_3D_MAX:
        return False
    return estimate_direct_bytes(n_dofs, dim, nnz) <= fraction * mem


def rigid_body_modes(coords: np.ndarray, component: np.ndarray) -> np.ndarray:
    """Rigid-body modes of the displacement DOFs (near-nullspace for smoothed aggregation).

    ``coords`` (n_u, dim): position of each displacement DOF; ``component`` (n_u,): its component 0..dim-1.
    Returns (n_u, 3) in 2D (two translations, one rotation), (n_u, 6) in 3D.
    """
    coords = np.asarray(coords, float)
    component = np.asarray(component, int)
    n, dim = coords.shape
    if dim == 2:
        B = np.zeros((n, 3))
        B[component == 0, 0] = 1.0
        B[component == 1, 1] = 1.0
        x, y = coords[:, 0], coords[:, 1]
        B[:, 2] = np.where(component == 0, -y, x)
    else:
        B = np.zeros((n, 6))
        for c in range(3):
            B[component == c, c] = 1.0
        x, y, z = coords.T
        # rotations about z, x, y
        B[:, 3] = np.select([component == 0, component == 1], [-y, x], 0.0)
        B[:, 4] = np.select([component == 1, component == 2], [-z, y], 0.0)
        B[:, 5] = np.select([component == 0, component == 2], [z, -x], 0.0)
    return B


@dataclass
class IterativeStats:
    iterations: int = 0
    restarts: int = 0
    residual: float = np.nan
    relres: float = np.nan
    setup_s: float = 0.0
    solve_s: float = 0.0


class BlockPreconditioner:
    """Scaled block lower-triangular preconditioner for the u-p system (see module docstring).

    Build once per matrix (reuse across time steps while dt is unchanged) and call :meth:`solve`.
    """

    def __init__(self, K: sp.spmatrix, n_u: int, near_nullspace: np.ndarray | None = None,
                 schur: sp.spmatrix | None = None, amg_kwargs: dict | None = None):
        import pyamg

        t0 = time.perf_counter()
        K = sp.csr_matrix(K)
        n = K.shape[0]
        if not (0 < n_u < n):
            raise ValueError(f"BlockPreconditioner: n_u = {n_u!r}; expected 0 < n_u < {n} (matrix size)")
        self.n, self.n_u = n, n_u
        A = K[:n_u, :n_u].tocsr()
        X = K[:n_u, n_u:].tocsr()
        Y = K[n_u:, :n_u].tocsr()
        Z = K[n_u:, n_u:].tocsr()
        dA = A.diagonal()
        if np.any(dA <= 0) or not np.all(np.isfinite(dA)):
            raise SolverError("block preconditioner: the displacement block has a non-positive diagonal "
                              f"(min {dA.min():.3e}); is a rigid mode unconstrained or a sign flipped?")
        if schur is None:
            S = (Z - Y @ sp.diags(1.0 / dA) @ X).tocsr()
        else:
            S = sp.csr_matrix(schur)
        dS = S.diagonal()
        # choose the sign that makes S~ positive (symmetric forms have a negative definite Schur complement)
        self.s_sign = -1.0 if np.sum(dS < 0) > np.sum(dS > 0) else 1.0
        S = self.s_sign * S
        dS = np.abs(S.diagonal())
        if np.any(dS == 0) or not np.all(np.isfinite(dS)):
            raise SolverError("block preconditioner: the pressure Schur approximation has a zero diagonal; "
                              "no storage, no mobility and no coupling on some pressure DOF?")
        self.d = np.concatenate([1.0 / np.sqrt(dA), 1.0 / np.sqrt(dS)])
        Du, Dp = sp.diags(self.d[:n_u]), sp.diags(self.d[n_u:])
        self.Ks = (sp.diags(self.d) @ K @ sp.diags(self.d)).tocsr()
        As = (Du @ A @ Du).tocsr()
        self.Ys = (Dp @ Y @ Du).tocsr()
        Ss = (Dp @ S @ Dp).tocsr()
        kw = dict(max_coarse=500)
        if amg_kwargs:
            kw.update(amg_kwargs)
        Bu = None
        if near_nullspace is not None:
            Bu = (np.asarray(near_nullspace, float).T / self.d[:n_u]).T  # modes in scaled variables
        self.amg_u = pyamg.smoothed_aggregation_solver(As, B=Bu, symmetry="symmetric", **kw)
        self.amg_p = pyamg.smoothed_aggregation_solver(Ss, symmetry="nonsymmetric" if schur is None else "symmetric",
                                                       **kw)
        self.Mu = self.amg_u.aspreconditioner(cycle="V")
        self.Mp = self.amg_p.aspreconditioner(cycle="V")
        self.setup_s = time.perf_counter() - t0
        self.operator = spla.LinearOperator((n, n), matvec=self._apply, dtype=float)

    def _apply(self, r):
        r = np.asarray(r).ravel()
        n_u = self.n_u
        zu = self.Mu @ r[:n_u]
        zp = self.s_sign * (self.Mp @ (r[n_u:] - self.Ys @ zu))
        return np.concatenate([zu, zp])

    def _scaled_residual(self, r, b):
        """||D r|| / ||D b|| with the equilibrating D (both diagonal blocks of D K D have unit diagonal), and
        the plain ||r|| / ||b||; the larger of the two is the convergence measure.  Without D the force rows
        (~1e5 N) hide the pressure rows (~1e-12 m^3/s) and a 5 % wrong pressure passes."""
        return max(np.linalg.norm(self.d * r) / np.linalg.norm(self.d * b), np.linalg.norm(r) / np.linalg.norm(b))

    def solve(self, b, x0=None, rtol=1e-10, maxiter=500, restart=100, max_rounds=6, K=None):
        """Solve K x = b to a TRUE residual ``rtol``; returns (x, IterativeStats).

        The measure is ``max(||D r|| / ||D b||, ||r|| / ||b||)`` with ``r = b - K x`` recomputed from the
        unscaled matrix (not the Krylov method's own estimate); ``stats.relres`` reports ``||r|| / ||b||``.
        """
        t0 = time.perf_counter()
        b = np.asarray(b, float)
        bnorm = np.linalg.norm(b)
        stats = IterativeStats(setup_s=self.setup_s)
        if bnorm == 0.0:
            stats.residual = 0.0
            return np.zeros_like(b), stats
        bs = self.d * b
        y = np.zeros_like(b) if x0 is None else np.asarray(x0, float) / self.d
        Korig = K
        inner = rtol
        count = [0]

        def cb(_):
            count[0] += 1

        res = np.inf
        for rnd in range(max_rounds):
            y, info = spla.gmres(self.Ks, bs, x0=y, rtol=inner, atol=0.0, restart=restart, maxiter=maxiter,
                                 M=self.operator, callback=cb, callback_type="pr_norm")
            if not np.all(np.isfinite(y)):
                raise SolverError("iterative u-p solve produced non-finite values (NaN/Inf); check the material "
                                  "parameters and boundary conditions")
            x = self.d * y
            r = b - (Korig @ x if Korig is not None else (self.Ks @ y) / self.d)
            res = self._scaled_residual(r, b)
            stats.restarts = rnd
            stats.relres = float(np.linalg.norm(r) / bnorm)
            log.debug("block GMRES round %d: info=%d, %d iterations so far, true residual %.3e", rnd, info, count[0],
                      res)
            if res <= rtol:
                break
            # the scaled residual met its tolerance but the true one did not: tighten by the observed gap
            inner = max(inner * min(0.1, rtol / res), 1e-16)
        stats.iterations = count[0]
        stats.residual = res
        stats.solve_s = time.perf_counter() - t0
        if not res <= rtol:
            raise SolverError(f"iterative u-p solve did not converge: true relative residual {res:.3e} > rtol "
                              f"{rtol:.1e} after {count[0]} GMRES iterations; use linear_solver='direct' or a "
                              "finer rtol/maxiter")
        return x, stats


def solve_block_iterative(A, b, n_u, x0=None, rtol=1e-10, near_nullspace=None, schur=None, maxiter=500,
                          restart=100, preconditioner: BlockPreconditioner | None = None):
    """Solve the u-p saddle-point system ``A x = b`` (u DOFs first, ``n_u`` of them) iteratively.

    Returns ``(x, stats)``; ``stats.residual`` is the true scaled residual (see
    :meth:`BlockPreconditioner.solve`), guaranteed ``<= rtol`` (else :class:`SolverError`); ``stats.relres`` the
    plain relative residual.  Pass a ``preconditioner`` built earlier to reuse its
    AMG hierarchies across time steps with the same matrix.
    """
    A = sp.csr_matrix(A)
    if preconditioner is None:
        preconditioner = BlockPreconditioner(A, n_u, near_nullspace=near_nullspace, schur=schur)
    return preconditioner.solve(b, x0=x0, rtol=rtol, maxiter=maxiter, restart=restart, K=A)
