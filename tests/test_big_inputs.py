"""Big inputs in linear time and memory (issue 10, item 8): the screening samples pose pairs
beyond a fixed count, says so in the result, and still finds the outliers; up to that count
it is exactly what it was."""

from __future__ import annotations

import numpy as np

import handeye
from handeye.estimation.robust import (
    MAX_SCREEN_PAIRS,
    congruence_outliers,
    ransac,
    screening_pairs,
)
from handeye.motions import SIGN_POSES, PoseMotions, camera_chain, synchronise_signs
from handeye.sim import simulate


def test_sign_synchronisation_through_a_sample_of_paths_gives_the_same_signs():
    d = simulate(3 * SIGN_POSES, rng=4)
    motions = PoseMotions(d.T_base_gripper, d.T_cam_target)
    g, c = motions.g, motions.c * np.where(np.arange(3 * SIGN_POSES) % 3 == 0, -1.0, 1.0)[:, None]
    signs = synchronise_signs(g, c)
    # up to one global sign, the flips undo the signs put in
    flipped = np.where(np.arange(3 * SIGN_POSES) % 3 == 0, -1.0, 1.0)
    assert np.all(signs * flipped == signs[1] * flipped[1])


def test_the_prefilter_samples_pairs_and_still_flags_gross_errors():
    n = 1500
    assert screening_pairs(n)[0] < screening_pairs(n)[1] == n * (n - 1) // 2
    d = simulate(n, rng=5, outlier_fraction=0.1)
    flags, _ = congruence_outliers(PoseMotions(d.T_base_gripper, d.T_cam_target))
    assert not (flags & ~d.outliers).any()
    assert flags[d.outliers].mean() >= 0.8


def test_ransac_scores_on_a_sample_and_judges_every_pose():
    d = simulate(2500, rng=6, outlier_fraction=0.2)
    m = PoseMotions(d.T_base_gripper, d.T_cam_target)
    start = ransac(d.T_base_gripper, d.T_cam_target, m, setup="eye-in-hand", rng=0)
    assert len(start.inliers) == 2500
    assert not (start.inliers & d.outliers).any()
    assert start.inliers[~d.outliers].mean() > 0.99


def test_the_result_states_the_sample_and_the_fit_uses_every_pose():
    d = simulate(1200, rng=7, outlier_fraction=0.05)
    result = handeye.calibrate(d.T_base_gripper, d.T_cam_target)
    figure = result.to_dict()["diagnostics"]["doctor"]["figures"]["screening_pairs"]
    assert figure["pairs"] == 1200 * 1199 // 2 and figure["pairs_used"] < figure["pairs"]
    assert figure["ransac_scored_poses"] == 1000
    assert any("fixed sample of" in w for w in result.warnings)
    assert result.inliers.sum() >= 0.99 * (~d.outliers).sum()
    assert not (result.inliers & d.outliers).any()


def test_up_to_the_cap_every_pair_is_screened_and_nothing_is_said():
    n = 40
    assert n * (n - 1) // 2 <= MAX_SCREEN_PAIRS
    d = simulate(n, rng=8)
    result = handeye.calibrate(d.T_base_gripper, d.T_cam_target)
    figure = result.to_dict()["diagnostics"]["doctor"]["figures"]["screening_pairs"]
    assert figure["pairs_used"] == figure["pairs"] == n * (n - 1) // 2
    assert not any("fixed sample of" in w for w in result.warnings)


def test_small_rotation_pairs_match_the_direct_test():
    d = simulate(300, rng=9, spread_deg=10.0)
    m = PoseMotions(d.T_base_gripper, camera_chain(d.T_cam_target, "eye-in-hand"))
    angle = np.radians(8.0)
    i, j = m.small_rotation_pairs(angle)
    wa = np.abs(m.g[:, :4] @ m.g[:, :4].T) >= np.cos(angle / 2)
    wb = np.abs(m.c[:, :4] @ m.c[:, :4].T) >= np.cos(angle / 2)
    ei, ej = np.nonzero(np.triu(wa | wb, 1))
    assert len(i) > 100 and np.array_equal(i, ei) and np.array_equal(j, ej)
