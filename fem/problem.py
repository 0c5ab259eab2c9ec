"""The finite-strain boundary-value problem of a scene.

Stored energy (reference configuration, mm-N-MPa):
    Pi(u) = sum_regions int W_r(F) dX,
and the residual adds one term per load (fem.loads): the weight -s(t) int rho g . v dX, the
follower pressure of every pressurized surface p_s(t) int J F^-T N . v dA (the traction -p n da
of the air on the deformed wall, pulled back with Nanson's formula), the contact penalty, and
where a scene asks for it the viscous regularization of load stepping (Kelvin-Voigt, fem.loads):
    R(u; v, t) = dPi(u; v) + sum_k R_k(u; v, t).
The tangent is the Gateaux derivative of R, so it contains the (non-symmetric) load stiffness
of the follower pressure; ``Mechanics.load_vector`` is dR/dt.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import ufl
from dolfinx import fem
from dolfinx import mesh as dmesh
from mpi4py import MPI
from petsc4py import PETSc

from materials.energy import mixed_strain_energy, strain_energy
from materials.resolve import ResolvedMaterial, resolve_material
from scenes import COMPONENTS, Fidelity, Scene

from .errors import SceneError
from .fibers import fiber_direction
from .jit import configure as configure_jit
from .loads import (
    Contact,
    FollowerPressure,
    Gravity,
    LoadSet,
    ViscousStabilization,
    VolumeControl,
    cavity_volume_form,
    deformed_area_normal,
    follower_pressure,
)

# every form compiled from here on: -O2 -fno-math-errno (fem.jit)
configure_jit()

# a point within this of a rigid plane (mm, the coordinates' round-off) touches it: there the
# penalty's tangent and a moving plate's load vector are taken from the right (fem.loads.Contact)
TOUCH_MM = 1e-9


@dataclass
class Mechanics:
    mesh: dmesh.Mesh
    cell_tags: dmesh.MeshTags
    facet_tags: dmesh.MeshTags
    cell_names: dict[str, int]
    facet_names: dict[str, int]
    V: fem.FunctionSpace
    u: fem.Function
    F: ufl.core.expr.Expr
    R: ufl.Form
    dR: ufl.Form
    bcs: list
    materials: dict[str, ResolvedMaterial]
    energy_density: dict[str, ufl.core.expr.Expr]
    dx: ufl.Measure
    ds: ufl.Measure
    scene: Scene
    fidelity: Fidelity
    bc_dofs: dict[tuple[str, str], np.ndarray]
    lines: dict[str, dict[str, float]]
    volume_control: VolumeControl | None = None
    contact: Contact | None = None
    # stiffness fraction of slack tension-only threads: 1 only while the ramp solves its first
    # step (materials.laws.Fiber), None when the scene has no tension-only fibers
    slack: fem.Constant | None = None
    # The Newton unknown: u itself, or in the mixed formulation the pair (u, p) whose u-part
    # u_map picks (u is then its copy, see sync)
    state: fem.Function | None = None
    u_map: np.ndarray | None = None
    # tied interfaces measured by "interface" QoIs, (surface, receiving region) -> fem.interface.InterfaceFacets
    interfaces: dict[tuple[str, str], Any] = field(default_factory=dict)
    # every load as an object (fem.loads): set_load(t) drives them all, load_vector is dR/dt
    loads: LoadSet = field(default_factory=LoadSet)
    # the adaptive viscous stabilization of load stepping (scene.solver.stabilization_viscosity_MPa_s), or None
    stabilization: ViscousStabilization | None = None
    # the [[bc]] name (or bc<i>) of each entry of bcs
    bc_names: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.state is None:
            self.state = self.u

    @property
    def mixed(self) -> bool:
        return self.u_map is not None

    @property
    def element(self) -> str:
        """The element as the run's header and sidecar name it: P2 (tetrahedra) or Q2 (hexahedra),
        or P2-P1 mixed (naming the regions that keep the displacement formulation on the mixed
        space)."""
        if self.fidelity.element == "serendipity":
            return f"S{self.fidelity.degree}"
        k = "Q" if self.fidelity.cell == "hexahedron" else "P"
        if not self.mixed:
            return f"{k}{self.fidelity.degree}"
        plain = [n for n, m in self.scene.materials.items()
                 if (m.formulation or self.fidelity.formulation) == "displacement"]
        return f"{k}{self.fidelity.degree}-{k}1 mixed" + (f" ({', '.join(plain)}: displacement)" if plain else "")

    def sync(self) -> None:
        """Copy the displacement of the mixed state into u (nothing to do otherwise)."""
        if self.u_map is not None:
            self.u.x.array[:] = self.state.x.array[self.u_map]
            self.u.x.scatter_forward()

    def field_dofs(self) -> dict[str, np.ndarray]:
        """Global indices of the owned DOFs of each field of the state: {'u': ..., 'p': ...} in
        the mixed formulation (the fieldsplit's index sets), {} otherwise."""
        if self.u_map is None:
            return {}
        Wsp = self.state.function_space
        im = Wsp.dofmap.index_map
        out = {}
        for name, i in (("u", 0), ("p", 1)):
            sub, dofs = Wsp.sub(i).collapse()
            n_owned = sub.dofmap.index_map.size_local * sub.dofmap.index_map_bs
            local = np.asarray(dofs[:n_owned], dtype=np.int32)
            out[name] = im.local_to_global(local).astype(PETSc.IntType)  # in the collapsed space's order
        return out

    def antisymmetric_bcs(self, name: str) -> list:
        """The Dirichlet conditions of the modes antisymmetric about the mirror plane of [[bc]] ``name``.

        With Q the reflection on the plane (normal n), a field of the whole body is antisymmetric if
        Q u(Q X) = -u(X).  On the plane (Q X = X) its in-plane components vanish and u . n is free:
        the complement of the symmetric half model's u . n = 0.  The whole body's tangent at a
        symmetric state commutes with the reflection, so its eigenmodes split into symmetric and
        antisymmetric ones; the latter are those of the half model under these conditions (the
        other conditions unchanged), with the same eigenvalues (both Rayleigh quotients halve)."""
        spec = next(b for b in self.scene.bcs if b.name == name)
        bcs = [b for bc, b in zip(self.bc_names, self.bcs, strict=True) if bc != name]  # the others as they are
        fdim = self.mesh.topology.dim - 1
        facets = np.concatenate([self.facet_tags.find(self.facet_names[s]) for s in spec.surfaces])
        for comp, i in COMPONENTS.items():
            if comp not in spec.fix:
                bcs.append(zero_bc(self.V.sub(i), fdim, facets)[0])
        return bcs

    def set_load(self, t: float) -> None:
        """Every load at t (fem.loads): prescribed pressures their value, a volume-controlled
        cavity its target volume (its pressure is solved for), a ramped gravity its factor."""
        self.loads.set_load(t)

    @property
    def load_vector(self) -> ufl.Form | None:
        """dR/dt at the current state (the UFL form; None when no load depends on t)."""
        return self.loads.load_vector

    @property
    def pressures(self) -> list[tuple[fem.Constant, Any]]:
        """(pressure Constant in MPa, its scenes.PressureSpec) of every [[pressure]], in scene order:
        the prescribed ones and a volume-controlled cavity's unknown."""
        return [(load.p, load.spec) for load in self.loads.loads if isinstance(load, (FollowerPressure, VolumeControl))]

    def pressure_MPa(self) -> list[float]:
        return [float(c.value) for c, _ in self.pressures]

    @property
    def dofs(self) -> int:
        """The unknowns Newton solves for (u and p in the mixed formulation)."""
        space = self.state.function_space if self.state is not None else self.V
        im = space.dofmap.index_map
        return im.size_global * space.dofmap.index_map_bs

    def cauchy(self):
        """Cauchy stress sigma = J^-1 P F^T with P = dW/dF, per region (for output)."""
        Fv = ufl.variable(self.F)
        out = {}
        for name, mat in self.materials.items():
            W = strain_energy(Fv, mat.iso, mat.vol, self._fibers(mat))
            out[name] = ufl.diff(W, Fv) * Fv.T / ufl.det(Fv)
        return out

    def _fibers(self, mat: ResolvedMaterial):
        return region_fibers(mat, ufl.SpatialCoordinate(self.mesh), self.scene.geometry)


def region_fibers(mat: ResolvedMaterial, x, geometry: dict):
    """(law, unit direction a0(X)) of every fiber family of a region."""
    return [(fib, fiber_direction(spec.direction, x, spec.pitch_deg, geometry, spec.lead_mm))
            for fib, spec in mat.fibers]


def build_mechanics(scene: Scene, fidelity: Fidelity, mesh, cell_tags, facet_tags, tags,
                    materials: dict[str, ResolvedMaterial] | None = None) -> Mechanics:
    for region in scene.materials:
        if region not in tags.cells:
            raise SceneError(f"scene.materials.{region}: no such volume (geometry has {', '.join(tags.cells)})")
    for region in tags.cells:
        if region not in scene.materials:
            raise SceneError(f"scene.materials: volume '{region}' has no material")

    def facet_ids(where: str, names) -> list[int]:
        ids = []
        for n in names:
            if n not in tags.facets:
                raise SceneError(f"{where}: no surface '{n}' (geometry has {', '.join(tags.facets)})")
            ids.append(tags.facets[n])
        return ids

    # the formulation of each region: its own, or the fidelity's; a mixed fidelity or one mixed
    # region puts the whole mesh on the mixed space
    formulation = {name: spec.formulation or fidelity.formulation for name, spec in scene.materials.items()}
    mixed = fidelity.formulation == "mixed" or "mixed" in formulation.values()
    if mixed and fidelity.degree != 2:
        name = next(n for n, f in formulation.items() if f == "mixed")
        raise SceneError(f"scene.materials.{name}.formulation: 'mixed' is Taylor-Hood P2/P1, and the fidelity's "
                         f"degree is {fidelity.degree} (give degree = 2)")
    if mixed:
        _refuse_in_mixed(scene)
        # Taylor-Hood: u in P2, p in P1.  The Newton unknown is the pair w = (u, p); u, on the
        # collapsed displacement space, is its copy for everything that reads the displacement
        # (QoIs, fields), refreshed by Mechanics.sync at each converged state.
        cell = mesh.ufl_cell()
        W = fem.FunctionSpace(mesh, ufl.MixedElement([ufl.VectorElement("CG", cell, fidelity.degree),
                                                      ufl.FiniteElement("CG", cell, fidelity.degree - 1)]))
        state = fem.Function(W, name="state")
        V, u_map = W.sub(0).collapse()
        u = fem.Function(V, name="displacement_mm")
        disp, pressure_field = ufl.split(state)
        w_test = ufl.TestFunction(W)
        v = ufl.split(w_test)[0]
        d_state = ufl.TrialFunction(W)
        Vbc = W.sub(0)
    else:
        # the 20-node brick is basix's serendipity family ("S"); everything else Lagrange
        V = fem.VectorFunctionSpace(mesh, ("S" if fidelity.element == "serendipity" else "CG", fidelity.degree))
        u = fem.Function(V, name="displacement_mm")
        state, disp, pressure_field, u_map = u, u, None, None
        w_test = v = ufl.TestFunction(V)
        d_state = ufl.TrialFunction(V)
        Vbc = V
    md = {"quadrature_degree": fidelity.quadrature_degree}
    dx = ufl.Measure("dx", domain=mesh, subdomain_data=cell_tags, metadata=md)
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=facet_tags, metadata=md)
    F = ufl.variable(ufl.Identity(3) + ufl.grad(disp))
    x = ufl.SpatialCoordinate(mesh)

    if materials is None:
        materials = {name: resolve_material(name, spec) for name, spec in scene.materials.items()}
    Pi = 0
    densities = {}
    body = []  # (rho g, dx of the region) of every region with a density
    has_slack = any(f.tension_only for m in materials.values() for f, _ in m.fibers)
    slack = fem.Constant(mesh, PETSc.ScalarType(0.0)) if has_slack else None
    projections = []  # the p-rows of displacement regions on the mixed space
    for name, mat in materials.items():
        fibers = region_fibers(mat, x, scene.geometry)
        if formulation[name] == "mixed":
            Wd = mixed_strain_energy(F, pressure_field, mat.iso, mat.vol, fibers, slack)
        else:
            Wd = strain_energy(F, mat.iso, mat.vol, fibers, slack)
            if mixed:
                # U(J) stays in this region's momentum balance; its p-rows are those of the mixed
                # regions, (J - 1 - U*'(p)) q, so p is the projection of U'(J) here, continuous
                # with the mixed regions' p (as across any material interface of Taylor-Hood)
                pv = ufl.variable(pressure_field)
                J_p = 1.0 + ufl.diff(mat.vol.psi_vol_conjugate(pv), pv)
                projections.append((ufl.det(F) - J_p) * ufl.split(w_test)[1] * dx(tags.cells[name]))
        densities[name] = Wd
        Pi = Pi + Wd * dx(tags.cells[name])
        if scene.gravity_m_s2 is not None and mat.density_kg_m3 > 0:
            # rho g in N/mm^3: kg/m^3 * m/s^2 = N/m^3 = 1e-9 N/mm^3
            body.append((ufl.as_vector([1e-9 * mat.density_kg_m3 * g for g in scene.gravity_m_s2]),
                         dx(tags.cells[name])))
    R = ufl.derivative(Pi, state, w_test)
    for row in projections:
        R = R + row
    # The loads (fem.loads), each one term of R with its own parameter and dR/dt
    loads = LoadSet()
    if body:
        moving_plate = scene.contact is not None and bool(scene.contact.travel_mm)
        gravity = Gravity.on(mesh, body, v, scene.t_end, ramped=not scene.pressures and not moving_plate)
        loads.loads.append(gravity)
        R = R + gravity.residual
    N = ufl.FacetNormal(mesh)
    volume_control = None
    for i, spec in enumerate(scene.pressures):
        p = fem.Constant(mesh, PETSc.ScalarType(0.0))
        ids = facet_ids(f"scene.pressure[{i}].surfaces", spec.surfaces)
        walls = sum((ds(fid) for fid in ids[1:]), ds(ids[0]))
        if spec.control == "volume":
            vol = cavity_volume_form(u, F, N, walls, tuple(COMPONENTS[a] for a in spec.volume_axes))
            volume_control = VolumeControl(p, spec, fem.form(follower_pressure(1.0, F, N, v, walls)),
                                           fem.form(vol), fem.form(ufl.derivative(vol, u, v)), name=f"pressure[{i}]")
            loads.loads.append(volume_control)
            R = R + follower_pressure(p, F, N, v, walls)
        else:
            load = FollowerPressure.on(mesh, f"pressure[{i}]", spec, p, F, N, v, walls)
            loads.loads.append(load)
            R = R + load.residual
    contact = None
    if scene.contact is not None:
        cs = scene.contact
        fid = facet_ids("scene.contact.surface", [cs.surface])[0]
        axis = COMPONENTS[cs.axis]
        X = V.tabulate_dof_coordinates()[surface_nodes(V, facet_tags, fid), axis]
        top = mesh.comm.allreduce(float(X.max()) if X.size else -np.inf, op=MPI.MAX)
        plane0 = top + cs.gap_mm
        plane = fem.Constant(mesh, PETSc.ScalarType(plane0))  # moved by a plate's travel (fem.loads.Contact)
        rate = fem.Constant(mesh, PETSc.ScalarType(0.0))
        g = ufl.SpatialCoordinate(mesh)[axis] + u[axis] - plane
        # Penalty energy (k/2) <g>_+^2 per reference area: its variation is the traction k <g>_+
        # along -axis; its second variation k H(g) is the tangent (exact for Newton).
        g_pos = ufl.conditional(ufl.gt(g, 0.0), g, 0.0)
        Pi_c = 0.5 * cs.penalty_MPa_per_mm * g_pos ** 2 * ds(fid)
        R_c = ufl.derivative(Pi_c, u, v)
        R = R + R_c
        n = deformed_area_normal(F, N)
        # the travel's slope from the right: a plate moving in also presses where it just touches
        # (g = 0, to the round-off of the coordinates)
        touching = ufl.conditional(ufl.ge(g, -TOUCH_MM), 1.0, 0.0)
        travel_vector = cs.penalty_MPa_per_mm * touching * rate * v[axis] * ds(fid)
        contact = Contact(cs, axis, plane0, plane, rate, g, R_c, cs.penalty_MPa_per_mm * g_pos, ds(fid),
                          ufl.sqrt(ufl.dot(n, n)), travel_vector)
        loads.loads.append(contact)
    stabilization = None
    if scene.solver.stabilization_viscosity_MPa_s > 0.0:
        # the applied loads the viscous force is measured against (a moving plate may be the only one)
        applied = [ld.residual for ld in loads.loads if isinstance(ld, (FollowerPressure, Gravity, Contact))]
        stabilization = ViscousStabilization.on(scene.solver.stabilization_viscosity_MPa_s, u, v,
                                                ufl.Measure("dx", domain=mesh, metadata=md),
                                                sum(applied[1:], applied[0]))
        loads.loads.append(stabilization)
        R = R + stabilization.residual
    dR = ufl.derivative(R, state, d_state)
    if contact is not None:
        # at a point that just touches the plane (g = 0, to the coordinates' round-off) the
        # penalty's tangent k H(g) is taken from the right, k, as the travel's load vector is:
        # a plate moving in presses there, and the reference state of a plate that starts in
        # touch then has the plate's stiffness (arc length's first predictor needs it)
        g = contact.penetration
        touch = ufl.conditional(ufl.And(ufl.ge(g, -TOUCH_MM), ufl.le(g, 0.0)), 1.0, 0.0)
        du = ufl.split(d_state)[0] if mixed else d_state
        dR = dR + scene.contact.penalty_MPa_per_mm * touch * du[contact.axis] * v[contact.axis] * contact.ds

    fdim = mesh.topology.dim - 1
    mesh.topology.create_connectivity(fdim, mesh.topology.dim)
    bcs, bc_dofs, bc_names = [], {}, []
    for i, bc in enumerate(scene.bcs):
        if bc.line:
            marker = line_marker(f"scene.bc[{i}].line", bc.line, tags)
        else:
            facets = np.concatenate([facet_tags.find(fid)
                                     for fid in facet_ids(f"scene.bc[{i}].surfaces", bc.surfaces)])
        for comp in bc.fix:
            sub = Vbc.sub(COMPONENTS[comp])
            if bc.line:
                dofs = fem.locate_dofs_geometrical((sub, sub.collapse()[0]), marker)[0]
                bcs.append(fem.dirichletbc(PETSc.ScalarType(0.0), dofs, sub))
            else:
                condition, dofs = zero_bc(sub, fdim, facets)
                bcs.append(condition)
            bc_dofs[(bc.name or f"bc{i}", comp)] = dofs
            bc_names.append(bc.name or f"bc{i}")
    if volume_control is not None:
        volume_control.measure_reference(mesh.comm)
    # what reads the displacement after a solve sees u: in the mixed formulation F of the copy
    F_out = ufl.variable(ufl.Identity(3) + ufl.grad(u)) if mixed else F
    return Mechanics(mesh, cell_tags, facet_tags, dict(tags.cells), dict(tags.facets), V, u, F_out, R, dR, bcs,
                     materials, densities, dx, ds, scene, fidelity, bc_dofs, dict(tags.lines),
                     volume_control, contact, slack, state, np.asarray(u_map) if mixed else None, loads=loads,
                     stabilization=stabilization, bc_names=bc_names)


