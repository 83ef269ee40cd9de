r"""Rendered synthetic image sets: a calibration board seen along a simulated robot trajectory.

:func:`render_image_set` draws a trajectory with :func:`handeye.sim.simulate` (either setup), keeps
the stations from which the whole board is in view, renders the board into each image through a
camera with known intrinsics and lens distortion, degrades the images (lighting, blur, noise), and
writes the PNG files, the measured robot poses and the truth into a folder. Seeded: the same seed
gives the same files.

The board frame. :mod:`handeye.sim.trajectories` places the camera on a cap above the target's
origin, looking down its z axis, with its x axis roughly against the target's. The board's frame
(:mod:`handeye.vision.boards`) has z *into* the printed side and its origin at a corner, so the
board sits at ``S = T_target_board``, a half turn about y through the centre ``c`` of the
corners, ``S = (Ry(pi), -Ry(pi) c)``: the board's x axis then points to the right in most images
(as the detector orders a symmetric chessboard), z away from the camera. Single markers
(:class:`~handeye.vision.boards.MarkerBoard`) have z out of the printed side (OpenCV's marker
frame): a half turn about z, ``S = (Rz(pi), -Rz(pi) c)``, x right and z towards the camera.
The truth written is that of the board frame: eye-in-hand ``Y = T_base_target S``, eye-to-hand
``X = T_gripper_target S``, and ``T_cam_board = T_cam_target S``.

A distorted view. A pixel ``u`` of the distorted image sees the ray of its undistorted position
``u' = K undistort(u)`` (OpenCV's iterative inverse of the distortion model). The board is rendered
without distortion (:func:`handeye.vision.boards.render_view`, anti-aliased) on a canvas large
enough to hold every ``u'``, and resampled at the ``u'`` (bilinear). The true corners are
``cv2.projectPoints`` of the board's corners with the distortion.

A fisheye view (``intrinsics.model == "equidistant"``). Each pixel's ray is its inverse of the
equidistant model (:func:`~handeye.geometry.camera.equidistant_rays`); a virtual pinhole camera
at the same centre, turned to look at the board's centre, renders the board without distortion
at a focal length that resolves it at least as finely as the fisheye does there
(``f_v = f_x max(d theta_d/d theta, theta_d / sin theta)`` over the board), and the fisheye image
samples that rendering where its rays meet the virtual image plane (bilinear). Rays up to 180
degrees from the axis and beyond are fine (lenses of 190 degrees). With ``off_axis_deg``,
:func:`render_image_set` turns each view about the camera's centre so that the board's centre is
at an angle drawn in that range from the optical axis (the board near the image edge), moving the
robot poses to match (X and Y unchanged).

Degradations, in order: lighting ``I <- o + g (1 - a r) I`` (gain ``g``, offset ``o`` and a
linear fall-off ``a`` along a random direction, ``r`` in [0, 1] across the image, drawn per
image), a Gaussian blur (the lens's point-spread function), additive Gaussian sensor noise, and
8-bit quantisation.
"""

from __future__ import annotations

import functools
import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.geometry import matrix_from_rotvec, transform_from, transform_inverse
from handeye.geometry.camera import EQUIDISTANT, equidistant_rays, project
from handeye.geometry.se3 import RandomLike, _rng
from handeye.sim.trajectories import Noise, SimulatedData, simulate
from handeye.vision.boards import (
    AprilGrid,
    Board,
    CharucoBoard,
    Chessboard,
    MarkerBoard,
    parse_board,
    render_view,
    require_opencv,
)
from handeye.vision.intrinsics import Intrinsics

__all__ = [
    "CAMERA",
    "ImageNoise",
    "RenderedSet",
    "board_frame",
    "fisheye_camera",
    "render_camera_view",
    "render_image_set",
]

Array = NDArray[np.float64]

#: The default camera: 1024x768 pixels, a 60-degree horizontal field of view and the moderate
#: barrel distortion of an industrial C-mount lens (about 6% at the image corners).
CAMERA = Intrinsics(
    K=np.array([[880.0, 0.0, 515.3], [0.0, 880.0, 381.7], [0.0, 0.0, 1.0]]),
    dist=np.array([-0.21, 0.09, 4e-4, -3e-4, -0.015]),
    image_size=(1024, 768),
)


#: The equidistant coefficients of :func:`fisheye_camera` (a mild lens, monotonic beyond 100 deg).
FISHEYE_DIST = (0.03, -0.01, 0.002, -0.0003)


