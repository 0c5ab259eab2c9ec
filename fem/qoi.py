"""Quantities of interest: scalar functionals of the converged state, MPI-reduced.

Each kind compiles its forms once; ``evaluate()`` is called after every converged step.
"""

from __future__ import annotations

from collections.abc import Callable

import ufl
from dolfinx import fem
from mpi4py import MPI

from .errors import SceneError
from .problem import Mechanics
from .scene import COMPONENTS, QoISpec


def _surface(mech: Mechanics, spec: QoISpec, where: str) -> int:
    if spec.surface not in mech.facet_names:
        raise SceneError(f"{where}.surface: no surface '{spec.surface}' (geometry has {', '.join(mech.facet_names)})")
    return mech.facet_names[spec.surface]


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
    (i,) = _axes(spec, where) if len(spec.axes) == 1 else (None,)
    if i is None:
        raise SceneError(f"{where}.axes: mean_displacement needs exactly one axis")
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


def _pressure(mech: Mechanics, spec: QoISpec, where: str) -> Callable[[], float]:
    """The applied pressure of the first load, in the unit of its scene field."""
    from .scene import PRESSURE_UNITS_TO_MPA

    if not mech.pressures:
        raise SceneError(f"{where}: the scene has no [[pressure]] load")
    const, pspec = mech.pressures[0]
    return lambda: float(const.value) / PRESSURE_UNITS_TO_MPA[pspec.unit]


KINDS = {"mean_radius": _mean_radius, "mean_displacement": _mean_displacement,
         "max_displacement": _max_displacement, "pressure": _pressure}


def build_qois(mech: Mechanics) -> dict[str, Callable[[], float]]:
    out = {}
    for i, spec in enumerate(mech.scene.qois):
        where = f"scene.qoi[{i}]"
        if spec.kind not in KINDS:
            raise SceneError(f"{where}.kind: unknown '{spec.kind}' (known: {', '.join(KINDS)})")
        out[spec.name] = KINDS[spec.kind](mech, spec, where)
    return out