def _refuse_in_mixed(scene: Scene) -> None:
    """What the mixed formulation does not carry yet: one line naming the field."""
    where = "scene.fidelity.*.formulation = 'mixed'"
    if any(p.control == "volume" for p in scene.pressures):
        raise SceneError(f"{where}: a volume-controlled cavity is not supported with it yet (use 'displacement')")
    if scene.contact is not None:
        raise SceneError(f"{where}: [contact] is not supported with it yet (use 'displacement')")
    if scene.solver.stability_eigenvalues:
        raise SceneError(f"{where}: scene.solver.stability_eigenvalues needs the displacement formulation "
                         "(the mixed tangent is a saddle point: its lowest eigenvalue is not a stability test)")
    if scene.solver.stabilization_viscosity_MPa_s:
        raise SceneError(f"{where}: scene.solver.stabilization_viscosity_MPa_s is not supported with it yet "
                         "(use 'displacement')")
    if scene.solver.continuation != "load":
        raise SceneError(f"{where}: scene.solver.continuation = '{scene.solver.continuation}' is not supported "
                         "with it yet (use 'load')")


def zero_bc(sub: fem.FunctionSpace, fdim: int, facets: np.ndarray) -> tuple[Any, np.ndarray]:
    """u_i = 0 on ``facets`` for the component space ``sub``, and its DOFs (indices of the whole
    space).  A Lagrange element takes the constant 0.  The serendipity brick's edge DOFs are
    moments, which dolfinx does not set from a constant: its zero is a function on the collapsed
    component space (a moment of 0 is 0, so the condition is the same)."""
    if sub.ufl_element().family() == "S":
        collapsed = sub.collapse()[0]
        pair = fem.locate_dofs_topological((sub, collapsed), fdim, facets)
        return fem.dirichletbc(fem.Function(collapsed), pair, sub), pair[0]
    dofs = fem.locate_dofs_topological(sub, fdim, facets)
    return fem.dirichletbc(PETSc.ScalarType(0.0), dofs, sub), dofs


def surface_nodes(V: fem.FunctionSpace, facet_tags: dmesh.MeshTags, tag: int) -> np.ndarray:
    """The owned nodes (block dofs) of V on the facets tagged ``tag``."""
    mesh = V.mesh
    fdim = mesh.topology.dim - 1
    mesh.topology.create_connectivity(fdim, fdim + 1)
    nodes = fem.locate_dofs_topological(V, fdim, facet_tags.find(tag))
    return nodes[nodes < V.dofmap.index_map.size_local]


def line_marker(where: str, name: str, tags) -> object:
    """Locator of the points on a named straight line of the geometry, e.g. {"x": 105, "y": 0}."""
    if name not in tags.lines:
        raise SceneError(f"{where}: no line '{name}' (geometry has {', '.join(tags.lines) or 'none'})")
    fixed = [(COMPONENTS[a], v) for a, v in tags.lines[name].items()]
    return lambda x: np.logical_and.reduce([np.isclose(x[i], v, atol=1e-8) for i, v in fixed])
