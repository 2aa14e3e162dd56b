"""Assembly, meshes, boundary bookkeeping and step planning of the continuum solver.

Expected values: the batched element matrices must equal scikit-fem's own forms to round-off (1e-12 relative);
mesh tags and regions are exact by construction; a rigid-body / patch check uses exact linear-elastic states.
"""
import meshio
import numpy as np
import pytest

from continuum import (BiotMaterial, BiotProblem, BiotSystem, Displacement, Drained, Flux, RigidPlate, Traction,
                       meshes, solve)
from continuum.assembly import reference_blocks
from continuum.timestepping import plan_steps

MAT = BiotMaterial.from_lame(lam=2.0, G=3.0, alpha=0.6, M=16.0, permeability=1.5, viscosity=1.0)


@pytest.mark.parametrize("mesh", [meshes.column(1.0, width=1.0, nx=3, ny=4, grading=2.0),
                                  meshes.box3d(1, 1, 1, 2, 1, 2)])
def test_fast_blocks_equal_scikit_fem_forms(mesh):
    pr = BiotProblem(mesh, {"all": MAT}, [Displacement("bottom", "all", 0.0), Drained("top")])
    s = BiotSystem(pr)
    A, C, Mp, Kp, L = reference_blocks(s.ub, s.pb, s.coef, s.beta_h2)
    from continuum.assembly import _to_csr
    ud, pd = s.ub.element_dofs, s.pb.element_dofs
    A2 = _to_csr(s.KA, ud, ud, A.shape)
    C2 = _to_csr(s.KC, pd, ud, C.shape)
    for X, Y in ((A2, A), (C2, C), (s.Mp, Mp), (s.Kp, Kp), (s.L, L)):
        assert abs(X - Y).max() <= 1e-12 * abs(Y).max()


def test_per_region_coefficients():
    mesh = meshes.layered_bed(2.0, [1.0, 1.0], nx=2, ny_per_layer=2)
    soft = BiotMaterial.from_lame(lam=0.2, G=0.3, alpha=0.9, M=3.0, permeability=1e-3, viscosity=2.0)
    pr = BiotProblem(mesh, {"layer0": MAT, "layer1": soft}, [Displacement("bottom", "all", 0.0)])
    G = pr.coefficient("G")
    assert np.all(G[mesh.regions["layer0"]] == 3.0) and np.all(G[mesh.regions["layer1"]] == 0.3)
    assert len(mesh.regions["layer0"]) + len(mesh.regions["layer1"]) == mesh.mesh.nelements
    assert len(mesh.boundaries["interface0"]) == 2          # nx = 2 facets on y = 1


def test_missing_region_material_is_an_error():
    mesh = meshes.layered_bed(2.0, [1.0, 1.0], nx=2, ny_per_layer=2)
    with pytest.raises(ValueError, match="lie in no region with a material"):
        BiotProblem(mesh, {"layer0": MAT}, [])
    with pytest.raises(ValueError, match=r"region 'sand', which the mesh lacks"):
        BiotProblem(mesh, {"sand": MAT}, [])


def test_material_dimension_mismatch():
    m2 = BiotMaterial.from_moduli(K=5.0, G=3.0, alpha=0.6, M=16.0, permeability=1.5, viscosity=1.0)
    with pytest.raises(ValueError, match="used on a 3D mesh"):
        BiotProblem(meshes.box3d(1, 1, 1, 1, 1, 1), {"all": m2}, [])


def test_mesh_tags():
    m = meshes.column(2.0, width=0.5, nx=2, ny=5)
    assert {k: len(v) for k, v in m.boundaries.items()} == {"bottom": 2, "top": 2, "left": 5, "right": 5}
    b = meshes.box3d(1, 2, 3, 1, 2, 3)
    assert set(b.boundaries) == {"left", "right", "front", "back", "bottom", "top"}
    assert len(b.boundaries["top"]) == 2 * 1 * 2             # two triangles per square face


