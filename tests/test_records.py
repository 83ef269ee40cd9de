"""Typed records: a Calibration is built once from its records, which render the JSON contract;
validated poses go inward once; an image calibration has a Calibration."""

import argparse
import dataclasses

import numpy as np
import pytest

import handeye
from handeye.calibration import calibrate_poses
from handeye.diagnostics.doctor import Diagnosis
from handeye.estimation.model import LOSSES
from handeye.geometry import transform_inverse
from handeye.motions import PAIRINGS, SETUPS
from handeye.poses import Poses
from handeye.records import ClosedFormSummary, NoiseLevels, Observability, Refinement, Screening
from handeye.sim import simulate


@pytest.fixture(scope="module")
def dirty():
    return simulate(20, rng=1, outlier_fraction=0.2)


@pytest.fixture(scope="module")
def auto(dirty):
    return handeye.calibrate(dirty.T_base_gripper, dirty.T_cam_target)


def test_auto_result_is_its_records(auto, dirty):
    assert isinstance(auto.doctor, Diagnosis) and auto.doctor.ok
    assert isinstance(auto.screening, Screening)
    assert isinstance(auto.closed_form, ClosedFormSummary)
    assert isinstance(auto.observability, Observability)
    assert isinstance(auto.noise, NoiseLevels) and isinstance(auto.refinement, Refinement)
    d = auto.diagnostics
    assert auto.screening.outliers == tuple(np.flatnonzero(dirty.outliers))
    assert d["outliers"] == list(auto.screening.outliers)
    assert d["n_inliers"] == auto.screening.n_inliers == int(auto.inliers.sum())
    assert d["noise"]["source"] == auto.noise.source == "estimated"
    assert d["noise"]["robot_rotation_deg"] == np.degrees(auto.noise.model.robot_rotation)
    assert d["maximum_likelihood"]["cost"] == auto.refinement.cost
    assert d["closed_form"]["rotation_axis"] is None and auto.observability.rank_deficiency == 0
    assert d["doctor"] == auto.doctor.to_dict()
    assert auto.to_dict()["diagnostics"] == d


def test_a_calibration_is_not_changed_after_it_is_built(auto):
    assert isinstance(auto.warnings, tuple)
    with pytest.raises(dataclasses.FrozenInstanceError):
        auto.warnings = ("x",)  # type: ignore[misc]
    auto.diagnostics["outliers"] = "changed"
    assert auto.diagnostics["outliers"] == list(auto.screening.outliers)
    noted = auto.with_warnings("applied fix for quaternion-order: read the file as xyzw")
    assert noted.warnings == (
        *auto.warnings,
        "applied fix for quaternion-order: read the file as xyzw",
    )
    assert "applied fix" not in " ".join(auto.warnings)
    assert noted.to_dict()["warnings"][-1].startswith("applied fix")


def test_the_doctor_goes_into_the_result_at_construction(dirty):
    G = transform_inverse(dirty.T_base_gripper)
    cal = handeye.calibrate(G, dirty.T_cam_target, fix_conventions=True)
    assert cal.doctor is not None and cal.doctor.codes() == ["robot-inverted"]
    assert cal.diagnostics["doctor"]["findings"][0]["code"] == "robot-inverted"
    assert any(w.startswith("applied fix for robot-inverted") for w in cal.warnings)
    np.testing.assert_allclose(cal.T_base_gripper, dirty.T_base_gripper, atol=1e-12)


def test_a_closed_form_has_only_its_summary(dirty):
    cal = handeye.calibrate(
        dirty.T_base_gripper, dirty.T_cam_target, method="tsai", pairing="consecutive"
    )
    assert cal.doctor is cal.screening is cal.noise is cal.refinement is cal.observability is None
    assert cal.closed_form is not None and cal.closed_form.pairing == "consecutive"
    d = cal.diagnostics
    assert list(d)[:3] == ["n_poses", "solver", "pairing"]
    assert d["solver"] == "tsai" and d["motions_used"] == cal.closed_form.motions_used
    assert "doctor" not in d and "closed_form" not in d


