"""Hard cases of the DEM: very stiff contacts, a 10:1 size ratio, initial overlaps, a grain leaving the
domain, a run that blows up.  Each either runs stably or stops with an InstabilityError that names the
grain, the overlap ratio and dt against the critical step; no NaN is ever left unreported.
"""
import math

import numpy as np
import pytest

from grainscale.contacts import ContactModel
from grainscale.errors import InstabilityError
from grainscale.integrate import LocalDamping
from grainscale.neighbours import brute_force_pairs, build_pairs
from grainscale.packing import random_placement
from grainscale.simulation import Simulation
from grainscale.state import Grains, Walls


def _gas(n=60, kn=1e7, ratio=1.0, seed=0, box=0.03):
    rng = np.random.default_rng(seed)
    rad = np.where(rng.random(n) < 0.1, 1e-3 * ratio, 1e-3) if ratio != 1 else np.full(n, 1e-3)
    pos = random_placement(np.sort(rad)[::-1], (0, box, 0, box), rng)
    return Grains.create(pos, np.sort(rad)[::-1])


def test_very_stiff_contacts_run_stably():
    g = _gas(kn=1e10)
    sim = Simulation(g, Walls.box(0, 0.03, 0, 0.03), ContactModel(kn=1e10), damping=LocalDamping(0.7))
    # dt follows the stiff contact: sqrt(m/kn) * 0.15 (m = 8.3e-3 kg/m -> ~1.4e-7 s)
    assert sim.dt == pytest.approx(0.15 * math.sqrt(g.mass.min() / 1e10) * 1.0, rel=1e-9)
    sim.step(3000)
    assert np.isfinite(g.pos).all() and np.isfinite(g.vel).all()
    assert sim.critical_dt() > sim.dt


def test_size_ratio_10_neighbours_and_run():
    rng = np.random.default_rng(1)
    big = np.full(5, 5e-3)
    small = np.full(300, 0.5e-3)
    rad = np.concatenate([big, small])
    pos = random_placement(rad, (0, 0.05, 0, 0.05), rng)
    a, b = build_pairs(pos, rad, 2e-4)
    a0, b0 = brute_force_pairs(pos, rad, 2e-4)
    # the cell grid follows the median (small) diameter, yet finds every pair found by brute force
    assert set(zip(a.tolist(), b.tolist())) == set(zip(a0.tolist(), b0.tolist()))
    g = Grains.create(pos, rad)
    sim = Simulation(g, Walls.box(0, 0.05, 0, 0.05), ContactModel(kn=1e6), damping=LocalDamping(0.7))
    sim.step(2000)
    assert np.isfinite(g.pos).all()
    # still no missed contact after motion: every touching pair is in the Verlet list
    a0, b0 = brute_force_pairs(g.pos, g.radius, 0.0)
    listed = set(zip(sim.a.tolist(), sim.b.tolist()))
    assert set(zip(a0.tolist(), b0.tolist())) <= listed


def test_initially_overlapping_grains_push_apart():
    # 20 % overlap of every neighbour in a line: large stored energy, must be released without blowing up
    r = 1e-3
    pos = np.column_stack([np.arange(10) * 1.6 * r + 0.01, np.full(10, 0.01)])
    g = Grains.create(pos, np.full(10, r))
    sim = Simulation(g, Walls.box(0, 0.05, 0, 0.02), ContactModel(kn=1e6), gravity=None,
                     damping=LocalDamping(0.7))
    sim.step(5000)
    assert np.isfinite(g.pos).all()
    gaps = np.diff(g.pos[:, 0]) - 2 * r
    assert gaps.min() > -1e-3 * r      # overlaps relaxed (local damping brings them to rest)


def test_grain_leaving_open_domain_is_fine():
    g = _gas(n=20)
    g.vel[0] = [20.0, 0.0]      # flies away (0.27 mm per step < r/2): the cell grid must not explode in size
    sim = Simulation(g, None, ContactModel(kn=1e6), gravity=None)
    sim.step(4000)
    assert np.isfinite(g.pos).all()
    assert g.pos[0, 0] > 0.5
    assert sim.n_rebuilds > 1


def test_grain_outside_walls_is_diagnosed():
    g = _gas(n=20)
    g.pos[3] = [1.0, 1.0]
    with pytest.raises(InstabilityError) as ei:
        Simulation(g, Walls.box(0, 0.03, 0, 0.03), ContactModel(kn=1e6))
    assert ei.value.diagnosis["grain"] == 3 and "left the box" in str(ei.value)


def test_blow_up_is_diagnosed_and_checkpoint_is_good():
    g = _gas(n=60)
    sim = Simulation(g, Walls.box(0, 0.03, 0, 0.03), ContactModel(kn=1e6), gravity=(0, -9.81),
                     damping=LocalDamping(0.7))
    sim.step(100)
    good = sim.state_dict()
    sim.dt = 20 * sim.dt_crit      # far beyond the critical step: must blow up
    with pytest.raises(InstabilityError) as ei:
        sim.step(5000)
    d = ei.value.diagnosis
    assert d["dt_over_dt_crit"] == pytest.approx(20.0)
    assert 0 <= d["grain"] < g.n and "max_overlap_ratio" in d
    # the last good state is finite and resumes
    assert all(np.isfinite(v).all() for v in good.values() if isinstance(v, np.ndarray))
    sim.load_state_dict(good)
    sim.step(10)
    assert np.isfinite(g.pos).all()
