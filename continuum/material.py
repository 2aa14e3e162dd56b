"""Linear isotropic Biot poroelastic material.

Constitutive law used by the solver (Wang 2000, ch. 2-3; Cheng 2016, ch. 3; Verruijt 2013):

    sigma' = 2 G eps + lam tr(eps) I,      sigma = sigma' - alpha p I        (tension positive)
    zeta   = alpha tr(eps) + p / M                                         (fluid content increment)
    q      = -(k / mu) grad p                                              (Darcy)

In 2D the solver is plane strain (eps_zz = 0) of the same 3D material, so ``lam`` and ``G`` are dimension-free.
Two drained bulk moduli follow from them:

    K2D = lam + G          in-plane (plane-strain) bulk modulus: what upscaling of a 2D packing measures
    K3D = lam + 2 G / 3    bulk modulus of the 3D material that plane strain assumes

``K`` (the property, and the ``K`` argument of :meth:`BiotMaterial.from_moduli`) is *the drained bulk modulus
of the solver's own constitutive law*: K2D when ``dim == 2``, K3D when ``dim == 3``.  ``from_lame`` makes the
set unambiguous.  The 3D poroelastic constants are those of the 3D material (plane strain keeps them):

    Ku   = K3D + alpha^2 M,   B = alpha M / Ku,   nu = lam / (2 (lam + G)),   nu_u = lam_u / (2 (lam_u + G)),
    lam_u = lam + alpha^2 M,
    c    = (k/mu) M (lam + 2G) / (lam + 2G + alpha^2 M)      (= (k/mu) M (K3D + 4G/3)/(Ku + 4G/3); the same
                                                               constrained modulus lam + 2G = K2D + G rules 2D)

Biot-Gassmann relations (3D; Wang 2000 eq. 3.x): ``alpha = 1 - K3D / Ks``,
``1 / M = phi / Kf + (alpha - phi) / Ks = phi / Kf + (alpha - phi)(1 - alpha) / K3D``.

Consistency (Wang 2000 sec. 2.7; EQUATIONS.md): ``0 < B <= 1``, ``nu < nu_u < 0.5``, ``phi <= alpha <= 1``, and
positive G, K, M, permeability and viscosity.  Published textbook sets that violate ``B <= 1`` (Mandel's MOOSE /
PETSc set, B = 1.048) are admitted with ``allow_textbook=True`` (a warning is logged).
"""
from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass

from continuum.errors import MaterialError

log = logging.getLogger(__name__)

__all__ = ["BiotMaterial"]


