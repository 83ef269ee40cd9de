r"""Board poses ``T_cam_target`` of a set of images, with a report row per image
(``handeye detect``).

Without robot poses, each image's pose is the lower-error PnP solution in the detected corner
ordering (:func:`handeye.vision.pnp.camera_poses`), under the given intrinsics or those
calibrated from the images. With robot poses (pose k with image k), it is the candidate
consistent with the robot motion (both IPPE solutions and every ordering of a symmetric board):
the chosen candidate of :func:`handeye.vision.pipeline.calibrate_from_images`, solved with the
camera before any refinement, and the robot poses of the images with a pose come with it (after
any convention fix).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.vision.boards import Board
from handeye.vision.detection import Detection
from handeye.vision.intrinsics import Intrinsics, calibrate_intrinsics, read_intrinsics
from handeye.vision.pipeline import StageCallback, calibrate_from_images
from handeye.vision.plausibility import check_board_spec, spec_hint, visible_chessboard
from handeye.vision.pnp import camera_poses

__all__ = ["BoardPoses", "board_poses"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class BoardPoses:
    """The board's pose in each image that has one, and a report row for every image.

    Attributes
    ----------
    rows:
        Per image, in order: ``name``, ``pose`` (whether it has one), ``corners``, and the
        chosen candidate's ``ordering_deg``, ``ippe_solution``, ``pnp_rms_px``, then without
        robot poses its ``ambiguity`` (:attr:`~handeye.vision.pnp.PnPResult.ambiguity`), with
        them ``chain_rms_px`` and ``consistency_mm`` (:class:`~handeye.vision.pipeline.
        ImageRecord`); ``reason`` when it has no pose.
    intrinsics:
        The camera the poses were solved with.
    T_cam_target:
        (k, 4, 4) the poses of the k images with a pose, in order.
    T_base_gripper:
        (k, 4, 4) their robot poses, or None without robot poses.
    """

    rows: list[dict[str, Any]]
    intrinsics: Intrinsics
    T_cam_target: Array
    T_base_gripper: Array | None = None


def board_poses(
    detections: list[Detection],
    board: Board,
    *,
    intrinsics: Intrinsics | str | os.PathLike[str] | None = None,
    T_base_gripper: Array | None = None,
    setup: str = "eye-in-hand",
    where: str = "the images",
    progress: StageCallback | None = None,
) -> BoardPoses:
    """The board's pose in every image of ``detections`` (see the module docstring).

    Parameters
    ----------
    detections:
        One per image (:func:`~handeye.vision.detect_board`), with the resolved ``board``.
    intrinsics:
        The camera (or a file for :func:`~handeye.vision.read_intrinsics`); None to calibrate it
        from the same images.
    T_base_gripper:
        (n, 4, 4) robot poses, one per image, or None.
    setup:
        ``"eye-in-hand"`` or ``"eye-to-hand"`` (with robot poses).
    where:
        Where the images are, for the messages.
    progress:
        ``progress(stage, detail)`` called as each stage starts, as in
        :func:`~handeye.vision.pipeline.calibrate_from_images` (without robot poses: only
        ``"intrinsics"``); the library itself prints nothing.

    Raises
    ------
    InputError
        The board is found in no image; with robot poses, what
        :func:`~handeye.vision.pipeline.calibrate_from_images` raises.
    """
    if T_base_gripper is not None:
        return _robot_consistent(detections, board, intrinsics, T_base_gripper, setup, progress)
    found = [d for d in detections if d.found]
    if not found:
        reasons = sorted({d.reason for d in detections})
        visible = visible_chessboard([d.path for d in detections], board)
        raise InputError(
            f"board {board.spec} not found in any of the {len(detections)} images in "
            f"{where} ({'; '.join(reasons)}); {spec_hint(board, visible)}"
        )
    if progress is not None:
        progress("intrinsics", "given" if intrinsics is not None else f"from {len(found)} images")
    if intrinsics is None:
        camera = calibrate_intrinsics(found, board)
    elif isinstance(intrinsics, Intrinsics):
        camera = intrinsics
    else:
        camera = read_intrinsics(intrinsics)
    check_board_spec(found, board, camera if intrinsics is None else None)
    rows, poses = [], []
    for det in detections:
        row: dict[str, Any] = {"name": det.name, "pose": False, "corners": len(det.ids)}
        if not det.found:
            row["reason"] = det.reason
        elif det.image_size != camera.image_size:
            w, h = det.image_size or (0, 0)
            iw, ih = camera.image_size
            row["reason"] = f"image size {w}x{h} differs from the intrinsics' {iw}x{ih}"
        else:
            (pose,) = camera_poses([det], board, camera)
            row.update(
                pose=True,
                ordering_deg=0,
                ippe_solution=pose.candidates[0].solution,
                pnp_rms_px=pose.rms_px,
                ambiguity=pose.ambiguity,
            )
            poses.append(pose.T_cam_target)
        rows.append(row)
    return BoardPoses(rows, camera, _stacked(poses))


def _robot_consistent(
    detections: list[Detection],
    board: Board,
    intrinsics: Intrinsics | str | os.PathLike[str] | None,
    T_base_gripper: Array,
    setup: str,
    progress: StageCallback | None,
) -> BoardPoses:
    """:func:`board_poses` with robot poses: the images of an image calibration."""
    calibration = calibrate_from_images(
        T_base_gripper, detections, board, intrinsics=intrinsics, setup=setup, progress=progress
    )
    camera = calibration.initial_intrinsics  # the camera the poses were solved with
    assert camera is not None
    rows = [
        {
            "name": r.name,
            "pose": r.used,
            "corners": r.corners,
            "ordering_deg": r.ordering_deg,
            "ippe_solution": r.ippe_solution,
            "pnp_rms_px": r.pnp_rms_px,
            "chain_rms_px": r.chain_rms_px,
            "consistency_mm": r.consistency_mm,
            "reason": r.reason,
        }
        for r in calibration.images
    ]
    used = [r for r in calibration.images if r.used]
    T = _stacked([r.T_cam_target for r in used if r.T_cam_target is not None])
    return BoardPoses(rows, camera, T, _stacked([r.T_base_gripper for r in used]))


def _stacked(poses: list[Array]) -> Array:
    """(k, 4, 4) of a list of poses, also when it is empty."""
    return np.stack(poses) if poses else np.zeros((0, 4, 4))
