"""Implicit pore-pressure solver (grainscale.fluid_flow): conservation, mass balance, stability, solvers."""
import numpy as np
import pytest

from grainscale.fluid_flow import FlowSolver
from grainscale.pore_geometry import PoreGeometry
from grainscale.pore_network import build_network, rsa_disks

R = 1e-4
KF = 2.2e9
MU = 1e-3


def _setup(n=150, seed=1, w0=1e-7, solver="cholesky-pcg", box_r=(40, 30), rtol=1e-8, price=None):
    box = np.array([0, box_r[0] * R, 0, box_r[1] * R])
    pos, rad = rsa_disks(n, box, R, seed=seed)
    net = build_network(pos, rad, walls=box)
    geo = PoreGeometry(net, rad, w0=w0, v_floor=1e-4 * R * R)
    geo.update_positions(pos, wallpos=box)
    geo.update_areas()
    geo.update_conductances(MU)
    fs = FlowSolver(net.n_pores, net.th_tri, KF, MU, solver=solver, rtol=rtol, refactor_price_iters=price)
    return box, pos, rad, net, geo, fs


def _spatial_network(seed):
    """600 disks in a walled box, pores in Hilbert order (as FluidEffect builds them), geometry and conductances."""
    box = np.array([0, 80 * R, 0, 60 * R])
    pos, rad = rsa_disks(600, box, R, seed=seed)
    net = build_network(pos, rad, walls=box, spatial_sort=True)
    geo = PoreGeometry(net, rad, w0=1e-7, v_floor=1e-4 * R * R)
    geo.update_positions(pos, wallpos=box)
    geo.update_areas()
    geo.update_conductances(MU)
    return net, geo


def _zeros(n):
    return np.zeros(n, dtype=np.bool_), np.zeros(n), np.zeros(n)


@pytest.mark.parametrize("dt", [1e-7, 1e-5, 1e-3])
def test_sealed_sample_conserves_fluid_every_step(dt):
    box, pos, rad, net, geo, fs = _setup()
    rng = np.random.default_rng(0)
    p = np.zeros(net.n_pores)
    m = geo.area.copy()
    fixed, pf, src = _zeros(net.n_pores)
    V_old = geo.area.copy()
    x = pos.copy()
    for k in range(30):
        x += rng.normal(size=x.shape) * 2e-4 * R      # random grain jiggle: pores change volume
        geo.update_positions(x, wallpos=box)
        geo.update_areas()
        geo.update_conductances(MU)
        M0 = m.sum()
        fs.step(dt, p, m, V_old, geo.area, geo.cond, fixed, pf, src)
        V_old = geo.area.copy()
        # conservation to rounding, 1e-10 relative per step in a sealed sample (contents are updated with
        # antisymmetric fluxes)
        assert abs(m.sum() - M0) <= 1e-10 * M0
        assert np.all(np.isfinite(p))
    # rigid grains in a fixed sealed box: total pore area is invariant, so the mean pressure stays ~0:
    # |mean p| << typical |p| (the local pressures are set by the local volume changes)
    assert abs((p * geo.area).sum() / geo.area.sum()) <= 1e-6 * KF


def test_undrained_uniform_compression_matches_kf_over_volume():
    # shrinking the box by a factor s around rigid grains (grains moved affinely): sealed, so the fluid
    # content is kept and p = Kf (m / V - 1) (exact discrete storage law); conductances are large enough that
    # the pressure equalises: expect uniform p = Kf (V0/V1 - 1) within the solver tolerance (1e-6 relative)
    box, pos, rad, net, geo, fs = _setup()
    V0 = geo.area.sum()
    p = np.zeros(net.n_pores)
    m = geo.area.copy()
    fixed, pf, src = _zeros(net.n_pores)
    V_old = geo.area.copy()
    s = 1 - 1e-5
    for k in range(50):
        b2 = box.copy()
        b2[1] *= s ** (min(k + 1, 10) / 10)
        x = pos.copy()
        x[:, 0] *= s ** (min(k + 1, 10) / 10)
        geo.update_positions(x, wallpos=b2)
        geo.update_areas()
        geo.update_conductances(MU)
        fs.step(1e-4, p, m, V_old, geo.area, geo.cond, fixed, pf, src)
        V_old = geo.area.copy()
    V1 = geo.area.sum()
    expected = KF * (V0 / V1 - 1)
    assert np.all(np.abs(p - expected) <= 1e-6 * expected)


