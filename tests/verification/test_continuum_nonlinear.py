"""Verification of the stress-dependent continuum (continuum.nonlinear, continuum.nonlinear_column).

(a) a constant table is the linear solver's problem (same mesh and steps): round-off agreement;
(b) Davis & Raymond (1965): m_v ~ 1/sigma', k ~ m_v (c_v constant), no self-weight: w = ln sigma' obeys
    Terzaghi's diffusion equation, so sigma'(z, t) = sigma'_f (sigma'_0 / sigma'_f)^(p_T(z, t) / p_0) with p_T
    Terzaghi's excess pressure (continuum.analytic) and the settlement follows Terzaghi's average degree:
    s(t) = a H ln(sigma'_f / sigma'_0) U(T_v);
(c) virgin / reloading branches with the buoyant self-weight: the drained settlement after each load stage is the
    two-branch integral of d sigma' / E_oed, with the largest stress seen as the history;
(d) BDF2 stays second order in time under a smooth load (self-convergence on one mesh).
"""

import numpy as np
from scipy.integrate import quad

from continuum import (BiotMaterial, BiotProblem, Displacement, Drained, Traction, analytic, meshes, solve)
from continuum.nonlinear import TableProblem, solve_nonlinear
from continuum.nonlinear_column import consolidate_column
from continuum.tables import StressTable

MU = 1e-3


def _dr_table(a=0.01, cv=1e-2):
    """Davis & Raymond: E_oed = sigma'/a (m_v = a/sigma'), k/mu = c_v a/sigma'; nearly rigid fluid (M = 1e14 Pa)
    and b = 1, so c = (k/mu) E_oed = c_v exactly (power laws: the log-log interpolation holds them exactly)."""
    s = np.geomspace(1e3, 1e6, 7)
    return StressTable(s, s / a, np.full(7, 0.5), np.ones(7), np.full(7, 0.4), np.full(7, 1e14),
                       (cv * a / s * MU)[:, None, None] * np.eye(2))


def test_constant_table_reproduces_linear_solver():
    H, ny = 1.0, 20
    mesh = meshes.column(H, width=H / ny, nx=1, ny=ny)
    E, K0, b, M, k, q = 1e7, 0.4, 0.8, 5e8, 1e-12, 1e5
    bcs = [Displacement("bottom", "all", 0.0), Displacement("left", 0, 0.0), Displacement("right", 0, 0.0),
           Traction("top", normal=-q), Drained("top")]
    table = StressTable.constant(E, k * np.eye(2), k0=K0, storage_factor=b, biot_modulus_pa=M)
    # the linear solver's symmetric equivalent of a storage factor b < 1: alpha = 1, M' = b M, k' = k / b
    # (workflows.jobs.multiscale_columns); lam = K0 E, 2G = (1 - K0) E gives lam + 2G = E and K0 = lam/(lam+2G)
    mat = BiotMaterial.from_lame(K0 * E, 0.5 * (1 - K0) * E, alpha=1.0, M=b * M, permeability=k / b, viscosity=MU,
                                 dim=2)
    times = np.concatenate([[0.0], np.geomspace(1e-3, 1.0, 6) * H ** 2 / mat.c])
    dt_max = 0.01 * H ** 2 / mat.c
    lin = solve(BiotProblem(mesh, {"all": mat}, bcs), times, first_step="plain", hold=1, dt_max=dt_max)
    nl = solve_nonlinear(TableProblem(mesh, table, bcs, initial_stress=5e4, viscosity_pa_s=MU), times,
                         dt_max=dt_max)
    assert nl.stats["n_steps"] == lin.stats["n_steps"]
    # the same discrete equations (mass rows scaled by b): differences are round-off of the two assemblies
    # and factorisations, amplified by the condition number (~1e6 here): 1e-10 relative
    assert np.max(np.abs(nl.pressure - lin.pressure)) <= 1e-10 * np.max(np.abs(lin.pressure))
    assert np.max(np.abs(nl.displacement - lin.displacement)) <= 1e-10 * np.max(np.abs(lin.displacement))
    assert np.all(nl.iterations == 1)           # a linear material converges in one solve


