"""Hard cases of the continuum solver: (a) a tiny first step, (b) nearly undrained-incompressible sediment, (c) a
layered bed with large contrasts, (d) bad input.  Each test says where its expected value and tolerance come from."""
import numpy as np
import pytest

from continuum import (BiotMaterial, BiotProblem, Displacement, Drained, RigidPlate, Traction, analytic, meshes,
                       solve)

H = 10.0


def terzaghi(ny=40, nx=2):
    mat = BiotMaterial.from_lame(lam=2.0, G=3.0, alpha=0.6, M=16.0, permeability=1.5, viscosity=1.0)
    mesh = meshes.column(H, width=0.5, nx=nx, ny=ny)
    bcs = [Displacement("bottom", "all", 0.0), Displacement("left", "x", 0.0), Displacement("right", "x", 0.0),
           Traction("top", normal=-1.0), Drained("top")]
    return mat, BiotProblem(mesh, {"all": mat}, bcs)


# ------------------------------------------------------------------------------------------ (a) tiny first step
@pytest.mark.parametrize("scheme", ["bdf2", "backward-euler"])
def test_tiny_first_step_stays_within_physical_bounds(scheme):
    mat, pr = terzaghi()
    h = H / 40
    p0 = analytic.terzaghi_p0(mat, 1.0)
    dt0 = 1e-4 * h ** 2 / mat.c                       # the hard case: c dt / h^2 <= 1e-4 at the drained boundary
    times = np.geomspace(dt0, 1e4 * dt0, 25)
    sol = solve(pr, times, scheme=scheme, dt0=dt0)
    assert sol.stats["first_step_ratio"] == pytest.approx(1e-4, rel=1e-9)
    # target: within 2 % of the physical bounds [0, p0] at every output (measured: max 0.0 % above p0, min 0)
    assert sol.pressure.max() <= 1.02 * p0
    assert sol.pressure.min() >= -0.02 * p0
    # and the cure costs little accuracy later: Terzaghi at Tv = 0.1 on this coarse mesh within 1 %
    t = 0.1 * H ** 2 / mat.c
    later = solve(pr, [dt0, t], scheme=scheme, dt0=dt0, growth=1.1)
    pe = analytic.terzaghi_pressure(later.points[:, 1], t, mat, 1.0, H)
    assert np.linalg.norm(later.pressure[-1] - pe) / np.linalg.norm(pe) < 1e-2


def test_plain_taylor_hood_overshoots_without_the_cure():
    # BENCHMARKS.md: plain P2-P1 overshoots by about 42 % at c dt/h^2 <= 1e-3; this pins down that the cure of
    # the test above is what keeps the bound (measured 42.3 %)
    mat, pr = terzaghi()
    h = H / 40
    dt0 = 1e-4 * h ** 2 / mat.c
    sol = solve(pr, [dt0], dt0=dt0, first_step="plain")
    assert sol.pressure.max() / analytic.terzaghi_p0(mat, 1.0) - 1 == pytest.approx(0.42, abs=0.03)


# ------------------------------------------------------------------------------------------ (b) no locking
def test_nearly_incompressible_mandel_no_locking():
    # drained nu = 0.49, undrained nu_u = 0.4995 (water-saturated sediment, BENCHMARKS.md); Mandel's analytic
    # solution holds for any (nu, nu_u); P2 displacements must not lock: plate displacement, lateral
    # displacement and centre pressure within 1 % of the analytic values at early, mid and late times
    G, nu, nuu = 1.0, 0.49, 0.4995
    lam = 2 * G * nu / (1 - 2 * nu)
    M = 2 * G * nuu / (1 - 2 * nuu) - lam
    mat = BiotMaterial.from_lame(lam=lam, G=G, alpha=1.0, M=M, permeability=1.0, viscosity=1.0)
    a, b, F = 1.0, 0.1, 1.0
    mesh = meshes.mandel_slab(a, b, nx=24, ny=2)
    pr = BiotProblem(mesh, {"all": mat}, [Displacement("left", "x", 0.0), Displacement("bottom", "y", 0.0),
                                          RigidPlate("top", force=-F), Drained("right")])
    tc = a * a / mat.c
    times = np.array([0.0, 0.01 * tc, 0.1 * tc, 1.0 * tc])
    sol = solve(pr, times, dt0=1e-3 * tc, growth=1.1)
    p0 = analytic.mandel_p0(mat, F, a)
    assert np.allclose(sol.pressure[0], p0, rtol=1e-6)
    i0 = int(np.argmin(np.linalg.norm(sol.points, axis=1)))
    right = np.isclose(sol.points[:, 0], a) & np.isclose(sol.points[:, 1], 0.0)
    for i, t in enumerate(times):
        ux, uy = analytic.mandel_displacement(np.array([a]), np.array([b]), t, mat, F, a)
        assert sol.plate_displacement["top"][i] == pytest.approx(uy[0], rel=1e-2)
        assert sol.displacement[i][right, 0][0] == pytest.approx(ux[0], rel=1e-2)
        if t > 0:
            pc = analytic.mandel_pressure(np.array([0.0]), t, mat, F, a)[0]
            assert sol.pressure[i, i0] == pytest.approx(pc, abs=1e-2 * p0)


