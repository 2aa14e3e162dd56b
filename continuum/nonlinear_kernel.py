"""Integration-point kernel of the stress-table Biot solver (:mod:`continuum.nonlinear`): basis data, the
material update of a step, element blocks and the global pattern.

Element blocks with per-integration-point coefficients (the scalar P2 basis phi_s of the vector P2 basis, local
DOF d s + c; P1 pressure basis psi_k; quadrature weights w_q), with g_s = grad phi_s:

    KA[(s,c),(s',c')] = sum_q w (G (delta_cc' g_s . g_s' + g_s[c'] g_s'[c]) + lam g_s[c] g_s'[c'])
    KC_b[k,(s,c)] = sum_q w b psi_k g_s[c],  KM = sum_q w (1/M) psi psi,  KK = sum_q w grad psi . kappa grad psi

(the integrals of ``continuum.assembly.element_matrices`` with coefficients varying inside the element), and the
derivative of the Darcy term through k(sigma'): J[k,(s,c)] = tau sum_q w (grad psi_k . dkappa/dsigma' grad p)
E_t c_c g_s[c] with c_c = K' for a horizontal and 1 for the vertical component (d e / d eps).  The material
update is described in :mod:`continuum.nonlinear`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from continuum.assembly import BiotSystem, _grads, _values
from continuum.errors import SolverError

__all__ = ["KINK_BAND", "SECANT_TINY"]

KINK_BAND = 0.1      # a step ending within this fraction of sigma'_max from below: secant matrix modulus
SECANT_TINY = 1e-6   # |d sigma'| below this fraction of |sigma'|: midpoint tangent instead of the 0/0 secant


@dataclass
class _State:
    s: np.ndarray      # sigma'_v (E, Q), compression positive
    smax: np.ndarray   # sigma'_max (E, Q)
    dsig: np.ndarray   # effective-stress increment since the initial state (E, d, d, Q), tension positive


class _Kernel:
    """Per-integration-point basis data, material evaluation, element blocks and the global pattern."""

    def __init__(self, problem: TableProblem):
        self.problem = problem
        self.sysm = sysm = BiotSystem(problem.placeholder())
        if sysm.n_ur != sysm.n_uf:
            raise SolverError("internal: reduced numbering expected to be the identity without plates")
        self.dim = d = sysm.dim
        sb, pb, ub = sysm.sb, sysm.pb, sysm.ub
        sl = slice(None)
        self.w = np.asarray(sb.dx)                                     # (E, Q)
        self.g = np.moveaxis(_grads(sb, sl), 2, 0)                     # (E, ns, d, Q)
        self.psi = np.moveaxis(_values(pb, sl), 1, 0)                  # (E, nbp, Q)
        self.gp = np.moveaxis(_grads(pb, sl), 2, 0)                    # (E, nbp, d, Q)
        self.ns = self.g.shape[1]
        self.nbp = self.psi.shape[1]
        self.ud = ub.element_dofs.T.copy()                             # (E, ns * d), local i = d s + c
        self.pd = pb.element_dofs.T.copy()                             # (E, nbp)
        self.zq = np.asarray(sb.global_coordinates().value)[d - 1]    # (E, Q) vertical coordinate
        self.KC1 = np.einsum("ekq,escq,eq->eksc", self.psi, self.g, self.w).reshape(len(self.w), self.nbp, -1)
        self._precompute()
        E = len(self.w)
        self.groups = []
        owner = problem.placeholder().element_material
        names = list(problem.tables)
        for i, name in enumerate(names):
            idx = np.nonzero(owner == i)[0]
            self.groups.append((problem.tables[name], idx))
        # global pattern of [[A, -C1^T], [-Cb, -(Mp + tau Kp)]] in the full numbering
        n_u = sysm.n_uf
        self.N = N = n_u + sysm.n_p
        ud, pd = self.ud, self.pd + n_u
        blocks = [(ud, ud), (ud, pd), (pd, ud), (pd, pd)]
        rows = np.concatenate([np.broadcast_to(r[:, :, None], (E, r.shape[1], c.shape[1])).ravel() for r, c in blocks])
        cols = np.concatenate([np.broadcast_to(c[:, None, :], (E, r.shape[1], c.shape[1])).ravel() for r, c in blocks])
        keys = rows.astype(np.int64) * N + cols
        uniq, self.inv = np.unique(keys, return_inverse=True)
        r_u = uniq // N
        self.indices = (uniq % N).astype(np.int32)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(r_u, minlength=N))]).astype(np.int32)
        self.nnz = len(uniq)
        self.D = sysm.scale

    # ------------------------------------------------------------------ fields at integration points
    def grad_u(self, u_full):
        """Displacement gradient (E, d, d, Q): [e, c, a, q] = d u_c / d x_a."""
        ue = u_full[self.ud].reshape(len(self.ud), self.ns, self.dim)
        return np.einsum("esc,esaq->ecaq", ue, self.g)

    def material(self, st: _State, deps, s_prev):
        """Material of a step with the strain increment deps (E, d, d, Q) from the committed state st;
        s_prev: sigma'_v of the previous iterate (for the midpoint dk0).  Returns a dict of (E, Q) arrays."""
        E, Q = st.s.shape
        d = self.dim
        out = {k: np.empty((E, Q)) for k in ("s_new", "E", "Et", "k0", "b", "S")}
        out["kappa"] = np.empty((E, Q, d, d))
        out["dkappa"] = np.empty((E, Q, d, d))
        tr_h = sum(deps[:, a, a] for a in range(d - 1)) if d > 1 else 0.0
        mu = self.problem.viscosity_pa_s
        for table, idx in self.groups:
            s_n, smax = st.s[idx].ravel(), st.smax[idx].ravel()
            pm = table.properties(s_n, smax)          # K' of the step's start (no jump between iterates)
            k0 = pm["dk0"]
            e = -(k0 * (tr_h[idx].ravel() if d > 1 else 0.0) + deps[idx, d - 1, d - 1].ravel())
            s_new = table.update_stress(s_n, smax, e)
            ds = s_new - s_n
            mid = table.properties(0.5 * (s_n + s_new), smax)
            tiny = np.abs(ds) <= SECANT_TINY * (np.abs(s_n) + table.effective_stress_pa[0])
            Es = np.where(tiny, mid["constrained_modulus_pa"], ds / np.where(tiny, 1.0, e))
            end = table.properties(s_new, np.maximum(smax, s_new))
            smax_new = np.maximum(smax, s_new)
            k = end["permeability_m2"]
            hs = 1e-6 * np.maximum(np.abs(s_new), table.effective_stress_pa[0])
            kp = table.evaluate(s_new + hs)["permeability_m2"]
            vb = table.branch(s_new, smax_new)
            if np.any(vb):
                kp[vb] = table.virgin.evaluate((s_new + hs)[vb])["permeability_m2"]
            dk = (kp - k) / hs[:, None, None]
            if k.shape[-1] != d:
                k, dk = k[..., :1, :1] * np.eye(d), dk[..., :1, :1] * np.eye(d)
            # the matrix modulus: the tangent of the end state, except where the step reaches or crosses
            # sigma'_max from below (the kink of E_oed between the branches): the secant there, which is
            # continuous across the kink (Newton with a one-sided tangent stalls at a kink)
            Et = end["constrained_modulus_pa"]
            if table.virgin is not None:
                cross = (s_n < smax * (1 - 1e-9)) & (np.abs(s_new / smax - 1.0) < KINK_BAND)
                Et = np.where(cross, Es, Et)
            for name, v in (("s_new", s_new), ("E", Es), ("Et", Et), ("k0", k0),
                            ("b", mid["storage_factor"]),
                            ("S", 1.0 / mid["biot_modulus_pa"])):
                out[name][idx] = v.reshape(len(idx), Q)
            out["kappa"][idx] = (k / mu).reshape(len(idx), Q, d, d)
            out["dkappa"][idx] = (dk / mu).reshape(len(idx), Q, d, d)
        if not np.all(np.isfinite(out["E"])) or np.any(out["E"] <= 0):
            raise SolverError("secant constrained modulus not finite and positive at some integration points")
        return out

    def stress_increment(self, mat, deps):
        """D(E_s, K') : deps (E, d, d, Q), tension positive (E_s the secant modulus of the step)."""
        lam = mat["k0"] * mat["E"]
        G = 0.5 * (1.0 - mat["k0"]) * mat["E"]
        eps = 0.5 * (deps + deps.transpose(0, 2, 1, 3))
        tr = np.einsum("eaaq->eq", eps)
        out = 2.0 * G[:, None, None, :] * eps
        for a in range(self.dim):
            out[:, a, a] += lam * tr
        return out

    def internal_force(self, sig):
        """int sigma : grad v (n_u)."""
        f = np.einsum("ecaq,esaq,eq->esc", sig, self.g, self.w).reshape(len(self.w), -1)
        return np.bincount(self.ud.ravel(), weights=f.ravel(), minlength=self.sysm.n_uf)

    # ------------------------------------------------------------------ element blocks and global matrix
    def _precompute(self):
        """Products of basis functions and weights per integration point (the matrices are then batched
        matmuls with the (E, Q) coefficients)."""
        w, g, psi, gp = self.w, self.g, self.psi, self.gp
        E, Q = w.shape
        self.GG = np.einsum("esaq,etbq,eq->eabstq", g, g, w).reshape(E, -1, Q)        # (E, d d ns ns, Q)
        self.PG = np.einsum("ekq,escq,eq->ekscq", psi, g, w).reshape(E, -1, Q)        # (E, nbp ns d, Q)
        self.PP = np.einsum("ekq,elq,eq->eklq", psi, psi, w).reshape(E, -1, Q)        # (E, nbp nbp, Q)
        self.GPGP = np.einsum("ekaq,elbq,eq->eklqab", gp, gp, w).reshape(E, self.nbp ** 2, -1)

    def blocks(self, mat, p_full=None, tau=0.0):
        """Element blocks of the iteration matrix: elasticity with the tangent E_oed(sigma'_n+1) (the
        derivative of the exactly integrated stress; isotropic with K'), C_b, M_p (midpoint), K_p (end) and,
        with the pressure ``p_full``, the derivative of the Darcy term through k(sigma'_n+1) (J, p x u)."""
        d, E, ns, nbp = self.dim, len(self.w), self.ns, self.nbp
        lam = mat["k0"] * mat["Et"]
        G = 0.5 * (1.0 - mat["k0"]) * mat["Et"]
        PG = (self.GG @ G[:, :, None]).reshape(E, d, d, ns, ns)
        PL = (self.GG @ lam[:, :, None]).reshape(E, d, d, ns, ns)
        SG = sum(PG[:, a, a] for a in range(d))
        KA = np.empty((E, ns, d, ns, d))
        for c in range(d):
            for c2 in range(d):
                v = PG[:, c2, c] + PL[:, c, c2]
                KA[:, :, c, :, c2] = v + SG if c == c2 else v
        KA = KA.reshape(E, ns * d, ns * d)
        KCb = (self.PG @ mat["b"][:, :, None]).reshape(E, nbp, ns * d)
        KM = (self.PP @ mat["S"][:, :, None]).reshape(E, nbp, nbp)
        KK = (self.GPGP @ mat["kappa"].reshape(E, -1, 1)).reshape(E, nbp, nbp)
        J = None
        if p_full is not None and tau > 0 and np.any(mat["dkappa"] != 0):
            gradp = np.einsum("el,elbq->ebq", p_full[self.pd], self.gp)
            t = np.einsum("ekaq,eqab,ebq->ekq", self.gp, mat["dkappa"], gradp)
            coef = np.ones((E, d, self.w.shape[1]))
            coef[:, :d - 1] = mat["k0"][:, None, :]
            J = tau * np.einsum("ekq,eq,escq,ecq->eksc", t, self.w * mat["Et"], self.g, coef).reshape(E, nbp, -1)
        return KA, KCb, KM, KK, J

    def matrix(self, KA, KCb, KM, KK, J, tau):
        """The scaled free-free step matrix (CSC) on the fixed pattern."""
        pu = -KCb if J is None else J - KCb
        vals = np.concatenate([KA.ravel(), -self.KC1.transpose(0, 2, 1).ravel(), pu.ravel(),
                               -(KM + tau * KK).ravel()])
        data = np.bincount(self.inv, weights=vals, minlength=self.nnz)
        return sp.csc_matrix((data[self.ff_pos] * self.ff_w, self.ff_indices, self.ff_indptr), shape=self.ff_shape)

    def set_free(self, fixed):
        """Free-free sub-pattern (positions into the full data) and the scaling weights for ``fixed``."""
        fi = np.nonzero(~fixed)[0]
        full = sp.csr_matrix((np.arange(1, self.nnz + 1, dtype=float), self.indices, self.indptr),
                             shape=(self.N, self.N))
        sub = full[fi][:, fi].tocsc()
        sub.sort_indices()
        self.ff_pos = sub.data.astype(np.int64) - 1
        Df = self.D[fi]
        rows = sub.indices
        cols = np.repeat(np.arange(len(fi)), np.diff(sub.indptr))
        self.ff_w = Df[rows] * Df[cols]
        self.ff_indices, self.ff_indptr, self.ff_shape = sub.indices.copy(), sub.indptr.copy(), sub.shape
        self.ff_fixed = fixed.copy()

    def apply(self, Ke, x_el, dofs, n):
        """sum_e Ke x_e scattered to the rows ``dofs`` (n)."""
        return np.bincount(dofs.ravel(), weights=np.einsum("eij,ej->ei", Ke, x_el).ravel(), minlength=n)
