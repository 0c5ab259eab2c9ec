"""The post-processing of ``make leg`` (studies/leg.py) on synthetic histories with known answers:
per-chamber records at each chamber's own target and with all full, the gradient along the leg,
and Model A against Model B compared at equal chamber pressure."""

import numpy as np
import pytest

from studies.leg import MMHG_KPA, at_equal_pressure, cuff_record, gradient, sensor_vs_chamber

CENTRES = [-75.0, 0.0, 75.0]


def history(starts: list[float], rise: float, t_end: float, skin: float = 0.9, n_steps: int = 61) -> list[dict]:
    """Three chambers, chamber k rising 0 -> 120 mmHg from starts[k] over ``rise`` s, held; the
    skin under each at ``skin`` x its own chamber pressure plus 2 % of the neighbour's."""
    steps = []
    for t in np.linspace(t_end / (n_steps - 1), t_end, n_steps - 1):
        p = [120.0 * min(max((t - a) / rise, 0.0), 1.0) for a in starts]
        s = {"t": float(t)}
        for k in range(3):
            near = sum(p[j] for j in (k - 1, k + 1) if 0 <= j < 3)
            mean = (skin * p[k] + 0.02 * near) * MMHG_KPA
            s.update({f"p{k + 1}_mmHg": p[k], f"skin_mean_{k + 1}_kPa": mean, f"skin_peak_{k + 1}_kPa": 1.5 * mean,
                      f"sensor_{k + 1}_kPa": 1.01 * mean, f"skin_force_{k + 1}_N": 1e-3 * mean * 1000.0})
        steps.append(s)
    return steps


def run(h: list[dict]) -> dict:
    return {"history": h, "status": "completed", "wall_s": 1.0}


def test_cuff_record_own_target_and_all_full():
    h = history([0.0, 2.0, 4.0], rise=2.0, t_end=6.0)
    rec = cuff_record(run(h), CENTRES, {1: 10.0})
    assert rec["all_full_t_s"] == pytest.approx(6.0)
    c1 = rec["chambers"]["1"]
    # chamber 1 full at 2 s with chamber 2 still at 0: 0.9 of 120 mmHg; all full: 0.9 + 0.02 of one neighbour
    assert c1["at_own_120mmHg"]["t_s"] == pytest.approx(2.0)
    assert c1["at_own_120mmHg"]["transmission_mean"] == pytest.approx(0.9)
    assert c1["all_full"]["transmission_mean"] == pytest.approx(0.92)
    assert rec["chambers"]["2"]["all_full"]["transmission_mean"] == pytest.approx(0.94)
    assert c1["all_full"]["contact_area_mm2"] == 10.0
    # all full: 0.92, 0.94, 0.92 x 120 mmHg over 75 mm: +0.02 * 120 / 7.5 cm, then back down
    assert rec["gradient_all_full_mmHg_per_cm"] == pytest.approx([0.32, -0.32])


def test_gradient_sign_toward_the_knee():
    s = {f"skin_mean_{k}_kPa": v * MMHG_KPA for k, v in ((1, 40.0), (2, 30.0), (3, 30.0))}
    assert gradient(s, 3, CENTRES) == pytest.approx([-10.0 / 7.5, 0.0])


def test_sensor_pairs_skip_the_empty_chamber():
    h = history([0.0, 2.0, 4.0], rise=2.0, t_end=6.0, n_steps=7)
    a, b = sensor_vs_chamber(h, [3])
    assert len(a) == 2 and np.all(b > 0)  # chamber 3 is inflated at 5 and 6 s only


def test_equal_pressure_pairs_the_same_branch():
    """Model A (all together) against Model B (in sequence) with the same skin law: the pairs at
    equal chamber pressure differ only by the neighbours' share, which A has at every pressure and
    B not yet (chamber 1 rises while 2 is empty)."""
    ha = history([0.0, 0.0, 0.0], rise=6.0, t_end=6.0)
    hb = history([0.0, 2.0, 4.0], rise=2.0, t_end=6.0, n_steps=241)
    a, b = at_equal_pressure(ha, hb, 1, "skin_mean_1_kPa")
    p = np.array([s["p1_mmHg"] for s in ha])
    assert a == pytest.approx((0.92 * p) * MMHG_KPA)
    assert b == pytest.approx((0.9 * p) * MMHG_KPA, rel=1e-9)


def test_equal_pressure_skips_what_b_never_reached():
    """A run b that ended short (chamber 1 to 60 mmHg): only a's steps up to 60 mmHg are paired."""
    ha = history([0.0, 0.0, 0.0], rise=6.0, t_end=6.0)
    hb = [s for s in history([0.0, 2.0, 4.0], rise=2.0, t_end=6.0, n_steps=241) if s["t"] <= 1.0 + 1e-9]
    a, b = at_equal_pressure(ha, hb, 1, "skin_mean_1_kPa")
    p = np.array([s["p1_mmHg"] for s in ha])
    assert len(a) == int((p <= 60.0 + 1e-9).sum()) and b == pytest.approx(0.9 * p[p <= 60.0 + 1e-9] * MMHG_KPA)