def test_validated_poses_enter_once(dirty, auto):
    poses = Poses.checked(dirty.T_base_gripper, dirty.T_cam_target, "eye-in-hand")
    again = calibrate_poses(poses)
    np.testing.assert_array_equal(again.X, auto.X)
    assert again.to_dict() == auto.to_dict()
    assert len(poses.take(auto.inliers)) == int(auto.inliers.sum())
    eth = Poses(dirty.T_base_gripper, dirty.T_cam_target, "eye-to-hand")
    np.testing.assert_allclose(eth.C, transform_inverse(dirty.T_cam_target))
    with pytest.raises(handeye.InputError, match="unknown setup"):
        Poses.checked(dirty.T_base_gripper, dirty.T_cam_target, "eye-on-hand")
    with pytest.raises(handeye.InputError, match="at least 3 poses"):
        Poses.checked(dirty.T_base_gripper[:2], dirty.T_cam_target[:2], "eye-in-hand")
    with pytest.raises(handeye.InputError, match="T_cam_target"):
        Poses.checked(dirty.T_base_gripper, dirty.T_cam_target[:, :3], "eye-in-hand")


def test_cli_choices_are_the_library_constants():
    from handeye.cli import calibrate, check

    parser = argparse.ArgumentParser()
    commands = parser.add_subparsers()
    calibrate.add_parser(commands)
    check.add_parser(commands)
    choices = {
        (name, action.dest): tuple(action.choices)
        for name, sub in commands.choices.items()
        for action in sub._actions
        if action.choices is not None
    }
    assert choices[("calibrate", "setup")] == SETUPS == ("eye-in-hand", "eye-to-hand")
    assert choices[("check", "setup")] == SETUPS
    assert choices[("calibrate", "pairing")] == PAIRINGS == ("all", "consecutive", "reference")
    assert choices[("calibrate", "loss")] == LOSSES == ("none", "huber", "cauchy")


def test_an_image_calibration_has_a_calibration():
    pytest.importorskip("cv2")
    from handeye.geometry.camera import project
    from handeye.sim.images import board_frame
    from handeye.vision import Detection, Intrinsics, calibrate_from_images, parse_board
    from handeye.vision.result import ImageCalibration

    K = np.array([[880.0, 0.0, 515.0], [0.0, 880.0, 382.0], [0.0, 0.0, 1.0]])
    camera = Intrinsics(K, np.zeros(5), (1024, 768))
    board = parse_board("charuco:7x5:0.03:0.022:DICT_4X4_50")
    d = simulate(10, rng=5, noise=handeye.sim.Noise(0.005, 0.02, 0.0, 0.0))
    T = d.true_T_cam_target @ board_frame(board)
    rng = np.random.default_rng(5)
    dets = []
    for k, T_k in enumerate(T):
        uv = project(board.object_points @ T_k[:3, :3].T + T_k[:3, 3], K, camera.dist)
        uv = uv + rng.normal(0.0, 0.1, uv.shape)
        dets.append(Detection(f"view_{k:02d}.png", board.spec, True, uv, board.ids, (1024, 768)))
    cal = calibrate_from_images(d.T_base_gripper, dets, board, intrinsics=camera)
    assert isinstance(cal, ImageCalibration) and isinstance(cal.calibration, handeye.Calibration)
    assert cal.X is cal.calibration.X and cal.setup == cal.calibration.setup == "eye-in-hand"
    assert cal.warnings == cal.calibration.warnings
    assert cal.final_fit is cal.corner_fit and cal.corner_fit is not None
    assert cal.corner_fit.on == "board corners through the robot chain"
    # the pose-level records are the start's: its fit is the start's, the image's the corners'
    assert cal.calibration.refinement is not None and cal.calibration.doctor is not None
    d_img = cal.to_dict()["diagnostics"]
    assert d_img["start_maximum_likelihood"] == cal.calibration.refinement.to_dict()
    assert d_img["maximum_likelihood"] == cal.corner_fit.to_dict()
    assert d_img["refinement"]["pixel_sigma"] == cal.corner_refinement.pixel_sigma
    assert cal.to_dict()["intrinsics"]["source"] == cal.intrinsics_source == "given"