def _positive(name, value, unit):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise MaterialError(f"{name} = {value!r}: expected a positive number in {unit}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise MaterialError(f"{name} = {value!r}: expected a finite value > 0 {unit}")
    return v


@dataclass(frozen=True)
class BiotMaterial:
    """Biot material: Lame ``lam`` and ``G`` [Pa], Biot coefficient ``alpha`` [-], Biot modulus ``M`` [Pa],
    intrinsic ``permeability`` [m^2], fluid ``viscosity`` [Pa s]; ``dim`` fixes what ``K`` means (2: K2D,
    3: K3D; None: not fixed, resolved by the problem's mesh).  Optional ``density`` (bulk, kg/m^3) and
    ``fluid_density`` (kg/m^3) are needed only with gravity; ``phi`` only for the ``phi <= alpha`` check."""

    lam: float
    G: float
    alpha: float
    M: float
    permeability: float
    viscosity: float
    dim: int | None = 2
    phi: float | None = None
    density: float | None = None
    fluid_density: float | None = None
    allow_textbook: bool = False

    # ---------------------------------------------------------------- constructors
    @classmethod
    def from_moduli(cls, K, G, alpha, M, permeability, viscosity, *, dim=2, phi=None, density=None,
                    fluid_density=None, allow_textbook=False, check=True):
        """From the drained bulk modulus ``K`` of the solver's law (dim=2: ``K = K2D = lam + G``; dim=3:
        ``K = K3D = lam + 2G/3``), shear modulus ``G``, ``alpha``, Biot modulus ``M`` (1/M = storage)."""
        if dim not in (2, 3):
            raise MaterialError(f"dim = {dim!r}: expected 2 (plane strain, K = lam + G) or 3 (K = lam + 2G/3)")
        K = _positive("K", K, "Pa")
        G = _positive("G", G, "Pa")
        lam = K - G if dim == 2 else K - 2.0 * G / 3.0
        m = cls(lam=lam, G=G, alpha=float(alpha), M=float(M), permeability=float(permeability),
                viscosity=float(viscosity), dim=dim, phi=phi, density=density, fluid_density=fluid_density,
                allow_textbook=allow_textbook)
        if check:
            m.check()
        return m

    @classmethod
    def from_lame(cls, lam, G, alpha, M, permeability, viscosity, *, dim=None, phi=None, density=None,
                  fluid_density=None, allow_textbook=False, check=True):
        """From Lame ``lam`` and ``G`` [Pa] (unambiguous in any dimension; ``dim=None`` adapts to the mesh)."""
        m = cls(lam=float(lam), G=_positive("G", G, "Pa"), alpha=float(alpha), M=float(M),
                permeability=float(permeability), viscosity=float(viscosity), dim=dim, phi=phi, density=density,
                fluid_density=fluid_density, allow_textbook=allow_textbook)
        if check:
            m.check()
        return m

    @classmethod
    def from_constituents(cls, *, K=None, G=None, nu=None, lam=None, Kf, phi, Ks=None, permeability, viscosity,
                          dim=2, density=None, fluid_density=None, allow_textbook=False, check=True):
        """From the drained frame (``K`` with ``G`` or ``nu``, or ``lam`` with ``G``), fluid modulus ``Kf`` [Pa],
        porosity ``phi`` [-] and grain modulus ``Ks`` [Pa] (None: rigid grains, alpha = 1, M = Kf/phi).
        ``K`` is the solver-law bulk modulus (K2D in 2D); ``nu`` is the (3D) drained Poisson ratio.  The
        Biot-Gassmann relations use K3D."""
        if dim not in (2, 3):
            raise MaterialError(f"dim = {dim!r}: expected 2 or 3")
        if lam is not None:
            if G is None:
                raise MaterialError("from_constituents: lam given without G; give G [Pa] too")
            lam = float(lam)
            G = _positive("G", G, "Pa")
        else:
            if K is None:
                raise MaterialError("from_constituents: give K [Pa] (with G or nu) or lam and G [Pa]")
            K = _positive("K", K, "Pa")
            if G is None:
                if nu is None:
                    raise MaterialError("from_constituents: give G [Pa] or nu [-] with K")
                nu = float(nu)
                if not -1.0 < nu < 0.5:
                    raise MaterialError(f"nu = {nu!r}: expected -1 < nu < 0.5 (dimensionless)")
                # 3D: G = 3K(1-2nu)/(2(1+nu)); plane strain K2D = G/(1-2nu)
                G = K * (1.0 - 2.0 * nu) if dim == 2 else 3.0 * K * (1.0 - 2.0 * nu) / (2.0 * (1.0 + nu))
            G = _positive("G", G, "Pa")
            lam = K - G if dim == 2 else K - 2.0 * G / 3.0
        Kf = _positive("Kf", Kf, "Pa")
        phi = float(phi)
        if not 0.0 < phi < 1.0:
            raise MaterialError(f"phi = {phi!r}: expected 0 < phi < 1 (dimensionless porosity)")
        K3 = lam + 2.0 * G / 3.0
        if Ks is None:
            alpha, invM = 1.0, phi / Kf
        else:
            Ks = _positive("Ks", Ks, "Pa")
            alpha = 1.0 - K3 / Ks
            invM = phi / Kf + (alpha - phi) / Ks
        if invM <= 0:
            raise MaterialError(f"1/M = {invM!r} 1/Pa from Kf, phi, Ks: expected > 0 (check Ks >= K3D, alpha >= phi)")
        m = cls(lam=lam, G=G, alpha=alpha, M=1.0 / invM, permeability=float(permeability),
                viscosity=float(viscosity), dim=dim, phi=phi, density=density, fluid_density=fluid_density,
                allow_textbook=allow_textbook)
        if check:
            m.check()
        return m

    def with_dim(self, dim: int) -> "BiotMaterial":
        """This material for a mesh of dimension ``dim``; ValueError if it was built for another one."""
        if self.dim is None:
            return dataclasses.replace(self, dim=int(dim))
        if self.dim != dim:
            raise MaterialError(
                f"material dim = {self.dim} (K means {'lam + G' if self.dim == 2 else 'lam + 2G/3'}) used on a "
                f"{dim}D mesh: build it with dim={dim} or with BiotMaterial.from_lame")
        return self

    # ---------------------------------------------------------------- derived values
    @property
    def K2D(self):
        return self.lam + self.G

    @property
    def K3D(self):
        return self.lam + 2.0 * self.G / 3.0

    @property
    def K(self):
        """Drained bulk modulus of the solver's law: K2D in 2D, K3D in 3D (and when dim is None)."""
        return self.K2D if self.dim == 2 else self.K3D

    @property
    def constrained_modulus(self):
        """Oedometric (P-wave) modulus lam + 2G = K3D + 4G/3 = K2D + G [Pa]."""
        return self.lam + 2.0 * self.G

    @property
    def storage(self):
        """Storage coefficient 1/M [1/Pa]."""
        return 1.0 / self.M

    @property
    def mobility(self):
        """k / mu [m^2 / (Pa s)]."""
        return self.permeability / self.viscosity

    @property
    def lam_u(self):
        return self.lam + self.alpha ** 2 * self.M

    @property
    def Ku(self):
        """Undrained bulk modulus of the 3D material, K3D + alpha^2 M [Pa]."""
        return self.K3D + self.alpha ** 2 * self.M

    @property
    def Ku2D(self):
        return self.K2D + self.alpha ** 2 * self.M

    @property
    def B(self):
        """Skempton coefficient alpha M / Ku (3D material) [-]."""
        return self.alpha * self.M / self.Ku

    @property
    def nu(self):
        """Drained Poisson ratio of the 3D material [-]."""
        return self.lam / (2.0 * (self.lam + self.G))

    @property
    def nu_u(self):
        """Undrained Poisson ratio of the 3D material [-]."""
        return self.lam_u / (2.0 * (self.lam_u + self.G))

    @property
    def c(self):
        """Consolidation coefficient (k/mu) M (lam+2G)/(lam+2G+alpha^2 M) [m^2/s] (2D plane strain and 3D)."""
        Kv = self.constrained_modulus
        return self.mobility * self.M * Kv / (Kv + self.alpha ** 2 * self.M)

    @property
    def loading_efficiency(self):
        """1D (oedometric) undrained pressure per unit vertical load, alpha M / (lam + 2G + alpha^2 M)."""
        Kv = self.constrained_modulus
        return self.alpha * self.M / (Kv + self.alpha ** 2 * self.M)

    # ---------------------------------------------------------------- consistency
    def check(self) -> "BiotMaterial":
        """Reject impossible sets with a ValueError naming the parameter, its value and the expected range."""
        _positive("G", self.G, "Pa")
        _positive("M", self.M, "Pa")
        _positive("permeability", self.permeability, "m^2")
        _positive("viscosity", self.viscosity, "Pa s")
        if self.K3D <= 0:
            raise MaterialError(f"K3D = lam + 2G/3 = {self.K3D!r} Pa (lam = {self.lam!r}, G = {self.G!r}): "
                                f"expected > 0 Pa")
        if not (math.isfinite(self.alpha) and 0.0 < self.alpha <= 1.0):
            raise MaterialError(f"alpha = {self.alpha!r}: expected 0 < alpha <= 1 (dimensionless)")
        problems = []
        if self.phi is not None:
            if not 0.0 < self.phi < 1.0:
                raise MaterialError(f"phi = {self.phi!r}: expected 0 < phi < 1 (dimensionless)")
            if self.alpha < self.phi:
                problems.append(f"alpha = {self.alpha:.6g} < phi = {self.phi:.6g}: expected phi <= alpha <= 1")
        if not 0.0 < self.B <= 1.0 + 1e-12:
            problems.append(f"B = {self.B:.6g}: expected 0 < B <= 1 (Skempton coefficient alpha M / Ku, "
                            f"dimensionless)")
        if not self.nu < self.nu_u < 0.5:
            problems.append(f"nu_u = {self.nu_u:.6g} with nu = {self.nu:.6g}: expected nu < nu_u < 0.5")
        if self.nu >= 0.5 or self.nu <= -1.0:
            problems.append(f"nu = {self.nu:.6g}: expected -1 < nu < 0.5")
        if problems:
            msg = "impossible Biot material: " + "; ".join(problems)
            if self.lam < 0:  # the usual cause: K below G (plane strain) or 2G/3 (3D) gives a negative lambda
                msg += (f"; the cause: lam = {self.lam:.6g} Pa < 0 (K = {self.K:.6g} Pa below "
                        f"{'G' if self.dim == 2 else '2G/3'} with G = {self.G:.6g} Pa: nu = {self.nu:.3g} < 0)")
            if self.allow_textbook:
                log.warning("%s (admitted: allow_textbook=True)", msg)
            else:
                raise MaterialError(msg + " (pass allow_textbook=True to admit a published textbook set)")
        return self

    def as_attrs(self) -> dict:
        """Attributes for results.h5 ``/continuum/material/<region>``."""
        return dict(K_pa=self.K, G_pa=self.G, lambda_pa=self.lam, alpha=self.alpha, M_pa=self.M,
                    permeability_m2=self.permeability, viscosity_pa_s=self.viscosity)
