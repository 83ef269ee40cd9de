"""The image pipeline: candidate selection by the robot, calibrate_from_images, real data, bad
input."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import handeye
from handeye.errors import InputError
from handeye.estimation.reprojection import Corners, chain_reprojection
from handeye.geometry import (
    matrix_from_rotvec,
    rotation_distance,
    transform_from,
    translation_distance,
)
from handeye.geometry.camera import project
from handeye.sim import Noise, simulate
from handeye.vision import (
    Detection,
    Intrinsics,
    flip_board_order,
    parse_board,
    pose_candidates,
    reorder_corners,
)
from handeye.vision import pipeline as pipeline_module
from handeye.vision.pipeline import calibrate_from_images, iter_detections
from handeye.vision.selection import select_candidates
from helpers import assert_transforms_close

cv2 = pytest.importorskip("cv2")

K = np.array([[880.0, 0.0, 515.0], [0.0, 880.0, 382.0], [0.0, 0.0, 1.0]])
DIST = np.array([-0.2, 0.08, 0.0, 0.0, 0.0])
SIZE = (1024, 768)
CAMERA = Intrinsics(K, DIST, SIZE)
SETUPS = ["eye-in-hand", "eye-to-hand"]
KUKA_SPEC = "chessboard:17x24:0.015"


def about_centre(board, degrees: float) -> np.ndarray:
    c = board.object_points.mean(axis=0)
    R = matrix_from_rotvec([0.0, 0.0, np.radians(degrees)])
    return transform_from(R, c - R @ c)


def synthetic(board, setup: str, seed: int, n: int = 12, noise_px: float = 0.1):
    """Projected corners (with noise) of ``board`` along a simulated trajectory: the measured
    robot poses, the detections, and the truth (X, Y, T_cam_board) in the board frame."""
    from handeye.sim.images import board_frame

    d = simulate(n, setup=setup, rng=seed, noise=Noise(0.005, 0.02, 0.0, 0.0))
    S = board_frame(board)
    T = d.true_T_cam_target @ S
    X, Y = (d.X, d.Y @ S) if setup == "eye-in-hand" else (d.X @ S, d.Y)
    rng = np.random.default_rng(seed)
    dets = []
    for k, T_k in enumerate(T):
        uv = project(board.object_points @ T_k[:3, :3].T + T_k[:3, 3], K, DIST)
        uv = uv + rng.normal(0.0, noise_px, uv.shape)
        dets.append(Detection(f"view_{k:02d}.png", board.spec, True, uv, board.ids, SIZE))
    return d.T_base_gripper, dets, X, Y, T


# --- corner orderings and IPPE candidates fixed by the robot ----------------------------------


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("flipped_share", [0.25, 0.67])
def test_flipped_corner_orderings_are_fixed_by_the_robot(setup: str, flipped_share: float) -> None:
    board = parse_board("chessboard:8x6:0.025")  # symmetric: 180-degree ambiguity
    G, dets, X, Y, _ = synthetic(board, setup, seed=3)
    n = len(dets)
    flipped = np.zeros(n, dtype=bool)
    flipped[np.random.default_rng(4).choice(n, round(flipped_share * n), replace=False)] = True
    injected = [flip_board_order(d, board) if f else d for d, f in zip(dets, flipped, strict=True)]
    cal = calibrate_from_images(G, injected, board, intrinsics=CAMERA, setup=setup)
    # the most common ordering is kept (the gauge): a minority of flipped images is turned back
    majority = flipped.sum() > n / 2
    orderings = np.array([r.ordering_deg for r in cal.images])
    np.testing.assert_array_equal(orderings == 180, flipped ^ majority)
    gauge = about_centre(board, 180.0) if majority else np.eye(4)
    X_true, Y_true = (X, Y @ gauge) if setup == "eye-in-hand" else (X @ gauge, Y)
    assert_transforms_close(cal.X, X_true, rot_tol=np.radians(0.05), trans_tol=3e-4)
    assert_transforms_close(cal.Y, Y_true, rot_tol=np.radians(0.05), trans_tol=1e-3)
    assert all(r.used for r in cal.images)
    assert cal.reprojection_rms_px < 0.5
    # the orderings as detected do not fit the chain: the test can fail
    as_detected = Corners.from_views(
        [board.object_points[d.ids] for d in injected], [d.image_points for d in injected]
    )
    err, _ = chain_reprojection(G, as_detected, K, DIST, cal.X, cal.Y, setup=setup)
    assert np.sqrt(np.mean(np.sum(err**2, axis=1))) > 20 * cal.reprojection_rms_px


def test_quarter_turn_orderings_of_a_square_board() -> None:
    """A square chessboard has four orderings; turned orderings injected in every image, the
    most common is kept and every other image is brought to it."""
    board = parse_board("chessboard:6x6:0.03")
    assert board.symmetries == (90, 180, 270)
    G, dets, X, Y, _ = synthetic(board, "eye-to-hand", seed=5)
    turns = np.array([90, 90, 90, 90, 90, 90, 90, 0, 180, 270, 90, 0])
    injected = [reorder_corners(d, board, int(r)) for d, r in zip(dets, turns, strict=True)]
    cal = calibrate_from_images(G, injected, board, intrinsics=CAMERA, setup="eye-to-hand")
    orderings = np.array([r.ordering_deg for r in cal.images])
    np.testing.assert_array_equal((orderings + turns) % 360, 90)  # one consistent frame
    assert np.sum(orderings == 0) == 8  # the majority, as detected
    gauge = about_centre(board, -90.0)
    assert_transforms_close(cal.X, X @ gauge, rot_tol=np.radians(0.05), trans_tol=3e-4)
    assert_transforms_close(cal.Y, Y, rot_tol=np.radians(0.05), trans_tol=1e-3)  # base->camera
    assert cal.reprojection_rms_px < 0.5


def ambiguous_views(setup: str, seed: int):
    """A small board far away: both IPPE solutions are local minima of similar error."""
    board = parse_board("chessboard:9x6:0.008")
    G, dets, X, _, T = synthetic(board, setup, seed, n=15, noise_px=0.3)
    return board, G, pose_candidates(dets, board, CAMERA), X, T


def is_true(candidate, T_true) -> bool:
    return bool(rotation_distance(candidate.T_cam_target, T_true) < np.radians(3.0))


@pytest.mark.parametrize("setup", SETUPS)
def test_wrong_ippe_candidates_are_fixed_by_the_robot(setup: str) -> None:
    board, G, candidates, X, T = ambiguous_views(setup, seed=1)
    # inject: put the wrong IPPE solution first wherever the image alone cannot rule it out
    swapped = []
    for cands, T_true in zip(candidates, T, strict=True):
        if len(cands) == 2 and cands[1].refined:
            cands = [cands[1], cands[0]] if is_true(cands[0], T_true) else cands
        swapped.append(cands)
    wrong_first = sum(not is_true(c[0], t) for c, t in zip(swapped, T, strict=True))
    assert wrong_first >= 8, "the test needs ambiguous views"
    selection = select_candidates(G, swapped, board, setup=setup)
    chosen = [c[k] for c, k in zip(swapped, selection.chosen, strict=True)]
    assert all(is_true(c, t) for c, t in zip(chosen, T, strict=True))
    assert_transforms_close(selection.X, X, rot_tol=np.radians(0.5), trans_tol=3e-3)
    # the same through the pipeline, with pose_candidates made to return the swapped lists
    _, dets, *_ = synthetic(board, setup, seed=1, n=15, noise_px=0.3)
    monkey = pytest.MonkeyPatch()
    monkey.setattr(pipeline_module, "pose_candidates", lambda *args: swapped)
    try:
        cal = calibrate_from_images(G, dets, board, intrinsics=CAMERA, setup=setup)
    finally:
        monkey.undo()
    assert all(is_true(r, t) for r, t in zip(cal.images, T, strict=True))
    assert_transforms_close(cal.X, X, rot_tol=np.radians(0.3), trans_tol=2e-3)


def test_selection_keeps_the_images_own_evidence() -> None:
    """An unrefined IPPE solution (no local minimum) or one of much higher error is never
    chosen, however the robot disagrees."""
    board, G, candidates, *_ = ambiguous_views("eye-in-hand", seed=2)
    G_bad = G.copy()
    G_bad[4] = G[4] @ transform_from(matrix_from_rotvec([0.3, 0.0, 0.0]), [0.05, 0.0, 0.0])
    selection = select_candidates(G_bad, candidates, board)
    for cands, k in zip(candidates, selection.chosen, strict=True):
        best = min(c.rms_px for c in cands)
        assert cands[k].refined or cands[k].rms_px == best
        assert cands[k].rms_px <= 2 * best + 0.5
    assert selection.distance_m[4] > 10 * np.median(selection.distance_m)


def test_select_candidates_validates_the_robot_poses_at_its_door() -> None:
    board, G, candidates, *_ = ambiguous_views("eye-in-hand", seed=2)
    G_bad = G.copy()
    G_bad[3, :3, :3] *= 2.0  # no rotation
    with pytest.raises(InputError, match=r"T_base_gripper\[3\]"):
        select_candidates(G_bad, candidates, board)


def test_each_step_runs_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """One image calibration with an image left out (a wrong robot pose): the robot poses are
    validated once, the convention doctor and the ``auto`` pipeline run once (on the images
    kept), and the public ``handeye.calibrate`` not at all."""
    import handeye.calibration
    import handeye.poses
    from handeye.vision import selection as selection_module

    calls: dict[str, int] = {"validate": 0, "doctor": 0, "auto": 0, "calibrate": 0}

    def counted(module, name: str, key: str) -> None:
        original = getattr(module, name)

        def wrapper(*args, **kwargs):
            name = args[1] if len(args) > 1 else kwargs.get("name")
            if key != "validate" or name == "T_base_gripper":
                calls[key] += 1
            return original(*args, **kwargs)

        monkeypatch.setattr(module, name, wrapper)

    for module in (pipeline_module, selection_module, handeye.poses):
        counted(module, "check_transforms", "validate")
    for module in (selection_module, handeye.calibration):
        counted(module, "diagnose", "doctor")
    counted(pipeline_module, "calibrate_auto", "auto")
    counted(handeye.calibration, "calibrate_auto", "auto")
    counted(handeye, "calibrate", "calibrate")
    board = parse_board("chessboard:8x6:0.025")
    G, dets, X, _, _ = synthetic(board, "eye-in-hand", seed=6)
    G[4] = G[4] @ transform_from(matrix_from_rotvec([0.3, 0.0, 0.0]), [0.05, 0.0, 0.0])
    cal = calibrate_from_images(G, dets, board, intrinsics=CAMERA)
    assert [r.used for r in cal.images].count(False) == 1 and not cal.images[4].used
    assert calls == {"validate": 1, "doctor": 1, "auto": 1, "calibrate": 0}
    assert cal.diagnostics["n_poses"] == len(G) - 1  # the start ran on the images kept
    assert_transforms_close(cal.X, X, rot_tol=np.radians(0.05), trans_tol=3e-4)


# --- the real kuka_2 data ----------------------------------------------------------------------


def test_kuka_reaches_the_floor_and_beats_opencv(kuka_calibration, kuka_robot, kuka_detections):
    cal = kuka_calibration
    assert cal.reprojection_rms_px < 1.10  # the floor: 1.096 px
    # OpenCV's best method (Tsai) on the same detections and intrinsics: 1.606 px
    board = parse_board(KUKA_SPEC)
    intr = cal.initial_intrinsics
    assert intr is not None
    poses = []
    for d in kuka_detections:
        _, rvec, tvec = cv2.solvePnP(board.object_points[d.ids], d.image_points, intr.K, intr.dist)
        poses.append(transform_from(cv2.Rodrigues(rvec)[0], tvec.ravel()))
    C, G = np.stack(poses), kuka_robot
    R, t = cv2.calibrateHandEye(
        G[:, :3, :3], G[:, :3, 3], C[:, :3, :3], C[:, :3, 3], method=cv2.CALIB_HAND_EYE_TSAI
    )
    X = transform_from(R, t.ravel())
    Y = handeye.calibration.estimate_Y(G, X, C)
    corners = Corners.from_views(
        [board.object_points[d.ids] for d in kuka_detections],
        [d.image_points for d in kuka_detections],
    )
    err, _ = chain_reprojection(G, corners, intr.K, intr.dist, X, Y, setup="eye-in-hand")
    tsai = float(np.sqrt(np.mean(np.sum(err**2, axis=1))))
    assert 1.5 < tsai < 1.7
    assert cal.reprojection_rms_px <= 0.98 * tsai
    assert all(r.used for r in cal.images) and len(cal.images) == 28
    assert cal.intrinsics_source == "calibrated" and cal.intrinsics_refined


def test_kuka_camera_poses_follow_the_refined_intrinsics(kuka_calibration, kuka_detections) -> None:
    """With the intrinsics refined, the result's camera poses (and so its pose residuals) are
    the PnP poses under the refined camera, not under the calibration's: re-solving them
    changes nothing, and the residuals stay at the level of the chain (under the calibration's
    intrinsics they would be 3.6 mm: the focal length moved by 0.9%)."""
    from handeye.vision import parse_board
    from handeye.vision.pnp import refine_pose

    cal = kuka_calibration
    board = parse_board(cal.board)
    K, dist = cal.intrinsics.K, cal.intrinsics.dist
    assert not np.allclose(K, cal.initial_intrinsics.K, rtol=1e-3)
    for k in (0, 13, 27):
        det = kuka_detections[k]
        T = cal.T_cam_target[k]
        again = refine_pose(board.object_points[det.ids], det.image_points, K, dist, T)
        np.testing.assert_allclose(again, T, atol=1e-7)
    assert np.sqrt(np.mean(np.square(cal.residuals.translation_mm))) < 1.0


def test_kuka_result_has_the_image_fields(kuka_calibration) -> None:
    d = kuka_calibration.to_dict()
    json.loads(handeye.io.to_json(d))  # JSON-clean: no NaN, no numpy
    intr = d["intrinsics"]
    assert set(intr) >= {"K", "dist", "image_size", "model", "rms"}
    assert intr["image_size"] == [1920, 1200] and intr["model"] == "plumb_bob"
    assert intr["rms"] == pytest.approx(0.082, abs=0.005)
    rep = d["reprojection_px"]
    assert rep["rms"] == pytest.approx(kuka_calibration.reprojection_rms_px)
    assert len(rep["per_image"]) == 28 and all(v is not None for v in rep["per_image"])
    total = np.sqrt(np.mean(np.square(rep["per_image"])))  # 408 corners in every image
    assert total == pytest.approx(rep["rms"], rel=1e-9)
    first = d["images"][0]
    assert first["name"] == "im_01.png" and first["used"] and first["reason"] is None
    assert (first["ordering_deg"], first["ippe_solution"]) == (0, 0)
    assert first["chain_rms_px"] == pytest.approx(rep["per_image"][0])
    assert all(v is not None for v in d["X"]["std_rotation_deg"] + d["X"]["std_translation_mm"])
    assert "corners through the robot chain: RMS 1.0" in str(kuka_calibration)
    diag = d["diagnostics"]  # the start's keys (as calibrate's auto), then the refinement's
    assert diag["doctor"]["findings"] == [] and diag["noise"]["source"] == "estimated"
    assert diag["maximum_likelihood"]["on"] == "board corners through the robot chain"
    assert diag["maximum_likelihood"]["converged"] and diag["maximum_likelihood"]["cost"] > 0
    assert diag["refinement"]["robot_model"] == "fixed" and diag["refinement"]["refine_intrinsics"]


def test_kuka_model_choice_adequacy_and_uncertainty(kuka_calibration) -> None:
    """kuka_2 with the defaults: the corner model is chosen by held-out images (robot fixed,
    intrinsics refined: the estimated robot predicts held-out images far worse), the model does
    not fit (the chain's corners scatter 6 times their PnP sigma; the images 100+ times more
    than the linearised covariance predicts), so the 1-sigma of X is the jackknife over the
    images: the one-step jackknife, checked here against refits without 3 of the images (the
    whole check, 28 refits: benchmarks/real_data.py)."""
    from handeye.estimation.reprojection import _refit_without, leave_one_image_out

    cal = kuka_calibration
    choice = cal.model_choice
    assert choice is not None and choice.chosen == "robot fixed, intrinsics refined"
    table = choice.held_out_rms_px
    assert table["robot estimated, intrinsics refined"] > 1.3 * table[choice.chosen]
    assert cal.adequacy is not None and not cal.adequacy.adequate and cal.adequacy.ratio > 3
    u = cal.calibration.uncertainty
    assert u is not None and u.kind == "jackknife" and u.over == "images" and u.statistic > 50
    assert any("does not fit" in w for w in cal.warnings)
    sd, lin = np.sqrt(np.diag(cal.covariance_X)), np.sqrt(np.diag(u.linearised_X))
    assert np.all(sd > 2.5 * lin)  # the linearised sigma is 3-18 times too small here
    assert np.degrees(sd[:3]).max() < 0.5 and 1e3 * sd[3:].max() < 30.0
    held = leave_one_image_out(cal.fit)
    spread = np.std(held.steps[:, :6], axis=0)
    assert 1e3 * spread[3:].max() < 2.0  # the chosen model alone: below 2 mm
    problem, solution = cal.fit.problem, cal.fit.solution
    for v in (0, 13, 27):
        step, squared = _refit_without(problem, solution, v)
        assert np.all(np.abs(held.steps[v, :6] - step[:6]) <= 0.15 * spread)
        assert held.squared_px[v] == pytest.approx(squared, rel=0.02)


def test_kuka_wrong_robot_pose_is_left_out(kuka_calibration, kuka_robot, kuka_detections):
    G = kuka_robot.copy()
    G[5] = G[5] @ transform_from(matrix_from_rotvec([0.0, 0.05, 0.0]), [0.0, 0.0, 0.0])
    cal = calibrate_from_images(
        G, kuka_detections, KUKA_SPEC, intrinsics=kuka_calibration.initial_intrinsics
    )
    bad = cal.images[5]
    assert not bad.used and bad.reason.startswith("inconsistent with the robot motion")
    assert bad.chain_rms_px > 50  # its corners, predicted through the chain
    assert sum(r.used for r in cal.images) == 27
    assert cal.reprojection_rms_px < 1.2
    assert "1 of 28 images not used: im_06.png" in cal.warnings[0]


def test_kuka_inverted_robot_poses(kuka_calibration, kuka_robot, kuka_detections) -> None:
    """The convention doctor on image calibrations: inverted robot poses are an error that names
    the fix, and with ``fix_conventions`` the fix holds for every image."""
    from handeye.geometry import transform_inverse

    inverted = transform_inverse(kuka_robot)
    camera = kuka_calibration.initial_intrinsics
    with pytest.raises(handeye.ConventionError, match="robot-inverted"):
        calibrate_from_images(inverted, kuka_detections, KUKA_SPEC, intrinsics=camera)
    fixed = calibrate_from_images(
        inverted, kuka_detections, KUKA_SPEC, intrinsics=camera, fix_conventions=True
    )
    assert any("applied fix for robot-inverted" in w for w in fixed.warnings)
    np.testing.assert_allclose(fixed.images[3].T_base_gripper, kuka_robot[3], atol=1e-12)
    assert fixed.reprojection_rms_px == pytest.approx(1.124, abs=0.005)  # intrinsics held


def test_wrong_setup_is_not_fixed_by_inverting_the_camera(rendered_set) -> None:
    with pytest.raises(InputError, match=r"would change the camera poses.*check the setup"):
        calibrate_from_images(
            rendered_set.T_base_gripper,
            rendered_set.folder,
            rendered_set.board,
            setup="eye-to-hand",
            fix_conventions=True,
        )


# --- rendered images: bad input ----------------------------------------------------------------


def copy_set(rendered_set, tmp_path: Path) -> Path:
    folder = tmp_path / "images"
    folder.mkdir()
    for p in rendered_set.image_paths:
        shutil.copy(p, folder / p.name)
    return folder


def test_unreadable_image_is_skipped_and_reported(rendered_set, tmp_path: Path) -> None:
    folder = copy_set(rendered_set, tmp_path)
    (folder / "image_003.png").write_bytes(b"not an image")
    cal = calibrate_from_images(rendered_set.T_base_gripper, folder, rendered_set.board)
    bad = cal.images[3]
    assert not bad.used and bad.reason.startswith("unreadable image")
    assert [r.used for r in cal.images] == [True] * 3 + [False] + [True] * 4
    assert len(cal.T_base_gripper) == 7  # its robot pose dropped
    np.testing.assert_array_equal(cal.T_base_gripper[3], rendered_set.T_base_gripper[4])
    assert cal.to_dict()["reprojection_px"]["per_image"][3] is None
    assert "image_003.png (unreadable image" in cal.warnings[0]


@pytest.mark.parametrize("poses", [7, 9])
def test_counts_of_images_and_robot_poses_must_match(rendered_set, poses: int) -> None:
    G = np.concatenate([rendered_set.T_base_gripper] * 2)[:poses]
    with pytest.raises(InputError, match=f"8 images but {poses} robot poses"):
        calibrate_from_images(G, rendered_set.folder, rendered_set.board)


def test_directory_without_images(tmp_path: Path, rendered_set) -> None:
    (tmp_path / "notes.txt").write_text("no images here")
    with pytest.raises(InputError, match="no images"):
        calibrate_from_images(rendered_set.T_base_gripper, tmp_path, rendered_set.board)


def test_board_never_found(rendered_set) -> None:
    with pytest.raises(InputError, match=r"not found in any of the 8 images .*8 board not found"):
        calibrate_from_images(
            rendered_set.T_base_gripper,
            rendered_set.folder,
            "chessboard:6x4:0.02",
            cache_dir=rendered_set.folder.parent / "cache",
        )


def test_too_few_images_with_the_board(rendered_set, tmp_path: Path) -> None:
    folder = copy_set(rendered_set, tmp_path)
    for k in range(6):
        (folder / f"image_{k:03d}.png").write_bytes(b"")
    with pytest.raises(InputError, match=r"only 2 of the 8 images .*at least 3.*6 unreadable"):
        calibrate_from_images(
            rendered_set.T_base_gripper,
            folder,
            rendered_set.board,
            intrinsics=rendered_set.intrinsics,
        )


def test_other_image_size_than_the_intrinsics(rendered_set) -> None:
    with pytest.raises(InputError, match=r"only 0 of the 8 .*8 image size 640x480 differs"):
        calibrate_from_images(
            rendered_set.T_base_gripper, rendered_set.folder, rendered_set.board, intrinsics=CAMERA
        )


def test_closed_form_method_on_the_chosen_poses(rendered_set) -> None:
    auto = calibrate_from_images(
        rendered_set.T_base_gripper, rendered_set.folder, rendered_set.board
    )
    tsai = calibrate_from_images(
        rendered_set.T_base_gripper, rendered_set.folder, rendered_set.board, method="tsai"
    )
    # 8 images: the pose-level start's "optimistic uncertainty" warning is not the result's
    assert not any("noise levels are estimated from only" in w for w in auto.warnings)
    assert tsai.method == "tsai" and tsai.fit is None and tsai.covariance_X is None
    assert not tsai.intrinsics_refined
    assert tsai.reprojection_rms_px >= auto.reprojection_rms_px * 0.99
    assert translation_distance(tsai.X, rendered_set.X) < 5e-3


def test_board_poses_without_and_with_the_robot(rendered_set) -> None:
    """``handeye detect``'s poses: without robot poses the lower-error PnP pose of each image
    under the given camera, near the true pose; with them the chosen candidates of the image
    calibration, and the robot poses of the same images."""
    from handeye.vision import board_poses, detect_board

    board = parse_board(rendered_set.board)
    dets = detect_board(rendered_set.folder, board, workers=1)
    plain = board_poses(dets, board, intrinsics=rendered_set.intrinsics)
    assert plain.intrinsics is rendered_set.intrinsics and plain.T_base_gripper is None
    assert [r["pose"] for r in plain.rows] == [True] * 8
    assert set(plain.rows[0]) == {
        "name", "pose", "corners", "ordering_deg", "ippe_solution", "pnp_rms_px", "ambiguity"
    }  # fmt: skip
    for T, T_true in zip(plain.T_cam_target, rendered_set.T_cam_target, strict=True):
        assert translation_distance(T, T_true) < 2e-3
    robot = board_poses(
        dets, board, intrinsics=rendered_set.intrinsics, T_base_gripper=rendered_set.T_base_gripper
    )
    cal = calibrate_from_images(
        rendered_set.T_base_gripper, dets, board, intrinsics=rendered_set.intrinsics
    )
    np.testing.assert_array_equal(robot.T_cam_target, [r.T_cam_target for r in cal.images])
    np.testing.assert_array_equal(robot.T_base_gripper, rendered_set.T_base_gripper)
    assert [r["chain_rms_px"] for r in robot.rows] == [r.chain_rms_px for r in cal.images]
    with pytest.raises(InputError, match=r"not found in any of the 8 images in the folder"):
        board_poses(
            [replace(d, found=False, reason="board not found") for d in dets],
            board,
            where="the folder",
        )


def test_iter_detections_in_chunks_equals_detect_board(rendered_set) -> None:
    from handeye.vision import detect_board

    chunked = list(iter_detections(rendered_set.folder, rendered_set.board, workers=1, chunk=3))
    whole = detect_board(rendered_set.folder, rendered_set.board, workers=1)
    assert [d.name for d in chunked] == [d.name for d in whole]
    for a, b in zip(chunked, whole, strict=True):
        np.testing.assert_array_equal(a.image_points, b.image_points)


def test_kuka_sigma_holds_the_model_choice(kuka_calibration, kuka_robot, kuka_detections) -> None:
    """Without image 3 (index 2) the rule chooses the board scale estimated, which moves X by
    about 16 mm: the reported 1-sigma is the jackknife with the choice made again without each
    image, so it holds that move (20 mm in x where the chosen model alone scatters 0.6 mm), and
    the move it predicts is the whole pipeline's without the image (benchmarks/real_data.py
    compares the sigma with the 28 runs of the whole pipeline)."""
    cal = kuka_calibration
    choice, u = cal.model_choice, cal.calibration.uncertainty
    assert choice is not None and u is not None
    assert choice.rechosen.get(2) == "robot fixed, intrinsics refined, scale estimated"
    assert u.note is not None and "chosen again without each" in u.note
    keep = np.arange(len(kuka_detections)) != 2
    rest = [d for d, k in zip(kuka_detections, keep, strict=True) if k]
    without = calibrate_from_images(kuka_robot[keep], rest, KUKA_SPEC)
    assert without.model_choice is not None and without.model_choice.chosen == choice.rechosen[2]
    moved = without.X[:3, 3] - cal.X[:3, 3]
    assert np.linalg.norm(moved) > 0.01
    sd = np.sqrt(np.diag(cal.covariance_X))[3:]
    assert np.all(sd > 0.25 * np.abs(moved)) and sd[0] > 0.01
