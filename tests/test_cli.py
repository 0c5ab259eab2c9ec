"""The README's main job end to end: result folder with XDMF, CSV, JSON, sidecar and PNG."""

import json

import pytest

from conftest import cli


def test_run_writes_a_complete_result_folder(tmp_path):
    out = tmp_path / "tube"
    proc = cli("run", "cases/tube_neohooke.toml", "--out", str(out), "--petsc", "mat_mumps_icntl_14=90")
    assert proc.returncode == 0, proc.stderr
    for name in ("fields.xdmf", "fields.h5", "history.csv", "history.json", "sidecar.json", "deformed.png",
                 "final_state.vtu", "view.py"):
        assert (out / name).exists(), name
    side = json.loads((out / "sidecar.json").read_text())
    assert side["status"] == "completed" and side["ranks"] == 1
    assert side["versions"]["dolfinx"].startswith("0.5")
    assert side["mesh"]["dofs"] > 1000 and side["newton_iterations_total"] > 0
    assert side["solver"]["petsc_options"]["mat_mumps_icntl_14"] == "90"  # passed through
    assert "[materials.wall]" in side["scene_toml"]
    hist = json.loads((out / "history.json").read_text())
    assert hist["units"]["inner_radius_mm"] == "mm"
    assert hist["steps"][-1]["p0_kPa"] == pytest.approx(45.0)
    assert "step" in proc.stdout  # progress lines
    assert not list(tmp_path.glob("*.partial-*"))


@pytest.mark.parametrize("fmt", ["vtu", "inp", "msh"])
def test_mesh_export_keeps_tags(fmt, tmp_path):
    out = tmp_path / f"tube.{fmt}"
    proc = cli("mesh", "cases/tube_neohooke.toml", "--format", fmt, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    if fmt == "inp":
        text = out.read_text()
        assert "*ELEMENT, TYPE=C3D10, ELSET=wall" in text
        for surface in ("inner", "outer", "sym_x", "sym_y", "top", "bottom"):
            assert f"*NSET, NSET={surface}" in text
        assert "CPE" not in text  # no boundary elements in a 3D deck
        return
    import meshio

    m = meshio.read(out)
    assert any(c.type.startswith("tetra") for c in m.cells)
    assert "gmsh:physical" in m.cell_data


def test_check_tangent_command():
    proc = cli("check-tangent", "cases/tube_fiber.toml")
    assert proc.returncode == 0, proc.stderr
    err = float(proc.stdout.strip().split()[-1])
    assert err < 1e-6


def test_stability_command_names_the_a10_range():
    proc = cli("stability", "yeoh_a10", "yeoh_a15")
    assert proc.returncode == 0
    assert "yeoh_a10: uniaxial stretch" in proc.stdout and "yeoh_a15: stable" in proc.stdout
