"""Unit tests of the DEM pieces: neighbour lists, history carry-over, kernel variants, structure, resume."""
import numpy as np
import pytest

from grainscale import contacts as C
from grainscale.contacts import ContactModel
from grainscale.errors import InstabilityError
from grainscale.integrate import LocalDamping
from grainscale.neighbours import brute_force_pairs, build_pairs
from grainscale.packing import lattice_packing, random_placement
from grainscale.simulation import Simulation
from grainscale.state import Grains, PeriodicCell, Walls


def _pairs_set(a, b):
    return set(zip(a.tolist(), b.tolist()))


def test_verlet_pairs_equal_brute_force_box_and_sheared_cell():
    rng = np.random.default_rng(0)
    rad = rng.uniform(0.5e-3, 2e-3, 200)
    pos = random_placement(np.sort(rad)[::-1], (0, 0.05, 0, 0.05), rng)
    rad = np.sort(rad)[::-1]
    a, b = build_pairs(pos, rad, 3e-4)
    assert _pairs_set(a, b) == _pairs_set(*brute_force_pairs(pos, rad, 3e-4))
    h = np.array([[0.05, 0.01], [0.0, 0.05]])       # sheared periodic cell
    s = pos @ np.linalg.inv(h).T
    s -= np.floor(s)
    pw = s @ h.T
    a, b = build_pairs(pw, rad, 3e-4, h=h)
    assert _pairs_set(a, b) == _pairs_set(*brute_force_pairs(pw, rad, 3e-4, h=h))
    a2, b2 = build_pairs(pw, rad, 3e-4, h=h, parallel=True)
    assert _pairs_set(a2, b2) == _pairs_set(a, b)


def test_block_ordered_parallel_pairs_and_history_transfer_equal_serial():
    # build_pairs_blocks must return exactly build_pairs + block_order (the block kernels rely on the order,
    # and the parallel results on it being deterministic); transfer_history(_parallel) must copy the rows of
    # the pairs present in both lists and zero the others (reference: a dict keyed by pair)
    from grainscale.neighbours import (block_order, build_pairs_blocks, transfer_history,
                                       transfer_history_parallel)
    pos, rad, W, H = lattice_packing(3000, 1e-3, 0.03, seed=3, compression=0.005)
    h = np.array([[W, 0.0], [0.0, H]])
    for nblk in (1, 2, 3, 8):
        a, b = build_pairs(pos, rad, 2e-4, h=h)
        order, boff = block_order(a, b, len(rad), nblk)
        a2, b2, boff2 = build_pairs_blocks(pos, rad, 2e-4, nblk, h=h)
        assert np.array_equal(a[order], a2) and np.array_equal(b[order], b2) and np.array_equal(boff, boff2)
    rng = np.random.default_rng(4)
    keep = rng.random(len(a)) < 0.8
    perm = rng.permutation(int(keep.sum()))
    oa, ob = a[keep][perm], b[keep][perm]
    oh = rng.normal(size=(len(oa), 2))
    ref = {(int(x), int(y)): v for x, y, v in zip(oa, ob, oh)}
    exp = np.array([ref.get((int(x), int(y)), np.zeros(2)) for x, y in zip(a2, b2)])
    for fn in (transfer_history, transfer_history_parallel):
        new = np.full((len(a2), 2), np.nan)
        fn(oa, ob, oh, a2, b2, len(rad), new)
        assert np.array_equal(new, exp)


def _dense(n=400, periodic=True, **kw):
    pos, rad, W, H = lattice_packing(n, 1e-3, 0.03, seed=2)
    g = Grains.create(pos, rad)
    g.vel[:] = np.random.default_rng(1).normal(0, 1e-3, g.vel.shape)
    bnd = PeriodicCell.rectangle(W, H) if periodic else Walls.box(0, W, 0, H + 1e-3)
    return g, bnd


def test_shear_history_survives_rebuild():
    g, cell = _dense()
    sim = Simulation(g, cell, ContactModel(kn=1e7, friction=0.5), gravity=None)
    sim.step(50)
    key = {(int(a), int(b)): f for a, b, f in zip(sim.a, sim.b, sim.hist[:, 0])}
    sim._rebuild()
    # the same pairs carry the same shear force after the list is rebuilt (matched by pair key)
    for a, b, f in zip(sim.a, sim.b, sim.hist[:, 0]):
        if (int(a), int(b)) in key:
            assert f == key[(int(a), int(b))]
    assert np.abs(sim.hist[:, 0]).max() > 0


def _forces(sim_kwargs, model, steps=20):
    g, cell = _dense()
    sim = Simulation(g, cell, model, gravity=None, **sim_kwargs)
    sim.step(steps)
    return g.force.copy(), g.torque.copy(), sim


def test_parallel_equals_serial():
    f1, t1, _ = _forces({}, ContactModel(kn=1e7))
    f2, t2, _ = _forces({"parallel": True}, ContactModel(kn=1e7))
    # same arithmetic per pair, a different summation order per grain: agreement to round-off
    np.testing.assert_allclose(f2, f1, rtol=1e-9, atol=1e-12 * np.abs(f1).max())
    np.testing.assert_allclose(t2, t1, rtol=1e-9, atol=1e-12 * np.abs(t1).max())


