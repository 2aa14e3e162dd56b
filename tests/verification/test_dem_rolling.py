"""Rolling resistance: a disk rolling on a flat surface decelerates at the rate set by the rolling-moment cap.

Disk of radius r, mass m, I = m r^2/2, rolling without slip on a fixed disk of radius R = 1e4 r (flat):
the rolling moment at its cap M = mu_r rbar F_n (rbar = r R/(r + R) ~ r, F_n = m g) gives
(m + I/r^2) a = M / r  ->  a = mu_r g (rbar / r) / 1.5.  Without rolling resistance the disk keeps its speed.
"""
import math

import pytest

from grainscale.contacts import ContactModel
from grainscale.simulation import Simulation
from grainscale.state import Grains


def _roll(mu_r, T=0.05):
    r, R = 1e-3, 10.0
    m_over = 2650 * math.pi * r * r
    g = Grains.create([[0.0, -R], [0.0, r - m_over * 9.81 / 1e5]], [R, r])
    g.fixed[0] = True
    v0 = 0.05
    g.vel[1, 0] = v0
    g.omega[1] = -v0 / r
    model = ContactModel(kn=1e5, ks_ratio=1.0, friction=0.8, rolling_friction=mu_r)
    sim = Simulation(g, None, model, gravity=(0.0, -9.81), dt=0.05 * math.sqrt(g.mass[1] / 1e5))
    sim.step(int(T / sim.dt))
    return v0, g.vel[1, 0], sim.time, r * R / (r + R)


def test_free_rolling_keeps_speed():
    v0, v, t, _ = _roll(0.0)
    # no rolling resistance, no slip: the speed is conserved (elastic oscillations of the contact springs
    # only: 1 %)
    assert v == pytest.approx(v0, rel=0.01)


def test_rolling_resistance_decelerates_at_the_cap():
    mu_r = 0.05
    v0, v, t, rbar = _roll(mu_r)
    a = mu_r * 9.81 * (rbar / 1e-3) / 1.5
    assert v0 - a * t > 0            # still rolling at the end
    # deceleration from the cap; the spring phase before the cap is reached (~ms) and the contact springs'
    # oscillation make it approximate: 10 %
    assert (v0 - v) / t == pytest.approx(a, rel=0.1)
