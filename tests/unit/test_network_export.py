"""Export of a packing's pore network to the drainage Network (grainscale.network_export)."""
import numpy as np
import pytest

from grainscale.pore_geometry import PoreGeometry
from grainscale.pore_network import build_network, rsa_disks

pytest.importorskip("grainscale.drainage.network")
from grainscale.network_export import to_drainage_network  # noqa: E402

R = 1e-4


def _geo(net, pos, rad, box=None, h=None):
    geo = PoreGeometry(net, rad, w0=1e-7, v_floor=0.0)
    geo.update_positions(pos, wallpos=box, h=h, image=None if h is None else np.zeros((len(rad), 2), np.int64))
    geo.update_areas()
    geo.update_conductances(1e-3)
    return geo


def test_walled_export_fields():
    box = np.array([0, 30 * R, 0, 20 * R])
    pos, rad = rsa_disks(80, box, R, seed=1)
    net = build_network(pos, rad, walls=box)
    geo = _geo(net, pos, rad, box)
    nw = to_drainage_network(net, geo, inlet="x_min", outlet="x_max")
    # volumes are the pore areas (sum = box - grains exactly, see test_network_geometry), apertures as sizes
    assert np.isclose(nw.pore_volume.sum(), box[1] * box[3] - np.pi * (rad ** 2).sum(), rtol=1e-12)
    assert np.array_equal(nw.throat_size, geo.aperture)
    assert nw.inlet.any() and nw.outlet.any() and nw.throat_shift is None


def test_periodic_export_shifts_join_image_centroids():
    box = np.array([0, 20 * R, 0, 20 * R])
    pos, rad = rsa_disks(50, box, R, seed=2)
    h = np.diag([20 * R, 20 * R])
    net = build_network(pos, rad, cell=h)
    geo = _geo(net, pos, rad, h=h)
    nw = to_drainage_network(net, geo, inlet=None, outlet=None)
    c = nw.pore_coords
    i, j = nw.throat_conns[:, 0], nw.throat_conns[:, 1]
    d = c[j] + nw.throat_shift @ h.T - c[i]
    # the image of pore j given by the shift is the neighbour: distance = throat length (rounding)
    assert np.allclose(np.linalg.norm(d, axis=1), nw.throat_length, rtol=1e-9, atol=1e-15)
    assert np.any(nw.throat_shift != 0)
