"""Love-Weber average stress equals the wall stress in a static packing (within 1 %).

The identity sum_p sum_c (x_c - x_p) f_c = sum_walls x_c f_c holds exactly when every grain is in
equilibrium, so the agreement is limited by the unbalanced force left after settling (here < 1e-4).
"""
import numpy as np

from grainscale.contacts import ContactModel
from grainscale.gsd import GSD
from grainscale.integrate import LocalDamping
from grainscale.packing import compact, place_grains
from grainscale.simulation import Simulation
from grainscale.state import Grains, Walls
from grainscale.stress import love_weber, wall_stress


def test_love_weber_matches_walls():
    rng = np.random.default_rng(0)
    pos, rad, W, H = place_grains(150, GSD.lognormal(1e-3, 0.2), rng)
    wl = Walls.box(0, W, 0, H)
    wl.max_speed = 0.05
    sim = Simulation(Grains.create(pos, rad), wl, ContactModel(kn=1e7, friction=0.5), gravity=None,
                     damping=LocalDamping(0.7))
    compact(sim, 1e5, mode="isotropic", tol=0.005, ratio_tol=1e-4)
    lw = love_weber(sim)
    ws = wall_stress(sim.boundary)
    assert sim.unbalanced_force_ratio() < 1e-3
    for k in range(2):
        assert abs(lw[k, k] - ws[k, k]) < 0.01 * ws[k, k]
    # and the servo reached its target (0.5 % tolerance of compact())
    assert abs(ws[0, 0] - 1e5) < 1e3 and abs(ws[1, 1] - 1e5) < 1e3
