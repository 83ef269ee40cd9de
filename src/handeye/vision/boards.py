r"""Calibration boards: the SPEC grammar, the target frame and the corner layout of each board.

SPEC strings (fields separated by ``:``; sizes in metres):

- ``chessboard:COLSxROWS:SQUARE_M``: a chessboard with COLS x ROWS *inner* corners, as OpenCV
  counts them (``patternSize = (COLS, ROWS)``), e.g. ``chessboard:9x6:0.025``.
- ``chessboard:auto:SQUARE_M``: a chessboard whose size is found from the images
  (:func:`handeye.vision.detection.resolve_board`); the size is reported smaller count first.
- ``charuco:SQUARES_XxSQUARES_Y:SQUARE_M:MARKER_M:DICT``: an OpenCV ChArUco board (the layout of
  OpenCV >= 4.6: the top-left square is black), e.g. ``charuco:7x5:0.04:0.03:DICT_5X5_100``.
- ``aprilgrid:COLSxROWS:TAG_M:SPACING_RATIO[:DICT]``: a Kalibr AprilGrid of COLS x ROWS tags of
  side TAG_M (outer edge of the 2-bit black border) separated by ``SPACING_RATIO * TAG_M``;
  the dictionary defaults to ``DICT_APRILTAG_36h11``. Kalibr's ``tagCols``, ``tagRows``,
  ``tagSize``, ``tagSpacing``.
- ``marker:DICT:ID:SIDE_M[:X_M:Y_M]``: one ArUco or AprilTag marker of dictionary DICT and id ID,
  SIDE_M the outer edge of its black border (the corners OpenCV's marker detector returns), e.g.
  ``marker:DICT_APRILTAG_36h11:10:0.048``. Several markers of known ids and sizes on one rigid
  plate: marker SPECs joined by ``+``, each later one with the position ``X_M:Y_M`` of its centre
  in the first one's frame (axis-aligned with it, in its plane), e.g.
  ``marker:DICT_4X4_50:3:0.05+marker:DICT_4X4_50:7:0.05:0.1:0``.

Target frames and corner ids (``object_points[id]``, z = 0):

- chessboard: origin at the inner corner next to a black corner square, x along the COLS
  corners, y along the ROWS corners, z into the board (so the board is seen from its printed
  side when the target z axis points away from the camera). ``id = row * COLS + col`` at
  ``(col * SQUARE_M, row * SQUARE_M, 0)``.
- charuco: OpenCV's frame: origin at the outer top-left corner of the board, x right, y down,
  z into the board; inner corner ``id = row * (SQUARES_X - 1) + col`` at
  ``((col + 1) * SQUARE_M, (row + 1) * SQUARE_M, 0)``.
- aprilgrid: Kalibr's frame: origin at the bottom-left corner of tag 0 on the printed page,
  x right, y up, z out of the printed side (towards the camera). Kalibr's point ids: the
  ``2 COLS x 2 ROWS`` tag corners row by row from the origin; tag ``t`` (row ``t // COLS``, column
  ``t % COLS``) owns its lower-left, lower-right, upper-right and upper-left corners
  ``b, b + 1, b + 2 COLS + 1, b + 2 COLS`` with ``b = 4 COLS (t // COLS) + 2 (t % COLS)``.
- marker: OpenCV's marker frame (``SOLVEPNP_IPPE_SQUARE``, ``cv2.aruco``'s pose): origin at the
  centre of the first marker, x right, y up on the printed marker (up is the top of OpenCV's
  marker image), z out of the printed side (towards the camera). Marker k of the list (centre
  ``(x, y)``, side ``s``) owns the ids ``4k .. 4k + 3``: its top-left, top-right, bottom-right and
  bottom-left corners ``(x -+ s/2, y +- s/2, 0)``, OpenCV's corner order.

When is the corner ordering ambiguous? ChArUco, AprilGrid and marker corners carry marker ids,
so never (a single marker's pose keeps IPPE's two-fold ambiguity of a small plane, which the
robot motion resolves as for any board: :mod:`handeye.vision.selection`).
A chessboard is the same pattern after a rotation about its centre normal when the rotation maps
the corner grid onto itself *and* keeps every square's colour: by 180 degrees when COLS + ROWS
is even (both odd or both even), and also by 90 and 270 degrees when COLS == ROWS and COLS is
even. Mirrored orderings are never ambiguous: they would put the board's printed side away from
the camera. :attr:`Board.symmetries` lists the ambiguous rotations; the detector then picks the
ordering whose x axis points rightwards in the image, and a later step can choose between the
orderings with the robot motion (:func:`handeye.vision.pnp.pose_candidates`).
"""

