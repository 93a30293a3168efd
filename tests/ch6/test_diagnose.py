"""The chapter-6 diagnosis: height bins, the z-reading line and the closed-loop counts."""

import numpy as np
import pytest

from reap.ch6.diagnose import HEIGHT_BINS_MM, _bin_rows, closed_loop_diagnosis, z_reading_fit


def test_bins_sign_the_height_error_and_count_every_row():
    true = np.array([[0.0, 0.0, -0.002], [0.0, 0.0, -0.050], [0.003, 0.004, -0.050]])
    pred = true + np.array([[0.0, 0.0, -0.004], [0.0, 0.0, 0.002], [0.0, 0.0, 0.002]])
    rows = _bin_rows(-true[:, 2] * 1e3, pred, true)
    assert len(rows) == len(HEIGHT_BINS_MM) - 1 and sum(r["n"] for r in rows) == 3
    low = next(r for r in rows if r["height_mm"] == [1.0, 3.0])
    assert low["z_error_mm"] == pytest.approx(-4.0)  # predicted lower than true: drives the gripper down
    high = next(r for r in rows if r["height_mm"] == [40.0, 80.0])
    assert high["n"] == 2 and high["z_error_mm"] == pytest.approx(2.0) and high["xy_error_mm"] == pytest.approx(0.0)


def test_z_reading_line_recovers_the_grasp_height():
    z = np.linspace(0.02, 0.15, 50)
    a, b = z_reading_fit(z, 0.017 - z)
    assert a == pytest.approx(0.017) and b == pytest.approx(-1.0)


def test_closed_loop_counts_steps_below_the_grasp_that_say_down():
    # One trial descends through the grasp point to 5 mm below it, still predicting "down".
    heights = np.array([0.030, 0.010, 0.000, -0.003, -0.005])
    true = np.stack([np.zeros(5), np.zeros(5), -heights], axis=1)
    pred = true.copy()
    pred[:, 2] = -0.004
    visited = {
        "trial": np.zeros(5, np.int64),
        "step": np.arange(5),
        "prediction": pred,
        "target_rel": true,
        "trial_index": np.array([0]),
        "trial_stopped": np.array([False]),
        "trial_success": np.array([False]),
    }
    out = closed_loop_diagnosis(visited)
    assert out["below_grasp"] == {"steps": 2, "steps_predicting_down": 2, "trials_reaching": 1}
    trial = out["trials"][0]
    assert trial["lowest_height_mm"] == pytest.approx(-5.0) and trial["first_step_below_grasp"] == 3
    assert out["stopped_by_rule"] == 0
