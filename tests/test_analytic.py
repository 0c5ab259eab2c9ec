"""Analytic beam models: hand-derivable limits (docs/analytic.md)."""

import math

import numpy as np
import pytest

from analytic.design import BendingDesign
from analytic.models import (
    KPA,
    BeamModel,
    LinearUniaxial,
    PowerLawUniaxial,
    block_force,
    clamped_pinned,
    polygerinos,
    polygerinos_block_force,
    sun,
)
from materials.presets import preset


def ds10():
    p = preset("datasheet_dragon_skin_10")
    return PowerLawUniaxial(p["a_kPa"], p["b"], p["c_kPa"], p["d"])


PROFILES = ("8-10-16", "8-14-16")


def test_zero_pressure_gives_zero_angle_and_force():
    for prof in PROFILES:
        m = sun(BendingDesign.from_profile(prof), ds10())
        assert m.angle_curve(np.array([0.0]))[0] == 0.0
        assert block_force(m, 0.0, 0.2).force_N == 0.0
        assert polygerinos_block_force(m, 0.0) == 0.0


def test_linear_material_small_angle_is_M_L_over_EI():
    """Linear law, no compression, no thread term: theta = M_P L / (E I) about the SCL bottom."""
    d = BendingDesign.from_profile("8-10-16")
    E = 0.3
    m = BeamModel(d, LinearUniaxial(E), inner_compression=False, fiber_axial=False)
    P_kPa = 0.005  # theta ~ 4e-5: the channel-area change is O(theta) smaller
    theta = math.radians(m.angle_curve(np.array([P_kPa]))[0])
    M_P = P_kPa * KPA * d.wc_mm ** 2 * d.yc
    EI = m.bending_stiffness(E)
    assert theta == pytest.approx(M_P * d.length_mm / EI, rel=1e-4)
    # and the hand value of E I: silicone annulus + SCL, second moments about y = 0
    wo, wc, ts, yc = d.wo_mm, d.wc_mm, d.scl_thickness_mm, d.yc
    I_sil = wo * (wo ** 3 - ts ** 3) / 3 - (wc ** 4 / 12 + wc ** 2 * yc ** 2)
    I_scl = wo * ts ** 3 / 3
    assert EI == pytest.approx(E * I_sil + d.scl_E_MPa * I_scl, rel=1e-12)


def test_without_compression_the_profiles_are_identical():
    a = polygerinos(BendingDesign.from_profile("8-10-16"), ds10())
    b = polygerinos(BendingDesign.from_profile("8-14-16"), ds10())
    p = np.linspace(0, 150, 31)
    np.testing.assert_allclose(a.angle_curve(p), b.angle_curve(p), rtol=1e-12)
    assert block_force(a, 80, 0.2).force_N == pytest.approx(block_force(b, 80, 0.2).force_N, rel=1e-12)


def test_with_compression_8_14_16_bends_more_and_pushes_harder():
    a = sun(BendingDesign.from_profile("8-10-16"), ds10())
    b = sun(BendingDesign.from_profile("8-14-16"), ds10())
    p = np.linspace(10, 100, 10)
    assert np.all(b.angle_curve(p) > a.angle_curve(p))
    assert b.p_at_angle_kPa(180) < a.p_at_angle_kPa(180)
    assert block_force(b, 50, 0.2).force_N > block_force(a, 50, 0.2).force_N


def test_clamped_pinned_closed_form():
    """No tip axial force: F = 3 M / (2 L); max |w| = M L^2 / (27 EI) at x = 2L/3, where w' = 0."""
    M, EI, L = 12.0, 5e3, 100.0
    F, x, w = clamped_pinned(M, EI, L)
    assert F == pytest.approx(3 * M / (2 * L), rel=1e-14)
    i = np.argmax(np.abs(w))
    assert x[i] == pytest.approx(2 * L / 3, abs=L / 1000)
    assert abs(w[i]) == pytest.approx(M * L ** 2 / (27 * EI), rel=1e-6)
    assert abs(w[-1]) < 1e-12 and abs(np.gradient(w, x, edge_order=2)[0]) < 1e-6


def test_tip_axial_tension_tends_to_the_linear_solution_and_keeps_the_supports():
    M, EI, L = 12.0, 5e3, 100.0
    F0, _, w0 = clamped_pinned(M, EI, L)
    F1, x, w1 = clamped_pinned(M, EI, L, N=1e-6)
    assert F1 == pytest.approx(F0, rel=1e-5)
    np.testing.assert_allclose(w1, w0, atol=1e-6 * np.abs(w0).max())
    F2, x, w2 = clamped_pinned(M, EI, L, N=5.0)
    assert abs(w2[0]) < 1e-12 and abs(w2[-1]) < 1e-10 and abs(np.gradient(w2, x, edge_order=2)[0]) < 1e-4
    assert np.abs(w2).max() < np.abs(w0).max()  # tension stiffens


def test_polygerinos_force_is_moment_over_length():
    d = BendingDesign.from_profile("8-10-16")
    m = polygerinos(d, ds10())
    P = 60.0
    arm = d.length_mm + d.tip_extension_mm
    assert polygerinos_block_force(m, P) == pytest.approx(P * KPA * d.wc_mm ** 2 * d.yc / arm, rel=1e-12)


def test_nonlinear_corrections_converge_and_change_little_at_small_pressure():
    m = sun(BendingDesign.from_profile("8-10-16"), ds10())
    lin = block_force(m, 5.0, 0.2)
    nl = block_force(m, 5.0, 0.2, arm_shortening=True, area_change=True)
    assert nl.span_mm < m.design.length_mm
    assert nl.force_N == pytest.approx(lin.force_N, rel=2e-2)


