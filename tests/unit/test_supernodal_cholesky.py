"""Supernodal Cholesky factor of the pore-pressure system (grainscale.supernodal_cholesky, CholeskySolve)."""
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from grainscale.errors import InstabilityError
from grainscale.fluid_flow import FlowSolver, assemble_throats, csr_pattern
from grainscale.pore_geometry import PoreGeometry
from grainscale.pore_network import build_network, rsa_disks
from grainscale.sparse_factor import nested_dissection
from grainscale.supernodal_cholesky import CholeskySolve, analyse, factor_numeric, pack_unit_lower

R = 1e-4
KF = 2.2e9
MU = 1e-3


def _network(n_disks=300, seed=3):
    """A pore network in a walled box (Hilbert-ordered pores, as FluidEffect builds it) with its geometry."""
    box = np.array([0, 50 * R, 0, 40 * R])
    pos, rad = rsa_disks(n_disks, box, R, seed=seed)
    net = build_network(pos, rad, walls=box, spatial_sort=True)
    geo = PoreGeometry(net, rad, w0=1e-7, v_floor=1e-4 * R * R)
    geo.update_positions(pos, wallpos=box)
    geo.update_areas()
    geo.update_conductances(MU)
    return net, geo


def _system(n_disks=300, seed=3, dt=1e-7):
    """The assembled throat-form system of ``_network`` with the top wall's pores drained, as FlowSolver.step
    assembles it: returns (conns, dg, off, xy)."""
    net, geo = _network(n_disks, seed)
    n = net.n_pores
    fixed = np.zeros(n, dtype=np.bool_)
    fixed[net.wall_pores(3)] = True
    z = np.zeros(n)
    dg, off, rhs = np.zeros(n), np.zeros(len(net.th_tri)), np.zeros(n)
    assemble_throats(net.th_tri.astype(np.int32), geo.cond, dt, geo.area, geo.area, z, KF, fixed, z, z, dg, off,
                     rhs)
    return net.th_tri, dg, off, geo.centroids()


def _matrix(conns, dg, off):
    n = len(dg)
    A = sp.coo_matrix((-np.concatenate([off, off]), (np.concatenate([conns[:, 0], conns[:, 1]]),
                                                    np.concatenate([conns[:, 1], conns[:, 0]]))), shape=(n, n))
    return (A + sp.diags(dg)).tocsr()


def _orderings(conns, n, xy):
    """MMD (SuperLU's, symmetric: perm_c old -> new) and nested dissection with small leaves (several levels)."""
    A = _matrix(conns, np.ones(n) * 10.0, np.ones(len(conns)))
    lu = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    indptr, indices = csr_pattern(n, conns)[:2]
    return {"mmd": np.argsort(lu.perm_c), "nd": nested_dissection(indptr, indices, xy, leaf=48)}


def _unit_lower(packed, n):
    """The packed unit lower factor as a scipy matrix (diagonal included)."""
    sn, tri_ptr, tri, r_ptr, r_idx, rv_ptr, rv = packed
    rows, cols, vals = [], [], []
    for s in range(len(sn) - 1):
        c0, b = sn[s], sn[s + 1] - sn[s]
        t = tri_ptr[s]
        for lc in range(b):
            for lr in range(lc + 1, b):
                rows.append(c0 + lr)
                cols.append(c0 + lc)
                vals.append(tri[t])
                t += 1
        for k in range(r_ptr[s + 1] - r_ptr[s]):
            for lc in range(b):
                rows.append(r_idx[r_ptr[s] + k])
                cols.append(c0 + lc)
                vals.append(rv[rv_ptr[s] + k * b + lc])
    return sp.csr_matrix((np.asarray(vals, dtype=np.float64), (rows, cols)), shape=(n, n)) + sp.identity(n)


def test_symbolic_pattern_is_the_dense_choleskys_nonzeros():
    # the symbolic factor (elimination tree + row reaches) must give exactly the nonzeros of L; reference: numpy's
    # dense Cholesky of the permuted matrix with random SPD values on the same pattern (an exact cancellation that
    # would hide a structural nonzero has probability ~0 with random values)
    conns, dg, off, xy = _system(n_disks=150, seed=5)
    n = len(dg)
    rng = np.random.default_rng(1)
    off_r = rng.uniform(0.1, 1.0, size=len(conns))
    dg_r = np.bincount(conns.ravel(), weights=np.repeat(off_r, 2), minlength=n) + rng.uniform(0.01, 0.1, n)
    for name, pre in _orderings(conns, n, xy).items():
        pat = analyse(n, conns, pre)
        Ad = _matrix(conns, dg_r, off_r)[pre][:, pre].toarray()
        Ld = np.linalg.cholesky(Ad)
        dense_nz = set(zip(*np.nonzero(np.abs(Ld) > 1e-14 * np.abs(Ld).max())))
        L = _unit_lower(pack_unit_lower(pat, factor_numeric(pat, dg_r, off_r))[0], n).tocoo()
        assert set(zip(L.row, L.col)) == dense_nz, name
        assert pat.nnz == len(dense_nz), name
        # the structure has supernodes wider than one column (the packing's whole point) and each supernode's
        # columns are consecutive and nested: checked through the exact reconstruction below
        assert np.diff(pat.sn).max() >= 4, name