def test_from_meshio_physical_groups(tmp_path):
    src = meshes.column(1.0, width=1.0, nx=2, ny=2).mesh
    lines_top = src.facets[:, src.facets_satisfying(lambda x: np.isclose(x[1], 1.0))].T
    cells = [("triangle", src.t.T), ("line", lines_top)]
    tri_tag = np.where(src.p[1, src.t].mean(0) < 0.5, 1, 2)
    mm = meshio.Mesh(np.c_[src.p.T, np.zeros(src.nvertices)], cells,
                     cell_data={"gmsh:physical": [tri_tag, np.full(len(lines_top), 3)],
                                "gmsh:geometrical": [tri_tag, np.full(len(lines_top), 3)]},
                     field_data={"lower": np.array([1, 2]), "upper": np.array([2, 2]), "drained": np.array([3, 1])})
    path = tmp_path / "bed.msh"
    meshio.write(str(path), mm, file_format="gmsh22")
    tm = meshes.from_meshio(path)
    assert tm.dim == 2 and tm.mesh.nelements == src.nelements
    assert sorted(tm.regions) == ["lower", "upper"] and sorted(tm.boundaries) == ["drained"]
    assert len(tm.regions["lower"]) == int(np.sum(tri_tag == 1))
    mids = tm.mesh.p[:, tm.mesh.facets[:, tm.boundaries["drained"]]].mean(1)
    assert np.allclose(mids[1], 1.0)


def test_bc_validation():
    m = meshes.column(1.0, width=1.0, nx=1, ny=1)
    with pytest.raises(ValueError, match="exactly one of normal="):
        Traction("top")
    with pytest.raises(ValueError, match=r"component = 'w'"):
        BiotProblem(m, {"all": MAT}, [Displacement("top", "w", 0.0)])
    with pytest.raises(ValueError, match=r"RigidPlate names boundary tag 'lid'"):
        BiotProblem(m, {"all": MAT}, [RigidPlate("lid", force=-1.0)])


def test_plan_steps_land_on_outputs():
    out = np.array([1e-3, 1e-2, 0.3, 1.0])
    ends = plan_steps(out, dt0=1e-5, growth=1.2)
    assert all(np.any(ends == t) for t in out)
    dts = np.diff(np.r_[0.0, ends])
    assert np.all(dts > 0) and np.max(dts[1:] / dts[:-1]) <= 1.2 * (1 + 1e-9)
    held = plan_steps(out, dt0=1e-5, growth=1.2, hold=4)
    hd = np.diff(np.r_[0.0, held])
    assert all(np.any(held == t) for t in out)
    assert np.max(hd[1:] / hd[:-1]) <= 2.0 * (1 + 1e-9)
    assert len(np.unique(np.round(hd / hd[0], 9))) < 0.5 * len(hd)    # held steps repeat (factor reuse)
    uni = plan_steps(out, n_steps=10)
    assert all(np.any(uni == t) for t in out) and np.isclose(uni[-1], 1.0)


def test_doubling_ladder_accuracy_and_reuse():
    # the ladder (hold >= 2) doubles steps with the stored history: one factorisation per level, and the same
    # second-order accuracy as geometric steps (Terzaghi, Tv = 0.1, 80 cells: measured 1.05e-3 relative
    # vertex-norm error with 13 factorisations; geometric growth 1.2 / 1.1 from the same dt0: 1.9e-3 / 8e-4
    # with 38 / 64; bound 2e-3)
    from continuum import analytic
    H = 10.0
    m = meshes.column(H, width=0.5, nx=1, ny=80)
    pr = BiotProblem(m, {"all": MAT}, [Displacement("bottom", "all", 0.0), Displacement("left", "x", 0.0),
                                       Displacement("right", "x", 0.0), Traction("top", normal=-1.0),
                                       Drained("top")])
    t = 0.1 * H ** 2 / MAT.c
    sol = solve(pr, [t], dt0=t / 4000, hold=6, dt_max=None)
    assert sol.stats["n_doubling_steps"] >= 5
    assert sol.stats["n_factorisations"] <= sol.stats["n_steps"] / 3
    pe = analytic.terzaghi_pressure(sol.points[:, 1], t, MAT, 1.0, H)
    assert np.linalg.norm(sol.pressure[-1] - pe) / np.linalg.norm(pe) < 2e-3


def test_uniform_compression_patch():
    # undrained-free (all drained, steady) linear state: sealed box under uniform vertical traction reaches
    # the drained oedometric strain q / (lam + 2G) exactly (P2 contains the linear field)
    m = meshes.column(1.0, width=1.0, nx=2, ny=3)
    pr = BiotProblem(m, {"all": MAT}, [Displacement("bottom", "all", 0.0), Displacement("left", "x", 0.0),
                                       Displacement("right", "x", 0.0), Traction("top", normal=-2.0),
                                       Drained("top"), Drained("bottom"), Flux("left", 0.0)])
    sol = solve(pr, [1e3], dt0=10.0, dt_max=None, growth=2.0)
    uy = sol.displacement[-1][:, 1]
    assert np.allclose(uy, -2.0 * sol.points[:, 1] / MAT.constrained_modulus, atol=1e-10)
    assert np.allclose(sol.pressure[-1], 0.0, atol=1e-10)


