"""Quantities of interest: scalar functionals of the converged state, MPI-reduced.

Each kind compiles its forms once; ``evaluate()`` is called after every converged step.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from scenes import COMPONENTS, PRESSURE_UNITS_TO_MPA, QoISpec

from .errors import SceneError
from .problem import Mechanics, cavity_volume_form, deformed_area_normal, surface_nodes
from .quadrature import points as quadrature_points


def _surface(mech: Mechanics, spec: QoISpec, where: str) -> int:
    if spec.surface not in mech.facet_names:
        raise SceneError(f"{where}.surface: no surface '{spec.surface}' (geometry has {', '.join(mech.facet_names)})")
    return mech.facet_names[spec.surface]


def _single_axis(spec: QoISpec, where: str) -> int:
    if len(spec.axes) != 1 or spec.axes not in COMPONENTS:
        raise SceneError(f"{where}.axes: '{spec.axes}' must be exactly one of x, y, z for {spec.kind}")
    return COMPONENTS[spec.axes]


def _axes(spec: QoISpec, where: str) -> list[int]:
    if not spec.axes or any(a not in COMPONENTS for a in spec.axes):
        raise SceneError(f"{where}.axes: '{spec.axes}' must be letters from xyz")
    return [COMPONENTS[a] for a in spec.axes]


def _mean_radius(mech: Mechanics, spec: QoISpec, where: str) -> Callable[[], float]:
    """Mean over a surface (reference area weights) of the current distance from the axis/origin
    spanned by ``axes``: 'xy' for a tube about z, 'xyz' for a sphere about the origin."""
    ds = mech.ds(_surface(mech, spec, where))
    x = ufl.SpatialCoordinate(mech.mesh) + mech.u
    r = ufl.sqrt(sum(x[i] ** 2 for i in _axes(spec, where)))
    num, den = fem.form(r * ds), fem.form(1.0 * ds)
    comm = mech.mesh.comm
    area = comm.allreduce(fem.assemble_scalar(den), op=MPI.SUM)
    return lambda: comm.allreduce(fem.assemble_scalar(num), op=MPI.SUM) / area


def _mean_displacement(mech: Mechanics, spec: QoISpec, where: str) -> Callable[[], float]:
    ds = mech.ds(_surface(mech, spec, where))
    i = _single_axis(spec, where)
    num, den = fem.form(mech.u[i] * ds), fem.form(1.0 * ds)
    comm = mech.mesh.comm
    area = comm.allreduce(fem.assemble_scalar(den), op=MPI.SUM)
    return lambda: comm.allreduce(fem.assemble_scalar(num), op=MPI.SUM) / area


def _max_displacement(mech: Mechanics, spec: QoISpec, where: str) -> Callable[[], float]:
    comm = mech.mesh.comm
    n = mech.V.dofmap.index_map.size_local * 3

    def value() -> float:
        a = mech.u.x.array[:n].reshape(-1, 3)
        local = float((a ** 2).sum(axis=1).max() ** 0.5) if a.size else 0.0
        return comm.allreduce(local, op=MPI.MAX)

    return value


def _span(mech: Mechanics, spec: QoISpec, where: str) -> Callable[[], float]:
    """The deformed body's extent along one axis, max - min of x_i = X_i + u_i over the nodes
    of the displacement space (vertices and, for P2, edge midpoints), over ``regions`` if given:
    e.g. the lateral span of a bending actuator, whose experiments call it buckled once the span
    exceeds 1.5 x its width.  Of the model as meshed: a model cut on a symmetry plane normal to
    the axis needs its mirror image added by hand."""
    i = _single_axis(spec, where)
    comm = mech.mesh.comm
    n = mech.V.dofmap.index_map.size_local
    X = mech.V.tabulate_dof_coordinates()[:n, i]
    nodes = np.arange(n)
    if spec.regions:  # their names were checked before meshing (fem.scene.check_scene)
        cells = np.hstack([mech.cell_tags.find(mech.cell_names[r]) for r in spec.regions])
        dofs = np.unique(mech.V.dofmap.list.array.reshape(-1, mech.V.dofmap.dof_layout.num_dofs)[cells].ravel())
        nodes = dofs[dofs < n]

    def value() -> float:
        x = X[nodes] + mech.u.x.array.reshape(-1, 3)[nodes, i]
        hi = comm.allreduce(float(x.max()) if x.size else -math.inf, op=MPI.MAX)
        lo = comm.allreduce(float(x.min()) if x.size else math.inf, op=MPI.MIN)
        return hi - lo

    return value


def _pressure(mech: Mechanics, spec: QoISpec, where: str) -> Callable[[], float]:
    """The applied pressure of the first load, or of the load on ``surface`` if given (one
    chamber of several), in the unit of its scene field."""

    if not mech.pressures:
        raise SceneError(f"{where}: the scene has no [[pressure]] load")
    const, pspec = mech.pressures[0]
    if spec.surface:
        on = [(c, p) for c, p in mech.pressures if spec.surface in p.surfaces]
        if not on:
            loaded = sorted({f for _, p in mech.pressures for f in p.surfaces})
            raise SceneError(f"{where}.surface: no [[pressure]] load acts on '{spec.surface}' "
                             f"(loaded: {', '.join(loaded)})")
        const, pspec = on[0]
    return lambda: float(const.value) / PRESSURE_UNITS_TO_MPA[pspec.unit]


def _tip_angle(mech: Mechanics, spec: QoISpec, where: str) -> Callable[[], float]:
    """Rotation (deg) of a face's normal in the bending plane x-y, toward -y (the SCL side).

    The area-weighted deformed normal is int n da = int J F^-T N dA (Nanson), exact and
    additive over ranks; the angle is unwrapped step to step so it can pass 180 degrees."""
    ds = mech.ds(_surface(mech, spec, where))
    N = ufl.FacetNormal(mech.mesh)
    n = deformed_area_normal(mech.F, N)
    forms = [fem.form(n[i] * ds) for i in (0, 1)]
    comm = mech.mesh.comm
    state = {"prev": 0.0}

    def value() -> float:
        nx, ny = (comm.allreduce(fem.assemble_scalar(f), op=MPI.SUM) for f in forms)
        a = math.degrees(math.atan2(-ny, nx))
        a += 360.0 * round((state["prev"] - a) / 360.0)
        state["prev"] = a
        return a

    return value


def _reaction(mech: Mechanics, spec: QoISpec, where: str) -> Callable[[], float]:
    """Force (N) that a Dirichlet condition exerts on the solid along one axis, times ``scale``.

    At a constrained dof the residual R = f_int - f_ext is exactly the constraint force."""
    _single_axis(spec, where)
    key = (spec.bc, spec.axes)
    if key not in mech.bc_dofs:
        raise SceneError(f"{where}.bc: no [[bc]] named '{spec.bc}' fixing '{spec.axes}'")
    # bc_dofs and R index the Newton unknown's space (u, or (u, p) in the mixed formulation)
    space = mech.state.function_space
    owned = space.dofmap.index_map.size_local * space.dofmap.index_map_bs
    dofs = mech.bc_dofs[key]
    dofs = dofs[dofs < owned]
    R = fem.form(mech.R)
    comm = mech.mesh.comm

    def value() -> float:
        b = fpetsc.assemble_vector(R)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        local = float(b.array[dofs].sum())
        b.destroy()
        return spec.scale * comm.allreduce(local, op=MPI.SUM)

    return value


def _cavity_volume(mech: Mechanics, spec: QoISpec, where: str) -> Callable[[], float]:
    """Enclosed volume (mm^3, times ``scale``) of the cavity bounded by a wall surface, see
    ``problem.cavity_volume_form``: axes 'xyz' for a closed cavity, 'xy' for a cavity between
    two planes z = const (the walls then give the cross-section area times the height)."""
    form = fem.form(cavity_volume_form(mech.u, mech.F, ufl.FacetNormal(mech.mesh),
                                       mech.ds(_surface(mech, spec, where)), tuple(_axes(spec, where))))
    comm = mech.mesh.comm
    return lambda: spec.scale * comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)


def _max_component(mech: Mechanics, spec: QoISpec, where: str) -> Callable[[], float]:
    """Largest displacement component u_axis (mm, signed) over the nodes of a surface, e.g. the
    inflation height of a chamber's top face."""
    i = _single_axis(spec, where)
    nodes = surface_nodes(mech.V, mech.facet_tags, _surface(mech, spec, where))
    comm = mech.mesh.comm

    def value() -> float:
        a = mech.u.x.array.reshape(-1, 3)[nodes, i]
        return comm.allreduce(float(a.max()) if a.size else -math.inf, op=MPI.MAX)

    return value


