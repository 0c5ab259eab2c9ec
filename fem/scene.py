"""A scene made runnable: the pure schema (``scenes``) checked against what the FEM provides.

``scenes`` reads a file and checks everything the file alone can tell.  ``check_scene`` adds,
before anything is meshed or written, every check that needs the geometry builders, basix or
the material laws:

* the geometry table against the builder's keyword dimensions (names, types, finite values)
  and the builder's own ``validate``;
* every name a scene refers to against the tag names the builder declares for those
  dimensions: material regions (both ways), the surfaces of pressures, conditions, QoIs and
  contact, the lines of conditions and QoIs; the QoI kinds and what each kind needs; a
  reaction QoI's condition; the fiber direction fields;
* each fidelity's quadrature rule (a negative weight makes the discrete energy indefinite);
* the material laws (presets, parameters, ranges, the Drucker policy).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from pathlib import Path
from typing import Any

import scenes
from geometry import GeometryError
from geometry import builder as geometry_builder
from geometry.gmsh_io import TagNames, check_cell
from materials.resolve import resolve_material
from scenes import COMPONENTS, PRESSURE_UNITS_TO_MPA, Scene, SceneError  # noqa: F401  (re-exported)
from scenes.load import check_element
from scenes.schema import fail


def load_scene(path: str | Path) -> Scene:
    """Read, validate and cross-check a scene file; raise SceneError with one line on any problem."""
    return check_scene(scenes.load_scene(path))


def resolve_run(scene: Scene | str | Path, fidelity: str | None = None,
                petsc: dict[str, Any] | None = None) -> tuple[Scene, scenes.Fidelity, str]:
    """The scene (or the scene file, read by ``load_scene``) as a run at ``fidelity`` solves it:
    (scene, fidelity, its name).  The solver gets the extra PETSc options and the fidelity's own
    Newton tolerance (matched to its discretization error) if it has one.  ``fem run`` and every
    diagnostic that rebuilds a run's problem (``fem check-tangent --at``) resolve it here, so they
    agree on it."""
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    fid = scene.fidelity(fidelity)
    name = fidelity or scene.default_fidelity
    check_element(scene, name)
    solver = scene.solver
    if petsc:
        solver = dataclasses.replace(solver, petsc={**solver.petsc, **petsc})
    if fid.newton_rtol:
        solver = dataclasses.replace(solver, rtol=fid.newton_rtol)
    return dataclasses.replace(scene, solver=solver), fid, name


def scene_from_dict(data: dict[str, Any], source: str = "", path: str = "") -> Scene:
    """``scenes.scene_from_dict`` followed by ``check_scene``."""
    return check_scene(scenes.scene_from_dict(data, source=source, path=path))


def check_scene(scene: Scene) -> Scene:
    """Every check that needs the builders, basix or the laws; returns the scene with its
    geometry dimensions converted to the builder's types."""
    geo = _check_geometry(scene.geometry_builder, scene.geometry)
    scene = dataclasses.replace(scene, geometry=geo)
    b = geometry_builder(scene.geometry_builder)
    for name, fid in scene.fidelities.items():
        _check_quadrature(f"scene.fidelity.{name}.quadrature_degree", fid.quadrature_degree, fid.cell)
        try:  # the builder's own check, before anything is meshed
            check_cell(b, fid.cell, fid.geometry_order)
        except GeometryError as exc:
            raise SceneError(str(exc).replace("fidelity.", f"scene.fidelity.{name}.", 1)) from None
        if fid.mesh:  # the dimensions this fidelity meshes, checked by the builder too
            params = inspect.signature(b.validate).parameters
            for key in fid.mesh:
                if key not in params:
                    fail(f"scene.fidelity.{name}.mesh.{key}", f"geometry '{scene.geometry_builder}' has no such key")
            try:
                b.validate(**scene.mesh_geometry(fid))
            except ValueError as exc:
                raise SceneError(f"scene.fidelity.{name}.mesh: {exc}") from None
    _check_names(scene, builder_names(scene))
    for region, spec in scene.materials.items():
        resolve_material(region, spec)
    return scene


def builder_names(scene: Scene) -> TagNames:
    """The names the scene's builder declares for its dimensions."""
    return geometry_builder(scene.geometry_builder).names(**scene.geometry)


