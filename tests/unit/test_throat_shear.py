"""Viscous shear of the throats (grainscale.fluid_forces.pressure_forces with ``vwall``): with the chord rule it
makes the fluid's forces on grains and walls sum to zero for any pressure field, so a pressure gradient pushes
the skeleton with the whole seepage force."""
import numpy as np
import pytest

from grainscale.fluid_forces import pressure_forces
from grainscale.pore_geometry import PoreGeometry
from grainscale.pore_network import build_network, rsa_disks

R = 1e-4


def _network(seed, overlap=0.0, periodic=False):
    box = np.array([0, 30 * R, 0, 60 * R])
    pos, rad = rsa_disks(220, box, R, seed=seed, overlap=overlap)
    if periodic:
        h = np.diag([box[1], box[3]])
        net = build_network(pos, rad, cell=h, spatial_sort=True)
        geo = PoreGeometry(net, rad, w0=1e-7, v_floor=0.0)
        geo.update_positions(pos, h=h, image=np.zeros((len(rad), 2), np.int64))
    else:
        net = build_network(pos, rad, walls=box, spatial_sort=True)
        geo = PoreGeometry(net, rad, w0=1e-7, v_floor=0.0)
        geo.update_positions(pos, wallpos=box)
    geo.update_areas()
    return box, pos, rad, net, geo


def _forces(net, geo, n_grains, p, shear=True):
    F = np.zeros((n_grains, 2))
    WF = np.zeros((4, 2))
    pressure_forces(net.tris, net.tshift, geo.vpos, geo.vrad, net.vgrain, geo.h, net.edge_wall, p, F, WF, False,
                    net.vwall if shear else None)
    return F, WF


@pytest.mark.parametrize("seed,overlap", [(1, 0.0), (2, 0.04)])
def test_fluid_forces_sum_to_zero_in_a_pressure_gradient(seed, overlap):
    # p = G y (pore centroids): the chords and the fluid segments close every pore's contour, so the fluid at
    # rest carries no net force: the forces on grains and walls cancel exactly (Newton's third law for the
    # fluid); 1e-12 relative to the seepage force G H W allows for the rounding of ~1e3 terms.  The grains then
    # take the whole seepage force between the walls' pores: the base's sum p l minus the top's.
    box, pos, rad, net, geo = _network(seed, overlap)
    G = 1e7                                               # Pa/m
    p = G * geo.centroids()[:, 1]
    F, WF = _forces(net, geo, len(rad), p)
    W, H = box[1] - box[0], box[3] - box[2]
    scale = G * H * W
    assert np.abs(F.sum(axis=0) + WF.sum(axis=0)).max() <= 1e-12 * scale
    # the chord rule alone loses the pressure drop across the gaps (the throats' share of the cross-section):
    # its forces leave a net force of several % of G H W in this loose packing (packing fraction ~0.4)
    F0, WF0 = _forces(net, geo, len(rad), p, shear=False)
    assert abs(F0[:, 1].sum() + WF0[:, 1].sum()) > 0.01 * scale


def test_uniform_pressure_throat_shear_is_zero():
    # a uniform pressure has no drop across any throat: with or without the shear every grain and wall gets
    # the same force to rounding, 1e-12 relative to p r (the uniform-pressure bar: zero net force to rounding)
    box, pos, rad, net, geo = _network(3)
    p = np.full(net.n_pores, 4e5)
    F, WF = _forces(net, geo, len(rad), p)
    F0, WF0 = _forces(net, geo, len(rad), p, shear=False)
    assert np.abs(F - F0).max() <= 1e-12 * 4e5 * R
    assert np.abs(WF - WF0).max() <= 1e-12 * 4e5 * (box[3] - box[2])


def test_periodic_any_pressure_field_puts_no_net_force_on_the_grains():
    # periodic cell: no walls, so for any pore pressures (random here) the grains' forces sum to zero, each
    # throat's two sides cancelling; 1e-12 of the largest single push p r (rounding)
    box, pos, rad, net, geo = _network(4, periodic=True)
    rng = np.random.default_rng(0)
    p = 1e5 * rng.random(net.n_pores)
    F, _ = _forces(net, geo, len(rad), p)
    assert np.abs(F.sum(axis=0)).max() <= 1e-12 * 1e5 * R
    # without the shear the sum is the unbalanced pressure drops across the gaps: far from zero
    F0, _ = _forces(net, geo, len(rad), p, shear=False)
    assert np.abs(F0.sum(axis=0)).max() > 1e-3 * 1e5 * R
