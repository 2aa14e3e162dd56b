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

Public names (``__all__``, see ``docs/API.md``)::

    from upscaling import RVESettings, random_periodic_packing, run_suite
    sim = random_periodic_packing(60, seed=0, settings=RVESettings())
    props, results = run_suite(sim, tests=("K", "G", "Ku", "alpha", "M", "k"))   # props: EffectiveProperties
    material = props.to_biot_material()                                          # a continuum.BiotMaterial

Each name but the cheap ``properties`` ones imports its module on first use (PEP 562).
"""
from importlib import import_module

from .properties import EffectiveProperties, biot_identity_errors, rigid_grain_biot, rigid_grain_errors

# public name -> the module that defines it (relative to this package)
_EXPORTS = {
    "RVESettings": "rve_setup", "RVETestResult": "rve", "TESTS": "rve", "run_suite": "rve",
    "random_periodic_packing": "rve_setup", "hex_packing_rve": "rve_setup", "save_rve": "rve_setup",
    "load_rve": "rve_setup", "drained_compression": "rve", "drained_shear": "rve",
    "undrained_compression": "rve", "unjacketed": "rve", "isochoric_injection": "rve",
    "darcy_permeability": "rve",
    "rve_sample": "ensemble", "run_rve_ensemble": "ensemble", "summarize": "ensemble",
    "convergence_table": "ensemble",
    "periodic_permeability": "permeability", "packing_permeability": "permeability",
    "hex_packing_moduli": "lattice_theory", "hex_packing_permeability": "lattice_theory",
    "kozeny_carman": "lattice_theory",
}

__all__ = ["EffectiveProperties", "biot_identity_errors", "rigid_grain_biot", "rigid_grain_errors", *_EXPORTS]


def __getattr__(name):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))

# the stress-path RVE protocol (``stress_path``) and its stress-dependent tables (``tables``), loaded on first use
_LAZY = {"SedimentPreparation": "stress_path", "StressPathSettings": "stress_path",
         "stress_path_sample": "stress_path", "run_stress_path_ensemble": "stress_path",
         "StressPathTables": "tables", "summarize_stress_path": "tables", "write_stress_tables": "tables",
         "read_stress_tables": "tables"}
__all__ += list(_LAZY)
_EXPORTS.update(_LAZY)          # one module __getattr__ (above) serves both tables
