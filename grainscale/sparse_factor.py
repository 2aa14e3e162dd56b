"""Fill-reducing ordering and the reused factor of the pore-pressure system (``fluid_flow.FlowSolver``).

* ``nested_dissection``: geometric nested dissection of the pore graph (George 1973): recursive coordinate
  bisection of the pore centroids at the median across the longer extent, the separator (the smaller of the two
  sides' boundary sets) numbered after both halves, parts of at most ``ND_LEAF`` pores ordered by SuperLU's
  MMD(A^T+A).  For a planar graph of n vertices the factor's fill is O(n log n) (Lipton, Rose & Tarjan 1979), as
  for a good global minimum-degree ordering, but at 2e5 pores it is computed ~10x faster, which is what makes
  refactoring affordable when the conductances change every step (benchmarks/results/flow.md).
* the sweeps of ``supernodal_cholesky.CholeskySolve`` (the default preconditioner of ``FlowSolver``, ``_packed_solve``):
  forward with the unit L, backward with D L^T from the same packed L, so one factor is stored (half the bytes of
  L + U).
* ``LUSolve``: the same with the L and U factors of a SuperLU object (``solver="lu-pcg"``), repacked.
* Both pack by supernodes (groups of consecutive columns with the same rows below them store those rows once),
  float32 values and int32 indices: ~30 % fewer bytes than column CSC; the preconditioned CG of ``FlowSolver``
  corrects the single precision. A solve costs ~1.3 ns per nonzero of the two triangles at 2e3 pores (in cache) and
  ~1.7-2.1 ns at 2e5 (the factor streams from L3; the indexed accesses, not the bandwidth, set the pace: 2.5-5 GB/s
  of the 16-25 GB/s a plain stream gets here), and the nonzeros per pore grow like log n (18 at 2e3 pores, 43-44 at
  2e5), so its cost per pore is ~3x higher at 2e5 pores than at 2e3 (benchmarks/results/flow.md: where the cost per
  pore grows, five sizes; the supernodal Cholesky against SuperLU's LU).
"""
from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import InstabilityError

__all__ = ["nested_dissection", "PackedSolve", "LUSolve", "ND_MIN_PORES", "ND_LEAF"]

ND_MIN_PORES = 40000     # "auto": nested dissection from this many pores on (MMD below: less fill there)
ND_LEAF = 1024           # nested-dissection parts of at most this many pores are ordered by MMD


