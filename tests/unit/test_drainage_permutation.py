"""Results do not depend on pore or throat numbering, nor on throat orientation.

Relabel pores with a random permutation, shuffle throats and flip half of them (swapping their two pores and
negating the periodic shift): IP order, trapped sets, access/disconnection pressures and all curves must map
exactly.  (Entry pressures are continuous random values, so IP's tie-break by throat index never acts.)
"""
import numpy as np
import pytest

from grainscale.drainage.curves import ip_curves, stepped_curves
from grainscale.drainage.invasion import invasion_percolation
from grainscale.drainage.lattice import lattice_network
from grainscale.drainage.network import Network
from grainscale.drainage.stepped import stepped_drainage


def permute(net, seed):
    rng = np.random.default_rng(seed)
    p = rng.permutation(net.n_pores)            # new index of old pore i is inv[i]
    inv = np.empty_like(p)
    inv[p] = np.arange(p.size)
    q = rng.permutation(net.n_throats)
    conns = inv[net.throat_conns[q]]
    flip = rng.random(net.n_throats) < 0.5
    conns[flip] = conns[flip][:, ::-1]
    shift = None
    if net.throat_shift is not None:
        shift = net.throat_shift[q].copy()
        shift[flip] *= -1
    new = Network(pore_coords=net.pore_coords[p], pore_volume=net.pore_volume[p], throat_conns=conns,
                  throat_size=net.throat_size[q], throat_length=net.throat_length[q], inlet=net.inlet[p],
                  outlet=net.outlet[p], throat_shift=shift, cell=net.cell, dim=net.dim).validate()
    return new, p, inv


@pytest.mark.parametrize("shape,per", [((15, 12), False), ((7, 6, 5), False), ((8, 7, 6), True), ((12, 10), True)])
def test_numbering_does_not_matter(shape, per):
    net = lattice_network(shape, seed=4, periodic=per)
    new, p, inv = permute(net, 9)
    inlet = net.inlet.copy()
    if per:
        inlet[3] = True
    a = invasion_percolation(net, inlet=inlet)
    b = invasion_percolation(new, inlet=inlet[p])
    # sequence numbers map exactly (inlet pores share sequence 0, so compare numbers rather than the order)
    np.testing.assert_array_equal(a.pore_seq[p], b.pore_seq)
    np.testing.assert_array_equal(a.pore_seq_untrapped[p], b.pore_seq_untrapped)
    np.testing.assert_array_equal(a.trapped[p], b.trapped)
    ca, cb = ip_curves(net, a, 30), ip_curves(new, b, 30)
    for k, v in ca.as_dict().items():
        np.testing.assert_allclose(getattr(cb, k), v, rtol=1e-12, atol=1e-12, err_msg=k)
    for mode in ("step", "continuous"):
        sa = stepped_drainage(net, 40, trapping_mode=mode)
        sb = stepped_drainage(new, 40, trapping_mode=mode)
        np.testing.assert_array_equal(sa.access_pressure[p], sb.access_pressure)
        np.testing.assert_array_equal(sa.disconnect_pressure[p], sb.disconnect_pressure)
        np.testing.assert_array_equal(sa.trapped[p], sb.trapped)
        ca, cb = stepped_curves(net, sa), stepped_curves(new, sb)
        for k, v in ca.as_dict().items():
            np.testing.assert_allclose(getattr(cb, k), v, rtol=1e-12, atol=1e-12, err_msg=k)
