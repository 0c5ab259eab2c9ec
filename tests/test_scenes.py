"""The scene layer (scenes/) stands alone: reading and checking every shipped scene file imports
neither dolfinx, basix, ufl, Gmsh, PETSc nor the geometry or material packages."""

import subprocess
import sys

from conftest import ROOT

PROBE = """
import sys
from pathlib import Path
import scenes
for p in sorted(Path("cases").rglob("*.toml")):
    scenes.load_scene(p)
heavy = sorted({m.split(".")[0] for m in sys.modules} & {"dolfinx", "basix", "ufl", "gmsh", "petsc4py", "mpi4py",
                                                         "geometry", "materials", "fem"})
print(",".join(heavy) or "none")
"""


def test_scene_layer_imports_no_fem():
    proc = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "none", proc.stdout


def test_schema_errors_need_no_fem():
    """What the file alone can tell is refused by the schema layer already, with the field."""
    import pytest

    from scenes import SceneError, load_scene_data, scene_from_dict

    data, _ = load_scene_data(ROOT / "cases" / "tube_neohooke.toml")
    data["pressure"][0]["unit"] = "bar"
    with pytest.raises(SceneError, match=r"scene.pressure\[0\].unit"):
        scene_from_dict(data)
