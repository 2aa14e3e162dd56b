r"""Closed forms for regular packings and networks: the verification targets of the RVE tests.

All quantities 2D, per unit thickness (plane strain).  ``kn``, ``ks`` are contact stiffnesses per unit thickness
(N/m per m = Pa), so 2D moduli come out in Pa.

1. Hexagonal packing of equal disks with linear normal/shear springs
--------------------------------------------------------------------
Grain spacing ``d`` (branch length), one grain per cell of area ``A = (sqrt(3)/2) d^2``, six contacts per grain
(three per grain, each shared by two), branch directions ``n`` at 0, 60, 120 degrees, ``t`` = ``n`` turned by +90.

*Affine homogenisation* (Voigt; e.g. Walton 1987, Chang & Misra 1990): a uniform strain ``eps`` moves grain centres
affinely, ``du = eps . l`` for a branch ``l = d n``, with no grain rotation.  The contact energy per unit area is

    W = 1/(2A) sum_{c in cell} [ kn d^2 (n.eps.n)^2 + ks d^2 (t.eps.n)^2 ].

For the hexagonal directions ``sum n_i n_j n_k n_l = (3/8)(d_ij d_kl + d_ik d_jl + d_il d_jk)`` (check: ``sum
n_x^4 = 1 + 2/16 = 9/8``), and ``t.eps.n = (1/2) sin 2th (eps_yy - eps_xx) + cos 2th eps_xy`` whose square sums
to ``(3/2) [ (eps_xx - eps_yy)^2/4 + eps_xy^2 ] = (3/4) e:e`` (``e`` the deviatoric strain), so that

    W = (1/2) lambda (tr eps)^2 + G eps:eps  with  lambda = (3/8)(kn - ks) d^2/A,  G = (3/8)(kn + ks) d^2/A,

i.e., with ``d^2/A = 2/sqrt(3)``:

    K2D = lambda + G = (sqrt(3)/2) kn,        G = (sqrt(3)/4) (kn + ks),        nu = (kn - ks)/(4 kn),

independent of the grain size.  The affine field is the *exact* equilibrium of the lattice, not a bound: every
grain is a centre of symmetry (one grain per cell), so the contact forces on it cancel in pairs, and the torques
``R ks d (t.eps.n)`` summed over the three directions vanish (``sum sin 2th = sum cos 2th = 0``), so no grain
rotates.  These are the moduli of the unloaded lattice: a pre-load ``Fn`` adds geometric terms of relative size
``Fn/(kn d)`` (= overlap/d for linear springs; ``hex_packing_moduli(preload_ratio=...)`` gives them), and shear
requires no sliding, ``ks |t.eps.n| d < mu_c Fn``.
For a general packing the same sums over its contacts give the affine (Voigt) estimate,
:func:`affine_stiffness`, an upper bound of the relaxed moduli.

2. Permeability of regular throat networks
------------------------------------------
Throats of aperture ``w`` between pores a distance ``L`` apart, with the parallel-plate (plane Poiseuille)
conductance per unit thickness ``g = w^3 / (12 mu L)`` (EQUATIONS.md).  With a uniform pressure gradient ``grad P``
imposed on a periodic network and the pore pressures affine, ``p_i = grad P . x_i``, the throat flow is
``Q_t = -g_t grad P . l_t`` and the mean (Darcy) flux ``u = (1/A) sum_t Q_t l_t`` (A the cell area, each throat
once), so

    k = (mu / A) sum_t g_t l_t (x) l_t.                                          (affine network permeability)

The affine field is exact when every pore's ``sum_j g_ij l_ij = 0`` (mass balance), which holds for lattices
where each pore is a centre of symmetry (square, triangular) and for the honeycomb (three throats at 120 deg):

* square lattice, spacing L:                 ``k = w^3 / (12 L)``               (isotropic)
* triangular lattice, spacing L:             ``k = sqrt(3) w^3 / (12 L)``       (isotropic)
* pore network of a hexagonal disk packing (honeycomb of triangle centres, ``L = d/sqrt(3)``, two pores and three
  throats per cell of area ``(sqrt(3)/2) d^2``):  ``k = w^3 / (12 d)``, ``w = d - 2R + w0``.

For any network :func:`affine_network_permeability` is an upper bound of the relaxed permeability (Thomson's
principle: the affine field is an admissible field; the true one minimises dissipation).

3. Kozeny-Carman trend
----------------------
Kozeny-Carman: ``k = phi^3 / (kappa S^2 (1 - phi)^2)`` with ``S`` the solid surface per solid volume (for disks of
diameter d, ``S = 4/d``) and Kozeny's constant ``kappa`` about 5 (Carman 1937; Bear 1972, sec. 5.10), i.e.
``k = c phi^3 d^2 / (1 - phi)^2`` with ``c = 1/(16 kappa)``, about 0.0125.  A pore network with its own throat law
follows the trend with its own ``c``: :func:`fit_kozeny_carman` fits ``c`` in log space and reports the band
(max/min ratio of k to the fitted trend) that the validation test bounds.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["hex_packing_moduli", "hex_packing_porosity", "affine_stiffness", "parallel_plate_conductance",
           "square_lattice_permeability", "triangular_lattice_permeability", "hex_packing_permeability",
           "affine_network_permeability", "kozeny_carman", "fit_kozeny_carman", "CARMAN_C"]

SQRT3 = math.sqrt(3.0)
CARMAN_C = 1.0 / (16.0 * 5.0)   # k = c phi^3 d^2/(1-phi)^2 with Kozeny's constant 5 and S = 4/d for disks


def _positive(name, value, unit):
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {value} {unit}; expected > 0 {unit}")


def hex_packing_moduli(kn: float, ks: float = 0.0, preload_ratio: float = 0.0) -> dict[str, float]:
    """2D moduli (Pa, per unit thickness) of a hexagonal packing of equal disks with springs kn, ks (Pa).

    Returns ``K`` (= K2D = lambda + G), ``G``, ``lam``, ``nu`` (plane strain), ``E`` (plane-strain Young's
    modulus ``4 K G / (K + G)``).  See the module docstring for the derivation.

    ``preload_ratio`` = ``F/(kn d)`` (= overlap/spacing for linear springs) adds the first-order pre-load terms
    of the Cauchy-stress moduli: ``K = (sqrt(3)/2)(kn + F/d)`` (from ``sigma_m = sqrt(3) F/d``,
    ``F = kn (2R - d)``, ``d(ln d) = d eps``: ``K = -d sigma_m / (2 d ln d)``), and ``G = (sqrt(3)/4)(kn + ks -
    3 F/d)`` (the bond-rotation softening of compressed contacts with the convective stress terms; this
    coefficient was identified with the DEM, where K and G with these terms agree with the measured moduli to
    about 1e-6 relative at overlaps 1e-5, 1e-4 and 1e-2: tests/verification/test_upscaling_hex_moduli.py and
    the ``rve`` job's hexagonal arrangement).
    """
    _positive("kn", kn, "Pa")
    if not (np.isfinite(ks) and ks >= 0):
        raise ValueError(f"ks = {ks} Pa; expected >= 0 Pa")
    if not (0 <= preload_ratio < 0.1):
        raise ValueError(f"preload_ratio = {preload_ratio}; expected 0 <= F/(kn d) < 0.1")
    f = kn * preload_ratio
    K = SQRT3 / 2.0 * (kn + f)
    G = SQRT3 / 4.0 * (kn + ks - 3.0 * f)
    return {"K": K, "G": G, "lam": K - G, "nu": (kn - ks) / (4.0 * kn), "E": 4.0 * K * G / (K + G)}


def hex_packing_porosity(radius: float, spacing: float | None = None) -> float:
    """Porosity of a hexagonal packing of disks of ``radius`` at centre ``spacing`` (default 2 radius)."""
    _positive("radius", radius, "m")
    d = 2.0 * radius if spacing is None else float(spacing)
    _positive("spacing", d, "m")
    return 1.0 - math.pi * radius ** 2 / (SQRT3 / 2.0 * d ** 2)


def affine_stiffness(branch: np.ndarray, kn, ks, area: float) -> np.ndarray:
    """Affine (Voigt) stiffness ``C`` (3x3, Voigt order xx, yy, xy with engineering shear) of a contact network.

    branch: (Nc, 2) branch vectors (m), each contact once; kn, ks: scalars or (Nc,) stiffnesses (Pa);
    area: the cell area (m^2).  ``C_ijkl = (1/A) sum_c |l|^2 [kn n_i n_j n_k n_l + ks (t_i n_j)(t_k n_l)]``
    (symmetrised).  For isotropic C: ``K2D = (C11 + C12)/2``, ``G = C33``.
    """
    l = np.asarray(branch, dtype=np.float64).reshape(-1, 2)
    _positive("area", area, "m^2")
    L2 = np.einsum("ci,ci->c", l, l)
    n = l / np.sqrt(L2)[:, None]
    t = np.stack([-n[:, 1], n[:, 0]], axis=1)
    kn = np.broadcast_to(np.asarray(kn, dtype=np.float64), L2.shape)
    ks = np.broadcast_to(np.asarray(ks, dtype=np.float64), L2.shape)
    # strain -> (n.eps.n) and (t.eps.n) as linear maps of the Voigt vector [exx, eyy, gxy] (gxy = 2 exy)
    a = np.stack([n[:, 0] ** 2, n[:, 1] ** 2, n[:, 0] * n[:, 1]], axis=1)
    b = np.stack([t[:, 0] * n[:, 0], t[:, 1] * n[:, 1], 0.5 * (t[:, 0] * n[:, 1] + t[:, 1] * n[:, 0])], axis=1)
    C = np.einsum("c,ci,cj->ij", kn * L2, a, a) + np.einsum("c,ci,cj->ij", ks * L2, b, b)
    return C / area


def parallel_plate_conductance(aperture, length, viscosity):
    """Plane-Poiseuille conductance per unit thickness ``w^3 / (12 mu L)`` (m^3/(Pa s) per m)."""
    w = np.asarray(aperture, dtype=np.float64)
    if np.any(w < 0):
        raise ValueError(f"aperture min {w.min()} m; expected >= 0 m")
    _positive("viscosity", viscosity, "Pa s")
    L = np.asarray(length, dtype=np.float64)
    if np.any(L <= 0):
        raise ValueError(f"length min {L.min()} m; expected > 0 m")
    return w ** 3 / (12.0 * viscosity * L)


def square_lattice_permeability(aperture: float, spacing: float) -> float:
    """``k = w^3 / (12 L)`` (m^2) of a square network of parallel-plate throats."""
    _positive("aperture", aperture, "m")
    _positive("spacing", spacing, "m")
    return aperture ** 3 / (12.0 * spacing)


def triangular_lattice_permeability(aperture: float, spacing: float) -> float:
    """``k = sqrt(3) w^3 / (12 L)`` (m^2) of a triangular network of parallel-plate throats."""
    _positive("aperture", aperture, "m")
    _positive("spacing", spacing, "m")
    return SQRT3 * aperture ** 3 / (12.0 * spacing)


def hex_packing_permeability(radius: float, spacing: float | None = None, residual_aperture: float = 0.0) -> float:
    """``k = w^3 / (12 d)`` (m^2) of the honeycomb pore network of a hexagonal disk packing.

    ``w = d - 2R + w0`` is the throat aperture (gap plus residual), ``d`` the centre spacing (default 2R).
    """
    _positive("radius", radius, "m")
    d = 2.0 * radius if spacing is None else float(spacing)
    _positive("spacing", d, "m")
    w = max(d - 2.0 * radius, 0.0) + residual_aperture
    _positive("aperture (gap + residual)", w, "m")
    return w ** 3 / (12.0 * d)


def affine_network_permeability(conductance, branch, area: float, viscosity: float) -> np.ndarray:
    """``k = (mu/A) sum_t g_t l_t l_t^T`` (2x2, m^2): exact for the lattices above, an upper bound otherwise."""
    g = np.asarray(conductance, dtype=np.float64).reshape(-1)
    l = np.asarray(branch, dtype=np.float64).reshape(-1, 2)
    _positive("area", area, "m^2")
    _positive("viscosity", viscosity, "Pa s")
    return viscosity / area * np.einsum("t,ti,tj->ij", g, l, l)


def kozeny_carman(porosity, diameter, c: float = CARMAN_C):
    """``k = c phi^3 d^2 / (1 - phi)^2`` (m^2)."""
    phi = np.asarray(porosity, dtype=np.float64)
    if np.any((phi <= 0) | (phi >= 1)):
        raise ValueError(f"porosity in [{phi.min()}, {phi.max()}]; expected 0 < porosity < 1")
    return c * phi ** 3 * np.asarray(diameter, dtype=np.float64) ** 2 / (1.0 - phi) ** 2


def fit_kozeny_carman(porosity, permeability, diameter) -> dict[str, float]:
    """Fit ``c`` of :func:`kozeny_carman` in log space; return ``c``, ``band`` (max/min of k / trend) and the
    fitted exponent ``n`` of a free power law ``k / d^2 ~ (phi^3/(1-phi)^2)^n`` (1 for an exact KC trend)."""
    phi = np.asarray(porosity, dtype=np.float64)
    k = np.asarray(permeability, dtype=np.float64)
    d = np.broadcast_to(np.asarray(diameter, dtype=np.float64), phi.shape)
    if phi.size < 2 or np.any(k <= 0):
        raise ValueError("fit_kozeny_carman needs at least two samples with permeability > 0 m^2")
    x = np.log(phi ** 3 / (1.0 - phi) ** 2)
    y = np.log(k / d ** 2)
    c = float(np.exp(np.mean(y - x)))
    ratio = np.exp(y - x) / c
    n = float(np.polyfit(x, y, 1)[0]) if np.ptp(x) > 0 else float("nan")
    return {"c": c, "band": float(ratio.max() / ratio.min()), "exponent": n,
            "max_ratio": float(ratio.max()), "min_ratio": float(ratio.min())}