from __future__ import annotations

import math
import re
from abc import ABC, abstractmethod
from dataclasses import dataclass, replace
from types import ModuleType
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError, MissingDependencyError

__all__ = [
    "DICTIONARIES",
    "AprilGrid",
    "AutoChessboard",
    "Board",
    "CharucoBoard",
    "Chessboard",
    "Marker",
    "MarkerBoard",
    "parse_board",
    "render_board",
    "render_view",
    "require_opencv",
]

Array = NDArray[np.float64]

#: Marker dictionaries of OpenCV's ``cv2.aruco`` (canonical spelling) and their marker counts.
DICTIONARIES: dict[str, int] = {
    **{f"DICT_{b}X{b}_{n}": n for b in (4, 5, 6, 7) for n in (50, 100, 250, 1000)},
    "DICT_ARUCO_ORIGINAL": 1024,
    "DICT_ARUCO_MIP_36h12": 250,
    "DICT_APRILTAG_16h5": 30,
    "DICT_APRILTAG_25h9": 35,
    "DICT_APRILTAG_36h10": 2320,
    "DICT_APRILTAG_36h11": 587,
}
APRILTAG_DICTIONARIES = tuple(d for d in DICTIONARIES if d.startswith("DICT_APRILTAG"))
_DICT_BY_UPPER = {name.upper(): name for name in DICTIONARIES}

#: Fewest corners of a partial (ChArUco, AprilGrid) detection that is kept.
MIN_PARTIAL_CORNERS = 6
#: Largest accepted square, marker or tag size; a larger number is almost surely millimetres.
MAX_SIZE_M = 1.0
#: Largest accepted distance of a marker's centre from the first marker's (metres).
MAX_OFFSET_M = 5.0


def require_opencv() -> ModuleType:
    """Import and return ``cv2``; an ImportError that says how to install it otherwise."""
    try:
        import cv2
    except ImportError as exc:
        raise MissingDependencyError(
            "handeye.vision needs OpenCV (cv2): pip install 'handeye[opencv]'"
        ) from exc
    return cv2


class Board(ABC):
    """A planar calibration target: its corners in the target frame and how they are numbered."""

    kind: ClassVar[str]

    @property
    @abstractmethod
    def spec(self) -> str:
        """The canonical SPEC string (parses back to an equal board)."""

    @property
    @abstractmethod
    def object_points(self) -> Array:
        """Corner positions (N, 3) in the target frame, metres, z = 0; row ``id`` is corner id."""

    @property
    def ids(self) -> NDArray[np.int64]:
        """Corner ids ``0 .. N-1`` (the rows of :attr:`object_points`)."""
        return np.arange(len(self.object_points), dtype=np.int64)

    @property
    def min_corners(self) -> int:
        """Fewest detected corners of a usable view (all of them for a chessboard)."""
        return MIN_PARTIAL_CORNERS

    @property
    def symmetries(self) -> tuple[int, ...]:
        """Rotations (degrees, about the centre normal) that map the pattern onto itself."""
        return ()

    @property
    def symmetric(self) -> bool:
        """True when the corner ordering is ambiguous (see the module docstring)."""
        return bool(self.symmetries)

    def rotated_ids(self, ids: npt.ArrayLike, degrees: int) -> NDArray[np.int64]:
        """Ids of the corners that take the places of ``ids`` when the board turns by ``degrees``
        about its centre normal (counter-clockwise seen from +z).

        Only a chessboard has rotated orderings; the ids of other boards are unambiguous.
        """
        raise InputError(
            f"board {self.spec}: its corner ids are unique, there is no other ordering"
        )

    def __str__(self) -> str:
        return self.spec


def _num(x: float) -> str:
    return f"{x:.12g}"


