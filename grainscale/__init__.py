"""grainscale: 2D discrete elements (disks), pore networks, fluid coupling and drainage.

The DEM part (this package's ``state``, ``neighbours``, ``contacts``, ``bonds``, ``integrate``, ``walls``,
``periodic``, ``simulation``, ``packing``, ``gsd``, ``stress``, ``energy``, ``io``, ``labtests``,
``calibration``) implements the linear-spring / Coulomb contact model of Cundall & Strack (1979) as used in
PFC (Itasca PFC2D manual), with velocity-Verlet time stepping and Verlet neighbour lists.  The pore-fluid part
(``pore_network``, ``fluid_effect``, ``fluid_flow``, ``fluid_forces``) and quasi-static drainage
(``grainscale.drainage``) build on it.

Public names (``__all__``, see ``docs/API.md``)::

    from grainscale import GSD, ContactModel, make_packing, love_weber, wall_stress
    pk, sim = make_packing(300, GSD.lognormal(1e-3, 0.25), seed=1, model=ContactModel(kn=1e7), return_sim=True)

Importing the package is cheap: each public name imports its module on first use (PEP 562), so
``grainscale.make_packing`` is the same object as ``grainscale.packing.make_packing``.
"""
from importlib import import_module

from .errors import InstabilityError

# public name -> the module that defines it (relative to this package)
_EXPORTS = {
    # grains, walls, cells and the time loop
    "Grains": "state", "Walls": "state", "PeriodicCell": "state", "Simulation": "simulation",
    "ContactModel": "contacts", "LocalDamping": "integrate", "ViscousDamping": "integrate",
    "critical_dt": "integrate",
    # packings
    "GSD": "gsd", "Packing": "packing", "make_packing": "packing", "lattice_packing": "packing",
    "place_grains": "packing", "settle": "packing", "compact": "packing",
    # measures
    "love_weber": "stress", "wall_stress": "stress", "porosity": "stress", "void_ratio": "stress",
    "coordination_number": "stress", "fabric_tensor": "stress", "energy_report": "energy",
    # bonds and lab tests
    "bond_all_contacts": "bonds", "bond_state": "bonds", "broken_fraction": "bonds",
    "biaxial": "labtests", "BiaxialResult": "labtests", "oedometer": "labtests", "OedometerResult": "labtests",
    "calibrate": "calibration",
    # input / output
    "save_packing": "io", "load_packing": "io", "export_vtk": "io",
    # pore fluid
    "PoreNetwork": "pore_network", "build_network": "pore_network", "FluidEffect": "fluid_effect",
    "FlowSolver": "fluid_flow",
}
_SUBPACKAGES = ("drainage",)

__all__ = ["InstabilityError", *_EXPORTS, *_SUBPACKAGES]


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
    elif name in _SUBPACKAGES:
        value = import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