def test_drained_mass_balance_and_decay_without_oscillation():
    box, pos, rad, net, geo, fs = _setup()
    n = net.n_pores
    fixed = np.zeros(n, dtype=np.bool_)
    fixed[net.wall_pores(0)] = True     # drained left wall at p = 0
    pf = np.zeros(n)
    src = np.zeros(n)
    p = np.where(fixed, 0.0, 1e5)
    m = geo.area * (1 + p / KF)
    M0 = m.sum()
    V = geo.area.copy()
    prev = p.copy()
    for k in range(40):
        fs.step(2e-5, p, m, V, V, geo.cond, fixed, pf, src)
        # mass balance: content + drained volume is constant (rounding of ~1e3 terms: 1e-13 relative)
        assert abs(m.sum() + fs.drained_volume - M0) <= 1e-13 * M0
        # backward Euler on a Laplacian with a positive storage term is an M-matrix scheme: pressures stay
        # within [0, 1e5] and decay monotonically at every pore (no oscillation); solver tolerance 1e-3 Pa
        assert p.min() >= -1e-2 and p.max() <= 1e5 + 1e-2
        assert np.all(p <= prev + 1e-2)
        prev = p.copy()
    assert fs.drained_volume > 0
    assert p.max() < 0.5e5        # it did drain (a weak check: the decay time is ~1e-4 s here)


def test_fed_pores_receive_the_imposed_volume():
    box, pos, rad, net, geo, fs = _setup()
    n = net.n_pores
    fixed = np.zeros(n, dtype=np.bool_)
    pf = np.zeros(n)
    src = np.zeros(n)
    wp = net.wall_pores(2)
    Q = 1e-9    # m^2/s per m
    src[wp] = Q / len(wp)
    p = np.zeros(n)
    m = geo.area.copy()
    M0 = m.sum()
    V = geo.area.copy()
    for k in range(20):
        fs.step(1e-4, p, m, V, V, geo.cond, fixed, pf, src)
    # content grows by Q t exactly (rounding); uniform pressure Kf Q t / Vp once equalised (solver 1e-6)
    assert abs(m.sum() - M0 - Q * 20e-4) <= 1e-12 * M0
    assert abs(fs.source_volume - Q * 20e-4) <= 1e-15
    p_ref = KF * (M0 + Q * 20e-4) / V.sum() - KF
    assert np.all(np.abs(p - p_ref) <= 2e-2 * p_ref)


def test_zero_apertures_and_collapsing_pore_stay_finite():
    # residual aperture 1e-12 R: conductances ~1e-36 smaller, near-zero; one pore collapses to the floor
    box, pos, rad, net, geo, fs = _setup(w0=1e-16)
    n = net.n_pores
    t = int(np.argmin(geo.area))
    fixed, pf, src = _zeros(n)
    p = np.zeros(n)
    m = geo.area.copy()
    V_old = geo.area.copy()
    x = pos.copy()
    # move the three grains of the smallest all-grain pore towards its centroid until it is squeezed shut
    tg = net.vgrain[net.tris]
    t = int(np.nonzero((tg >= 0).all(axis=1))[0][np.argmin(geo.area[(tg >= 0).all(axis=1)])])
    g3 = tg[t]
    c = x[g3].mean(axis=0)
    for k in range(30):
        x[g3] += 0.04 * (c - x[g3])
        geo.update_positions(x, wallpos=box)
        geo.update_areas()
        geo.update_conductances(MU)
        fs.step(1e-7, p, m, V_old, geo.area, geo.cond, fixed, pf, src)
        V_old = geo.area.copy()
        assert np.all(np.isfinite(p)) and np.all(geo.area > 0)
    # a squeezed pore reached the area floor (its raw area went <= 0; the pores around it expand, so their
    # pressures may go strongly negative: no cavitation model) and every pressure stays finite; no triangle
    # inverted (homothetic shrink)
    floored = geo.area == geo.v_floor
    assert geo.n_floor >= 1 and floored.sum() == geo.n_floor
    assert np.all(np.isfinite(p)) and np.all(np.isfinite(m))
    assert geo.n_inverted == 0