def _check_geometry(bname: str, table: dict[str, Any]) -> dict[str, Any]:
    try:
        b = geometry_builder(bname)
    except ValueError as exc:
        raise SceneError(f"scene.{exc}") from None
    params = inspect.signature(b.validate).parameters
    geo = dict(table)
    for key, val in table.items():
        where = f"scene.geometry.{key}"
        if key not in params:
            fail(where, f"unknown key for builder '{bname}' (expected {', '.join(params)})")
        default = params[key].default
        if isinstance(default, bool):
            if not isinstance(val, bool):
                fail(where, f"{val!r} is not true or false")
        elif isinstance(default, float):
            geo[key] = scenes.schema.coerce(where, float, val)
            if not math.isfinite(geo[key]):
                fail(where, f"{geo[key]} is not a finite number")
        elif isinstance(default, int):
            geo[key] = scenes.schema.coerce(where, int, val)
        elif isinstance(default, str):
            geo[key] = scenes.schema.coerce(where, str, val)
    try:
        b.validate(**geo)
    except ValueError as exc:
        raise SceneError(f"scene.{exc}") from None
    return geo


def _check_quadrature(where: str, degree: int, cell: str = "tetrahedron") -> None:
    import basix

    _, weights = basix.make_quadrature(getattr(basix.CellType, cell), degree)
    if weights.min() < 0:
        # basix 0.5's degree-3 rule is Keast's 5-point rule, weight -2/15 at the centroid:
        # the discrete energy is then no longer a positive sum, and Newton fails on it
        # (measured: the bending actuator's first 2.5 kPa step never converged).
        fail(where, f"{degree}: this {cell} rule has a negative weight, which makes the discrete energy "
                    "indefinite; use 2 or 4")


def _check_names(scene: Scene, names: TagNames) -> None:
    """Every region, surface and line a scene names exists for its geometry's dimensions."""
    from .fibers import FIELDS
    from .qoi import KIND_NEEDS, KINDS, check_interface

    have_s = f"geometry '{scene.geometry_builder}' has {', '.join(names.facets)}"
    for region in scene.materials:
        if region not in names.cells:
            fail(f"scene.materials.{region}", f"no such volume (geometry has {', '.join(names.cells)})")
    for region in names.cells:
        if region not in scene.materials:
            fail("scene.materials", f"volume '{region}' has no material")

    def surfaces(where: str, given: tuple[str, ...]) -> None:
        for s in given:
            if s not in names.facets:
                fail(where, f"no surface '{s}' ({have_s})")

    def line(where: str, name: str) -> None:
        if name not in names.lines:
            fail(where, f"no line '{name}' (geometry has {', '.join(names.lines) or 'none'})")

    for i, p in enumerate(scene.pressures):
        surfaces(f"scene.pressure[{i}].surfaces", p.surfaces)
    bc_names = set()
    for i, bc in enumerate(scene.bcs):
        surfaces(f"scene.bc[{i}].surfaces", bc.surfaces)
        if bc.line:
            line(f"scene.bc[{i}].line", bc.line)
        bc_names |= {(bc.name or f"bc{i}", c) for c in bc.fix}
    if scene.contact is not None:
        surfaces("scene.contact.surface", (scene.contact.surface,))
    for i, q in enumerate(scene.qois):
        where = f"scene.qoi[{i}]"
        if q.kind not in KINDS:
            fail(f"{where}.kind", f"unknown '{q.kind}' (known: {', '.join(KINDS)})")
        for need in KIND_NEEDS.get(q.kind, ()):
            if not getattr(q, need):
                fail(f"{where}.{need}", f"missing (a {q.kind} QoI needs its {need})")
        if q.surface:
            surfaces(f"{where}.surface", (q.surface,))
        if q.line:
            line(f"{where}.line", q.line)
        for r in q.regions:
            if r not in names.cells:
                fail(f"{where}.regions", f"no volume '{r}' (geometry has {', '.join(names.cells)})")
        if q.kind == "reaction" and (q.bc, q.axes) not in bc_names:
            fail(f"{where}.bc", f"no [[bc]] named '{q.bc}' fixing '{q.axes}'")
        if q.kind == "contact" and scene.contact is None:
            fail(where, "the scene has no [contact]")
        if q.kind == "pressure" and not scene.pressures:
            fail(where, "the scene has no [[pressure]] load")
        if q.kind == "pressure" and q.surface and not any(q.surface in p.surfaces for p in scene.pressures):
            loaded = sorted({f for p in scene.pressures for f in p.surfaces})
            fail(f"{where}.surface", f"no [[pressure]] load acts on '{q.surface}' (loaded: {', '.join(loaded)})")
        if q.kind == "interface":
            check_interface(q, where)
    for region, spec in scene.materials.items():
        for j, fb in enumerate(spec.fibers):
            where = f"scene.materials.{region}.fibers[{j}]"
            if fb.direction not in FIELDS:
                fail(f"{where}.direction", f"unknown field '{fb.direction}' (known: {', '.join(FIELDS)})")
            if fb.lead_mm and fb.direction != "square_hoop_x":
                fail(f"{where}.lead_mm", f"a helix lead needs direction 'square_hoop_x' (got '{fb.direction}')")
