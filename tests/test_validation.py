"""The validation study's protocol on synthetic runs (no FEM): the calibration's secant finds
the stress scale, records carry what the issue asks for, and nothing is written to --out until
the study is complete."""

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from analytic.compare import EXPERIMENT_P180_KPA
from scenes import load_scene_data
from studies import validation

# synthetic FEM: p180 = P0 * s^0.9 (source-dependent P0), the angle linear in pressure
P0 = {"marechal2021": 120.0, "datasheet": 100.0}


def fake_run_many(jobs, fidelity, workers=2, ranks=1, report=print, fields=True):
    from fem.scene import scene_from_dict

    out = []
    for scene, _folder in jobs:
        data, _ = load_scene_data(scene)
        scene_from_dict(data)  # every generated scene is a valid scene
        mat = data["materials"]["outer"]
        s = float(mat.get("stress_scale", 1.0))
        source = "datasheet" if mat["preset"].startswith("datasheet") else "marechal2021"
        p180 = P0[source] * s ** 0.9 * (0.7 if data["geometry"]["wf_mm"] == 14.0 else 1.0)
        p = np.linspace(0.0, float(data["pressure"][0]["path"][-1][1]), 400)
        if "block" in tomllib.loads(Path(scene).read_text())["scene"]["name"]:
            hist = [{"pressure_kPa": x, "block_force_N": 0.01 * x, "max_deflection_mm": 0.05 * x} for x in p[1:]]
        else:
            hist = [{"pressure_kPa": x, "tip_angle_deg": 180.0 * x / p180} for x in p[1:] if x <= 1.5 * p180]
        out.append({"scene": str(scene), "exit_code": 0, "wall_s": 1.0, "status": "completed", "message": "",
                    "dofs": 1, "newton_iterations": 1, "steps": len(hist), "history": hist})
    return out


def test_protocol_on_synthetic_runs(tmp_path, monkeypatch):
    monkeypatch.setattr(validation, "run_many", fake_run_many)
    out = tmp_path / "validation"
    assert validation.main(["--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    for silicone, c in summary["calibration"].items():
        # the secant lands on the exact scale of the synthetic law, within the 0.5 % tolerance
        s_true = (EXPERIMENT_P180_KPA[("8-10-16", silicone)] / P0["marechal2021"]) ** (1 / 0.9)
        assert c["converged"] and c["stress_scale"] == pytest.approx(s_true, rel=0.01)
    recs = summary["records"]
    assert len(recs) == 6 * 3  # two sources predicted and one calibrated, per configuration
    for r in recs:
        assert r["geometry"]["length_mm"] == 60.0 and r["protocol"] in ("predict", "calibrated")
        assert r["p180_kPa"] is not None
        if r["material_source"].startswith("marechal2021"):  # block runs: the measured source (default)
            assert r["block"]["block_force_N"]
        else:
            assert r["block"] is None
        assert {"material", "inputs"} <= set(r["band"]) and r["experiment"]["p180_kPa"] > 0
        assert {"sun", "polygerinos"} <= set(r["analytic"])
    cal = [r for r in recs if r["protocol"] == "calibrated" and r["profile"] == "8-14-16"]
    for r in cal:  # the synthetic 8-14-16 is 0.7 x 8-10-16 at the same scale
        p_ref = EXPERIMENT_P180_KPA[("8-10-16", r["silicone"])]
        assert r["p180_kPa"] == pytest.approx(0.7 * p_ref, rel=0.01)
    for name in ("angle_8-10-16_ecoflex_0030.png", "block_dragon_skin_20.png", "summary.md"):
        assert (out / name).exists()
    assert not out.with_name("validation.partial").exists()


def test_refuses_a_foreign_out_folder(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    assert validation.main(["--out", str(out)]) == 2
    assert "not a validation result folder" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "keep me"


def test_a_cut_off_study_resumes_from_its_finished_runs(tmp_path, monkeypatch):
    """Runs already in validation.partial/runs with the same scene (text and resolved data, as a
    real sidecar records them) are not run again."""
    from scenes import load_scene_data
    from studies import runner

    calls = []

    def fake_case(scene, out, fidelity, ranks=1, fields=True, render=False):
        calls.append(out.name)
        rec = fake_run_many([(scene, out)], fidelity)[0]
        out.mkdir(parents=True, exist_ok=True)
        side = {"scene_toml": Path(scene).read_text(), "scene_data": json.loads(json.dumps(load_scene_data(scene)[0])),
                "fidelity": {"name": fidelity}, "status": "completed", "message": "",
                "wall_s": {"total_s": 1.0, "solve_s": 1.0}, "mesh": {"dofs": 1}, "newton_iterations_total": 1,
                "steps": rec["steps"], "ranks": 1}
        (out / "sidecar.json").write_text(json.dumps(side))
        (out / "history.json").write_text(json.dumps({"steps": rec["history"]}))
        return rec

    monkeypatch.setattr(runner, "run_case", fake_case)
    out = tmp_path / "validation"
    partial = tmp_path / "validation.partial"
    assert validation.main(["--out", str(out)]) == 0
    first = len(calls)
    out.rename(partial)  # as if the study had been cut off before its summary
    assert validation.main(["--out", str(out)]) == 0
    assert len(calls) == first  # nothing ran again
    assert json.loads((out / "summary.json").read_text())["runs"] == first > 30
