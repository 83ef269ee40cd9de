"""Detection: accuracy and ids on synthetic views, bad input, the cache, auto size, real data."""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import numpy as np
import pytest

from handeye.errors import InputError
from handeye.geometry import matrix_from_rotvec, transform_from
from handeye.vision import detection as detection_module
from handeye.vision.boards import Board, parse_board, render_view
from handeye.vision.detection import (
    CACHE_FILE,
    Detection,
    canonical_chessboard_order,
    detect_board,
    find_chessboard_size,
    list_images,
    resolve_board,
)

cv2 = pytest.importorskip("cv2")

K = np.array([[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]])
SIZE = (640, 480)
#: Target z towards the camera: the printed side of an AprilGrid faces it (Kalibr's frame).
FACE_APRILGRID = matrix_from_rotvec([np.pi, 0.0, 0.0])

KUKA_SPEC = "chessboard:17x24:0.015"


def view_pose(board: Board, distance: float, tilt: list[float], roll_deg: float) -> np.ndarray:
    """T_cam_target with the board's centre on the optical axis at ``distance``, tilted by the
    rotation vector ``tilt`` and rolled by ``roll_deg`` about the optical axis."""
    face = FACE_APRILGRID if board.kind == "aprilgrid" else np.eye(3)
    R = matrix_from_rotvec([0.0, 0.0, np.radians(roll_deg)]) @ matrix_from_rotvec(tilt) @ face
    centre = board.object_points.mean(axis=0)
    return transform_from(R, np.array([0.0, 0.0, distance]) - R @ centre)


def project(board: Board, T: np.ndarray) -> np.ndarray:
    uv, _ = cv2.projectPoints(board.object_points, cv2.Rodrigues(T[:3, :3])[0], T[:3, 3], K, None)
    return uv.reshape(-1, 2)


def write_view(path: Path, board: Board, T: np.ndarray, blur: float = 0.8) -> Path:
    image = render_view(board, K, T, SIZE)
    cv2.imwrite(str(path), cv2.GaussianBlur(image, (0, 0), blur))
    return path


def errors_px(det: Detection, board: Board, T: np.ndarray) -> np.ndarray:
    return np.linalg.norm(det.image_points - project(board, T)[det.ids], axis=1)


# --- synthetic views ---------------------------------------------------------------------------


@pytest.mark.parametrize("roll", [0, 90, 180, 270, 35])
def test_chessboard_corners_and_ids(tmp_path: Path, roll: float) -> None:
    """An asymmetric board (9 + 6 odd): every camera roll gives the same, true, ids."""
    board = parse_board("chessboard:9x6:0.02")
    T = view_pose(board, 0.5, [0.3, -0.2, 0.0], roll)
    (det,) = detect_board([write_view(tmp_path / "v.png", board, T)], board, workers=1)
    assert det.found, det.reason
    assert det.ids.tolist() == list(range(54))
    assert det.image_size == SIZE
    err = errors_px(det, board, T)
    assert np.sqrt(np.mean(err**2)) < 0.08 and err.max() < 0.2, err.max()
    assert det.sharpness > 0 and 0.0 < det.coverage < 1.0


@pytest.mark.parametrize("roll", [0, 60, 120, 180, 240, 300])
def test_symmetric_chessboard_takes_the_rightward_ordering(tmp_path: Path, roll: float) -> None:
    """8 x 6 is the same pattern turned by 180 degrees: the ids are the true ones when the
    board's x axis points rightwards in the image, the 180-degree ones otherwise."""
    board = parse_board("chessboard:8x6:0.02")
    T = view_pose(board, 0.5, [0.2, 0.1, 0.0], roll)
    (det,) = detect_board([write_view(tmp_path / "v.png", board, T)], board, workers=1)
    assert det.found, det.reason
    truth = project(board, T)
    rightward = np.cos(np.radians(roll)) > 0
    expected = truth if rightward else truth[board.rotated_ids(board.ids, 180)]
    np.testing.assert_allclose(det.image_points, expected, atol=0.3)


