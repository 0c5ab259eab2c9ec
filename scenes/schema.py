"""The scene schema: frozen dataclasses of a scene's tables and their strict conversion from TOML.

This layer is pure Python: it imports neither dolfinx, basix, ufl nor the geometry builders, so a
scene can be read, checked and rewritten anywhere (a study's driver, a notebook, CI without
FEniCSx).  What needs those libraries (the builder's dimensions and tag names, the quadrature
rule, the material laws) is checked by ``fem.scene.check_scene`` before anything is meshed.

Every field carries its unit in its name (``_mm``, ``_MPa``, ``_kPa``, ``_s``).  An unknown
key, a missing key or a value of the wrong type or range fails with one line naming the
field, e.g. ``scene.fidelity.fast.mesh_size_mm = -1 must be positive``.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any

from .errors import SceneError

# Pressure units accepted at the boundary; inside everything is MPa.
PRESSURE_UNITS_TO_MPA = {"MPa": 1.0, "kPa": 1e-3, "Pa": 1e-6, "mmHg": 133.322387415e-6, "psi": 6.894757e-3}
COMPONENTS = {"x": 0, "y": 1, "z": 2}
# The history column of the tangent's lowest eigenvalue ([solver] stability_eigenvalues > 0),
# which a [[stop]] may name like a QoI.
EIGENVALUE_COLUMN = "tangent_eigenvalue_min_MPa_mm2"
# ... and that of the modes antisymmetric about a mirror plane ([solver] stability_antisymmetric_bc).
ANTISYMMETRIC_EIGENVALUE_COLUMN = "tangent_eigenvalue_min_antisym_MPa_mm2"
# The number of the tangent's negative eigenvalues at each step (Sylvester's inertia, fem.stability),
# with the eigenvalue column's name for its column: "<eigenvalue column>" -> "<count column>".
NEGATIVE_COUNT_COLUMNS = {EIGENVALUE_COLUMN: "tangent_negative_eigenvalues",
                          ANTISYMMETRIC_EIGENVALUE_COLUMN: "tangent_negative_eigenvalues_antisym"}


def fail(where: str, msg: str) -> typing.NoReturn:
    raise SceneError(f"{where}: {msg}")


def positive(where: str, v: float) -> None:
    if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        fail(where, f"{v!r} must be a positive number")


# --------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------
# the geometry keys a fidelity may set for itself (Fidelity.mesh)
MESH_KEYS = ("axial_size_factor", "root_zone_mm", "tip_zone_mm", "zone_size_factor", "refine_parts")


@dataclass(frozen=True)
class Fidelity:
    mesh_size_mm: float
    degree: int = 2
    quadrature_degree: int = 4
    geometry_order: int = 2
    dt_initial: float = 0.1
    dt_min: float = 1e-4
    dt_max: float = 0.25
    # "displacement": u alone, P<degree>.  "mixed": u and the pressure p = U'(J) as two fields
    # (Taylor-Hood, P<degree> / P<degree - 1>, so degree 2): free of volumetric locking as
    # kappa/mu grows, and its tangent takes a Schur-complement preconditioner (linear = "gamg").
    formulation: str = "displacement"
    # The structured builders (actuator, cuff) give every grid interval refine x the divisions
    # mesh_size_mm gives it: nested uniform refinements that divide the thin layers too.
    refine: int = 1
    # Newton's relative residual tolerance for this fidelity (0: the scene's solver.rtol).  A
    # coarse mesh's discretization error is orders above what rtol = 1e-9 buys (docs/fidelity.md).
    newton_rtol: float = 0.0
    # The cell of the mesh: "tetrahedron" (six per grid box of a structured builder), or
    # "hexahedron" (the grid boxes themselves; the structured builders only, straight-sided):
    # degree 2 is then the 27-node Lagrange Q2, with Gauss-Jacobi quadrature (positive weights).
    cell: str = "tetrahedron"
    # The displacement's element family: "lagrange" (P<degree> on tetrahedra, Q<degree> on
    # hexahedra), or "serendipity" on hexahedra, degree 2: the 20-node brick, whose vertex DOFs are
    # values and whose edge DOFs are the displacement's means along the edges (integral moments).
    # On a structured grid it has about half the DOFs of Q2 (no face and cell nodes).
    element: str = "lagrange"
    # Meshing keys of a structured builder's geometry that this fidelity sets for itself
    # (MESH_KEYS: the actuator's axial_size_factor, its graded zones root_zone_mm, tip_zone_mm,
    # zone_size_factor, and refine_parts, one part of the grid divided alone), e.g.
    # mesh = { root_zone_mm = 1.0, tip_zone_mm = 1.0 }: one preset can grade the axis without
    # changing another's grid (docs/fidelity.md, "Graded zones").
    mesh: dict[str, Any] = field(default_factory=dict)

    def check(self, where: str) -> None:
        positive(f"{where}.mesh_size_mm", self.mesh_size_mm)
        for key, v in self.mesh.items():
            if key not in MESH_KEYS:
                fail(f"{where}.mesh.{key}", f"not a meshing key (expected one of {', '.join(MESH_KEYS)})")
            if key == "refine_parts":  # part = times (the builder checks the parts' names)
                if not isinstance(v, dict) or not all(isinstance(t, int) and not isinstance(t, bool) and 1 <= t <= 8
                                                      for t in v.values()):
                    fail(f"{where}.mesh.{key}", f"{v!r} must be a table of part = integer times in 1..8")
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                fail(f"{where}.mesh.{key}", f"{v!r} is not a finite number")
        if isinstance(self.refine, bool) or not isinstance(self.refine, int) or not 1 <= self.refine <= 8:
            fail(f"{where}.refine", f"{self.refine!r} must be an integer in 1..8")
        if not (self.newton_rtol == 0.0 or 1e-14 <= self.newton_rtol <= 1e-2):
            fail(f"{where}.newton_rtol", f"{self.newton_rtol} must be 0 (the solver's rtol) or in [1e-14, 1e-2]")
        if self.degree not in (1, 2):
            fail(f"{where}.degree", f"{self.degree} must be 1 or 2")
        if self.formulation not in ("displacement", "mixed"):
            fail(f"{where}.formulation", f"'{self.formulation}' must be 'displacement' or 'mixed'")
        if self.formulation == "mixed" and self.degree != 2:
            fail(f"{where}.degree", f"{self.degree}: the mixed formulation is Taylor-Hood P2/P1, give degree = 2")
        if not 1 <= self.quadrature_degree <= 8:
            fail(f"{where}.quadrature_degree", f"{self.quadrature_degree} must be in 1..8")
        if self.geometry_order not in (1, 2):
            fail(f"{where}.geometry_order", f"{self.geometry_order} must be 1 or 2")
        if self.cell not in ("tetrahedron", "hexahedron"):
            fail(f"{where}.cell", f"'{self.cell}' must be 'tetrahedron' or 'hexahedron'")
        if self.cell == "hexahedron" and self.geometry_order != 1:
            fail(f"{where}.geometry_order", f"{self.geometry_order}: hexahedra are built on the straight-sided grid "
                                            "boxes of a structured builder, give geometry_order = 1")
        if self.element not in ("lagrange", "serendipity"):
            fail(f"{where}.element", f"'{self.element}' must be 'lagrange' or 'serendipity'")
        if self.element == "serendipity":
            if self.cell != "hexahedron":
                fail(f"{where}.element", f"'serendipity' is the 20-node brick: give cell = 'hexahedron' "
                                         f"(not '{self.cell}')")
            if self.degree != 2:
                fail(f"{where}.degree", f"{self.degree}: the serendipity element is the 20-node brick, give degree = 2")
            if self.formulation != "displacement":
                fail(f"{where}.formulation", "'mixed' is Taylor-Hood on Lagrange elements; 'serendipity' takes "
                                             "the displacement formulation")
        for name in ("dt_initial", "dt_min", "dt_max"):
            positive(f"{where}.{name}", getattr(self, name))
        if not self.dt_min <= self.dt_initial <= self.dt_max:
            fail(where, f"need dt_min <= dt_initial <= dt_max, got {self.dt_min}, {self.dt_initial}, {self.dt_max}")


@dataclass(frozen=True)
class FiberSpec:
    """A fiber family: smeared modulus, direction field, and its tilt from the hoop toward the
    axis, given either as an angle (``pitch_deg``) or as the helix's axial advance per turn
    (``lead_mm``, negative for the other hand; the angle is atan(lead / perimeter) on the
    fiber wall, so the scene states the thread pitch, not a derived angle)."""

    E_MPa: float
    direction: str
    pitch_deg: float = 0.0
    lead_mm: float = 0.0
    tension_only: bool = True
    # The width, in I4 - 1, of a tension-only family's toe: the threads straighten over
    # 0 < I4 - 1 < toe_I4 and their stiffness rises linearly there (materials.laws.Fiber); 0, the
    # default, is the sharp kink.  Only for tension_only families.
    toe_I4: float = 0.0


@dataclass(frozen=True)
class MaterialSpec:
    law: str = ""
    preset: str = ""
    params: dict[str, Any] = field(default_factory=dict)
    kappa_MPa: float = 0.0
    kappa_over_mu: float = 0.0
    on_unstable: str = "warn"
    density_kg_m3: float = 0.0
    fibers: tuple[FiberSpec, ...] = ()
    # Multiplies every stress of the isotropic law (its moduli; kappa_over_mu follows).  1 for
    # a prediction; only the documented calibration protocol (docs/validation.md) sets it.
    stress_scale: float = 1.0
    # "displacement" or "mixed" for this region ("": the fidelity's formulation).  A mixed
    # fidelity or one mixed region puts the whole mesh on the Taylor-Hood (u, p) space; a
    # displacement region there keeps its U(J) in the momentum balance, and p is only the
    # projection of U'(J) on it.
    formulation: str = ""


@dataclass(frozen=True)
class PressureSpec:
    """Air in a cavity, in one of two modes of the same follower load p J F^-T N:
    ``control = "pressure"``: p(t) prescribed by ``path`` [[t, p]] in ``unit``;
    ``control = "volume"``: the added air volume of the device, ``added_volume_mL`` [[t, dV]],
    is prescribed and p is a global unknown (reported in ``unit``).  The device's air is
    ``volume_scale`` times the model's cavity (e.g. 4 for a quarter model); ``volume_axes`` as
    for the cavity_volume QoI."""

    surfaces: tuple[str, ...]
    path: tuple[tuple[float, float], ...] = ()
    unit: str = "kPa"
    control: str = "pressure"
    added_volume_mL: tuple[tuple[float, float], ...] = ()
    volume_scale: float = 1.0
    volume_axes: str = "xyz"  # 'xy' for a cavity between two planes z = const (see cavity_volume)

    @property
    def points(self) -> tuple[tuple[float, float], ...]:
        return self.path if self.control == "pressure" else self.added_volume_mL

    def added_volume_mm3(self, t: float) -> float:
        """Prescribed added air volume (mm^3, whole device) at t."""
        return 1e3 * _interpolate(self.added_volume_mL, t)

    def value_MPa(self, t: float) -> float:
        """Piecewise-linear pressure (MPa) at load parameter / time t."""
        return _interpolate(self.path, t) * PRESSURE_UNITS_TO_MPA[self.unit]


def _interpolate(pts: tuple[tuple[float, float], ...], t: float) -> float:
    """Piecewise-linear value of [[t, value], ...] at t (constant outside)."""
    if t <= pts[0][0]:
        return pts[0][1]
    for (t0, p0), (t1, p1) in zip(pts, pts[1:]):
        if t <= t1:
            w = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
            return p0 + w * (p1 - p0)
    return pts[-1][1]


@dataclass(frozen=True)
class BCSpec:
    """Homogeneous Dirichlet condition on tagged surfaces or on a named line of the geometry."""

    surfaces: tuple[str, ...] = ()
    line: str = ""
    fix: tuple[str, ...] = ("x", "y", "z")
    name: str = ""


@dataclass(frozen=True)
class QoISpec:
    name: str
    kind: str
    surface: str = ""
    axes: str = "xyz"
    unit: str = ""
    bc: str = ""  # the [[bc]] whose reaction a "reaction" QoI sums
    line: str = ""  # a named line of the geometry (line_deflection)
    scale: float = 1.0  # e.g. 2 for a force of a half model cut on its symmetry plane
    regions: tuple[str, ...] = ()  # the volumes a field QoI looks at (max_principal_strain); () = all
    at_mm: tuple[float, ...] = ()  # a reference point (x, y, z) (the sensor patch of an "interface" QoI)
    radius_mm: float = 0.0  # the patch's radius around at_mm


@dataclass(frozen=True)
class SolverSpec:
    # The linear solve of each Newton iteration (fem.petsc_options): "mumps" (LU), "gamg" (GMRES on
    # smoothed-aggregation AMG), "bddc" (FGMRES on BDDC over one subdomain per rank, fem.matis; the
    # displacement formulation only) or "auto" (by projected memory: MUMPS while it fits, then BDDC
    # where only BDDC's fits, GAMG beyond; fem.petsc_options.choose_linear).
    linear: str = "mumps"
    rtol: float = 1e-9
    atol: float = 1e-9
    max_it: int = 30
    line_search: str = "basic"
    # Reuse the factorized tangent at iteration k >= 2 when ||R_k|| <= ratio min(||R_0||, ||R_{k-1}||)
    # (a chord step where Newton already contracts fast); 0 rebuilds it every iteration.
    jacobian_reuse_ratio: float = 0.0
    # The load step grows by 1.5x after a solve of at most this many Newton iterations.
    easy_iterations: int = 5
    # The Newton initial guess of a load step: "secant" extrapolates the last two converged
    # states; "tangent" solves K du = -R(u_n, t_new) with the factorization the last step ended
    # with (a back-substitution, no assembly of K): the linearized response to the load
    # increment, which keeps stiff fibers near their linearized length where the secant's
    # extrapolated rotation stretches them; "none" starts from u_n.
    predictor: str = "secant"
    # The tangent's eigenvalues nearest zero computed after every converged step (fem.stability:
    # where the lowest crosses zero a limit or bifurcation point is recorded); 0 = none.
    stability_eigenvalues: int = 0
    # The name of a [[bc]] that is a mirror plane of the model (a half model's symmetry: one
    # fixed component, the plane's normal).  The eigenvalues are then also followed for the
    # modes antisymmetric about it, which the symmetric half model cannot show (its fixed
    # component freed, the other two fixed on the plane): sideways buckling at half-model cost.
    stability_antisymmetric_bc: str = ""
    # How the path is followed (fem.stepping): "load" steps the load parameter t, Newton at each
    # prescribed load (LoadSteps); "arc_length" steps the arc length in (u, t) and solves for t
    # (ArcLengthSteps, fem.bordered.ArcLengthNewton), which passes limit points of the load;
    # "volume" steps the prescribed added volume of the scene's volume-controlled cavity and
    # solves for its pressure (fem.bordered.VolumeControlledNewton), which passes pressure
    # maxima.  A scene with a [[pressure]] of control = "volume" takes "volume", and only it.
    continuation: str = "load"
    # Adaptive viscous regularization of load stepping (fem.loads.ViscousStabilization): a
    # Kelvin-Voigt viscosity eta0 in MPa s (s: the path's time unit), 0 = off.  eta is 0 until a
    # step fails; that step is tried again with eta0, a further failure doubles eta and halves
    # dt, and every converged step halves eta (0 below eta0/1000).  At a breakpoint and at the end
    # of the path a viscous state is solved again without viscosity, so that it is an equilibrium.
    stabilization_viscosity_MPa_s: float = 0.0
    petsc: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ReferenceSpec:
    kind: str
    qoi: str
    n_elements: int = 400


@dataclass(frozen=True)
class StopSpec:
    """End the ramp (as a success) once the QoI rises above / falls below a value."""

    qoi: str
    above: float | None = None
    below: float | None = None

    def reached(self, value: float) -> str | None:
        if self.above is not None and value > self.above:
            return f"stop criterion reached: {self.qoi} = {value:.6g} > {self.above:g}"
        if self.below is not None and value < self.below:
            return f"stop criterion reached: {self.qoi} = {value:.6g} < {self.below:g}"
        return None


@dataclass(frozen=True)
class ContactSpec:
    """Frictionless contact of a surface with a rigid plane normal to ``axis``, ``gap_mm`` beyond
    the surface's farthest point along +axis (the leg, seen from a flat cuff).

    Penalty method: a traction k <g>_+ along -axis on the reference surface, g the penetration
    of a surface point beyond the plane, k = ``penalty_MPa_per_mm``.  The penetration at a
    contact pressure p_c is p_c / k, so k sets the tolerance (k = 100 MPa/mm: 0.16 um at 120 mmHg).
    ``scale`` multiplies forces and areas of a model cut on symmetry planes.
    ``travel_mm`` [[t, d], ...]: the plane moves by d(t) towards the body (along -axis), a
    moving rigid plate that is then a load of the path like a pressure (empty: it stays)."""

    surface: str
    gap_mm: float
    penalty_MPa_per_mm: float
    axis: str = "z"
    kind: str = "plane"
    scale: float = 1.0
    travel_mm: tuple[tuple[float, float], ...] = ()

    def travel(self, t: float) -> float:
        """The plane's travel towards the body at t (mm; 0 for a plane that stays)."""
        return _interpolate(self.travel_mm, t) if self.travel_mm else 0.0

    def check(self, where: str) -> None:
        if self.kind != "plane":
            fail(f"{where}.kind", f"'{self.kind}' must be 'plane' (a rigid plane; the only obstacle so far)")
        if self.axis not in COMPONENTS:
            fail(f"{where}.axis", f"'{self.axis}' is not one of x, y, z")
        if not (math.isfinite(self.gap_mm) and self.gap_mm >= 0):
            fail(f"{where}.gap_mm", f"{self.gap_mm} must be a non-negative number")
        positive(f"{where}.penalty_MPa_per_mm", self.penalty_MPa_per_mm)
        positive(f"{where}.scale", self.scale)
        if self.travel_mm:
            ts = [t for t, _ in self.travel_mm]
            if len(ts) < 2 or ts[0] != 0.0 or any(t1 < t0 for t0, t1 in zip(ts, ts[1:])) or ts[-1] <= 0:
                fail(f"{where}.travel_mm", f"times {ts} must be two or more, start at 0 and not decrease")
            if not all(math.isfinite(v) for pt in self.travel_mm for v in pt):
                fail(f"{where}.travel_mm", "has a value that is not a finite number")


