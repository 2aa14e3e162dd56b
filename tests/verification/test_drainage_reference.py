"""The fast algorithms (heap + backward union-find; one sort + two sweeps) against brute force on small
networks: grainscale.drainage.reference recomputes every wetting cluster by BFS after each invasion / step.
Exact equality is expected (same semantics, same tie-break by throat index, continuous random sizes)."""
import numpy as np
import pytest

from grainscale.drainage.invasion import invasion_percolation
from grainscale.drainage.lattice import lattice_network
from grainscale.drainage.reference import ip_reference, stepped_reference
from grainscale.drainage.stepped import stepped_drainage

CASES = [(shape, per, seed) for shape in ((6, 5), (4, 3, 3)) for per in (False, True) for seed in range(6)]


def _setup(shape, per, seed, residual):
    net = lattice_network(shape, seed=seed, periodic=per, distribution="lognormal", sigma=0.6,
                          size_min=None, size_max=None, size_median=3e-5)
    rng = np.random.default_rng(seed + 100)
    inlet = net.inlet.copy()
    if per:   # IP needs a source: one seed pore inside the infinite-acting network
        inlet = np.zeros(net.n_pores, dtype=bool)
        inlet[rng.integers(net.n_pores)] = True
    init = np.zeros(net.n_pores, dtype=np.int8)
    if residual:
        init[rng.choice(net.n_pores, 3, replace=False)] = 1
        init[rng.choice(net.n_pores, 2, replace=False)] = 2
        init[inlet] = 0
    return net, inlet, init


@pytest.mark.parametrize("shape,per,seed", CASES)
@pytest.mark.parametrize("residual", [False, True])
def test_ip_order_and_trapped_set_equal_brute_force(shape, per, seed, residual):
    net, inlet, init = _setup(shape, per, seed, residual)
    trap = "wrap" if per else "outlet"
    res = invasion_percolation(net, inlet=inlet, trapping=trap, initial=init)
    order, trapped = ip_reference(net, net.entry_pressure(), inlet, net.outlet, trap, init)
    np.testing.assert_array_equal(res.order, order)
    np.testing.assert_array_equal(res.trapped & (init == 0), trapped)
    # outlet pores keep their own invasion sequence numbers (OpenPNM overwrites them) and are never trapped
    assert not res.trapped[net.outlet & (init == 0)].any()


@pytest.mark.parametrize("shape,per,seed", CASES)
@pytest.mark.parametrize("residual", [False, True])
def test_stepped_saturation_and_trapped_set_equal_brute_force(shape, per, seed, residual):
    net, _, init = _setup(shape, per, seed, residual)
    pc = net.entry_pressure()
    P = np.sort(np.random.default_rng(seed).uniform(0.9 * pc.min(), 1.1 * pc.max(), 7))
    access = "wrap" if per else "inlet"
    trap = "wrap" if per else "outlet"
    res = stepped_drainage(net, P, access=access, trapping=trap, initial=init)
    sw, trapped, _ = stepped_reference(net, pc, P, net.inlet, net.outlet, access, trap, init)
    np.testing.assert_allclose(res.wetting_saturation, sw, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(res.trapped & (init == 0), trapped)


def test_ip_without_trapping_invades_every_reachable_pore():
    # With trapping off, IP reaches every pore joined to the inlet: the whole connected lattice.
    net = lattice_network((7, 6), seed=3)
    res = invasion_percolation(net, trapping="none")
    assert (res.pore_seq >= 0).all() and not res.trapped.any()
    order, _ = ip_reference(net, net.entry_pressure(), net.inlet, net.outlet, "none")
    np.testing.assert_array_equal(res.order, order)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("per", [False, True])
def test_ties_in_entry_pressure_follow_throat_index(seed, per):
    # Sizes quantised to three values make many equal entry pressures: the heap breaks ties by throat index,
    # exactly as the reference's min over (entry pressure, throat index); stepped drainage has no tie-break to
    # make (all pores of equal access pressure invade at the same step).
    net, inlet, init = _setup((6, 6), per, seed, residual=False)
    q = np.floor(3 * (net.throat_size - net.throat_size.min()) / np.ptp(net.throat_size))
    net.throat_size[:] = 1e-5 * (1 + np.minimum(q, 2))
    pc = net.entry_pressure()
    trap = "wrap" if per else "outlet"
    res = invasion_percolation(net, inlet=inlet, trapping=trap)
    order, trapped = ip_reference(net, pc, inlet, net.outlet, trap)
    np.testing.assert_array_equal(res.order, order)
    np.testing.assert_array_equal(res.trapped, trapped)
    P = np.unique(pc)
    access = "wrap" if per else "inlet"
    st = stepped_drainage(net, P, access=access, trapping=trap)
    sw, trapped, _ = stepped_reference(net, pc, P, net.inlet, net.outlet, access, trap)
    np.testing.assert_allclose(st.wetting_saturation, sw, atol=1e-12)
    np.testing.assert_array_equal(st.trapped, trapped)


def test_fast_equals_simple_implementations_on_a_larger_network():
    # 18^3 cubic lattice (5832 pores): the relabelling-per-step baseline (OpenPNM's way, scipy csgraph) and
    # the plain-Python heapq + union-find IP give the same saturations, trapped sets and invasion order.
    from grainscale.drainage.reference import ip_python, stepped_relabel
    from grainscale.drainage.stepped import default_pressures

    net = lattice_network((18, 18, 18), seed=21)
    pc = net.entry_pressure()
    P = default_pressures(pc, 25)
    sw, trapped = stepped_relabel(net, pc, P, net.inlet, net.outlet)
    res = stepped_drainage(net, P)
    np.testing.assert_allclose(res.wetting_saturation, sw, atol=1e-12)
    np.testing.assert_array_equal(res.trapped, trapped)
    order, trapped = ip_python(net, pc, net.inlet, net.outlet)
    ip = invasion_percolation(net)
    np.testing.assert_array_equal(ip.order, order)
    np.testing.assert_array_equal(ip.trapped, trapped)
