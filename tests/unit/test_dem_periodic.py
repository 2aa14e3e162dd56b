"""Periodic deformable cell: stress control drives the Love-Weber stress to its target; a strain-controlled
simple shear keeps the cell area (Lees-Edwards-like) and mobilises shear stress."""
import numpy as np
import pytest

from grainscale.contacts import ContactModel
from grainscale.integrate import LocalDamping
from grainscale.packing import lattice_packing
from grainscale.simulation import Simulation
from grainscale.state import Grains, PeriodicCell
from grainscale.stress import love_weber


def _cell_sim(**cell_kw):
    pos, rad, W, H = lattice_packing(150, 1e-3, 0.1, seed=3, compression=-0.02)   # loose: small gaps
    cell = PeriodicCell.rectangle(W, H, **cell_kw)
    g = Grains.create(pos, rad)
    return Simulation(g, cell, ContactModel(kn=1e7, friction=0.3), gravity=None, damping=LocalDamping(0.7))


def test_stress_controlled_cell_reaches_target():
    sim = _cell_sim(target_stress=np.diag([1e5, 1e5]), stress_control=np.eye(2, dtype=bool), max_strain_rate=5.0)
    for _ in range(40):
        sim.step(250)
    s = love_weber(sim)
    # servo on each diagonal component: within 2 % of 100 kPa once the cell has stopped moving
    assert s[0, 0] == pytest.approx(1e5, rel=0.02) and s[1, 1] == pytest.approx(1e5, rel=0.02)
    assert abs(sim.boundary.hdot[0, 0]) / sim.boundary.h[0, 0] < 0.05


def test_simple_shear_keeps_area_and_builds_shear_stress():
    sim = _cell_sim()
    sim.boundary.h = sim.boundary.h * 0.97          # compress first so that contacts exist
    sim._rebuild()
    sim.step(500)
    A0 = sim.boundary.area
    H = sim.boundary.h[1, 1]
    sim.boundary.hdot[0, 1] = 0.5 * H                # shear rate 0.5 1/s
    sim.step(4000)
    assert sim.boundary.area == pytest.approx(A0, rel=1e-12)   # simple shear is isochoric for the cell
    s = love_weber(sim)
    assert s[0, 1] != 0.0 and np.isfinite(s).all()
    assert abs(s[0, 1]) > 0.01 * abs(s[1, 1])
