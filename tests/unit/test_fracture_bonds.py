"""grainscale.fracture.bonded_copy / layer_bonds: the bonded and unbonded versions of one packing."""
import numpy as np
import pytest

from grainscale.bonds import bond_state
from grainscale.fracture import bonded_copy
from workflows.jobs.fluid_job import dense_packing


@pytest.fixture(scope="module")
def base():
    return dense_packing(grains=120, radius_m=1e-4, compaction_stress_pa=1e5, seed=4)


def test_copy_is_the_same_packing_at_rest(base):
    # The copy carries the contact shear history over, so it evolves exactly as the original would: after the
    # same 500 relaxation steps the positions agree to rounding (1e-12 m; the packing's own creep over those
    # steps is ~1e-7 m), and the unbonded copy has no bonds.
    st = base.state_dict()
    p0 = base.grains.pos.copy()
    sim, nb = bonded_copy(base, False, relax_steps=500)
    assert nb == 0 and sim.n_bonds == 0
    base.step(500)
    ref = base.grains.pos.copy()
    base.load_state_dict(st)
    creep = np.abs(ref - p0).max()
    assert creep > 1e-9                       # the comparison is not trivial
    assert np.abs(sim.grains.pos - ref).max() < 1e-12
    # strengths far above every contact force (~20 N/m): every touching pair stays bonded
    sim_b, nbb = bonded_copy(base, True, 1e3, 1e3)
    touching = int((base.contacts().normal_force > 0).sum())
    assert nbb >= touching


def test_layer_bonds_weakens_alternate_bands(base):
    sim, nb = bonded_copy(base, True, 1e3, 1e3, layers=4, weak_factor=0.25)
    st = bond_state(sim)
    p = sim.grains.pos
    wl = sim.boundary
    y = 0.5 * (p[st["i"], 1] + p[st["j"], 1])
    band = np.clip(((y - wl.pos[2]) / wl.height * 4).astype(int), 0, 3)
    weak = band % 2 == 1
    # exact factors: 1e3 N/m in even bands, 250 N/m in odd ones (midpoints can move across a band edge by
    # < 1e-8 m while relaxing, so a handful of pairs at the edges may differ)
    assert weak.any() and (~weak).any()
    assert np.mean(np.isclose(st["normal_strength"][weak], 250.0)) > 0.95
    assert np.mean(np.isclose(st["normal_strength"][~weak], 1e3)) > 0.95
    with pytest.raises(ValueError, match="weak_factor"):
        bonded_copy(base, True, 10.0, 10.0, layers=2, weak_factor=0.0)
