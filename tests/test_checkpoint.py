"""Checkpoint and resume (fem.checkpoint): a path cut off after some converged steps and resumed
from its checkpoint ends where the uninterrupted path ends, on the same steps, on 1 rank or on
another number of ranks than the checkpoint's."""

from __future__ import annotations

import json
import subprocess

import pytest

from fem.checkpoint import checkpoint_folder
from fem.errors import SceneError
from fem.launch import fem_command, fem_env

from helpers import ROOT, cut_run, run, variant


def _tube(predictor: str):
    """The fiber tube in 20 equal steps: a path long enough to cut, each step's state predicted."""
    def edit(d):
        d["solver"] = {**d.get("solver", {}), "predictor": predictor}
    return variant("tube_fiber", edit, dt_initial=0.05, dt_max=0.05)


@pytest.mark.parametrize("predictor", ["tangent", "quadratic"])
def test_a_resumed_path_ends_on_the_uninterrupted_one(predictor, tmp_path, monkeypatch):
    """Cut after 7 of 20 steps, then run again with the checkpoint: the resumed run starts at step 8,
    takes the same loads, and every step's inner radius is the uninterrupted run's to 1e-9 (the
    tangent predictor's first step after the resume uses the tangent at the converged state, not one
    iterate earlier: the same state to Newton's tolerance).  A resume from the unloaded state, or
    with the DOFs mismatched, is off by the whole deformation."""
    scene = _tube(predictor)
    whole = run(scene, tmp_path, "whole")
    cut = cut_run(scene, tmp_path, monkeypatch, 7)
    assert cut.status == "incomplete" and len(cut.steps) == 7
    assert (checkpoint_folder(tmp_path / "cut") / "state.npz").is_file()
    resumed = run(scene, tmp_path, "cut", checkpoint=True)
    assert resumed.status == "completed"
    assert [r["t"] for r in resumed.steps] == pytest.approx([r["t"] for r in whole.steps], abs=1e-12)
    for a, b in zip(resumed.steps, whole.steps):
        assert a["inner_radius_mm"] == pytest.approx(b["inner_radius_mm"], rel=1e-9)
    # Newton converges to the same state from a poor start too: the iterations show the start
    its = [[r["newton_iterations"] for r in x.steps] for x in (resumed, whole)]
    assert its[0] == its[1], its
    side = json.loads((resumed.folder / "sidecar.json").read_text())
    assert side["checkpoint"]["resumed_after_step"] == 7
    assert [g["steps"] for g in side["checkpoint"]["segments"]] == [[1, 7], [8, 20]]
    assert not checkpoint_folder(tmp_path / "cut").exists()  # a finished path removes its checkpoint


def test_a_checkpoint_of_another_run_is_refused(tmp_path, monkeypatch):
    """A checkpoint written by another scene or fidelity is not resumed: one line naming the key."""
    cut_run(_tube("tangent"), tmp_path, monkeypatch, 3)
    other = variant("tube_fiber", dt_initial=0.05, dt_max=0.1)
    with pytest.raises(SceneError, match=r"--checkpoint: .*written by another run \(fidelity\.dt_max differs\)"):
        run(other, tmp_path, "cut", checkpoint=True)


def test_paths_a_checkpoint_does_not_hold_are_refused_before_meshing(tmp_path):
    def arc(d):
        d["solver"] = {**d.get("solver", {}), "continuation": "arc_length"}
    with pytest.raises(SceneError, match=r"--checkpoint: scene.solver.continuation = 'arc_length'"):
        run(variant("tube_fiber", arc), tmp_path, "arc", checkpoint=True)
    assert not (tmp_path / "arc").exists()


