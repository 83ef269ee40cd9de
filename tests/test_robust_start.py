"""The robust start: the screw-congruence pre-filter and RANSAC."""

import numpy as np
import pytest

from handeye.estimation.robust import congruence_outliers, ransac
from handeye.geometry import rotation_distance
from handeye.motions import PoseMotions, camera_chain
from handeye.sim import Noise, simulate


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
def test_prefilter_flags_gross_errors_only(setup):
    for seed in range(20):
        clean = simulate(20, setup=setup, rng=seed)
        flags, _ = congruence_outliers(
            PoseMotions(clean.T_base_gripper, camera_chain(clean.T_cam_target, setup))
        )
        assert not flags.any()
        dirty = simulate(20, setup=setup, rng=seed, outlier_fraction=0.3)
        flags, _ = congruence_outliers(
            PoseMotions(dirty.T_base_gripper, camera_chain(dirty.T_cam_target, setup))
        )
        assert not (flags & ~dirty.outliers).any()  # never an inlier
        assert flags[dirty.outliers].mean() >= 0.8


def test_prefilter_does_not_flag_noise_free_data():
    d = simulate(12, rng=3, noise=Noise.none())
    flags, scores = congruence_outliers(PoseMotions(d.T_base_gripper, d.T_cam_target))
    assert not flags.any() and np.all(scores < 1e-9)


@pytest.mark.parametrize("fraction", [0.0, 0.2, 0.4])
def test_ransac_finds_the_inliers(fraction):
    for seed in range(10):
        d = simulate(20, rng=seed, outlier_fraction=fraction)
        m = PoseMotions(d.T_base_gripper, d.T_cam_target)
        start = ransac(d.T_base_gripper, d.T_cam_target, m, setup="eye-in-hand", rng=seed)
        assert not (start.inliers & d.outliers).any()
        assert start.inliers[~d.outliers].mean() >= 0.8
        assert np.degrees(rotation_distance(start.X, d.X)) < 1.0


def test_ransac_is_repeatable_with_a_seed():
    d = simulate(25, rng=1, outlier_fraction=0.3)
    m = PoseMotions(d.T_base_gripper, d.T_cam_target)
    a = ransac(d.T_base_gripper, d.T_cam_target, m, setup="eye-in-hand", rng=7)
    b = ransac(d.T_base_gripper, d.T_cam_target, m, setup="eye-in-hand", rng=7)
    np.testing.assert_array_equal(a.X, b.X)
    np.testing.assert_array_equal(a.inliers, b.inliers)


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
def test_ransac_keeps_the_clean_poses_of_a_small_set(setup):
    # A minimal set fits its own three poses almost exactly: scored by the plain median, a 5-pose
    # set got its scale from those and kept only them (the noise was then estimated on 3 poses).
    kept = []
    for seed in range(40):
        d = simulate(5, setup=setup, rng=seed, noise=Noise(0.01, 1.0, 0.01, 1.0))
        m = PoseMotions(d.T_base_gripper, camera_chain(d.T_cam_target, setup))
        kept.append(ransac(d.T_base_gripper, d.T_cam_target, m, setup=setup).inliers.sum())
    assert np.mean(np.array(kept) >= 4) >= 0.9, np.bincount(kept)  # it was 5%


def test_prefilter_of_a_single_pose_flags_nothing():
    one = np.eye(4)[None]
    flags, scores = congruence_outliers(PoseMotions(one, one))
    assert flags.tolist() == [False] and scores.tolist() == [0.0]
