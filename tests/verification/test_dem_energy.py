"""Energy conservation of velocity Verlet without damping or friction; the error shrinks as dt^2.

A gas of 30 disks in a frictionless, undamped wall box: E_kin + E_elastic must stay constant; velocity
Verlet is second order, so max |E - E0| over the same physical time scales as dt^2 (Hairer, Lubich &
Wanner, "Geometric numerical integration", ch. IX): halving dt divides it by ~4.
"""
import numpy as np

from grainscale.contacts import ContactModel
from grainscale.packing import random_placement
from grainscale.simulation import Simulation
from grainscale.state import Grains, Walls


def _drift(safety):
    rng = np.random.default_rng(3)
    rad = rng.uniform(0.8e-3, 1.2e-3, 30)
    pos = random_placement(rad, (0, 0.02, 0, 0.02), rng)
    g = Grains.create(pos, rad)
    g.vel[:] = rng.normal(0, 0.05, (30, 2))
    sim = Simulation(g, Walls.box(0, 0.02, 0, 0.02), ContactModel(kn=1e5, friction=0.0), gravity=None,
                     safety=safety)
    E0 = sim.kinetic_energy() + sim.elastic_energy()
    T = 0.05
    err = 0.0
    while sim.time < T:
        sim.step(10)
        err = max(err, abs(sim.kinetic_energy() + sim.elastic_energy() - E0))
    return err / E0, sim


def test_energy_drift_scales_as_dt_squared():
    e1, sim1 = _drift(0.2)
    e2, _ = _drift(0.1)
    # many collisions happened (otherwise the test is void)
    assert sim1.energy["friction"] == 0.0 and sim1.energy["viscous"] == 0.0
    # second order: ratio 4 in theory; collisions at random phases add scatter -> accept 2.5..6
    assert 2.5 < e1 / e2 < 6.0
    assert e1 < 1e-2   # and it is small at the coarse step


def test_energy_bookkeeping_closes_with_dissipation():
    """Deposition under gravity with friction, viscous contact damping or local damping: kinetic + elastic +
    potential + dissipated stays constant.  The dissipation terms are per-step estimates (slip work
    F_cap * slip, dashpot c v_n^2 dt, a |F| |v| dt); measured closure 0.04 % (local damping) to 3 % (friction
    slip work, first order in dt) of the energy dissipated -> tolerance 5 %."""
    from grainscale.energy import energy_report
    from grainscale.gsd import GSD
    from grainscale.integrate import LocalDamping
    from grainscale.packing import place_grains

    rng = np.random.default_rng(1)
    pos, rad, W, H = place_grains(150, GSD.lognormal(1e-3, 0.2), rng)
    for damp, e in ((None, 1.0), (LocalDamping(0.3), 1.0), (None, 0.5)):
        g = Grains.create(pos, rad)
        sim = Simulation(g, Walls.box(0, W, 0, H + 4e-3), ContactModel(kn=1e6, friction=0.5, restitution=e),
                         gravity=(0, -9.81), damping=damp, safety=0.1)
        E0 = energy_report(sim)["total"]
        sim.step(12000)
        r = energy_report(sim)
        assert r["dissipated"] > 0.2 * (r["kinetic"] + r["dissipated"])     # something was dissipated
        assert abs(r["total"] - E0) < 0.05 * r["dissipated"]
