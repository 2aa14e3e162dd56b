"""Forces of the two-fluid model (grainscale.two_phase): a meniscus in Young-Laplace equilibrium puts no net
force on its grains plus the walls; the water volume is conserved while grains move."""
import numpy as np
import pytest

from grainscale.two_phase import TwoPhaseEffect
from workflows.jobs.fluid_job import dense_packing


@pytest.fixture(scope="module")
def cluster():
    sim = dense_packing(grains=150, radius_m=1e-4, compaction_stress_pa=1e5, seed=3)
    sim.grains.fixed[:] = True
    sim.grains.vel[:] = 0.0
    # a gas cluster of the pores within 3 radii of the centre, below its entry pressures (nothing invades)
    wl = sim.boundary
    tmp = TwoPhaseEffect(water="passive", injector="y_min", pressure=0.0)
    tmp.setup(sim)
    c = tmp.geo.centroids()
    mid = np.array([0.5 * (wl.pos[0] + wl.pos[1]), 0.5 * (wl.pos[2] + wl.pos[3])])
    mask = np.hypot(*(c - mid).T) < 3e-4
    tp = TwoPhaseEffect(water="passive", injector=mask, pressure=1500.0, outlet="y_max")
    tp.setup(sim)
    sim.effects.append(tp)
    return sim, tp


def _total(sim, tp, menisci):
    tp.menisci = menisci
    sim.grains.force[:] = 0.0
    sim.grains.torque[:] = 0.0
    sim.wall_force[:] = 0.0
    tp.add_forces(sim)
    return sim.grains.force.sum(axis=0) + sim.wall_force.sum(axis=0)


def test_meniscus_forces_balance(cluster):
    sim, tp = cluster
    a, b = tp.net.th_tri.T
    n_men = int((tp.phase[a] != tp.phase[b]).sum())
    assert n_men >= 6 and tp.n_clipped == 0
    # the cluster's menisci include closed throats (overlapping grains: signed gap c < 0, the hard case of a
    # meniscus in a throat that has closed) as well as open ones
    men = tp.phase[a] != tp.phase[b]
    va, vb = tp.net.th_verts[men].T
    c = np.hypot(*(tp.geo.vpos[vb] - tp.geo.vpos[va]).T) - tp.geo.vrad[va] - tp.geo.vrad[vb]
    assert (c < 0).any() and (c > 0).any()
    # Scale: p_g times the box width (N/m), the size of each wall's load.  With the meniscus line forces the
    # total fluid force on grains + walls is zero to rounding (1e-12 of the scale: sums of ~1e3 terms); the
    # analytic reason: each meniscus's pull c pc n cancels the pressure imbalance -(p_g - p_w) c n that the
    # chord rule leaves on its gap segment (module docstring).
    scale = tp.p_gas * sim.boundary.width
    tot = _total(sim, tp, True)
    assert np.abs(tot).max() <= 1e-12 * scale
    # Without the menisci the imbalance is sum over menisci of -pc c n: not zero (a test that can fail); its
    # size is of order pc times a few gaps, > 1e-4 of the scale for this cluster.
    tot0 = _total(sim, tp, False)
    assert np.abs(tot0).max() > 1e-4 * scale


def test_flowing_water_forces_balance_with_the_throat_shear(cluster):
    # Flowing water with a pressure gradient (p_w = G (y - y_mid) on the water pores, +-300 Pa: every meniscus
    # stays unclipped, pc 1200-1800 Pa) around the same gas cluster: the chord rule, the menisci and the water
    # throats' viscous shear together put no net force on grains + walls (1e-12 of the scale, rounding);
    # without the water shear the gradient leaves more than 1e-4 of the scale unbalanced.
    sim, tp = cluster
    saved = (tp.water, tp.p_w.copy())
    try:
        tp.water = "flow"
        water = tp.phase == 0
        wl = sim.boundary
        G = 600.0 / (wl.pos[3] - wl.pos[2])                          # Pa/m
        tp.p_w[water] = G * (tp.geo.centroids()[water, 1] - 0.5 * (wl.pos[2] + wl.pos[3]))
        scale = tp.p_gas * wl.width
        assert np.abs(_total(sim, tp, True)).max() <= 1e-12 * scale
        assert tp.n_clipped == 0
        tp.water = "passive"                                        # no water shear
        assert np.abs(_total(sim, tp, True)).max() > 1e-4 * scale
    finally:
        tp.water, tp.p_w[:] = saved[0], saved[1]


