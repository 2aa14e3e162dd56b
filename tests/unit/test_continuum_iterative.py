"""Block-preconditioned iterative u-p solver (continuum.iterative) against a direct solve.

The test system is one backward-Euler step of plane-strain Biot consolidation (Taylor-Hood P2-P1, a column
loaded on top, drained top, rollers on the sides and base) assembled here with scikit-fem directly, so the test
does not depend on the core's assembly.  It is built both in the symmetric indefinite form and in the
nonsymmetric form (second block row negated) and in SI units with realistic magnitudes (moduli ~1e8 Pa, mobility
~1e-12 m^2/(Pa s)), the case where unscaled blocks hide errors (BENCHMARKS.md).
"""
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from skfem import (Basis, BilinearForm, ElementTriP1, ElementTriP2, ElementVector, FacetBasis, LinearForm, MeshTri,
                   asm, condense)
from skfem.helpers import div, dot, grad, sym_grad, trace, ddot
from skfem.models.elasticity import linear_elasticity

from continuum.iterative import SolverError, fits_direct, rigid_body_modes, solve_block_iterative


def _biot_step_system(n=10, lam=2e8, mu=1e8, alpha=0.9, Minv=1e-9, mobility=1e-12, dt=10.0, symmetric=True):
    m = MeshTri.init_tensor(np.linspace(0, 1, n + 1), np.linspace(0, 2, 2 * n + 1))
    m = m.with_boundaries({"top": lambda x: np.isclose(x[1], 2.0), "bottom": lambda x: np.isclose(x[1], 0.0),
                           "sides": lambda x: np.isclose(x[0], 0.0) | np.isclose(x[0], 1.0)})
    bu = Basis(m, ElementVector(ElementTriP2()))
    bp = Basis(m, ElementTriP1(), quadrature=bu.quadrature)

    @BilinearForm
    def coupling(u, q, w):
        return q * div(u)

    @BilinearForm
    def mass(p, q, w):
        return p * q

    @BilinearForm
    def lap(p, q, w):
        return dot(grad(p), grad(q))

    A = asm(linear_elasticity(lam, mu), bu)
    B = asm(coupling, bu, bp)  # (n_p, n_u)
    C = Minv / dt * asm(mass, bp) + mobility * asm(lap, bp)
    fb = FacetBasis(m, ElementVector(ElementTriP2()), facets=m.boundaries["top"])

    @LinearForm
    def load(v, w):
        return -1e5 * v[1]

    f = asm(load, fb)
    g = np.zeros(bp.N)
    if symmetric:
        K = sp.bmat([[A, -alpha * B.T], [-alpha * B, -C]], format="csr")
        rhs = np.concatenate([f, -g])
    else:
        K = sp.bmat([[A, -alpha * B.T], [alpha * B, C]], format="csr")
        rhs = np.concatenate([f, g])
    D_u = np.concatenate([bu.get_dofs("bottom").nodal["u^2"], bu.get_dofs("sides").nodal["u^1"]])
    D_p = bp.get_dofs("top").all() + bu.N
    D = np.unique(np.concatenate([D_u, D_p]))
    Kc, rc, _, I = condense(K, rhs, D=D)
    n_u = int(np.sum(I < bu.N))
    # near-nullspace from the DOF positions and components
    coords = bu.doflocs.T
    comp = np.zeros(bu.N, int)
    for c, idx in enumerate(bu.split_indices()):
        comp[idx] = c
    Iu = I[:n_u]
    return Kc, rc, n_u, rigid_body_modes(coords[Iu], comp[Iu])


def _direct_reference(K, b):
    """Direct solve of the Ruiz-equilibrated system (symmetric max-row-norm scaling, 5 sweeps).

    A plain spsolve of the SI-unit system is NOT a valid reference: here it leaves a pressure-row residual of
    ~1e-5 relative and a pressure error of ~2e-6 (measured when this test was written), because the force rows
    are ~1e17 times larger than the flow rows.  Equilibrated, the direct solve is exact to ~1e-14."""
    d = np.ones(K.shape[0])
    for _ in range(5):
        Ks = sp.diags(d) @ K @ sp.diags(d)
        d = d / np.sqrt(abs(Ks).max(axis=1).toarray().ravel())
    D = sp.diags(d)
    x = d * spla.spsolve((D @ K @ D).tocsc(), d * b)
    r = b - K @ x
    assert np.linalg.norm(d * r) / np.linalg.norm(d * b) < 1e-12
    return x


