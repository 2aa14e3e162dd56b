"""Network container, lattice generator and input checks."""
import numpy as np
import pytest

from grainscale.drainage.invasion import invasion_percolation
from grainscale.drainage.lattice import lattice_network
from grainscale.drainage.stepped import stepped_drainage


def test_lattice_counts_and_faces():
    # A conventional nx x ny lattice has (nx-1) ny + nx (ny-1) throats; a periodic one d * N.
    net = lattice_network((5, 4), seed=0)
    assert net.n_pores == 20 and net.n_throats == 4 * 4 + 5 * 3
    assert net.inlet.sum() == 4 and net.outlet.sum() == 4 and net.throat_shift is None
    per = lattice_network((5, 4, 3), seed=0, periodic=True)
    assert per.n_throats == 3 * 60 and per.throat_shift.shape == (180, 3)
    # every pore has 2 d neighbours in a periodic lattice
    deg = np.bincount(per.throat_conns.ravel(), minlength=per.n_pores)
    assert np.all(deg == 6)
    # shifts: exactly the throats leaving the last layer of each axis, +1 along it
    assert np.all(np.abs(per.throat_shift).sum(axis=1) <= 1)
    assert (per.throat_shift != 0).sum() == 4 * 3 + 5 * 3 + 5 * 4


def test_seeded_and_not_mutated():
    a = lattice_network((6, 6, 6), seed=3, periodic=True)
    b = lattice_network((6, 6, 6), seed=3, periodic=True)
    np.testing.assert_array_equal(a.throat_size, b.throat_size)
    vol = a.pore_volume.copy()
    size = a.throat_size.copy()
    stepped_drainage(a, 10)
    inlet = np.zeros(a.n_pores, bool)
    inlet[0] = True
    invasion_percolation(a, inlet=inlet)
    # OpenPNM's pc_curve normalises pore volumes in place: ours leaves the network untouched
    np.testing.assert_array_equal(a.pore_volume, vol)
    np.testing.assert_array_equal(a.throat_size, size)


def test_entry_pressure_young_laplace():
    # 2 gamma cos(theta) / w: w = 1e-5 m, gamma = 0.072 N/m, theta = 60 deg -> 7200 Pa
    net = lattice_network((3, 3), seed=0)
    net.throat_size[:] = 1e-5
    np.testing.assert_allclose(net.entry_pressure(0.072, 60.0), 7200.0, rtol=1e-12)
    with pytest.raises(ValueError, match="contact_angle_deg"):
        net.entry_pressure(0.072, 95.0)
    with pytest.raises(ValueError, match="surface_tension"):
        net.entry_pressure(-1.0)


def test_conventional_cut_of_a_periodic_network():
    # Cutting along x removes the ny * nz boundary throats; inlet/outlet = the two faces x = 0 and x = max.
    per = lattice_network((5, 4, 3), seed=1, periodic=True)
    con = per.conventional(axis=0)
    assert con.n_throats == per.n_throats - 12
    x = np.round(con.pore_coords[:, 0] / 1e-4 - 0.5).astype(int)
    np.testing.assert_array_equal(con.inlet, x == 0)
    np.testing.assert_array_equal(con.outlet, x == 4)
    assert con.throat_shift is not None and np.all(con.throat_shift[:, 0] == 0)


def test_bad_input_names_the_parameter():
    net = lattice_network((4, 4), seed=0)
    with pytest.raises(ValueError, match="trapping"):
        invasion_percolation(net, trapping="sideways")
    with pytest.raises(ValueError, match="periodic"):
        stepped_drainage(net, 5, trapping="wrap")
    with pytest.raises(ValueError, match="pressures"):
        stepped_drainage(net, [3.0, 2.0])
    with pytest.raises(ValueError, match="initial"):
        stepped_drainage(net, 5, initial=np.full(net.n_pores, 3))
    with pytest.raises(ValueError, match="shape"):
        lattice_network((4,), seed=0)
    per = lattice_network((4, 4), seed=0, periodic=True)
    with pytest.raises(ValueError, match="inlet"):
        invasion_percolation(per)