def test_three_d_column_matches_terzaghi():
    # tetrahedral Taylor-Hood, 1D-like column with rollers: undrained p0 exact, Tv = 0.1 pressure within 2 %
    from continuum import analytic
    H = 4.0
    m = meshes.box3d(0.5, 0.5, H, 1, 1, 16)
    bcs = [Displacement("bottom", "all", 0.0), Displacement("left", "x", 0.0), Displacement("right", "x", 0.0),
           Displacement("front", "y", 0.0), Displacement("back", "y", 0.0), Traction("top", normal=-1.0),
           Drained("top")]
    pr = BiotProblem(m, {"all": MAT}, bcs)
    t = 0.1 * H ** 2 / MAT.c
    sol = solve(pr, [0.0, t], dt0=t / 50, growth=1.1)
    assert np.allclose(sol.pressure[0], analytic.terzaghi_p0(MAT, 1.0), rtol=1e-8)
    pe = analytic.terzaghi_pressure(sol.points[:, 2], t, MAT, 1.0, H)
    assert np.linalg.norm(sol.pressure[1] - pe) / np.linalg.norm(pe) < 2e-2


def test_iterative_path_matches_direct():
    # the block-preconditioned Krylov path (continuum.iterative) solves the same step systems: its true
    # residual tolerance 1e-10 bounds the difference to ~1e-8 of the fields
    m = meshes.column(10.0, width=2.0, nx=2, ny=8)
    pr = BiotProblem(m, {"all": MAT}, [Displacement("bottom", "all", 0.0), Displacement("left", "x", 0.0),
                                       Displacement("right", "x", 0.0), Traction("top", normal=-1.0),
                                       Drained("top")])
    times = [0.0, 1.0, 2.0]
    a = solve(pr, times, n_steps=2, linear_solver="direct")
    b = solve(pr, times, n_steps=2, linear_solver="iterative")
    assert b.stats["linear_solver"] == "iterative"
    assert np.max(np.abs(a.pressure - b.pressure)) <= 1e-8 * np.max(np.abs(a.pressure))
    assert np.max(np.abs(a.displacement - b.displacement)) <= 1e-8 * np.max(np.abs(a.displacement))


def test_write_xdmf_puts_h5_beside_xdmf(tmp_path, monkeypatch):
    # BENCHMARKS.md: meshio 5.3.5 writes the .h5 into the current folder; ours must land beside the .xdmf
    from continuum.xdmf import write_xdmf
    m = meshes.column(1.0, width=1.0, nx=1, ny=2)
    pr = BiotProblem(m, {"all": MAT}, [Displacement("bottom", "all", 0.0), Traction("top", normal=-1.0),
                                       Drained("top")])
    sol = solve(pr, [0.0, 0.1])
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    out = write_xdmf(sol, tmp_path / "out" / "fields.xdmf")
    assert out.is_file() and (tmp_path / "out" / "fields.h5").is_file()
    assert not list(elsewhere.iterdir())
    reader = meshio.xdmf.TimeSeriesReader(str(out))
    reader.read_points_cells()
    t, pdata, _ = reader.read_data(1)
    assert t == pytest.approx(0.1) and np.allclose(pdata["pressure"], sol.pressure[1])


def test_flux_sign_and_injected_volume():
    # Flux value = outward normal Darcy flux q.n [m/s]; injection is negative.  A sealed column fed through its
    # base at -v for a time t gains exactly v * width * t of fluid (discrete balance, round-off)
    m = meshes.column(1.0, width=0.5, nx=1, ny=4)
    v = 1e-3
    pr = BiotProblem(m, {"all": MAT}, [Displacement("bottom", "all", 0.0), Displacement("left", "x", 0.0),
                                       Displacement("right", "x", 0.0), Flux("bottom", -v)])
    sol = solve(pr, [0.0, 0.5, 1.0], scheme="backward-euler", dt0=0.1, growth=1.0, dt_max=None)
    s = sol.system
    # no rigid plate here, so the reduced state is simply [u_full, p]
    gained = s.fluid_content(np.concatenate([sol.u_dofs[-1], sol.p_dofs[-1]])).sum()
    assert gained == pytest.approx(v * 0.5 * 1.0, rel=1e-9)
    assert np.all(sol.pressure[-1] > 0)            # injection raises the pressure