@dataclass(frozen=True)
class ImperfectionSpec:
    """A geometric imperfection: the reference geometry moved by ``amplitude_mm`` times a mode
    shape scaled to a largest nodal length of 1 (fem.imperfection).  ``mode`` is the .npz a run
    writes beside each critical mode (relative paths from the scene file's folder).  A mode of a
    half model is extended to the whole body by ``mirror`` (the axis normal to its symmetry
    plane) with its ``parity``: an antisymmetric mode (a sideways bifurcation) has Q phi(Q X) =
    -phi(X), a symmetric one Q phi(Q X) = phi(X), Q the reflection."""

    mode: str
    amplitude_mm: float
    mirror: str = ""
    parity: str = "antisymmetric"

    def check(self, where: str) -> None:
        if not self.mode.endswith(".npz"):
            fail(f"{where}.mode", f"'{self.mode}' must be a mode's .npz (written beside critical_mode_*.xdmf)")
        if not (math.isfinite(self.amplitude_mm) and self.amplitude_mm > 0.0):
            fail(f"{where}.amplitude_mm", f"{self.amplitude_mm} must be a positive length in mm")
        if self.mirror and self.mirror not in COMPONENTS:
            fail(f"{where}.mirror", f"'{self.mirror}' is not one of x, y, z (or '' for none)")
        if self.parity not in ("antisymmetric", "symmetric"):
            fail(f"{where}.parity", f"'{self.parity}' must be 'antisymmetric' or 'symmetric'")


