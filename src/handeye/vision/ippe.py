r"""The two IPPE poses of a planar target, each refined: the piece of PnP that the intrinsics'
cross-validation (:mod:`handeye.vision.intrinsics`) and the pose candidates
(:mod:`handeye.vision.pnp`) share.

IPPE (Collins and Bartoli, "Infinitesimal Plane-Based Pose Estimation", IJCV 2014),
``cv2.solvePnPGeneric(..., SOLVEPNP_IPPE)``, returns both poses ``T_cam_target``
(``p_cam = T_cam_target @ p_target``) that explain the image of a plane; each is refined by
``cv2.solvePnPRefineLM``. Reprojection RMS is per corner,
``sqrt(mean(|u_projected - u_detected|^2))`` in pixels.

A fisheye (``model="equidistant"``): the corners are unprojected to rays
(:func:`~handeye.geometry.camera.equidistant_rays`, what ``cv2.fisheye.undistortPoints`` does
within 90 degrees of the axis), turned into a virtual pinhole camera looking along their mean
(so boards beyond 90 degrees from the optical axis work too), and IPPE runs on those normalized
points; both of its poses, turned back, are refined on the pixels by Levenberg-Marquardt with the
model's analytic Jacobian (:func:`refine_pixels`), so the two-fold ambiguity is handled as for a
pinhole camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.geometry import matrix_from_rotvec, rotvec_from_matrix, skew, transform_from
from handeye.geometry.camera import EQUIDISTANT, equidistant_rays, project_with_jacobians
from handeye.vision.boards import require_opencv

__all__ = ["SAME_POSE_PX", "PoseCandidate", "refine_pixels", "refine_pose", "solve_ippe"]

Array = NDArray[np.float64]

#: Two refined poses whose projections of the corners differ by less than this (pixels) are one.
SAME_POSE_PX = 0.01


@dataclass(frozen=True, eq=False)
class PoseCandidate:
    """One pose hypothesis of the target in the camera.

    Attributes
    ----------
    T_cam_target:
        (4, 4) transform, ``p_cam = T_cam_target @ p_target``.
    rms_px:
        Reprojection RMS of the corners under this pose (pixels).
    rotation_deg:
        The corner ordering: the detected one (0) or the detected one turned by this many
        degrees about the board's centre normal (:func:`reorder_corners`).
    solution:
        Index of the IPPE solution (0 had the lower error before refinement).
    refined:
        False for an IPPE solution whose refinement converged to the other one (so it is no
        local minimum); it is then the unrefined IPPE pose.
    """

    T_cam_target: Array
    rms_px: float
    rotation_deg: int = 0
    solution: int = 0
    refined: bool = True


def solve_ippe(
    object_points: npt.ArrayLike,
    image_points: npt.ArrayLike,
    K: npt.ArrayLike,
    dist: npt.ArrayLike,
    model: str = "plumb_bob",
) -> list[PoseCandidate]:
    """Both IPPE poses of planar ``object_points`` (k, 3), refined by Levenberg-Marquardt.

    When the second solution is no local minimum of the reprojection error (a view without
    ambiguity), its refinement lands on the first (their corner projections differ by less than
    ``SAME_POSE_PX``); it is then kept unrefined (``refined=False``) with its own, higher, error.

    Returns
    -------
    list of PoseCandidate
        In IPPE's order (lower error first before refinement); at least 4 points are needed.
    """
    cv2 = require_opencv()
    obj = np.asarray(object_points, dtype=np.float64).reshape(-1, 3)
    img = np.asarray(image_points, dtype=np.float64).reshape(-1, 2)
    K = np.asarray(K, dtype=np.float64)
    dist = np.asarray(dist, dtype=np.float64).reshape(-1)
    if len(obj) < 4 or len(obj) != len(img):
        raise InputError(f"PnP needs at least 4 matching points, got {len(obj)} and {len(img)}")
    if model == EQUIDISTANT:
        return _fisheye_ippe(obj, img, K, dist)
    _, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
    # OpenCV's default of 20 iterations stops short from the far IPPE solution
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-10)

    def project(rvec: Array, tvec: Array) -> Array:
        return np.asarray(cv2.projectPoints(obj, rvec, tvec, K, dist)[0]).reshape(-1, 2)

    def candidate(rvec: Array, tvec: Array, k: int, refined: bool) -> PoseCandidate:
        rms = math.sqrt(float(np.mean(np.sum((project(rvec, tvec) - img) ** 2, axis=1))))
        T = transform_from(matrix_from_rotvec(rvec.ravel()), tvec.ravel())
        return PoseCandidate(T, rms, 0, k, refined)

    out: list[PoseCandidate] = []
    first: Array | None = None
    for k, (rvec, tvec) in enumerate(zip(rvecs, tvecs, strict=True)):
        r, t = cv2.solvePnPRefineLM(obj, img, K, dist, rvec.copy(), tvec.copy(), criteria)
        uv = project(r, t)
        if first is not None and np.abs(uv - first).max() < SAME_POSE_PX:
            out.append(candidate(rvec, tvec, k, False))  # no second local minimum
            continue
        first = uv if first is None else first
        out.append(candidate(r, t, k, True))
    return out


def refine_pose(
    object_points: npt.ArrayLike,
    image_points: npt.ArrayLike,
    K: npt.ArrayLike,
    dist: npt.ArrayLike,
    T_cam_target: npt.ArrayLike,
    model: str = "plumb_bob",
) -> Array:
    """``T_cam_target`` (4, 4) minimising the reprojection error of ``object_points`` from the
    start ``T_cam_target`` (Levenberg-Marquardt): the same view's pose under other intrinsics."""
    cv2 = require_opencv()
    obj = np.asarray(object_points, dtype=np.float64).reshape(-1, 3)
    img = np.asarray(image_points, dtype=np.float64).reshape(-1, 2)
    T = np.asarray(T_cam_target, dtype=np.float64)
    if model == EQUIDISTANT:
        return refine_pixels(obj, img, K, dist, T, model)[0]
    rvec, tvec = rotvec_from_matrix(T[:3, :3]).reshape(3, 1), T[:3, 3:].copy()
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-10)
    K, dist = np.asarray(K, dtype=np.float64), np.asarray(dist, dtype=np.float64).reshape(-1)
    r, t = cv2.solvePnPRefineLM(obj, img, K, dist, rvec, tvec, criteria)
    return transform_from(matrix_from_rotvec(r.ravel()), t.ravel())


