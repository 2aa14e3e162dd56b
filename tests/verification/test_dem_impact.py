"""Two-disk normal impact against the linear spring-dashpot closed form (Cundall & Strack 1979; any DEM text).

Linear spring k_n with dashpot c_n = 2 beta sqrt(m* k_n): contact duration
t_c = pi / sqrt(k_n/m* (1 - beta^2)) and restitution e = exp(-beta pi / sqrt(1 - beta^2)); beta from e by
beta = -ln e / sqrt(pi^2 + ln^2 e), so the model must return the e it was given.
"""
import math

import pytest

from grainscale.contacts import ContactModel
from grainscale.simulation import Simulation
from grainscale.state import Grains


def _impact(e, safety=0.01):
    r = 1e-3
    g = Grains.create([[0.0, 0.0], [2.0 * r + 1e-5, 0.0]], [r, r])
    v0 = 0.1
    g.vel[0, 0] = v0
    g.vel[1, 0] = -v0
    model = ContactModel(kn=1e6, restitution=e, friction=0.5)
    sim = Simulation(g, None, model, gravity=None, safety=safety)
    t_start = t_end = None
    for _ in range(200000):
        sim.step()
        if sim.n_contacts and t_start is None:
            t_start = sim.time
        if t_start is not None and not sim.n_contacts:
            t_end = sim.time
            break
    mstar = g.mass[0] / 2
    b = model.beta
    tc = math.pi / math.sqrt(model.kn / mstar * (1 - b * b))
    e_meas = (g.vel[1, 0] - g.vel[0, 0]) / (2 * v0)
    return t_end - t_start, tc, e_meas, sim.dt


@pytest.mark.parametrize("e", [1.0, 0.5])
def test_contact_duration_and_restitution(e):
    dur, tc, e_meas, dt = _impact(e)
    # contact start and end are resolved to one step each: duration within 2 dt (dt = 0.01 of the critical
    # step, ~1/300 of t_c) -> ~0.7 %; restitution within 1 % (velocity-Verlet error O(dt/t_c)).
    assert abs(dur - tc) <= 2 * dt + 1e-12
    assert e_meas == pytest.approx(e, rel=1e-2)


def test_undamped_duration_is_pi_sqrt_mstar_over_kn():
    dur, tc, e_meas, dt = _impact(1.0)
    r = 1e-3
    m = 2650 * math.pi * r * r
    # closed form of a linear spring: pi sqrt(m*/kn), m* = m/2; same 2 dt resolution as above
    assert abs(dur - math.pi * math.sqrt(m / 2 / 1e6)) <= 2 * dt