@dataclass(frozen=True)
class Scene:
    name: str
    description: str
    default_fidelity: str
    geometry_builder: str
    geometry: dict[str, Any]
    materials: dict[str, MaterialSpec]
    pressures: tuple[PressureSpec, ...]
    bcs: tuple[BCSpec, ...]
    fidelities: dict[str, Fidelity]
    solver: SolverSpec
    qois: tuple[QoISpec, ...]
    gravity_m_s2: tuple[float, float, float] | None = None
    reference: ReferenceSpec | None = None
    stop: tuple[StopSpec, ...] = ()
    contact: ContactSpec | None = None
    imperfection: ImperfectionSpec | None = None
    source: str = ""  # the TOML text, for the sidecar
    path: str = ""
    data: dict[str, Any] = field(default_factory=dict)  # the resolved tables: `fem rerun` rebuilds from them
    # What the first column of the load paths is: "-" a load parameter, "s" time in seconds
    # (a quasi-static cycle); progress lines and messages say it with the loads' own units.
    time_unit: str = "-"

    @property
    def t_end(self) -> float:
        ends = [p.points[-1][0] for p in self.pressures]
        if self.contact is not None and self.contact.travel_mm:
            ends.append(self.contact.travel_mm[-1][0])
        return max(ends) if ends else 1.0

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """The kinks of every load path (the steps land on them)."""
        pts = [t for p in self.pressures for t, _ in p.points]
        if self.contact is not None:
            pts += [t for t, _ in self.contact.travel_mm]
        return tuple(pts)

    def describe(self, t: float) -> str:
        """The state of the loads at t in the scene's units, e.g. "p=22.5 kPa (t=0.5)" or
        "t=12 s: p=62.61 mmHg" (a volume-controlled cavity: its prescribed added volume)."""
        loads = []
        for i, p in enumerate(self.pressures):
            tag = "" if len(self.pressures) == 1 else str(i)
            if p.control == "pressure":
                loads.append(f"p{tag}={p.value_MPa(t) / PRESSURE_UNITS_TO_MPA[p.unit]:.4g} {p.unit}")
            else:
                loads.append(f"added volume{tag}={p.added_volume_mm3(t) / 1e3:.4g} mL")
        if self.contact is not None and self.contact.travel_mm:
            loads.append(f"plate travel={self.contact.travel(t):.4g} mm")
        elif not self.pressures:
            loads.append(f"gravity x {t / self.t_end:.4g}")
        if self.time_unit == "s":
            return f"t={t:.4g} s: " + ", ".join(loads)
        return ", ".join(loads) + f" (t={t:.4g})"

    def time_axis(self) -> str:
        """The quantity a field file's time axis carries: the time of a cycle, else the first
        load's prescribed value (pressure or added volume) when its path strictly increases
        (a ramp), else t."""
        if self.time_unit == "s" or not self.pressures:
            return "t_s" if self.time_unit == "s" else "t"
        p = self.pressures[0]
        values = [v for _, v in p.points]
        if all(b > a for a, b in zip(values, values[1:])):
            return f"p_{p.unit}" if p.control == "pressure" else "added_volume_mL"
        return "t"

    def time_value(self, t: float) -> float:
        """The value of ``time_axis()`` at t."""
        axis = self.time_axis()
        if axis.startswith("p_"):
            p = self.pressures[0]
            return p.value_MPa(t) / PRESSURE_UNITS_TO_MPA[p.unit]
        if axis == "added_volume_mL":
            return self.pressures[0].added_volume_mm3(t) / 1e3
        return t

    def mesh_geometry(self, fid: Fidelity) -> dict[str, Any]:
        """The builder's dimensions for meshing at ``fid``: the geometry, with the meshing keys
        the fidelity sets for itself (``Fidelity.mesh``)."""
        # the numbers as floats; refine_parts, a table of part = times, as it is
        mesh = {k: v if isinstance(v, dict) else float(v) for k, v in fid.mesh.items()}
        return {**self.geometry, **mesh} if fid.mesh else self.geometry

    def fidelity(self, name: str | None) -> Fidelity:
        key = name or self.default_fidelity
        if key not in self.fidelities:
            raise SceneError(f"--fidelity {key}: scene '{self.name}' defines {', '.join(sorted(self.fidelities))}")
        return self.fidelities[key]


