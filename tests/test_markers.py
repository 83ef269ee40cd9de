"""Single markers (``marker:DICT:ID:SIDE_M``, several joined by ``+``): the SPEC, OpenCV's marker
frame, detection with edge-refined corners, and the calibration from images, where the robot
motion resolves IPPE's two-fold ambiguity of the small plane."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from handeye.errors import InputError
from handeye.geometry import matrix_from_rotvec, rotvec_from_matrix, transform_from
from handeye.geometry.camera import project
from handeye.vision.boards import Marker, MarkerBoard, parse_board, render_view
from handeye.vision.detection import detect_board, refine_marker_corners
from handeye.vision.plausibility import scaled_spec

cv2 = pytest.importorskip("cv2")

TAG = "marker:DICT_APRILTAG_36h11:10:0.048"
PLATE = "marker:DICT_4X4_50:3:0.05+marker:DICT_4X4_50:7:0.03:0.09:0.01"
K = np.array([[800.0, 0.0, 319.5], [0.0, 800.0, 239.5], [0.0, 0.0, 1.0]])
SIZE = (640, 480)
#: Marker z towards the camera: its printed side faces it (OpenCV's marker frame).
FACING = matrix_from_rotvec([np.pi, 0.0, 0.0])


def test_parse_and_canonical_spec() -> None:
    tag = parse_board(TAG)
    assert tag == MarkerBoard((Marker("DICT_APRILTAG_36h11", 10, 0.048),))
    assert parse_board(" Marker : dict_apriltag_36H11 : 10 : 4.8e-2 ") == tag
    assert tag.kind == "marker" and tag.min_corners == 4 and not tag.symmetric
    plate = parse_board(PLATE)
    assert plate.spec == PLATE and parse_board(plate.spec) == plate
    assert len(plate.object_points) == 8
    # the wrong-size hint of the selection scales every size and position
    assert scaled_spec(plate, 2.0) == (
        "marker:DICT_4X4_50:3:0.1+marker:DICT_4X4_50:7:0.06:0.18:0.02"
    )


def test_existing_specs_unchanged() -> None:
    for spec in (
        "chessboard:9x6:0.025",
        "charuco:7x5:0.04:0.03:DICT_5X5_100",
        "aprilgrid:6x6:0.088:0.3:DICT_APRILTAG_36h11",
    ):
        assert parse_board(spec).spec == spec
    with pytest.raises(InputError, match="an AprilGrid needs at least 2 tags"):
        parse_board("aprilgrid:1x1:0.048:0.3")


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("marker:DICT_APRILTAG_36h11:10", r"expected marker:DICT:ID:SIDE_M\[:X_M:Y_M\]"),
        ("marker:DICT_APRILTAG_36h11:600:0.05", r"marker id 600 is not in DICT_APRILTAG_36h11"),
        ("marker:DICT_4X4_50:x:0.05", "marker id 'x' is not an integer"),
        ("marker:DICT_9X9_50:1:0.05", "unknown marker dictionary 'DICT_9X9_50'"),
        ("marker:DICT_4X4_50:1:48", r"marker side 48 m is implausible.*48 mm is 0.048"),
        ("marker:DICT_4X4_50:1:0.05+marker:DICT_4X4_50:2:0.05", "needs its centre X_M:Y_M"),
        (
            "marker:DICT_4X4_50:1:0.05+marker:DICT_4X4_50:1:0.05:0.1:0",
            "marker 1 of DICT_4X4_50 twice",
        ),
        ("marker:DICT_4X4_50:1:0.05+marker:DICT_4X4_50:2:0.05:0.04:0", "markers 1 and 2 overlap"),
        ("marker:DICT_4X4_50:1:0.05:7:0", r"marker centre \(7, 0\) m is implausible"),
    ],
)
def test_bad_specs(spec: str, message: str) -> None:
    with pytest.raises(InputError, match=message):
        parse_board(spec)


def _view(board: MarkerBoard, T: np.ndarray, tmp_path: Path, name: str, blur: float = 0.0) -> Path:
    image = render_view(board, K, T, SIZE).astype(np.float32)
    if blur:
        image = cv2.GaussianBlur(image, (0, 0), blur)
    path = tmp_path / f"{name}.png"
    cv2.imwrite(str(path), np.clip(np.rint(image), 0, 255).astype(np.uint8))
    return path


def test_opencv_marker_frame_and_refined_corners(tmp_path: Path) -> None:
    """Corner k is OpenCV's corner k, at OpenCV's ``SOLVEPNP_IPPE_SQUARE`` object point; the
    refined corners are far closer to the truth than the detector's own."""
    board = parse_board(TAG)
    T = transform_from(FACING @ matrix_from_rotvec([0.4, -0.3, 0.2]), [0.02, -0.01, 0.5])
    path = _view(board, T, tmp_path, "tag", blur=0.8)
    (det,) = detect_board([path], board, workers=1)
    assert det.found and det.ids.tolist() == [0, 1, 2, 3]
    truth = project(board.object_points @ T[:3, :3].T + T[:3, 3], K, np.zeros(5))
    err = np.linalg.norm(det.image_points - truth, axis=1)
    assert err.max() < 0.05, err
    gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    corners, ids, _ = cv2.aruco.ArucoDetector(dictionary, params).detectMarkers(gray)
    assert ids.ravel().tolist() == [10]
    opencv = np.asarray(corners[0], dtype=np.float64).reshape(4, 2)
    assert np.linalg.norm(opencv - truth, axis=1).max() > 2 * err.max()  # an L-corner's bias
    h = 0.024  # OpenCV's object points of SOLVEPNP_IPPE_SQUARE, in its corner order
    square = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)
    np.testing.assert_allclose(board.object_points, square)
    ok, rvec, tvec = cv2.solvePnP(square, det.image_points, K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    assert ok and np.linalg.norm(tvec.ravel() - T[:3, 3]) < 1e-3
    assert (
        np.degrees(
            np.linalg.norm(rotvec_from_matrix(matrix_from_rotvec(rvec.ravel()).T @ T[:3, :3]))
        )
        < 0.5
    )


def test_plate_of_two_markers_and_strangers(tmp_path: Path) -> None:
    """Both markers of a plate get their own corner ids; a marker not on the plate is ignored;
    no marker at all is "marker not found", a refinement that finds no edge None."""
    plate = parse_board(PLATE)
    T = transform_from(FACING @ matrix_from_rotvec([0.2, 0.3, -0.4]), [-0.04, 0.0, 0.45])
    (det,) = detect_board([_view(plate, T, tmp_path, "plate", blur=0.6)], plate, workers=1)
    assert det.ids.tolist() == list(range(8))
    truth = project(plate.object_points @ T[:3, :3].T + T[:3, 3], K, np.zeros(5))
    assert np.linalg.norm(det.image_points - truth, axis=1).max() < 0.05
    other = parse_board("marker:DICT_4X4_50:3:0.05")
    (one,) = detect_board([_view(plate, T, tmp_path, "plate2")], other, workers=1)
    assert one.ids.tolist() == [0, 1, 2, 3]
    stranger = parse_board("marker:DICT_4X4_50:9:0.05")
    (none,) = detect_board([_view(plate, T, tmp_path, "plate3")], stranger, workers=1)
    assert not none.found and none.reason == "marker not found"
    flat = np.full((100, 100), 200, dtype=np.uint8)
    quad = np.array([[20.0, 20.0], [80.0, 20.0], [80.0, 80.0], [20.0, 80.0]])
    assert refine_marker_corners(flat, quad, 6) is None


def test_calibration_from_one_marker_eye_to_hand(render_small, small_camera) -> None:
    """Eight rendered eye-to-hand views of one 4 cm tag: IPPE's two poses per view, the one the
    robot motion agrees with chosen, X within a millimetre and a tenth of a degree."""
    from handeye.geometry import transform_inverse
    from handeye.vision.pipeline import calibrate_from_images

    rendered = render_small("marker:DICT_APRILTAG_36h11:10:0.04", "eye-to-hand")
    cal = calibrate_from_images(
        rendered.T_base_gripper,
        rendered.image_paths,
        rendered.board,
        intrinsics=small_camera,
        setup="eye-to-hand",
        workers=1,
    )
    assert all(r.used for r in cal.images)
    assert all(r.candidates == 2 for r in cal.images)
    E = transform_inverse(rendered.X) @ cal.X
    assert np.linalg.norm(E[:3, 3]) < 1e-3
    assert np.degrees(np.linalg.norm(rotvec_from_matrix(E[:3, :3]))) < 0.1
    assert cal.to_dict()["board"] == rendered.board


def test_cli_calibrate_with_a_marker(render_small, tmp_path: Path, capsys) -> None:
    from handeye.cli import main

    rendered = render_small("marker:DICT_APRILTAG_36h11:10:0.04", "eye-to-hand")
    out = tmp_path / "result.json"
    code = main(
        [
            "calibrate",
            "--robot", str(rendered.robot_path),
            "--images", str(rendered.folder),
            "--board", rendered.board,
            "--intrinsics", str(rendered.folder / "intrinsics.json"),
            "--setup", "eye-to-hand",
            "-o", str(out),
        ]
    )  # fmt: skip
    assert code == 0, capsys.readouterr().err
    result = json.loads(out.read_text())
    assert result["board"] == "marker:DICT_APRILTAG_36h11:10:0.04"
    X = np.asarray(result["X"]["matrix"])
    assert np.linalg.norm(X[:3, 3] - rendered.X[:3, 3]) < 1e-3
