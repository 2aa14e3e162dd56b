"""Error types of the continuum solver.

``SolverError`` (a ``RuntimeError``) is raised when a linear solve or a time step produces non-finite values or
does not reach its tolerance; ``MaterialError`` and ``BoundaryError`` are ``ValueError`` subclasses for bad input
(their message names the parameter, the bad value and the expected range with its unit).
"""
from __future__ import annotations


class SolverError(RuntimeError):
    """A linear solve or time step failed (non-finite values, no convergence); the message says why."""


class MaterialError(ValueError):
    """An impossible or inconsistent Biot material."""


class BoundaryError(ValueError):
    """A boundary condition that names a missing tag or carries a bad value."""


class MeshError(ValueError):
    """A mesh that cannot be read or lacks what the solver needs."""
