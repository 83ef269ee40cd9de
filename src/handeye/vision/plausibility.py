"""A wrong board SPEC named where it first shows, with its fix.

A board SPEC that does not match the printed board is accepted by the detector more often than
not: ``chessboard:9x6`` finds a 9x6 piece of a 17x24 chessboard, a different piece in every
image (the pattern slides), and everything downstream is then wrong in ways that point
elsewhere (the convention doctor finds "units"). So the SPEC is checked at the first step that
can tell, and the error names the likely mistake and the fix:

1. **The chessboard visible around the board** (chessboard SPECs): :func:`visible_chessboard`
   counts the inner corners of the chessboard in up to ``VISIBLE_SAMPLE`` images the way
   ``chessboard:auto`` does (confirmed by the detector); a grid that holds the SPEC's with more
   corners means the SPEC names a piece of the board. Also the hint when the board is found in
   no image.
2. **Intrinsics calibrated from the images** (:func:`implausible_intrinsics`): corners of a
   board that slides between images give a camera no lens makes: ``fx / fy`` beyond
   ``ASPECT_LIMIT`` either way (pixels are square to a few per cent), a principal point off the
   image, or a calibration RMS above ``RMS_LIMIT_PX`` (a board's corners are located to a
   fraction of a pixel). On ``kuka_2`` with ``chessboard:9x6``: fx 6978, fy 18224, 8.9 px.
3. **The robot motion** (:func:`units_message`, in the selection): a board of the right counts
   but the wrong square size scales every camera translation. The robot/camera translation
   scale ``s`` then gives the square that fits, ``s`` times the SPEC's; such a scale is blamed on
   the board, never fixed on the robot side, unless it is a common unit factor (mm vs m).

What no image can tell: the square size alone (the intrinsics and the corners are the same at any
scale); only the robot's translations tell it, as in 3.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import fields, replace
from typing import Any

from handeye.diagnostics.doctor import KNOWN_SCALES, Finding
from handeye.errors import InputError
from handeye.vision.boards import Board, Chessboard
from handeye.vision.detection import Detection, find_chessboard_size
from handeye.vision.intrinsics import Intrinsics

__all__ = [
    "ASPECT_LIMIT",
    "RMS_LIMIT_PX",
    "VISIBLE_SAMPLE",
    "board_size_message",
    "check_board_spec",
    "implausible_intrinsics",
    "scaled_spec",
    "spec_hint",
    "unit_factor",
    "units_message",
    "visible_chessboard",
]

#: ``fx / fy`` (or its inverse) beyond which no camera explains the intrinsics.
ASPECT_LIMIT = 1.25
#: Intrinsic calibration RMS (pixels) beyond which the corners do not belong to one rigid board.
RMS_LIMIT_PX = 3.0
#: Images on which the visible chessboard is counted.
VISIBLE_SAMPLE = 2
#: A unit factor is named when the scale is this close to one (relative), as the doctor does.
_UNIT_TOLERANCE = 0.03


def implausible_intrinsics(camera: Intrinsics) -> list[str]:
    """What no real camera would have in ``camera`` (empty when plausible): ``fx / fy`` beyond
    ``ASPECT_LIMIT``, the principal point off the image, an RMS above ``RMS_LIMIT_PX``."""
    out = []
    fx, fy = float(camera.K[0, 0]), float(camera.K[1, 1])
    cx, cy = float(camera.K[0, 2]), float(camera.K[1, 2])
    width, height = camera.image_size
    if not (fx > 0 and fy > 0) or max(fx / fy, fy / fx) > ASPECT_LIMIT:
        out.append(f"fx {fx:.0f} and fy {fy:.0f} px differ (pixels are square to a few per cent)")
    if not (0 <= cx <= width and 0 <= cy <= height):
        out.append(f"the principal point ({cx:.0f}, {cy:.0f}) is off the {width}x{height} image")
    if camera.rms is not None and math.isfinite(camera.rms) and camera.rms > RMS_LIMIT_PX:
        out.append(
            f"the calibration's RMS is {camera.rms:.1f} px (a board's corners are found to a "
            "fraction of a pixel)"
        )
    return out


def visible_chessboard(paths: Sequence[str], board: Board) -> tuple[int, int] | None:
    """The inner corner counts ``(cols, rows)`` of a chessboard in the images that holds the
    SPEC's chessboard with more corners (the SPEC names a piece of the board), else None; None
    for a board that is no chessboard."""
    if not isinstance(board, Chessboard) or not paths:
        return None
    try:
        cols, rows = find_chessboard_size(list(paths), max_images=VISIBLE_SAMPLE, workers=1)
    except InputError:
        return None
    small, large = sorted((board.cols, board.rows))
    if cols >= small and rows >= large and cols * rows > small * large:
        return cols, rows
    return None


def spec_hint(board: Board, visible: tuple[int, int] | None) -> str:
    """The fix to name: the visible chessboard's SPEC, or what a chessboard SPEC counts."""
    if isinstance(board, Chessboard) and visible is not None:
        cols, rows = visible
        square = replace(board, cols=cols, rows=rows).spec.rsplit(":", 1)[1]
        return (
            f"the images show a {cols}x{rows} chessboard (inner corners), of which "
            f"{board.cols}x{board.rows} is a piece: give --board chessboard:{cols}x{rows}:{square} "
            f"or chessboard:auto:{square}"
        )
    if isinstance(board, Chessboard):
        square = board.spec.rsplit(":", 1)[1]
        return (
            "check the board SPEC: COLSxROWS counts the inner corners, one fewer than the squares "
            f"each way (chessboard:auto:{square} finds them)"
        )
    return "check the board SPEC against the printed board"


