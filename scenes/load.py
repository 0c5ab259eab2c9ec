"""Reading a scene: TOML files, ``extends`` and ``append``, and the checks that need no FEM.

``scene_from_dict`` turns resolved tables into a :class:`~scenes.schema.Scene` and checks every
value and every reference between the scene's own tables (a stop criterion's QoI, units,
paths).  The geometry's dimensions stay a plain table here: their names, types and ranges
belong to the builder, and ``fem.scene.check_scene`` checks them.
"""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Any

from .errors import SceneError
from .schema import (
    ANTISYMMETRIC_EIGENVALUE_COLUMN,
    COMPONENTS,
    EIGENVALUE_COLUMN,
    NEGATIVE_COUNT_COLUMNS,
    PRESSURE_UNITS_TO_MPA,
    BCSpec,
    ContactSpec,
    Fidelity,
    ImperfectionSpec,
    PressureSpec,
    QoISpec,
    ReferenceSpec,
    Scene,
    SolverSpec,
    StopSpec,
    build_table,
    coerce,
    fail,
    material_spec,
    positive,
)


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file; raise SceneError with one line on any problem."""
    data, text = load_scene_data(path)
    return scene_from_dict(data, source=text, path=str(path))


def load_scene_data(path: str | Path, _chain: tuple[Path, ...] = ()) -> tuple[dict[str, Any], str]:
    """The scene's TOML tables with ``extends`` resolved, and the text of every file read.

    A scene may extend a base scene (a path relative to its own file), or a list of them, merged
    left to right (a case, then an overlay such as a full-model variant): tables merge key by
    key, any other value (lists included) replaces the base's, except the lists of tables that
    ``[scene] append = [...]`` names ("pressure", "bc", "qoi", "stop"): the child's entries are
    added to the base's.  A child without its own ``name`` is named after its file."""
    path = Path(path)
    real = path.resolve()
    if real in _chain:
        raise SceneError(f"{path}: scene.extends forms a cycle ({' -> '.join(p.name for p in (*_chain, real))})")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SceneError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise SceneError(f"{path}: not UTF-8 text (byte {exc.start}); save the scene as UTF-8") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: malformed TOML ({exc})") from None
    head = data.get("scene")
    base = head.pop("extends", None) if isinstance(head, dict) else None
    append = head.pop("append", []) if isinstance(head, dict) else []
    if not isinstance(append, list) or not all(a in _LISTS for a in append):
        raise SceneError(f"{path}: scene.scene.append = {append!r} must list some of {', '.join(_LISTS)}")
    if base is not None:
        own_name = isinstance(head, dict) and "name" in head
        bases = base if isinstance(base, list) else [base]
        if not bases:
            raise SceneError(f"{path}: scene.scene.extends = [] names no base scene")
        parent: dict[str, Any] = {}
        texts = []
        for b in bases:  # several bases merge left to right: a case, then overlays on it
            more, more_text = load_scene_data(path.parent / coerce("scene.scene.extends", str, b), (*_chain, real))
            parent = _merge(parent, more) if parent else more
            texts.append(f"# extends {b}\n{more_text}")
        data = _merge(parent, data, set(append))
        if not own_name:  # a child never inherits its parent's name (and so its result folder)
            data["scene"]["name"] = "".join(c if c.isalnum() or c in "-_" else "_" for c in path.stem)
        text = "\n".join(texts) + f"\n# ---- {path.name}\n{text}"
    return data, text


# Lists of tables a child scene may add to instead of replacing: [scene] append = ["bc", "qoi"]
_LISTS = ("pressure", "bc", "qoi", "stop")


def _merge(base: dict[str, Any], over: dict[str, Any], append: set[str] = frozenset(),
           _at: tuple[str, ...] = ()) -> dict[str, Any]:
    """``extends``: tables merge key by key; any other value replaces the base's, except the
    lists named in ``append``, which the child's entries extend.  A ``[fidelity.<name>]`` table
    that says ``like`` replaces the base's table of that name whole (``_resolve_like``)."""
    out = dict(base)
    for k, v in over.items():
        replaces = _at == ("fidelity",) and isinstance(v, dict) and "like" in v
        if isinstance(v, dict) and isinstance(out.get(k), dict) and not replaces:
            out[k] = _merge(out[k], v, _at=(*_at, k))
        elif k in append and isinstance(v, list) and isinstance(out.get(k), list):
            out[k] = out[k] + v
        else:
            out[k] = v
    return out


