"""grain2biot continuum: Taylor-Hood P2-P1 Biot consolidation on scikit-fem.

Public API::

    from continuum import (BiotMaterial, TaggedMesh, meshes, BiotProblem, Displacement, Traction, Drained, Flux,
                           RigidPlate, solve, Solution, analytic)
    mat = BiotMaterial.from_moduli(K=..., G=..., alpha=..., M=..., permeability=..., viscosity=...)  # K = K2D in 2D
    mesh = meshes.column(height, width=..., nx=..., ny=...)
    problem = BiotProblem(mesh, {"all": mat}, [Displacement("bottom", "all", 0.0), Traction("top", normal=-q),
                                               Drained("top")])
    sol = solve(problem, times)          # sol.pressure (nt, np), sol.displacement (nt, np, dim), sol.stats

Modules: material (BiotMaterial), meshes (TaggedMesh, generators, gmsh import), boundary (BCs), assembly
(BiotProblem, P2-P1 blocks), timestepping (solve, Solution), linear_solvers (SuperLU symmetric mode),
analytic (Terzaghi, Mandel; Cryer in analytic_cryer), xdmf (write_xdmf), iterative (Krylov path).
"""
from continuum import analytic, meshes
from continuum.assembly import BiotProblem, BiotSystem, assemble
from continuum.boundary import Displacement, Drained, Flux, RigidPlate, Traction
from continuum.errors import BoundaryError, MaterialError, MeshError, SolverError
from continuum.material import BiotMaterial
from continuum.meshes import TaggedMesh
from continuum.timestepping import Solution, solve
from continuum.xdmf import write_xdmf

__all__ = ["BiotMaterial", "TaggedMesh", "meshes", "BiotProblem", "BiotSystem", "assemble", "Displacement",
           "Traction", "Drained", "Flux", "RigidPlate", "solve", "Solution", "analytic", "SolverError",
           "MaterialError", "BoundaryError", "MeshError", "write_xdmf"]