# --------------------------------------------------------------------------------------
# Strict conversion of TOML tables into the dataclasses above
# --------------------------------------------------------------------------------------
def coerce(where: str, tp: Any, value: Any) -> Any:
    origin = typing.get_origin(tp)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail(where, f"{value!r} is not a number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            fail(where, f"{value!r} is not an integer")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            fail(where, f"{value!r} is not true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            fail(where, f"{value!r} is not a string")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list):
            fail(where, f"{value!r} is not a list")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(coerce(f"{where}[{i}]", args[0], v) for i, v in enumerate(value))
        if len(value) != len(args):
            fail(where, f"needs {len(args)} entries, got {len(value)}")
        return tuple(coerce(f"{where}[{i}]", a, v) for i, (a, v) in enumerate(zip(args, value)))
    if origin is dict:
        if not isinstance(value, dict):
            fail(where, f"{value!r} is not a table")
        return dict(value)
    if dataclasses.is_dataclass(tp):
        return build_table(where, tp, value)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in typing.get_args(tp) if a is not type(None)]
        return coerce(where, inner[0], value)
    raise TypeError(f"unsupported field type {tp}")  # a bug in this module, not bad input


def build_table(where: str, cls: type, table: Any) -> Any:
    if not isinstance(table, dict):
        fail(where, f"{table!r} is not a table")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in table:
        if key not in fields:
            fail(f"{where}.{key}", f"unknown key (expected one of {', '.join(fields)})")
    kwargs = {}
    for name, f in fields.items():
        if name in table:
            kwargs[name] = coerce(f"{where}.{name}", hints[name], table[name])
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            fail(f"{where}.{name}", "missing")
    return cls(**kwargs)