def _max_principal_strain(mech: Mechanics, spec: QoISpec, where: str) -> Callable[[], float]:
    """Largest principal nominal strain lambda_max - 1 (-) over the quadrature points of the
    cells of ``regions`` (all regions if none): lambda_max^2 is the largest eigenvalue of
    C = F^T F.  A durability measure: silicones tear at a few hundred percent."""
    names = spec.regions or tuple(mech.cell_names)
    pts = quadrature_points(mech.mesh, mech.fidelity.quadrature_degree)
    expr = fem.Expression(mech.F.T * mech.F, pts)
    n_owned = mech.mesh.topology.index_map(3).size_local
    cells = np.concatenate([mech.cell_tags.find(mech.cell_names[r]) for r in names])
    cells = np.unique(cells[cells < n_owned]).astype(np.int32)
    comm = mech.mesh.comm

    def value() -> float:
        C = expr.eval(cells).reshape(-1, 3, 3) if cells.size else np.eye(3)[None]
        local = float(np.sqrt(np.linalg.eigvalsh(C)[:, -1].max()))
        return comm.allreduce(local, op=MPI.MAX) - 1.0

    return value


class ContactFacets:
    """Per owned cell with a contact-surface facet: (cells, deformed centroid (n x 3, mm),
    deformed area (mm^2), contact pressure (kPa) = int k <g>_+ dA / int da).  Integrals with a
    DG0 test function over the contact surface, so the pressure is the one the penalty's
    quadrature transmits (nodal gaps of P2 oscillate between its quadrature points).  The
    forms are compiled once; call after every converged step."""

    def __init__(self, mech: Mechanics) -> None:
        c = mech.contact
        Q = fem.FunctionSpace(mech.mesh, ("DG", 0))
        w = ufl.TestFunction(Q)
        x = ufl.SpatialCoordinate(mech.mesh) + mech.u
        self.forms = [fem.form(f * w * c.ds) for f in
                      (c.pressure, c.deformed_area, *(x[i] * c.deformed_area for i in range(3)))]
        self.n_owned = Q.dofmap.index_map.size_local

    def __call__(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        vals = []
        for f in self.forms:
            vec = fpetsc.assemble_vector(f)
            vals.append(vec.array[: self.n_owned].copy())  # DG0: a cell's facets integrate into that cell
            vec.destroy()
        force, area = vals[0], vals[1]
        cells = np.flatnonzero(area > 0)
        centroids = np.column_stack([v[cells] / area[cells] for v in vals[2:]])
        return cells, centroids, area[cells], 1e3 * force[cells] / area[cells]


def _contact(mech: Mechanics, spec: QoISpec, where: str) -> Callable[[], float]:
    """Contact with the rigid obstacle of [contact]: ``axes`` names the quantity:
    'force' (N, total normal force on the obstacle), 'area' (mm^2, deformed area in contact),
    'mean' (kPa, force / area), 'peak' (kPa, the largest facet pressure, see
    ``ContactFacets``), 'penetration' (mm, largest g at a node of the surface)."""
    c = mech.contact
    if c is None:
        raise SceneError(f"{where}: the scene has no [contact]")
    what = spec.axes
    if what not in ("force", "area", "mean", "peak", "penetration"):
        raise SceneError(f"{where}.axes: '{what}' must be force, area, mean, peak or penetration for contact")
    scale = c.spec.scale
    active = ufl.conditional(ufl.gt(c.penetration, 0.0), 1.0, 0.0)
    force = fem.form(c.pressure * c.ds)
    area = fem.form(active * c.deformed_area * c.ds)
    comm = mech.mesh.comm
    nodes = surface_nodes(mech.V, mech.facet_tags, mech.facet_names[c.spec.surface])
    X = mech.V.tabulate_dof_coordinates()[nodes, c.axis]

    def total(form) -> float:
        return scale * comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)

    def max_gap() -> float:
        g = X + mech.u.x.array.reshape(-1, 3)[nodes, c.axis] - float(c.plane.value)
        return comm.allreduce(float(g.max()) if g.size else -math.inf, op=MPI.MAX)

    if what == "force":
        return lambda: total(force)
    if what == "area":
        return lambda: total(area)
    if what == "mean":
        return lambda: (1e3 * total(force) / a) if (a := total(area)) > 0 else 0.0
    if what == "peak":
        facets = ContactFacets(mech)

        def peak() -> float:
            p = facets()[3]
            return comm.allreduce(float(p.max()) if p.size else 0.0, op=MPI.MAX)
        return peak
    return max_gap


