"""The parallel DEM kernels give the serial results.

Expectations and where they come from:

* Rolling resistance and contact bonds (``contacts.forces_parallel`` / ``forces_bonded_parallel``): the pair
  pass evaluates the same per-pair function ``contacts._pair`` as the serial kernels and stores each pair's
  force; the gather then adds, for every grain, its pairs' contributions in pair order starting from zero --
  the order in which the serial scatter adds them.  So from zeroed force arrays (no gravity) forces,
  torques, shear/rolling history and bond states are bit-identical, and so are whole runs that take the same
  (Python, step-by-step) path.  Only the reductions over chunks (dissipated energy) may differ, by rounding.
* Plain frictional model (``integrate.run_fused_parallel``, grain-block kernel): the pairs that straddle two
  grain blocks are added after the pairs inside the blocks, so the summation order of the forces on the
  grains next to a block boundary differs from the serial one: agreement to round-off only, which a dense
  packing amplifies over hundreds of steps (measured 2e-14-3e-14 of the domain size in positions, 1e-11 of
  the largest speed in velocities after 400 steps with 35-55 rebuilds; the tolerances below leave a factor
  30 in positions and 1e4 in velocities).
"""
import numba
import numpy as np
import pytest

from grainscale import contacts as C
from grainscale.contacts import ContactModel
from grainscale.integrate import LocalDamping
from grainscale.packing import lattice_packing
from grainscale.simulation import Simulation
from grainscale.state import Grains, PeriodicCell, Walls


def _dense(n=400, periodic=True):
    pos, rad, W, H = lattice_packing(n, 1e-3, 0.03, seed=2, compression=0.005)
    g = Grains.create(pos, rad)
    rng = np.random.default_rng(1)
    g.vel[:] = rng.normal(0, 2e-3, g.vel.shape)
    g.omega[:] = rng.normal(0, 2.0, g.n)
    bnd = PeriodicCell.rectangle(W, H) if periodic else Walls.box(0, W, 0, H + 1e-3)
    return g, bnd


class _NoOp:
    """An effect that does nothing: puts the serial run on the step-by-step Python path that the parallel
    rolling/bond kernels always take, so that both runs differ only in their contact kernels."""
    name = "noop"

    def setup(self, sim):
        pass

    def after_positions(self, sim, dt):
        pass

    def add_forces(self, sim):
        pass

    def state_dict(self):
        return {}

    def load_state_dict(self, d):
        pass


ROLL_BOND = ContactModel(kn=1e7, friction=0.5, rolling_friction=0.1, bond_normal_strength=100.0,
                         bond_shear_strength=100.0)


def test_rolling_and_bond_kernels_parallel_equal_serial():
    g, cell = _dense()
    sim = Simulation(g, cell, ROLL_BOND, gravity=None, damping=LocalDamping(0.1))
    nb0 = sim.bond_contacts(gap=1e-5)
    sim.step(20)
    # stretch the packing by 0.05 %: the bonds go into tension and some of them break in this evaluation
    g.pos *= 1.0005
    cell.h *= 1.0005
    per, h, hinv, L = sim._cellmats()
    from grainscale.neighbours import grain_csr
    off, ent = grain_csr(sim.a, sim.b, g.n)
    base = (g.pos, g.vel, g.omega, g.radius, g.mass, sim.a, sim.b)
    for bonded in (False, True):
        res = []
        for parallel in (False, True):
            f, t, hist, fn, st = np.zeros_like(g.force), np.zeros(g.n), sim.hist.copy(), np.zeros(len(sim.a)), \
                np.zeros(8)
            args = base + (hist, fn, sim._par, per, h, hinv, L, sim.dt, f, t, st, True)
            if bonded and parallel:
                C.forces_bonded_parallel(*args, sim._bcol, np.zeros((len(sim.a), 4)), off, ent, 8)
            elif bonded:
                C.forces_bonded_serial(*args, sim._bcol)
            elif parallel:
                # forces_parallel is the rolling kernel without bonds: give it the bond-free columns only
                C.forces_parallel(*(base + (hist[:, :2].copy(), fn, sim._par, per, h, hinv, L, sim.dt, f, t, st,
                                            True)), np.zeros((len(sim.a), 4)), off, ent, 8)
            else:
                C.forces_serial(*(base + (hist[:, :2].copy(), fn, sim._par, per, h, hinv, L, sim.dt, f, t, st,
                                          True)))
            res.append((f, t, hist, fn, st))
        (f1, t1, h1, n1, s1), (f2, t2, h2, n2, s2) = res
        assert np.abs(f1).max() > 0 and np.abs(t1).max() > 0
        for x, y in ((f1, f2), (t1, t2), (h1, h2), (n1, n2)):
            assert np.array_equal(x, y)
        assert s1[4] == s2[4] and s1[6] == s2[6]            # touching contacts, bonds broken: counts
        np.testing.assert_allclose(s2[[0, 1, 5]], s1[[0, 1, 5]], rtol=1e-12)   # sums over chunks: rounding
        if bonded:
            # the check can fail: some, not all, bonds broke in this evaluation
            assert 0 < s1[6] < nb0