@pytest.mark.parametrize("symmetric", [True, False])
def test_iterative_matches_direct(symmetric):
    K, b, n_u, B = _biot_step_system(symmetric=symmetric)
    x_ref = _direct_reference(K, b)
    x, stats = solve_block_iterative(K, b, n_u, rtol=1e-12, near_nullspace=B)
    # target: relative difference to the direct solve < 1e-8; a backward error of 1e-12 on this small,
    # well-conditioned-after-scaling system gives a forward error far below that
    rel = np.linalg.norm(x - x_ref) / np.linalg.norm(x_ref)
    assert rel < 1e-8, rel
    # the pressure part alone (tiny numbers next to the displacement in SI units) must be right too
    rel_p = np.linalg.norm(x[n_u:] - x_ref[n_u:]) / np.linalg.norm(x_ref[n_u:])
    assert rel_p < 1e-8, rel_p
    assert stats.residual <= 1e-12
    # the preconditioner must do real work: a good block preconditioner needs tens of iterations, not hundreds
    assert stats.iterations < 200, stats.iterations


def test_iterative_small_dt_nearly_undrained():
    # dt -> tiny: pressure block dominated by the coupling (fixed-stress term), storage/dt still present
    K, b, n_u, B = _biot_step_system(dt=1e-6, Minv=1e-11, symmetric=True)
    x_ref = _direct_reference(K, b)
    x, stats = solve_block_iterative(K, b, n_u, rtol=1e-12, near_nullspace=B)
    assert np.linalg.norm(x - x_ref) / np.linalg.norm(x_ref) < 1e-8


def test_iterative_raises_when_true_residual_not_reached():
    # two GMRES iterations in one round cannot reach 1e-12: the solver must say so, never return silently
    K, b, n_u, B = _biot_step_system(symmetric=True)
    with pytest.raises(SolverError, match="did not converge"):
        solve_block_iterative(K, b, n_u, rtol=1e-12, near_nullspace=B, maxiter=1, restart=2)


def test_fits_direct_calibration():
    # BENCHMARKS.md: a direct factor-once solve reaches about 1 M DOFs in 2D on 24 GB; 2D P2-P1 has nnz/n ~ 30
    gb = 24e9
    assert fits_direct(148_739, 2, 30 * 148_739, mem_bytes=gb)
    assert fits_direct(1_000_000, 2, 30 * 1_000_000, mem_bytes=gb)
    assert not fits_direct(3_000_000, 2, 30 * 3_000_000, mem_bytes=gb)
    # a ~200k-DOF 3D problem goes to the iterative path (its direct factor does not fit)
    assert not fits_direct(200_000, 3, 80 * 200_000, mem_bytes=gb)
    assert fits_direct(20_000, 3, 80 * 20_000, mem_bytes=gb)
    with pytest.raises(ValueError, match="n_dofs"):
        fits_direct(0, 2, 10)


@pytest.mark.parametrize("dim", [2, 3])
def test_rigid_body_modes_are_the_elasticity_nullspace(dim):
    # translations and infinitesimal rotations produce no strain: the unconstrained stiffness annihilates them
    # exactly (up to round-off); a sign error in a rotation column would leave an O(1) residual
    from skfem import ElementTetP2, MeshTet

    if dim == 2:
        m, e = MeshTri.init_tensor(np.linspace(0, 1, 4), np.linspace(0, 2, 5)), ElementTriP2()
    else:
        m, e = MeshTet.init_tensor(*(np.linspace(0, 1, 3),) * 3), ElementTetP2()
    bu = Basis(m, ElementVector(e))
    A = asm(linear_elasticity(2.0, 1.0), bu)
    comp = np.zeros(bu.N, int)
    for c, idx in enumerate(bu.split_indices()):
        comp[idx] = c
    B = rigid_body_modes(bu.doflocs.T, comp)
    assert B.shape == (bu.N, 3 if dim == 2 else 6)
    res = np.abs(A @ B).max() / (abs(A).max() * np.abs(B).max())
    assert res < 1e-12, res
    assert np.linalg.matrix_rank(B) == B.shape[1]