INTERFACE_AXES = ("force", "area", "mean", "peak", "tensile_area", "force_x", "force_y", "force_z", "patch")


def check_interface(spec: QoISpec, where: str) -> None:
    """What an "interface" QoI needs besides its surface (checked before meshing too)."""
    if spec.axes not in INTERFACE_AXES:
        raise SceneError(f"{where}.axes: '{spec.axes}' must be one of {', '.join(INTERFACE_AXES)} for an interface")
    if len(spec.regions) != 1:
        raise SceneError(f"{where}.regions: give the one region that receives the pressure, e.g. [\"skin\"]")
    if spec.axes == "patch" and (len(spec.at_mm) != 3 or not spec.radius_mm > 0):
        raise SceneError(f"{where}.at_mm: a patch needs at_mm = [x, y, z] (mm) and radius_mm > 0")


def _interface(mech: Mechanics, spec: QoISpec, where: str) -> Callable[[], float]:
    """The pressure the region ``regions = [name]`` receives across the tied interior surface
    ``surface`` (``fem.interface``); ``axes`` names the quantity: 'force' (N, normal), 'area'
    (mm^2, deformed), 'mean' (kPa, force / area), 'peak' (kPa, largest facet pressure),
    'tensile_area' (mm^2 where the tie pulls), 'force_x|y|z' (N, the force vector's component),
    'patch' (kPa, mean over the facets within ``radius_mm`` of the reference point ``at_mm``: a
    pressure sensor on the skin).  ``scale`` multiplies forces and areas (symmetry)."""
    from .interface import InterfaceFacets

    check_interface(spec, where)
    patch = (np.asarray(spec.at_mm, dtype=float), spec.radius_mm) if spec.axes == "patch" else None
    key = (spec.surface, spec.regions[0])
    if key not in mech.interfaces:  # one set of compiled forms per interface, shared by its QoIs
        mech.interfaces[key] = InterfaceFacets(mech, spec.surface, spec.regions[0], where)
    facets = mech.interfaces[key]
    return lambda: facets.totals(spec.scale, patch)[spec.axes]


