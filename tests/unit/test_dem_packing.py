"""Grain-size distributions, packing generation, HDF5 round trip, VTK export, energy/stress helpers."""
import meshio
import numpy as np
import pytest

from grainscale.contacts import ContactModel
from grainscale.energy import energy_report
from grainscale.gsd import GSD, passing_curve
from grainscale.io import export_vtk, load_packing, save_packing
from grainscale.packing import make_packing, place_grains
from grainscale.stress import coordination_number, porosity


def test_sieve_table_sampling_reproduces_the_curve(tmp_path):
    csv = tmp_path / "sieve.csv"
    csv.write_text("size_m,passing\n0.5e-3,0\n1e-3,30\n2e-3,80\n4e-3,100\n")
    gsd = GSD.from_csv(csv)
    r = gsd.sample(20000, np.random.default_rng(0))
    got = passing_curve(r, [1e-3, 2e-3])
    # area-weighted passing of 20000 samples: statistical error ~1 %; the table says 0.30 and 0.80
    assert got == pytest.approx([0.30, 0.80], abs=0.02)
    with pytest.raises(ValueError, match="non-decreasing"):
        GSD.sieve([1e-3, 2e-3], [0.8, 0.3])


def test_lognormal_median_and_reproducible():
    gsd = GSD.lognormal(1e-4, 0.3)
    r1 = gsd.sample(5000, np.random.default_rng(4))
    r2 = gsd.sample(5000, np.random.default_rng(4))
    assert np.array_equal(r1, r2)
    # median of 5000 lognormal samples: standard error ~ 1.25 sigma/sqrt(n) ~ 0.5 % -> 3 %
    assert np.median(r1) == pytest.approx(1e-4, rel=0.03)


def test_layered_placement_alternates_sizes():
    rng = np.random.default_rng(0)
    fine, coarse = GSD.mono(0.5e-3), GSD.mono(1.5e-3)
    pos, rad, W, H = place_grains(300, None, rng, layers=[(coarse, 1), (fine, 1), (coarse, 1)], width=0.03)
    y_c = pos[rad > 1e-3, 1]
    y_f = pos[rad < 1e-3, 1]
    # the fine band sits between the two coarse bands
    assert y_c.min() < y_f.min() and y_f.max() < y_c.max()
    assert ((y_c < y_f.min()) | (y_c > y_f.max())).all()


def test_make_packing_settles_compacts_and_round_trips(tmp_path):
    pk, sim = make_packing(120, GSD.lognormal(1e-3, 0.2), seed=5, model=ContactModel(kn=1e7),
                           stress_pa=5e4, return_sim=True)
    s = sim.boundary.stress()
    # servo to within 1 % (compact() tolerance) and in equilibrium (ratio below 1e-2)
    assert np.allclose(s, 5e4, rtol=0.011)
    assert pk.meta["unbalanced_force_ratio"] < 1e-2
    assert 0.1 < porosity(sim) < 0.3 and coordination_number(sim) > 2.5
    pk2 = make_packing(120, GSD.lognormal(1e-3, 0.2), seed=5, model=ContactModel(kn=1e7), stress_pa=5e4)
    assert np.array_equal(pk.pos, pk2.pos)        # reproducible from the seed
    f = tmp_path / "p.h5"
    save_packing(f, pk)
    pk3 = load_packing(f)
    assert np.array_equal(pk3.pos, pk.pos) and np.array_equal(pk3.radius, pk.radius)
    assert pk3.meta["compaction_stress_pa"] == 5e4
    files = export_vtk(tmp_path / "out", sim)
    grains, lines = (meshio.read(f) for f in files)
    # read back: one vertex per grain, one line per contact; ASCII floats are written in full and read back exactly
    assert lines.cells[0].type == "line" and len(lines.cells[0].data) == len(sim.contacts().i)
    assert np.array_equal(grains.point_data["radius"], sim.grains.radius) and "normal_force" in lines.cell_data
    e = energy_report(sim)
    assert e["dissipated"] > 0 and e["kinetic"] >= 0
