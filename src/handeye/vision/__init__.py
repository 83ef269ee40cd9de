"""Layer 7 edge: calibration boards in images (OpenCV).

``boards`` (the SPEC grammar, target frames, corner layouts), ``detection`` (corners in images,
in parallel, cached), ``imagefile`` (image files read within pixel and byte caps), ``ippe``
(the two poses of a planar target), ``intrinsics`` (camera models,
their files, calibration), ``pnp`` (``T_cam_target`` per image, with every candidate a planar
target allows), ``selection`` (each image's candidate chosen by consistency with the robot),
``plausibility`` (a wrong board SPEC named where it first shows),
``pipeline`` (images and robot poses to X and Y, refined on the corners:
:func:`calibrate_from_images`), ``poses`` (the board pose of every image, with a report row:
``handeye detect``) and ``overlays`` (the report's thumbnails).

OpenCV is imported only when a function needs it; without it those functions raise an
ImportError that says ``pip install handeye[opencv]``.
"""

from handeye.vision.boards import (
    AprilGrid,
    AutoChessboard,
    Board,
    CharucoBoard,
    Chessboard,
    parse_board,
    render_board,
    render_view,
)
from handeye.vision.detection import (
    Detection,
    detect_board,
    find_chessboard_size,
    list_images,
    resolve_board,
)
from handeye.vision.imagefile import ImageLimits
from handeye.vision.intrinsics import (
    Intrinsics,
    calibrate_intrinsics,
    compare_models,
    read_intrinsics,
    write_intrinsics,
)
from handeye.vision.overlays import report_images
from handeye.vision.pipeline import ImageCalibration, calibrate_from_images
from handeye.vision.pnp import (
    PnPResult,
    PoseCandidate,
    camera_poses,
    flip_board_order,
    pose_candidates,
    reorder_corners,
    solve_ippe,
)
from handeye.vision.poses import BoardPoses, board_poses
from handeye.vision.selection import Selection, select_candidates

__all__ = [
    "AprilGrid",
    "AutoChessboard",
    "Board",
    "BoardPoses",
    "CharucoBoard",
    "Chessboard",
    "Detection",
    "ImageCalibration",
    "ImageLimits",
    "Intrinsics",
    "PnPResult",
    "PoseCandidate",
    "Selection",
    "board_poses",
    "calibrate_from_images",
    "calibrate_intrinsics",
    "camera_poses",
    "compare_models",
    "detect_board",
    "find_chessboard_size",
    "flip_board_order",
    "list_images",
    "parse_board",
    "pose_candidates",
    "read_intrinsics",
    "render_board",
    "render_view",
    "reorder_corners",
    "report_images",
    "resolve_board",
    "select_candidates",
    "solve_ippe",
    "write_intrinsics",
]
