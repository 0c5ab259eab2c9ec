"""Agreement statistics against a published and a hand-computed data set."""

import numpy as np
import pytest

from analysis.agreement import bland_altman, icc_3_1

# Shrout & Fleiss (1979), Table 2: six targets rated by four judges.
SHROUT_FLEISS = np.array([[9, 2, 5, 8], [6, 1, 3, 2], [8, 4, 6, 8], [7, 1, 2, 6], [10, 5, 6, 9], [6, 2, 4, 7]])


def test_icc_3_1_matches_shrout_fleiss():
    assert icc_3_1(SHROUT_FLEISS) == pytest.approx(0.71, abs=0.005)  # published: .71


def test_icc_of_identical_series_is_one_and_of_offset_series_too():
    x = np.array([1.0, 3.0, 2.0, 5.0, 4.0])
    assert icc_3_1(np.c_[x, x]) == pytest.approx(1.0)
    assert icc_3_1(np.c_[x, x + 10.0]) == pytest.approx(1.0)  # consistency ignores a constant offset


def test_bland_altman_hand_computed():
    a = np.array([1.0, 2.0, 3.0, 4.0])
    b = np.array([1.1, 1.9, 3.2, 3.8])
    ba = bland_altman(a, b)  # d = (-0.1, 0.1, -0.2, 0.2): mean 0, s_d = sqrt(0.1 / 3)
    assert ba.bias == pytest.approx(0.0, abs=1e-15)
    assert ba.sd == pytest.approx(np.sqrt(0.1 / 3))
    assert ba.upper == pytest.approx(1.96 * np.sqrt(0.1 / 3)) and ba.lower == pytest.approx(-ba.upper)


def test_bad_series_are_rejected():
    with pytest.raises(ValueError, match="equal length"):
        bland_altman([1.0, 2.0], [1.0])