@dataclass(frozen=True)
class Chessboard(Board):
    """``chessboard:COLSxROWS:SQUARE_M``: COLS x ROWS inner corners, squares of SQUARE_M metres."""

    cols: int
    rows: int
    square_m: float
    kind: ClassVar[str] = "chessboard"

    @property
    def spec(self) -> str:
        return f"chessboard:{self.cols}x{self.rows}:{_num(self.square_m)}"

    @property
    def object_points(self) -> Array:
        r, c = np.divmod(np.arange(self.cols * self.rows), self.cols)
        return np.stack([c * self.square_m, r * self.square_m, np.zeros(len(c))], axis=-1)

    @property
    def min_corners(self) -> int:
        return self.cols * self.rows

    @property
    def symmetries(self) -> tuple[int, ...]:
        if (self.cols + self.rows) % 2:
            return ()
        if self.cols == self.rows and self.cols % 2 == 0:
            return (90, 180, 270)
        return (180,)

    def rotated_ids(self, ids: npt.ArrayLike, degrees: int) -> NDArray[np.int64]:
        ids = np.asarray(ids, dtype=np.int64)
        r, c = np.divmod(ids, self.cols)
        turn = degrees % 360
        if turn == 0:
            return ids.copy()
        if turn == 180:
            return (self.rows - 1 - r) * self.cols + (self.cols - 1 - c)
        if turn in (90, 270) and self.cols == self.rows:
            n = self.cols
            return c * n + (n - 1 - r) if turn == 90 else (n - 1 - c) * n + r
        raise InputError(
            f"board {self.spec}: cannot rotate the corner ordering by {degrees} degrees "
            "(a multiple of 180, or of 90 for a square grid)"
        )


@dataclass(frozen=True)
class AutoChessboard(Board):
    """``chessboard:auto:SQUARE_M``: a chessboard whose corner counts come from the images.

    It has no corners until resolved (:func:`handeye.vision.detection.resolve_board`).
    """

    square_m: float
    kind: ClassVar[str] = "chessboard"

    @property
    def spec(self) -> str:
        return f"chessboard:auto:{_num(self.square_m)}"

    @property
    def object_points(self) -> Array:
        raise InputError(
            f"board {self.spec} has no corner counts yet; resolve it from the images first "
            "(handeye.vision.resolve_board)"
        )

    def resolve(self, cols: int, rows: int) -> Chessboard:
        """The chessboard of this square size with the given inner corner counts."""
        return Chessboard(cols, rows, self.square_m)


@dataclass(frozen=True)
class CharucoBoard(Board):
    """``charuco:SQUARES_XxSQUARES_Y:SQUARE_M:MARKER_M:DICT``: OpenCV's ChArUco board."""

    squares_x: int
    squares_y: int
    square_m: float
    marker_m: float
    dictionary: str
    kind: ClassVar[str] = "charuco"

    @property
    def spec(self) -> str:
        return (
            f"charuco:{self.squares_x}x{self.squares_y}:{_num(self.square_m)}:"
            f"{_num(self.marker_m)}:{self.dictionary}"
        )

    @property
    def object_points(self) -> Array:
        cols = self.squares_x - 1
        r, c = np.divmod(np.arange(cols * (self.squares_y - 1)), cols)
        s = self.square_m
        return np.stack([(c + 1) * s, (r + 1) * s, np.zeros(len(c))], axis=-1)

    def cv_board(self) -> Any:
        """The equivalent ``cv2.aruco.CharucoBoard``."""
        cv2 = require_opencv()
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(
            (self.squares_x, self.squares_y), self.square_m, self.marker_m, dictionary
        )