def test_davis_raymond():
    H, a, cv, s0, q = 1.0, 0.01, 1e-2, 1e4, 9e4
    sf = s0 + q
    tc = H ** 2 / cv
    Tv = np.array([0.01, 0.05, 0.1, 0.2, 0.5, 1.0])
    r = consolidate_column(_dr_table(a, cv), H, q, np.concatenate([[0.0], Tv * tc]), ny=20, self_weight=False,
                           surcharge_pa=s0, viscosity_pa_s=MU, dt0=1e-3 * tc)
    # reference material with the same c for the Terzaghi series (c t / H^2 is all that enters p_T / p_0)
    ref = BiotMaterial.from_moduli(K=2e6, G=1e6, alpha=1.0, M=1e16, permeability=1e-9, viscosity=MU)
    assert np.max(np.abs(r.pressure[0] / q - 1.0)) < 1e-6     # undrained: the load goes to the fluid (M >> E)
    for i, T in enumerate(Tv, start=1):
        t_ref = T * H ** 2 / ref.c
        pT = analytic.terzaghi_pressure(r.z_nodes, t_ref, ref, 1.0, H) / analytic.terzaghi_p0(ref, 1.0)
        p_dr = sf - sf * (s0 / sf) ** pT
        err = np.max(np.abs(r.pressure[i] - p_dr)) / q
        assert err < 0.01, f"Tv = {T}: max |p - p_DR| / q = {err:.3g}"       # target: 1 % of the load
        if T >= 0.05:    # the settlement to the same 1 % once the drained layer spans a few cells (h = H/20)
            s_dr = a * H * np.log(sf / s0) * analytic.terzaghi_degree(t_ref, ref, H)
            assert abs(r.settlement[i] / s_dr - 1.0) < 0.01
    assert r.iterations.max() < 60


def _branch_tables(a=0.01, Er=2e7, nr=0.5, pc=3e4, k=1e-12):
    s = np.geomspace(1e3, 1e6, 10)
    n = len(s)
    ones = np.ones(n)
    virgin = StressTable(s, s / a, 0.5 * ones, ones, 0.4 * ones, 1e14 * ones, k * ones)
    return StressTable(s, Er * (s / 1e4) ** nr, 0.4 * ones, ones, 0.4 * ones, 1e14 * ones, k * ones,
                       virgin=virgin, preconsolidation_pa=pc)


def test_two_branch_settlement_with_history():
    """Load beyond the preconsolidation stress, unload, reload beyond the largest stress seen."""
    H, a, Er, nr, pc = 1.0, 0.01, 2e7, 0.5, 3e4
    table = _branch_tables(a, Er, nr, pc)
    rho_s, rho_w, g, phi, top = 2650.0, 1000.0, 9.81, 0.4, 5e3
    gam = (1 - phi) * (rho_s - rho_w) * g          # buoyant unit weight (constant porosity)
    q1, q2, q3 = 1e5, 4e4, 1.5e5
    c_min = 1e-12 / MU * 3e6                       # softest state: virgin E_oed at pc
    T = 5.0 * H ** 2 / c_min                      # each stage: U > 1 - 1e-5 (Terzaghi, slowest c)
    load = lambda t: q1 if t <= T else (q2 if t <= 2 * T else q3)  # noqa: E731
    r = consolidate_column(table, H, load, [T, 2 * T, 3 * T], ny=20, surcharge_pa=top, grain_density_kg_m3=rho_s,
                           fluid_density_kg_m3=rho_w, gravity_m_s2=g, viscosity_pa_s=MU, dt0=1e-3 * T,
                           dt_max=0.02 * T, growth=1.1, rtol=1e-7, scheme="backward-euler")
    # backward Euler: this test checks the branch integrals of the drained states; BDF2 after a load jump at a
    # large step overshoots sigma' transiently (0.15 % extra settlement at stage 3 here), which a
    # history-dependent material keeps as irrecoverable strain
    # geostatic start: sigma'_v0 = top + gamma' (H - z) (exact for constant porosity)
    assert np.allclose(r.sigma_v0, top + gam * (H - r.z_cells), rtol=1e-8)
    Phi_r = lambda x, y: quad(lambda s: 1.0 / (Er * (s / 1e4) ** nr), x, y)[0]   # noqa: E731
    Phi_v = lambda x, y: quad(lambda s: a / s, x, y)[0]                           # noqa: E731

    def settle(stage):
        def strain(z):
            s0 = top + gam * (H - z)
            s1 = s0 + q1
            e1 = Phi_r(s0, pc) + Phi_v(pc, s1)                                     # reload to pc, then virgin
            if stage == 1:
                return e1
            e2 = e1 - Phi_r(s0 + q2, s1)                                           # unloading: reloading branch
            if stage == 2:
                return e2
            return e2 + Phi_r(s0 + q2, s1) + Phi_v(s1, s0 + q3)                   # reload to sigma'_max, virgin
        return quad(strain, 0.0, H, epsabs=0, epsrel=1e-10)[0]
    # tolerance: P2 displacement, strains linear per cell: the settlement error is O(h^2 |eps''| H); with
    # h = H/20 and eps varying by < 50 % over the bed that is < 1e-3 relative; drainage incomplete by < 1e-5
    for i, stage in enumerate((1, 2, 3)):
        exact = settle(stage)
        assert abs(r.settlement[i] / exact - 1.0) < 1e-3, (stage, r.settlement[i], exact)
    # the history variable: sigma'_max after stage 1 is the loaded stress, kept through the unloading
    assert np.allclose(r.sigma_max[1], r.sigma_v0 + q1, rtol=1e-4)
    # the single-branch (virgin) answer would differ by far more than the tolerance
    assert abs(settle(1) / quad(lambda z: Phi_v(top + gam * (H - z), top + gam * (H - z) + q1), 0, H)[0] - 1) > 0.05