def test_rolling_bonded_run_parallel_equals_serial():
    out = []
    for parallel in (False, True):
        g, cell = _dense()
        sim = Simulation(g, cell, ROLL_BOND, gravity=None, damping=LocalDamping(0.1), parallel=parallel,
                         effects=[_NoOp()])
        nb0 = sim.bond_contacts(gap=1e-5)
        cell.hdot[0, 0] = 0.02 * cell.h[0, 0] / (300 * sim.dt)     # 2 % extension over the run
        sim.step(300)
        out.append((g.pos.copy(), g.vel.copy(), g.omega.copy(), sim.hist.copy(), sim.n_bonds, sim.n_rebuilds,
                    sim.energy["friction"]))
    (p1, v1, w1, h1, nb1, r1, e1), (p2, v2, w2, h2, nb2, r2, e2) = out
    assert r1 == r2 >= 2                    # the pair list was rebuilt during the run
    assert 0 < nb1 < nb0                    # bonds broke, not all
    for x, y in ((p1, p2), (v1, v2), (w1, w2), (h1, h2)):
        assert np.array_equal(x, y)
    assert nb1 == nb2
    assert e2 == pytest.approx(e1, rel=1e-12)


@pytest.mark.parametrize("periodic", [True, False])
def test_fused_block_path_parallel_equals_serial(periodic):
    out = []
    for parallel in (False, True):
        g, bnd = _dense(periodic=periodic)
        if not periodic:
            bnd.set_stress_control(3, 2e4)
        sim = Simulation(g, bnd, ContactModel(kn=1e7, friction=0.5, restitution=0.8), damping=LocalDamping(0.1),
                         gravity=None if periodic else (0.0, -9.81), parallel=parallel)
        if periodic:
            bnd.hdot[0, 1] = 0.2 * bnd.h[1, 1] / (400 * sim.dt)       # 20 % simple shear: forces rebuilds
        sim.step(400)
        out.append((g.pos.copy(), g.vel.copy(), g.omega.copy(), sim.n_rebuilds, sim.n_contacts, dict(sim.energy)))
    (p1, v1, w1, r1, n1, e1), (p2, v2, w2, r2, n2, e2) = out
    assert r1 >= 2 and r2 >= 2            # rebuilt during the run (the first build counts 1)
    assert n1 == n2
    L = np.abs(p1).max()
    np.testing.assert_allclose(p2, p1, rtol=0, atol=1e-12 * L)
    np.testing.assert_allclose(v2, v1, rtol=0, atol=1e-7 * np.abs(v1).max())
    np.testing.assert_allclose(w2, w1, rtol=0, atol=1e-7 * np.abs(w1).max())
    for k in ("friction", "damping"):
        assert e2[k] == pytest.approx(e1[k], rel=1e-9)


def test_parallel_uses_one_grain_block_per_thread():
    # the block kernel's straddling pairs run serially; with one block per thread they are the pairs across
    # nthreads band boundaries of the lattice: a few per cent of all pairs for 2 threads
    g, cell = _dense(n=2000)
    sim = Simulation(g, cell, ContactModel(kn=1e7), gravity=None, parallel=True)
    nthr = numba.get_num_threads()
    assert sim._nblk == nthr
    assert sim._boff[-1] == len(sim.a)
    frac = (sim._boff[-1] - sim._boff[-2]) / len(sim.a)
    assert frac <= 0.05 * max(1, nthr - 1) + 1e-12
