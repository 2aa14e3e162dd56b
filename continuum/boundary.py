"""Boundary conditions of the Biot u-p problem.

Sign conventions (tension positive, outward normal n):

- ``Displacement(tag, component, value)``: u_c = value(t) [m] on the facets of ``tag``; component 0/1/2,
  "x"/"y"/"z" or "all".
- ``Traction(tag, normal=...)`` or ``Traction(tag, value=...)``: total traction t = sigma n [Pa] on the facets.
  ``normal`` is the normal component (t = normal * n; positive = tension, a compressive load q is
  ``normal=-q``); ``value`` is a traction vector, or a scalar taken as the normal component.  Either may be a
  number, a sequence, or a callable of time t [s].
- ``Drained(tag, pressure=0.0)``: p = pressure(t) [Pa] (Dirichlet).  Pressure not prescribed means no flow.
- ``Flux(tag, value)``: outward normal Darcy flux q.n = value(t) [m/s] (positive = out of the body; injection
  is negative).
- ``RigidPlate(tag, force, component=1)``: Mandel's rigid frictionless plate.  The displacement component
  ``component`` is uniform on the facets (one extra unknown U, the plate displacement) and the tangential
  components are free; ``force(t)`` [N/m in 2D, N in 3D] is the resultant force the plate applies on the body
  along +component (a compressive load from the top is negative).  The plate is impermeable unless the same
  tag is also ``Drained``.

The plate is imposed by static condensation: the plate DOFs are merged into one generalized DOF U whose
equation is the sum of their rows, so the virtual work of the resultant is ``force * dU`` (Cheng 2016, Sec. 7.8
for Mandel's problem).
"""
from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from continuum.errors import BoundaryError

__all__ = ["Displacement", "Traction", "Drained", "Flux", "RigidPlate", "evaluate", "component_index"]

_COMPONENTS = {"x": 0, "y": 1, "z": 2}


def evaluate(value, t: float):
    """Value of a BC at time t: a callable of t, or a constant (number or sequence)."""
    v = value(t) if callable(value) else value
    return v


def component_index(component, dim: int) -> list[int]:
    if isinstance(component, str):
        if component == "all":
            return list(range(dim))
        if component in _COMPONENTS and _COMPONENTS[component] < dim:
            return [_COMPONENTS[component]]
    elif isinstance(component, numbers.Integral) and 0 <= int(component) < dim:
        return [int(component)]
    raise BoundaryError(f"component = {component!r}: expected 0..{dim - 1}, "
                        f"{', '.join(repr(k) for k in list(_COMPONENTS)[:dim])} or 'all'")


@dataclass
class Displacement:
    tag: str
    component: Any = "all"
    value: Any = 0.0


@dataclass
class Traction:
    tag: str
    value: Any = None
    normal: Any = None

    def __post_init__(self):
        if (self.value is None) == (self.normal is None):
            raise BoundaryError(f"Traction({self.tag!r}): give exactly one of normal= (normal traction, Pa, "
                                f"tension positive) or value= (traction vector, Pa)")


@dataclass
class Drained:
    tag: str
    pressure: Any = 0.0


@dataclass
class Flux:
    tag: str
    value: Any = 0.0


@dataclass
class RigidPlate:
    tag: str
    force: Any = 0.0
    component: Any = 1


def check_tag(tag, available, what):
    if tag not in available:
        raise BoundaryError(f"{what} names boundary tag {tag!r}, which the mesh lacks; available boundary tags: "
                            f"{sorted(available)}")


def traction_split(bc: Traction, t: float, dim: int):
    """Return (normal_scalar, vector_or_None) of a Traction at time t."""
    if bc.normal is not None:
        v = evaluate(bc.normal, t)
        return float(v), None
    v = evaluate(bc.value, t)
    arr = np.atleast_1d(np.asarray(v, dtype=float))
    if arr.size == 1:
        return float(arr[0]), None
    if arr.size != dim:
        raise BoundaryError(f"Traction({bc.tag!r}).value = {v!r}: expected a scalar (normal traction, Pa) or a "
                            f"vector of {dim} components (Pa)")
    return 0.0, arr


def _finite(name, v):
    arr = np.asarray(v, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise BoundaryError(f"{name} = {v!r}: expected finite values")
    return arr


def displacement_values(bc: Displacement, t: float, comps: list[int]):
    v = _finite(f"Displacement({bc.tag!r}).value", evaluate(bc.value, t))
    if v.ndim == 0:
        return [float(v)] * len(comps)
    v = v.ravel()
    if v.size == len(comps):
        return [float(x) for x in v]
    raise BoundaryError(f"Displacement({bc.tag!r}).value = {v!r}: expected a scalar or {len(comps)} values (m)")

