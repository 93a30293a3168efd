"""The grasp envelope (reap.ch6.envelope) and the image-free baselines of Table 6.2."""

from __future__ import annotations

import numpy as np
import pytest

from reap.ch6.envelope import envelope_record, grasp_envelope, tolerances, trial_direction
from reap.ch6.predictors import NOMINAL_GRASP_HEIGHT, ClusterCentre, StraightDown, baseline_predictor
from reap.ch6.servoing import evaluation_trials, servo_rollout


def test_tolerances_read_the_reach_from_the_ideal_grasp_outwards():
    rate = np.array(
        [
            [0.0, 0.0, 0.0],  # dz -6
            [1.0, 1.0, 0.0],  # dz -3
            [1.0, 0.75, 0.25],  # dz 0
            [0.25, 0.0, 0.0],  # dz +3
            [1.0, 1.0, 1.0],  # dz +6: beyond a failed point, not reached
        ]
    )
    envelope = {
        "dxy_mm": np.array([0.0, 5.0, 10.0]),
        "dz_mm": np.array([-6.0, -3.0, 0.0, 3.0, 6.0]),
        "success_rate": rate,
    }
    tol = tolerances(envelope, threshold=0.5)
    assert (tol["xy_mm"], tol["z_below_mm"], tol["z_above_mm"]) == (5.0, 3.0, 0.0)
    assert tolerances({**envelope, "success_rate": rate * 0}, 0.5)["xy_mm"] is None
    with pytest.raises(ValueError, match="dz = 0 and dxy = 0"):
        tolerances({**envelope, "dz_mm": envelope["dz_mm"] + 1})


def test_the_envelope_holds_at_the_grasp_point_and_fails_a_few_mm_above_it(env, segment):
    """Measured with the pipeline's own function: the ideal grasp picks, 4 mm too high still
    holds and 8 mm too high slips off (the thesis's "a few millimetres" of z), 6 mm to the
    side is passively corrected; every cell meets the same clusters."""
    envelope = grasp_envelope(segment, [0.0, 6.0], [-4.0, 0.0, 4.0, 8.0], trials=2, seed=5, env=env)
    rate = envelope["success_rate"]
    assert rate.shape == (4, 2) and envelope["successes"].shape == (4, 2, 2)
    assert rate[1, 0] == 1.0 and rate[2, 0] == 1.0 and rate[3, 0] == 0.0  # ideal and +4 mm pick; +8 mm slips
    assert rate[1, 1] == 1.0  # 6 mm to the side is corrected
    tol = envelope_record(envelope)["tolerances"]
    assert (tol["xy_mm"], tol["z_above_mm"]) == (6.0, 4.0)  # x-y beyond the thesis's "small"; z a few mm
    assert list(envelope["cluster_sizes"]) == [2, 3] and trial_direction(5, 0) != trial_direction(5, 1)


def test_the_baselines_use_no_image_and_servo_to_their_fixed_point(env, segment):
    trial = evaluation_trials(31, 2)[1]
    blank = np.zeros((1, 56, 84, 3), np.uint8)
    for cls in (StraightDown, ClusterCentre):
        predictor = baseline_predictor(cls.name, env)
        assert isinstance(predictor, cls)
        env.reset(options={"rng": evaluation_trials(31, 2)[1].rng, "n_mushrooms": trial.n_mushrooms})
        start = env.tcp_pose()[0]
        predictor.reset()
        g = predictor(blank, np.zeros(1))
        np.testing.assert_allclose(g, predictor(blank * 0 + 255, np.ones(1)))  # the image and z are not read
        centroid = np.mean([m.xy for m in env.layout.cluster.mushrooms], axis=0)
        aim = start[:2] if cls is StraightDown else centroid
        np.testing.assert_allclose(g, [*(aim - start[:2]), NOMINAL_GRASP_HEIGHT - start[2]], atol=1e-9)  # yaw 0
        result = servo_rollout(predictor, env, trial.rng, segment=segment, n_mushrooms=trial.n_mushrooms,
                               max_servo_seconds=6.0)  # fmt: skip
        end = result["trace"]["tcp"][-1]
        assert result["stopped"] and abs(end[2] - NOMINAL_GRASP_HEIGHT) < 2e-3
        if cls is StraightDown:
            np.testing.assert_allclose(end[:2], result["trace"]["tcp"][0][:2], atol=2e-3)
    with pytest.raises(KeyError, match="unknown chapter-6 baseline"):
        baseline_predictor("oracle", env)
