"""BiotMaterial: derived constants, conventions and the consistency check.

Expected values: the MOOSE porous_flow Terzaghi and Mandel (= PETSc ex53) sets quoted in
shared/design/BENCHMARKS.md (8 significant digits for Terzaghi, 7 for Mandel).  Those sets give lambda and G;
their "K" (4 and 1) is the 3D drained modulus K3D = lambda + 2G/3, which is what the Biot-Gassmann relations
(1/M, Ku, B) use.  The consolidation coefficient c = (k/mu) M (lambda+2G)/(lambda+2G+alpha^2 M) is the same in
plane strain and 3D.
"""
import math

import pytest

from continuum import BiotMaterial
from continuum.errors import MaterialError


def terzaghi_set(**kw):
    # K3D = 4, alpha = 0.6 -> Ks = K3D / (1 - alpha) = 10
    return BiotMaterial.from_constituents(lam=2.0, G=3.0, Kf=8.0, phi=0.1, Ks=10.0, permeability=1.5,
                                          viscosity=1.0, **kw)


def test_terzaghi_set_derived_values():
    m = terzaghi_set()
    # BENCHMARKS.md: 1/M = 0.0625, c = 13.95348837, p0 = 0.69767442 (q = 1); tolerance = quoted digits
    assert m.alpha == pytest.approx(0.6, rel=1e-12)
    assert m.storage == pytest.approx(0.0625, rel=1e-12)
    assert m.c == pytest.approx(13.95348837, abs=1e-8)
    assert m.loading_efficiency * 1.0 == pytest.approx(0.69767442, abs=1e-8)
    assert m.K3D == pytest.approx(4.0) and m.K2D == pytest.approx(5.0)
    assert m.K == pytest.approx(m.K2D)      # dim = 2: K is the in-plane modulus lam + G


def test_mandel_set_derived_values_and_textbook_override():
    # BENCHMARKS.md: M = 4.705882, Ku = 2.694118, nu_u = 0.372627, B = 1.048035, c = 3.821656 (7 digits)
    kw = dict(lam=0.5, G=0.75, Kf=8.0, phi=0.1, Ks=2.5, permeability=1.5, viscosity=1.0)
    with pytest.raises(MaterialError, match=r"B = 1\.048"):
        BiotMaterial.from_constituents(**kw)
    m = BiotMaterial.from_constituents(allow_textbook=True, **kw)
    assert m.M == pytest.approx(4.705882, abs=1e-6)
    assert m.Ku == pytest.approx(2.694118, abs=1e-6)
    assert m.nu_u == pytest.approx(0.372627, abs=1e-6)
    assert m.B == pytest.approx(1.048035, abs=1e-6)
    assert m.c == pytest.approx(3.821656, abs=1e-6)
    assert m.nu == pytest.approx(0.2, rel=1e-12)


def test_K_convention_2d_and_3d():
    # from_moduli(K) means the bulk modulus of the solver's law: K2D = lam + G (dim 2), K3D = lam + 2G/3 (dim 3)
    m2 = BiotMaterial.from_moduli(K=5.0, G=3.0, alpha=0.6, M=16.0, permeability=1.5, viscosity=1.0)
    m3 = BiotMaterial.from_moduli(K=4.0, G=3.0, alpha=0.6, M=16.0, permeability=1.5, viscosity=1.0, dim=3)
    assert m2.lam == pytest.approx(2.0) and m3.lam == pytest.approx(2.0)
    assert m2.c == pytest.approx(m3.c, rel=1e-14)          # same material, same c
    assert m3.K == pytest.approx(4.0)
    with pytest.raises(MaterialError, match="dim = 2"):
        m2.with_dim(3)


def test_rigid_grains():
    # EQUATIONS.md: rigid grains give alpha = 1, M = Kf/phi, B = (Kf/phi)/(K + Kf/phi) (3D K)
    m = BiotMaterial.from_constituents(K=1e8, nu=0.25, Kf=2.2e9, phi=0.4, permeability=1e-12, viscosity=1e-3,
                                       dim=3)
    assert m.alpha == 1.0
    assert m.M == pytest.approx(2.2e9 / 0.4, rel=1e-12)
    assert m.B == pytest.approx(m.M / (1e8 + m.M), rel=1e-12)
    assert m.nu == pytest.approx(0.25, rel=1e-12)


@pytest.mark.parametrize("kw, match", [
    (dict(permeability=-1e-12), r"permeability = -1e-12: expected a finite value > 0 m\^2"),
    (dict(viscosity=0.0), r"viscosity = 0\.0: expected a finite value > 0 Pa s"),
    (dict(alpha=1.5), r"alpha = 1\.5: expected 0 < alpha <= 1"),
    (dict(M=-3.0), r"M = -3\.0: expected a finite value > 0 Pa"),
])
def test_bad_values_name_parameter_value_and_range(kw, match):
    # DEVELOPING.md: the message names the parameter, the bad value and the expected range with its unit
    args = dict(K=5.0, G=3.0, alpha=0.6, M=16.0, permeability=1.5, viscosity=1.0)
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        BiotMaterial.from_moduli(**args)


def test_alpha_below_porosity_is_impossible():
    # Wang 2000 sec. 2.7: phi <= alpha <= 1
    with pytest.raises(MaterialError, match=r"alpha = 0\.3 < phi = 0\.4"):
        BiotMaterial.from_moduli(K=5.0, G=3.0, alpha=0.3, M=16.0, permeability=1.0, viscosity=1.0, phi=0.4)


def test_undrained_poisson_ratio_formula():
    # nu_u = lam_u / (2 (lam_u + G)), lam_u = lam + alpha^2 M; nu = 0.49, nu_u = 0.4995 with G = 1, alpha = 1
    G, nu, nuu = 1.0, 0.49, 0.4995
    lam = 2 * G * nu / (1 - 2 * nu)
    lamu = 2 * G * nuu / (1 - 2 * nuu)
    m = BiotMaterial.from_lame(lam=lam, G=G, alpha=1.0, M=lamu - lam, permeability=1.0, viscosity=1.0)
    assert m.nu == pytest.approx(nu, rel=1e-12) and m.nu_u == pytest.approx(nuu, rel=1e-12)
    assert math.isclose(m.Ku, m.K3D + m.M, rel_tol=1e-12)
