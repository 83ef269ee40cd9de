"""Continuous streams: interpolation and smoothing of a stream, the time offset (coarse and
refined), keyframes, the errors at the door, and ``calibrate(..., time_offset=...)``."""

from __future__ import annotations

import numpy as np
import pytest

import handeye
from handeye.errors import InputError
from handeye.estimation.time_offset import coarse_time_offset
from handeye.geometry import (
    interpolate_transforms,
    matrix_from_rotvec,
    rotation_distance,
    transform_from,
    transform_inverse,
)
from handeye.geometry.interpolation import PoseTrajectory
from handeye.keyframes import sample_angular_speeds, select_keyframes
from handeye.sim.streams import simulate_streams
from handeye.streams import StreamOptions
from helpers import assert_transforms_close

OFFSET = 0.123


@pytest.fixture(scope="module")
def streams():
    return simulate_streams(10.0, robot_rate=200.0, camera_rate=30.0, time_offset=OFFSET, rng=3)


@pytest.fixture(scope="module")
def auto(streams):
    s = streams
    return handeye.calibrate(
        s.T_base_gripper,
        s.T_cam_target,
        robot_stamps=s.robot_stamps,
        camera_stamps=s.camera_stamps,
        time_offset="auto",
    )


def assert_X_within(cal, X, k: float = 4.0) -> None:
    """X within ``k`` of the reported 1-sigma (the largest axis) in rotation and translation."""
    sd = np.sqrt(np.diag(cal.covariance_X))
    assert rotation_distance(cal.X[:3, :3], X[:3, :3]) < k * sd[:3].max()
    assert np.linalg.norm(cal.X[:3, 3] - X[:3, 3]) < k * np.sqrt(3) * sd[3:].max()


def screw_motion(t: np.ndarray) -> np.ndarray:
    """A constant angular and linear velocity: what interpolation and smoothing reproduce."""
    omega, v = np.array([0.3, -0.2, 0.5]), np.array([0.1, 0.05, -0.02])
    T0 = transform_from(matrix_from_rotvec([0.2, 0.1, -0.4]), [0.5, 0.0, 0.3])
    R = T0[:3, :3] @ matrix_from_rotvec(np.outer(t, omega))
    return transform_from(R, T0[:3, 3] + np.outer(t, v))


# -- the trajectory ----------------------------------------------------------------------------


def test_trajectory_without_smoothing_is_the_interpolation_and_its_velocity_is_the_slope():
    rng = np.random.default_rng(0)
    stamps = np.cumsum(rng.uniform(0.005, 0.015, 80))
    T = screw_motion(stamps) @ transform_from(matrix_from_rotvec(rng.normal(0, 0.01, (80, 3))), 0)
    traj = PoseTrajectory(stamps, T)
    q = rng.uniform(stamps[0], stamps[-1], 50)
    expected, _ = interpolate_transforms(stamps, T, q)
    assert_transforms_close(traj.at(q), expected, 1e-12, 1e-12)
    h = 1e-7
    omega, v = traj.velocity(q)
    rel = transform_inverse(traj.at(q)) @ traj.at(q + h)
    np.testing.assert_allclose(
        (traj.at(q + h)[:, :3, 3] - traj.at(q)[:, :3, 3]) / h, v, rtol=1e-5, atol=1e-7
    )
    from handeye.geometry import rotvec_from_matrix

    np.testing.assert_allclose(rotvec_from_matrix(rel[:, :3, :3]) / h, omega, atol=1e-5)


