r"""Target poses ``T_cam_target`` from board corners (perspective-n-point on a planar target).

For each image, ``p_cam = T_cam_target @ p_target`` for the board's ``object_points``. A plane
seen by a camera has two poses that explain the image almost equally well when the view is
nearly fronto-parallel or the board is small in the image (the sign ambiguity of the plane's
tilt). IPPE (Collins and Bartoli, "Infinitesimal Plane-Based Pose Estimation", IJCV 2014)
returns both, ``cv2.solvePnPGeneric(..., SOLVEPNP_IPPE)``; each is then refined by
``cv2.solvePnPRefineLM``. A symmetric chessboard adds a second ambiguity, the corner ordering
(:mod:`handeye.vision.boards`). :func:`camera_poses` keeps the lower-error candidate and both
IPPE candidates; :func:`pose_candidates` gives every (ordering x IPPE) candidate, so a later step
can choose the one consistent with the robot motion. A fisheye camera (``"equidistant"``) runs
IPPE on its corners' rays turned into a virtual pinhole view (:mod:`handeye.vision.ippe`).

Reprojection RMS is per corner: ``sqrt(mean(|u_projected - u_detected|^2))`` in pixels.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.vision.boards import Board, parse_board
from handeye.vision.detection import Detection
from handeye.vision.intrinsics import Intrinsics
from handeye.vision.ippe import PoseCandidate, refine_pose, solve_ippe

__all__ = [
    "PnPResult",
    "PoseCandidate",
    "camera_poses",
    "flip_board_order",
    "pose_candidates",
    "refine_pose",
    "reorder_corners",
    "solve_ippe",
]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class PnPResult:
    """The target pose in one image.

    Attributes
    ----------
    path:
        The image file.
    found:
        False when the detection was not found (then the pose is NaN).
    T_cam_target:
        (4, 4) pose of the lower-error candidate.
    rms_px:
        Its reprojection RMS (pixels).
    candidates:
        Both IPPE solutions for the detected ordering (see :func:`solve_ippe`), lower error
        first.
    reason:
        Why there is no pose ("" when found).
    """

    path: str
    found: bool
    T_cam_target: Array
    rms_px: float
    candidates: tuple[PoseCandidate, ...] = ()
    reason: str = ""

    @property
    def ambiguity(self) -> float:
        """RMS of the best over the second-best candidate, in (0, 1]; near 1 means the two
        planar poses explain the image about equally well (NaN without two candidates)."""
        if len(self.candidates) < 2 or self.candidates[1].rms_px == 0:
            return math.nan
        return self.candidates[0].rms_px / self.candidates[1].rms_px


def _check(detection: Detection, board: Board, intrinsics: Intrinsics) -> None:
    if detection.board != board.spec:
        raise InputError(
            f"{detection.name}: detected with board {detection.board}, not {board.spec}"
        )
    if detection.found and detection.image_size != intrinsics.image_size:
        w, h = detection.image_size or (0, 0)
        iw, ih = intrinsics.image_size
        raise InputError(
            f"{detection.name}: image size {w}x{h} differs from the intrinsics' {iw}x{ih}"
        )


def _candidates(
    detection: Detection, board: Board, intrinsics: Intrinsics, rotation: int
) -> list[PoseCandidate]:
    obj = board.object_points[detection.ids]
    solutions = solve_ippe(
        obj, detection.image_points, intrinsics.K, intrinsics.dist, intrinsics.model
    )
    return [replace(c, rotation_deg=rotation) for c in solutions]


def _not_found(detection: Detection) -> PnPResult:
    return PnPResult(detection.path, False, np.full((4, 4), np.nan), math.nan, (), detection.reason)


def camera_poses(
    detections: Sequence[Detection], board: Board | str, intrinsics: Intrinsics
) -> list[PnPResult]:
    """``T_cam_target`` of every found detection, with both IPPE candidates.

    Raises
    ------
    InputError
        When a detection belongs to another board or another image size than ``intrinsics``.
    """
    board = parse_board(board)
    results = []
    for det in detections:
        _check(det, board, intrinsics)
        if not det.found:
            results.append(_not_found(det))
            continue
        cands = sorted(_candidates(det, board, intrinsics, 0), key=lambda c: c.rms_px)
        best = cands[0]
        results.append(PnPResult(det.path, True, best.T_cam_target, best.rms_px, tuple(cands)))
    return results


def pose_candidates(
    detections: Sequence[Detection], board: Board | str, intrinsics: Intrinsics
) -> list[list[PoseCandidate]]:
    """Every candidate pose per detection: each corner ordering the board allows (the detected
    one and its ``board.symmetries``) times both IPPE solutions, lower error first; an empty
    list for a detection not found."""
    board = parse_board(board)
    out: list[list[PoseCandidate]] = []
    for det in detections:
        _check(det, board, intrinsics)
        if not det.found:
            out.append([])
            continue
        cands = []
        for rotation in (0, *board.symmetries):
            cands += _candidates(reorder_corners(det, board, rotation), board, intrinsics, rotation)
        out.append(sorted(cands, key=lambda c: c.rms_px))
    return out


def reorder_corners(detection: Detection, board: Board | str, degrees: int) -> Detection:
    """The detection with the corner ordering of the board turned by ``degrees`` about its centre
    normal: each image point keeps its position and takes the id of the corner that the rotation
    brings to its place (``board.rotated_ids``).

    If ``T`` is the pose of the original ordering, the new ordering has the pose ``T @ F`` where
    ``F`` turns the target by ``-degrees`` about the normal through the grid's centre.
    """
    board = parse_board(board)
    if detection.board != board.spec:
        raise InputError(
            f"{detection.name}: detected with board {detection.board}, not {board.spec}"
        )
    if degrees % 360 == 0 or not detection.found:
        return detection
    ids = board.rotated_ids(detection.ids, degrees)
    order = np.argsort(ids, kind="stable")
    return replace(detection, image_points=detection.image_points[order], ids=ids[order])


def flip_board_order(detection: Detection, board: Board | str) -> Detection:
    """The 180-degree-rotated corner ordering of a chessboard detection (the other ordering of
    a symmetric chessboard, see :attr:`Board.symmetries`)."""
    return reorder_corners(detection, board, 180)