def nested_dissection(indptr, indices, xy, leaf=ND_LEAF):
    """Fill-reducing symmetric ordering (permutation, new -> old) of the graph (CSR ``indptr``, ``indices``)
    with vertex coordinates ``xy`` (n,2): geometric nested dissection (George 1973; recursive coordinate
    bisection at the median across the longer extent; the separator is the smaller of the two sides' sets of
    vertices with a neighbour across, numbered after both halves), parts of at most ``leaf`` vertices ordered by
    SuperLU's MMD(A^T+A).  On the pore graph (planar, degree <= 3) its factor has about the fill of a global
    MMD but costs ~10x less to compute at 2e5 pores, where global MMD leaves large dense fronts."""
    indptr = np.asarray(indptr, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64)
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    n = len(indptr) - 1
    if xy.shape[0] != n:
        raise ValueError(f"xy has {xy.shape[0]} rows; expected {n} (one per pore)")
    out = np.empty(n, dtype=np.int64)
    side = np.zeros(n, dtype=np.int8)
    stack = [(np.arange(n, dtype=np.int64), 0)]
    leaves = []

    def boundary(part, other):
        deg = indptr[part + 1] - indptr[part]
        offs = np.arange(deg.sum()) - np.repeat(np.cumsum(deg) - deg, deg)
        hit = side[indices[np.repeat(indptr[part], deg) + offs]] == other
        mask = np.zeros(len(part), dtype=bool)
        mask[np.repeat(np.arange(len(part)), deg)[hit]] = True
        return mask

    while stack:
        idx, start = stack.pop()
        m = len(idx)
        if m <= leaf:
            out[start:start + m] = idx
            leaves.append((start, m))
            continue
        pts = xy[idx]
        ext = pts.max(axis=0) - pts.min(axis=0)
        order = np.argsort(pts[:, 0 if ext[0] >= ext[1] else 1], kind="stable")
        a, b = idx[order[:m // 2]], idx[order[m // 2:]]
        side[a] = 1
        side[b] = 2
        ma = boundary(a, 2)
        mb = boundary(b, 1)
        side[idx] = 0
        if ma.sum() <= mb.sum():
            sep, a = a[ma], a[~ma]
        else:
            sep, b = b[mb], b[~mb]
        out[start + m - len(sep):start + m] = np.sort(sep)
        stack.append((a, start))
        stack.append((b, start + len(a)))
    pattern = sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n, n))
    for start, m in leaves:
        if m < 8:
            continue
        blk = np.sort(out[start:start + m])
        sub = (pattern[blk][:, blk] + sp.identity(m, format="csr") * (10.0 * m)).tocsc()
        lu = spla.splu(sub, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
        out[start:start + m] = blk[np.argsort(lu.perm_c)]
    return out


@numba.njit(cache=True)
def _sn_partition(P, I, sn):
    """Supernodes of a lower-triangular CSC (sorted rows, diagonal first): column j+1 joins j's supernode when
    rows(j) = {j} + {j+1} + rows(j+1) minus its diagonal.  Writes column starts into sn; returns their count."""
    n = P.shape[0] - 1
    ns = 0
    sn[0] = 0
    for j in range(n - 1):
        a0 = P[j] + 1            # strict rows of j
        a1 = P[j + 1]
        b0 = P[j + 1] + 1        # strict rows of j+1
        b1 = P[j + 2]
        same = (a1 - a0) == (b1 - b0) + 1 and a1 > a0 and I[a0] == j + 1
        if same:
            for k in range(b1 - b0):
                if I[a0 + 1 + k] != I[b0 + k]:
                    same = False
                    break
        if not same:
            ns += 1
            sn[ns] = j + 1
    ns += 1
    sn[ns] = n
    return ns


@numba.njit(cache=True)
def _sn_sizes(P, sn, ns):
    nt = 0
    nr = 0
    nv = 0
    for s in range(ns):
        c0 = sn[s]
        c1 = sn[s + 1]
        b = c1 - c0
        # rows below the block: strict rows of the last column
        r = P[c1] - P[c1 - 1] - 1
        nt += b * (b - 1) // 2
        nr += r
        nv += r * b
    return nt, nr, nv


@numba.njit(cache=True)
def _sn_pack(P, I, X, sn, ns, tri_ptr, tri, r_ptr, r_idx, rv_ptr, rv, diag):
    n = P.shape[0] - 1
    for j in range(n):
        diag[j] = X[P[j]]
    t = 0
    rr = 0
    vv = 0
    for s in range(ns):
        c0 = sn[s]
        c1 = sn[s + 1]
        b = c1 - c0
        tri_ptr[s] = t
        r_ptr[s] = rr
        rv_ptr[s] = vv
        nr = P[c1] - P[c1 - 1] - 1
        for lc in range(b):
            c = c0 + lc
            k0 = P[c] + 1
            # triangle rows c+1..c1-1 come first (sorted), then the rows below the block
            for lr in range(lc + 1, b):
                tri[t] = X[k0 + lr - lc - 1]
                t += 1
            kb = k0 + (b - 1 - lc)
            for k in range(nr):
                rv[vv + k * b + lc] = X[kb + k]
        kl = P[c1 - 1] + 1
        for k in range(nr):
            r_idx[rr + k] = I[kl + k]
        rr += nr
        vv += nr * b
    tri_ptr[ns] = t
    r_ptr[ns] = rr
    rv_ptr[ns] = vv


@numba.njit(cache=True)
def _sn_forward(sn, tri_ptr, tri, r_ptr, r_idx, rv_ptr, rv, w):
    """w = (I + M)^{-1} w, M strictly lower, packed by supernodes (scatter form)."""
    ns = sn.shape[0] - 1
    for s in range(ns):
        c0 = sn[s]
        b = sn[s + 1] - c0
        t = tri_ptr[s]
        for lc in range(b):
            wc = w[c0 + lc]
            for lr in range(lc + 1, b):
                w[c0 + lr] -= tri[t] * wc
                t += 1
        r0 = r_ptr[s]
        nr = r_ptr[s + 1] - r0
        v = rv_ptr[s]
        if b == 1:
            wc = w[c0]
            for k in range(nr):
                w[r_idx[r0 + k]] -= rv[v + k] * wc
        else:
            for k in range(nr):
                acc = 0.0
                for lc in range(b):
                    acc += rv[v + k * b + lc] * w[c0 + lc]
                w[r_idx[r0 + k]] -= acc


@numba.njit(cache=True)
def _sn_backward(sn, tri_ptr, tri, r_ptr, r_idx, rv_ptr, rv, dinv, acc, w, unit):
    """Solve U x = w in place, M strictly lower packed by supernodes (gather form), from the last column:
    ``unit`` False: U^T = D + M (SuperLU's U), x_j = (w_j - sum_{i>j} M_ij x_i) dinv_j;
    ``unit`` True: U = D L^T with L = I + M (the Cholesky's L), x_j = w_j dinv_j - sum_{i>j} M_ij x_i."""
    ns = sn.shape[0] - 1
    for s in range(ns - 1, -1, -1):
        c0 = sn[s]
        b = sn[s + 1] - c0
        r0 = r_ptr[s]
        nr = r_ptr[s + 1] - r0
        v = rv_ptr[s]
        if b == 1:
            a = 0.0
            for k in range(nr):
                a += rv[v + k] * w[r_idx[r0 + k]]
            w[c0] = w[c0] * dinv[c0] - a if unit else (w[c0] - a) * dinv[c0]
            continue
        for lc in range(b):
            acc[lc] = 0.0
        for k in range(nr):
            xr = w[r_idx[r0 + k]]
            base = v + k * b
            for lc in range(b):
                acc[lc] += rv[base + lc] * xr
        # triangle, columns from the last: entries of column lc are tri[off(lc) .. off(lc) + b-2-lc]
        for lc in range(b - 1, -1, -1):
            off = tri_ptr[s] + lc * (b - 1) - lc * (lc - 1) // 2
            a = acc[lc]
            for lr in range(lc + 1, b):
                a += tri[off + lr - lc - 1] * w[c0 + lr]
            w[c0 + lc] = w[c0 + lc] * dinv[c0 + lc] - a if unit else (w[c0 + lc] - a) * dinv[c0 + lc]


@numba.njit(cache=True)
def _packed_solve(l0, l1, l2, l3, l4, l5, l6, u0, u1, u2, u3, u4, u5, u6, dinv, unit, perm_in, perm_out, acc, b, w,
                  x):
    """x = A^{-1} b with a factor packed by supernodes: forward sweep with the unit lower L (l*), backward with U
    through its transpose (u*; ``_sn_backward``: SuperLU's U^T = D + M, or the Cholesky's D L^T from L itself,
    ``unit``); ``perm_in`` / ``perm_out`` (old -> new) the row and column permutations.  float32 factors, float64
    accumulation.  Returns b.x (CG's r.z)."""
    n = b.shape[0]
    for i in range(n):
        w[perm_in[i]] = b[i]
    _sn_forward(l0, l1, l2, l3, l4, l5, l6, w)
    _sn_backward(u0, u1, u2, u3, u4, u5, u6, dinv, acc, w, unit)
    s = 0.0
    for i in range(n):
        xi = w[perm_out[i]]
        x[i] = xi
        s += b[i] * xi
    return s


@numba.njit(cache=True)
def _transpose(n, P, I, X, P2, I2, X2):
    """CSC (P, I, X) of an n x n matrix -> CSC of its transpose (row indices come out sorted)."""
    for k in range(n + 1):
        P2[k] = 0
    for k in range(P[n]):
        P2[I[k] + 1] += 1
    for k in range(n):
        P2[k + 1] += P2[k]
    nxt = P2[:n].copy()
    for j in range(n):
        for k in range(P[j], P[j + 1]):
            r = I[k]
            d = nxt[r]
            I2[d] = j
            X2[d] = X[k]
            nxt[r] = d + 1


def _csc_transpose(n, P, I, X):
    P2 = np.empty(n + 1, dtype=np.int64)
    I2 = np.empty(len(I), dtype=np.int32)
    X2 = np.empty(len(X), dtype=X.dtype)
    _transpose(n, P.astype(np.int64), I, X, P2, I2, X2)
    return P2, I2, X2


def _pack_lower(P, I, X):
    """Supernodal packing of a lower-triangular CSC with sorted rows and the diagonal stored: column starts of
    the supernodes, their dense strict triangles, the rows below each supernode (stored once) and their values
    row-major (float32).  Returns (packed tuple, diagonal)."""
    n = len(P) - 1
    if not (np.all(P[1:] > P[:-1]) and np.array_equal(I[P[:-1]], np.arange(n))):
        raise InstabilityError("pressure solve: a factor column has no diagonal entry", n=n)
    sn = np.empty(n + 1, np.int64)
    ns = _sn_partition(P, I, sn)
    sn = sn[:ns + 1].copy()
    nt, nr, nv = _sn_sizes(P, sn, ns)
    tri_ptr = np.empty(ns + 1, np.int64)
    r_ptr = np.empty(ns + 1, np.int64)
    rv_ptr = np.empty(ns + 1, np.int64)
    tri = np.empty(nt, np.float32)
    r_idx = np.empty(nr, np.int32)
    rv = np.empty(nv, np.float32)
    diag = np.empty(n)
    _sn_pack(P, I, X, sn, ns, tri_ptr, tri, r_ptr, r_idx, rv_ptr, rv, diag)
    return (sn, tri_ptr, tri, r_ptr, r_idx, rv_ptr, rv), diag


class PackedSolve:
    """x = A^{-1} r with a packed factor: ``solve_dot(r, out)`` (returns r.out) in the subclass, and the call."""

    def __call__(self, r, out=None):
        if out is None:
            out = np.empty_like(r)
        self.solve_dot(r, out)
        return out


class LUSolve(PackedSolve):
    """Callable x = A^{-1} r with the factors of a SuperLU object in numba column sweeps.  With ``pre`` (a
    permutation new -> old) the factors are those of ``A[pre][:, pre]`` and the permutations are folded in."""

    def __init__(self, lu, pre=None):
        L = lu.L
        U = lu.U
        n = lu.shape[0]
        # L with its rows sorted in each column (SuperLU's are not); U^T = CSC of U transposed (lower, diagonal
        # first, sorted by the transpose)
        L.sort_indices()
        Ls = (L.indptr.astype(np.int64), L.indices.astype(np.int32), L.data)
        Ut = _csc_transpose(n, U.indptr, U.indices, U.data)
        # supernodes store one row list per group of columns and float32 values: ~30 % fewer bytes than column
        # CSC for the sweeps (the factor leaves the caches at 2e5 pores); CG corrects the single precision
        self.L, _ = _pack_lower(*Ls)
        self.U, d = _pack_lower(*Ut)
        if not (np.all(np.isfinite(d)) and np.all(d != 0.0)):
            raise InstabilityError("pressure solve: zero pivot in the factorisation", n=n)
        self.dinv = 1.0 / d
        self.acc = np.zeros(max(int(np.diff(self.U[0]).max()), 1))
        self.perm_r = lu.perm_r.astype(np.int64)
        self.perm_c = lu.perm_c.astype(np.int64)
        if pre is not None:
            inv = np.empty(len(pre), dtype=np.int64)
            inv[pre] = np.arange(len(pre))
            self.perm_r = np.ascontiguousarray(self.perm_r[inv])
            self.perm_c = np.ascontiguousarray(self.perm_c[inv])
        self.w = np.zeros(n)
        self.nnz = L.nnz + U.nnz

    def solve_dot(self, r, out):
        """out = A^{-1} r; returns r.out."""
        return _packed_solve(*self.L, *self.U, self.dinv, False, self.perm_r, self.perm_c, self.acc, r, self.w,
                             out)