def test_gravity_hydrostatic_steady_state():
    # drained top, gravity -g e_y: the steady pressure is hydrostatic rho_f g (H - y) (exact in P1)
    rho_f, g, H = 1000.0, 9.81, 2.0
    mat = BiotMaterial.from_lame(lam=2e7, G=1e7, alpha=1.0, M=1e9, permeability=1e-10, viscosity=1e-3,
                                 density=2000.0, fluid_density=rho_f)
    m = meshes.column(H, width=0.5, nx=1, ny=4)
    pr = BiotProblem(m, {"all": mat}, [Displacement("bottom", "all", 0.0), Displacement("left", "x", 0.0),
                                       Displacement("right", "x", 0.0), Drained("top")], gravity=[0.0, -g])
    t_end = 50 * H ** 2 / mat.c
    sol = solve(pr, [t_end], dt0=t_end / 1e4, dt_max=None, growth=1.5)
    assert np.allclose(sol.pressure[-1], rho_f * g * (H - sol.points[:, 1]), rtol=1e-6, atol=1e-6 * rho_f * g * H)
    with pytest.raises(ValueError, match="gravity given but materials"):
        BiotProblem(m, {"all": MAT}, [Displacement("bottom", "all", 0.0)], gravity=[0.0, -g])


@pytest.mark.parametrize("mesh", [meshes.column(1.0, width=1.0, nx=3, ny=2), meshes.box3d(1, 1, 1, 1, 2, 1)])
def test_blockwise_global_matrix_equals_coo_path(mesh):
    # the block-wise (BSR) assembly of the monolithic matrix must equal the generic COO sum to round-off
    from continuum.assembly import _global_matrix_blocks, _global_matrix_coo
    pr = BiotProblem(mesh, {"all": MAT}, [Displacement("bottom", "all", 0.0), Drained("top")])
    s = BiotSystem(pr)
    a, b = _global_matrix_blocks(s), _global_matrix_coo(s)
    assert a.shape == b.shape and abs(a - b).max() <= 1e-13 * abs(b).max()
    assert a.has_canonical_format


def test_condensed_system_is_the_free_dof_block():
    # Dirichlet elimination: the step matrix holds the free DOFs only (no identity rows for fixed DOFs), and
    # solving it with the lifted right-hand side gives the state whose free rows of the full (unscaled) system
    # K x = b hold and whose fixed entries equal the prescribed values; a dense solve of this small system is
    # accurate to ~1e-12 relative, so 1e-9 leaves room for the scaling
    import scipy.sparse.linalg as spla
    mesh = meshes.column(1.0, width=1.0, nx=2, ny=3)
    pr = BiotProblem(mesh, {"all": MAT}, [Displacement("bottom", "all", 0.0), Displacement("left", "x", 0.002),
                                          Traction("top", normal=-1.0), Drained("top", pressure=0.3)])
    s = BiotSystem(pr)
    cond = s.condensed()
    tau = 0.05
    free = ~s.fixed
    A = cond.matrix(tau)
    assert A.shape == (int(free.sum()),) * 2
    assert abs(A - A.T).max() <= 1e-12 * abs(A).max()
    fu, fp = s.loads(0.1)
    b = np.concatenate([fu, -tau * fp])
    xc = s.constrained_values(0.1)[cond.ci]
    x = cond.unscale(spla.spsolve(A.tocsc(), cond.rhs(b, xc, tau)), xc)
    K = (s.M0 + tau * _m1_matrix(s)).tocsr()
    r = (K @ x - b)[free]
    assert np.linalg.norm(r) <= 1e-9 * np.linalg.norm(b[free] - K[free][:, s.fixed] @ xc)
    np.testing.assert_array_equal(x[s.fixed], xc)
    assert np.any(xc != 0)


def _m1_matrix(s):
    """M1 = -Kp on the M0 pattern, as a sparse matrix."""
    import scipy.sparse as sp
    return sp.csr_matrix((s.M1_data, s.M0.indices, s.M0.indptr), shape=s.M0.shape)