def _resolve_like(tables: dict[str, Any]) -> dict[str, Any]:
    """``[fidelity.<name>] like = "<other>"``: the fidelity is the scene's fidelity ``other``
    (itself resolved) with this table's keys merged over it (a ``mesh`` table key by key), so a
    scene that differs from another fidelity of its own in a few keys says only those.  In a
    scene that extends another, a table with ``like`` replaces the base's table of its name
    instead of merging into it (``_merge``): the block scenes' fast is the free scenes' fast_tet,
    not their fast with some keys changed."""
    done: dict[str, Any] = {}

    def resolved(name: str, chain: tuple[str, ...]) -> Any:
        if name in done:
            return done[name]
        table = tables[name]
        if not isinstance(table, dict) or "like" not in table:
            done[name] = table
            return table
        where, other = f"scene.fidelity.{name}.like", table["like"]
        if not isinstance(other, str) or other not in tables:
            fail(where, f"{other!r} is not a fidelity of this scene ({', '.join(tables)})")
        if other in (*chain, name):
            fail(where, f"forms a cycle ({' -> '.join((*chain, name, other))})")
        done[name] = _merge(resolved(other, (*chain, name)), {k: v for k, v in table.items() if k != "like"})
        return done[name]

    return {name: resolved(name, ()) for name in tables}


_TOP = {"scene", "geometry", "materials", "pressure", "bc", "fidelity", "solver", "qoi", "gravity", "reference", "stop",
        "contact", "imperfection"}


