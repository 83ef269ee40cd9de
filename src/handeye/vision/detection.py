"""Board corners in images: detection, in parallel, with an on-disk cache.

Detectors (chosen by accuracy and speed measured on the real ``kuka_2`` images, 28 views of a
17x24 chessboard at 1920x1200; calibration RMS is the accuracy figure, lower is better):

- chessboard: ``cv2.findChessboardCornersSB`` (the sector-based detector) without
  ``CALIB_CB_ACCURACY``, retried with ``CALIB_CB_EXHAUSTIVE`` when the board is not found. It gave
  an intrinsic RMS of 0.082 px at 0.32 s per image; with ``CALIB_CB_ACCURACY`` 0.074 px at 1.8 s
  per image; ``findChessboardCorners`` + ``cornerSubPix`` (best window) 0.148 px at 0.03 s.
  The corner ordering is then made canonical (see :mod:`handeye.vision.boards`): printed side
  facing the camera, origin next to a black corner square, and for a symmetric board the
  ordering whose x axis points most to the right in the image.
- charuco: ``cv2.aruco.CharucoDetector.detectBoard`` (markers, then interpolated and
  sub-pixel-refined chessboard corners).
- aprilgrid: ``cv2.aruco.ArucoDetector`` with the AprilTag dictionary and Kalibr's 2-bit
  border, then ``cornerSubPix`` on each tag corner, which Kalibr's black corner squares make an
  X-junction, with a half-window of 0.8 x the smaller of the tag border and the gap in pixels
  (corners that move further are dropped). On synthetic views (tags of 25-70 px) this gives
  0.033 px RMS; a 0.4 x window 1.0 px, and OpenCV's own refinements 2-3 px
  (``CORNER_REFINE_APRILTAG`` 0.7 px, and it lost most tags).
- marker (single markers, :class:`~handeye.vision.boards.MarkerBoard`): ``cv2.aruco.ArucoDetector``
  per dictionary (1-bit border), the markers of the plate kept (an id seen twice is dropped), and
  each corner refined by :func:`refine_marker_corners`: the four edges of the black border located
  to sub-pixel precision and intersected. A marker's corner is an L-junction, where
  ``cornerSubPix`` (``CORNER_REFINE_SUBPIX``) and ``CORNER_REFINE_APRILTAG`` miss the true corner
  by about half a pixel on rendered views; the edges' intersection does not
  (``benchmarks/boards.py``).

Images run in a thread pool: OpenCV releases the GIL, and its own thread pool is set to one
thread meanwhile (``cv2.setNumThreads``, restored afterwards). Measured on 2 cores for the 28
kuka images (``benchmarks/vision_detection.py``): 11 s in one thread, 5.8 s on two; OpenCV's
internal threads alone gain 10%, and with both the threads oversubscribe the cores and gain
nothing; a fork-based process pool deadlocks once OpenCV has started its threads, and a spawned
one pays the import and was slower than one thread.

Cache: ``CACHE_FILE`` in ``cache_dir``, a JSON object ``{"format": "handeye-detections",
"version": 1, "entries": {KEY: detection}}`` where KEY is ``"<real path>|<size in bytes>|
<mtime in ns>|<board spec>|opencv <version>"``. An entry is reused only when all of these match;
the file is rewritten atomically after new detections.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import tempfile
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.vision.boards import (
    AprilGrid,
    AutoChessboard,
    Board,
    CharucoBoard,
    Chessboard,
    MarkerBoard,
    parse_board,
    require_opencv,
)
from handeye.vision.imagefile import TOO_LARGE, ImageLimits, read_gray

__all__ = [
    "CACHE_FILE",
    "CACHE_VERSION",
    "IMAGE_SUFFIXES",
    "Detection",
    "detect_board",
    "find_chessboard_size",
    "list_images",
    "refine_marker_corners",
    "resolve_board",
]

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]
T = TypeVar("T")
R = TypeVar("R")

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")
CACHE_FILE = "handeye-detections.json"
CACHE_FORMAT = "handeye-detections"
CACHE_VERSION = 1
#: Long side (pixels) of the downscaled image on which ``chessboard:auto`` counts the corners.
AUTO_SIZE_WIDTH = 1000


@dataclass(frozen=True, eq=False)
class Detection:
    """The board corners found in one image.

    Attributes
    ----------
    path:
        The image file.
    board:
        SPEC of the (resolved) board the corners belong to.
    found:
        True when the corners are usable (at least ``board.min_corners`` of them).
    image_points:
        Corner positions (k, 2) in pixels, float64, OpenCV's convention (integer coordinates
        at pixel centres), sorted by id; empty when not found.
    ids:
        Corner ids (k,): the rows of ``board.object_points`` the points match.
    image_size:
        ``(width, height)`` in pixels; None when the image could not be read.
    reason:
        Why nothing usable was found ("" when found), e.g. "board not found",
        "unreadable image: file not found", "too few corners: 5 < 6".
    sharpness:
        Variance of the Laplacian of the image inside the convex hull of the corners (grey
        levels squared; higher is sharper; compare views of one camera); NaN when not found.
    coverage:
        Fraction of the image area inside that hull.
    """

    path: str
    board: str
    found: bool
    image_points: Array = field(default_factory=lambda: np.zeros((0, 2)))
    ids: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    image_size: tuple[int, int] | None = None
    reason: str = ""
    sharpness: float = math.nan
    coverage: float = 0.0

    @property
    def name(self) -> str:
        """The image's file name."""
        return Path(self.path).name

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (NaN as null)."""
        return {
            "path": self.path,
            "board": self.board,
            "found": self.found,
            "image_size": list(self.image_size) if self.image_size else None,
            "image_points": self.image_points.tolist(),
            "ids": self.ids.tolist(),
            "reason": self.reason,
            "sharpness": None if math.isnan(self.sharpness) else self.sharpness,
            "coverage": self.coverage,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], path: str | None = None) -> Detection:
        """Inverse of :meth:`to_dict`; ``path`` overrides the stored path."""
        size = d.get("image_size")
        sharpness = d.get("sharpness")
        return cls(
            path=str(path if path is not None else d["path"]),
            board=str(d["board"]),
            found=bool(d["found"]),
            image_points=np.asarray(d["image_points"], dtype=np.float64).reshape(-1, 2),
            ids=np.asarray(d["ids"], dtype=np.int64).reshape(-1),
            image_size=(int(size[0]), int(size[1])) if size else None,
            reason=str(d.get("reason", "")),
            sharpness=math.nan if sharpness is None else float(sharpness),
            coverage=float(d.get("coverage", 0.0)),
        )


def _natural_key(path: Path) -> list[Any]:
    return [int(s) if s.isdigit() else s.lower() for s in re.split(r"(\d+)", path.name)]


def list_images(images: str | os.PathLike[str] | Sequence[str | os.PathLike[str]]) -> list[Path]:
    """Image paths: a directory's image files (by suffix, in natural order), or the given paths.

    Raises
    ------
    InputError
        For an empty list, a single path that does not exist, or a directory without image
        files. A missing file in a list is no error: its detection says so.
    """
    if isinstance(images, (str, os.PathLike)):
        root = Path(images)
        if not root.exists():
            raise InputError(f"{root}: no such image file or directory")
        if not root.is_dir():
            return [root]
        found = [p for p in root.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()]
        if not found:
            raise InputError(f"{root}: no images ({', '.join(IMAGE_SUFFIXES)}) in this directory")
        return sorted(found, key=_natural_key)
    paths = [Path(p) for p in images]
    if not paths:
        raise InputError("no images given")
    return paths


def detect_board(
    images: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    board: Board | str,
    *,
    workers: int | None = None,
    cache_dir: str | os.PathLike[str] | None = None,
    image_limits: ImageLimits | None = None,
) -> list[Detection]:
    """Detect the board's corners in every image.

    Parameters
    ----------
    images:
        Image files, or a directory of them (see :func:`list_images`).
    board:
        A :class:`~handeye.vision.boards.Board` or SPEC; ``chessboard:auto:SQUARE_M`` is first
        resolved from the images (:func:`resolve_board`).
    workers:
        Threads; None for one per available CPU, 1 to run in the calling thread (with OpenCV's
        own threading as configured).
    cache_dir:
        Directory of the detection cache (created if needed); None for no cache.
    image_limits:
        The pixel and byte caps of an image (:class:`~handeye.vision.imagefile.ImageLimits`;
        None for the defaults): an image over a cap is not decoded, its Detection says
        "too large (...)" (and is not cached).

    Returns
    -------
    list of Detection
        One per image, in order. An unreadable image or a board not found is a Detection with
        ``found=False`` and a ``reason``, never an exception.
    """
    paths = list_images(images)
    resolved = resolve_board(paths, board, workers=workers, image_limits=image_limits)
    cache = _Cache(Path(cache_dir)) if cache_dir is not None else None
    keys = [_cache_key(p, resolved) for p in paths]
    results: list[Detection | None] = [
        cache.get(k, str(p)) if cache is not None and k is not None else None
        for p, k in zip(paths, keys, strict=True)
    ]
    todo = [i for i, r in enumerate(results) if r is None]
    logger.debug("detect_board: %d images, %d cached", len(paths), len(paths) - len(todo))
    fresh = _map(lambda i: _detect_one(paths[i], resolved, image_limits), todo, workers)
    for i, det in zip(todo, fresh, strict=True):
        results[i] = det
        key = keys[i]
        if cache is not None and key is not None and not det.reason.startswith(TOO_LARGE):
            cache.put(key, det)
    if cache is not None and todo:
        cache.save()
    return [r for r in results if r is not None]


def resolve_board(
    images: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    board: Board | str,
    *,
    workers: int | None = None,
    image_limits: ImageLimits | None = None,
) -> Board:
    """The board itself, or for ``chessboard:auto:SQUARE_M`` the chessboard whose inner corner
    counts :func:`find_chessboard_size` finds in the images."""
    board = parse_board(board)
    if not isinstance(board, AutoChessboard):
        return board
    cols, rows = find_chessboard_size(images, workers=workers, image_limits=image_limits)
    return board.resolve(cols, rows)


def find_chessboard_size(
    images: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    *,
    max_images: int = 8,
    workers: int | None = None,
    image_limits: ImageLimits | None = None,
) -> tuple[int, int]:
    """Inner corner counts ``(cols, rows)``, ``cols <= rows``, of the chessboard in the images.

    On up to ``max_images`` images (evenly spread), each downscaled to a long side of
    ``AUTO_SIZE_WIDTH`` pixels: the black squares are segmented (local-mean threshold, 1 px
    erosion) and fitted with quadrilaterals; two squares whose vertices meet make an inner
    corner, and the sides of the squares join the corners into the grid graph, whose boundary
    walk from a degree-2 corner gives the two counts (their product must equal the number of
    corners). Each estimate must then be confirmed by ``findChessboardCornersSB`` on that image;
    the most frequent confirmed size wins. A board and its transpose are the same board, so the
    smaller count is reported first.

    Raises
    ------
    InputError
        When no image gives a confirmed size.
    """
    paths = list_images(images)
    step = max(1, len(paths) / max_images)
    sample = [paths[int(k * step)] for k in range(min(max_images, len(paths)))]
    sizes = _map(lambda p: _size_from_image(p, image_limits), sample, workers)
    votes = Counter(s for s in sizes if s is not None)
    if not votes:
        raise InputError(
            f"could not find the chessboard's corner counts in {len(sample)} of the images "
            f"(first: {sample[0]}); give them in the spec, chessboard:COLSxROWS:SQUARE_M"
        )
    best = max(votes.items(), key=lambda kv: (kv[1], kv[0][0] * kv[0][1]))[0]
    logger.debug("find_chessboard_size: votes %s -> %s", dict(votes), best)
    return best


# ---------------------------------------------------------------------------------------------
# one image


def _detect_one(path: Path, board: Board, limits: ImageLimits | None) -> Detection:
    gray, reason = read_gray(path, limits)
    if gray is None:
        return Detection(str(path), board.spec, False, reason=reason)
    size = (int(gray.shape[1]), int(gray.shape[0]))
    if isinstance(board, Chessboard):
        points, ids, reason = _detect_chessboard(gray, board)
    elif isinstance(board, CharucoBoard):
        points, ids, reason = _detect_charuco(gray, board)
    elif isinstance(board, AprilGrid):
        points, ids, reason = _detect_aprilgrid(gray, board)
    elif isinstance(board, MarkerBoard):
        points, ids, reason = _detect_markers(gray, board)
    else:
        raise InputError(f"board {board.spec} cannot be detected")
    if reason:
        return Detection(str(path), board.spec, False, image_size=size, reason=reason)
    order = np.argsort(ids, kind="stable")
    points, ids = points[order], ids[order]
    sharpness, coverage = _quality(gray, points)
    return Detection(str(path), board.spec, True, points, ids, size, "", sharpness, coverage)


_NONE: tuple[Array, NDArray[np.int64]] = (np.zeros((0, 2)), np.zeros(0, dtype=np.int64))


def _detect_chessboard(
    gray: NDArray[np.uint8], board: Chessboard
) -> tuple[Array, NDArray[np.int64], str]:
    cv2 = require_opencv()
    pattern = (board.cols, board.rows)
    ok, corners = cv2.findChessboardCornersSB(gray, pattern, flags=0)
    if not ok:
        ok, corners = cv2.findChessboardCornersSB(gray, pattern, flags=cv2.CALIB_CB_EXHAUSTIVE)
    if not ok:
        return (*_NONE, "board not found")
    grid = np.asarray(corners, dtype=np.float64).reshape(board.rows, board.cols, 2)
    order = canonical_chessboard_order(gray, grid)
    return grid.reshape(-1, 2)[order], board.ids, ""


def canonical_chessboard_order(gray: NDArray[np.uint8], grid: Array) -> NDArray[np.int64]:
    """Indices into ``grid.reshape(-1, 2)`` of the corners in canonical id order.

    ``grid`` (ROWS, COLS, 2) holds the corners in a detector's row-major order, which may start
    at any of the four board corners and run either way. Of the re-orderings with the same
    shape, keep those that face the camera (the grid's x-then-y turns clockwise in the image,
    so the target z axis points away from the camera), prefer those whose origin lies next to a
    black corner square (the interior squares with even ``row + col`` are the darker ones), and
    of those take the one whose x axis points most to the right in the image.
    """
    rows, cols = grid.shape[:2]
    index = np.arange(rows * cols).reshape(rows, cols)
    if _turn(grid, index) < 0:
        index = index[::-1]
    candidates = [index, index[::-1, ::-1]]
    if rows == cols:
        candidates += [np.rot90(index, 1), np.rot90(index, 3)]
    flat = grid.reshape(-1, 2)
    scores = []
    for cand in candidates:
        p = flat[cand]
        x_dir = p[0, -1] - p[0, 0]
        rightward = x_dir[0] / (np.linalg.norm(x_dir) + 1e-12)
        scores.append((_even_squares_darker(gray, p), rightward))
    best = max(range(len(candidates)), key=lambda k: scores[k])
    return candidates[best].ravel().astype(np.int64)


def _turn(grid: Array, index: NDArray[np.int64]) -> float:
    """z of (x extent) cross (y extent) of the ordering; > 0 when it faces the camera."""
    p = grid.reshape(-1, 2)[index]
    ex, ey = p[0, -1] - p[0, 0], p[-1, 0] - p[0, 0]
    return float(ex[0] * ey[1] - ex[1] * ey[0])


def _even_squares_darker(gray: NDArray[np.uint8], grid: Array) -> bool:
    """Whether the interior squares with even ``row + col`` of ``grid`` (rows, cols, 2) are the
    darker ones, i.e. the square diagonally outside ``grid[0, 0]`` is black."""
    cv2 = require_opencv()
    a, b, c, d = grid[:-1, :-1], grid[:-1, 1:], grid[1:, 1:], grid[1:, :-1]
    centre = 0.25 * (a + b + c + d)
    samples = np.stack([centre, *(0.5 * (centre + q) for q in (a, b, c, d))])  # (5, r, c, 2)
    maps = samples.reshape(-1, 1, 2).astype(np.float32)
    values = cv2.remap(gray, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR)
    values = values.reshape(samples.shape[:3]).astype(np.float64).mean(axis=0)
    r, cc = np.indices(values.shape)
    even = (r + cc) % 2 == 0
    return bool(values[even].mean() < values[~even].mean())


def _detect_charuco(
    gray: NDArray[np.uint8], board: CharucoBoard
) -> tuple[Array, NDArray[np.int64], str]:
    cv2 = require_opencv()
    cv_board = board.cv_board()
    corners, ids, _, marker_ids = cv2.aruco.CharucoDetector(cv_board).detectBoard(gray)
    if marker_ids is None or len(marker_ids) == 0:
        return (*_NONE, "board not found")
    k = 0 if ids is None else len(ids)
    if k < board.min_corners:
        return (*_NONE, f"too few corners: {k} < {board.min_corners}")
    if cv_board.checkCharucoCornersCollinear(ids):
        return (*_NONE, "corners collinear")
    points = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    return points, np.asarray(ids, dtype=np.int64).reshape(-1), ""


#: ArUco corner k (top-left, top-right, bottom-right, bottom-left of OpenCV's marker image) is
#: Kalibr's tag corner ARUCO_TO_KALIBR[k] (lower-left, lower-right, upper-right, upper-left of the
#: page): Kalibr prints each tag as OpenCV's marker image turned by 180 degrees.
ARUCO_TO_KALIBR = np.array([1, 0, 3, 2])


def _detect_aprilgrid(
    gray: NDArray[np.uint8], board: AprilGrid
) -> tuple[Array, NDArray[np.int64], str]:
    cv2 = require_opencv()
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, board.dictionary))
    params = cv2.aruco.DetectorParameters()
    params.markerBorderBits = board.border_bits
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
    corners, marker_ids, _ = cv2.aruco.ArucoDetector(dictionary, params).detectMarkers(gray)
    if marker_ids is None or len(marker_ids) == 0:
        return (*_NONE, "board not found")
    tags = np.asarray(marker_ids, dtype=np.int64).reshape(-1)
    quads = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    counts = Counter(tags.tolist())
    keep = np.array([t < board.cols * board.rows and counts[t] == 1 for t in tags], dtype=bool)
    tags, quads = tags[keep], quads[keep]
    if len(tags) == 0:
        return (*_NONE, "board not found")
    cells = dictionary.markerSize + 2 * board.border_bits
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)
    points, ids = [], []
    for tag, quad in zip(tags, quads, strict=True):
        side = float(np.mean(np.linalg.norm(quad - np.roll(quad, 1, axis=0), axis=1)))
        feature = side * min(board.border_bits / cells, board.spacing_ratio)
        half = max(2, round(0.8 * feature))
        refined = cv2.cornerSubPix(
            gray, quad.astype(np.float32).reshape(-1, 1, 2), (half, half), (-1, -1), criteria
        ).reshape(4, 2)
        moved = np.linalg.norm(refined - quad, axis=1) <= half
        points.append(refined[moved])
        ids.append(board.tag_corner_ids([tag])[0][ARUCO_TO_KALIBR][moved])
    k = sum(len(i) for i in ids)
    if k < board.min_corners:
        return (*_NONE, f"too few corners: {k} < {board.min_corners}")
    return np.concatenate(points).astype(np.float64), np.concatenate(ids), ""


def _detect_markers(
    gray: NDArray[np.uint8], board: MarkerBoard
) -> tuple[Array, NDArray[np.int64], str]:
    cv2 = require_opencv()
    points, ids = [], []
    for name in dict.fromkeys(m.dictionary for m in board.markers):
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
        corners, marker_ids, _ = cv2.aruco.ArucoDetector(dictionary, params).detectMarkers(gray)
        if marker_ids is None or len(marker_ids) == 0:
            continue
        tags = np.asarray(marker_ids, dtype=np.int64).reshape(-1)
        quads = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
        corner_ids = board.marker_corner_ids(name, tags)
        counts = Counter(tags.tolist())
        cells = dictionary.markerSize + 2
        for tag, quad, cid in zip(tags, quads, corner_ids, strict=True):
            if cid[0] < 0 or counts[int(tag)] > 1:
                continue
            refined = refine_marker_corners(gray, quad, cells)
            if refined is not None:
                points.append(refined)
                ids.append(cid)
    if not ids:
        return (*_NONE, "marker not found")
    return np.concatenate(points), np.concatenate(ids), ""


def refine_marker_corners(
    gray: NDArray[np.uint8], quad: Array, cells: int, *, passes: int = 2
) -> Array | None:
    r"""The corners (4, 2) of a marker's black border, refined from its four edges.

    Each edge between two corners ``quad`` (4, 2) is sampled along its middle 70%, one sample a
    pixel; at each sample the grey profile across the edge is read (bilinear, quarter-pixel
    steps, out to ``EDGE_REACH`` x the border width ``b = side / cells`` on both sides, at least
    2 px) and the edge is placed at the centroid of the profile's positive gradient (dark inside,
    light outside), the step's position for any symmetric blur. A line is fitted to these points
    (total least squares, refitted without the points beyond three median deviations), and each
    corner is the intersection of its two edges' lines. ``passes`` repeats this from the refined
    corners, so that the profiles are centred on the edge. None when an edge has too few points
    or a corner moves by more than ``max(2, b)`` pixels (no marker edge there).
    """
    quad = np.asarray(quad, dtype=np.float64).reshape(4, 2)
    start = quad
    for _ in range(passes):
        border = float(np.linalg.norm(np.roll(quad, -1, axis=0) - quad, axis=1).mean()) / cells
        found = [
            _edge_line(gray, quad[k], quad[(k + 1) % 4], quad.mean(axis=0), border)
            for k in range(4)
        ]
        lines = [line for line in found if line is not None]
        if len(lines) < 4:
            return None
        quad = np.array([_intersect(lines[k - 1], lines[k]) for k in range(4)])
        if not np.all(np.isfinite(quad)) or np.abs(quad - start).max() > max(2.0, border):
            return None
    return quad


#: Reach of the edge profiles of :func:`refine_marker_corners`, in border widths.
EDGE_REACH = 0.75


def _edge_line(
    gray: NDArray[np.uint8], a: Array, b: Array, centre: Array, border: float
) -> tuple[Array, Array] | None:
    """The ``(point, direction)`` line of the dark-to-light edge near the segment ``a``-``b``."""
    cv2 = require_opencv()
    length = float(np.linalg.norm(b - a))
    d = (b - a) / length
    n = np.array([d[1], -d[0]])
    if np.dot(centre - a, n) > 0:
        n = -n  # n points out of the marker
    reach = max(2.0, EDGE_REACH * border)
    steps = np.arange(-reach, reach + 1e-9, 0.25)
    t = np.linspace(0.15, 0.85, max(6, round(0.7 * length)))
    base = a + t[:, None] * (b - a)
    grid = (base[:, None, :] + steps[None, :, None] * n).astype(np.float32)  # (k, s, 2)
    profile = cv2.remap(gray, grid[..., 0], grid[..., 1], cv2.INTER_LINEAR).astype(np.float64)
    grad = np.clip(np.diff(profile, axis=1), 0.0, None)
    weight = grad.sum(axis=1)
    ok = weight > 1e-9
    if np.count_nonzero(ok) < 4:
        return None
    offset = (grad[ok] @ (0.5 * (steps[1:] + steps[:-1]))) / weight[ok]
    return _fit_line(base[ok] + offset[:, None] * n)


def _fit_line(points: Array) -> tuple[Array, Array]:
    """``(point, direction)`` of the total-least-squares line, refitted without outliers."""
    keep = np.ones(len(points), dtype=bool)
    for _ in range(2):
        mean = points[keep].mean(axis=0)
        _, _, vt = np.linalg.svd(points[keep] - mean)
        normal = vt[1]
        r = (points - mean) @ normal
        mad = float(np.median(np.abs(r[keep] - np.median(r[keep]))))
        keep = np.abs(r) <= max(3.0 * 1.4826 * mad, 0.05)
        if np.count_nonzero(keep) < 3:
            break
    return mean, vt[0]


def _intersect(first: tuple[Array, Array], second: tuple[Array, Array]) -> Array:
    """The point where two ``(point, direction)`` lines cross (NaN when parallel)."""
    (p, u), (q, v) = first, second
    A = np.column_stack([u, -v])
    if abs(np.linalg.det(A)) < 1e-9:
        return np.full(2, np.nan)
    s = np.linalg.solve(A, q - p)
    return np.asarray(p + s[0] * u, dtype=np.float64)


def _quality(gray: NDArray[np.uint8], points: Array) -> tuple[float, float]:
    """Laplacian variance inside the corners' convex hull, and the hull's share of the image."""
    cv2 = require_opencv()
    hull = cv2.convexHull(points.astype(np.float32)).reshape(-1, 2)
    x0, y0 = np.floor(hull.min(axis=0)).astype(int)
    x1, y1 = np.ceil(hull.max(axis=0)).astype(int) + 1
    x0, y0 = max(x0, 0), max(y0, 0)
    roi = gray[y0:y1, x0:x1]
    mask = np.zeros(roi.shape, dtype=np.uint8)
    cv2.fillConvexPoly(mask, np.rint(hull - [x0, y0]).astype(np.int32), 1)
    lap = cv2.Laplacian(roi, cv2.CV_64F)[mask.astype(bool)]
    sharpness = float(lap.var()) if lap.size else math.nan
    return sharpness, float(cv2.contourArea(hull)) / float(gray.size)


# ---------------------------------------------------------------------------------------------
# chessboard:auto


def _size_from_image(path: Path, limits: ImageLimits | None) -> tuple[int, int] | None:
    cv2 = require_opencv()
    gray, _ = read_gray(path, limits)
    if gray is None:
        return None
    scale = min(1.0, AUTO_SIZE_WIDTH / max(gray.shape))
    small = (
        gray
        if scale == 1.0
        else cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    )
    counts = _grid_counts(small)
    if counts is None:
        return None
    ok = cv2.findChessboardCornersSB(small, counts, flags=0)[0]
    return counts if ok else None


def _grid_counts(gray: NDArray[np.uint8]) -> tuple[int, int] | None:
    """Inner corner counts (smaller first) of the chessboard grid graph, or None."""
    cv2 = require_opencv()
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    block = max(3, (min(gray.shape) // 4) | 1)
    mean = cv2.blur(gray, (block, block)).astype(np.int16)
    mask = (gray.astype(np.int16) < mean - 10).astype(np.uint8)
    mask = cv2.erode(mask, np.ones((3, 3), np.uint8))
    contours, _ = cv2.findContours(mask, cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)
    quads, areas = [], []
    for c in contours:
        area = cv2.contourArea(c)
        if area < 9:
            continue
        poly = cv2.approxPolyDP(c, 0.1 * cv2.arcLength(c, True), True)
        if len(poly) == 4 and cv2.isContourConvex(poly):
            quads.append(poly.reshape(4, 2).astype(np.float64))
            areas.append(area)
    if len(quads) < 4:
        return None
    median = float(np.median(areas))
    quads = [q for q, a in zip(quads, areas, strict=True) if median / 3 < a < 3 * median]
    vertices = np.concatenate(quads)
    dist, nearest = cKDTree(vertices).query(vertices, k=2)
    dist, nearest = dist[:, 1], nearest[:, 1]
    # two squares meet at an inner corner: mutual nearest vertices, closer than half a side
    meets = (nearest[nearest] == np.arange(len(vertices))) & (dist < 0.5 * (math.sqrt(median) + 2))
    node = np.full(len(vertices), -1)
    first = np.flatnonzero(meets & (np.arange(len(vertices)) < nearest))
    node[first] = np.arange(len(first))
    node[nearest[first]] = np.arange(len(first))
    a = node.reshape(-1, 4)
    b = np.roll(a, -1, axis=1)
    side = (a >= 0) & (b >= 0)  # a side of a black square joins two inner corners
    edges = np.stack([a[side], b[side]], axis=-1)
    n = len(first)
    if n < 9 or len(edges) == 0:
        return None
    adj = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n)).tocsr()
    adj = ((adj + adj.T) > 0).astype(np.int8).tocsr()
    _, label = connected_components(adj, directed=False)
    keep = np.flatnonzero(label == np.argmax(np.bincount(label)))
    adj = adj[keep][:, keep]
    while True:  # a grid has no dangling corners: prune stray attachments
        deg = np.asarray(adj.sum(axis=1)).ravel()
        if deg.min() > 1 or len(deg) < 9:
            break
        live = np.flatnonzero(deg > 1)
        adj = adj[live][:, live]
    neighbours = np.split(adj.indices, adj.indptr[1:-1])
    deg = np.array([len(nb) for nb in neighbours])
    if np.count_nonzero(deg == 2) != 4 or deg.max() > 4:
        return None
    start = int(np.flatnonzero(deg == 2)[0])
    lengths = []
    for nb in neighbours[start]:
        prev, cur, length = start, int(nb), 2
        while deg[cur] != 2:
            step = [int(x) for x in neighbours[cur] if x != prev and deg[x] <= 3]
            if len(step) != 1 or length > len(deg):
                return None
            prev, cur, length = cur, step[0], length + 1
        lengths.append(length)
    cols, rows = sorted(lengths)
    if cols * rows != len(deg) or cols < 3:
        return None
    return cols, rows


# ---------------------------------------------------------------------------------------------
# parallel map and cache


def _default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _map(fn: Callable[[T], R], items: Iterable[T], workers: int | None) -> list[R]:
    """``[fn(x) for x in items]`` on a thread pool, with OpenCV's own threads off meanwhile."""
    items = list(items)
    n = _default_workers() if workers is None else int(workers)
    if n < 1:
        raise InputError(f"workers must be at least 1, got {workers}")
    n = min(n, len(items))
    if n <= 1:
        return [fn(x) for x in items]
    cv2 = require_opencv()
    previous = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        with ThreadPoolExecutor(max_workers=n) as pool:
            return list(pool.map(fn, items))
    finally:
        cv2.setNumThreads(previous)


