"""A contact bond breaks exactly at its strength (PFC contact bond), and is frictional for good afterwards.

Two disks bonded at contact are pulled apart (normal) or sheared (tangential) at a prescribed slow speed v.
The bond force grows by k v dt per step, so the largest force carried must lie within one increment
below the strength: T - k v dt <= F_max < T (+ round-off).
"""
import pytest

from grainscale.contacts import ContactModel
from grainscale.simulation import Simulation
from grainscale.state import Grains

R = 1e-3


def _pair(model):
    g = Grains.create([[0.0, 0.0], [2 * R - 1e-9, 0.0]], [R, R])
    g.fixed[:] = True
    sim = Simulation(g, None, model, gravity=None)
    assert sim.bond_contacts() == 1
    return sim, g


def test_tensile_break_at_normal_strength():
    T = 5.0
    model = ContactModel(kn=1e6, bond_normal_strength=T, bond_shear_strength=100.0)
    sim, g = _pair(model)
    v = 1e-3
    g.vel[1, 0] = v
    fmax = 0.0
    while sim.n_bonds and sim.step_count < 100000:
        sim.step()
        if sim.n_bonds:
            fmax = max(fmax, -float(sim.fn[0]))
    inc = model.kn * v * sim.dt
    assert sim.n_bonds == 0
    assert T - 1.01 * inc <= fmax < T
    # after breaking: no tension, no bond ever again (the grains are apart, force zero)
    sim.step(10)
    assert sim.fn[0] == 0.0 and sim.n_bonds == 0


def test_shear_break_then_frictional():
    Ts = 2.0
    model = ContactModel(kn=1e6, ks_ratio=0.5, friction=0.3, bond_normal_strength=100.0,
                         bond_shear_strength=Ts)
    sim, g = _pair(model)
    # preload in compression so that the contact stays closed after the break
    g.pos[1, 0] = 2 * R - 1e-5        # overlap 1e-5 m -> F_n = 10 N
    sim._compute_forces()
    v = 1e-3
    g.vel[1, 1] = v
    fmax = 0.0
    while sim.n_bonds and sim.step_count < 100000:
        sim.step()
        if sim.n_bonds:
            fmax = max(fmax, abs(float(sim.hist[0, 0])))
    inc = model.ks * v * sim.dt
    assert Ts - 1.01 * inc <= fmax < Ts
    sim.step(200)
    # frictional afterwards: the shear force is capped at mu F_n = 0.3 * 10 N = 3 N > Ts?  It slides at mu F_n
    assert abs(sim.hist[0, 0]) == pytest.approx(0.3 * float(sim.fn[0]), rel=1e-6)
