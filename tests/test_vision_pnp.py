"""PnP: pose recovery, both IPPE candidates, corner re-orderings, bad input, real data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from handeye.errors import InputError
from handeye.geometry import matrix_from_rotvec, rotation_distance, transform_from
from handeye.vision.boards import Board, parse_board
from handeye.vision.detection import Detection, detect_board
from handeye.vision.intrinsics import Intrinsics, calibrate_intrinsics
from handeye.vision.pnp import (
    camera_poses,
    flip_board_order,
    pose_candidates,
    reorder_corners,
    solve_ippe,
)
from helpers import assert_transforms_close

cv2 = pytest.importorskip("cv2")

K = np.array([[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]])
SIZE = (640, 480)
DIST = np.array([-0.2, 0.05, 0.001, -0.0005, 0.0])
INTRINSICS = Intrinsics(K, DIST, SIZE)
KUKA_SPEC = "chessboard:17x24:0.015"


def pose(board: Board, distance: float, tilt: list[float]) -> np.ndarray:
    R = matrix_from_rotvec(tilt)
    return transform_from(
        R, np.array([0.01, -0.02, distance]) - R @ board.object_points.mean(axis=0)
    )


def detection(
    board: Board, T: np.ndarray, noise_px: float = 0.0, seed: int = 0, dist: np.ndarray = DIST
) -> Detection:
    """The corners of ``board`` at pose ``T`` projected by K and ``dist``, plus noise."""
    uv, _ = cv2.projectPoints(board.object_points, cv2.Rodrigues(T[:3, :3])[0], T[:3, 3], K, dist)
    uv = uv.reshape(-1, 2) + np.random.default_rng(seed).normal(0.0, noise_px, (len(uv), 2))
    return Detection("view.png", board.spec, True, uv, board.ids, SIZE)


def about_centre(board: Board, degrees: float) -> np.ndarray:
    """Rotation by ``degrees`` about the target z axis through the centre of the corner grid."""
    c = board.object_points.mean(axis=0)
    R = matrix_from_rotvec([0.0, 0.0, np.radians(degrees)])
    return transform_from(R, c - R @ c)


@pytest.mark.parametrize("seed", range(5))
def test_recovers_the_pose_from_noisy_corners(seed: int) -> None:
    board = parse_board("chessboard:9x6:0.02")
    T = pose(board, 0.5, [0.3, 0.1, 0.2])
    (result,) = camera_poses([detection(board, T, 0.1, seed)], board, INTRINSICS)
    assert result.found
    # 54 corners, 0.1 px noise at f = 800 px and 0.5 m: errors of ~0.1 mrad and ~0.1 mm
    assert_transforms_close(result.T_cam_target, T, rot_tol=1e-3, trans_tol=5e-4)
    assert result.rms_px == pytest.approx(0.1 * np.sqrt(2), rel=0.3)
    assert len(result.candidates) == 2
    assert result.candidates[0].rms_px <= result.candidates[1].rms_px


def test_exact_corners_give_the_exact_pose() -> None:
    board = parse_board("charuco:7x5:0.03:0.022:DICT_5X5_100")
    T = pose(board, 0.4, [-0.4, 0.2, 2.0])
    (result,) = camera_poses([detection(board, T)], board, INTRINSICS)
    assert_transforms_close(result.T_cam_target, T, rot_tol=1e-9, trans_tol=1e-9)
    assert result.rms_px < 1e-6


@pytest.mark.parametrize("seed", range(5))
def test_both_ippe_candidates_and_the_true_one_wins(seed: int) -> None:
    """A small board far away: the plane's tilt is ambiguous, both IPPE solutions are local
    minima after refinement, and the true pose has the lower error."""
    board = parse_board("chessboard:9x6:0.02")
    T = pose(board, 2.0, [0.3, 0.1, 0.2])
    (result,) = camera_poses([detection(board, T, 0.1, seed)], board, INTRINSICS)
    first, second = result.candidates
    assert first.refined and second.refined
    assert {first.solution, second.solution} == {0, 1}
    assert rotation_distance(first.T_cam_target, T) < np.radians(2.0)
    assert rotation_distance(second.T_cam_target, T) > np.radians(10.0)
    assert first.rms_px < second.rms_px
    assert 0.2 < result.ambiguity < 1.0


def test_unambiguous_view_keeps_the_second_solution_unrefined() -> None:
    board = parse_board("chessboard:9x6:0.02")
    T = pose(board, 0.5, [0.3, 0.1, 0.2])
    candidates = solve_ippe(board.object_points, detection(board, T, 0.1).image_points, K, DIST)
    assert [c.refined for c in candidates] == [True, False]
    assert candidates[1].rms_px > 10 * candidates[0].rms_px


@pytest.mark.parametrize("noise_px", [0.0, 0.2])
def test_flipped_ordering_is_the_pose_turned_about_the_centre_normal(noise_px: float) -> None:
    """The same least-squares problem with the corners relabelled: the same optimum, up to the
    stopping tolerance of Levenberg-Marquardt."""
    board = parse_board("chessboard:8x6:0.02")
    assert board.symmetries == (180,)
    det = detection(board, pose(board, 0.5, [0.3, -0.2, 0.4]), noise_px, seed=3)
    flipped = flip_board_order(det, board)
    np.testing.assert_array_equal(flipped.ids, board.ids)
    np.testing.assert_array_equal(flipped.image_points, det.image_points[::-1])
    original, turned = camera_poses([det, flipped], board, INTRINSICS)
    expected = original.T_cam_target @ about_centre(board, 180.0)
    assert_transforms_close(turned.T_cam_target, expected, rot_tol=1e-6, trans_tol=1e-7)
    assert turned.rms_px == pytest.approx(original.rms_px, abs=1e-7)


def test_quarter_turn_ordering_of_a_square_board() -> None:
    board = parse_board("chessboard:6x6:0.02")
    det = detection(board, pose(board, 0.5, [0.3, -0.2, 0.4]), 0.1)
    original, turned = camera_poses([det, reorder_corners(det, board, 90)], board, INTRINSICS)
    expected = original.T_cam_target @ about_centre(board, -90.0)
    assert_transforms_close(turned.T_cam_target, expected, rot_tol=1e-6, trans_tol=1e-7)


@pytest.mark.parametrize(
    ("spec", "orderings"),
    [
        ("chessboard:9x6:0.02", {0}),
        ("chessboard:8x6:0.02", {0, 180}),
        ("chessboard:6x6:0.02", {0, 90, 180, 270}),
    ],
)
def test_pose_candidates_cover_orderings_and_ippe(spec: str, orderings: set[int]) -> None:
    board = parse_board(spec)
    det = detection(board, pose(board, 0.5, [0.3, -0.2, 0.4]), 0.1)
    (cands,) = pose_candidates([det], board, INTRINSICS)
    assert len(cands) == 2 * len(orderings)
    assert {c.rotation_deg for c in cands} == orderings
    assert [c.rms_px for c in cands] == sorted(c.rms_px for c in cands)
    # every ordering of a symmetric board explains the image equally well: the ambiguity
    best = [min(c.rms_px for c in cands if c.rotation_deg == r) for r in sorted(orderings)]
    np.testing.assert_allclose(best, best[0], rtol=1e-6)


def test_flip_of_a_board_with_unique_ids_is_an_error() -> None:
    board = parse_board("charuco:7x5:0.03:0.022:DICT_5X5_100")
    det = detection(board, pose(board, 0.5, [0.3, 0.0, 0.0]))
    with pytest.raises(InputError, match="corner ids are unique"):
        flip_board_order(det, board)


def test_not_found_and_bad_input() -> None:
    board = parse_board("chessboard:9x6:0.02")
    lost = Detection("lost.png", board.spec, False, image_size=SIZE, reason="board not found")
    (result,) = camera_poses([lost], board, INTRINSICS)
    assert not result.found and result.reason == "board not found"
    assert np.isnan(result.T_cam_target).all() and np.isnan(result.rms_px)
    assert pose_candidates([lost], board, INTRINSICS) == [[]]

    det = detection(board, pose(board, 0.5, [0.3, 0.0, 0.0]))
    other_camera = Intrinsics(K, DIST, (1280, 960))
    with pytest.raises(
        InputError, match=r"view\.png: image size 640x480 differs from the intrinsics' 1280x960"
    ):
        camera_poses([det], board, other_camera)
    with pytest.raises(
        InputError, match=r"view\.png: detected with board chessboard:9x6:0\.02, not"
    ):
        camera_poses([det], "chessboard:9x6:0.025", INTRINSICS)
    with pytest.raises(InputError, match="PnP needs at least 4 matching points, got 3"):
        solve_ippe(board.object_points[:3], det.image_points[:3], K, DIST)


# --- real data: kuka_2 --------------------------------------------------------------------------


def test_kuka_poses(kuka_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    """Measured: median PnP RMS 0.084 px, max 0.109 px; the second IPPE solution is 50x worse
    or more in every view (no view is ambiguous)."""
    cache = tmp_path_factory.getbasetemp() / "kuka-detections"
    dets = detect_board(kuka_dir, KUKA_SPEC, cache_dir=cache)
    intr = calibrate_intrinsics(dets, KUKA_SPEC, model="plumb_bob")
    results = camera_poses(dets, KUKA_SPEC, intr)
    assert all(r.found for r in results)
    rms = np.array([r.rms_px for r in results])
    assert np.median(rms) < 0.12 and rms.max() < 0.2
    assert max(r.ambiguity for r in results) < 0.05
    # the board is 0.3-0.6 m in front of the camera, its printed side facing it
    depth = np.array([r.T_cam_target[2, 3] for r in results])
    assert ((depth > 0.2) & (depth < 1.0)).all()
    assert all(r.T_cam_target[2, 2] > 0 for r in results)  # target z points away from the camera


# --- module structure ---------------------------------------------------------------------------


def _imports_within_vision(module: Path) -> set[str]:
    """The ``handeye.vision`` modules a module imports anywhere in it (lazy imports included)."""
    import ast

    names: set[str] = set()
    for node in ast.walk(ast.parse(module.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
    return {n.rsplit(".", 1)[1] for n in names if n.startswith("handeye.vision.")}


def test_vision_modules_import_without_a_cycle() -> None:
    """Every module of ``handeye.vision`` (but the package's ``__init__``) imports the others
    without a cycle, lazy imports included: intrinsics and pnp share IPPE from a module below
    both."""
    import graphlib

    import handeye.vision

    folder = Path(handeye.vision.__file__).parent
    graph = {p.stem: _imports_within_vision(p) for p in folder.glob("*.py") if p.stem != "__init__"}
    order = list(graphlib.TopologicalSorter(graph).static_order())  # raises CycleError
    assert order.index("ippe") < order.index("intrinsics") < order.index("pnp")
