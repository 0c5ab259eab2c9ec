"""--out never loses a user's data: refused folders are untouched, an incomplete run never
replaces a complete result, a second run on the same folder is refused, a signal keeps the
converged steps, and a failure on rank 0 ends every rank."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from conftest import ROOT, cli

TUBE = "cases/tube_neohooke.toml"


def tree(path):
    return sorted((str(p.relative_to(path)), p.read_bytes() if p.is_file() else b"") for p in path.rglob("*"))


def over_limit(tmp_path):
    """The neo-Hookean tube past its limit pressure: a run that ends incomplete."""
    scene = tmp_path / "over.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / TUBE}"\nname = "over"\n'
                     '[[pressure]]\nsurfaces = ["inner"]\nunit = "kPa"\npath = [[0.0, 0.0], [1.0, 90.0]]\n'
                     '[fidelity.fast]\nmesh_size_mm = 1.6\ndt_min = 0.01\n')
    return scene


def test_refuses_a_folder_that_is_not_a_result(tmp_path):
    user = tmp_path / "thesis"
    (user / "chapter1").mkdir(parents=True)
    (user / "chapter1" / "chapter1.tex").write_text("\\chapter{Mine}\n")
    (user / "notes.txt").write_text("keep")
    before = tree(tmp_path)
    proc = cli("run", TUBE, "--out", str(user), "--no-render", "--no-fields")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --out") and "not a result folder" in lines[0]
    assert tree(tmp_path) == before  # nothing changed, beside it either
    assert "cells" not in proc.stdout  # refused before meshing


@pytest.mark.parametrize("target", ["file", "cwd", "parent"])
def test_refuses_a_file_or_the_working_directory(tmp_path, target):
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    (tmp_path / "a" / "mine.txt").write_text("keep")
    out = {"file": str(tmp_path / "a" / "mine.txt"), "cwd": ".", "parent": ".."}[target]
    before = tree(tmp_path)
    proc = cli("run", str(ROOT / TUBE), "--out", out, "--no-render", "--no-fields", cwd=work)
    assert proc.returncode == 2 and proc.stderr.startswith("error: --out"), proc.stderr
    assert tree(tmp_path) == before


@pytest.mark.slow
def test_incomplete_run_keeps_the_complete_result(tmp_path):
    out = tmp_path / "tube"
    assert cli("run", TUBE, "--out", str(out), "--no-render", "--no-fields", "--quiet").returncode == 0
    good = tree(out)
    proc = cli("run", str(over_limit(tmp_path)), "--out", str(out), "--no-render", "--no-fields", "--quiet")
    assert proc.returncode == 3, proc.stderr
    assert tree(out) == good  # the complete result is untouched
    inc = tmp_path / "tube.incomplete"
    assert (inc / "INCOMPLETE").exists() and json.loads((inc / "sidecar.json").read_text())["status"] == "incomplete"
    assert str(inc) in proc.stderr
    assert not list(tmp_path.glob("*.partial-*")) and not list(tmp_path.glob("*.lock"))


def test_a_live_lock_refuses_a_second_run_and_a_dead_one_is_taken_over(tmp_path):
    out = tmp_path / "tube"
    lock = tmp_path / "tube.lock"
    lock.write_text(f"{os.getpid()}\n")  # this test process is alive
    proc = cli("run", TUBE, "--out", str(out), "--no-render", "--no-fields", "--quiet")
    assert proc.returncode == 2 and "another run" in proc.stderr and str(os.getpid()) in proc.stderr
    assert not out.exists()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock.write_text(f"{dead.pid}\n")
    stale = tmp_path / f"tube.partial-{dead.pid}"
    stale.mkdir()
    (stale / "fields.h5").write_bytes(b"unclosed")
    proc = cli("run", TUBE, "--out", str(out), "--no-render", "--no-fields", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert (out / "sidecar.json").exists() and not stale.exists() and not lock.exists()


@pytest.mark.slow
def test_sigterm_keeps_the_converged_steps(tmp_path):
    out = tmp_path / "slow"
    scene = tmp_path / "slow.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / TUBE}"\nname = "slow"\n'
                     '[fidelity.fast]\nmesh_size_mm = 1.6\ndt_initial = 0.002\ndt_max = 0.002\n')
    from fem.launch import fem_command, fem_env

    p = subprocess.Popen(fem_command("run", str(scene), "--out", str(out), "--no-render"),
                         cwd=ROOT, env=fem_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    for line in p.stdout:  # wait for a few converged steps
        if line.startswith("step   3"):
            break
        assert time.time() - t0 < 300
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 128 + signal.SIGTERM, err
    assert "Traceback" not in err and "interrupted by signal 15" in err
    side = json.loads((out / "sidecar.json").read_text())
    assert side["status"] == "incomplete" and side["steps"] >= 3 and (out / "INCOMPLETE").exists()
    assert len(json.loads((out / "history.json").read_text())["steps"]) == side["steps"]


@pytest.mark.mpi
def test_bad_out_ends_every_rank(tmp_path):
    proc = cli("run", TUBE, "--out", "/proc/spa_fem_cannot_write_here", "--no-render", ranks=2, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.count("error: --out") == 1


def test_rerun_reproduces_the_qois_and_the_command_pastes_back(tmp_path):
    """fem rerun RESULT_DIR rebuilds the scene from the sidecar's resolved tables (extends
    included), with the recorded fidelity and PETSc options, and gets the same QoIs."""
    child = tmp_path / "tube_child.toml"  # no name of its own: named after its file
    child.write_text(f'[scene]\nextends = "{ROOT / TUBE}"\nappend = ["qoi"]\n'
                     '[[qoi]]\nname = "outer_radius_mm"\nkind = "mean_radius"\nsurface = "outer"\n')
    out = tmp_path / "first"
    proc = cli("run", str(child), "--out", str(out), "--no-render", "--no-fields", "--quiet", "--petsc",
               "mat_mumps_icntl_14=90")
    assert proc.returncode == 0, proc.stderr
    side = json.loads((out / "sidecar.json").read_text())
    assert side["scene"] == "tube_child" and side["project"]["git_commit"]
    assert side["command"].split()[1:3] == ["-m", "fem"]
    proc = cli("rerun", str(out), "--no-render", "--no-fields", "--quiet")
    assert proc.returncode == 0, proc.stderr
    again = json.loads((tmp_path / "first-rerun" / "sidecar.json").read_text())
    assert again["solver"]["petsc_options"]["mat_mumps_icntl_14"] == "90"
    h1 = json.loads((out / "history.json").read_text())["steps"]
    h2 = json.loads((tmp_path / "first-rerun" / "history.json").read_text())["steps"]
    assert len(h1) == len(h2)
    for a, b in zip(h1, h2):  # both QoIs, the appended one included
        for k in ("inner_radius_mm", "outer_radius_mm"):
            assert b[k] == pytest.approx(a[k], rel=1e-12)


@pytest.mark.slow
def test_sigterm_while_meshing_ends_the_run_at_once(tmp_path):
    """Gmsh runs in C: a Python handler would only run once it returns.  While meshing, SIGTERM
    takes its default action (the process ends, exit -15; nothing converged is lost) and the
    next run on the same --out finds the stale lock and runs."""
    from fem.launch import fem_command, fem_env

    scene = tmp_path / "big.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / TUBE}"\nname = "big"\n[fidelity.fast]\nmesh_size_mm = 0.3\n')
    out = tmp_path / "big"
    p = subprocess.Popen(fem_command("run", str(scene), "--out", str(out), "--no-render", "--no-fields"),
                         cwd=ROOT, env=fem_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in p.stdout:  # the meshing line comes right before Gmsh meshes (about 7 s here)
        if line.startswith("meshing"):
            break
    p.send_signal(signal.SIGTERM)
    p.wait(timeout=120)
    assert p.returncode == -signal.SIGTERM, p.stderr.read()
    assert not out.exists() and not list(tmp_path.glob("big.partial-*"))
    proc = cli("run", TUBE, "--out", str(out), "--no-render", "--no-fields", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path / "big.lock").exists()