def scene_from_dict(data: dict[str, Any], source: str = "", path: str = "") -> Scene:
    for key in data:
        if key not in _TOP:
            fail(f"scene.{key}", f"unknown section (expected one of {', '.join(sorted(_TOP))})")
    head = data.get("scene")
    if not isinstance(head, dict):
        fail("scene.scene", "missing [scene] table with name, description, fidelity")
    for key in head:
        if key not in ("name", "description", "fidelity", "time_unit"):
            fail(f"scene.scene.{key}", "unknown key (expected name, description, fidelity, time_unit)")
    time_unit = coerce("scene.scene.time_unit", str, head.get("time_unit", "-"))
    if time_unit not in ("-", "s"):
        fail("scene.scene.time_unit", f"'{time_unit}' must be '-' (a load parameter) or 's' (seconds)")
    name = coerce("scene.scene.name", str, head.get("name", ""))
    if not name or not all(c.isalnum() or c in "-_" for c in name):
        fail("scene.scene.name", f"'{name}' must be a non-empty identifier of letters, digits, - and _")

    geo = dict(data.get("geometry") or {})
    bname = coerce("scene.geometry.builder", str, geo.pop("builder", ""))
    if not bname:
        fail("scene.geometry.builder", "missing (the name of a geometry builder, e.g. 'actuator')")
    if "mesh_size_mm" in geo:
        fail("scene.geometry.mesh_size_mm", "the mesh size belongs to [fidelity.<name>]")

    mats_raw = data.get("materials")
    if not isinstance(mats_raw, dict) or not mats_raw:
        fail("scene.materials", "needs one [materials.<region>] table per tagged volume")
    materials = {k: material_spec(f"scene.materials.{k}", v) for k, v in mats_raw.items()}

    pressures = tuple(build_table(f"scene.pressure[{i}]", PressureSpec, p)
                      for i, p in enumerate(data.get("pressure", [])))
    for i, p in enumerate(pressures):
        where = f"scene.pressure[{i}]"
        if p.unit not in PRESSURE_UNITS_TO_MPA:
            fail(f"{where}.unit", f"'{p.unit}' is not one of {', '.join(PRESSURE_UNITS_TO_MPA)}")
        if p.control not in ("pressure", "volume"):
            fail(f"{where}.control", f"'{p.control}' must be 'pressure' or 'volume'")
        key, other = ("path", "added_volume_mL") if p.control == "pressure" else ("added_volume_mL", "path")
        if getattr(p, other):
            fail(f"{where}.{other}", f"does not belong to control = '{p.control}' (give {key})")
        if len(p.points) < 2:
            fail(f"{where}.{key}", "needs at least two [t, value] points")
        ts = [t for t, _ in p.points]
        if ts[0] != 0.0 or any(t1 < t0 for t0, t1 in zip(ts, ts[1:])) or ts[-1] <= 0:
            fail(f"{where}.{key}", f"times {ts} must start at 0 and not decrease")
        if p.control == "volume" and p.points[0][1] != 0.0:
            fail(f"{where}.added_volume_mL", "must start from 0 added volume at t = 0")
        positive(f"{where}.volume_scale", p.volume_scale)
        if not p.volume_axes or any(a not in COMPONENTS for a in p.volume_axes):
            fail(f"{where}.volume_axes", f"'{p.volume_axes}' must be letters from xyz")
        if not p.surfaces:
            fail(f"{where}.surfaces", "is empty (name the surfaces the air presses on)")
        if not all(math.isfinite(v) for pt in p.points for v in pt):
            fail(f"{where}.{key}", "has a value that is not a finite number")
    if sum(p.control == "volume" for p in pressures) > 1:
        fail("scene.pressure", "at most one volume-controlled cavity per scene")
    bcs = tuple(build_table(f"scene.bc[{i}]", BCSpec, b_) for i, b_ in enumerate(data.get("bc", [])))
    for i, bc in enumerate(bcs):
        if bool(bc.surfaces) == bool(bc.line):
            fail(f"scene.bc[{i}]", "give either surfaces = [...] or line = \"...\"")
        if not bc.fix:
            fail(f"scene.bc[{i}].fix", "is empty (fix at least one of x, y, z)")
        for c in bc.fix:
            if c not in COMPONENTS:
                fail(f"scene.bc[{i}].fix", f"'{c}' is not one of x, y, z")
    fids_raw = data.get("fidelity")
    if not isinstance(fids_raw, dict) or not fids_raw:
        fail("scene.fidelity", "needs at least one [fidelity.<name>] table")
    fidelities = {k: build_table(f"scene.fidelity.{k}", Fidelity, v) for k, v in _resolve_like(fids_raw).items()}
    for k, f in fidelities.items():
        f.check(f"scene.fidelity.{k}")
    default_fid = coerce("scene.scene.fidelity", str, head.get("fidelity", next(iter(fidelities))))
    if default_fid not in fidelities:
        fail("scene.scene.fidelity", f"'{default_fid}' is not a defined fidelity ({', '.join(fidelities)})")
    solver = build_table("scene.solver", SolverSpec, data.get("solver", {}))
    if solver.linear not in ("mumps", "gamg", "auto", "bddc"):
        fail("scene.solver.linear", f"'{solver.linear}' must be 'mumps', 'gamg', 'bddc' or 'auto'")
    if solver.linear == "bddc":  # its subdomain matrices are of the displacement tangent (fem.matis)
        tables = (("fidelity", fidelities), ("materials", materials))
        mixed = [f"scene.{table}.{k}.formulation" for table, specs in tables
                 for k, spec in specs.items() if spec.formulation == "mixed"]
        if mixed:
            fail(mixed[0], "'mixed' with scene.solver.linear = 'bddc': BDDC is for the displacement formulation; "
                 "the mixed tangent takes 'mumps' or 'gamg'")
    if solver.line_search not in ("basic", "bt", "cp", "l2"):
        fail("scene.solver.line_search", f"'{solver.line_search}' must be one of basic, bt, cp, l2")
    if solver.max_it < 1:
        fail("scene.solver.max_it", f"{solver.max_it} must be at least 1")
    if not 1 <= solver.easy_iterations <= solver.max_it:
        fail("scene.solver.easy_iterations", f"{solver.easy_iterations} must be in [1, max_it = {solver.max_it}]")
    if solver.continuation not in ("load", "arc_length", "volume"):
        fail("scene.solver.continuation", f"'{solver.continuation}' must be 'load', 'arc_length' or 'volume'")
    eta = solver.stabilization_viscosity_MPa_s
    if not 0.0 <= eta <= 1e3:  # NaN fails the comparison too
        fail("scene.solver.stabilization_viscosity_MPa_s", f"{eta} must be in [0, 1e3] MPa s")
    if eta and solver.continuation != "load":
        fail("scene.solver.stabilization_viscosity_MPa_s",
             f"regularizes load steps; continuation = '{solver.continuation}' is not supported with it (use 'load')")
    if eta and solver.stability_eigenvalues:
        fail("scene.solver.stabilization_viscosity_MPa_s", "the stability monitor (stability_eigenvalues) would "
                                                           "read the viscous tangent; use one or the other")
    if not 0 <= solver.stability_eigenvalues <= 20:
        fail("scene.solver.stability_eigenvalues", f"{solver.stability_eigenvalues} must be in 0..20")
    if solver.stability_antisymmetric_bc:
        where = "scene.solver.stability_antisymmetric_bc"
        mirror = [bc for bc in bcs if bc.name == solver.stability_antisymmetric_bc]
        if not solver.stability_eigenvalues:
            fail(where, "needs stability_eigenvalues > 0 (the eigenvalues it follows)")
        if len(mirror) != 1:
            fail(where, f"'{solver.stability_antisymmetric_bc}' must name one [[bc]] "
                        f"({', '.join(bc.name for bc in bcs if bc.name) or 'no bc has a name'})")
        if mirror[0].line or len(mirror[0].fix) != 1:
            fail(where, f"[[bc]] '{mirror[0].name}' is not a mirror plane: it must fix one component on surfaces")
    if solver.predictor not in ("secant", "tangent", "quadratic", "none"):
        fail("scene.solver.predictor", f"'{solver.predictor}' must be 'secant', 'tangent', 'quadratic' or 'none'")
    if not 0.0 <= solver.jacobian_reuse_ratio < 1.0:
        fail("scene.solver.jacobian_reuse_ratio", f"{solver.jacobian_reuse_ratio} must be in [0, 1)")
    qois = tuple(build_table(f"scene.qoi[{i}]", QoISpec, q) for i, q in enumerate(data.get("qoi", [])))
    seen: set[str] = set()
    for i, q in enumerate(qois):
        if q.name in seen:
            fail(f"scene.qoi[{i}].name", f"'{q.name}' is declared twice (each QoI is one column)")
        seen.add(q.name)
    gravity = None
    if "gravity" in data:
        g = data["gravity"]
        if not isinstance(g, dict) or set(g) != {"g_m_s2"}:
            fail("scene.gravity", "must be a table with the single key g_m_s2 = [gx, gy, gz]")
        gravity = coerce("scene.gravity.g_m_s2", tuple[float, float, float], g["g_m_s2"])
    reference = build_table("scene.reference", ReferenceSpec, data["reference"]) if "reference" in data else None
    stop_raw = data.get("stop", [])
    if not isinstance(stop_raw, list):
        fail("scene.stop", "write stop criteria as [[stop]] tables")
    stop = tuple(build_table(f"scene.stop[{i}]", StopSpec, s) for i, s in enumerate(stop_raw))
    for i, st in enumerate(stop):
        if (st.above is None) == (st.below is None):
            fail(f"scene.stop[{i}]", "give exactly one of 'above' or 'below'")
        bound = st.above if st.above is not None else st.below
        if not math.isfinite(bound):
            fail(f"scene.stop[{i}].{'above' if st.above is not None else 'below'}", f"{bound} is not a finite number")
    volume = [i for i, p in enumerate(pressures) if p.control == "volume"]
    if solver.continuation == "arc_length" and volume:
        fail("scene.solver.continuation", "'arc_length' follows a prescribed pressure path; a volume-controlled "
                                          "cavity already passes pressure limit points (set 'volume')")
    if solver.continuation == "load" and volume:
        fail("scene.solver.continuation", f"scene.pressure[{volume[0]}] is volume-controlled: its path is "
                                          "followed by continuation = 'volume'")
    if solver.continuation == "volume" and not volume:
        fail("scene.solver.continuation", "'volume' needs a [[pressure]] with control = 'volume' (the cavity "
                                          "whose added volume is prescribed)")
    contact = build_table("scene.contact", ContactSpec, data["contact"]) if "contact" in data else None
    if not pressures and gravity is None and not (contact is not None and contact.travel_mm):
        fail("scene.pressure", "the scene has no load (give a [[pressure]], [gravity] or a moving [contact] plate)")
    if contact is not None:
        contact.check("scene.contact")
    imperfection = None
    if "imperfection" in data:
        imperfection = build_table("scene.imperfection", ImperfectionSpec, data["imperfection"])
        imperfection.check("scene.imperfection")
    columns = ([EIGENVALUE_COLUMN] if solver.stability_eigenvalues else []) + \
        ([ANTISYMMETRIC_EIGENVALUE_COLUMN] if solver.stability_antisymmetric_bc else [])
    qnames = {q.name for q in qois} | set(columns) | {NEGATIVE_COUNT_COLUMNS[c] for c in columns}
    checks = [("scene.reference.qoi", reference)] + [(f"scene.stop[{i}].qoi", s) for i, s in enumerate(stop)]
    for where, q in checks:
        if q is not None and q.qoi not in qnames:
            fail(where, f"'{q.qoi}' is not a declared [[qoi]] ({', '.join(sorted(qnames)) or 'none'})")
    return Scene(
        data=copy.deepcopy(data),
        name=name,
        description=coerce("scene.scene.description", str, head.get("description", "")),
        default_fidelity=default_fid,
        geometry_builder=bname,
        geometry=geo,
        materials=materials,
        pressures=pressures,
        bcs=bcs,
        fidelities=fidelities,
        solver=solver,
        qois=qois,
        gravity_m_s2=gravity,
        reference=reference,
        stop=stop,
        contact=contact,
        imperfection=imperfection,
        source=source,
        path=path,
        time_unit=time_unit,
    )