def check_board_spec(
    detections: Sequence[Detection], board: Board, camera: Intrinsics | None
) -> None:
    """Raise an InputError that names the mistake and its fix when the images show a larger
    chessboard than the SPEC's, or when the intrinsics ``camera`` calibrated from them (None:
    given) are implausible (see the module docstring)."""
    found = [d.path for d in detections if d.found]
    visible = visible_chessboard(found, board)
    if visible is not None:
        raise InputError(f"board {board.spec}: {spec_hint(board, visible)}")
    problems = implausible_intrinsics(camera) if camera is not None else []
    if problems:
        raise InputError(
            f"the intrinsics calibrated from the corners of board {board.spec} are no camera's: "
            f"{'; '.join(problems)}. The corners do not belong to one rigid board of this SPEC "
            f"(a wrong board SPEC: the detected pattern is a piece that slides between images); "
            f"{spec_hint(board, None)}"
        )


def scaled_spec(board: Board, scale: float) -> str:
    """The SPEC of ``board`` with every size (the fields in metres) times ``scale``, to three
    significant digits (a board with its own ``scaled``, e.g. a marker plate, scales itself)."""
    if hasattr(board, "scaled"):
        return str(board.scaled(float(f"{scale:.3g}")).spec)
    spec: Any = board  # every board is a frozen dataclass
    sizes = {
        f.name: float(f"{getattr(spec, f.name) * scale:.3g}")
        for f in fields(spec)
        if f.name.endswith("_m")
    }
    return str(replace(spec, **sizes).spec)


def unit_factor(scale: float) -> bool:
    """Whether ``scale`` (or its inverse) is the factor of a length unit to metres (mm, cm,
    inches, feet: the doctor's ``KNOWN_SCALES`` "vs metres"; the camera's translations from a
    board are in metres)."""
    factor = max(scale, 1.0 / scale)
    to_metres = [k for k, name in KNOWN_SCALES.items() if name.endswith("vs metres")]
    return any(abs(factor / known - 1.0) < _UNIT_TOLERANCE for known in to_metres)


def units_message(finding: Finding, board: Board) -> str | None:
    """For the doctor's ``units-mismatch`` in a calibration from images, the message that blames
    the board's size (the camera translations come from it) with the SPEC that fits; None when
    the robot's translations are a unit factor too large (the robot's units are the fix)."""
    scale = float(finding.evidence.get("scale", math.nan))
    if not (math.isfinite(scale) and scale > 0) or (scale > 1 and unit_factor(scale)):
        return None
    return board_size_message(scale, board)


def board_size_message(scale: float, board: Board) -> str:
    """The robot's translations are ``scale`` times the camera's: the board size that fits."""
    return (
        f"the robot's translations are {scale:.4g} times the camera's, and the camera's come "
        f"from the board's size: with the robot in metres the board is {scaled_spec(board, scale)}"
        f", not {board.spec} (give that --board, or check the robot's units: --robot-units)"
    )
