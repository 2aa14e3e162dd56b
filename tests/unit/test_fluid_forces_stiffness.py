"""Fluid-coupling stiffness estimate (grainscale.fluid_forces.fluid_stiffness) used for the stable DEM step."""
import numpy as np

from grainscale.fluid_forces import fluid_stiffness, pressure_forces
from grainscale.pore_geometry import PoreGeometry
from grainscale.pore_network import build_network, rsa_disks

R = 1e-4
KF = 2.2e9


def test_stiffness_bounds_the_undrained_finite_difference():
    box = np.array([0, 20 * R, 0, 20 * R])
    pos, rad = rsa_disks(50, box, R, seed=5)
    net = build_network(pos, rad, walls=box)
    geo = PoreGeometry(net, rad, w0=1e-7, v_floor=0.0)
    geo.update_positions(pos, wallpos=box)
    geo.update_areas()
    geo.update_conductances(1e-3)
    k = np.zeros(len(rad))
    # dt = 0: undrained, k_i = sum_t |c_it|^2 Kf / V_t (the trace of the grain's 2x2 fluid stiffness)
    fluid_stiffness(net.tris, net.tshift, geo.vpos, geo.vrad, net.vgrain, geo.h, geo.area, net.th_tri, geo.cond,
                    KF, 0.0, k)
    V0 = geo.area.copy()
    g = int(np.argmin(np.abs(pos - box[[1, 3]] / 2).sum(axis=1)))     # an interior grain
    kdir = []
    for ang in np.linspace(0, np.pi, 7)[:-1]:
        u = 1e-9 * np.array([np.cos(ang), np.sin(ang)])
        x = pos.copy()
        x[g] += u
        geo.update_positions(x, wallpos=box)
        geo.update_areas()
        p = -KF * (geo.area - V0) / V0          # undrained linear response of each pore
        F = np.zeros((len(rad), 2))
        pressure_forces(net.tris, net.tshift, geo.vpos, geo.vrad, net.vgrain, geo.h, net.edge_wall, p, F,
                        np.zeros((4, 2)))
        kdir.append(-F[g] @ u / (u @ u))
    kdir = np.array(kdir)
    # the directional stiffnesses are positive (restoring) and bounded by the trace: lambda_max <= k <= 2 lambda_max
    # (5 % slack for the finite difference of 1e-5 r)
    assert np.all(kdir > 0)
    assert kdir.max() <= 1.05 * k[g] and k[g] <= 2.0 * 1.05 * kdir.max()
