"""Every shipped case as shipped (``studies/cases.py`` says which files and which key number).

* Every case file, bases included, passes the checks a run makes before meshing, and its
  builder's CAD model carries exactly the names the scene was checked against (seconds).
* A case runs unchanged at its cheapest fidelity, as ``python -m fem run`` in its own process,
  and its key number matches its regression record (``tests/case_records.toml``, written by
  ``python -m studies.cases --records``) within the record's ``rel_tol``; a case recorded as
  incomplete must still end incomplete with the same message.  A verification case's error
  against its exact 1D reference must stay within 10 % of the recorded one.

``make test`` runs the six verification cases; ``SPA_ALL_CASES=1`` (``make test-cases``) runs all
of them (the twelve bending cases take 60-130 s each, the A10 chamber 150-190 s, the A10 Model A
and B cuffs, regularized, 50-63 min each).
"""

import os
import tomllib

import pytest

from studies.cases import CASES, cheapest_fidelity, error_rel, key_number, shipped_cases

from conftest import ROOT

RECORDS = tomllib.loads((ROOT / "tests" / "case_records.toml").read_text())
# The shipped bending cases, the A15 chamber and the A10 chamber (its regularized cycle: 154 s and
# 190 s in the last two clean-clone CI runs) run under SPA_ALL_CASES only, for the 30-minute budget
# of make test: tests/test_actuator.py and tests/test_cuff.py cover them on variants, and
# tests/test_mpi.py runs the viscous regularization through the A10 band on 1 and 2 ranks.
IN_MAKE_TEST = ["tube_neohooke", "tube_yeoh", "tube_fiber", "sphere_neohooke", "sphere_volume",
                "sphere_pressure_limit"]
ALL = os.environ.get("SPA_ALL_CASES") == "1"


def test_every_case_has_a_record():
    assert sorted(RECORDS) == shipped_cases()


@pytest.mark.parametrize("path", sorted(str(p.relative_to(CASES)) for p in CASES.rglob("*.toml")))
def test_every_case_is_checked_before_meshing(path):
    from fem.scene import builder_names, load_scene
    from geometry import builder
    from geometry.gmsh_io import expected_cells, gmsh_session

    scene = load_scene(CASES / path)
    fid = scene.fidelities[cheapest_fidelity(path[:-5])]
    b = builder(scene.geometry_builder)
    declared = builder_names(scene)
    with gmsh_session(scene.name) as gmsh:
        kw = {"mesh_size_mm": fid.mesh_size_mm, "cell": fid.cell} if b.takes_mesh_size else {}
        tags = b.build(**scene.geometry, **kw)
        built = {n for n, t in tags.facets.items() if gmsh.model.getEntitiesForPhysicalGroup(2, t).size}
        cells = expected_cells(tags, gmsh, fid.mesh_size_mm)
    assert set(tags.cells) == set(declared.cells) and built == set(declared.facets)
    assert 100 < cells < 2_000_000, cells


@pytest.mark.slow
@pytest.mark.parametrize("case", [c for c in shipped_cases() if ALL or c in IN_MAKE_TEST])
def test_case_runs_unchanged(case, tmp_path):
    from studies.runner import run_case

    record = RECORDS[case]
    fidelity = cheapest_fidelity(case)
    assert fidelity == record["fidelity"]
    rec = run_case(CASES / f"{case}.toml", tmp_path / "run", fidelity, fields=False)
    assert rec["exit_code"] in (0, 3), rec.get("error")
    assert rec["status"] == record["status"], rec["message"]
    if "message" in record:
        assert rec["message"].startswith(record["message"]), rec["message"]
    if "value" not in record:
        return
    value = key_number(case, rec["history"])
    assert value == pytest.approx(record["value"], rel=record["rel_tol"]), (record["quantity"], record["how"])
    if record["how"] == "max" and "stabilization_viscosity_MPa_s" in rec["history"][0]:
        # a viscously regularized path (the A10 cuff): its key number must be that of an elastic
        # equilibrium, a state settled without viscosity, not one the viscosity holds (Model A's
        # largest state is viscous, 6e-7 above the one settled at the end of the hold)
        settled = [s[record["quantity"]] for s in rec["history"]
                   if s["stabilization_viscosity_MPa_s"] == 0.0 and s["stabilization_force_ratio"] == 0.0]
        assert max(settled) == pytest.approx(value, rel=record["rel_tol"])
    if "error_rel" in record:
        assert error_rel(rec["history"]) <= 1.1 * record["error_rel"] + 1e-12