def test_bdf2_second_order_smooth_load():
    """Self-convergence at a fixed mesh: pressure errors of uniform steps dt, dt/2, dt/4 against dt/16 fall
    by ~4 per halving (the first ratio is still pre-asymptotic, from above; the reference has 1/16 of the
    finest error)."""
    H, a, cv, s0, q = 1.0, 0.01, 1e-2, 1e4, 9e4
    tc = H ** 2 / cv
    t_end, tr = 0.2 * tc, 0.05 * tc
    # smooth and flat at t = 0 (q ~ t^3): no undrained jump and only a weak start layer at the drained face
    # (a load rate q'(0) != 0 makes the solution non-smooth in time at t = 0 and the observed order < 2)
    load = lambda t: q * (1.0 - np.exp(-(t / tr) ** 3))  # noqa: E731
    table = _dr_table(a, cv)

    def run(n):
        return consolidate_column(table, H, load, [t_end], ny=10, self_weight=False, surcharge_pa=s0,
                                  viscosity_pa_s=MU, n_steps=n, rtol=1e-11).pressure[-1]
    ref = run(256)
    e = [np.linalg.norm(run(n) - ref) for n in (16, 32, 64)]
    order = np.log2(np.array(e[:-1]) / np.array(e[1:]))
    # BDF2 (one backward-Euler start step: a local O(dt^2) error, globally still second order)
    assert np.all((order > 1.8) & (order < 3.0)) and order[-1] < 2.5, order


def test_layered_column_drained_settlement():
    """Layers [(z0, z1, table)]: a soft layer under the loaded top on a stiffer bed; each layer takes its own
    table, so the drained settlement is sum_i int dsigma/E_i over the layer (constant E_i here: q h_i / E_i)."""
    H, q = 1.0, 5e4
    soft = StressTable.constant(2e6, 1e-12, k0=0.4)
    stiff = StressTable.constant(2e7, 1e-12, k0=0.4)
    c_min = 1e-12 / MU * 2e6
    T = 5.0 * H ** 2 / c_min                      # U > 1 - 1e-5 (Terzaghi with the slowest c)
    r = consolidate_column([(0.0, 0.8, stiff), (0.8, 1.0, soft)], H, q, [T], ny=20, self_weight=False,
                           surcharge_pa=1e4, viscosity_pa_s=MU, dt0=1e-3 * T, dt_max=0.02 * T)
    exact = q * 0.8 / 2e7 + q * 0.2 / 2e6
    # linear layers: P2 is exact for the piecewise-linear displacement; drainage incomplete by < 1e-5
    assert abs(r.settlement[-1] / exact - 1.0) < 1e-4
    assert r.z_cells.size == 20 and np.all(r.iterations <= 1)
