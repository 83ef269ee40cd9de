"""The report of a big calibration: bounded in size, every outlier still visible (issue 10,
item 8)."""

from __future__ import annotations

import re

import numpy as np

import handeye
from handeye.report import render_report
from handeye.report.residuals import MAX_BARS, binned
from handeye.report.scene import SCENE_POSES, shown_poses
from handeye.sim import simulate


def test_bars_of_consecutive_poses_keep_the_largest_and_the_outliers():
    values = np.arange(10.0)
    values[4] = np.nan
    inliers = np.ones(10, dtype=bool)
    inliers[7] = False
    top, all_in, band = binned(values, inliers, np.arange(10.0) + 0.5, 4)
    assert top.tolist() == [3.0, 7.0, 9.0]  # the NaN is skipped, the last bar is short
    assert all_in.tolist() == [True, False, True]
    assert band is not None and band.tolist() == [3.5, 7.5, 9.5]
    top, _, _ = binned(np.full(3, np.nan), np.ones(3, dtype=bool), None, 4)
    assert np.isnan(top).all()


def test_the_scene_draws_a_sample_with_every_outlier_up_to_the_cap():
    inliers = np.ones(10 * SCENE_POSES, dtype=bool)
    inliers[[3, 17, 4001]] = False
    shown = shown_poses(inliers)
    assert len(shown) <= SCENE_POSES + 3 and {3, 17, 4001} <= set(shown.tolist())
    assert np.all(np.diff(shown) > 0)
    assert shown_poses(np.ones(SCENE_POSES, dtype=bool)).tolist() == list(range(SCENE_POSES))


def test_a_report_of_3000_poses_is_bounded():
    d = simulate(3000, rng=0, outlier_fraction=0.01)
    result = handeye.calibrate(d.T_base_gripper, d.T_cam_target)
    page = render_report(result)
    assert len(re.findall(r'<rect class="bar ', page)) <= 2 * MAX_BARS
    assert len(re.findall(r'<rect class="bar outlier"', page)) >= 1
    assert f"{SCENE_POSES} of the 3000 poses drawn" in page or "of the 3000 poses drawn" in page
    assert len(page) < 2_000_000
