"""Menisci counts and interfacial lengths on hand-counted networks, and the infinite-acting network's flat
curve ends.

Hand network (2D, gamma = 0.072 N/m, theta = 0, entry pc = 0.144 / w):

    0(inlet) --t0-- 1 --t1-- 2 --t2-- 3(outlet)        t0: w = 2e-5 (7200 Pa)   t1: 4e-5 (3600 Pa)
              \\             /                          t2: 1e-5 (14400 Pa)
               t3 -- 4 -- t4                            t3, t4: 1.6e-5 (9000 Pa)

Steps 1000, 8000, 20000 Pa.  Access pressures: pore 0: 0; 1, 2: 7200; 4: 9000; 3: 14400.
* 1000 Pa: pore 0 gas; one meniscus (t0), on the percolating cluster; arc radius R = 0.072/1000.
* 8000 Pa: 1 and 2 invade together; pore 4 (pa 9000) is left with gas on both sides: trapped.  Menisci t2
  (percolating: pore 3 is the outlet), t3, t4 (pore 4 is trapped); R = 9e-6 m.
* 20000 Pa: pore 3 invades; menisci t3, t4 on the trapped pore, none percolating; R = 3.6e-6 m < w/2: the
  arcs are capped at half circles, pi w / 2 each.
"""
import numpy as np

from grainscale.drainage.curves import ip_curves, meniscus_size, stepped_curves
from grainscale.drainage.invasion import invasion_percolation
from grainscale.drainage.lattice import lattice_network
from grainscale.drainage.network import Network
from grainscale.drainage.stepped import stepped_drainage

G = 0.072


def _hand_net():
    conns = np.array([[0, 1], [1, 2], [2, 3], [1, 4], [2, 4]])
    w = np.array([2e-5, 4e-5, 1e-5, 1.6e-5, 1.6e-5])
    inlet = np.array([1, 0, 0, 0, 0], bool)
    outlet = np.array([0, 0, 0, 1, 0], bool)
    return Network(pore_coords=np.zeros((5, 2)), pore_volume=np.array([1.0, 2, 3, 4, 5]), throat_conns=conns,
                   throat_size=w, throat_length=np.ones(5), inlet=inlet, outlet=outlet, dim=2).validate()


def arc(w, P):
    R = G / P
    return 2 * R * np.arcsin(min(1.0, w / (2 * R)))


def test_hand_counted_menisci_and_lengths():
    net = _hand_net()
    res = stepped_drainage(net, [1000.0, 8000.0, 20000.0], surface_tension=G)
    np.testing.assert_array_equal(res.trapped, [0, 0, 0, 0, 1])
    c = stepped_curves(net, res, G)
    np.testing.assert_array_equal(c.menisci, [1, 3, 2])
    np.testing.assert_array_equal(c.menisci_percolating, [1, 1, 0])
    # volumes 1..5 (total 15): wetting = {1,2,3,4}, {3,4}, {4}
    np.testing.assert_allclose(c.wetting_saturation, [14 / 15, 9 / 15, 5 / 15], rtol=1e-14)
    np.testing.assert_allclose(c.connected_wetting_fraction, [1.0, 4 / 9, 0.0], rtol=1e-14)
    np.testing.assert_allclose(c.trapped_wetting_saturation, [0.0, 5 / 15, 5 / 15], rtol=1e-14)
    expect = [arc(2e-5, 1000.0), arc(1e-5, 8000.0) + 2 * arc(1.6e-5, 8000.0), 2 * np.pi * 1.6e-5 / 2]
    np.testing.assert_allclose(c.interfacial_length_m, expect, rtol=1e-12)


def test_hand_network_ip_traps_the_same_pore():
    # IP: t0 (7200) -> 1, t1 (3600) -> 2, then t3 (9000, lower index than t4) would invade 4, but 4 is already
    # cut off from the outlet by gas in 1 and 2: trapped; t2 (14400) -> 3.
    net = _hand_net()
    r = invasion_percolation(net, surface_tension=G)
    np.testing.assert_array_equal(r.order, [0, 1, 2, 3])
    np.testing.assert_array_equal(r.trapped, [0, 0, 0, 0, 1])
    np.testing.assert_allclose(r.pore_pressure[[1, 2, 3]], [7200, 7200, 14400], rtol=1e-12)
    c = ip_curves(net, r, n_samples=4, surface_tension=G)
    np.testing.assert_array_equal(c.menisci, [1, 2, 3, 2])
    np.testing.assert_array_equal(c.menisci_percolating, [1, 2, 1, 0])