def test_fast_path_equals_general_path():
    # the general per-pair helper (used with rolling resistance) with a zero rolling friction must give the
    # forces of the flat fast kernel: the two are the same physics
    g, cell = _dense()
    sim = Simulation(g, cell, ContactModel(kn=1e7, restitution=0.7), gravity=None)
    sim.step(5)
    per, h, hinv, L = sim._cellmats()
    args = lambda f, t, hist, fn, st: (g.pos, g.vel, g.omega, g.radius, g.mass, sim.a, sim.b, hist, fn, sim._par,
                                      per, h, hinv, L, sim.dt, f, t, st)
    f1, t1, h1, n1, s1 = np.zeros_like(g.force), np.zeros(g.n), sim.hist.copy(), sim.fn.copy(), np.zeros(8)
    f2, t2, h2, n2, s2 = np.zeros_like(g.force), np.zeros(g.n), sim.hist.copy(), sim.fn.copy(), np.zeros(8)
    C._fast_serial_body(*(args(f1, t1, h1, n1, s1)[:10] + args(f1, t1, h1, n1, s1)[11:]))
    C._serial_body(*args(f2, t2, h2, n2, s2), False, False, 0)
    np.testing.assert_allclose(f1, f2, rtol=1e-12, atol=1e-12 * np.abs(f1).max())
    np.testing.assert_allclose(s1[:6], s2[:6], rtol=1e-9)


def test_no_bond_and_no_fluid_allocations_in_a_dry_unbonded_scene(monkeypatch):
    called = []
    monkeypatch.setattr(C, "forces_bonded_serial", lambda *a: called.append(1))
    g, cell = _dense()
    sim = Simulation(g, cell, ContactModel(kn=1e7), gravity=None)
    sim.step(5)
    # structural: one history column (shear force) per pair, no bond columns, no gather buffers (serial),
    # no effects, no array attribute named like a bond or fluid quantity
    assert sim.hist.shape[1] == 1 and not sim._bonded
    assert sim._cf is None and sim.effects == []
    arrays = [k for k, v in vars(sim).items() if isinstance(v, np.ndarray)]
    assert not [k for k in arrays if "bond" in k or "pore" in k or "fluid" in k or "pressure" in k]
    assert called == []
    # and a bonded model does get its two extra columns
    g, cell = _dense()
    simb = Simulation(g, cell, ContactModel(kn=1e7, bond_normal_strength=1.0, bond_shear_strength=1.0),
                      gravity=None)
    assert simb.hist.shape[1] == 3


def test_resume_bit_for_bit():
    g, walls = _dense(periodic=False)
    sim = Simulation(g, walls, ContactModel(kn=1e7, restitution=0.8), damping=LocalDamping(0.3))
    walls.set_stress_control(3, 1e4)
    sim.step(30)
    st = sim.state_dict()
    sim.step(40)
    ref = g.pos.copy(), g.vel.copy(), sim.hist.copy()
    g2, walls2 = _dense(periodic=False)
    sim2 = Simulation(g2, walls2, ContactModel(kn=1e7, restitution=0.8), damping=LocalDamping(0.3))
    sim2.load_state_dict(st)
    sim2.step(40)
    assert np.array_equal(g2.pos, ref[0]) and np.array_equal(g2.vel, ref[1])
    assert np.array_equal(sim2.hist, ref[2])


def test_bad_input_messages():
    with pytest.raises(ValueError, match="kn"):
        ContactModel(kn=-1.0)
    with pytest.raises(ValueError, match="restitution"):
        ContactModel(restitution=0.0)
    with pytest.raises(ValueError, match="radius"):
        Grains.create([[0, 0]], [-1.0])
    with pytest.raises(ValueError, match="x_min < x_max"):
        Walls.box(1, 0, 0, 1)


def test_instability_error_is_runtime_error_with_diagnosis():
    e = InstabilityError("boom", grain=3, dt=1e-6)
    assert isinstance(e, RuntimeError) and e.diagnosis["grain"] == 3 and "grain=3" in str(e)


def test_critical_dt_and_safety():
    g, cell = _dense()
    sim = Simulation(g, cell, ContactModel(kn=1e7, ks_ratio=0.5), gravity=None, safety=0.1)
    # translation sqrt(m_min/kn) vs rotation sqrt(I/(ks r^2)) = sqrt(m/(2 ks)) = sqrt(m/kn) for ks = kn/2
    assert sim.dt == pytest.approx(0.1 * np.sqrt(g.mass.min() / 1e7), rel=1e-12)


class _NoOp:
    """An effect that does nothing: forces the step-by-step Python path."""
    name = "noop"

    def setup(self, sim):
        self.calls = 0

    def after_positions(self, sim, dt):
        self.calls += 1

    def add_forces(self, sim):
        pass

    def state_dict(self):
        return {}

    def load_state_dict(self, d):
        pass


def test_fused_loop_equals_python_step_loop():
    # the compiled multi-step loop (no effects) and the Python step (effects present) are the same scheme:
    # same positions to round-off (pair order may differ after rebuilds: 1e-9 relative)
    out = []
    for eff in ([], [_NoOp()]):
        g, walls = _dense(periodic=False)
        walls.set_stress_control(3, 2e4)
        sim = Simulation(g, walls, ContactModel(kn=1e7, restitution=0.8), effects=eff, damping=LocalDamping(0.3))
        sim.step(300)
        out.append((g.pos.copy(), walls.pos.copy(), dict(sim.energy), sim.time))
        if eff:
            assert eff[0].calls == 300
    np.testing.assert_allclose(out[0][0], out[1][0], rtol=1e-9)
    np.testing.assert_allclose(out[0][1], out[1][1], rtol=1e-9)
    assert out[0][3] == pytest.approx(out[1][3], rel=1e-12)
    for k in ("friction", "damping", "wall_work"):
        assert out[0][2][k] == pytest.approx(out[1][2][k], rel=1e-6, abs=1e-15)
