"""What a user looks at: final_state.vtu (reference mesh + displacement), the full-body
mirror of a cut model, and the ParaView script, run under xvfb-run as a user would."""

import json
import shutil
import subprocess

import numpy as np
import pytest

from conftest import ROOT


@pytest.fixture(scope="module")
def tube_result(tmp_path_factory):
    from fem.run import run_scene

    out = tmp_path_factory.mktemp("view") / "tube"
    summary = run_scene(ROOT / "cases" / "tube_neohooke.toml", out=out, quiet=True, fields=True, render=True)
    assert summary.ok
    return out


def test_final_state_is_the_reference_mesh_plus_the_displacement(tube_result):
    """Warping once is right: the points are the reference ones (inner wall at r = 10 mm) and
    the inner wall's mean |X + u| is the run's inner radius."""
    import meshio

    m = meshio.read(tube_result / "final_state.vtu")
    r = np.hypot(m.points[:, 0], m.points[:, 1])
    inner = np.isclose(r, 10.0, atol=1e-6)
    assert inner.sum() > 20 and r.min() == pytest.approx(10.0, abs=1e-6)
    u = m.point_data["displacement_mm"]
    r_def = np.hypot(m.points[inner, 0] + u[inner, 0], m.points[inner, 1] + u[inner, 1])
    steps = json.loads((tube_result / "history.json").read_text())["steps"]
    assert r_def.mean() == pytest.approx(steps[-1]["inner_radius_mm"], rel=2e-3)
    side = json.loads((tube_result / "sidecar.json").read_text())
    assert sorted(side["view"]["mirror"]) == ["x", "y"] and side["fields_time_axis"] == "p_kPa"


def test_mirror_reflects_the_displacement_with_the_body(tube_result):
    """The quarter tube mirrored on x = 0 and y = 0: four parts; on each symmetry plane the
    displacement of a part and of its mirror image coincide (a continuous full-body field)."""
    import pyvista

    from fem.render import whole_body

    grid = pyvista.read(tube_result / "final_state.vtu")
    parts = whole_body(grid, ["x", "y"])
    assert len(parts) == 4
    X, U = np.asarray(parts[0].points), np.asarray(parts[0]["displacement_mm"])
    Xm, Um = np.asarray(parts[1].points), np.asarray(parts[1]["displacement_mm"])
    np.testing.assert_allclose(Xm[:, 0], -X[:, 0], atol=1e-12)
    np.testing.assert_allclose(Um[:, 0], -U[:, 0], atol=1e-12)
    on_plane = np.abs(X[:, 0]) < 1e-9
    assert on_plane.sum() > 10
    np.testing.assert_allclose(Um[on_plane], U[on_plane], atol=1e-9 * np.abs(U).max() + 1e-12)


@pytest.mark.serial  # its three tries all failed once beside the other worker's FEM runs (CI, 2 workers)
@pytest.mark.skipif(shutil.which("pvpython") is None or shutil.which("xvfb-run") is None,
                    reason="ParaView (pvpython) and xvfb-run are installed by make setup (Debian paraview, xvfb)")
def test_paraview_script_renders_the_vtu_and_the_series_alike(tube_result):
    """view.py under xvfb-run: from final_state.vtu and from the XDMF series' last time, two
    independent read paths of the same state give the same picture (mean pixel difference
    below 1 %), and the body fills a fair part of it."""
    from PIL import Image

    for args in ([], ["--series"]):
        for _ in range(3):
            proc = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24", "pvpython", "view.py", *args],
                                  cwd=tube_result, capture_output=True, text=True, timeout=300)
            # Under load, VTK here sometimes fails to open the fresh Xvfb display (measured: 2-3 in
            # 8 runs while two FEM runs compete for the cores).  That abort, and only that one, is
            # retried: it is the X server's, not the script's.
            if proc.returncode == 0 or "CreateAWindow" not in proc.stderr + proc.stdout and \
                    "bad X server connection" not in proc.stderr + proc.stdout:
                break
        assert proc.returncode == 0, proc.stderr[-2000:]
    a = np.asarray(Image.open(tube_result / "view.png").convert("RGB"), dtype=float)
    b = np.asarray(Image.open(tube_result / "view_series.png").convert("RGB"), dtype=float)
    assert a.shape == b.shape
    assert np.abs(a - b).mean() / 255 < 0.01
    background = a[5, 5]
    assert (np.abs(a - background).sum(axis=2) > 30).mean() > 0.1