def test_meniscus_geometry_limits():
    # 2D: at the entry pressure 2 gamma / w the arc is a half circle (pi w / 2); as P -> 0 it tends to the chord w.
    w = 3e-5
    assert np.isclose(meniscus_size(w, 2 * G / w, G, 2), np.pi * w / 2, rtol=1e-12)
    assert np.isclose(meniscus_size(w, 1e-3, G, 2), w, rtol=1e-9)
    # 3D: at entry 2 gamma / r the cap is a hemisphere (2 pi r^2); as P -> 0 it tends to the disc pi r^2.
    r = 2e-5
    assert np.isclose(meniscus_size(r, 2 * G / r, G, 3), 2 * np.pi * r * r, rtol=1e-12)
    assert np.isclose(meniscus_size(r, 1e-3, G, 3), np.pi * r * r, rtol=1e-9)


def test_infinite_acting_flattens_both_ends():
    # Conventional: gas enters the inlet face at any pressure (Sw < 1 at the first step) and the wetting phase
    # by the outlet face keeps draining long after the bulk has drained.  Infinite-acting (periodic, access and
    # trapping by wrapping): Sw = 1 exactly until the gas percolates, and no change after the wetting phase
    # stops percolating.  Same throats (the conventional network is the periodic one cut along x).
    per = lattice_network((14, 14, 14), seed=2, periodic=True)
    con = per.conventional()
    pc = per.entry_pressure()
    P = np.logspace(np.log10(0.5 * pc.min()), np.log10(2 * pc.max()), 60)
    ri = stepped_drainage(per, P, trapping_mode="continuous")
    rc = stepped_drainage(con, P, trapping_mode="continuous")
    si, sc = ri.wetting_saturation, rc.wetting_saturation
    eps = 1e-12                                                 # round-off of the volume sums
    assert sc[0] < 1.0 - 0.01 and abs(si[0] - 1.0) < eps
    first_i = np.argmax(si < 1.0 - eps)
    assert first_i > 0 and np.all(abs(si[:first_i] - 1.0) < eps) and np.all(sc[:first_i] < 1.0 - 0.01)
    last_i = np.flatnonzero(abs(np.diff(si)) > eps)[-1] + 1     # after this step nothing changes
    last_c = np.flatnonzero(abs(np.diff(sc)) > eps)[-1] + 1
    assert last_i < last_c


def test_hand_counted_caps_in_3d():
    # The hand network read as 3D tubes (throat_size = radius, entry 2 gamma / r: the same entry pressures,
    # hence the same states); menisci are spherical caps of radius R = 2 gamma / P on a circle of radius r:
    # area 2 pi R^2 (1 - sqrt(1 - (r/R)^2)), a hemisphere 2 pi r^2 once R < r (20000 Pa: R = 7.2e-6 < 1.6e-5).
    net = _hand_net()
    net.dim = 3
    net.pore_coords = np.zeros((5, 3))
    res = stepped_drainage(net, [1000.0, 8000.0, 20000.0], surface_tension=G)
    c = stepped_curves(net, res, G)

    def cap(r, P):
        R = max(2 * G / P, r)
        return 2 * np.pi * R * R * (1 - np.sqrt(1 - (r / R) ** 2))

    expect = [cap(2e-5, 1000.0), cap(1e-5, 8000.0) + 2 * cap(1.6e-5, 8000.0), 2 * 2 * np.pi * 1.6e-5 ** 2]
    np.testing.assert_allclose(c.interfacial_length_m, expect, rtol=1e-12)
    np.testing.assert_array_equal(c.menisci, [1, 3, 2])


def test_hand_counted_throat_ticks():
    # 0(inlet) -t0(1 Pa)- 1, 0 -t1(2 Pa)- 2, 1 -t2(4 Pa)- 2, 2 -t3(6 Pa)- 3(outlet).  IP: t0 -> pore 1 (tick 1),
    # t1 -> pore 2 (tick 2; t2 now joins two gas pores and leaves the queue), t3 -> pore 3 (tick 3, Pc = 6).
    # t2 fills at the first tick with both pores gas (2) and Pc >= 4 Pa: tick 3.
    conns = np.array([[0, 1], [0, 2], [1, 2], [2, 3]])
    net = Network(pore_coords=np.zeros((4, 2)), pore_volume=np.ones(4), throat_conns=conns,
                  throat_size=np.ones(4), throat_length=np.ones(4), inlet=np.array([1, 0, 0, 0], bool),
                  outlet=np.array([0, 0, 0, 1], bool)).validate()
    r = invasion_percolation(net, entry_pressure=np.array([1.0, 2.0, 4.0, 6.0]))
    np.testing.assert_array_equal(r.pore_seq, [0, 1, 2, 3])
    np.testing.assert_array_equal(r.throat_seq, [1, 2, 3, 3])
    np.testing.assert_array_equal(r.pore_pressure, [0.0, 1.0, 2.0, 6.0])
    # the hand network of the module docstring: t3, t4 touch the trapped pore 4 and never fill; pore 4 takes
    # tick 3 in the run without trapping, so pore 3 is invaded (through t2) at tick 4
    r = invasion_percolation(_hand_net(), surface_tension=G)
    np.testing.assert_array_equal(r.throat_seq, [1, 2, 4, -1, -1])
