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


def test_several_bases_merge_left_to_right(tmp_path):
    """extends = [case, overlay]: the overlay's tables merge into the case's key by key and its
    lists replace the case's; the child comes last; the recorded text holds all three."""
    from scenes import load_scene

    (tmp_path / "overlay.toml").write_text('[geometry]\nsector_deg = 180.0\n[[bc]]\nsurfaces = ["bottom", "top"]\n'
                                           'fix = ["z"]\n[[bc]]\nsurfaces = ["sym_y"]\nfix = ["y"]\n')
    child = tmp_path / "child.toml"
    child.write_text(f'[scene]\nextends = ["{ROOT / "cases" / "tube_neohooke.toml"}", "overlay.toml"]\n'
                     '[geometry]\nheight_mm = 3.0\n')
    scene = load_scene(child)
    assert scene.geometry["sector_deg"] == 180.0 and scene.geometry["height_mm"] == 3.0
    assert scene.geometry["inner_radius_mm"] == 10.0  # from the case
    assert [b.surfaces for b in scene.bcs] == [("bottom", "top"), ("sym_y",)]  # the overlay's list
    assert scene.name == "child" and "# ---- overlay.toml" not in scene.source
    assert "[[bc]]" in scene.source and "tube_neohooke" in scene.source and "sector_deg = 180.0" in scene.source


def test_arc_length_refuses_a_volume_controlled_cavity(tmp_path):
    import pytest

    from scenes import SceneError, load_scene

    child = tmp_path / "arc.toml"
    child.write_text(f'[scene]\nextends = "{ROOT / "cases" / "sphere_volume.toml"}"\n[solver]\n'
                     'continuation = "arc_length"\n')
    with pytest.raises(SceneError, match=r"^scene.solver.continuation: 'arc_length' follows a prescribed"):
        load_scene(child)
