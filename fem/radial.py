"""Exact reference for the inflation of a thick tube (plane strain) or sphere.

The deformation is radial, r = R + w(R), F = diag(r', r/R, 1) for the tube and
diag(r', r/R, r/R) for the sphere, so the 3D problem reduces to minimizing, per radian
(tube, per unit length) or per steradian (sphere),
    Pi(w) = int_A^B W(F) R^k dR - p (r_a^(k+1) - A^(k+1)) / (k+1),   k = 1 tube, 2 sphere,
with the *same* compressible energy W as the 3D model (isochoric law + volumetric +
circumferential fibers, I4 = (r/R)^2).  The last term is the work of the follower
pressure, which on a radial motion is p times the change of cavity volume.

This 1D problem is solved by high-order finite elements on a fine interval (P3, 400
elements by default) with the same Newton solver; ``tests/test_radial.py`` shows it is
converged to 1e-10, so the error of the 3D model against it is discretization error only.
It is the "1D radial solve of the compressible energy" option: it needs no
incompressible closed form, and it is the solution of exactly the energy the 3D FEM uses.
"""

from __future__ import annotations

import math

import numpy as np
import ufl
from dolfinx import fem
from dolfinx import mesh as dmesh
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from materials.energy import strain_energy
from materials.resolve import ResolvedMaterial
from scenes import SolverSpec

from .newton import NewtonSolver
from .stepping import ramp

# The residual of this 1D problem has a round-off floor near 1e-11 relative to its initial
# value, so convergence is judged on the Newton update (stol) instead.
_SPEC = SolverSpec(rtol=1e-12, atol=1e-14, max_it=50, petsc={"snes_stol": 1e-13})


def _radial_energy(material: ResolvedMaterial, A: float, B: float, k: int, n_elements: int, degree: int,
                   hoop_fiber: bool):
    """(mesh, V, w, v, Pi): the 1D space of the radial displacement w(R) and the wall's energy."""
    mesh = dmesh.create_interval(MPI.COMM_SELF, n_elements, [A, B])
    V = fem.FunctionSpace(mesh, ("CG", degree))
    w, v = fem.Function(V), ufl.TestFunction(V)
    R = ufl.SpatialCoordinate(mesh)[0]
    lam_t = (R + w) / R
    F = ufl.as_matrix([[1 + w.dx(0), 0, 0], [0, lam_t, 0], [0, 0, lam_t if k == 2 else 1.0]])
    # In the principal frame the hoop direction e_theta is the second axis.
    fibers = [(fib, ufl.as_vector((0.0, 1.0, 0.0))) for fib, _ in material.fibers] if hoop_fiber else []
    W = strain_energy(F, material.iso, material.vol, fibers)
    dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": 2 * degree + 4})
    return mesh, V, w, v, W * R ** k * dx


def radial_inflation(
    material: ResolvedMaterial,
    inner_radius_mm: float,
    outer_radius_mm: float,
    pressures_MPa: list[float],
    shape: str = "tube",
    n_elements: int = 400,
    degree: int = 3,
    hoop_fiber: bool = True,
) -> np.ndarray:
    """Deformed inner radius (mm) at each pressure of the increasing list ``pressures_MPa``;
    NaN from the first pressure above the exact pressure maximum on."""
    k = {"tube": 1, "sphere": 2}[shape]
    A, B = inner_radius_mm, outer_radius_mm
    mesh, V, w, v, Pi = _radial_energy(material, A, B, k, n_elements, degree, hoop_fiber)
    p = fem.Constant(mesh, PETSc.ScalarType(0.0))
    inner = dmesh.locate_entities_boundary(mesh, 0, lambda x: np.isclose(x[0], A))
    tags = dmesh.meshtags(mesh, 0, inner, np.full(len(inner), 1, dtype=np.int32))
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=tags)
    res = ufl.derivative(Pi, w, v) - p * (A + w) ** k * v * ds(1)
    solver = NewtonSolver(res, ufl.derivative(res, w, ufl.TrialFunction(V)), w, [], _SPEC)
    inner_dof = fem.locate_dofs_geometrical(V, lambda x: np.isclose(x[0], A))
    out = []
    p_now = 0.0
    for target in pressures_MPa:
        if target != p_now:
            start = p_now

            def set_load(t: float, start: float = start, target: float = target) -> None:
                p.value = start + t * (target - start)

            result = ramp(solver, set_load, 0.0, 1.0, 1.0, 1e-4, 1.0)
            if not result.completed:
                # Past the exact pressure maximum there is no radial state at this pressure (a 3D
                # model may overshoot the maximum by its discretization error): no reference.
                out += [math.nan] * (len(pressures_MPa) - len(out))
                break
            p_now = target
        out.append(A + float(w.x.array[inner_dof[0]]))
    return np.asarray(out)


def radial_pressure(
    material: ResolvedMaterial,
    inner_radius_mm: float,
    outer_radius_mm: float,
    deformed_inner_radii_mm: list[float],
    shape: str = "tube",
    n_elements: int = 400,
    degree: int = 3,
) -> np.ndarray:
    """Pressure (MPa) that holds the cavity at each deformed inner radius of the increasing list:
    the same 1D problem with the inner radius prescribed, p = (dPi/dw at R = A) / r_a^k.

    Radius control has no limit point, so this is the reference for volume-controlled scenes,
    which pass the pressure maximum of a neo-Hookean sphere."""
    k = {"tube": 1, "sphere": 2}[shape]
    A, B = inner_radius_mm, outer_radius_mm
    mesh, V, w, v, Pi = _radial_energy(material, A, B, k, n_elements, degree, True)
    res = ufl.derivative(Pi, w, v)
    inner_dof = fem.locate_dofs_geometrical(V, lambda x: np.isclose(x[0], A))
    w_a = fem.Constant(mesh, PETSc.ScalarType(0.0))
    bc = fem.dirichletbc(w_a, inner_dof, V)
    solver = NewtonSolver(res, ufl.derivative(res, w, ufl.TrialFunction(V)), w, [bc], _SPEC)
    form = fem.form(res)
    out, w_now = [], 0.0
    for r_a in deformed_inner_radii_mm:
        start, target = w_now, r_a - A

        def set_load(t: float, start: float = start, target: float = target) -> None:
            w_a.value = start + t * (target - start)

        result = ramp(solver, set_load, 0.0, 1.0, 1.0, 1e-4, 1.0)
        if not result.completed:
            raise RuntimeError(f"radial reference did not converge at r_a = {r_a} mm: {result.message}")
        w_now = target
        reaction = fpetsc.assemble_vector(form).array[inner_dof[0]]
        out.append(float(reaction) / r_a ** k)
    return np.asarray(out)


def reference_radius(shape: str, spec, V0_model_mm3: float, t: float, A: float) -> float:
    """Inner radius of the exact solution that encloses the prescribed volume at t.

    Measured relative to the model's own discrete cavity, r = A (V*/V0)^(1/k+1), so the
    discretization of the wall's shape (O(h^3) for quadratic geometry) does not enter."""
    ratio = 1.0 + spec.added_volume_mm3(t) / spec.volume_scale / V0_model_mm3
    return A * ratio ** (1.0 / 3.0 if shape == "sphere" else 0.5)