@pytest.mark.parametrize("solver", ["lu-pcg", "jacobi-pcg", "direct"])
def test_solvers_agree(solver):
    res = {}
    for s in ("cholesky-pcg", solver):
        box, pos, rad, net, geo, fs = _setup(solver=s)
        n = net.n_pores
        fixed = np.zeros(n, dtype=np.bool_)
        fixed[net.wall_pores(1)] = True
        pf = np.where(fixed, 2e4, 0.0)
        src = np.zeros(n)
        p = np.zeros(n)
        m = geo.area.copy()
        V = geo.area.copy()
        for k in range(5):
            fs.step(1e-6, p, m, V, V, geo.cond, fixed, pf, src)
        res[s] = p.copy()
    # both converge to max(atol = 1e-3 Pa, rtol 1e-8 |p|) per pore; compare to 1e-2 Pa on 2e4 Pa
    assert np.abs(res["cholesky-pcg"] - res[solver]).max() <= 1e-2


@pytest.mark.parametrize("solver", ["cholesky-pcg", "lu-pcg"])
def test_nested_dissection_ordering_solves_the_same_system(monkeypatch, solver):
    # ordering="nd" (geometric nested dissection; the built-in Cholesky on it, or SuperLU NATURAL on the
    # pre-permuted matrix) against the default MMD on one sealed + drained transient.  Leaves of 64 pores force
    # several dissection levels on ~1300 pores.
    import grainscale.fluid_flow as ff

    monkeypatch.setattr(ff, "ND_LEAF", 64)
    net, geo = _spatial_network(seed=2)
    n = net.n_pores
    xy = geo.centroids()
    perm = ff.nested_dissection(*ff.csr_pattern(n, net.th_tri)[:2], xy, leaf=64)
    assert np.array_equal(np.sort(perm), np.arange(n))      # a permutation
    res = {}
    for order in ("mmd", "nd"):
        fs = FlowSolver(n, net.th_tri, KF, MU, xy=xy, ordering=order, rtol=1e-8, solver=solver)
        fixed = np.zeros(n, dtype=np.bool_)
        fixed[net.wall_pores(3)] = True
        pf = np.where(fixed, 0.0, 0.0)
        src = np.zeros(n)
        p = np.full(n, 1e4)
        p[fixed] = 0.0
        m = geo.area * (1 + p / KF)
        V = geo.area.copy()
        M0 = m.sum()
        for k in range(5):
            fs.step(1e-6, p, m, V, V, geo.cond, fixed, pf, src)
        # conservation is independent of the ordering: content + drained = initial (1e-12 relative: rounding)
        assert abs(m.sum() + fs.drained_volume - M0) <= 1e-12 * M0
        # one CG iteration or two with the fresh factor, whatever the ordering (the factor is exact up to float32)
        assert fs.last_iters <= 3
        res[order] = p.copy()
    # both converge to max(atol 1e-3 Pa, rtol 1e-8 * 1e4 Pa) per pore: agree to 1e-2 Pa
    assert np.abs(res["mmd"] - res["nd"]).max() <= 1e-2