@dataclass(frozen=True)
class AprilGrid(Board):
    """``aprilgrid:COLSxROWS:TAG_M:SPACING_RATIO[:DICT]``: Kalibr's grid of AprilTags."""

    cols: int
    rows: int
    tag_m: float
    spacing_ratio: float
    dictionary: str = "DICT_APRILTAG_36h11"
    kind: ClassVar[str] = "aprilgrid"
    #: Width of the black tag border in bits (Kalibr prints 2).
    border_bits: ClassVar[int] = 2

    @property
    def spec(self) -> str:
        return (
            f"aprilgrid:{self.cols}x{self.rows}:{_num(self.tag_m)}:"
            f"{_num(self.spacing_ratio)}:{self.dictionary}"
        )

    @property
    def object_points(self) -> Array:
        r, c = np.divmod(np.arange(4 * self.cols * self.rows), 2 * self.cols)
        pitch = (1.0 + self.spacing_ratio) * self.tag_m
        x = (c // 2) * pitch + (c % 2) * self.tag_m
        y = (r // 2) * pitch + (r % 2) * self.tag_m
        return np.stack([x, y, np.zeros(len(c))], axis=-1)

    def tag_corner_ids(self, tag_ids: npt.ArrayLike) -> NDArray[np.int64]:
        """Point ids (n, 4) of tags' lower-left, lower-right, upper-right, upper-left corners."""
        t = np.asarray(tag_ids, dtype=np.int64)
        base = 4 * self.cols * (t // self.cols) + 2 * (t % self.cols)
        w = 2 * self.cols
        return np.stack([base, base + 1, base + w + 1, base + w], axis=-1)


@dataclass(frozen=True)
class Marker:
    """One marker of a :class:`MarkerBoard`: dictionary, id, side (metres, the outer edge of the
    black border) and the centre ``(x_m, y_m)`` in the board's frame."""

    dictionary: str
    marker_id: int
    side_m: float
    x_m: float = 0.0
    y_m: float = 0.0

    @property
    def spec(self) -> str:
        """``marker:DICT:ID:SIDE_M`` (and ``:X_M:Y_M`` when off the origin)."""
        text = f"marker:{self.dictionary}:{self.marker_id}:{_num(self.side_m)}"
        if self.x_m or self.y_m:
            text += f":{_num(self.x_m)}:{_num(self.y_m)}"
        return text

    @property
    def corners(self) -> Array:
        """(4, 3) top-left, top-right, bottom-right, bottom-left corners (y up, z = 0)."""
        h = 0.5 * self.side_m
        dx, dy = np.array([-h, h, h, -h]), np.array([h, h, -h, -h])
        return np.stack([self.x_m + dx, self.y_m + dy, np.zeros(4)], axis=-1)


@dataclass(frozen=True)
class MarkerBoard(Board):
    """``marker:DICT:ID:SIDE_M[:X_M:Y_M]`` (``+`` between markers): single markers on one plate.

    Marker ``k`` owns corner ids ``4k .. 4k + 3`` (module docstring).
    """

    markers: tuple[Marker, ...]
    kind: ClassVar[str] = "marker"

    @property
    def spec(self) -> str:
        return "+".join(m.spec for m in self.markers)

    @property
    def object_points(self) -> Array:
        return np.concatenate([m.corners for m in self.markers])

    @property
    def min_corners(self) -> int:
        """One marker's four corners."""
        return 4

    def scaled(self, factor: float) -> MarkerBoard:
        """The same plate with every size and position times ``factor``."""
        return MarkerBoard(
            tuple(
                replace(m, side_m=m.side_m * factor, x_m=m.x_m * factor, y_m=m.y_m * factor)
                for m in self.markers
            )
        )

    def marker_corner_ids(self, dictionary: str, marker_ids: npt.ArrayLike) -> NDArray[np.int64]:
        """Corner ids (n, 4) of detected ``marker_ids`` of ``dictionary``; -1 rows for markers
        that are not on the plate."""
        index = {(m.dictionary, m.marker_id): k for k, m in enumerate(self.markers)}
        k = np.array([index.get((dictionary, int(i)), -1) for i in np.ravel(marker_ids)])
        out = 4 * k[:, None] + np.arange(4)
        out[k < 0] = -1
        return out.astype(np.int64).reshape(-1, 4)


# ---------------------------------------------------------------------------------------------
# SPEC parsing

_GRAMMAR = {
    "chessboard": "chessboard:COLSxROWS:SQUARE_M (or chessboard:auto:SQUARE_M)",
    "charuco": "charuco:SQUARES_XxSQUARES_Y:SQUARE_M:MARKER_M:DICT",
    "aprilgrid": "aprilgrid:COLSxROWS:TAG_M:SPACING_RATIO[:DICT]",
    "marker": "marker:DICT:ID:SIDE_M[:X_M:Y_M] (several joined by +)",
}
_SIZE = re.compile(r"^\s*(\d+)\s*[xX]\s*(\d+)\s*$")


def parse_board(spec: str | Board) -> Board:
    """The board of a SPEC string (see the module docstring); a Board is returned as is.

    Raises
    ------
    InputError
        Naming the spec, the offending field and what was expected.
    """
    if isinstance(spec, Board):
        return spec
    if not isinstance(spec, str) or not spec.strip():
        raise InputError(f"board spec is empty; expected one of: {'; '.join(_GRAMMAR.values())}")
    fields = [f.strip() for f in spec.strip().split(":")]
    kind = fields[0].lower()
    if kind not in _GRAMMAR:
        raise InputError(
            f"board spec {spec!r}: unknown board type {fields[0]!r}; "
            "expected chessboard, charuco or aprilgrid, or marker for single markers"
        )
    if kind == "marker":
        return _parse_markers(spec)
    n_fields = {"chessboard": (3,), "charuco": (5,), "aprilgrid": (4, 5)}[kind]
    if len(fields) not in n_fields:
        raise InputError(
            f"board spec {spec!r}: {kind} takes {' or '.join(map(str, n_fields))} fields "
            f"({_GRAMMAR[kind]}), got {len(fields)}"
        )
    if kind == "chessboard":
        square = _size_m(spec, fields[2], "square size")
        if fields[1].lower() == "auto":
            return AutoChessboard(square)
        cols, rows = _counts(spec, fields[1], "inner corner counts", minimum=3)
        return Chessboard(cols, rows, square)
    if kind == "charuco":
        sx, sy = _counts(spec, fields[1], "square counts", minimum=3)
        square = _size_m(spec, fields[2], "square size")
        marker = _size_m(spec, fields[3], "marker size")
        if marker >= square:
            raise InputError(
                f"board spec {spec!r}: marker size {_num(marker)} must be smaller than the "
                f"square size {_num(square)}"
            )
        dictionary = _dictionary(spec, fields[4])
        needed = (sx * sy) // 2
        if needed > DICTIONARIES[dictionary]:
            raise InputError(
                f"board spec {spec!r}: a {sx}x{sy} ChArUco board needs {needed} markers but "
                f"{dictionary} has {DICTIONARIES[dictionary]}"
            )
        return CharucoBoard(sx, sy, square, marker, dictionary)
    cols, rows = _counts(spec, fields[1], "tag counts", minimum=1)
    if cols * rows < 2:
        raise InputError(f"board spec {spec!r}: an AprilGrid needs at least 2 tags, got 1x1")
    tag = _size_m(spec, fields[2], "tag size")
    ratio = _number(spec, fields[3], "spacing ratio", "a fraction of the tag size, e.g. 0.3")
    if not 0.0 < ratio <= 1.0:
        raise InputError(
            f"board spec {spec!r}: spacing ratio must be in (0, 1] (a fraction of the tag "
            f"size, as Kalibr's tagSpacing), got {fields[3]}"
        )
    dictionary = _dictionary(spec, fields[4]) if len(fields) == 5 else "DICT_APRILTAG_36h11"
    if dictionary not in APRILTAG_DICTIONARIES:
        raise InputError(
            f"board spec {spec!r}: an AprilGrid takes an AprilTag dictionary "
            f"({', '.join(APRILTAG_DICTIONARIES)}), got {dictionary}"
        )
    if cols * rows > DICTIONARIES[dictionary]:
        raise InputError(
            f"board spec {spec!r}: a {cols}x{rows} AprilGrid needs {cols * rows} tags but "
            f"{dictionary} has {DICTIONARIES[dictionary]}"
        )
    return AprilGrid(cols, rows, tag, ratio, dictionary)


def _parse_markers(spec: str) -> MarkerBoard:
    """``marker:DICT:ID:SIDE_M[:X_M:Y_M]`` items joined by ``+``: the first at the origin unless
    placed, every later one placed; ids unique; squares that do not overlap."""
    markers: list[Marker] = []
    for k, item in enumerate(spec.strip().split("+")):
        fields = [f.strip() for f in item.split(":")]
        where = f"board spec {spec!r}" + (f", marker {k + 1}" if "+" in spec else "")
        if fields[0].lower() != "marker" or len(fields) not in (4, 6):
            raise InputError(f"{where}: expected {_GRAMMAR['marker']}, got {item.strip()!r}")
        if k > 0 and len(fields) != 6:
            raise InputError(
                f"{where}: a marker after the first needs its centre X_M:Y_M in the first "
                f"marker's frame (metres), e.g. {item.strip()}:0.1:0"
            )
        dictionary = _dictionary(spec, fields[1])
        try:
            marker_id = int(fields[2])
        except ValueError:
            raise InputError(f"{where}: marker id {fields[2]!r} is not an integer") from None
        if not 0 <= marker_id < DICTIONARIES[dictionary]:
            raise InputError(
                f"{where}: marker id {marker_id} is not in {dictionary} "
                f"(ids 0 to {DICTIONARIES[dictionary] - 1})"
            )
        side = _size_m(spec, fields[3], "marker side")
        x = y = 0.0
        if len(fields) == 6:
            x, y = (_number(spec, f, "marker centre", "metres, e.g. 0.1") for f in fields[4:])
            if max(abs(x), abs(y)) > MAX_OFFSET_M:
                raise InputError(
                    f"{where}: marker centre ({fields[4]}, {fields[5]}) m is implausible; "
                    "positions are in metres"
                )
        markers.append(Marker(dictionary, marker_id, side, x, y))
    _check_layout(spec, markers)
    return MarkerBoard(tuple(markers))


def _check_layout(spec: str, markers: list[Marker]) -> None:
    seen: set[tuple[str, int]] = set()
    for k, m in enumerate(markers):
        key = (m.dictionary, m.marker_id)
        if key in seen:
            raise InputError(f"board spec {spec!r}: marker {m.marker_id} of {m.dictionary} twice")
        seen.add(key)
        for j, other in enumerate(markers[:k]):
            reach = 0.5 * (m.side_m + other.side_m)
            if abs(m.x_m - other.x_m) < reach and abs(m.y_m - other.y_m) < reach:
                raise InputError(
                    f"board spec {spec!r}: markers {j + 1} and {k + 1} overlap (centres "
                    f"({_num(other.x_m)}, {_num(other.y_m)}) and ({_num(m.x_m)}, {_num(m.y_m)}))"
                )


def _counts(spec: str, text: str, what: str, minimum: int) -> tuple[int, int]:
    m = _SIZE.match(text)
    if not m:
        raise InputError(
            f"board spec {spec!r}: {what} {text!r} are not AxB (two integers, e.g. 9x6)"
        )
    a, b = int(m[1]), int(m[2])
    if a < minimum or b < minimum:
        raise InputError(
            f"board spec {spec!r}: {what} must be at least {minimum} each way, got {a}x{b}"
        )
    return a, b


def _number(spec: str, text: str, what: str, example: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputError(
            f"board spec {spec!r}: {what} {text!r} is not a number ({example})"
        ) from None
    if not math.isfinite(value):
        raise InputError(f"board spec {spec!r}: {what} must be finite, got {text}")
    return value


def _size_m(spec: str, text: str, what: str) -> float:
    value = _number(spec, text, what, "metres, e.g. 0.025")
    if value <= 0.0:
        raise InputError(f"board spec {spec!r}: {what} must be positive (metres), got {text}")
    if value > MAX_SIZE_M:
        raise InputError(
            f"board spec {spec!r}: {what} {text} m is implausible; sizes are in metres "
            f"({text} mm is {_num(value / 1000.0)})"
        )
    return value


def _dictionary(spec: str, text: str) -> str:
    name = _DICT_BY_UPPER.get(text.upper())
    if name is None:
        raise InputError(
            f"board spec {spec!r}: unknown marker dictionary {text!r}; expected one of "
            f"{', '.join(DICTIONARIES)}"
        )
    return name


# ---------------------------------------------------------------------------------------------
# Appearance: the printed pattern, a print-ready image and synthetic camera views


def _marker_bits(dictionary: str, marker_id: int, border_bits: int) -> NDArray[np.bool_]:
    """Black cells (n, n) of a marker image as OpenCV draws it (row 0 at the top)."""
    cv2 = require_opencv()
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    n = d.markerSize + 2 * border_bits
    img = cv2.aruco.generateImageMarker(d, int(marker_id), n, borderBits=border_bits)
    return np.asarray(img < 128)


def _black(board: Board, x: Array, y: Array) -> NDArray[np.bool_]:
    """Whether target-plane points (metres) are black on the printed board."""
    if isinstance(board, Chessboard):
        s = board.square_m
        i, j = np.floor(x / s) + 1, np.floor(y / s) + 1
        inside = (i >= 0) & (i <= board.cols) & (j >= 0) & (j <= board.rows)
        return inside & ((i + j) % 2 == 0)
    if isinstance(board, CharucoBoard):
        return _black_charuco(board, x, y)
    if isinstance(board, AprilGrid):
        return _black_aprilgrid(board, x, y)
    if isinstance(board, MarkerBoard):
        return _black_markers(board, x, y)
    raise InputError(f"board {board.spec} cannot be drawn")


def _black_markers(board: MarkerBoard, x: Array, y: Array) -> NDArray[np.bool_]:
    """OpenCV's marker images (1-bit border), y up on the page: page row 0 is marker row 0."""
    out = np.zeros(len(x), dtype=bool)
    for m in board.markers:
        bits = _marker_bits(m.dictionary, m.marker_id, 1)
        n = len(bits)
        cell = m.side_m / n
        col = np.floor((x - (m.x_m - 0.5 * m.side_m)) / cell).astype(np.int64)
        row = np.floor(((m.y_m + 0.5 * m.side_m) - y) / cell).astype(np.int64)
        inside = (col >= 0) & (col < n) & (row >= 0) & (row < n)
        out[inside] = bits[row[inside], col[inside]]
    return out


def _black_charuco(board: CharucoBoard, x: Array, y: Array) -> NDArray[np.bool_]:
    s = board.square_m
    i, j = np.floor(x / s), np.floor(y / s)
    inside = (i >= 0) & (i < board.squares_x) & (j >= 0) & (j < board.squares_y)
    out = inside & ((i + j) % 2 == 0)
    white = inside & ~out
    # markers fill the white squares row by row (OpenCV >= 4.6 layout)
    ii, jj = i[white].astype(np.int64), j[white].astype(np.int64)
    marker_id = (jj * board.squares_x + ii) // 2
    bits0 = _marker_bits(board.dictionary, 0, 1)
    n = len(bits0)
    cell = board.marker_m / n
    off = 0.5 * (s - board.marker_m)
    col = np.floor((x[white] - ii * s - off) / cell).astype(np.int64)
    row = np.floor((y[white] - jj * s - off) / cell).astype(np.int64)
    in_marker = (col >= 0) & (col < n) & (row >= 0) & (row < n)
    black = np.zeros(len(ii), dtype=bool)
    for m in np.unique(marker_id[in_marker]):
        sel = in_marker & (marker_id == m)
        black[sel] = _marker_bits(board.dictionary, int(m), 1)[row[sel], col[sel]]
    out[white] = black
    return out


def _black_aprilgrid(board: AprilGrid, x: Array, y: Array) -> NDArray[np.bool_]:
    """Kalibr's page: each tag is OpenCV's marker image turned by 180 degrees (checked against
    Kalibr's ``kalibr_create_target_pdf``), plus black squares in the gaps at the tag corners."""
    tag = board.tag_m
    gap = board.spacing_ratio * tag
    pitch = tag + gap
    tx, ty = np.floor(x / pitch), np.floor(y / pitch)
    u, v = x - tx * pitch, y - ty * pitch  # position inside a tag's cell: tag, then gap
    # the gap of cell -1 is the ring outside the first tag row/column
    in_gap_x = (u >= tag) & (tx >= -1) & (tx < board.cols)
    in_gap_y = (v >= tag) & (ty >= -1) & (ty < board.rows)
    out = in_gap_x & in_gap_y
    in_tag = (u < tag) & (v < tag) & (tx >= 0) & (tx < board.cols) & (ty >= 0) & (ty < board.rows)
    tag_id = (ty * board.cols + tx)[in_tag].astype(np.int64)
    bits0 = _marker_bits(board.dictionary, 0, board.border_bits)
    n = len(bits0)
    cell = tag / n
    # page cell (row from the top, col from the left) shows marker cell (n-1-row, n-1-col)
    mrow = np.clip(np.floor(v[in_tag] / cell).astype(np.int64), 0, n - 1)
    mcol = np.clip(n - 1 - np.floor(u[in_tag] / cell).astype(np.int64), 0, n - 1)
    black = np.zeros(len(tag_id), dtype=bool)
    for t in np.unique(tag_id):
        sel = tag_id == t
        black[sel] = _marker_bits(board.dictionary, int(t), board.border_bits)[mrow[sel], mcol[sel]]
    out[in_tag] = black
    return out


def _extent(board: Board) -> tuple[float, float, float, float]:
    """Printed area ``(x_min, x_max, y_min, y_max)`` in the target frame, with a white margin."""
    if isinstance(board, Chessboard):
        s = board.square_m
        return -2 * s, (board.cols + 1) * s, -2 * s, (board.rows + 1) * s
    if isinstance(board, CharucoBoard):
        s = board.square_m
        return -0.5 * s, (board.squares_x + 0.5) * s, -0.5 * s, (board.squares_y + 0.5) * s
    if isinstance(board, AprilGrid):
        pitch = (1.0 + board.spacing_ratio) * board.tag_m
        m = board.spacing_ratio * board.tag_m + 0.5 * board.tag_m
        return -m, board.cols * pitch + m, -m, board.rows * pitch + m
    if isinstance(board, MarkerBoard):  # a white quiet zone of a quarter side around each
        lo = np.array([[m.x_m - 0.75 * m.side_m, m.y_m - 0.75 * m.side_m] for m in board.markers])
        hi = np.array([[m.x_m + 0.75 * m.side_m, m.y_m + 0.75 * m.side_m] for m in board.markers])
        (xa, ya), (xb, yb) = lo.min(axis=0), hi.max(axis=0)
        return float(xa), float(xb), float(ya), float(yb)
    raise InputError(f"board {board.spec} cannot be drawn")


def render_board(
    board: Board | str, px_per_m: float = 4000.0, supersample: int = 3
) -> tuple[NDArray[np.uint8], Array]:
    """An image of the printed board (white margin included), as seen from its printed side.

    Returns
    -------
    image:
        8-bit grey image, black 0 and white 255, anti-aliased by ``supersample`` squared samples
        per pixel.
    H_px_target:
        3x3 homography from target-plane points ``(x, y, 1)`` (metres) to pixel coordinates
        (OpenCV's convention: integer coordinates at pixel centres).
    """
    board = parse_board(board)
    x0, x1, y0, y1 = _extent(board)
    w, h = math.ceil((x1 - x0) * px_per_m), math.ceil((y1 - y0) * px_per_m)
    if isinstance(board, (AprilGrid, MarkerBoard)):  # page y is up: image rows go down from y1
        H = np.array([[px_per_m, 0, -x0 * px_per_m - 0.5], [0, -px_per_m, y1 * px_per_m - 0.5]])
    else:
        H = np.array([[px_per_m, 0, -x0 * px_per_m - 0.5], [0, px_per_m, -y0 * px_per_m - 0.5]])
    H_px_target = np.vstack([H, [0.0, 0.0, 1.0]])
    return _render(board, H_px_target, (w, h), supersample, background=255), H_px_target


def render_view(
    board: Board | str,
    K: npt.ArrayLike,
    T_cam_target: npt.ArrayLike,
    image_size: tuple[int, int],
    supersample: int = 3,
    background: int = 128,
) -> NDArray[np.uint8]:
    """A synthetic pinhole view (no distortion) of the board at pose ``T_cam_target``.

    A pixel ``u ~ K (R p + t)`` sees the target-plane point ``p = (x, y, 0)``, so the view is the
    homography ``H = K [r1 r2 t]``; points behind the camera show the ``background`` grey.
    Ground-truth corners are ``cv2.projectPoints(board.object_points, ...)`` with zero distortion.
    """
    board = parse_board(board)
    T = np.asarray(T_cam_target, dtype=np.float64)
    H = np.asarray(K, dtype=np.float64) @ T[:3, [0, 1, 3]]
    return _render(board, H, image_size, supersample, background)


def _render(
    board: Board, H_px_target: Array, image_size: tuple[int, int], supersample: int, background: int
) -> NDArray[np.uint8]:
    w, h = image_size
    Hinv = np.linalg.inv(H_px_target)
    x0, x1, y0, y1 = _extent(board)
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    ou, ov = (a.ravel() for a in np.meshgrid(offsets, offsets))
    image = np.full((h, w), background, dtype=np.uint8)
    (c0, c1), (r0_, r1_) = _footprint(H_px_target, (x0, x1, y0, y1), (w, h))
    width = c1 - c0
    rows_per_chunk = max(1, 2_000_000 // (max(width, 1) * supersample**2))
    for r0 in range(r0_, r1_, rows_per_chunk):
        v, u = np.mgrid[r0 : min(r1_, r0 + rows_per_chunk), c0:c1].astype(np.float64)
        su = (u[..., None] + ou).ravel()
        sv = (v[..., None] + ov).ravel()
        q = Hinv @ np.stack([su, sv, np.ones_like(su)])
        front = q[2] > 0  # q = (x, y, 1) / depth: the ray meets the plane ahead
        with np.errstate(divide="ignore", invalid="ignore"):
            x, y = q[0] / q[2], q[1] / q[2]
        on_board = front & (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        value = np.full(su.shape, float(background))
        value[on_board] = np.where(_black(board, x[on_board], y[on_board]), 0.0, 255.0)
        block = value.reshape(*u.shape, supersample**2).mean(axis=-1)
        image[r0 : r0 + len(u), c0:c1] = np.rint(block).astype(np.uint8)
    return image


def _footprint(
    H_px_target: Array, extent: tuple[float, float, float, float], size: tuple[int, int]
) -> tuple[tuple[int, int], tuple[int, int]]:
    """Column and row ranges ``[start, stop)`` of the pixels the printed area can touch: the
    bounding box of its projected corners (one pixel more each way) when all four are in front
    of the camera (the image of a plane's convex quadrilateral is their hull), else the image."""
    w, h = size
    x0, x1, y0, y1 = extent
    q = H_px_target @ np.array([[x0, x1, x1, x0], [y0, y0, y1, y1], [1.0, 1.0, 1.0, 1.0]])
    if not np.all(q[2] > 0):
        return (0, w), (0, h)
    u, v = q[0] / q[2], q[1] / q[2]
    c0, c1 = max(0, math.floor(u.min()) - 1), min(w, math.ceil(u.max()) + 2)
    r0, r1 = max(0, math.floor(v.min()) - 1), min(h, math.ceil(v.max()) + 2)
    return (c0, max(c0, c1)), (r0, max(r0, r1))