def test_smoothing_reproduces_a_constant_velocity_motion_and_averages_the_noise():
    rng = np.random.default_rng(1)
    stamps = np.arange(0.0, 2.0, 0.001) + rng.normal(0, 1e-5, 2000)
    T = screw_motion(stamps)
    q = rng.uniform(0.1, 1.9, 200)
    exact = PoseTrajectory(stamps, T, smoothing=0.005)
    assert_transforms_close(exact.at(q), screw_motion(q), 1e-9, 1e-9)
    omega, v = exact.velocity(q)
    np.testing.assert_allclose(omega, np.broadcast_to([0.3, -0.2, 0.5], omega.shape), atol=1e-6)
    np.testing.assert_allclose(v, np.broadcast_to([0.1, 0.05, -0.02], v.shape), atol=1e-9)
    noisy = T.copy()
    noisy[:, :3, :3] = T[:, :3, :3] @ matrix_from_rotvec(rng.normal(0, 3e-4, (2000, 3)))
    raw = rotation_distance(PoseTrajectory(stamps, noisy).at(q), screw_motion(q))
    smooth = rotation_distance(
        PoseTrajectory(stamps, noisy, smoothing=0.005).at(q), screw_motion(q)
    )
    assert np.sqrt(np.mean(smooth**2)) < 0.35 * np.sqrt(np.mean(raw**2))


def test_no_interpolation_across_a_gap_longer_than_max_gap():
    stamps = np.array([0.0, 0.01, 0.02, 0.5, 0.51])
    T = screw_motion(stamps)
    _, valid = interpolate_transforms(stamps, T, [0.015, 0.2, 0.5, 0.505], max_gap=0.05)
    assert valid.tolist() == [True, False, True, True]
    _, valid = interpolate_transforms(stamps, T, [0.2])
    assert valid.tolist() == [True]  # no limit by default: today's behaviour


# -- the offset ------------------------------------------------------------------------------


def test_coarse_offset_by_cross_correlation_needs_no_X(streams):
    s = streams
    coarse = coarse_time_offset(
        PoseTrajectory(s.robot_stamps, s.T_base_gripper),
        PoseTrajectory(s.camera_stamps, s.T_cam_target),
    )
    assert abs(coarse.offset_s - OFFSET) < 0.02
    assert coarse.correlation > 0.9


def test_auto_offset_is_refined_with_its_sigma_and_the_sign_documented(auto, streams):
    ta = auto.time_alignment
    assert ta.mode == "auto" and ta.time_offset_std_s is not None
    assert ta.time_offset_std_s < 1e-3
    assert abs(ta.time_offset_s - OFFSET) < 4 * ta.time_offset_std_s
    assert abs(ta.time_offset_s - OFFSET) < abs(ta.coarse_offset_s - OFFSET) + 1e-4
    d = auto.to_dict()
    assert d["time_offset_s"] == ta.time_offset_s and d["time_offset_std_s"] > 0
    assert "robot clock minus camera clock" in d["time_alignment"]["sign"]
    assert_X_within(auto, streams.X)


def test_the_offset_sign_is_the_robot_clock_minus_the_camera_clock(streams):
    """A camera latency L (its stamps late by L) is an offset of -L."""
    s = streams
    latency = 0.04
    cal = handeye.calibrate(
        s.T_base_gripper,
        s.T_cam_target,
        robot_stamps=s.robot_stamps,
        camera_stamps=s.camera_stamps + latency,
        time_offset="auto",
    )
    assert abs(cal.time_alignment.time_offset_s - (OFFSET - latency)) < 1e-3


def test_a_given_offset_is_applied_and_a_wrong_one_shows_in_the_residuals(streams, auto):
    s = streams
    kwargs = {"robot_stamps": s.robot_stamps, "camera_stamps": s.camera_stamps}
    right = handeye.calibrate(s.T_base_gripper, s.T_cam_target, time_offset=OFFSET, **kwargs)
    assert right.time_alignment.mode == "given"
    assert right.time_alignment.time_offset_std_s is None
    assert right.to_dict()["time_offset_std_s"] is None
    assert_X_within(right, s.X)
    wrong = handeye.calibrate(
        s.T_base_gripper, s.T_cam_target, time_offset=OFFSET - 0.1, force=True, **kwargs
    )
    assert wrong.residuals.rotation_rms_deg > 2 * right.residuals.rotation_rms_deg