# The QoI kinds that read the displacement's nodal values (or locate nodes by their coordinates)
NODAL_QOIS = ("max_displacement", "span", "max_component", "contact", "line_deflection", "interface")


def check_element(scene: Scene, name: str) -> None:
    """What the fidelity ``name`` of ``scene`` cannot run with its element, before anything is
    meshed: the serendipity brick's edge DOFs are integral moments, not nodal values, so nothing
    that reads nodal values or finds DOFs by their coordinates.  Checked for the fidelity a run
    takes (``fem.scene.resolve_run``), so a scene may keep such a preset beside Lagrange ones."""
    if scene.fidelities[name].element != "serendipity":
        return
    where = f"scene.fidelity.{name}.element"
    for i, q in enumerate(scene.qois):
        if q.kind in NODAL_QOIS:
            fail(where, f"'serendipity' with scene.qoi[{i}].kind = '{q.kind}', which reads nodal values (the "
                        "20-node brick's edge DOFs are moments): use element = 'lagrange'")
    for i, bc in enumerate(scene.bcs):
        if bc.line:
            fail(where, f"'serendipity' with scene.bc[{i}].line, which finds its DOFs by their coordinates: "
                        "use element = 'lagrange'")
    if scene.contact is not None:
        fail(where, "'serendipity' with [contact], whose gap is read at the nodes: use element = 'lagrange'")
    for k, m in scene.materials.items():
        if m.formulation == "mixed":
            fail(where, f"'serendipity' with scene.materials.{k}.formulation = 'mixed' (Taylor-Hood on Lagrange "
                        "elements): use element = 'lagrange'")
    if scene.solver.linear != "mumps":
        fail(where, f"'serendipity' with scene.solver.linear = '{scene.solver.linear}': GAMG's rigid-body modes "
                    "and BDDC's corners are built from the DOFs' coordinates; give linear = 'mumps'")
