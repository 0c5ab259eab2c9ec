"""The recorded reference levels (studies/pareto_records.py): a level recorded stands in for a
missing run only while this invocation's levels reproduce the record's; the shipped record
holds every quantity of its family; and the study, given no run at all, reads the three-level
references from it."""

import json

import pytest

from studies import pareto, pareto_records

# what a recorded row may hold besides its family's quantities
ROW_KEYS = {"made_on", "dofs", "newton_iterations", "median_newton_per_step", "failed_steps", "wall_s",
            "peak_memory_MiB"}


def _record(values: tuple[float, float, float]) -> dict[str, dict[int, dict]]:
    return {"fam": {r: {"made_on": f"c{r}", "dofs": 10 ** (r + 3), "q": v} for r, v in zip((1, 2, 3), values)}}


def test_a_record_within_a_tenth_of_its_error_bar_stands_in_for_the_missing_level():
    """q = 2 + 0.5 h^2 on h = 1, 1/2, 1/3: the recorded reference's GCI is 1.25 |f_inf - f3|
    relative; refine 1 and 2 of this invocation within a tenth of it let refine 3 in."""
    rec = _record((2.5, 2.125, 2.0 + 0.5 / 9))
    gci = pareto_records.recorded_estimate(rec["fam"], "q")
    assert gci == pytest.approx(1.25 * (0.5 / 9) / 2.0, rel=1e-6)
    tol = pareto_records.AGREE * gci
    rows = [{"label": "reference_r1", "q": 2.5 * (1 + 0.9 * tol)}, {"label": "reference_r2", "q": 2.125}]
    added, note = pareto_records.recorded_rows("fam", "q", rows, rec)
    assert [r["label"] for r in added] == ["reference_r3"] and added[0]["q"] == rec["fam"][3]["q"]
    assert note["used"] and note["levels"] == [3] and note["checked"][1] == pytest.approx(0.9 * tol)
    assert "refine 3 recorded, run on c3" in note["why"]


def test_a_level_that_moved_beyond_the_tolerance_makes_the_record_stale():
    """The same record, refine 1 of this invocation 1.1 tenths of the error bar off: nothing is
    added, and the reason names the level and its change."""
    rec = _record((2.5, 2.125, 2.0 + 0.5 / 9))
    tol = pareto_records.AGREE * pareto_records.recorded_estimate(rec["fam"], "q")
    rows = [{"label": "reference_r1", "q": 2.5 * (1 - 1.1 * tol)}, {"label": "reference_r2", "q": 2.125}]
    added, note = pareto_records.recorded_rows("fam", "q", rows, rec)
    assert added == [] and not note["used"] and note["why"].startswith("stale: refine 1 ")
    # nothing missing, nothing recorded: no note at all
    full = rows + [{"label": "reference_r3", "q": 2.05}]
    assert pareto_records.recorded_rows("fam", "q", full, rec) == ([], None)
    assert pareto_records.recorded_rows("other", "q", rows, rec) == ([], None)


def test_the_shipped_record_holds_every_quantity_of_its_families():
    """Each recorded family is one of the study's, each level a reference level it can have,
    with DOFs growing and every quantity its readers give (a misspelt key would drop it)."""
    records = pareto_records.load_records()
    assert set(records) == {"bending_free", "bending_block", "cuff_chamber"}
    for family, levels in records.items():
        fam = pareto.FAMILIES[family]
        assert set(levels) <= {*fam.levels, *fam.extra_levels}
        dofs = [levels[lv]["dofs"] for lv in sorted(levels)]
        assert dofs == sorted(dofs) and len(set(dofs)) == len(dofs)
        for lv, row in levels.items():
            # the key quantity always (the cuff chamber's record of a35b1fe has no 60 mmHg value)
            assert isinstance(row.get(fam.key), float) and row["made_on"], f"{family} r{lv}"
            assert all(isinstance(v, float) for q, v in row.items() if q in fam.qois([])), f"{family} r{lv}"
            assert not set(row) - {*fam.qois([]), *ROW_KEYS}, f"{family} r{lv}: a misspelt key"
        if family != "cuff_chamber":
            assert all(set(fam.qois([])) <= set(row) for row in levels.values()), family


def test_a_level_is_named_by_its_refinement(tmp_path):
    bad = tmp_path / "r.toml"
    bad.write_text('[bending_free.level3]\ndofs = 1\n')
    with pytest.raises(ValueError, match=r"\[bending_free.level3\]"):
        pareto_records.load_records(bad)


def test_the_study_with_no_run_reads_the_three_level_references_from_the_record(tmp_path):
    """``--skip-reference --points none``: nothing runs, and the free family's reference is the
    record's three levels (docs/fidelity.md: p180 = 115.98 kPa, order 3.18, GCI 0.42 %), marked
    unchecked; the summary says so."""
    assert pareto.main(["--out", str(tmp_path), "--only", "bending_free", "--skip-reference",
                        "--points", "none"]) == 0
    res = json.loads((tmp_path / "bending_free.json").read_text())
    ref = res["reference"]
    assert ref["levels"] == [1, 2, 3] and ref["dofs"] == [10449, 74343, 240933]
    assert ref["extrapolated"] == pytest.approx(115.98, abs=0.005)
    assert ref["observed_order"] == pytest.approx(3.18, abs=0.005)
    assert ref["error_estimate_rel"] == pytest.approx(0.0042, abs=5e-5)
    assert res["recorded_levels"]["used"] and res["recorded_levels"]["checked"] == {}
    assert "not checked" in (tmp_path / "summary.md").read_text()


def test_a_recorded_level_still_under_way_here_is_reported(tmp_path, monkeypatch):
    """The record stands in for refine 3, and the checkpoint of a refine 3 cut off in this folder
    is still reported under way (the record does not hide a run that can be resumed)."""
    import dataclasses as dc

    from fem.checkpoint import checkpoint_folder

    @dc.dataclass
    class Progress:
        steps: int = 7

        def summary(self) -> str:
            return "7 steps"

    folder = tmp_path / "runs" / "bending_free" / "reference_r3"
    checkpoint_folder(folder).mkdir(parents=True)
    (checkpoint_folder(folder) / "state.npz").write_bytes(b"")
    monkeypatch.setattr("fem.progress.read_progress", lambda f: Progress())
    assert pareto.main(["--out", str(tmp_path), "--only", "bending_free", "--skip-reference",
                        "--points", "none"]) == 0
    res = json.loads((tmp_path / "bending_free.json").read_text())
    assert res["reference"]["levels"] == [1, 2, 3] and res["recorded_levels"]["used"]
    assert [u["level"] for u in res["levels_under_way"]] == [3] and res["levels_under_way"][0]["steps"] == 7