def test_without_a_time_offset_the_json_has_no_time_keys():
    d = handeye.sim.simulate(10, rng=0)
    result = handeye.calibrate(d.T_base_gripper, d.T_cam_target).to_dict()
    assert not {"time_offset_s", "time_offset_std_s", "time_alignment"} & set(result)


# -- keyframes -------------------------------------------------------------------------------


def test_keyframes_are_slow_and_diverse_and_the_counts_add_up(auto):
    ta = auto.time_alignment
    kf = ta.keyframes
    assert kf["selected"] == 40
    total = kf["selected"] + kf["too_fast"] + kf["near_duplicates"] + kf["not_needed"]
    assert total == ta.samples["aligned"]
    assert len(ta.keyframe_stamps) == 40 and np.all(np.diff(ta.keyframe_stamps) > 0)
    assert kf["min_separation_deg"] >= 2.0


def test_keyframes_of_a_stream_that_stands_still_are_near_duplicates():
    T = np.repeat(screw_motion(np.array([0.0, 1.0, 2.0])), 50, axis=0)
    sel = select_keyframes(T, np.zeros(150), count=40)
    assert len(sel.index) == 3 and sel.near_duplicates == 147
    fast = np.linspace(0, 1, 150)
    sel = select_keyframes(T, fast, count=40, max_speed=0.5)
    assert sel.too_fast == int(np.sum(fast > 0.5))


def test_sample_angular_speeds_of_a_constant_rotation():
    t = np.linspace(0, 1, 30)
    np.testing.assert_allclose(
        sample_angular_speeds(t, screw_motion(t)), np.linalg.norm([0.3, -0.2, 0.5])
    )


# -- errors at the door ----------------------------------------------------------------------


def test_streams_that_do_not_overlap_in_time_are_a_clear_error(streams):
    s = streams
    with pytest.raises(InputError, match=r"do not overlap in time.*robot .* camera"):
        handeye.calibrate(
            s.T_base_gripper,
            s.T_cam_target,
            robot_stamps=s.robot_stamps,
            camera_stamps=s.camera_stamps + 100.0,
            time_offset="auto",
        )
    with pytest.raises(InputError, match="fall inside the robot stream"):
        handeye.calibrate(
            s.T_base_gripper,
            s.T_cam_target,
            robot_stamps=s.robot_stamps,
            camera_stamps=s.camera_stamps,
            time_offset=100.0,
        )


def test_motion_too_weak_to_tell_the_offset_is_a_clear_error():
    t_r, t_c = np.arange(0, 10, 0.01), np.arange(0, 10, 0.05)
    G = screw_motion(t_r)  # a constant angular speed: nothing to correlate
    X = transform_from(matrix_from_rotvec([0.1, 0.2, 0.3]), [0.05, 0.0, 0.1])
    C = transform_inverse(X) @ transform_inverse(screw_motion(t_c))
    with pytest.raises(InputError, match="too weak to tell the time offset"):
        handeye.calibrate(G, C, robot_stamps=t_r, camera_stamps=t_c, time_offset="auto")


def test_a_gap_longer_than_the_limit_is_left_out_and_counted(streams):
    s = streams
    keep = (s.robot_stamps < 3.0) | (s.robot_stamps > 4.0)  # a 1 s gap of the robot stream
    cal = handeye.calibrate(
        s.T_base_gripper[keep],
        s.T_cam_target,
        robot_stamps=s.robot_stamps[keep],
        camera_stamps=s.camera_stamps,
        time_offset=OFFSET,
    )
    assert cal.time_alignment.samples["in_robot_gaps"] >= 25
    assert any("in its gaps" in w for w in cal.warnings)
    only_gap = (s.camera_stamps + OFFSET > 3.1) & (s.camera_stamps + OFFSET < 3.9)
    with pytest.raises(
        InputError, match=r"in gaps longer than max_gap .* longest gap of the robot stream is 1 s"
    ):
        handeye.calibrate(
            s.T_base_gripper[keep],
            s.T_cam_target[only_gap],
            robot_stamps=s.robot_stamps[keep],
            camera_stamps=s.camera_stamps[only_gap],
            time_offset=OFFSET,
        )


