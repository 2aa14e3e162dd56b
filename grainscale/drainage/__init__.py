"""Quasi-static drainage with trapping on pore networks (conventional, periodic / infinite-acting, lattices,
networks from packings).

* :class:`Network` (network.py): the container every network source fills (``network_export.to_drainage_network``
  for packings, :func:`lattice_network` for square / cubic lattices).
* :func:`invasion_percolation` (invasion.py): IP with trapping -- priority queue of throat ranks, then a
  backward union-find (Masson & Pride 2014; Masson 2016).
* :func:`stepped_drainage` (stepped.py): pressure-stepped drainage with trapping -- one sort, a forward
  (access) and a backward (trapping) union-find; ``step`` (OpenPNM-like) or ``continuous`` trapping.
* Infinite-acting networks (Behseresht, Bryant & Sepehrnoori 2009): on a periodic network gas enters where it
  percolates and the wetting phase is trapped once its cluster stops wrapping the cell (``access="wrap"``,
  ``trapping="wrap"``); boundaries distort both ends of the Pc-S curve (Moura et al. 2015).
* Curves (curves.py): wetting saturation, connected wetting fraction, interfacial length (area in 3D),
  menisci (total and on the percolating wetting cluster).
* reference.py: brute-force and simple implementations used by the tests and the benchmark.
"""
from .curves import DrainageCurves, curves_from_states, ip_curves, stepped_curves
from .invasion import IPResult, invasion_percolation
from .lattice import lattice_network
from .network import Network
from .stepped import SteppedResult, default_pressures, stepped_drainage

__all__ = ["Network", "lattice_network", "invasion_percolation", "IPResult", "stepped_drainage", "SteppedResult",
           "default_pressures", "DrainageCurves", "stepped_curves", "ip_curves", "curves_from_states"]