@pytest.mark.parametrize("solver", ["cholesky-pcg", "lu-pcg"])
def test_supernodal_sweeps_match_superlu_solve(solver):
    # the packed (supernodal, float32) factor applied by the numba sweeps, the built-in Cholesky's or SuperLU's LU
    # repacked, against scipy's float64 direct solve of the assembled pore system (both orderings).  float32
    # factor values: relative error ~1e-7 per entry, amplified by the conditioning of the nearly incompressible
    # system; 1e-3 relative to max|x| is far below what CG needs from a preconditioner, and a packing error would
    # give O(1)
    import scipy.sparse.linalg as spla

    import grainscale.fluid_flow as ff

    net, geo = _spatial_network(seed=4)
    n = net.n_pores
    rng = np.random.default_rng(0)
    b = rng.normal(size=n)
    for order in ("mmd", "nd"):
        fs = FlowSolver(n, net.th_tri, KF, MU, xy=geo.centroids(), ordering=order, solver=solver)
        fixed = np.zeros(n, dtype=np.bool_)
        fixed[net.wall_pores(3)] = True
        z = np.zeros(n)
        ff.assemble_throats(fs.conns, geo.cond, 1e-7, geo.area, geo.area, z, KF, fixed, z, z, fs.dg, fs.off,
                            fs.rhs)
        fs._csr_stale = True
        fs._factor()
        x = np.zeros(n)
        d = fs._fac.solve_dot(b, x)
        ref = spla.spsolve(fs.matrix().tocsc(), b)
        assert np.abs(x - ref).max() <= 1e-3 * np.abs(ref).max(), order
        assert d == pytest.approx(float(b @ x), rel=1e-12)


@pytest.mark.parametrize("extrapolate", [False, True])
def test_fused_assembly_matches_the_backward_euler_system(extrapolate):
    """``assemble_start`` (the system and the warm starts' residuals in one pass over the throats, as
    ``FlowSolver.step`` uses) against the backward-Euler system written out with scipy (fluid_flow docstring):
    free rows ``(V/Kf + dt sum_j C_ij) d_i - dt sum_{j free} C_ij d_j = -(1 + p_i/Kf)(V_i - V_old_i) + dt s_i
    - dt sum_j C_ij (p_i - p_j) + dt sum_{j drained} C_ij (p_fixed_j - p_j)``, drained rows ``d_i = p_fixed_i -
    p_i``; residuals ``rhs - A x`` at x and at 2x - prev.  Expected: equal to 1e-12 of each array's scale (only
    the order of the floating-point sums differs); drained pores on two walls, sources and a random pressure
    field make every branch count."""
    import scipy.sparse as sp

    from grainscale import throat_system as tsys

    box, pos, rad, net, geo, fs = _setup(n=150, seed=3)
    n = net.n_pores
    rng = np.random.default_rng(5)
    fixed = np.zeros(n, dtype=np.bool_)
    fixed[net.wall_pores(3)] = True
    fixed[net.wall_pores(0)] = True
    p = rng.normal(size=n) * 1e3
    p_fixed = rng.normal(size=n) * 1e2
    src = rng.normal(size=n) * 1e-9
    V = geo.area
    V_old = V * (1 + 1e-4 * rng.normal(size=n))
    x = rng.normal(size=n)
    prev = rng.normal(size=n)
    dt = 1e-6
    # reference: the system assembled from the equations with scipy
    i, j = fs.conns[:, 0].astype(int), fs.conns[:, 1].astype(int)
    c = dt * geo.cond
    L = sp.coo_matrix((np.r_[c, c, -c, -c], (np.r_[i, j, i, j], np.r_[i, j, j, i])), shape=(n, n)).tocsr()
    free = ~fixed
    A_full = sp.diags(V / KF) + L
    b = -(1 + p / KF) * (V - V_old) + dt * src - L @ p
    dfix = np.where(fixed, p_fixed - p, 0.0)
    b = b - L[:, fixed] @ dfix[fixed]           # the known increments of drained pores moved to the right
    A = sp.diags(free * 1.0) @ A_full @ sp.diags(free * 1.0) + sp.diags(fixed * 1.0)
    b = np.where(fixed, dfix, b)
    dg, off, rhs = np.zeros(n), np.zeros(len(fs.conns)), np.zeros(n)
    xe, r, z = np.zeros(n), np.zeros(n), np.zeros(n)
    pmax, res, rese = tsys.assemble_start(fs.conns, geo.cond, dt, V, V_old, p, KF, fixed, p_fixed, src, dg, off,
                                          rhs, x, prev, xe, r, z, extrapolate)
    A_t = sp.diags(dg) - sp.coo_matrix((np.r_[off, off], (np.r_[i, j], np.r_[j, i])), shape=(n, n))
    assert abs(A_t - A).max() <= 1e-12 * abs(A).max()
    assert np.abs(rhs - b).max() <= 1e-12 * np.abs(b).max()
    r_ref = b - A @ x
    assert np.abs(r - r_ref).max() <= 1e-12 * np.abs(r_ref).max()
    assert pmax == np.abs(p).max()
    assert res == pytest.approx(np.abs(r_ref * KF / V).max(), rel=1e-10)
    if extrapolate:
        z_ref = b - A @ (2 * x - prev)
        assert np.array_equal(xe, 2 * x - prev)
        assert np.abs(z - z_ref).max() <= 1e-12 * np.abs(z_ref).max()
        assert rese == pytest.approx(np.abs(z_ref * KF / V).max(), rel=1e-10)
    else:
        assert rese == np.inf
    # assemble_throats (the direct solver's path) is the same system
    dg2, off2, rhs2 = np.zeros(n), np.zeros(len(fs.conns)), np.zeros(n)
    tsys.assemble_throats(fs.conns, geo.cond, dt, V, V_old, p, KF, fixed, p_fixed, src, dg2, off2, rhs2)
    assert np.array_equal(dg2, dg) and np.array_equal(off2, off) and np.array_equal(rhs2, rhs)