# ------------------------------------------------------------------------------------------ (c) layered bed
def layered_bed_problem():
    # three layers (bottom up): sand / clay / sand; permeability contrast 1e6, stiffness contrast 100
    Kf, phi, mu = 2.2e9, 0.3, 1e-3
    mats = {}
    for name, G, k in (("layer0", 3e7, 1e-12), ("layer1", 3e5, 1e-18), ("layer2", 3e7, 1e-12)):
        mats[name] = BiotMaterial.from_constituents(lam=1.5 * G, G=G, Kf=Kf, phi=phi, permeability=k,
                                                    viscosity=mu)
    mesh = meshes.layered_bed(10.0, [4.0, 2.0, 4.0], nx=6, ny_per_layer=[6, 8, 6])
    q = 1e5
    bcs = [Displacement("bottom", "all", 0.0), Displacement("left", "x", 0.0), Displacement("right", "x", 0.0),
           Traction("top", normal=-q), Drained("top")]
    return mats, q, BiotProblem(mesh, mats, bcs)


def test_layered_bed_stable_and_volume_balance_closed():
    mats, q, pr = layered_bed_problem()
    times = np.concatenate([[0.0], np.geomspace(1e-2, 1e11, 23)])
    sol = solve(pr, times, dt0=1e-3, growth=1.3, dt_max=None)
    p0max = max(analytic.terzaghi_p0(m, q) for m in mats.values())
    # 1D layered consolidation obeys a maximum principle: p in [0, max undrained p0]; 2 % as in case (a)
    # (measured: 0.95 % above, 0.03 % below; plain P2-P1 overshoots 47 % here)
    assert np.all(np.isfinite(sol.pressure))
    assert sol.pressure.max() <= 1.02 * p0max and sol.pressure.min() >= -0.02 * p0max
    # target: the fluid volume balance closes to 1e-8 relative: storage change minus the volume that entered
    # (flux + drained boundaries), summed over the run, relative to the total volume moved (measured ~4e-10)
    vb = sol.volume_balance
    assert np.max(vb["cumulative_relative"]) <= 1e-8
    # each step alone, relative to that step's own (late: tiny) rates, closes to 1e-6 (measured 1.2e-7)
    assert np.max(vb["relative"]) <= 1e-6
    # drained end state: settlement = sum q h_i / (lam + 2G)_i (exact for P2 with piecewise-constant strain)
    top = np.isclose(sol.points[:, 1], 10.0)
    s_inf = sum(q * h / m.constrained_modulus for h, m in zip([4.0, 2.0, 4.0], mats.values()))
    assert -sol.displacement[-1][top, 1].mean() == pytest.approx(s_inf, rel=1e-6)
    assert np.max(np.abs(sol.pressure[-1])) <= 1e-6 * p0max


# ------------------------------------------------------------------------------------------ (d) bad input
def test_negative_permeability_message():
    # DEVELOPING.md: the message names the parameter, the value and the expected range with its unit
    with pytest.raises(ValueError, match=r"permeability = -1e-12: expected a finite value > 0 m\^2"):
        BiotMaterial.from_moduli(K=1e8, G=5e7, alpha=1.0, M=1e9, permeability=-1e-12, viscosity=1e-3)


def test_impossible_material_message():
    # Wang 2000 sec. 2.7: alpha >= phi; B <= 1
    with pytest.raises(ValueError, match=r"impossible Biot material: alpha = 0\.2 < phi = 0\.3"):
        BiotMaterial.from_moduli(K=1e8, G=5e7, alpha=0.2, M=1e9, permeability=1e-12, viscosity=1e-3, phi=0.3)


def test_missing_boundary_tag_lists_available_tags():
    mat, _ = terzaghi()
    mesh = meshes.column(H, width=0.5, nx=1, ny=4)
    with pytest.raises(ValueError, match=r"Drained names boundary tag 'tpo', which the mesh lacks; available "
                                         r"boundary tags: \['bottom', 'left', 'right', 'top'\]"):
        BiotProblem(mesh, {"all": mat}, [Drained("tpo")])


def test_file_that_is_not_a_mesh(tmp_path):
    bad = tmp_path / "notes.msh"
    bad.write_text("this is not a mesh\n")
    with pytest.raises(ValueError, match=r"is not a readable mesh"):
        meshes.from_meshio(bad)
    with pytest.raises(ValueError, match=r"no such file"):
        meshes.from_meshio(tmp_path / "missing.msh")


def test_unsupported_body_is_a_clear_error():
    # no displacement BC at all: rejected up front; a body still free to slide: the singular factor is caught
    # by the residual check (SolverError, a RuntimeError) instead of returning garbage
    from continuum.errors import SolverError
    mat, _ = terzaghi()
    mesh = meshes.column(1.0, width=1.0, nx=2, ny=2)
    with pytest.raises(ValueError, match="free to move rigidly"):
        BiotProblem(mesh, {"all": mat}, [Traction("top", normal=-1.0)])
    sliding = BiotProblem(mesh, {"all": mat}, [Displacement("bottom", "y", 0.0), Traction("top", normal=-1.0)])
    with pytest.raises(SolverError, match="singular"):
        solve(sliding, [1.0])