def fisheye_camera(
    fov_deg: float = 180.0,
    image_size: tuple[int, int] = (1024, 768),
    dist: tuple[float, float, float, float] = FISHEYE_DIST,
) -> Intrinsics:
    """An equidistant camera of horizontal field of view ``fov_deg`` across the image width:
    ``f_x theta_d(fov/2) = w/2``, square pixels, the principal point a little off centre."""
    w, h = image_size
    th = math.radians(fov_deg) / 2.0
    k1, k2, k3, k4 = dist
    td = th * (1 + k1 * th**2 + k2 * th**4 + k3 * th**6 + k4 * th**8)
    f = (w / 2.0) / td
    K = np.array([[f, 0.0, (w - 1) / 2.0 + 3.3], [0.0, f, (h - 1) / 2.0 - 2.1], [0.0, 0.0, 1.0]])
    return Intrinsics(K, np.array(dist, dtype=np.float64), (w, h), EQUIDISTANT)


@dataclass(frozen=True)
class ImageNoise:
    """Image degradations (module docstring); ranges are sampled uniformly per image.

    Attributes
    ----------
    blur_px:
        Standard deviation of the Gaussian point-spread function, pixels (0 for none).
    noise_grey:
        Standard deviation of the additive sensor noise, grey levels of 255.
    gain, offset:
        Ranges of the contrast gain and of the brightness offset (grey levels).
    falloff:
        Largest fractional illumination fall-off across the image.
    """

    blur_px: float = 0.8
    noise_grey: float = 2.0
    gain: tuple[float, float] = (0.6, 1.0)
    offset: tuple[float, float] = (-10.0, 25.0)
    falloff: float = 0.3

    @classmethod
    def none(cls) -> ImageNoise:
        """A clean, evenly lit, sharp image (only anti-aliasing and 8-bit quantisation)."""
        return cls(0.0, 0.0, (1.0, 1.0), (0.0, 0.0), 0.0)


@dataclass(frozen=True, eq=False)
class RenderedSet:
    """A rendered image set and its truth (see the module docstring for the board frame).

    Attributes
    ----------
    folder:
        Where the files are: ``image_NNN.png``, ``robot.<ext>``, ``intrinsics.json``,
        ``truth.json``.
    image_paths, robot_path:
        The image files (in robot-pose order) and the robot pose file.
    setup, board:
        The setup and the board's SPEC.
    X, Y:
        The true hand-eye and robot-world transforms of the board frame.
    intrinsics:
        The true camera.
    T_base_gripper, true_T_base_gripper:
        (n, 4, 4) robot poses as written (with the robot noise) and true.
    T_cam_target:
        (n, 4, 4) true board poses in the camera.
    corners:
        (n, k, 2) true pixel positions of the board's corners (``board.object_points`` order).
    robot_noise, image_noise:
        The settings used.
    """

    folder: Path
    image_paths: list[Path]
    robot_path: Path
    setup: str
    board: str
    X: Array
    Y: Array
    intrinsics: Intrinsics
    T_base_gripper: Array
    true_T_base_gripper: Array
    T_cam_target: Array
    corners: Array
    robot_noise: Noise
    image_noise: ImageNoise = field(default_factory=ImageNoise)


def board_frame(board: Board | str) -> Array:
    """``S = T_target_board``: the board's frame in the simulator's target frame (module
    docstring)."""
    board = parse_board(board)
    c = board.object_points.mean(axis=0)
    axis = [0.0, 0.0, np.pi] if isinstance(board, MarkerBoard) else [0.0, np.pi, 0.0]
    R = matrix_from_rotvec(np.array(axis))
    return transform_from(R, -R @ c)


