"""Sequential inflation on the leg (studies/specs/cuff/leg_cuffB_sylgard184.toml, reduced to two
chambers on a 40 mm mesh): each chamber's pressure follows its own path, the ramp lands on
every chamber's target at its time, the skin under a chamber feels its own chamber and little of
a deflated neighbour, and the skin pressure field written is the one at the top of the cycle."""

import json

import numpy as np
import pytest

MMHG_KPA = 0.133322387415


def _two_chambers(d):
    d["geometry"].update(chambers=2, margin_mm=10.0)
    d["pressure"] = [{"surfaces": ["cavity_1"], "unit": "mmHg", "path": [[0.0, 0.0], [1.0, 120.0], [2.0, 120.0],
                                                                         [3.0, 0.0]]},
                     {"surfaces": ["cavity_2"], "unit": "mmHg", "path": [[0.0, 0.0], [1.0, 0.0], [2.0, 120.0],
                                                                         [3.0, 0.0]]}]
    # the study's solver (load stepping, which lands on every chamber's kinks) without its
    # stability monitor
    d["solver"].update(stability_eigenvalues=0)
    d["qoi"] = [q for q in d["qoi"] if q["name"].split("_")[-2:-1] in (["1"], ["2"])
                or q["name"] in ("p1_mmHg", "p2_mmHg")]


@pytest.mark.slow
def test_chambers_reach_their_targets_at_their_times(tmp_path):
    import dataclasses

    from fem.scene import scene_from_dict
    from scenes import load_scene_data

    from helpers import ROOT, run

    data = load_scene_data(ROOT / "studies" / "specs" / "cuff" / "leg_cuffB_sylgard184.toml")[0]
    _two_chambers(data)
    scene = scene_from_dict(data, path="leg_cuffB_sylgard184.toml (two chambers)")
    fid = dataclasses.replace(scene.fidelities["coarse"], mesh_size_mm=40.0, dt_initial=0.05, dt_max=0.1,
                              dt_min=1.2e-3)
    scene = dataclasses.replace(scene, fidelities={**scene.fidelities, "coarse": fid})
    s = run(scene, tmp_path, "seq")
    assert s.status == "completed", s.message
    rows = {round(r["t"], 12): r for r in s.steps}
    p120 = 120.0 * MMHG_KPA
    # the ramp lands on the kinks of both paths exactly: chamber 1 full at 1 s, chamber 2 at 2 s
    one, two, end = rows[1.0], rows[2.0], rows[3.0]
    assert (one["p1_mmHg"], one["p2_mmHg"]) == pytest.approx((120.0, 0.0), abs=1e-9)
    assert (two["p1_mmHg"], two["p2_mmHg"]) == pytest.approx((120.0, 120.0), abs=1e-9)
    assert (end["p1_mmHg"], end["p2_mmHg"]) == pytest.approx((0.0, 0.0), abs=1e-9)
    # chamber 1 full, chamber 2 empty: the skin under the full chamber carries a good part of the
    # air's pressure (its centre nearly all, its edges less, where the lone chamber bulges free of
    # its deflated neighbour: the mean is 0.72 of it here, 0.74 on the 20 mm mesh), under the
    # empty one only what the tissue and the base pass along.  (The 12.7 mm sensor disc holds too
    # few 40 mm facets to be read here.)
    assert 0.5 * p120 < one["skin_mean_1_kPa"] < p120
    assert abs(one["skin_mean_2_kPa"]) < 0.2 * one["skin_mean_1_kPa"]
    assert 0.5 * p120 < two["skin_mean_2_kPa"] < p120
    # the skin's pressure field is the state at the top of the cycle (t = 2 s), not the deflated end
    side = json.loads((tmp_path / "seq" / "sidecar.json").read_text())
    assert side["interface_fields_at_t"] == pytest.approx(2.0)
    d = np.loadtxt(tmp_path / "seq" / "interface_skin_contact_2.csv", delimiter=",", skiprows=1, ndmin=2)
    assert np.sum(d[:, 6] * d[:, 7]) / np.sum(d[:, 6]) == pytest.approx(two["skin_mean_2_kPa"], rel=1e-6)