def ippe_on_rays(obj: Array, img: Array, K: Array, dist: Array) -> list[PoseCandidate]:
    """Both IPPE poses of a fisheye view on its rays (module docstring), unrefined
    (``refined=False``), with their pixel RMS, in IPPE's order."""
    cv2 = require_opencv()
    rays = equidistant_rays(img, K, dist)
    mean = rays.mean(axis=0)
    d = mean / np.linalg.norm(mean)
    hint = np.array([0.0, 1.0, 0.0]) if abs(d[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(hint, d)
    x /= np.linalg.norm(x)
    R_v = np.stack([x, np.cross(d, x), d])  # rows: the virtual camera's axes
    rv = rays @ R_v.T
    if np.any(rv[:, 2] <= 1e-6):
        raise InputError("the board's corners span more than a half space around the camera")
    normalized = rv[:, :2] / rv[:, 2:]
    _, rvecs, tvecs, _ = cv2.solvePnPGeneric(
        obj, normalized, np.eye(3), np.zeros(4), flags=cv2.SOLVEPNP_IPPE
    )
    out = []
    for k, (rvec, tvec) in enumerate(zip(rvecs, tvecs, strict=True)):
        T0 = transform_from(R_v.T @ matrix_from_rotvec(rvec.ravel()), R_v.T @ tvec.ravel())
        uv0 = project_with_jacobians(obj @ T0[:3, :3].T + T0[:3, 3], K, dist, EQUIDISTANT)[0]
        rms0 = math.sqrt(float(np.mean(np.sum((uv0 - img) ** 2, axis=1))))
        out.append(PoseCandidate(T0, rms0, 0, k, False))
    return out


def _fisheye_ippe(obj: Array, img: Array, K: Array, dist: Array) -> list[PoseCandidate]:
    """:func:`solve_ippe` for the equidistant model (module docstring)."""
    out: list[PoseCandidate] = []
    first: Array | None = None
    for start in ippe_on_rays(obj, img, K, dist):
        T, rms, uv = refine_pixels(obj, img, K, dist, start.T_cam_target, EQUIDISTANT)
        if first is not None and np.abs(uv - first).max() < SAME_POSE_PX:
            out.append(start)  # no second local minimum: the unrefined IPPE pose
            continue
        first = uv if first is None else first
        out.append(PoseCandidate(T, rms, 0, start.solution, True))
    return out


def refine_pixels(
    object_points: npt.ArrayLike,
    image_points: npt.ArrayLike,
    K: npt.ArrayLike,
    dist: npt.ArrayLike,
    T_cam_target: npt.ArrayLike,
    model: str,
    max_iterations: int = 100,
) -> tuple[Array, float, Array]:
    r"""Levenberg-Marquardt on the pixel reprojection error of one pose under any camera model
    of :mod:`handeye.geometry.camera`: ``T <- (exp([w]) R, t + b)``, ``dp/dw = -[R o]_x``,
    ``dp/db = I``. Returns the pose, its RMS (pixels) and the projected points (k, 2)."""
    obj = np.asarray(object_points, dtype=np.float64).reshape(-1, 3)
    img = np.asarray(image_points, dtype=np.float64).reshape(-1, 2)
    T = np.array(T_cam_target, dtype=np.float64)

    def residual(T: Array) -> tuple[Array, Array, Array]:
        Ro = obj @ T[:3, :3].T
        uv, Jp, _ = project_with_jacobians(Ro + T[:3, 3], K, dist, model)
        J = np.concatenate([-Jp @ skew(Ro), Jp], axis=2).reshape(-1, 6)
        return (img - uv).ravel(), J, uv

    r, J, uv = residual(T)
    cost, damping = float(r @ r), 1e-3
    for _ in range(max_iterations):
        H, g = J.T @ J, J.T @ r
        step = np.linalg.solve(H + damping * np.diag(np.diag(H) + 1e-12), g)
        trial = T.copy()
        trial[:3, :3] = matrix_from_rotvec(step[:3]) @ T[:3, :3]
        trial[:3, 3] = T[:3, 3] + step[3:]
        r_t, J_t, uv_t = residual(trial)
        cost_t = float(r_t @ r_t)
        if np.isfinite(cost_t) and cost_t <= cost:
            converged = cost - cost_t <= 1e-14 * max(cost, 1e-30) or np.abs(step).max() < 1e-12
            T, r, J, uv, cost, damping = trial, r_t, J_t, uv_t, cost_t, max(damping / 10, 1e-9)
            if converged:
                break
        else:
            damping *= 10
            if damping > 1e8:
                break
    return T, math.sqrt(cost / len(obj)), uv