class LineDeflection:
    """Deformed positions of the nodes on a named line (the neutral line of a beam-like
    actuator): records every converged curve and returns the largest |u| normal to the line
    along ``axes`` (one axis, e.g. 'y')."""

    def __init__(self, mech: Mechanics, spec: QoISpec, where: str) -> None:
        axis = _single_axis(spec, where)
        from .problem import line_marker

        marker = line_marker(f"{where}.line", spec.line, mech)
        X = mech.V.tabulate_dof_coordinates()
        n_owned = mech.V.dofmap.index_map.size_local
        self.nodes = np.flatnonzero(marker(X[:n_owned].T))
        self.X = X[self.nodes]
        self.u, self.axis, self.comm = mech.u, axis, mech.mesh.comm
        self.curves: list[np.ndarray] = []

    def __call__(self) -> float:
        U = self.u.x.array.reshape(-1, 3)[self.nodes]
        parts = self.comm.allgather(np.hstack([self.X, U]))
        data = np.vstack(parts)
        data = data[np.argsort(data[:, 0])]
        self.curves.append(data)
        return float(np.abs(data[:, 3 + self.axis]).max()) if len(data) else 0.0


KINDS = {"mean_radius": _mean_radius, "mean_displacement": _mean_displacement,
         "max_displacement": _max_displacement, "pressure": _pressure, "tip_angle": _tip_angle,
         "reaction": _reaction, "line_deflection": LineDeflection, "cavity_volume": _cavity_volume,
         "max_component": _max_component, "contact": _contact, "max_principal_strain": _max_principal_strain,
         "span": _span, "interface": _interface}


# What each kind reads from its [[qoi]] table besides name and kind (checked before meshing).
KIND_NEEDS = {"mean_radius": ("surface",), "mean_displacement": ("surface",), "tip_angle": ("surface",),
              "reaction": ("bc",), "line_deflection": ("line",), "cavity_volume": ("surface",),
              "max_component": ("surface",), "interface": ("surface",)}


def build_qois(mech: Mechanics) -> dict[str, Callable[[], float]]:
    out = {}
    for i, spec in enumerate(mech.scene.qois):
        where = f"scene.qoi[{i}]"
        if spec.kind not in KINDS:
            raise SceneError(f"{where}.kind: unknown '{spec.kind}' (known: {', '.join(KINDS)})")
        out[spec.name] = KINDS[spec.kind](mech, spec, where)
    return out
