"""Scenes as data: the schema of a scene file and its loading, free of dolfinx, basix, ufl and Gmsh.

``load_scene(path)`` here reads and checks what the file alone can tell; ``fem.scene.load_scene``
adds the checks against the geometry builder, the quadrature rule and the material laws, and is
what a run uses.
"""

from pathlib import Path

from .errors import SceneError
from .load import load_scene_data, scene_from_dict
from .schema import (
    ANTISYMMETRIC_EIGENVALUE_COLUMN,
    COMPONENTS,
    EIGENVALUE_COLUMN,
    NEGATIVE_COUNT_COLUMNS,
    PRESSURE_UNITS_TO_MPA,
    BCSpec,
    ContactSpec,
    FiberSpec,
    Fidelity,
    ImperfectionSpec,
    MaterialSpec,
    PressureSpec,
    QoISpec,
    ReferenceSpec,
    Scene,
    SolverSpec,
    StopSpec,
)

__all__ = ["ANTISYMMETRIC_EIGENVALUE_COLUMN", "COMPONENTS", "EIGENVALUE_COLUMN", "NEGATIVE_COUNT_COLUMNS",
           "PRESSURE_UNITS_TO_MPA",
           "BCSpec", "ContactSpec", "FiberSpec", "Fidelity", "ImperfectionSpec", "MaterialSpec",
           "PressureSpec", "QoISpec", "ReferenceSpec", "Scene", "SceneError", "SolverSpec", "StopSpec",
           "load_scene", "load_scene_data", "scene_from_dict"]


def load_scene(path: str | Path) -> Scene:
    """Read a scene file and check it as far as the schema can (no builder, no laws)."""
    data, text = load_scene_data(path)
    return scene_from_dict(data, source=text, path=str(path))