def test_bad_stamps_and_options_name_what_and_where(streams):
    s = streams
    G, C = s.T_base_gripper, s.T_cam_target
    with pytest.raises(InputError, match="robot_stamps and camera_stamps"):
        handeye.calibrate(G[:20], C[:20], time_offset="auto")
    stamps = s.camera_stamps.copy()
    stamps[7] = stamps[6]
    with pytest.raises(InputError, match=r"T_cam_target stamps must be strictly increasing.*\[7\]"):
        handeye.calibrate(
            G, C, robot_stamps=s.robot_stamps, camera_stamps=stamps, time_offset="auto"
        )
    with pytest.raises(InputError, match="'auto' or a number"):
        handeye.calibrate(
            G, C, robot_stamps=s.robot_stamps, camera_stamps=s.camera_stamps, time_offset="x"
        )
    with pytest.raises(InputError, match="keyframes must be an integer >= 3"):
        handeye.calibrate(
            G,
            C,
            robot_stamps=s.robot_stamps,
            camera_stamps=s.camera_stamps,
            time_offset=0.0,
            stream=StreamOptions(keyframes=2),
        )
    with pytest.raises(InputError, match="edge of the search range"):
        handeye.calibrate(
            G,
            C,
            robot_stamps=s.robot_stamps,
            camera_stamps=s.camera_stamps,
            time_offset="auto",
            stream=StreamOptions(search_range_s=0.05),
        )


def test_eye_to_hand_streams():
    s = simulate_streams(
        8.0, robot_rate=100.0, camera_rate=20.0, time_offset=-0.3, setup="eye-to-hand", rng=5
    )
    cal = handeye.calibrate(
        s.T_base_gripper,
        s.T_cam_target,
        setup="eye-to-hand",
        robot_stamps=s.robot_stamps,
        camera_stamps=s.camera_stamps,
        time_offset="auto",
    )
    ta = cal.time_alignment
    assert abs(ta.time_offset_s + 0.3) < 5 * ta.time_offset_std_s
    assert_X_within(cal, s.X)


def test_a_motion_that_repeats_within_the_search_range_is_ambiguous():
    """A robot that repeats one motion every 1.5 s (its speed every 0.75 s): the offset is known
    only modulo the repetition."""
    t_r, t_c = np.arange(0, 12, 0.01), np.arange(0, 12, 1 / 30)

    def gripper(t):
        phase = 2 * np.pi * t / 1.5
        rotvec = np.stack([0.4 * np.sin(phase), 0.3 * np.sin(2 * phase), 0.2 * np.cos(phase)], -1)
        position = np.stack([0.4 + 0.1 * np.sin(phase), 0.05 * np.cos(phase), np.full_like(t, 0.5)])
        return transform_from(matrix_from_rotvec(rotvec), position.T)

    X = transform_from(matrix_from_rotvec([0.1, 0.2, 0.3]), [0.05, 0.0, 0.1])
    Y = transform_from(matrix_from_rotvec([3.0, 0.1, 0.0]), [0.5, 0.0, -0.2])
    C = transform_inverse(X) @ transform_inverse(gripper(t_c - 0.2)) @ Y
    kwargs = {"robot_stamps": t_r, "camera_stamps": t_c, "time_offset": "auto"}
    with pytest.raises(InputError, match=r"ambiguous.*repeats within the search range \+-2 s"):
        handeye.calibrate(gripper(t_r), C, **kwargs)
    cal = handeye.calibrate(gripper(t_r), C, stream=StreamOptions(search_range_s=0.3), **kwargs)
    assert abs(cal.time_alignment.time_offset_s + 0.2) < 1e-3