def test_bad_design_is_rejected():
    with pytest.raises(ValueError, match="wf_mm = 8.0 must exceed wc_mm"):
        BendingDesign.from_profile("8-8-16")
    with pytest.raises(ValueError, match="scl_thickness_mm"):
        BendingDesign.from_profile("8-14-16", scl_thickness_mm=1.5)


def test_compare_reports_missing_fem_as_missing(tmp_path):
    from analytic.compare import compare

    summary = compare(tmp_path / "no_results", tmp_path / "compare")
    assert len(summary["configurations"]) == 6
    assert all(r["fem"] == "missing" and r["fem_p180_kPa"] is None for r in summary["configurations"])
    assert summary["AD_MD"]["sun_vs_fem"] == "missing"
    for stem in ("8-10-16_ecoflex_0030", "8-14-16_dragon_skin_20"):
        for ext in (".png", ".csv", ".md"):
            assert (tmp_path / "compare" / (stem + ext)).exists()
        assert "missing" in (tmp_path / "compare" / (stem + ".md")).read_text()


def test_compare_reads_a_fem_curve(tmp_path):
    """A FEM history with a known curve gives the interpolated p180 and finite AD / MD."""
    import json

    from analytic.compare import compare

    folder = tmp_path / "results" / "bending" / "8-10-16_dragon_skin_10_free"
    folder.mkdir(parents=True)
    steps = [{"pressure_kPa": p, "tip_angle_deg": 1.5 * p} for p in np.linspace(0, 150, 16)]
    (folder / "history.json").write_text(json.dumps({"steps": steps}))
    summary = compare(tmp_path / "results", tmp_path / "compare")
    rec = next(r for r in summary["configurations"] if r["profile"] == "8-10-16" and r["silicone"] == "dragon_skin_10")
    assert rec["fem_p180_kPa"] == pytest.approx(120.0)
    assert rec["sun_vs_fem_AD_deg"] is not None and rec["sun_vs_fem_MD_deg"] >= rec["sun_vs_fem_AD_deg"]


def test_compare_uses_what_make_case_wrote(tmp_path):
    """After ``make case`` the FEM result sits in results/<scene>-<fidelity>/: compare uses it
    (and names it); an incomplete one is not used."""
    import json

    from analytic.compare import compare

    results = tmp_path / "results"
    steps = [{"pressure_kPa": p, "tip_angle_deg": 2.0 * p} for p in np.linspace(0, 120, 13)]
    for name, status in (("8-10-16_dragon_skin_10_free-fast", "completed"),
                         ("8-14-16_ecoflex_0030_free-fast", "incomplete")):
        (results / name).mkdir(parents=True)
        (results / name / "history.json").write_text(json.dumps({"steps": steps}))
        (results / name / "sidecar.json").write_text(json.dumps({"status": status}))
    recs = {(r["profile"], r["silicone"]): r for r in compare(results, tmp_path / "compare")["configurations"]}
    assert recs[("8-10-16", "dragon_skin_10")]["fem_p180_kPa"] == pytest.approx(90.0)
    assert recs[("8-10-16", "dragon_skin_10")]["fem"].endswith("8-10-16_dragon_skin_10_free-fast")
    assert recs[("8-14-16", "ecoflex_0030")]["fem"] == "missing"


def test_rigid_tip_extension_support_and_limit():
    """A rigid arm e beyond the bending segment: the support condition w(L) + e w'(L) = 0 holds,
    e = 0 gives 3 M / (2 L), and a longer arm needs less force for the same moment."""
    M, EI, L = 12.0, 5e3, 60.0
    F0, _, _ = clamped_pinned(M, EI, L, rigid=0.0)
    assert F0 == pytest.approx(1.5 * M / L, rel=1e-14)
    F, x, w = clamped_pinned(M, EI, L, rigid=20.0)
    dw = np.gradient(w, x, edge_order=2)
    assert abs(w[-1] + 20.0 * dw[-1]) < 1e-6 * np.abs(w).max()
    assert F < F0
    with pytest.raises(ValueError, match="rigid tip extension"):
        clamped_pinned(M, EI, L, N=1.0, rigid=5.0)


def test_design_is_read_from_the_scene():
    """The beam models read the FEM's own scene: the experiment's 60 mm, the thread pitch, the tip
    and the force-test cube as the lever's rigid extension, the SCL modulus and the preset."""
    d, mat = BendingDesign.from_scene("cases/bending/8-14-16_dragon_skin_10_block.toml")
    assert (d.wc_mm, d.wf_mm, d.wo_mm, d.length_mm) == (8.0, 14.0, 16.0, 60.0)
    assert d.fiber_pitch_mm == 0.4 and d.tip_extension_mm == 20.0 and d.scl_E_MPa == 100.0
    assert mat["preset"] == "marechal2021_dragon_skin_10"
    free, _ = BendingDesign.from_scene("cases/bending/8-14-16_dragon_skin_10_free.toml")
    assert free.tip_extension_mm == 10.0


def test_law_uniaxial_matches_the_power_law_and_scales():
    """The beam models' silicone is the FEM's energy: within its 1 % fit of the power law, and a
    stress_scale multiplies every stress."""
    from analytic.models import silicone_of

    p = preset("marechal2021_dragon_skin_10")
    raw = PowerLawUniaxial(p["a_kPa"], p["b"], p["c_kPa"], p["d"])
    law = silicone_of({"preset": "marechal2021_dragon_skin_10"})
    e = np.linspace(0.05, 1.5, 30)
    np.testing.assert_allclose(law.stress(e), raw.stress(e), rtol=1e-2)
    scaled = silicone_of({"preset": "marechal2021_dragon_skin_10", "stress_scale": 1.7})
    np.testing.assert_allclose(scaled.stress(e), 1.7 * law.stress(e), rtol=1e-9)