def test_known_horizon_replaces_a_stale_factor_at_once():
    """A jump of the conductances (a refresh after they were frozen) leaves the factor stale: here 6 CG iterations
    a step instead of the fresh factor's 2.  Told that the new conductances stay for 20 solves (``horizon``),
    the solver sees that the extra iterations over the solves left (4 x 19) exceed the price of a factorisation
    (40 iterations) and refactors at the next step; without the horizon the ski-rental rule waits until the
    summed excess passes the price (~10 steps).  Expected: exactly one refactorisation in both runs, at the
    second solve with the horizon and later than the fifth without; fewer iterations in total with it."""
    runs = {}
    for hint in (True, False):
        box, pos, rad, net, geo, fs = _setup(n=150, seed=1, w0=1e-7, price=40.0)
        n = net.n_pores
        fixed = np.zeros(n, dtype=np.bool_)
        fixed[net.wall_pores(3)] = True
        p, m, z = np.zeros(n), geo.area.copy(), np.zeros(n)
        rng = np.random.default_rng(0)
        V = geo.area.copy()
        cond0 = geo.cond.copy()
        for _ in range(5):
            Vn = V * (1 + 1e-4 * rng.normal(size=n))
            fs.step(1e-6, p, m, V, Vn, cond0, fixed, z, z)
            V = Vn
        nf0 = fs.n_factor
        cond1 = cond0 * np.exp(rng.uniform(-0.02, 0.02, size=len(cond0)))
        its, facs = [], []
        for k in range(20):
            Vn = V * (1 + 1e-4 * rng.normal(size=n))
            fs.step(1e-6, p, m, V, Vn, cond1, fixed, z, z, horizon=(20 - k) if hint else 1)
            V = Vn
            its.append(fs.last_iters)
            facs.append(fs.n_factor - nf0)
        runs[hint] = (its, facs)
    its_h, facs_h = runs[True]
    its_n, facs_n = runs[False]
    assert its_h[0] > its_h[-1]                     # the first solve ran on the stale factor
    assert facs_h[0] == 0 and facs_h[1:] == [1] * 19
    assert facs_n[-1] == 1 and facs_n.index(1) > 5
    assert sum(its_h) < sum(its_n)