def test_meniscus_pulls_grains_together(cluster):
    # Each meniscus's force on grain a has the component gamma cos(phi) > 0 along e (towards b): capillary
    # cohesion.  Check on one meniscus between two grains: pair force along e sums to zero and the pull on a
    # is gamma cos(phi) towards b, phi from sin(phi) = c pc / (2 gamma).
    from grainscale.two_phase import meniscus_forces
    sim, tp = cluster
    net, geo = tp.net, tp.geo
    a, b = net.th_tri.T
    men = np.nonzero((tp.phase[a] != tp.phase[b]) & (net.vgrain[net.th_verts].min(axis=1) >= 0))[0]
    t = int(men[0])
    ph = np.zeros_like(tp.phase)
    ph[:] = tp.phase
    only = np.zeros(net.n_throats, bool)
    only[t] = True
    f = np.zeros((sim.grains.n, 2))
    tq = np.zeros(sim.grains.n)
    wf = np.zeros((4, 2))
    meniscus_forces(net.th_tri[only], net.th_verts[only], geo.vpos, geo.vrad, net.vgrain, net.vwall,
                    geo.centroids(), ph, float(tp.p_gas), tp.p_w, tp.gamma, f, tq, wf)
    va, vb = net.th_verts[t]
    ga, gb = net.vgrain[va], net.vgrain[vb]
    d = geo.vpos[vb] - geo.vpos[va]
    L = np.hypot(*d)
    e = d / L
    c = L - geo.vrad[va] - geo.vrad[vb]
    s = c * (tp.p_gas - tp.p_w[tp.phase == 0].mean()) / (2 * tp.gamma)
    # expected values from the stated geometry; tolerance: rounding
    assert np.isclose(f[ga] @ e, tp.gamma * np.sqrt(1 - s * s), rtol=1e-12)
    assert np.isclose((f[ga] + f[gb]) @ e, 0.0, atol=1e-12 * tp.gamma)
    assert np.isclose(np.hypot(*(f[ga] + f[gb])), abs(c) * (tp.p_gas - 0.0), rtol=1e-10)


def test_water_volume_conserved_moving_grains():
    # Coupled run: grains free under the gas pressure and menisci, water solved implicitly ("flow") with a
    # drained top.  Expected: water in water pores + drained + displaced by invasion (+ rebuild bookkeeping) =
    # initial water to rounding (1e-12 of it: sums of ~1e3 terms of that size), while grains really move
    # (apertures change by more than 1 %) and pores are invaded.
    from workflows.jobs.gas_invasion_job import _grain_sim_under_stress
    from workflows.jobs.fluid_job import PACKING

    pk = dict(PACKING.defaults(), grains=150, radius_m=1e-5, compaction_stress_pa=1e4,
              normal_stiffness_n_per_m=1e7)
    sim = _grain_sim_under_stress(pk, 1e4, seed=2)
    t0 = sim.time
    tp = TwoPhaseEffect(water="flow", injector="y_min", pressure=lambda t: 8e4 * min((t - t0) / (1500 * sim.dt), 1.0))
    sim.effects.append(tp)
    tp.setup(sim)
    sim.dt = min(sim.dt, tp.stable_dt(sim))
    w_start = tp.geo.aperture.copy()
    for _ in range(15):
        sim.step(100)
        if tp.breakthrough:
            break
    assert len(tp.invaded_order) > 5
    if tp.n_rebuilds == 0:
        assert np.abs(tp.geo.aperture / w_start - 1).max() > 0.01
    assert abs(tp.water_balance()) <= 1e-12 * tp.water0


def test_ideal_gas_rate_injection():
    # injection="rate" with zero rate: the gas amount A = (p_ref + p_g) V_g is fixed, so every invasion lowers
    # p_g exactly as A / V_g - p_ref (isothermal ideal gas, module docstring); with grains fixed the invasion
    # stops once p_g - p_w falls to the entry pressures on the front.  Tolerance: rounding (1e-9 relative).
    sim = dense_packing(grains=150, radius_m=1e-4, compaction_stress_pa=1e5, seed=5)
    sim.grains.fixed[:] = True
    sim.grains.vel[:] = 0.0
    tp = TwoPhaseEffect(water="passive", injection="rate", rate=0.0, reference_pressure=1e5,
                        initial_gas_pressure=2e4, residual_aperture=1e-5)
    sim.effects.append(tp)
    tp.setup(sim)
    A = tp.amount
    V0 = tp.gas_volume()
    sim.step(3)
    assert len(tp.invaded_order) > 0
    Vg = tp.gas_volume()
    assert Vg > V0
    assert tp.p_gas == pytest.approx(A / Vg - 1e5, rel=1e-9)
    assert tp.p_gas < 2e4
    a, b = tp.net.th_tri.T
    front = tp.phase[a] != tp.phase[b]
    assert np.all(tp.p_gas <= tp.pc_entry[front])