@functools.lru_cache(maxsize=4)
def _undistorted_positions(
    K: tuple[float, ...], dist: tuple[float, ...], size: tuple[int, int]
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Undistorted pixel positions ``u' = K undistort(u)`` (h, w) of every pixel centre."""
    cv2 = require_opencv()
    w, h = size
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    pts = np.stack([u.ravel(), v.ravel()], axis=-1).reshape(-1, 1, 2)
    Km = np.array(K).reshape(3, 3)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    und = cv2.undistortPoints(pts, Km, np.array(dist), R=None, P=Km, criteria=criteria)
    und = und.reshape(h, w, 2)
    return und[..., 0].astype(np.float32), und[..., 1].astype(np.float32)


@functools.lru_cache(maxsize=4)
def _fisheye_rays(K: tuple[float, ...], dist: tuple[float, ...], size: tuple[int, int]) -> Array:
    """Unit rays (h, w, 3) of every pixel centre of an equidistant camera."""
    w, h = size
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    rays = equidistant_rays(np.stack([u.ravel(), v.ravel()], -1), np.reshape(K, (3, 3)), dist)
    return rays.reshape(h, w, 3)


def _looking_at(d: Array) -> Array:
    """A rotation ``R_v_cam`` whose z axis (third row) is the unit direction ``d``."""
    hint = np.array([0.0, 1.0, 0.0]) if abs(d[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(hint, d)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(d, x), d])


def _fisheye_view(
    board: Board, intrinsics: Intrinsics, T_cam_target: Array, supersample: int, background: int
) -> NDArray[np.float32]:
    """The board through the equidistant camera (module docstring), float32 grey levels."""
    cv2 = require_opencv()
    K, dist = intrinsics.K, intrinsics.dist
    pts = np.concatenate([board.object_points, _outline(board)])
    p = pts @ T_cam_target[:3, :3].T + T_cam_target[:3, 3]
    R = _looking_at(p.mean(axis=0) / np.linalg.norm(p.mean(axis=0)))
    pv = p @ R.T
    if np.any(pv[:, 2] <= 1e-6):
        raise InputError("the board spans more than a half space around the camera: not rendered")
    th = np.arctan2(np.hypot(p[:, 0], p[:, 1]), p[:, 2])
    t2 = th * th
    k1, k2, k3, k4 = dist
    td = th * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
    dtd = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
    ratio = np.where(th > 1e-6, td / np.maximum(np.sin(th), 1e-12), 1.0)
    f_v = float(max(K[0, 0], K[1, 1]) * np.max(np.maximum(dtd, ratio)))
    xy = pv[:, :2] / pv[:, 2:]
    lo, hi = xy.min(axis=0) * f_v - 4, xy.max(axis=0) * f_v + 4
    Kv = np.array([[f_v, 0.0, -lo[0]], [0.0, f_v, -lo[1]], [0.0, 0.0, 1.0]])
    size = (math.ceil(hi[0] - lo[0]) + 1, math.ceil(hi[1] - lo[1]) + 1)
    Tv = T_cam_target.copy()
    Tv[:3, :] = R @ T_cam_target[:3, :]
    canvas = render_view(board, Kv, Tv, size, supersample, background).astype(np.float32)
    rays = _fisheye_rays(tuple(K.ravel()), tuple(dist), intrinsics.image_size) @ R.T
    ahead = rays[..., 2] > 1e-6
    z = np.where(ahead, rays[..., 2], 1.0)
    mx = np.where(ahead, f_v * rays[..., 0] / z + Kv[0, 2], -10.0).astype(np.float32)
    my = np.where(ahead, f_v * rays[..., 1] / z + Kv[1, 2], -10.0).astype(np.float32)
    return cv2.remap(
        canvas, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=background
    )


def _distorted_view(
    board: Board, intrinsics: Intrinsics, T_cam_target: Array, supersample: int, background: int
) -> NDArray[np.float32]:
    """The board seen through the distorted camera, grey levels 0..255 as float32."""
    cv2 = require_opencv()
    K = intrinsics.K
    if intrinsics.model == EQUIDISTANT:
        return _fisheye_view(board, intrinsics, T_cam_target, supersample, background)
    if not np.any(intrinsics.dist):
        return render_view(
            board, K, T_cam_target, intrinsics.image_size, supersample, background
        ).astype(np.float32)
    mx, my = _undistorted_positions(tuple(K.ravel()), tuple(intrinsics.dist), intrinsics.image_size)
    x0, y0 = math.floor(float(mx.min())) - 2, math.floor(float(my.min())) - 2
    x1, y1 = math.ceil(float(mx.max())) + 2, math.ceil(float(my.max())) + 2
    K_canvas = K.copy()
    K_canvas[0, 2] -= x0
    K_canvas[1, 2] -= y0
    size = (x1 - x0 + 1, y1 - y0 + 1)
    canvas = render_view(board, K_canvas, T_cam_target, size, supersample, background)
    return cv2.remap(
        canvas.astype(np.float32),
        mx - np.float32(x0),
        my - np.float32(y0),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=float(background),
    )


def render_camera_view(
    board: Board | str,
    intrinsics: Intrinsics,
    T_cam_target: npt.ArrayLike,
    *,
    noise: ImageNoise | None = None,
    rng: RandomLike = None,
    supersample: int = 3,
    background: int = 128,
) -> NDArray[np.uint8]:
    """An 8-bit grey image of ``board`` at pose ``T_cam_target`` (the board's own frame) through
    the distorted camera ``intrinsics``, degraded by ``noise`` (default :class:`ImageNoise`)."""
    cv2 = require_opencv()
    board = parse_board(board)
    noise = ImageNoise() if noise is None else noise
    gen = _rng(rng)
    image = _distorted_view(
        board, intrinsics, np.asarray(T_cam_target, dtype=np.float64), supersample, background
    )
    h, w = image.shape
    gain = gen.uniform(*noise.gain)
    offset = gen.uniform(*noise.offset)
    direction = gen.uniform(0.0, 2 * np.pi)
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    ramp = u * np.cos(direction) + v * np.sin(direction)
    ramp = (ramp - ramp.min()) / max(float(ramp.max() - ramp.min()), 1.0)
    image = offset + gain * (1.0 - gen.uniform(0.0, noise.falloff) * ramp) * image
    if noise.blur_px > 0:
        image = cv2.GaussianBlur(image, (0, 0), noise.blur_px)
    if noise.noise_grey > 0:
        image = image + gen.normal(0.0, noise.noise_grey, image.shape).astype(np.float32)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def _padding(board: Board) -> float:
    """How far the printed pattern reaches beyond the outermost corners (metres)."""
    if isinstance(board, (Chessboard, CharucoBoard)):
        return board.square_m
    if isinstance(board, AprilGrid):
        return board.spacing_ratio * board.tag_m
    if isinstance(board, MarkerBoard):  # the white quiet zone drawn around each marker
        return 0.25 * max(m.side_m for m in board.markers)
    raise InputError(f"board {board.spec} cannot be rendered")


def _outline(board: Board, samples: int = 16) -> Array:
    """Points (4 samples, 3) along the outline of the pattern, in the board frame."""
    o = board.object_points
    pad = _padding(board)
    (xa, ya), (xb, yb) = o[:, :2].min(axis=0) - pad, o[:, :2].max(axis=0) + pad
    s = np.linspace(0.0, 1.0, samples, endpoint=False)
    xs, ys = xa + (xb - xa) * s, ya + (yb - ya) * s
    edges = [
        np.stack([xs, np.full_like(s, ya)], -1),
        np.stack([np.full_like(s, xb), ys], -1),
        np.stack([xs[::-1] + (xb - xa) / samples, np.full_like(s, yb)], -1),
        np.stack([np.full_like(s, xa), ys[::-1] + (yb - ya) / samples], -1),
    ]
    xy = np.concatenate(edges)
    return np.column_stack([xy, np.zeros(len(xy))])


def _in_view(board: Board, intrinsics: Intrinsics, T: Array, margin_px: float) -> Array:
    """(n,) whether the whole pattern of ``board`` at poses ``T`` (n, 4, 4) is inside the image,
    ``margin_px`` from its edges, and in front of the camera (within 70 degrees of the axis, where
    the distortion model is monotonic; a fisheye: within the image, wherever the ray)."""
    pts = np.concatenate([board.object_points, _outline(board)])
    p = np.einsum("nij,kj->nki", T[:, :3, :3], pts) + T[:, None, :3, 3]
    if intrinsics.model == EQUIDISTANT:
        return _inside(project(p.reshape(-1, 3), intrinsics.K, intrinsics.dist, EQUIDISTANT)
                       .reshape(len(T), -1, 2), intrinsics.image_size, margin_px)  # fmt: skip
    front = np.all(p[..., 2] > 0, axis=1)
    safe = np.where(front[:, None, None], p, np.array([0.0, 0.0, 1.0]))
    radius = np.linalg.norm(safe[..., :2], axis=-1)
    ahead = np.all(radius < np.tan(np.radians(70.0)) * safe[..., 2], axis=1)
    uv = project(safe.reshape(-1, 3), intrinsics.K, intrinsics.dist).reshape(len(T), -1, 2)
    return front & ahead & _inside(uv, intrinsics.image_size, margin_px)


def _inside(uv: Array, size: tuple[int, int], margin_px: float) -> Array:
    """(n,) whether all the pixels ``uv`` (n, k, 2) are ``margin_px`` inside the image."""
    w, h = size
    return np.all(
        (uv[..., 0] >= margin_px)
        & (uv[..., 0] <= w - 1 - margin_px)
        & (uv[..., 1] >= margin_px)
        & (uv[..., 1] <= h - 1 - margin_px),
        axis=1,
    )


def _off_axis(
    data: SimulatedData,
    T_cam_board: Array,
    angles_deg: tuple[float, float],
    gen: np.random.Generator,
) -> tuple[SimulatedData, Array]:
    """The stations turned about the camera's centre (module docstring): each view's board
    centre to an angle drawn uniformly in ``angles_deg`` from the axis, at a uniform azimuth,
    ``T_cam_board <- Q T_cam_board``; the robot poses moved to match (the measured ones keep
    their noise: ``G_meas <- G' G^-1 G_meas``), X and Y unchanged."""
    n = len(T_cam_board)
    c = T_cam_board[:, :3, 3] / np.linalg.norm(T_cam_board[:, :3, 3], axis=1, keepdims=True)
    alpha = np.radians(gen.uniform(*angles_deg, size=n))
    phi = gen.uniform(0.0, 2 * np.pi, size=n)
    target = np.stack(
        [np.sin(alpha) * np.cos(phi), np.sin(alpha) * np.sin(phi), np.cos(alpha)], axis=-1
    )
    axis = np.cross(c, target)
    sin = np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.arctan2(sin[:, 0], np.sum(c * target, axis=1))
    Q = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    Q[:, :3, :3] = matrix_from_rotvec(axis / np.maximum(sin, 1e-300) * angle[:, None])
    C = Q @ data.true_T_cam_target
    if data.setup == "eye-in-hand":  # G X C = Y
        G = data.Y @ transform_inverse(C) @ transform_inverse(data.X)
    else:  # G X = Y C
        G = data.Y @ C @ transform_inverse(data.X)
    G_meas = G @ transform_inverse(data.true_T_base_gripper) @ data.T_base_gripper
    moved = replace(data, T_base_gripper=G_meas, true_T_base_gripper=G, true_T_cam_target=C)
    return moved, Q @ T_cam_board


def render_image_set(
    folder: str | os.PathLike[str],
    n: int = 15,
    *,
    board: Board | str = "chessboard:9x6:0.025",
    setup: str = "eye-in-hand",
    intrinsics: Intrinsics = CAMERA,
    robot_noise: Noise | None = None,
    image_noise: ImageNoise | None = None,
    rng: RandomLike = None,
    spread_deg: float = 40.0,
    margin_px: float = 10.0,
    supersample: int = 3,
    pose_format: str = "csv",
    off_axis_deg: tuple[float, float] | None = None,
) -> RenderedSet:
    """Render a seeded image set of ``n`` views into ``folder`` (created if needed).

    Parameters
    ----------
    folder:
        Output folder: ``image_000.png`` ..., ``robot.<pose_format>`` (the measured
        ``T_base_gripper``, one per image, in order), ``intrinsics.json`` (the true camera, the
        format of :func:`handeye.vision.write_intrinsics`) and ``truth.json`` (X, Y, the camera,
        the settings, the true poses).
    n:
        Number of images.
    board:
        A chessboard, ChArUco, AprilGrid or marker board (or SPEC).
    setup:
        ``"eye-in-hand"`` or ``"eye-to-hand"``.
    intrinsics:
        The camera (default :data:`CAMERA`).
    robot_noise:
        Noise of the measured robot poses; the camera fields are ignored (the images are the
        camera's measurement). Default: a good industrial arm, 0.01 deg and 0.05 mm per axis.
    image_noise:
        Degradations (default :class:`ImageNoise`).
    rng:
        Seed or generator.
    spread_deg, margin_px:
        Half-angle of the cap of camera stations (:func:`~handeye.sim.simulate`), and the least
        distance of the pattern from the image edges; stations that do not show the whole
        pattern are skipped.
    supersample:
        Anti-aliasing samples per pixel and axis.
    pose_format:
        Format of the robot pose file (``csv``, ``tum``, ``mat4``, ``json``, ``yaml``).
    off_axis_deg:
        ``(low, high)``: each view turned so that the board's centre is at an angle in this range
        from the optical axis (module docstring; the board near the edge of a wide lens); None
        (default) keeps the simulator's views.

    Raises
    ------
    InputError
        When fewer than ``n`` of ``20 n`` stations show the whole board (a board too large for
        the camera) or for an unknown setup or format.
    """
    from handeye import io
    from handeye.vision.intrinsics import write_intrinsics

    require_opencv()  # before any work
    board = parse_board(board)
    robot_noise = Noise(0.01, 0.05) if robot_noise is None else robot_noise
    image_noise = ImageNoise() if image_noise is None else image_noise
    if pose_format not in io.FORMATS:
        raise InputError(f"unknown pose format {pose_format!r}; expected one of {io.FORMATS}")
    gen = _rng(rng)
    tries = 20 * n
    data = simulate(
        tries,
        setup=setup,
        noise=Noise(robot_noise.robot_rotation_deg, robot_noise.robot_translation_mm),
        rng=gen,
        spread_deg=spread_deg,
    )
    S = board_frame(board)
    T_cam_board = data.true_T_cam_target @ S
    if off_axis_deg is not None:
        data, T_cam_board = _off_axis(data, T_cam_board, off_axis_deg, gen)
    keep = np.flatnonzero(_in_view(board, intrinsics, T_cam_board, margin_px))[:n]
    if len(keep) < n:
        raise InputError(
            f"only {len(keep)} of {tries} simulated stations show the whole board {board.spec} "
            f"in the {intrinsics.image_size[0]}x{intrinsics.image_size[1]} image; use a smaller "
            "board or fewer images"
        )
    X, Y = (data.X, data.Y @ S) if setup == "eye-in-hand" else (data.X @ S, data.Y)
    T = T_cam_board[keep]
    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    paths = write_views(root, board, intrinsics, T, image_noise, gen, supersample)
    robot_path = root / f"robot{io.DEFAULT_SUFFIX[pose_format]}"
    G = data.T_base_gripper[keep]
    stamps = np.arange(n, dtype=np.float64) if pose_format == "tum" else None
    io.write_poses(robot_path, G, stamps=stamps, format=pose_format)
    write_intrinsics(intrinsics, root / "intrinsics.json")
    corners = project(
        np.einsum("nij,kj->nki", T[:, :3, :3], board.object_points).reshape(-1, 3)
        + np.repeat(T[:, :3, 3], len(board.object_points), axis=0),
        intrinsics.K,
        intrinsics.dist,
        EQUIDISTANT if intrinsics.model == EQUIDISTANT else "pinhole",
    ).reshape(n, -1, 2)
    truth = _truth(setup, board, X, Y, intrinsics, robot_noise, image_noise, paths)
    truth.update(
        true_T_base_gripper=data.true_T_base_gripper[keep].tolist(), T_cam_target=T.tolist()
    )
    io.atomic_write(root / "truth.json", json.dumps(truth, indent=1) + "\n")
    return RenderedSet(
        folder=root,
        image_paths=paths,
        robot_path=robot_path,
        setup=setup,
        board=board.spec,
        X=X,
        Y=Y,
        intrinsics=intrinsics,
        T_base_gripper=G,
        true_T_base_gripper=data.true_T_base_gripper[keep],
        T_cam_target=T,
        corners=corners,
        robot_noise=robot_noise,
        image_noise=image_noise,
    )


def write_views(
    root: Path,
    board: Board,
    intrinsics: Intrinsics,
    T: Array,
    image_noise: ImageNoise,
    gen: np.random.Generator,
    supersample: int,
) -> list[Path]:
    """Render and write ``image_000.png`` ... of the views ``T`` (n, 4, 4) ``T_cam_board``."""
    cv2 = require_opencv()
    paths = []
    for k, T_k in enumerate(T):
        image = render_camera_view(
            board, intrinsics, T_k, noise=image_noise, rng=gen, supersample=supersample
        )
        path = root / f"image_{k:03d}.png"
        ok, png = cv2.imencode(".png", image)
        if not ok:
            raise InputError(f"{path}: could not encode the image")
        path.write_bytes(png.tobytes())
        paths.append(path)
    return paths


def _truth(
    setup: str,
    board: Board,
    X: Array,
    Y: Array,
    intrinsics: Intrinsics,
    robot_noise: Noise,
    image_noise: ImageNoise,
    paths: list[Path],
) -> dict[str, object]:
    """The settings and the truth of a rendered set, for ``truth.json``."""
    return {
        "setup": setup,
        "board": board.spec,
        "X": X.tolist(),
        "Y": Y.tolist(),
        "intrinsics": intrinsics.to_dict(),
        "robot_noise": {
            "rotation_deg": robot_noise.robot_rotation_deg,
            "translation_mm": robot_noise.robot_translation_mm,
        },
        "image_noise": {
            "blur_px": image_noise.blur_px,
            "noise_grey": image_noise.noise_grey,
            "gain": list(image_noise.gain),
            "offset": list(image_noise.offset),
            "falloff": image_noise.falloff,
        },
        "images": [p.name for p in paths],
    }