def test_canonical_order_undoes_any_detector_ordering(tmp_path: Path) -> None:
    board = parse_board("chessboard:9x6:0.02")
    T = view_pose(board, 0.5, [0.3, -0.2, 0.0], 20)
    gray = cv2.imread(str(write_view(tmp_path / "v.png", board, T)), cv2.IMREAD_GRAYSCALE)
    truth = project(board, T).reshape(6, 9, 2)
    for grid in (truth, truth[::-1], truth[:, ::-1], truth[::-1, ::-1]):
        order = canonical_chessboard_order(gray, grid)
        np.testing.assert_allclose(grid.reshape(-1, 2)[order], truth.reshape(-1, 2))


def test_charuco_corners_and_ids(tmp_path: Path) -> None:
    board = parse_board("charuco:7x5:0.03:0.022:DICT_5X5_100")
    T = view_pose(board, 0.5, [0.3, -0.2, 0.0], 20)
    (det,) = detect_board([write_view(tmp_path / "v.png", board, T)], board, workers=1)
    assert det.found, det.reason
    assert det.ids.tolist() == list(range(24))
    err = errors_px(det, board, T)
    assert np.sqrt(np.mean(err**2)) < 0.2 and err.max() < 0.4, err.max()


@pytest.mark.parametrize("roll", [0, 90, 200])
def test_aprilgrid_corners_in_kalibr_order(tmp_path: Path, roll: float) -> None:
    board = parse_board("aprilgrid:4x3:0.03:0.3")
    T = view_pose(board, 0.4, [0.3, -0.2, 0.0], roll)
    (det,) = detect_board([write_view(tmp_path / "v.png", board, T)], board, workers=1)
    assert det.found, det.reason
    assert len(det.ids) >= 44  # of 48; a corner is dropped when its refinement runs away
    err = errors_px(det, board, T)
    assert np.sqrt(np.mean(err**2)) < 0.1 and err.max() < 0.3, err.max()


def test_aprilgrid_with_one_tag_visible_has_too_few_corners(tmp_path: Path) -> None:
    board = parse_board("aprilgrid:2x1:0.04:0.3")
    T = view_pose(board, 0.3, [0.1, 0.1, 0.0], 0)
    image = cv2.GaussianBlur(render_view(board, K, T, SIZE), (0, 0), 0.8)
    tag1 = project(board, T)[board.tag_corner_ids([1])[0]]
    grown = tag1.mean(axis=0) + 1.3 * (tag1 - tag1.mean(axis=0))
    cv2.fillConvexPoly(image, np.rint(grown).astype(np.int32), 255)
    cv2.imwrite(str(tmp_path / "v.png"), image)
    (det,) = detect_board([tmp_path / "v.png"], board, workers=1)
    assert not det.found
    assert det.reason == "too few corners: 4 < 6"


# --- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "spec", ["chessboard:9x6:0.02", "charuco:7x5:0.03:0.022:DICT_5X5_100", "aprilgrid:4x3:0.03:0.3"]
)
def test_board_never_found(tmp_path: Path, spec: str) -> None:
    blank = np.full((SIZE[1], SIZE[0]), 128, np.uint8)
    cv2.imwrite(str(tmp_path / "blank.png"), blank)
    (det,) = detect_board([tmp_path / "blank.png"], spec, workers=1)
    assert not det.found
    assert det.reason == "board not found"
    assert det.image_size == SIZE
    assert det.image_points.shape == (0, 2) and det.ids.shape == (0,)


