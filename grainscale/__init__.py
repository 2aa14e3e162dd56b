"""grainscale: 2D discrete elements (disks), pore networks, fluid coupling and drainage.

The DEM part (this package's ``state``, ``neighbours``, ``contacts``, ``bonds``, ``integrate``, ``walls``,
``periodic``, ``simulation``, ``packing``, ``gsd``, ``stress``, ``energy``, ``io``, ``labtests``,
``calibration``) implements the linear-spring / Coulomb contact model of Cundall & Strack (1979) as used in
PFC (Itasca PFC2D manual), with velocity-Verlet time stepping and Verlet neighbour lists.

Importing the package is cheap: submodules are imported on demand.
"""
from .errors import InstabilityError

__all__ = ["InstabilityError"]
