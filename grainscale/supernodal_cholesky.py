"""Supernodal Cholesky factor of the pore-pressure system, refactored on a pattern analysed once per topology.

The system of ``fluid_flow`` is symmetric positive definite and kept in throat form: a diagonal ``dg`` (n,) and one
coupling ``-off[t]`` per throat ``conns[t] = (i, j)``.  With a fill-reducing permutation ``pre`` (new -> old;
``sparse_factor.nested_dissection`` or a minimum-degree order), ``A[pre][:, pre] = L D L^T`` with L unit lower
triangular.  The factorisation is split as in every sparse Cholesky code (Davis 2006, *Direct Methods for Sparse
Linear Systems*, ch. 4):

* **symbolic, once per topology** (``CholeskyPattern``): the elimination tree (Liu 1986: parent(j) = the first
  off-diagonal row of column j of L), each row's pattern as its reach in that tree from the row's entries in A, the
  column counts and rows of L from those, and the supernodes: runs of consecutive columns j, j+1 whose rows below
  the diagonal are nested, rows(j) = {j+1} + rows(j+1), so that the run's rows below it are stored once and its
  values form one dense block.  It depends on the pattern only, not on the values, so conductances, storage
  terms and the set of drained pores can change freely (a drained pore's couplings are zero in ``off``).
* **numeric, at every refactorisation** (``factor_numeric``): left-looking supernodal Cholesky (Ng & Peyton 1993;
  the scheme of CHOLMOD's supernodal factor): for each supernode s in order, its block of A is scattered into a
  dense row-major panel, every earlier supernode d whose rows reach s's columns subtracts L_d[rows >= s] L_d[rows
  in s]^T (d is found by a linked list keyed on its next row, so each update is visited once), and the panel is
  factored densely by rows (contiguous dot products).  Values are float64; the flops are those of the exact factor
  (0.30 G multiply-adds at 2e5 pores, 72 % of them in the updates between supernodes and >90 % in supernodes at
  least 8 columns wide, the separators).  The updates run in numba loops, two rows by two columns per pass: BLAS
  (``np.dot``) was faster with one thread (0.16 s) but cost 0.31 s of CPU with OpenBLAS's default two (spinning
  threads), and the loops need no thread settings and give the same result on every machine.
* **packing for the sweeps** (``pack_unit_lower``): L's values divided by their column's diagonal, in float32, in
  the supernodal layout the sweeps of ``sparse_factor`` read, and D^{-1} in float64.  Both sweeps read the same
  L (U = D L^T is not stored): half the bytes of keeping L and U as SuperLU does.

Measured (benchmarks/results/flow.md, the supernodal Cholesky against SuperLU's LU): a refactorisation (numeric factor +
packing) takes 0.21-0.23 s of CPU at 2e5 pores, 21 ms at 2e4 and 0.77 ms at 2e3, where SuperLU's LU and the repacking of
its L and U took 0.65-0.95 s, 100 ms and 5.2 ms.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .errors import InstabilityError
from .sparse_factor import PackedSolve, _packed_solve, _sn_partition

__all__ = ["CholeskyPattern", "CholeskySolve", "analyse", "factor_numeric", "pack_unit_lower"]


@numba.njit(cache=True)
def _throat_columns(n, conns, inv, up_ptr, up_lo, lo_ptr, lo_row, lo_th):
    """Both triangles of the permuted pattern by throat: for each new index k the lower-numbered neighbours
    (``up``, the upper part's column k = row k's entries left of the diagonal) and for each column c the rows below
    it with the throat that gives the value (``lo``)."""
    nt = conns.shape[0]
    for k in range(n + 1):
        up_ptr[k] = 0
        lo_ptr[k] = 0
    for t in range(nt):
        a = inv[conns[t, 0]]
        b = inv[conns[t, 1]]
        hi = max(a, b)
        lo = min(a, b)
        up_ptr[hi + 1] += 1
        lo_ptr[lo + 1] += 1
    for k in range(n):
        up_ptr[k + 1] += up_ptr[k]
        lo_ptr[k + 1] += lo_ptr[k]
    nu = up_ptr[:n].copy()
    nl = lo_ptr[:n].copy()
    for t in range(nt):
        a = inv[conns[t, 0]]
        b = inv[conns[t, 1]]
        hi = max(a, b)
        lo = min(a, b)
        up_lo[nu[hi]] = lo
        nu[hi] += 1
        lo_row[nl[lo]] = hi
        lo_th[nl[lo]] = t
        nl[lo] += 1


@numba.njit(cache=True)
def _etree(n, up_ptr, up_lo, parent, anc):
    """Elimination tree (Liu 1986) with path compression through ``anc``."""
    for k in range(n):
        parent[k] = -1
        anc[k] = -1
        for e in range(up_ptr[k], up_ptr[k + 1]):
            i = up_lo[e]
            while i != -1 and i < k:
                nxt = anc[i]
                anc[i] = k
                if nxt == -1:
                    parent[i] = k
                i = nxt


@numba.njit(cache=True)
def _row_patterns(n, up_ptr, up_lo, parent, mark, nxt, rows, fill):
    """Row k of L is the union of the tree paths from each entry A[k, i] (i < k) up to k (its reach).  Each visit
    of column j from row k advances ``nxt[j]``: from zero, the counting pass (``fill`` False) leaves the column
    counts there; from the column starts, the filling pass also writes k at ``rows[nxt[j]]`` (rows of each column
    in increasing order, so they come out sorted with the diagonal first)."""
    for k in range(n):
        mark[k] = -1
    for k in range(n):
        mark[k] = k
        if fill:
            rows[nxt[k]] = k
        nxt[k] += 1
        for e in range(up_ptr[k], up_ptr[k + 1]):
            i = up_lo[e]
            while mark[i] != k:
                mark[i] = k
                if fill:
                    rows[nxt[i]] = k
                nxt[i] += 1
                i = parent[i]


@numba.njit(cache=True)
def _supernode_rows(P, I, sn, r_ptr, r_idx, b_ptr, snode_of):
    """Rows below each supernode (the strict rows of its last column), the offsets of its dense m x b panel
    (m = b + rows below) and the supernode of each column."""
    ns = sn.shape[0] - 1
    rr = 0
    bb = 0
    for s in range(ns):
        c0 = sn[s]
        c1 = sn[s + 1]
        b = c1 - c0
        for c in range(c0, c1):
            snode_of[c] = s
        r_ptr[s] = rr
        b_ptr[s] = bb
        k0 = P[c1 - 1] + 1
        nr = P[c1] - k0
        for k in range(nr):
            r_idx[rr + k] = I[k0 + k]
        rr += nr
        bb += (b + nr) * b
    r_ptr[ns] = rr
    b_ptr[ns] = bb


@dataclass
class CholeskyPattern:
    """The symbolic factor: the permutation and the supernodal structure of L (arrays, new numbering)."""
    n: int
    pre: np.ndarray          # (n,) new -> old
    inv: np.ndarray          # (n,) old -> new
    lo_ptr: np.ndarray       # (n+1,) permuted A below the diagonal, by column: rows and the throat of each
    lo_row: np.ndarray
    lo_th: np.ndarray
    sn: np.ndarray           # (ns+1,) first column of each supernode
    r_ptr: np.ndarray        # (ns+1,) rows below each supernode: r_idx[r_ptr[s]:r_ptr[s+1]] (sorted)
    r_idx: np.ndarray
    b_ptr: np.ndarray        # (ns+1,) offsets of the dense (b + nr) x b row-major panels
    snode_of: np.ndarray     # (n,) supernode of each column
    nnz: int                 # nonzeros of L, diagonal included

    @property
    def n_supernodes(self) -> int:
        return len(self.sn) - 1


def analyse(n, conns, pre) -> CholeskyPattern:
    """Symbolic factorisation of the n x n throat-form system with couplings on ``conns`` (Nth,2), ordered by
    ``pre`` (new -> old)."""
    n = int(n)
    conns = np.ascontiguousarray(conns, dtype=np.int64).reshape(-1, 2)
    pre = np.ascontiguousarray(pre, dtype=np.int64)
    if pre.shape != (n,) or not np.array_equal(np.sort(pre), np.arange(n)):
        raise ValueError(f"pre must be a permutation of range({n})")
    inv = np.empty(n, dtype=np.int64)
    inv[pre] = np.arange(n)
    nt = len(conns)
    up_ptr = np.empty(n + 1, np.int64)
    up_lo = np.empty(nt, np.int64)
    lo_ptr = np.empty(n + 1, np.int64)
    lo_row = np.empty(nt, np.int64)
    lo_th = np.empty(nt, np.int64)
    _throat_columns(n, conns, inv, up_ptr, up_lo, lo_ptr, lo_row, lo_th)
    parent = np.empty(n, np.int64)
    work = np.empty(n, np.int64)
    _etree(n, up_ptr, up_lo, parent, work)
    cnt = np.zeros(n, np.int64)
    _row_patterns(n, up_ptr, up_lo, parent, work, cnt, cnt[:0], False)
    colptr = np.zeros(n + 1, np.int64)
    np.cumsum(cnt, out=colptr[1:])
    rows = np.empty(colptr[n], np.int64)
    _row_patterns(n, up_ptr, up_lo, parent, work, colptr[:n].copy(), rows, True)
    sn = np.empty(n + 1, np.int64)
    ns = _sn_partition(colptr, rows, sn)
    sn = sn[:ns + 1].copy()
    nr = np.diff(colptr)[sn[1:] - 1] - 1
    r_ptr = np.empty(ns + 1, np.int64)
    r_idx = np.empty(int(nr.sum()), np.int32)
    b_ptr = np.empty(ns + 1, np.int64)
    snode_of = np.empty(n, np.int64)
    _supernode_rows(colptr, rows, sn, r_ptr, r_idx, b_ptr, snode_of)
    return CholeskyPattern(n, pre, inv, lo_ptr, lo_row, lo_th, sn, r_ptr, r_idx, b_ptr, snode_of,
                           int(colptr[n]))


@numba.njit(cache=True, fastmath={"reassoc", "contract"})
def _update_loops(B, v0, bd, nrow, ncol, rel, base, b):
    """B[base + rel[ii] b + rel[jj]] -= X[ii] . X[jj] for jj < ncol, ii >= jj, X the nrow x bd row-major rows of
    a descendant at B[v0:]; pairs of rows and of columns at once (four independent dot products per pass)."""
    for jj in range(0, ncol - 1, 2):
        c0 = rel[jj]
        c1 = rel[jj + 1]
        vj0 = v0 + jj * bd
        vj1 = vj0 + bd
        # the 2 x 2 corner (jj, jj + 1) x (jj, jj + 1): lower part only
        a00 = 0.0
        a10 = 0.0
        a11 = 0.0
        for k in range(bd):
            x0 = B[vj0 + k]
            x1 = B[vj1 + k]
            a00 += x0 * x0
            a10 += x1 * x0
            a11 += x1 * x1
        B[base + c0 * b + c0] -= a00
        B[base + c1 * b + c0] -= a10
        B[base + c1 * b + c1] -= a11
        ii = jj + 2
        while ii < nrow - 1:
            vi0 = v0 + ii * bd
            vi1 = vi0 + bd
            a00 = 0.0
            a01 = 0.0
            a10 = 0.0
            a11 = 0.0
            for k in range(bd):
                y0 = B[vj0 + k]
                y1 = B[vj1 + k]
                x0 = B[vi0 + k]
                x1 = B[vi1 + k]
                a00 += x0 * y0
                a01 += x0 * y1
                a10 += x1 * y0
                a11 += x1 * y1
            r0 = base + rel[ii] * b
            r1 = base + rel[ii + 1] * b
            B[r0 + c0] -= a00
            B[r0 + c1] -= a01
            B[r1 + c0] -= a10
            B[r1 + c1] -= a11
            ii += 2
        if ii < nrow:
            vi0 = v0 + ii * bd
            a00 = 0.0
            a01 = 0.0
            for k in range(bd):
                x0 = B[vi0 + k]
                a00 += x0 * B[vj0 + k]
                a01 += x0 * B[vj1 + k]
            r0 = base + rel[ii] * b
            B[r0 + c0] -= a00
            B[r0 + c1] -= a01
    if ncol % 2 == 1:
        jj = ncol - 1
        col = rel[jj]
        vj = v0 + jj * bd
        for ii in range(jj, nrow):
            vi = v0 + ii * bd
            acc = 0.0
            for k in range(bd):
                acc += B[vi + k] * B[vj + k]
            B[base + rel[ii] * b + col] -= acc


@numba.njit(cache=True)
def _factor(sn, r_ptr, r_idx, b_ptr, snode_of, lo_ptr, lo_row, lo_th, pre, dg, off, B, rmap, rel, head, link, nxt):
    """Left-looking supernodal Cholesky A = L L^T into the row-major panels B (module docstring).  Returns -1, or
    the column whose pivot was not positive."""
    ns = sn.shape[0] - 1
    for s in range(ns):
        head[s] = -1
    for s in range(ns):
        c0 = sn[s]
        b = sn[s + 1] - c0
        r0 = r_ptr[s]
        nr = r_ptr[s + 1] - r0
        m = b + nr
        base = b_ptr[s]
        for i in range(b):
            rmap[c0 + i] = i
        for k in range(nr):
            rmap[r_idx[r0 + k]] = b + k
        for e in range(base, base + m * b):
            B[e] = 0.0
        # this supernode's columns of A (lower part): diagonal and one coupling per throat
        for lc in range(b):
            c = c0 + lc
            B[base + lc * b + lc] = dg[pre[c]]
            for e in range(lo_ptr[c], lo_ptr[c + 1]):
                B[base + rmap[lo_row[e]] * b + lc] -= off[lo_th[e]]
        # updates from the earlier supernodes d with rows in [c0, c0 + b): B -= L_d[rows >= c0] L_d[rows in s]^T
        d = head[s]
        while d != -1:
            dnext = link[d]
            bd = sn[d + 1] - sn[d]
            rd = r_ptr[d]
            nd = r_ptr[d + 1] - rd
            bdp = b_ptr[d]
            p = nxt[d]
            q = p
            while q < nd and r_idx[rd + q] < c0 + b:
                q += 1
            nrow = nd - p
            ncol = q - p
            for ii in range(nrow):
                rel[ii] = rmap[r_idx[rd + p + ii]]      # rows of s's columns map to their local column
            v0 = bdp + (bd + p) * bd
            _update_loops(B, v0, bd, nrow, ncol, rel, base, b)
            if q < nd:
                t = snode_of[r_idx[rd + q]]
                nxt[d] = q
                link[d] = head[t]
                head[t] = d
            d = dnext
        # dense factor of the panel by rows: L[i, j] = (B[i, j] - L[i, :j] . L[j, :j]) / L[j, j]
        for i in range(m):
            ri = base + i * b
            for j in range(min(i + 1, b)):
                rj = base + j * b
                acc = B[ri + j]
                for k in range(j):
                    acc -= B[ri + k] * B[rj + k]
                if i == j:
                    if not acc > 0.0:
                        return c0 + j
                    B[ri + j] = np.sqrt(acc)
                else:
                    B[ri + j] = acc / B[rj + j]
        if nr > 0:
            t = snode_of[r_idx[r0]]
            nxt[s] = 0
            link[s] = head[t]
            head[t] = s
    return -1


@numba.njit(cache=True)
def _pack(sn, r_ptr, b_ptr, B, tri_ptr, tri, rv_ptr, rv, dinv):
    """Unit-lower float32 packing of the panels for ``sparse_factor``'s sweeps, and D^{-1} = 1 / L_jj^2."""
    ns = sn.shape[0] - 1
    t = 0
    v = 0
    for s in range(ns):
        c0 = sn[s]
        b = sn[s + 1] - c0
        nr = r_ptr[s + 1] - r_ptr[s]
        base = b_ptr[s]
        tri_ptr[s] = t
        rv_ptr[s] = v
        for lc in range(b):
            ljj = B[base + lc * b + lc]
            dinv[c0 + lc] = 1.0 / (ljj * ljj)
            for lr in range(lc + 1, b):
                tri[t] = B[base + lr * b + lc] / ljj
                t += 1
        for k in range(nr):
            row = base + (b + k) * b
            for lc in range(b):
                rv[v + k * b + lc] = B[row + lc] / B[base + lc * b + lc]
        v += nr * b
    tri_ptr[ns] = t
    rv_ptr[ns] = v


