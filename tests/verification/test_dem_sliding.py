"""A block sliding on a plane at the friction angle (Coulomb: stick for tan(theta) < mu, slide with
a = g (sin theta - mu cos theta) above).

The "block" is a disk whose rotation is locked (huge moment of inertia) resting on a fixed disk so large
(R = 1e4 r) that its surface is flat over the sliding distance; gravity is tilted by theta instead of the
plane.
"""
import math

import numpy as np
import pytest

from grainscale.contacts import ContactModel
from grainscale.simulation import Simulation
from grainscale.state import Grains

MU = 0.4


def _run(theta, T=0.05):
    r = 1e-3
    R = 10.0
    g = Grains.create([[0.0, -R], [0.0, r - 2e-7]], [R, r])
    g.fixed[0] = True
    g.mass[0] = 1e9
    g.inertia[0] = 1e9
    g.inertia[1] = 1e30
    gv = 9.81 * np.array([math.sin(theta), -math.cos(theta)])
    sim = Simulation(g, None, ContactModel(kn=1e5, ks_ratio=1.0, friction=MU), gravity=gv,
                     dt=0.1 * math.sqrt(g.mass[1] / 1e5))
    # settle normal contact first (gravity along the normal only, no tangential load)
    x0 = g.pos[1, 0]
    n = int(T / sim.dt)
    sim.step(n)
    return g.pos[1, 0] - x0, sim.time, g.vel[1, 0]


def test_sticks_below_friction_angle():
    ang = math.atan(MU)
    dx, t, v = _run(0.95 * ang)
    # sticking: only the elastic shear displacement F_s/k_s = m g sin(theta)/k_s (~1e-8 m) remains
    m = 2650 * math.pi * 1e-6
    assert abs(dx) < 5 * m * 9.81 / 1e5


def test_slides_above_friction_angle_with_coulomb_acceleration():
    ang = math.atan(MU)
    th = 1.3 * ang
    dx, t, v = _run(th)
    a = 9.81 * (math.sin(th) - MU * math.cos(th))
    # v = a t once sliding; the initial elastic loading of the shear spring lasts ~ pi sqrt(m/ks) << t
    assert v == pytest.approx(a * t, rel=0.02)