def _cache_key(path: Path, board: Board) -> str | None:
    cv2 = require_opencv()
    try:
        st = path.stat()
    except OSError:
        return None
    identity = f"{os.path.realpath(path)}|{st.st_size}|{st.st_mtime_ns}"
    return f"{identity}|{board.spec}|opencv {cv2.__version__}"


class _Cache:
    """The detection cache file of one directory (format in the module docstring)."""

    def __init__(self, directory: Path) -> None:
        self.path = directory / CACHE_FILE
        self.entries: dict[str, dict[str, Any]] = {}
        if not self.path.is_file():
            return
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            logger.warning("ignoring unreadable detection cache %s: %s", self.path, exc)
            return
        if (
            not isinstance(data, dict)
            or data.get("format") != CACHE_FORMAT
            or data.get("version") != CACHE_VERSION
            or not isinstance(data.get("entries"), dict)
        ):
            logger.warning(
                "ignoring detection cache %s: not %s version %d",
                self.path,
                CACHE_FORMAT,
                CACHE_VERSION,
            )
            return
        self.entries = data["entries"]

    def get(self, key: str, path: str) -> Detection | None:
        entry = self.entries.get(key)
        if entry is None:
            return None
        try:
            return Detection.from_dict(entry, path=path)
        except (KeyError, TypeError, ValueError):
            return None

    def put(self, key: str, detection: Detection) -> None:
        entry = detection.to_dict()
        entry.pop("path")  # the key holds the file's identity
        self.entries[key] = entry

    def save(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps(
            {"format": CACHE_FORMAT, "version": CACHE_VERSION, "entries": self.entries}
        )
        fd, tmp = tempfile.mkstemp(prefix=".detections-", suffix=".tmp", dir=self.path.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
            os.replace(tmp, self.path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