def test_unreadable_and_missing_images_are_results_not_errors(tmp_path: Path) -> None:
    (tmp_path / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n not really a png")
    (tmp_path / "empty.jpg").write_bytes(b"")
    paths = [tmp_path / "broken.png", tmp_path / "empty.jpg", tmp_path / "missing.png"]
    dets = detect_board(paths, "chessboard:9x6:0.02", workers=2, cache_dir=tmp_path / "cache")
    assert [d.found for d in dets] == [False, False, False]
    assert dets[0].reason == "unreadable image: not a decodable image file"
    assert dets[1].reason == "unreadable image: not a decodable image file"
    assert dets[2].reason == "unreadable image: file not found"
    assert all(d.image_size is None for d in dets)


def test_directory_without_images_is_an_input_error(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("no images here")
    with pytest.raises(InputError, match=r"no images \(.png, .jpg, .* in this directory"):
        detect_board(tmp_path, "chessboard:9x6:0.02")
    with pytest.raises(InputError, match="no images given"):
        detect_board([], "chessboard:9x6:0.02")
    with pytest.raises(InputError, match="no such image file or directory"):
        detect_board(tmp_path / "typo", "chessboard:9x6:0.02")


def test_list_images_natural_order(tmp_path: Path) -> None:
    for name in ["im_10.png", "im_2.PNG", "im_1.jpg", "readme.md", "im_3.tiff"]:
        (tmp_path / name).write_bytes(b"")
    names = [p.name for p in list_images(tmp_path)]
    assert names == ["im_1.jpg", "im_2.PNG", "im_3.tiff", "im_10.png"]


def test_workers_must_be_positive(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="workers must be at least 1, got 0"):
        detect_board([tmp_path / "a.png"], "chessboard:9x6:0.02", workers=0)


# --- parallel, cache, serialisation ------------------------------------------------------------


@pytest.fixture(scope="module")
def views(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Four synthetic 9x6 chessboard views and one blank image."""
    root = tmp_path_factory.mktemp("views")
    board = parse_board("chessboard:9x6:0.02")
    paths = [
        write_view(
            root / f"v{k}.png",
            board,
            view_pose(board, 0.45 + 0.05 * k, [0.2, -0.1 * k, 0.0], 30 * k),
        )
        for k in range(4)
    ]
    cv2.imwrite(str(root / "blank.png"), np.full((SIZE[1], SIZE[0]), 200, np.uint8))
    return [*paths, root / "blank.png"]


def _same(a: Detection, b: Detection) -> bool:
    return (
        a.path == b.path
        and a.board == b.board
        and a.found == b.found
        and a.reason == b.reason
        and a.image_size == b.image_size
        and np.array_equal(a.image_points, b.image_points)
        and np.array_equal(a.ids, b.ids)
        and (a.sharpness == b.sharpness or (np.isnan(a.sharpness) and np.isnan(b.sharpness)))
    )


def test_parallel_equals_sequential(views: list[Path]) -> None:
    sequential = detect_board(views, "chessboard:9x6:0.02", workers=1)
    parallel = detect_board(views, "chessboard:9x6:0.02", workers=3)
    assert [d.found for d in sequential] == [True, True, True, True, False]
    assert all(_same(a, b) for a, b in zip(sequential, parallel, strict=True))


def test_cache_second_run_does_not_detect(
    views: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    first = detect_board(views, "chessboard:9x6:0.02", workers=2, cache_dir=tmp_path)
    data = json.loads((tmp_path / CACHE_FILE).read_text())
    assert data["format"] == "handeye-detections" and data["version"] == 1
    assert len(data["entries"]) == len(views)

    def no_detection(path: Path, board: Board, limits: object = None) -> Detection:
        raise AssertionError(f"detector called for {path}")

    monkeypatch.setattr(detection_module, "_detect_one", no_detection)
    second = detect_board(views, "chessboard:9x6:0.02", workers=2, cache_dir=tmp_path)
    assert all(_same(a, b) for a, b in zip(first, second, strict=True))

    # another board spec is another key: it must detect again
    with pytest.raises(AssertionError, match="detector called"):
        detect_board(views[:1], "chessboard:9x6:0.025", workers=1, cache_dir=tmp_path)


def test_cache_detects_again_when_the_file_changes(
    views: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    images = tmp_path / "images"
    images.mkdir()
    copies = []
    for p in views[:3]:
        (images / p.name).write_bytes(p.read_bytes())
        copies.append(images / p.name)
    detect_board(copies, "chessboard:9x6:0.02", workers=1, cache_dir=tmp_path)
    st = copies[1].stat()
    os.utime(copies[1], ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    calls: list[str] = []
    real = detection_module._detect_one

    def counting(path: Path, board: Board, limits: object = None) -> Detection:
        calls.append(path.name)
        return real(path, board, None)

    monkeypatch.setattr(detection_module, "_detect_one", counting)
    again = detect_board(copies, "chessboard:9x6:0.02", workers=1, cache_dir=tmp_path)
    assert calls == [copies[1].name]
    assert all(d.found for d in again)


def test_cache_of_another_version_is_ignored(
    views: list[Path], tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    (tmp_path / CACHE_FILE).write_text(json.dumps({"format": "handeye-detections", "version": 0}))
    with caplog.at_level(logging.WARNING, logger="handeye.vision.detection"):
        dets = detect_board(views[:1], "chessboard:9x6:0.02", workers=1, cache_dir=tmp_path)
    assert dets[0].found
    assert "ignoring detection cache" in caplog.text
    assert json.loads((tmp_path / CACHE_FILE).read_text())["version"] == 1


def test_detection_dict_round_trip(views: list[Path]) -> None:
    for det in detect_board(views[-2:], "chessboard:9x6:0.02", workers=1):
        back = Detection.from_dict(json.loads(json.dumps(det.to_dict())))
        assert _same(det, back)


# --- chessboard:auto ----------------------------------------------------------------------------


def test_auto_size_on_synthetic_views(views: list[Path]) -> None:
    assert find_chessboard_size(views) == (6, 9)
    dets = detect_board(views, "chessboard:auto:0.02", workers=2)
    assert dets[0].board == "chessboard:6x9:0.02"
    assert [d.found for d in dets] == [True, True, True, True, False]


def test_auto_size_not_found_is_an_input_error(views: list[Path]) -> None:
    with pytest.raises(InputError, match="could not find the chessboard's corner counts"):
        resolve_board(views[-1:], "chessboard:auto:0.02")


# --- real data: kuka_2 --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def kuka_detections(kuka_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> list[Detection]:
    cache = tmp_path_factory.getbasetemp() / "kuka-detections"
    return detect_board(kuka_dir, KUKA_SPEC, cache_dir=cache)


def test_kuka_all_boards_found(kuka_detections: list[Detection]) -> None:
    assert len(kuka_detections) == 28
    missing = [d.name for d in kuka_detections if not d.found]
    assert missing == [], f"not found: {missing}"
    for d in kuka_detections:
        assert d.image_size == (1920, 1200)
        assert d.ids.tolist() == list(range(17 * 24))
        assert np.isfinite(d.image_points).all()


def test_kuka_orderings_agree_across_views(kuka_detections: list[Detection]) -> None:
    """The board origin is next to a black corner square in every view (the ordering is
    unique for 17 x 24) and the grid faces the camera."""
    for d in kuka_detections:
        gray = cv2.imread(d.path, cv2.IMREAD_GRAYSCALE)
        p = d.image_points.reshape(24, 17, 2)
        outside = p[0, 0] - 0.5 * (p[0, 1] - p[0, 0]) - 0.5 * (p[1, 0] - p[0, 0])
        opposite = p[-1, -1] + 0.5 * (p[-1, -1] - p[-1, -2]) + 0.5 * (p[-1, -1] - p[-2, -1])
        dark = gray[round(outside[1]), round(outside[0])]
        light = gray[round(opposite[1]), round(opposite[0])]
        assert dark + 60 < light, d.name
        ex, ey = p[0, -1] - p[0, 0], p[-1, 0] - p[0, 0]
        assert ex[0] * ey[1] - ex[1] * ey[0] > 0, d.name


def test_kuka_auto_size(kuka_dir: Path) -> None:
    assert find_chessboard_size(kuka_dir) == (17, 24)
    assert resolve_board(kuka_dir, "chessboard:auto:0.015").spec == KUKA_SPEC
