"""grain2biot continuum: Taylor-Hood P2-P1 Biot consolidation on scikit-fem.

Public API::

    from continuum import (BiotMaterial, TaggedMesh, meshes, BiotProblem, Displacement, Traction, Drained, Flux,
                           RigidPlate, solve, Solution, analytic)
    mat = BiotMaterial.from_moduli(K=..., G=..., alpha=..., M=..., permeability=..., viscosity=...)  # K = K2D in 2D
    mesh = meshes.column(height, width=..., nx=..., ny=...)
    # Terzaghi's column: fixed base, lateral rollers (no horizontal displacement: a laterally confined, 1D
    # column; without them the column bulges and its pressure is not Terzaghi's), loaded and drained at the top
    bcs = [Displacement("bottom", "all", 0.0), Displacement("left", 0, 0.0), Displacement("right", 0, 0.0),
           Traction("top", normal=-q), Drained("top")]
    sol = solve(BiotProblem(mesh, {"all": mat}, bcs), times)   # sol.pressure (nt, np), sol.displacement (nt, np, dim)
    p_exact = analytic.terzaghi_pressure(sol.points[:, 1], t, mat, q, height)      # compare with sol.pressure

See ``docs/API.md`` for a runnable version with its error bound.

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

# stress-dependent (table) materials and the nonlinear column (continuum.tables, continuum.nonlinear,
# continuum.nonlinear_column)
from continuum.nonlinear import NonlinearSolution, TableProblem, solve_nonlinear  # noqa: E402
from continuum.nonlinear_column import ColumnResult, consolidate_column, geostatic_stress  # noqa: E402
from continuum.tables import StressTable, write_tables  # noqa: E402

__all__ += ["StressTable", "write_tables", "TableProblem", "solve_nonlinear", "NonlinearSolution",
            "consolidate_column", "ColumnResult", "geostatic_stress"]
