"""make strategies' pipeline (studies/strategies.py) on the tube: load stepping and arc length
run one after another in one invocation, end on the same state, and the ratios are theirs."""

import pytest

from studies.strategies import COMPARISONS, Comparison, main, run_comparison


@pytest.mark.slow
def test_arc_length_and_load_steps_end_on_the_same_tube_and_the_ratios_are_to_the_baseline(tmp_path):
    """The neo-Hookean tube to 45 kPa has no limit point: arc length must land on load
    stepping's end state (inner radius to 1e-6; arc length's last step is a load-controlled
    solve at t_end), and its ratios are its own iterations and solve time over the baseline's."""
    tube = next(c for c in COMPARISONS if c.name == "tube")
    c = Comparison(tube.name, tube.scene, tube.fidelity, tube.quantity, "",
                   {"arc_length": tube.variants["arc_length"]}, tube.what)
    res = run_comparison(c, tmp_path)
    base, al = res["runs"]
    assert base["status"] == al["status"] == "completed", (base["message"], al["message"])
    assert al["end"]["inner_radius_mm"] == pytest.approx(base["end"]["inner_radius_mm"], rel=1e-6)
    assert al["end"]["pressure_kPa"] == pytest.approx(45.0, rel=1e-12)
    assert base["iterations_ratio"] == 1.0
    assert al["iterations_ratio"] == pytest.approx(al["newton_iterations"] / base["newton_iterations"])
    assert al["solve_time_ratio"] == pytest.approx(al["solve_s"] / base["solve_s"])


def test_an_unknown_comparison_is_one_line_naming_the_option(tmp_path, capsys):
    assert main(["--only", "nope", "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip() == "error: --only: no comparison 'nope'"
    assert not (tmp_path / "summary.json").exists()