@pytest.mark.parametrize("order", ["mmd", "nd"])
def test_factor_reconstructs_the_pore_system(order):
    # L D L^T from the float32 packing against A[pre][:, pre] of the assembled pore system (water at the DEM step,
    # drained top): float32 values carry a relative rounding of 6e-8 per entry, and |L| |D| |L^T| <= ~|A| for
    # this diagonally dominant M-matrix, so 1e-6 of the largest entry leaves a margin of ~10; a packing or update
    # error gives O(1) of an entry
    conns, dg, off, xy = _system()
    n = len(dg)
    pre = _orderings(conns, n, xy)[order]
    pat = analyse(n, conns, pre)
    packed, dinv = pack_unit_lower(pat, factor_numeric(pat, dg, off))
    L = _unit_lower(packed, n)
    Ap = _matrix(conns, dg, off)[pre][:, pre]
    E = L @ sp.diags(1.0 / dinv) @ L.T - Ap
    assert abs(E).max() <= 1e-6 * abs(Ap).max()
    # and the solve with the sweeps against scipy's (float32 factor: ~1e-5 relative, see test_fluid_flow's sweeps
    # test for the bound)
    rng = np.random.default_rng(0)
    b = rng.normal(size=n)
    x = CholeskySolve(pat, dg, off)(b)
    ref = spla.spsolve(_matrix(conns, dg, off).tocsc(), b)
    assert np.abs(x - ref).max() <= 1e-3 * np.abs(ref).max()


def test_refactor_on_the_same_pattern_is_a_fresh_factor():
    # refactoring reuses the panels: new values must give bit for bit the factor a fresh object computes (no
    # state carried over; a resumed run then repeats the same iterations)
    conns, dg, off, xy = _system()
    n = len(dg)
    pre = _orderings(conns, n, xy)["nd"]
    pat = analyse(n, conns, pre)
    cs = CholeskySolve(pat, dg, off)
    off2 = off * np.random.default_rng(2).uniform(0.5, 1.0, len(off))      # weaker couplings: still SPD
    cs.refactor(dg, off2)
    fresh = CholeskySolve(pat, dg, off2)
    assert not np.array_equal(cs.dinv, CholeskySolve(pat, dg, off).dinv)   # the values did change
    assert np.array_equal(cs.L[2], fresh.L[2]) and np.array_equal(cs.L[6], fresh.L[6])
    assert np.array_equal(cs.dinv, fresh.dinv)


def test_indefinite_system_is_reported_with_its_pore():
    # a negative storage term (a pore of negative volume) makes the system indefinite: the factorisation stops
    # with InstabilityError naming the pore whose pivot failed, instead of producing NaN
    conns, dg, off, xy = _system(n_disks=100)
    n = len(dg)
    pat = analyse(n, conns, np.arange(n))
    bad = dg.copy()
    k = int(np.argmax(dg))
    bad[k] = -dg[k]
    with pytest.raises(InstabilityError, match="not positive definite") as e:
        factor_numeric(pat, bad, off)
    assert e.value.diagnosis["pore"] == k


def test_flow_solver_with_the_cholesky_factor_refactors_in_place():
    # FlowSolver("cholesky-pcg") analyses the pattern once and refactors on it: after a change of the drained set
    # (new factor) and of the conductances the pressures still match the SuperLU-preconditioned solver ("lu-pcg")
    # to the solver tolerance (max(atol 1e-3 Pa, rtol 1e-8 * 1e4 Pa) each: 1e-2 Pa)
    net, geo = _network()
    n = net.n_pores
    res = {}
    for solver in ("cholesky-pcg", "lu-pcg"):
        fs = FlowSolver(n, net.th_tri, KF, MU, solver=solver, rtol=1e-8)
        p = np.full(n, 1e4)
        m = geo.area * (1 + p / KF)
        V = geo.area.copy()
        z = np.zeros(n)
        fixed = np.zeros(n, dtype=np.bool_)
        fixed[net.wall_pores(3)] = True
        for k in range(4):
            fs.step(1e-6, p, m, V, V, geo.cond, fixed, z, z)
        fixed2 = fixed.copy()
        fixed2[net.wall_pores(1)] = True
        for k in range(4):
            fs.step(1e-6, p, m, V, V, geo.cond * (1.0 + 0.3 * (k % 2)), fixed2, z, z)
        res[solver] = p.copy()
        if solver == "cholesky-pcg":
            assert fs._chol is not None and fs.n_factor >= 2
    assert np.abs(res["cholesky-pcg"] - res["lu-pcg"]).max() <= 1e-2