@pytest.mark.mpi
def test_a_path_checkpointed_on_one_rank_resumes_on_two(tmp_path):
    """The states are stored by node coordinates: a 1-rank checkpoint resumed on 2 ranks (another
    partition, another DOF numbering) ends on the 1-rank uninterrupted path to 1e-8."""
    scene = tmp_path / "tube.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / "cases/tube_fiber.toml"}"\nname = "tube_cp"\n\n'
                     '[fidelity.fast]\ndt_initial = 0.05\ndt_max = 0.05\n\n[solver]\npredictor = "quadratic"\n')
    env = fem_env()
    cmd = fem_command("run", str(scene), "--no-fields", "--no-render", "--quiet")
    subprocess.run([*cmd, "--out", str(tmp_path / "whole")], check=True, cwd=ROOT, env=env)
    # 1 rank, cut by SIGTERM once it says its fifth step (it ends after the step under way)
    proc = subprocess.Popen([*cmd[:-1], "--checkpoint", "--out", str(tmp_path / "cut")], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith("step   5"):
            proc.terminate()
            break
    proc.communicate(timeout=300)
    assert proc.returncode == 128 + 15
    assert (checkpoint_folder(tmp_path / "cut") / "state.npz").is_file()
    resumed = subprocess.run([*fem_command(*cmd[3:], ranks=2), "--checkpoint", "--out", str(tmp_path / "cut")],
                             cwd=ROOT, env=env, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    side = json.loads((tmp_path / "cut" / "sidecar.json").read_text())
    assert side["status"] == "completed" and side["ranks"] == 2
    assert side["checkpoint"]["segments"][0]["ranks"] == 1
    assert 5 <= side["checkpoint"]["resumed_after_step"] < 20

    def radii(folder):
        steps = json.loads((tmp_path / folder / "history.json").read_text())["steps"]
        return [(r["t"], r["inner_radius_mm"]) for r in steps]
    a, b = radii("cut"), radii("whole")
    assert [t for t, _ in a] == pytest.approx([t for t, _ in b], abs=1e-12)
    assert [r for _, r in a] == pytest.approx([r for _, r in b], rel=1e-8)


def test_a_signal_during_the_last_step_leaves_no_checkpoint(tmp_path, monkeypatch):
    """The path ended on the step the signal came in: the result is complete and a checkpoint kept
    beside it would resume past the path's end (past a stop criterion it no longer checks)."""
    done = cut_run(_tube("tangent"), tmp_path, monkeypatch, 20)
    assert done.status == "completed" and len(done.steps) == 20
    assert not checkpoint_folder(tmp_path / "cut").exists()


def test_the_tangent_is_checked_at_a_checkpointed_state(tmp_path, monkeypatch):
    """``fem check-tangent --at OUT`` rebuilds the run's problem and puts the checkpoint's state
    back at its load: the residual there is the one Newton converged to (a wrong state or load is
    off by the whole pressure), and the tangent matches the central difference of the residual
    (second order in h: 100x smaller h, at least 100x smaller error until rounding)."""
    from fem.diagnostics import tangent_check_scene

    scene = _tube("tangent")
    cut = cut_run(scene, tmp_path, monkeypatch, 4)
    check = tangent_check_scene(scene, at=tmp_path / "cut", steps=(1e-4, 1e-6))
    last = cut.steps[-1]
    assert check.t == pytest.approx(last["t"], abs=1e-14)
    assert check.residual_norm_N == pytest.approx(last["residual_norm_N"], rel=1e-3)
    made_up = tangent_check_scene(scene, load=last["t"] / scene.t_end)
    assert made_up.residual_norm_N > 1e6 * check.residual_norm_N
    assert check.errors[1e-6] < 1e-7
    assert check.errors[1e-6] < 1e-2 * check.errors[1e-4]
    other = variant("tube_fiber", dt_initial=0.05, dt_max=0.1)
    with pytest.raises(SceneError, match=r"written by another run \(fidelity\.dt_max differs\)"):
        tangent_check_scene(other, at=tmp_path / "cut")


def test_progress_reads_a_cut_run_and_counts_the_steps_left(tmp_path, monkeypatch, capsys):
    """``fem progress OUT`` reads the checkpoint of a run cut after 4 of its 20 equal steps: the
    steps, the load and the iterations are the run's own, and the 16 steps left are priced at the
    recent steps' median wall time.  A stop quantity that grows linearly is reached where the
    line says; one that heads away is not estimated.  No checkpoint: one line, exit 2."""
    from fem.cli import main
    from fem.progress import _stop_target, read_progress

    scene = _tube("tangent")
    cut = cut_run(scene, tmp_path, monkeypatch, 4)
    prog = read_progress(tmp_path / "cut")
    assert prog.steps == 4 and prog.t == pytest.approx(cut.steps[-1]["t"], abs=1e-14) == pytest.approx(0.2)
    assert prog.newton_in_converged_steps == sum(r["newton_iterations"] for r in cut.steps)
    assert prog.last["inner_radius_mm"] == pytest.approx(cut.steps[-1]["inner_radius_mm"], rel=1e-12)
    assert prog.steps_left == 16 and prog.ends_at.startswith("the end of the ramp")
    assert prog.eta_s == pytest.approx(16 * prog.recent_s_per_step)
    assert main(["progress", str(tmp_path / "cut")]) == 0
    assert "4 converged steps" in capsys.readouterr().out
    steps = [{"t": t, "values": {"q": 2.0 * t}} for t in (0.1, 0.2, 0.3)]
    assert _stop_target({"qoi": "q", "above": 1.4}, steps) == pytest.approx(0.7)
    assert _stop_target({"qoi": "q", "below": -1.0}, steps) is None
    assert main(["progress", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: progress:") and "\n" not in err