def factor_numeric(pat: CholeskyPattern, dg, off, work=None):
    """Numeric Cholesky of the system (diagonal ``dg`` (n,), couplings ``off`` (Nth,)) on the pattern; returns the
    float64 panels (reusable as ``work``).  A pivot that is not positive raises InstabilityError."""
    ns = pat.n_supernodes
    B = work if work is not None and len(work) == pat.b_ptr[ns] else np.empty(pat.b_ptr[ns])
    rmap = np.empty(pat.n, np.int64)
    rel = np.empty(pat.n, np.int64)
    head = np.empty(ns, np.int64)
    link = np.empty(ns, np.int64)
    nxt = np.empty(ns, np.int64)
    bad = _factor(pat.sn, pat.r_ptr, pat.r_idx, pat.b_ptr, pat.snode_of, pat.lo_ptr, pat.lo_row, pat.lo_th,
                  pat.pre, np.asarray(dg, dtype=np.float64), np.asarray(off, dtype=np.float64), B, rmap, rel, head,
                  link, nxt)
    if bad >= 0:
        raise InstabilityError("pressure solve: the system is not positive definite (Cholesky pivot <= 0)",
                               pore=int(pat.pre[bad]))
    return B


def pack_unit_lower(pat: CholeskyPattern, B, out=None):
    """(packed L for the sweeps: sn, tri_ptr, tri, r_ptr, r_idx, rv_ptr, rv), D^{-1}; ``out``: an earlier result on
    the same pattern whose arrays are refilled."""
    if out is not None:
        (sn, tri_ptr, tri, r_ptr, r_idx, rv_ptr, rv), dinv = out
    else:
        sn, r_ptr = pat.sn, pat.r_ptr
        w = np.diff(sn)
        nr = np.diff(r_ptr)
        ns = pat.n_supernodes
        tri_ptr = np.empty(ns + 1, np.int64)
        rv_ptr = np.empty(ns + 1, np.int64)
        tri = np.empty(int((w * (w - 1) // 2).sum()), np.float32)
        rv = np.empty(int((w * nr).sum()), np.float32)
        dinv = np.empty(pat.n)
    _pack(sn, r_ptr, pat.b_ptr, B, tri_ptr, tri, rv_ptr, rv, dinv)
    return (sn, tri_ptr, tri, r_ptr, pat.r_idx, rv_ptr, rv), dinv


class CholeskySolve(PackedSolve):
    """Callable x = A^{-1} r with a supernodal L D L^T factor of the throat-form system (``supernodal_cholesky``):
    ``CholeskySolve(pattern, dg, off)``; ``refactor(dg, off)`` recomputes the values on the same pattern."""

    def __init__(self, pattern, dg, off):
        self.pattern = pattern
        self._work = None
        self.L = self.dinv = None
        self.inv = pattern.inv
        self.w = np.zeros(pattern.n)
        self.acc = np.zeros(max(int(np.diff(pattern.sn).max()), 1))
        self.nnz = 2 * pattern.nnz - pattern.n      # of L + D L^T, comparable with SuperLU's L + U
        self.refactor(dg, off)

    def refactor(self, dg, off):
        self._work = factor_numeric(self.pattern, dg, off, self._work)
        self.L, self.dinv = pack_unit_lower(self.pattern, self._work,
                                            None if self.L is None else (self.L, self.dinv))

    def solve_dot(self, r, out):
        """out = A^{-1} r; returns r.out."""
        return _packed_solve(*self.L, *self.L, self.dinv, True, self.inv, self.inv, self.acc, r, self.w, out)