def material_spec(where: str, table: dict[str, Any]) -> MaterialSpec:
    if not isinstance(table, dict):
        fail(where, "is not a table")
    known = {f.name for f in dataclasses.fields(MaterialSpec)} - {"params"}
    params = {k: v for k, v in table.items() if k not in known}
    spec = build_table(where, MaterialSpec, {k: v for k, v in table.items() if k in known})
    spec = dataclasses.replace(spec, params=params)
    if bool(spec.law) == bool(spec.preset):
        fail(where, "give exactly one of 'law' (with its parameters) or 'preset'")
    if spec.preset and params:
        fail(f"{where}.{next(iter(params))}", "parameters cannot be combined with a preset")
    if spec.on_unstable not in ("warn", "refuse"):
        fail(f"{where}.on_unstable", f"'{spec.on_unstable}' must be 'warn' or 'refuse'")
    if spec.formulation not in ("", "displacement", "mixed"):
        fail(f"{where}.formulation", f"'{spec.formulation}' must be 'displacement' or 'mixed'")
    if (spec.kappa_MPa > 0) == (spec.kappa_over_mu > 0):
        fail(where, "give exactly one positive 'kappa_MPa' or 'kappa_over_mu' (volumetric stiffness)")
    if spec.density_kg_m3 < 0:
        fail(f"{where}.density_kg_m3", f"{spec.density_kg_m3} must not be negative")
    if not (math.isfinite(spec.stress_scale) and 0.1 <= spec.stress_scale <= 10.0):
        fail(f"{where}.stress_scale", f"{spec.stress_scale} must be in [0.1, 10]")
    for i, fb in enumerate(spec.fibers):
        if not (fb.E_MPa >= 0 and math.isfinite(fb.E_MPa)):
            fail(f"{where}.fibers[{i}].E_MPa", f"{fb.E_MPa} must be a non-negative number")
        if not (math.isfinite(fb.pitch_deg) and math.isfinite(fb.lead_mm)):
            fail(f"{where}.fibers[{i}]", "pitch_deg and lead_mm must be finite numbers")
        if fb.pitch_deg and fb.lead_mm:
            fail(f"{where}.fibers[{i}].lead_mm", "give either pitch_deg or lead_mm, not both")
        if not (math.isfinite(fb.toe_I4) and 0.0 <= fb.toe_I4 <= 0.05):
            fail(f"{where}.fibers[{i}].toe_I4", f"{fb.toe_I4} must be in [0, 0.05] (a width in I4 - 1)")
        if fb.toe_I4 and not fb.tension_only:
            fail(f"{where}.fibers[{i}].toe_I4", "a toe is for a tension_only family")
    return spec
