"""Biot problem definition and Taylor-Hood P2-P1 assembly.

Weak form (tension positive; Wang 2000 ch. 4, Cheng 2016 ch. 5; plane strain in 2D), for all test functions
v (P2 vector) and q (P1):

    int 2G eps(u):eps(v) + lam div u div v - int alpha p div v = int f.v + int_Gamma_t t.v
    int (alpha div u_t + p_t / M) q + int kappa grad p . grad q = int kappa rho_f g . grad q - int_Gamma_q (q.n) q

with kappa = k/mu.  Discrete blocks, assembled once per material set with per-element coefficients:

    A  = int 2G eps:eps + lam div div          (u x u)
    C  = int alpha q div u                     (p x u)      fluid content Z = C u + Mp p
    Mp = int (1/M) p q,   Kp = int kappa grad p . grad q,   L = int (h^2 / (lam + 2G)) grad p . grad q

A BDF step with leading coefficient a0 (dt_eff = dt / a0) multiplies the mass equation by -dt_eff, giving the
symmetric quasi-definite system

    [ A    -C^T                     ] [u]   [ f_u                                  ]
    [ -C   -(Mp + L_w + dt_eff Kp)  ] [p] = [ -dt_eff f_p + sum_j (a_j / a0) Zs^j  ]

where ``L_w = sum_e w_e h_e^2/(lam+2G)_e int_e grad p . grad q`` is the optional early-time pressure-jump
stabilisation with element weights w_e (zero normally; see timestepping), Zs = Z + L_w (p - p^0).  The
rigid plate is imposed by merging the plate DOFs into one generalized DOF (``u_full = u_red[red]``, the plate
row being the sum of its DOFs' rows).  Dirichlet DOFs are eliminated (the step solves on the free DOFs only;
their coupling moves to the right-hand side), and the pressure unknown is scaled by
``s = max(lam + 2G) / h_mean`` so that both diagonal blocks have comparable size.  Element matrices are
computed in batches with numpy (no Python loop over elements) and summed once into the monolithic pattern;
a new dt only rescales stored data arrays.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import skfem
from skfem import BilinearForm, LinearForm, asm
from skfem.helpers import ddot, div, dot, grad, sym_grad

from continuum.boundary import (Displacement, Drained, Flux, RigidPlate, Traction, check_tag, component_index,
                                displacement_values, evaluate, traction_split)
from continuum.errors import BoundaryError, MaterialError
from continuum.material import BiotMaterial
from continuum.meshes import TaggedMesh

log = logging.getLogger(__name__)

__all__ = ["BiotProblem", "BiotSystem", "assemble"]


@dataclass
class BiotProblem:
    """A Biot problem: mesh, materials per region ({"all": mat} or {region: mat}), boundary conditions,
    an optional body force (vector [N/m^3], or callable of t) and gravity (vector [m/s^2]; needs ``density``
    and ``fluid_density`` in the materials)."""

    mesh: TaggedMesh
    materials: dict
    bcs: list = field(default_factory=list)
    body_force: object = None
    gravity: object = None

    def __post_init__(self):
        if not isinstance(self.mesh, TaggedMesh):
            raise BoundaryError(f"mesh = {type(self.mesh).__name__}: expected a continuum.TaggedMesh")
        if isinstance(self.materials, BiotMaterial):
            self.materials = {"all": self.materials}
        dim = self.mesh.dim
        mats = {}
        for name, mat in self.materials.items():
            if not isinstance(mat, BiotMaterial):
                raise MaterialError(f"materials[{name!r}] = {mat!r}: expected a BiotMaterial")
            if name != "all" and name not in self.mesh.regions:
                raise MaterialError(f"materials names region {name!r}, which the mesh lacks; available regions: "
                                    f"{sorted(self.mesh.regions)} (or 'all')")
            mats[name] = mat.with_dim(dim)
        self.materials = mats
        owner = -np.ones(self.mesh.mesh.nelements, dtype=np.int64)
        self.region_names = list(mats)
        for i, name in enumerate(self.region_names):
            idx = np.arange(len(owner)) if name == "all" else self.mesh.regions[name]
            if name != "all" and np.any(owner[idx] >= 0):
                raise MaterialError(f"region {name!r} overlaps another region with a material")
            owner[idx] = i
        if np.any(owner < 0):
            raise MaterialError(f"{int((owner < 0).sum())} elements lie in no region with a material; regions "
                                f"given: {self.region_names}, mesh regions: {sorted(self.mesh.regions)}")
        self.element_material = owner
        for bc in self.bcs:
            if not isinstance(bc, (Displacement, Traction, Drained, Flux, RigidPlate)):
                raise BoundaryError(f"bcs entry {bc!r}: expected Displacement, Traction, Drained, Flux or RigidPlate")
            check_tag(bc.tag, self.mesh.boundaries, type(bc).__name__)
            if isinstance(bc, (Displacement, RigidPlate)):
                component_index(bc.component, dim)
        if not any(isinstance(bc, (Displacement, RigidPlate)) for bc in self.bcs):
            raise BoundaryError("bcs hold no Displacement or RigidPlate: the body is free to move rigidly; fix "
                                "at least enough displacement components to suppress rigid-body motion")
        if self.gravity is not None:
            for name, m in mats.items():
                if m.density is None or m.fluid_density is None:
                    raise MaterialError(f"gravity given but materials[{name!r}] has density = {m.density!r}, "
                                        f"fluid_density = {m.fluid_density!r}: expected both in kg/m^3")

    def coefficient(self, name):
        vals = np.array([getattr(self.materials[r], name) for r in self.region_names], dtype=float)
        return vals[self.element_material]


def _field(values, basis):
    return np.repeat(values[:, None], basis.X.shape[-1], axis=1)


_CHUNK = 16384


def _to_csr(Ke, rdofs, cdofs, shape):
    """Sum element matrices Ke (E, ni, nj) with local-to-global maps rdofs (ni, E), cdofs (nj, E)."""
    r = np.broadcast_to(rdofs.T[:, :, None], Ke.shape).ravel()
    c = np.broadcast_to(cdofs.T[:, None, :], Ke.shape).ravel()
    return sp.csr_matrix((Ke.ravel(), (r, c)), shape=shape)


def _grads(basis, sl):
    return np.stack([basis.basis[i][0].grad[..., sl, :] for i in range(len(basis.basis))])


def _values(basis, sl):
    return np.stack([np.asarray(basis.basis[i][0])[sl, :] for i in range(len(basis.basis))])


def element_matrices(sb, pb, co, dim):
    """Element matrices of the Biot blocks by batched numpy matmul over elements, from the *scalar* P2 basis
    ``sb`` (the vector basis of ElementVector interleaves components: local DOF i = dim * s + c is scalar
    function s times e_c).  With g_s = grad phi_s and P^{cc'}_{ss'} = int g_s[c] g_s'[c']:

        KA[(s,c),(s',c')] = G (delta_cc' sum_a P^{aa}_{ss'} + P^{c'c}_{ss'}) + lam P^{cc'}_{ss'}
        KC[k,(s,c)] = alpha int psi_k g_s[c],  KM = (1/M) int psi psi,  KK = int grad psi . grad psi

    (the same integrals as the scikit-fem forms _elasticity, _coupling, _mass, _laplace; reference_blocks)."""
    E = sb.mesh.nelements
    ns, nbp, d = len(sb.basis), len(pb.basis), dim
    nbu = ns * d
    KA = np.empty((E, nbu, nbu))
    KC = np.empty((E, nbp, nbu))
    KM = np.empty((E, nbp, nbp))
    KK = np.empty((E, nbp, nbp))
    for s0 in range(0, E, _CHUNK):
        sl = slice(s0, min(s0 + _CHUNK, E))
        n = sl.stop - sl.start
        w = sb.dx[sl]                                               # (n, Q)
        g = np.moveaxis(_grads(sb, sl), 2, 0)                       # (n, ns, d, Q)
        gw = g * w[:, None, None, :]
        P = np.einsum("esaq,etbq->eabst", gw, g, optimize=True)     # (n, d, d, ns, ns)
        S = sum(P[:, a, a] for a in range(d))                       # (n, ns, ns)
        G_ = co["G"][sl][:, None, None]
        L_ = co["lam"][sl][:, None, None]
        blk = KA[sl].reshape(n, ns, d, ns, d)
        for c in range(d):
            for c2 in range(d):
                v = G_ * P[:, c2, c] + L_ * P[:, c, c2]
                if c == c2:
                    v = v + G_ * S
                blk[:, :, c, :, c2] = v
        Ps = np.moveaxis(_values(pb, sl), 1, 0)                     # (n, nbp, Q)
        Pw = Ps * w[:, None, :]
        KC[sl] = co["alpha"][sl][:, None, None] * np.einsum("ekq,escq->eksc", Pw, g,
                                                           optimize=True).reshape(n, nbp, nbu)
        KM[sl] = co["storage"][sl][:, None, None] * (Pw @ Ps.swapaxes(1, 2))
        Gp = np.moveaxis(_grads(pb, sl), 2, 0).reshape(n, nbp, -1)  # (n, nbp, d*Q)
        Wp = np.broadcast_to(w[:, None, :], (n, d, w.shape[1])).reshape(n, -1)
        KK[sl] = (Gp * Wp[:, None, :]) @ Gp.swapaxes(1, 2)
    return KA, KC, KM, KK


def reference_blocks(ub, pb, co, beta_h2):
    """A, C, Mp, Kp, L assembled with scikit-fem forms (reference for tests of the fast path)."""
    A = asm(_elasticity, ub, lam=_field(co["lam"], ub), G=_field(co["G"], ub)).tocsr()
    C = asm(_coupling, ub, pb, alpha=_field(co["alpha"], pb)).tocsr()
    Mp = asm(_mass, pb, S=_field(co["storage"], pb)).tocsr()
    Kp = asm(_laplace, pb, kappa=_field(co["mobility"], pb)).tocsr()
    L = asm(_laplace, pb, kappa=_field(beta_h2, pb)).tocsr()
    return A, C, Mp, Kp, L


class Condensed:
    """The step matrix ``M0 + tau M1 + b M2`` (pressure-scaled) restricted to the free DOFs of ``fixed``
    (Dirichlet elimination: ``A_ff y_f = D_f (b_f - A_fd x_d)``), and the free-to-fixed coupling for the
    right-hand side.  Removing the fixed rows and columns (instead of keeping them as identity rows inside the
    full pattern) cuts the SuperLU fill by ~27 % on the 148,739-DOF Terzaghi benchmark.  Unknown vector
    y = x[free] / scale[free], ordering: free reduced u, then free p (``n_u`` free u DOFs)."""

    def __init__(self, sysm: "BiotSystem", fixed):
        t0 = time.perf_counter()
        fixed = np.asarray(fixed, bool)
        self.fixed = fixed
        self.sysm = sysm
        self.ci = np.nonzero(fixed)[0]
        self.fi = np.nonzero(~fixed)[0]
        self.n_u = int(np.count_nonzero(~fixed[:sysm.n_ur]))
        M0 = sysm.M0
        row, col = sysm.M0_rows, M0.indices
        fr, fc = fixed[row], fixed[col]
        keep = ~(fr | fc)
        D = sysm.scale
        self.keep = np.nonzero(keep)[0]
        w = (D[row] * D[col])[self.keep]
        self.data0 = M0.data[self.keep] * w
        self.data1 = sysm.M1_data[self.keep] * w
        self.w = w
        # free-free pattern: rows and columns keep their order, so the kept entries are already in CSR order
        nf = len(self.fi)
        fmap = -np.ones(len(fixed), dtype=np.int64)
        fmap[self.fi] = np.arange(nf)
        itype = np.int32 if max(nf, len(self.keep)) < 2 ** 31 - 1 else np.int64
        self.indices = fmap[col[self.keep]].astype(itype)
        counts = np.bincount(row[self.keep], minlength=len(fixed))[self.fi]
        self.indptr = np.concatenate([[0], np.cumsum(counts)]).astype(itype)
        self.shape = (nf, nf)
        # free rows x fixed columns (unscaled), for the right-hand side
        m = (~fr) & fc
        cmap = -np.ones(len(fixed), dtype=np.int64)
        cmap[self.ci] = np.arange(len(self.ci))
        self.fc_shape = (nf, len(self.ci))
        self.fc_idx = np.nonzero(m)[0]
        self.fc_rc = (fmap[row[m]], cmap[col[m]])
        self.fc = [sp.csr_matrix((d[m], self.fc_rc), shape=self.fc_shape) for d in (M0.data, sysm.M1_data)]
        self.D = D
        self.Df = D[self.fi]
        self.setup_s = time.perf_counter() - t0

    def matrix(self, tau, wstab=None):
        """Scaled free-DOF matrix for dt_eff = tau and element stabilisation weights ``wstab`` (CSR,
        symmetric)."""
        data = self.data0 + tau * self.data1
        if wstab is not None:
            data = data + self.sysm.stab_data(wstab)[self.keep] * self.w
        return sp.csr_matrix((data, self.indices, self.indptr), shape=self.shape)

    def rhs(self, rhs, xc, tau, wstab=None):
        """Scaled free-DOF right-hand side for the prescribed values xc on the fixed DOFs."""
        r = rhs[self.fi] - self.fc[0] @ xc - tau * (self.fc[1] @ xc)
        if wstab is not None:
            d2 = self.sysm.stab_data(wstab)[self.fc_idx]
            r -= sp.csr_matrix((d2, self.fc_rc), shape=self.fc_shape) @ xc
        return self.Df * r

    def restrict(self, x):
        """Scaled free part y of a full reduced state x (e.g. an initial guess)."""
        return x[self.fi] / self.Df

    def unscale(self, y, xc):
        """Full reduced state x from the scaled free solution y and the prescribed values xc."""
        x = np.empty(len(self.fixed))
        x[self.fi] = self.Df * y
        x[self.ci] = xc
        return x


def _elasticity_csr(sysm):
    """The u-u block from the scalar-node pattern (dim x dim blocks, BSR) when no plate merges DOFs: one
    node-level pattern and a bincount per component pair instead of a COO sort of all entries."""
    sb, d = sysm.sb, sysm.dim
    nd = sb.element_dofs                                   # (ns, E)
    ns, E = nd.shape
    Nn = sb.N
    r = np.broadcast_to(nd.T[:, :, None], (E, ns, ns)).ravel()
    c = np.broadcast_to(nd.T[:, None, :], (E, ns, ns)).ravel()
    pat = sp.csr_matrix((np.ones(len(r), dtype=np.int8), (r, c)), shape=(Nn, Nn))
    pat.sum_duplicates()
    keys = np.repeat(np.arange(Nn, dtype=np.int64), np.diff(pat.indptr)) * Nn + pat.indices
    pos = np.searchsorted(keys, r.astype(np.int64) * Nn + c)
    KA = sysm.KA.reshape(E, ns, d, ns, d)
    blocks = np.empty((pat.nnz, d, d))
    for a in range(d):
        for b in range(d):
            blocks[:, a, b] = np.bincount(pos, weights=KA[:, :, a, :, b].ravel(), minlength=pat.nnz)
    A = sp.bsr_matrix((blocks, pat.indices, pat.indptr), shape=(Nn * d, Nn * d)).tocsr()
    A.sort_indices()
    return A


def _global_matrix_blocks(sysm):
    """M0 = [[A, -C^T], [-C, -Mp (with the Laplacian pattern)]] assembled block-wise (no plates)."""
    pd = sysm.pb.element_dofs
    A = _elasticity_csr(sysm)
    C = _to_csr(sysm.KC, pd, sysm.ub.element_dofs, (sysm.n_p, sysm.n_uf))
    Mpp = _to_csr(np.stack([sysm.KM, 0.0 * sysm.KK]).reshape(2 * len(sysm.KM), *sysm.KM.shape[1:]),
                  np.concatenate([pd, pd], axis=1), np.concatenate([pd, pd], axis=1), (sysm.n_p, sysm.n_p))
    Mpp.sum_duplicates()
    top = sp.hstack([A, -C.T.tocsr()], format="csr")     # scipy >= 1.11 stacks CSR rows in C
    bot = sp.hstack([-C, -Mpp], format="csr")
    M0 = sp.vstack([top, bot], format="csr")
    M0.sum_duplicates()
    return M0


def _global_matrix_coo(sysm):
    """M0 = [[A, -C^T], [-C, -Mp]] in the reduced numbering by one COO sum of all element entries (any
    DOF merging, e.g. rigid plates)."""
    N = sysm.N
    itype = np.int32 if N < 2 ** 31 - 1 else np.int64
    gu = sysm.red[sysm.ub.element_dofs].astype(itype)
    gp = (sysm.n_ur + sysm.pb.element_dofs).astype(itype)
    KC = sysm.KC
    blocks = ((gu, gu, sysm.KA, 1.0, False), (gu, gp, KC, -1.0, True), (gp, gu, KC, -1.0, False),
              (gp, gp, sysm.KM, -1.0, False))
    nnz = sum(V.size for _, _, V, _, _ in blocks)
    rr = np.empty(nnz, dtype=itype)
    cc = np.empty(nnz, dtype=itype)
    vv = np.empty(nnz)
    o = 0
    for R, Cc, V, sign, transpose in blocks:   # fill preallocated COO arrays (no concatenation copies)
        V = V.transpose(0, 2, 1) if transpose else V
        n = V.size
        rr[o:o + n].reshape(V.shape)[...] = R.T[:, :, None]
        cc[o:o + n].reshape(V.shape)[...] = Cc.T[:, None, :]
        np.multiply(V, sign, out=vv[o:o + n].reshape(V.shape))
        o += n
    M0 = sp.coo_matrix((vv, (rr, cc)), shape=(N, N)).tocsr()
    del rr, cc, vv
    M0.sum_duplicates()
    return M0


def _global_matrix(sysm):
    """Monolithic CSR pattern of M0 = [[A, -C^T], [-C, -Mp]] in the reduced numbering, with the M1 = -Kp
    data aligned on it (the pp block of M0 holds the Laplacian pattern), the diagonal positions, and the
    positions of every pp element entry (for the element-weighted stabilisation)."""
    N = sysm.N
    if sysm.plates:
        M0 = _global_matrix_coo(sysm)
    else:
        M0 = _global_matrix_blocks(sysm)
    gp = (sysm.n_ur + sysm.pb.element_dofs).astype(np.int64)
    rows = np.repeat(np.arange(N, dtype=np.int64), np.diff(M0.indptr))
    keys0 = rows * N + M0.indices
    out = []
    for B in (-sysm.Kp,):
        B = B.tocsr()
        B.sum_duplicates()
        br = np.repeat(np.arange(B.shape[0], dtype=np.int64), np.diff(B.indptr)) + sysm.n_ur
        k = br * N + (B.indices + sysm.n_ur)
        pos = np.searchsorted(keys0, k)
        if np.any(keys0[np.minimum(pos, len(keys0) - 1)] != k):
            raise RuntimeError("internal: pressure Laplacian pattern not contained in the mass pattern")
        a = np.zeros(M0.nnz)
        a[pos] = B.data
        out.append(a)
    diag = np.searchsorted(keys0, np.arange(N, dtype=np.int64) * (N + 1))
    # position in M0.data of every pp element-matrix entry (for the element-weighted stabilisation)
    kpp = (np.broadcast_to(gp.T[:, :, None], sysm.KK.shape).ravel().astype(np.int64) * N
           + np.broadcast_to(gp.T[:, None, :], sysm.KK.shape).ravel())
    pp_pos = np.searchsorted(keys0, kpp)
    return M0, rows, diag, out[0], pp_pos


@BilinearForm
def _elasticity(u, v, w):
    return 2.0 * w.G * ddot(sym_grad(u), sym_grad(v)) + w.lam * div(u) * div(v)


@BilinearForm
def _coupling(u, q, w):
    return w.alpha * div(u) * q


@BilinearForm
def _mass(p, q, w):
    return w.S * p * q


@BilinearForm
def _laplace(p, q, w):
    return w.kappa * dot(grad(p), grad(q))


@LinearForm
def _normal_load(v, w):
    return dot(w.n, v)


@LinearForm
def _scalar_load(q, w):
    return q


class BiotSystem:
    """Assembled blocks, DOF bookkeeping and load evaluation for one BiotProblem."""

    def __init__(self, problem: BiotProblem, intorder: int = 2):
        t0 = time.perf_counter()
        self.problem = problem
        tm = problem.mesh
        mesh = tm.mesh
        self.dim = dim = tm.dim
        if dim == 2:
            eu, ep = skfem.ElementVector(skfem.ElementTriP2()), skfem.ElementTriP1()
        else:
            eu, ep = skfem.ElementVector(skfem.ElementTetP2()), skfem.ElementTetP1()
        self.eu, self.ep = eu, ep
        self.ub = ub = skfem.Basis(mesh, eu, intorder=intorder)
        self.pb = pb = skfem.Basis(mesh, ep, intorder=intorder)
        self.n_uf, self.n_p = ub.N, pb.N
        t_basis = time.perf_counter()
        co = {k: problem.coefficient(k) for k in ("lam", "G", "alpha", "storage", "mobility",
                                                   "constrained_modulus", "c")}
        self.h = tm.element_sizes()
        self.coef = co
        self.beta_h2 = self.h ** 2 / co["constrained_modulus"]
        es = skfem.ElementTriP2() if dim == 2 else skfem.ElementTetP2()
        self.sb = skfem.Basis(mesh, es, intorder=intorder)
        self.KA, self.KC, self.KM, self.KK = element_matrices(self.sb, pb, co, dim)
        t_elem = time.perf_counter()
        pd = pb.element_dofs
        self.Mp = _to_csr(self.KM, pd, pd, (pb.N, pb.N))
        self.Kp = _to_csr(self.KK * co["mobility"][:, None, None], pd, pd, (pb.N, pb.N))
        self.L = _to_csr(self.KK * self.beta_h2[:, None, None], pd, pd, (pb.N, pb.N))
        self._setup_bcs()
        t_bcs = time.perf_counter()
        self._setup_reduction()
        t_end = time.perf_counter()
        self.assembly_s = t_end - t0
        self.timings = dict(basis_s=t_basis - t0, element_matrices_s=t_elem - t_basis, bcs_s=t_bcs - t_elem,
                            global_matrix_s=t_end - t_bcs)
        log.info("assembled P2-P1 Biot blocks: %d u + %d p DOFs in %.3f s", self.n_uf, self.n_p, self.assembly_s)

    # ------------------------------------------------------------------ boundary data
    def _setup_bcs(self):
        pr, tm, ub, pb, dim = self.problem, self.problem.mesh, self.ub, self.pb, self.dim
        self.u_dirichlet = []   # (full dof array, bc, comp position)
        self.p_dirichlet = []   # (p dof array, bc)
        self.trac = []          # (bc, normal vector, [component vectors])
        self.flux = []          # (bc, vector)
        self.plates = []        # (bc, full dofs)
        cache = {}

        def fbasis(tag, elem):
            key = (tag, id(elem))
            if key not in cache:
                cache[key] = skfem.FacetBasis(tm.mesh, elem, facets=tm.boundaries[tag], intorder=4)
            return cache[key]

        for bc in pr.bcs:
            fac = tm.boundaries[bc.tag]
            if isinstance(bc, Displacement):
                comps = component_index(bc.component, dim)
                dofs = ub.get_dofs(fac)
                for k, c in enumerate(comps):
                    self.u_dirichlet.append((dofs.all(f"u^{c + 1}"), bc, comps, k))
            elif isinstance(bc, Drained):
                self.p_dirichlet.append((pb.get_dofs(fac).all(), bc))
            elif isinstance(bc, Traction):
                fb = fbasis(bc.tag, self.eu)
                vn = asm(_normal_load, fb)
                vc = []
                for c in range(dim):
                    e = np.zeros(dim)
                    e[c] = 1.0

                    @LinearForm
                    def _comp(v, w, e=e):
                        return dot(e, v)
                    vc.append(asm(_comp, fb))
                self.trac.append((bc, vn, vc))
            elif isinstance(bc, Flux):
                self.flux.append((bc, asm(_scalar_load, fbasis(bc.tag, self.ep))))
            elif isinstance(bc, RigidPlate):
                c = component_index(bc.component, dim)[0]
                self.plates.append((bc, ub.get_dofs(fac).all(f"u^{c + 1}")))
        self.drained_elements = (np.unique(np.concatenate([tm.facets_elements(bc.tag) for _, bc in self.p_dirichlet]))
                                 if self.p_dirichlet else np.zeros(0, dtype=np.int64))
        # constant body loads
        self.f_body = np.zeros(self.n_uf)
        self.f_p_const = np.zeros(self.n_p)
        if pr.gravity is not None:
            g = np.asarray(pr.gravity, float)
            rho = pr.coefficient("density")
            rhof_k = pr.coefficient("fluid_density") * self.coef["mobility"]

            @LinearForm
            def _grav(v, w):
                return w.rho * dot(g, v)

            @LinearForm
            def _dgrav(q, w):
                return w.rk * dot(g, grad(q))
            self.f_body += asm(_grav, ub, rho=_field(rho, ub))
            self.f_p_const += asm(_dgrav, pb, rk=_field(rhof_k, pb))
        self._body_vecs = None
        if pr.body_force is not None:
            vecs = []
            for c in range(self.dim):
                e = np.zeros(self.dim)
                e[c] = 1.0

                @LinearForm
                def _bc(v, w, e=e):
                    return dot(e, v)
                vecs.append(asm(_bc, ub))
            self._body_vecs = vecs

    def _setup_reduction(self):
        n = self.n_uf
        red = -np.ones(n, dtype=np.int64)
        plate_of = -np.ones(n, dtype=np.int64)
        for i, (bc, dofs) in enumerate(self.plates):
            if np.any(plate_of[dofs] >= 0):
                raise BoundaryError(f"RigidPlate({bc.tag!r}) shares DOFs with another plate")
            plate_of[dofs] = i
        keep = np.nonzero(plate_of < 0)[0]
        red[keep] = np.arange(len(keep))
        n_red = len(keep) + len(self.plates)
        self.plate_index = len(keep) + np.arange(len(self.plates))
        for i, (bc, dofs) in enumerate(self.plates):
            red[dofs] = self.plate_index[i]
        self.red = red
        self.n_ur = n_red
        # Dirichlet u dofs in reduced numbering
        fixed_u = np.zeros(n_red, dtype=bool)
        for dofs, bc, comps, k in self.u_dirichlet:
            if np.any(plate_of[dofs] >= 0):
                raise BoundaryError(f"Displacement({bc.tag!r}, component={bc.component!r}) fixes DOFs of a "
                                    f"RigidPlate in its own component")
            fixed_u[red[dofs]] = True
        fixed_p = np.zeros(self.n_p, dtype=bool)
        for dofs, bc in self.p_dirichlet:
            fixed_p[dofs] = True
        self.fixed = np.concatenate([fixed_u, fixed_p])
        self.Cr = _to_csr(self.KC, self.pb.element_dofs, red[self.ub.element_dofs], (self.n_p, n_red))
        self.N = n_red + self.n_p
        hmean = float(np.mean(self.h))
        self.p_scale = float(np.max(self.coef["constrained_modulus"])) / hmean
        self.scale = np.concatenate([np.ones(n_red), np.full(self.n_p, self.p_scale)])
        self.M0, self.M0_rows, self.M0_diag, self.M1_data, self.pp_pos = _global_matrix(self)

    def stab_data(self, wstab):
        """M0-pattern data of M2 = -sum_e wstab_e h_e^2/(lam+2G)_e int grad p . grad q (unscaled)."""
        v = self.KK * (self.beta_h2 * wstab)[:, None, None]
        return -np.bincount(self.pp_pos, weights=v.ravel(), minlength=self.M0.nnz)

    def stab_matrix(self, wstab):
        """L_w = sum_e wstab_e h_e^2/(lam+2G)_e int grad p . grad q (n_p x n_p)."""
        pd = self.pb.element_dofs
        return _to_csr(self.KK * (self.beta_h2 * wstab)[:, None, None], pd, pd, (self.n_p, self.n_p))

    def condensed(self, fixed=None) -> Condensed:
        return Condensed(self, self.fixed if fixed is None else fixed)

    # ------------------------------------------------------------------ per-time data
    def loads(self, t):
        """Reduced right-hand sides (f_u [n_ur], f_p [n_p]) at time t (f_p in rate form, inflow positive)."""
        fu = self.f_body.copy()
        if self._body_vecs is not None:
            b = np.asarray(evaluate(self.problem.body_force, t), float).ravel()
            if b.size != self.dim:
                raise BoundaryError(f"body_force = {b!r}: expected {self.dim} components (N/m^3)")
            for c in range(self.dim):
                fu += b[c] * self._body_vecs[c]
        for bc, vn, vc in self.trac:
            s, vec = traction_split(bc, t, self.dim)
            if s != 0.0:
                fu += s * vn
            if vec is not None:
                for c in range(self.dim):
                    fu += vec[c] * vc[c]
        fur = np.bincount(self.red, weights=fu, minlength=self.n_ur)
        for i, (bc, dofs) in enumerate(self.plates):
            fur[self.plate_index[i]] += float(evaluate(bc.force, t))
        fp = self.f_p_const.copy()
        for bc, vec in self.flux:
            fp -= float(evaluate(bc.value, t)) * vec
        if not (np.all(np.isfinite(fur)) and np.all(np.isfinite(fp))):
            raise BoundaryError(f"boundary loads at t = {t!r} s are not finite")
        return fur, fp

    def constrained_values(self, t, drained=True):
        """Full reduced vector (N) holding the prescribed values at t on the fixed DOFs (0 elsewhere)."""
        x = np.zeros(self.N)
        for dofs, bc, comps, k in self.u_dirichlet:
            x[self.red[dofs]] = displacement_values(bc, t, comps)[k]
        if drained:
            for dofs, bc in self.p_dirichlet:
                v = float(np.asarray(evaluate(bc.pressure, t), float))
                if not np.isfinite(v):
                    raise BoundaryError(f"Drained({bc.tag!r}).pressure({t!r}) = {v!r}: expected finite Pa")
                x[self.n_ur + dofs] = v
        return x

    def fluid_content(self, x):
        """Z = C u + Mp p per pressure test function (n_p), from a reduced state x."""
        return self.Cr @ x[:self.n_ur] + self.Mp @ x[self.n_ur:]

    def expand(self, x):
        """(u_full [n_uf], p [n_p]) from a reduced state."""
        return x[:self.n_ur][self.red], x[self.n_ur:].copy()

    def vertex_fields(self, u_full, p):
        """Displacement (np, dim) and pressure (np,) at the mesh vertices."""
        nd = self.ub.nodal_dofs
        return u_full[nd].T.copy(), p[self.pb.nodal_dofs[0]].copy()


def assemble(problem: BiotProblem) -> BiotSystem:
    return BiotSystem(problem)
