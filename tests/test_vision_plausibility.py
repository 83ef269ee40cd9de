"""A wrong board SPEC named where it first shows, with a fix the command accepts (issue 10,
item 10)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import KUKA_SPEC
from handeye.diagnostics.doctor import Finding
from handeye.errors import ConventionError, InputError
from handeye.vision import Intrinsics, calibrate_from_images, detect_board, parse_board
from handeye.vision.detection import list_images
from handeye.vision.plausibility import (
    check_board_spec,
    implausible_intrinsics,
    scaled_spec,
    units_message,
    visible_chessboard,
)

cv2 = pytest.importorskip("cv2")


def camera(fx: float, fy: float, cx: float, cy: float, rms: float | None = 0.1) -> Intrinsics:
    return Intrinsics([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], np.zeros(5), (1920, 1200), rms=rms)


def test_plausible_camera() -> None:
    assert implausible_intrinsics(camera(1046.6, 1046.9, 961, 588)) == []
    assert implausible_intrinsics(camera(1000, 1200, 0, 1200, rms=2.9)) == []


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        ((6978, 18224, 961, 588), "fx 6978 and fy 18224 px differ"),
        ((1000, 1000, -5, 588), "the principal point (-5, 588) is off the 1920x1200 image"),
        ((1000, 1000, 961, 1300), "is off the 1920x1200 image"),
        ((1000, 1000, 961, 588, 8.9), "the calibration's RMS is 8.9 px"),
    ],
)
def test_implausible_camera(args: tuple, expected: str) -> None:
    (problem,) = implausible_intrinsics(camera(*args))
    assert expected in problem


def test_scaled_spec_scales_every_size() -> None:
    assert scaled_spec(parse_board("chessboard:17x24:0.0015"), 9.584) == "chessboard:17x24:0.0144"
    charuco = parse_board("charuco:7x5:0.04:0.03:DICT_5X5_100")
    assert scaled_spec(charuco, 0.5) == "charuco:7x5:0.02:0.015:DICT_5X5_100"


def units(scale: float) -> Finding:
    return Finding("units-mismatch", "m", {"scale": scale}, "f", scale=scale)


def test_units_blamed_on_the_board_unless_a_robot_unit_factor() -> None:
    board = parse_board("chessboard:17x24:0.0015")
    assert units_message(units(1000.0), board) is None  # the robot in mm: --robot-units mm
    message = units_message(units(9.584), board)
    assert message is not None and "chessboard:17x24:0.0144" in message
    assert "--fix-conventions" not in message
    camera_side = units_message(units(0.1), parse_board("chessboard:17x24:0.15"))
    assert camera_side is not None and "chessboard:17x24:0.015," in camera_side


def test_a_piece_of_a_printed_board(tmp_path: Path, rendered_set) -> None:
    from handeye.vision import render_board

    image, _ = render_board("chessboard:9x6:0.02", px_per_m=3000.0)
    cv2.imwrite(str(tmp_path / "board.png"), image)
    paths = [str(tmp_path / "board.png")]
    assert visible_chessboard(paths, parse_board("chessboard:9x6:0.02")) is None
    assert visible_chessboard(paths, parse_board("chessboard:5x4:0.02")) == (6, 9)
    assert visible_chessboard(paths, parse_board("chessboard:10x10:0.02")) is None
    paths = [str(p) for p in list_images(rendered_set.folder)]
    assert visible_chessboard(paths, parse_board(rendered_set.board)) is None
    assert visible_chessboard(paths, parse_board("charuco:7x5:0.04:0.03:DICT_5X5_100")) is None


def test_rendered_sets_raise_no_alarm(rendered_set) -> None:
    from handeye.io import read_poses

    robot = read_poses(rendered_set.robot_path).poses
    result = calibrate_from_images(robot, rendered_set.folder, rendered_set.board)
    assert implausible_intrinsics(result.initial_intrinsics) == []
    assert not any("board's size" in w for w in result.warnings)


def test_wrong_square_size_names_the_spec_that_fits(rendered_set) -> None:
    """The rendered board given 10x too small: the robot's translations are 10 times the
    camera's, an error naming the square that fits, also with fix_conventions (which cannot
    fix it), never advising it."""
    from handeye.io import read_poses

    robot = read_poses(rendered_set.robot_path).poses
    wrong = "chessboard:8x5:0.002"
    for fix in (False, True):
        with pytest.raises(InputError) as info:
            calibrate_from_images(robot, rendered_set.folder, wrong, fix_conventions=fix)
        assert not isinstance(info.value, ConventionError)
        assert "chessboard:8x5:0.02," in str(info.value)
        assert "fix-conventions" not in str(info.value)


# --- kuka_2: a 17x24 board ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def kuka_paths(kuka_dir: Path) -> list[Path]:
    return list_images(kuka_dir)[:6]


def test_kuka_9x6_is_named_a_piece_of_17x24(kuka_paths: list[Path], tmp_path: Path) -> None:
    from handeye.vision import calibrate_intrinsics

    board = parse_board("chessboard:9x6:0.025")
    detections = detect_board(kuka_paths, board, cache_dir=tmp_path)
    assert sum(d.found for d in detections) >= 3
    with pytest.raises(InputError, match=r"show a 17x24 chessboard .* chessboard:17x24:0\.025"):
        check_board_spec(detections, board, None)
    found = [d for d in detections if d.found]
    problems = implausible_intrinsics(calibrate_intrinsics(found, board))
    assert problems, "the intrinsics of a sliding 9x6 piece must be implausible"


def test_kuka_16x23_not_found_names_17x24(kuka_paths: list[Path], tmp_path: Path) -> None:
    from handeye.vision.poses import board_poses

    board = parse_board("chessboard:16x23:0.015")
    detections = detect_board(kuka_paths[:2], board, cache_dir=tmp_path)
    with pytest.raises(InputError, match=r"not found .* show a 17x24 chessboard"):
        board_poses(detections, board)


def test_kuka_correct_spec_raises_no_alarm(kuka_calibration, kuka_dir: Path) -> None:
    assert implausible_intrinsics(kuka_calibration.initial_intrinsics) == []
    paths = [str(p) for p in list_images(kuka_dir)]
    assert visible_chessboard(paths, parse_board(KUKA_SPEC)) is None
    assert not any("board's size" in w for w in kuka_calibration.warnings)


def test_square_half_again_too_large_is_a_warning_naming_the_board(rendered_set) -> None:
    """A scale of 1.5: beyond the doctor's tolerance, no unit factor: exit 0 with a warning that
    names the board that fits, instead of the doctor's "more than a board size explains"."""
    from handeye.io import read_poses

    robot = read_poses(rendered_set.robot_path).poses
    result = calibrate_from_images(robot, rendered_set.folder, "chessboard:8x5:0.03")
    named = [w for w in result.warnings if "come from the board's size" in w]
    assert len(named) == 1 and "the board is chessboard:8x5:0.02," in named[0], result.warnings
    assert not any("more than a board size given wrong explains" in w for w in result.warnings)
