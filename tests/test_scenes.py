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


def test_fidelity_like_takes_another_fidelity_whole(tmp_path):
    """[fidelity.<name>] like = "<other>": the other fidelity with this table's keys merged over it
    (its mesh table key by key); in a child scene it replaces the base's table of its name, so
    nothing of the base's own fast survives."""
    import dataclasses

    import pytest

    from scenes import SceneError, load_scene

    free = ROOT / "cases" / "bending" / "8-10-16_dragon_skin_10_free.toml"
    child = tmp_path / "child.toml"
    child.write_text(f'[scene]\nextends = "{free}"\n[fidelity.fast]\nlike = "fast_tet"\nquadrature_degree = 4\n'
                     'mesh = { axial_size_factor = 2.0 }\n')
    base, scene = load_scene(free), load_scene(child)
    fast, tet = scene.fidelities["fast"], base.fidelities["fast_tet"]
    assert base.fidelities["fast"].element == "serendipity"  # what a merge would have kept
    assert fast.element == "lagrange" and fast.cell == "tetrahedron" and fast.mesh_size_mm == tet.mesh_size_mm
    assert fast.quadrature_degree == 4 and tet.quadrature_degree == 2
    assert fast.mesh == {**tet.mesh, "axial_size_factor": 2.0} and tet.mesh["axial_size_factor"] == 3.0
    # the shipped block scenes say only like = "fast_tet" / "accurate_tet"
    block = load_scene(ROOT / "cases" / "bending" / "8-10-16_dragon_skin_10_block.toml")
    for name, other in (("fast", "fast_tet"), ("accurate", "accurate_tet")):
        assert dataclasses.asdict(block.fidelities[name]) == dataclasses.asdict(block.fidelities[other])
    for text, needle in (('like = "nonsense"', r"^scene.fidelity.fast.like: 'nonsense' is not a fidelity"),
                         ('like = "fast_tet"\n[fidelity.fast_tet]\nlike = "fast"',
                          r"^scene.fidelity.fast.*like: forms a cycle")):
        child.write_text(f'[scene]\nextends = "{free}"\n[fidelity.fast]\n{text}\n')
        with pytest.raises(SceneError, match=needle):
            load_scene(child)
