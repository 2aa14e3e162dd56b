"""Which quantities of pressure-stepped drainage depend on the number of steps (stepped.py docstring):

* ``trapping_mode="continuous"``: the trapped set and the final trapped saturation are the same for any steps
  (the steps only sample the curve); exactly, since they come from the per-pore pa and pd.
* ``trapping_mode="step"`` (OpenPNM's semantics): trapping is examined only between steps, so refining the
  steps can only add trapped pores (nested step sets give nested trapped sets), and steps at every distinct
  access pressure give the continuous result.
* IP traps inside bursts as well: trapped(step) <= trapped(continuous) <= trapped(IP) as sets.
* Without trapping the saturation at a pressure does not depend on the other steps.
"""
import numpy as np
import pytest

from grainscale.drainage.invasion import invasion_percolation
from grainscale.drainage.lattice import lattice_network
from grainscale.drainage.stepped import default_pressures, stepped_drainage


@pytest.fixture(scope="module", params=[((40, 40), False), ((12, 12, 12), False), ((12, 12, 12), True)],
                ids=["2d", "3d", "3d-periodic"])
def net(request):
    shape, per = request.param
    return lattice_network(shape, seed=11, periodic=per)


def _ip(net):
    inlet = net.inlet.copy()
    if not inlet.any():
        inlet[0] = True
    return invasion_percolation(net, inlet=inlet)


def test_continuous_trapping_is_step_independent(net):
    pc = net.entry_pressure()
    ref = stepped_drainage(net, 25, trapping_mode="continuous")
    for n in (3, 10, 100, 400):
        r = stepped_drainage(net, n, trapping_mode="continuous")
        np.testing.assert_array_equal(r.trapped, ref.trapped)
        # final state: everything accessible is invaded by 2 max(pc), so the trapped saturation at the last
        # step is the same (to round-off of a volume sum)
        assert abs(r.trapped_saturation[-1] - ref.trapped_saturation[-1]) < 1e-12
    # random, irregular steps too
    P = np.sort(np.random.default_rng(0).uniform(0.5 * pc.min(), 2 * pc.max(), 37))
    P[-1] = 2 * pc.max()
    np.testing.assert_array_equal(stepped_drainage(net, P, trapping_mode="continuous").trapped, ref.trapped)


def test_step_trapping_grows_under_refinement_up_to_continuous(net):
    pc = net.entry_pressure()
    coarse = default_pressures(pc, 9)
    fine = np.union1d(coarse, default_pressures(pc, 101))      # contains the coarse steps
    r9 = stepped_drainage(net, coarse, trapping_mode="step")
    rf = stepped_drainage(net, fine, trapping_mode="step")
    cont = stepped_drainage(net, fine, trapping_mode="continuous")
    assert not np.any(r9.trapped & ~rf.trapped)                 # nested sets
    assert not np.any(rf.trapped & ~cont.trapped)
    # steps at every distinct access pressure (and a final one): exactly the continuous semantics
    pa = cont.access_pressure
    allp = np.unique(np.append(pa[np.isfinite(pa)], 2 * pc.max()))
    np.testing.assert_array_equal(stepped_drainage(net, allp, trapping_mode="step").trapped, cont.trapped)
    ip = _ip(net)
    assert not np.any(cont.trapped & ~ip.trapped)
    s = [r.trapped_saturation[-1] for r in (r9, rf, cont)]
    assert s[0] <= s[1] <= s[2]


def test_untrapped_saturation_at_a_pressure_ignores_other_steps(net):
    pc = net.entry_pressure()
    P = default_pressures(pc, 30)
    a = stepped_drainage(net, P, trapping="none")
    b = stepped_drainage(net, P[::3], trapping="none")
    np.testing.assert_allclose(a.wetting_saturation[::3], b.wetting_saturation, rtol=0, atol=1e-14)


def test_trapped_saturation_reported_per_step_count():
    # The BENCHMARKS.md pattern (OpenPNM 0.186 at 25 steps < 0.203 at 100 < 0.252 for IP) holds for ours:
    # step semantics trap less with fewer steps, IP the most.  Conventional 3D lattice, 16^3.
    net = lattice_network((16, 16, 16), seed=5)
    s25 = stepped_drainage(net, 25).trapped_saturation[-1]
    s100 = stepped_drainage(net, 100).trapped_saturation[-1]
    sc = stepped_drainage(net, 100, trapping_mode="continuous").trapped_saturation[-1]
    ip = invasion_percolation(net)
    vol = net.pore_volume
    sip = vol[ip.trapped].sum() / vol.sum()
    assert s25 <= s100 <= sc <= sip
    assert sip > 0
