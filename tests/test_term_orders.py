"""The error by parts of the grid (studies/term_orders.py) on closed-form expansions:
f = F + sum_k c_k h_k^p_k (+ c12 h_1 h_2), h_k = 1 / m_k, each part refined alone."""

import dataclasses

import pytest

from studies import richardson, term_orders
from studies.pareto_families import FAMILIES

F = 1.1153


def levels(f, parts: int = 2):
    """f(m_1, .., m_K) at refine 1, each part at 2 and 3 alone, and refine 2, 3 (every part)."""
    one = (1,) * parts
    alone = {f"p{k}": tuple(f(*(m if j == k else 1 for j in range(parts))) for m in (2, 3)) for k in range(parts)}
    return f(*one), alone, {r: f(*(r,) * parts) for r in (2, 3)}


def test_opposite_sign_terms_no_order_on_the_levels_each_part_its_own():
    """Two terms of opposite sign, orders 2 and 1.5 (the block force's case): the family's three
    levels show no order, each part alone shows its own and the limit is F exactly; no mixed terms."""
    def f(m1, m2):
        return F + 0.02 * m1 ** -2.0 - 0.02 * m2 ** -1.5

    f1, alone, lv = levels(f)
    assert richardson.observed_order((f1, lv[2], lv[3])) is None
    res = term_orders.by_parts(f1, alone, lv)
    assert res["parts"]["p0"]["observed_order"] == pytest.approx(2.0, abs=1e-6)
    assert res["parts"]["p1"]["observed_order"] == pytest.approx(1.5, abs=1e-6)
    assert res["extrapolated"] == pytest.approx(F, abs=1e-12)
    assert res["additive_limit"] == pytest.approx(F, abs=1e-12)
    assert res["mixed"]["2"]["mixed"] == pytest.approx(0.0, abs=1e-14)
    assert res["mixed"]["3"]["mixed"] == pytest.approx(0.0, abs=1e-14)
    # the estimate: 1.25 x what each part leaves at x3, summed
    left = 0.02 / 9 + 0.02 * 3 ** -1.5
    assert res["error_estimate"] == pytest.approx(1.25 * left, rel=1e-6)


def test_mixed_term_measured_in_closed_form_and_bounded():
    """With c12 h_1 h_2 (both parts order 1): I_r = c12 (1 - 1/r)^2, so I_2 = c12 / 4 and
    I_3 = 4 c12 / 9; the additive limit is F - c12, the corrected refine 3 is F - 5 c12 / 9, and
    the estimate (the parts' GCIs plus |I_3|) covers that error."""
    c1, c2, c12 = 0.01, -0.015, 0.004

    def f(m1, m2):
        return F + c1 / m1 + c2 / m2 + c12 / (m1 * m2)

    f1, alone, lv = levels(f)
    res = term_orders.by_parts(f1, alone, lv)
    assert res["mixed"]["2"]["mixed"] == pytest.approx(c12 / 4, rel=1e-9)
    assert res["mixed"]["3"]["mixed"] == pytest.approx(4 * c12 / 9, rel=1e-9)
    assert res["additive_limit"] == pytest.approx(F - c12, abs=1e-12)
    assert res["extrapolated"] == pytest.approx(F - 5 * c12 / 9, abs=1e-12)
    assert res["error_estimate"] >= abs(res["extrapolated"] - F)


def test_without_refine_3_only_the_additive_limit():
    f1, alone, lv = levels(lambda m1, m2: F + 0.01 / m1 ** 2 + 0.01 / m2 ** 2)
    res = term_orders.by_parts(f1, alone, {2: lv[2]})
    assert "extrapolated" not in res and res["additive_limit"] == pytest.approx(F, abs=1e-12)
    assert "no refine 3" in res["note"]


def test_analyse_and_reports_from_rows():
    """The study's analysis of run rows (each quantity of the block family), its page, and the
    line ``make pareto``'s summary gives it."""
    from studies import pareto
    from studies.pareto_families import FAMILIES

    fam = FAMILIES["bending_block"]
    keys = list(fam.qois([]))

    def f(m):  # m: the four parts' divisions
        return F + 0.02 * m[0] ** -2.0 - 0.02 * m[2] ** -1.5 + 0.001 / m[1]

    def row(label, m):
        return {"label": label, "dofs": 1, "wall_s": 1.0, "newton_iterations": 1, **{k: f(m) for k in keys}}

    parts = term_orders.PARTS
    rows = {"reference_r1": row("reference_r1", (1, 1, 1, 1))}
    for i, part in enumerate(parts):
        for m in (2, 3):
            rows[f"{part}_x{m}"] = row(f"{part}_x{m}", tuple(m if j == i else 1 for j in range(4)))
    levels = {k: {r: f((r,) * 4) for r in (2, 3)} for k in keys}
    res = term_orders.analyse("bending_block", fam, rows, levels, parts)
    q = res["quantities"][fam.key]
    assert q["extrapolated"] == pytest.approx(F, abs=1e-12)
    assert q["parts"]["spans"]["observed_order"] is None  # it does not move: no order, nothing left
    assert "refine 3 corrected" in term_orders.summary_md(res)
    fam_res = {"family": "bending_block", "case": fam.case, "key": fam.key, "reference": {}, "points": [],
               "front": [], "by_parts": res}
    assert "By parts of the grid" in pareto.summary_md([fam_res])


def test_the_parts_limit_is_the_reference_only_where_the_levels_show_no_order():
    """make pareto's reference of a quantity (studies/pareto.py: by_parts_reference): the levels'
    own where they observe an order; the parts' limit where they do not, the ladder's errors then
    against it."""
    from studies import pareto

    fam = dataclasses.replace(FAMILIES["bending_block"], levels=(1, 2, 3))

    def f(m):
        return F + 0.02 * m[0] ** -2.0 - 0.02 * m[2] ** -1.5

    lv = {r: f((r,) * 4) for r in (1, 2, 3)}
    rows = [{"label": f"reference_r{r}", "dofs": r, "wall_s": 1.0, fam.key: lv[r]} for r in (1, 2, 3)]
    rows.append({"label": "fast", "dofs": 1, "wall_s": 1.0, fam.key: 1.02 * F})
    alone = {p: tuple(f(tuple(m if j == i else 1 for j in range(4))) for m in (2, 3))
             for i, p in enumerate(term_orders.PARTS)}
    parts = {"quantities": {fam.key: term_orders.by_parts(lv[1], alone, {2: lv[2], 3: lv[3]})}}
    plain = pareto.analyse("bending_block", fam, [dict(r) for r in rows])
    assert plain["reference"]["observed_order"] is None and plain["reference"]["extrapolated"] == lv[3]
    res = pareto.analyse("bending_block", fam, [dict(r) for r in rows], parts)
    assert res["reference"]["from_parts"] and res["reference"]["extrapolated"] == pytest.approx(F, abs=1e-12)
    assert res["reference"]["plain"] == plain["reference"]
    fast = next(p for p in res["points"] if p["label"] == "fast")
    assert fast["error_rel"] == pytest.approx(0.02, rel=1e-9)
    # an order observed on the levels keeps them as the reference
    smooth = [{**r, fam.key: F + 0.01 / r["dofs"] ** 2} for r in rows[:3]]
    kept = pareto.analyse("bending_block", fam, smooth, parts)["reference"]
    assert "from_parts" not in kept and kept["observed_order"] == pytest.approx(2.0, rel=1e-8)
