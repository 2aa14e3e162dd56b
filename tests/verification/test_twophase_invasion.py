"""Two-fluid model (grainscale.two_phase) with grains fixed: it must reduce to invasion percolation on the same
network (grainscale.drainage.invasion_percolation on the exported network, same entry pressures), every
invaded throat must obey its entry pressure exactly, and the water volume must be conserved."""
import numpy as np
import pytest

from grainscale.drainage import invasion_percolation
from grainscale.network_export import to_drainage_network
from grainscale.two_phase import TwoPhaseEffect
from workflows.jobs.fluid_job import dense_packing

RAMP = 2e4     # Pa/s of imposed gas pressure
DT = 1e-2      # s per step (grains fixed: the step is the ramp's only), i.e. 200 Pa per sweep


def _run(water, seed=1, grains=200):
    sim = dense_packing(grains=grains, radius_m=1e-4, compaction_stress_pa=1e5, seed=seed)
    sim.grains.fixed[:] = True
    sim.grains.vel[:] = 0.0
    tp = TwoPhaseEffect(water=water, injection="pressure", pressure=lambda t: RAMP * t, residual_aperture=1e-5)
    sim.effects.append(tp)
    tp.setup(sim)
    sim.dt = DT
    sim.time = 0.0
    for _ in range(150):
        sim.step(1)
        if tp.breakthrough:
            break
    return sim, tp


@pytest.fixture(scope="module")
def runs():
    return {w: _run(w) for w in ("passive", "flow")}


def _ip(tp, trapping):
    net = to_drainage_network(tp.net, tp.geo, inlet=None, outlet=None)
    inlet = np.zeros(tp.net.n_pores, bool)
    inlet[tp.injector] = True
    res = invasion_percolation(net, entry_pressure=tp.pc_entry, inlet=inlet, outlet=tp._is_outlet,
                               trapping=trapping)
    order = res.order
    return res, order[~inlet[order]]


@pytest.mark.parametrize("water,trapping", [("passive", "none"), ("flow", "outlet")])
def test_same_order_as_invasion_percolation(runs, water, trapping):
    # Expected: with grains fixed and a uniform water pressure the sweep always invades the front throat of
    # smallest entry pressure, which is invasion percolation (module docstring).  "passive" water has no
    # trapping; "flow" water traps clusters cut off from the outlet, IP's "outlet" trapping.  Exact: the
    # whole sequence up to breakthrough must be identical (no tolerance: the order is discrete).
    sim, tp = runs[water]
    assert tp.breakthrough
    _, order = _ip(tp, trapping)
    mine = np.asarray(tp.invaded_order)
    assert len(mine) > 100
    np.testing.assert_array_equal(mine, order[:len(mine)])


def test_invaded_throat_obeys_entry_pressure_exactly(runs):
    sim, tp = runs["passive"]
    dp = np.asarray(tp.invaded_dp)
    pc = np.asarray(tp.invaded_pc)
    # every invasion happened with p_g - p_w above the throat's entry pressure (never below: exact comparison)
    assert np.all(dp > pc)
    # and no later than one ramp increment after the pressure reached it: IP's invasion pressure of a pore is
    # the running max of the entry pressures along the sequence; the ramp invades it at the first sweep whose
    # pressure exceeds that, so 0 < p_inv - p_IP <= RAMP * DT (+ rounding of t = k dt).
    res, _ = _ip(tp, "none")
    p_ip = res.pore_pressure[np.asarray(tp.invaded_order)]
    over = dp - p_ip
    assert over.min() > 0.0 and over.max() <= RAMP * DT * (1 + 1e-9)
    # and at the end no gas-water throat is left above its entry pressure
    a, b = tp.net.th_tri.T
    front = tp.phase[a] != tp.phase[b]
    assert np.all(tp.p_gas - 0.0 <= tp.pc_entry[front])


def test_water_volume_conserved_fixed_grains(runs):
    # Expected: water in the water pores + drained at the outlet + displaced by invasion = initial water,
    # to rounding (1e-12 of the initial content: each term is a sum of ~1e3 numbers of that size).
    sim, tp = runs["flow"]
    assert abs(tp.water_balance()) <= 1e-12 * tp.water0
    assert tp.displaced_to_reservoir > 0.1 * tp.water0
