"""upscaling: representative-volume (RVE) tests on grain packings -> effective Biot parameters.

Modules (imported on demand, so ``import upscaling`` is cheap):

* ``properties``     :class:`EffectiveProperties` (K, G, alpha, M, B, Ku, permeability, porosity, each with a
  spread), Biot's identity checks, and the hand-over to ``continuum.BiotMaterial``.
* ``lattice_theory`` closed forms: hexagonal packing of equal disks (K2D, G), regular throat networks
  (permeability), the Kozeny-Carman trend.
* ``permeability``   steady Darcy flow on a pore network (periodic or walled) -> the 2x2 permeability tensor.
* ``rve_setup``      RVE preparation: settings, periodic (random, layered, hexagonal) packings, clones, relaxation.
* ``rve``            the RVE tests on a DEM packing: drained K and G, undrained Ku and B, unjacketed alpha,
  isochoric-injection M, Darcy k.
* ``ensemble``       seeds x RVE sizes through ``workflows.ensemble.run_ensemble``-compatible runners.

2D conventions (used everywhere in this package): every modulus is per unit thickness, plane strain;
``K`` is the in-plane (2D) bulk modulus ``K2D = lambda + G`` (``sigma_m = K2D * eps_v`` with
``sigma_m = (sigma_xx + sigma_yy)/2`` and ``eps_v = eps_xx + eps_yy``), which is what the continuum side takes, so
no 3D Poisson ratio is guessed.  Compression is positive for stresses and pressures handed out by this package's
fitted curves; strains are positive in extension unless a curve says otherwise.
"""
from .properties import EffectiveProperties, biot_identity_errors

__all__ = ["EffectiveProperties", "biot_identity_errors"]
