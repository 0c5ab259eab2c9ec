"""The studies' runner (studies/runner.py): what a record of a run says is what that run did."""

from __future__ import annotations

import json

from studies.runner import folder_record, load_record, run_case, written_folder

from conftest import ROOT


def test_a_ramp_that_ends_short_beside_a_complete_result_is_reported_as_itself(tmp_path):
    """A scene run to completion into OUT, then an edit of it whose ramp cannot converge (one
    Newton iteration allowed) run into the same OUT: fem keeps the complete result and puts the
    short one in OUT.incomplete.  The second record must be the short run's (incomplete, its own
    history and process time), not the complete one's that OUT still holds."""
    base = ROOT / "cases" / "tube_neohooke.toml"
    good = run_case(base, tmp_path / "out", "fast", fields=False)
    assert good["status"] == "completed" and good["folder"] == str(tmp_path / "out")
    bad_scene = tmp_path / "max_it_1.toml"
    bad_scene.write_text(f'[scene]\nextends = "{base}"\nname = "tube_max_it_1"\n[solver]\nmax_it = 1\n'
                         'easy_iterations = 1\n[fidelity.fast]\ndt_min = 0.1\n')
    bad = run_case(bad_scene, tmp_path / "out", "fast", fields=False)
    assert bad["exit_code"] == 3 and bad["status"] == "incomplete"
    assert bad["folder"] == str(tmp_path / "out.incomplete") == str(written_folder(tmp_path / "out", 3))
    assert len(bad["history"]) < len(good["history"])
    assert json.loads((tmp_path / "out" / "sidecar.json").read_text())["status"] == "completed"  # kept
    # a later study reads each scene's own run back, whichever folder holds it
    assert load_record(base, tmp_path / "out", "fast")["folder"] == good["folder"]
    again = load_record(bad_scene, tmp_path / "out", "fast")
    assert again["folder"] == bad["folder"] and again["status"] == "incomplete"
    # each folder keeps the wall time of its own process
    for rec in (good, bad):
        kept = json.loads((tmp_path / rec["folder"] / "process.json").read_text())
        assert kept["wall_s"] == rec["wall_s"]
        assert folder_record(base, tmp_path / rec["folder"])["wall_s"] == rec["wall_s"]
