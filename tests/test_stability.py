"""Drucker stability: the A10 Yeoh set is unstable at small strains, the others are not."""

import numpy as np

from materials.presets import law_from_preset
from materials.stability import drucker_check


def test_a10_negative_slope_range_matches_hand_roots():
    C1, C2, C3 = law_from_preset("yeoh_a10").C_MPa
    # W'(x) = C1 + 2 C2 x + 3 C3 x^2 < 0 between the roots of the quadratic
    disc = np.sqrt(4 * C2 ** 2 - 12 * C3 * C1)
    lo, hi = (-2 * C2 - disc) / (6 * C3), (-2 * C2 + disc) / (6 * C3)
    rep = drucker_check(law_from_preset("yeoh_a10"))
    (a, b), = rep.negative_dW_dI1
    assert abs(a - lo) < 1e-3 and abs(b - hi) < 1e-3
    assert not rep.stable
    # in uniaxial tension the instability sits at a few percent of strain
    tension = [iv for iv in rep.unstable["uniaxial"] if iv[0] > 1.0]
    assert tension and 1.0 < tension[0][0] < 1.1
    assert "dW/dI1 < 0" in rep.summary()


def test_sylgard_and_a15_are_stable():
    for name in ("yeoh_sylgard184", "yeoh_a15"):
        assert drucker_check(law_from_preset(name)).stable, name


def test_power_law_presets_are_stable_over_the_fitted_range():
    """The fitted energies are only claimed for eps in [0, 1.5]: check the three tests there."""
    for name in ("datasheet_ecoflex_0030", "datasheet_dragon_skin_10", "datasheet_dragon_skin_20",
                 "marechal2021_ecoflex_0030", "marechal2021_dragon_skin_10", "marechal2021_dragon_skin_20"):
        rep = drucker_check(law_from_preset(name), lam_min=0.4, lam_max=2.5)
        assert rep.stable, (name, rep.summary())


def test_onset_is_the_first_unstable_state_of_the_three_tests():
    """onset_I1bar_minus_3 against a direct scan: the smallest I1 - 3 over the stretches of the
    three tests where the nominal stress does not rise (or where W' <= 0)."""
    from materials.stability import TESTS

    for name in ("yeoh_a10", "datasheet_dragon_skin_10", "marechal2021_yeoh_ecoflex_0030"):
        law = law_from_preset(name)
        worst, tol = np.inf, 0.0
        step = 10.0 ** (2.0 / 20000) - 1.0  # the production scan's relative stretch step
        for I1, g in TESTS.values():
            lam = np.geomspace(0.1, 10.0, 400001)  # 20x finer than the production scan
            T = 2.0 * g(lam) * law.dpsi_np(I1(lam) - 3.0)
            bad = np.gradient(T, lam) <= 0.0
            if bad.any():
                k = int(np.argmin(np.where(bad, I1(lam) - 3.0, np.inf)))
                if I1(lam[k]) - 3.0 < worst:
                    # the production scan may miss the onset by one of its steps in stretch
                    worst, tol = float(I1(lam[k]) - 3.0), 1.01 * abs(I1(lam[k] * (1 + step)) - I1(lam[k]))
        x = np.linspace(0.0, 20.0, 200001)
        if (law.dpsi_np(x) <= 0).any() and x[law.dpsi_np(x) <= 0].min() < worst:
            worst, tol = float(x[law.dpsi_np(x) <= 0].min()), 2e-4
        assert abs(drucker_check(law).onset_I1bar_minus_3 - worst) <= tol, name
    assert drucker_check(law_from_preset("yeoh_sylgard184")).onset_I1bar_minus_3 == np.inf


def test_a_run_warns_only_if_its_strains_reach_the_unstable_range(tmp_path, capsys):
    """The tube at 45 kPa: with the A10 Yeoh set (unstable from I1-3 = 0.002) it reaches the
    range and warns (the run then ends at the limit point the instability makes, at about
    0.13 kPa: the warning comes with the incomplete result too); with the data-sheet Dragon
    Skin 10 law (unstable from I1-3 = 37) it completes without a warning.  The sidecar records
    the range reached either way."""
    import json

    from helpers import run, variant

    def with_preset(preset):
        def edit(d):
            d["materials"]["wall"] = {"preset": preset, "kappa_over_mu": 100.0}
            d.pop("reference", None)
        return edit

    for preset, warned in (("yeoh_a10", True), ("datasheet_dragon_skin_10", False)):
        scene = variant("tube_neohooke", with_preset(preset))
        summary = run(scene, tmp_path, preset)
        out = capsys.readouterr().out
        assert summary.ok != warned
        assert ("Drucker-unstable" in out) == warned, out
        rec = json.loads((summary.folder / "sidecar.json").read_text())["materials"]["wall"]
        assert rec["unstable_range_reached"] == warned
        assert 0 < rec["max_I1bar_minus_3_reached"] < 37