@pytest.mark.mpi
def test_two_ranks_write_one_connected_final_state(tube_result, tmp_path):
    """Nodes on the partition boundary are merged: the 2-rank final_state.vtu has exactly the
    1-rank node count and the same displacement field."""
    import meshio

    from conftest import cli

    proc = cli("run", "cases/tube_neohooke.toml", "--out", str(tmp_path / "r2"), "--quiet", ranks=2)
    assert proc.returncode == 0, proc.stderr
    one, two = meshio.read(tube_result / "final_state.vtu"), meshio.read(tmp_path / "r2" / "final_state.vtu")
    assert two.points.shape == one.points.shape
    order1, order2 = np.lexsort(np.round(one.points, 6).T), np.lexsort(np.round(two.points, 6).T)
    np.testing.assert_allclose(two.points[order2], one.points[order1], atol=1e-12)
    np.testing.assert_allclose(two.point_data["displacement_mm"][order2], one.point_data["displacement_mm"][order1],
                               rtol=1e-6, atol=1e-9)


def test_a_cycle_keeps_its_top_in_peak_state(tmp_path):
    """A path that goes up and back down ends unloaded: the state worth looking at is its top.
    peak_state.vtu holds the step of the largest total pressure, the one the history gives the
    largest inner radius at; the sidecar says when."""
    import meshio

    from fem.run import run_scene

    from helpers import variant

    def cycle(d):
        top = d["pressure"][0]["path"][-1][1]
        d["pressure"][0]["path"] = [[0.0, 0.0], [0.5, top], [1.0, 0.0]]

    scene = variant("tube_neohooke", cycle)
    summary = run_scene(scene, out=tmp_path / "cycle", quiet=True, fields=True, render=False)
    assert summary.ok
    side = json.loads((tmp_path / "cycle" / "sidecar.json").read_text())
    steps = json.loads((tmp_path / "cycle" / "history.json").read_text())["steps"]
    top = max(steps, key=lambda s: s["inner_radius_mm"])
    assert side["peak_state"]["t"] == pytest.approx(0.5) == pytest.approx(top["t"])
    m = meshio.read(tmp_path / "cycle" / "peak_state.vtu")
    r = np.hypot(m.points[:, 0], m.points[:, 1])
    inner = np.isclose(r, 10.0, atol=1e-6)
    u = m.point_data["displacement_mm"]
    r_def = np.hypot(m.points[inner, 0] + u[inner, 0], m.points[inner, 1] + u[inner, 1])
    assert r_def.mean() == pytest.approx(top["inner_radius_mm"], rel=2e-3)
    assert not (tmp_path / "cycle" / "final_state.vtu").exists()  # no render asked


def test_a_ramp_without_render_keeps_its_last_state(tmp_path):
    """With no render there is no final_state.vtu, so a ramp whose largest pressure is its last
    step writes that state as peak_state.vtu (the leg study renders Model B's all-full state
    from it)."""
    from fem.run import run_scene

    summary = run_scene(ROOT / "cases" / "tube_neohooke.toml", out=tmp_path / "ramp", quiet=True, fields=True,
                        render=False)
    assert summary.ok
    side = json.loads((tmp_path / "ramp" / "sidecar.json").read_text())
    steps = json.loads((tmp_path / "ramp" / "history.json").read_text())["steps"]
    assert side["peak_state"]["step"] == len(steps)
    assert (tmp_path / "ramp" / "peak_state.vtu").exists() and not (tmp_path / "ramp" / "final_state.vtu").exists()
