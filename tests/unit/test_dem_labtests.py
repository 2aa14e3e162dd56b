"""Lab tests on a small packing: the biaxial servo holds the confinement and the curves have the expected
shape; the oedometer compresses monotonically on loading and swells on unloading."""
import numpy as np
import pytest

from grainscale.contacts import ContactModel
from grainscale.gsd import GSD
from grainscale.labtests import biaxial, oedometer
from grainscale.packing import make_packing


@pytest.fixture(scope="module")
def pk():
    return make_packing(150, GSD.lognormal(1e-3, 0.2), seed=4, model=ContactModel(kn=1e7), stress_pa=5e4)


def test_biaxial_curves(pk):
    r = biaxial(pk, ContactModel(kn=1e7, friction=0.5), 5e4, cycles=(0.02, 0.01, 0.03), samples=100)
    # the servo holds sigma_xx at the confining stress (PFC servo; 3 % over the run of a 150-grain sample)
    assert np.abs(r.lateral_stress_pa[1:] / 5e4 - 1).mean() < 0.03
    # unloading lowers q: at the turning point 2 % -> 1 %, q drops by more than half of its value
    k2 = int(np.argmax(np.diff(r.axial_strain) < 0))       # first turning point (2 %)
    k1 = k2 + int(np.argmin(r.axial_strain[k2:]))          # second turning point (1 %)
    assert r.axial_strain[k2] == pytest.approx(0.02, abs=2e-3) and r.axial_strain[k1] == pytest.approx(0.01, abs=2e-3)
    assert r.deviator_stress_pa[k1] < 0.5 * r.deviator_stress_pa[k2]
    # contraction first (a dense-ish sample under 2D confinement), and a positive peak friction angle
    assert r.volumetric_strain[k2] > 0 and 5 < r.peak_friction_angle_deg < 45


def test_oedometer_branches(pk):
    o = oedometer(pk, ContactModel(kn=1e7, friction=0.5), stresses_pa=(2e4, 5e4, 1e5, 2e5), unload_to_pa=5e4)
    v = o.branch == 0
    assert np.all(np.diff(o.void_ratio[v]) < 0)          # loading compresses
    u = o.branch == 1
    assert np.all(np.diff(o.void_ratio[u]) > 0)          # unloading swells
    assert o.compression_index > 0 and o.recompression_index > 0
    assert 0.2 < np.median(o.k0) < 1.5                     # K0 of a granular sample
    with pytest.raises(ValueError, match="increasing"):
        oedometer(pk, ContactModel(), stresses_pa=(2e5, 1e5))
