r"""Camera models with analytic Jacobians: the pinhole camera with Brown-Conrady distortion
(OpenCV's model) and the equidistant fisheye (``cv2.fisheye``'s model). numpy only.

**Pinhole** (``model`` ``"plumb_bob"``, ``"rational"`` or ``"pinhole"``). A point
``p = (X, Y, Z)`` in the camera frame (z forward) projects to pixels ``(u, v)``:

.. math::
    x = X/Z,\; y = Y/Z,\; r^2 = x^2 + y^2,\quad
    \rho = \frac{1 + k_1 r^2 + k_2 r^4 + k_3 r^6}{1 + k_4 r^2 + k_5 r^4 + k_6 r^6}

.. math::
    x' = x \rho + 2 p_1 x y + p_2 (r^2 + 2 x^2),\quad
    y' = y \rho + p_1 (r^2 + 2 y^2) + 2 p_2 x y,\quad
    u = f_x x' + c_x,\; v = f_y y' + c_y.

The distortion vector is OpenCV's ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])`` (4, 5 or 8 numbers;
missing ones are zero).

**Equidistant** (``model="equidistant"``, ``cv2.fisheye``): the angle from the optical axis,
distorted by an odd polynomial, is the distance from the principal point:

.. math::
    \theta = \operatorname{atan2}(\sqrt{X^2 + Y^2}, Z),\quad
    \theta_d = \theta (1 + k_1 \theta^2 + k_2 \theta^4 + k_3 \theta^6 + k_4 \theta^8),

.. math::
    (x', y') = \theta_d \frac{(X, Y)}{\sqrt{X^2 + Y^2}},\quad
    u = f_x x' + c_x,\; v = f_y y' + c_y,

with ``dist = (k1, k2, k3, k4)``. ``atan2`` makes it defined for every direction but the back
axis (``theta`` in ``[0, pi]``: lenses beyond 180 degrees, points behind the camera plane), and
on the optical axis ``(x', y') -> (X, Y)/Z``. For ``Z > 0`` it is ``cv2.fisheye.projectPoints``
(whose ``theta = atan(r)`` stops at 90 degrees); the skew ``K[0, 1]`` is ignored by both models.

The intrinsic parameters, in the order of the Jacobian's columns, are ``(fx, fy, cx, cy, *dist)``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

__all__ = [
    "EQUIDISTANT",
    "PINHOLE_MODELS",
    "equidistant_rays",
    "intrinsic_vector",
    "project",
    "project_with_jacobians",
    "split_intrinsics",
]

Array = NDArray[np.float64]

#: The fisheye model's name (``cv2.fisheye``, 4 coefficients).
EQUIDISTANT = "equidistant"
#: Model names that mean the pinhole camera with OpenCV's polynomial distortion.
PINHOLE_MODELS = ("pinhole", "plumb_bob", "rational", "thin_prism", "tilted")


def intrinsic_vector(K: npt.ArrayLike, dist: npt.ArrayLike) -> Array:
    """``(fx, fy, cx, cy, *dist)`` of a camera matrix (3, 3) and distortion coefficients."""
    K = np.asarray(K, dtype=np.float64)
    return np.concatenate([[K[0, 0], K[1, 1], K[0, 2], K[1, 2]], np.ravel(dist)])


def split_intrinsics(theta: npt.ArrayLike) -> tuple[Array, Array]:
    """The camera matrix (3, 3) and distortion coefficients of ``(fx, fy, cx, cy, *dist)``."""
    theta = np.asarray(theta, dtype=np.float64)
    K = np.array([[theta[0], 0.0, theta[2]], [0.0, theta[1], theta[3]], [0.0, 0.0, 1.0]])
    return K, theta[4:].copy()


def _coefficients(dist: Array) -> Array:
    """``(k1, k2, p1, p2, k3, k4, k5, k6)`` with the missing ones zero."""
    d = np.zeros(8)
    d[: len(dist)] = dist
    return d


def project(
    points: npt.ArrayLike, K: npt.ArrayLike, dist: npt.ArrayLike, model: str = "pinhole"
) -> Array:
    """Pixel coordinates (m, 2) of camera-frame points (..., 3) under ``model``."""
    return project_with_jacobians(points, K, dist, model)[0]


def project_with_jacobians(
    points: npt.ArrayLike, K: npt.ArrayLike, dist: npt.ArrayLike, model: str = "pinhole"
) -> tuple[Array, Array, Array]:
    """Pixels (m, 2), their Jacobian with respect to the points (m, 2, 3), and with respect to
    the intrinsic parameters ``(fx, fy, cx, cy, *dist)`` (m, 2, 4 + len(dist)), under ``model``
    (``"equidistant"`` or one of :data:`PINHOLE_MODELS`)."""
    if model == EQUIDISTANT:
        return _equidistant(points, K, dist)
    if model not in PINHOLE_MODELS:
        raise ValueError(
            f"unknown camera model {model!r}; expected {EQUIDISTANT!r} or one of {PINHOLE_MODELS}"
        )
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    K = np.asarray(K, dtype=np.float64)
    dist = np.ravel(np.asarray(dist, dtype=np.float64))
    k1, k2, p1, p2, k3, k4, k5, k6 = _coefficients(dist)
    fx, fy = K[0, 0], K[1, 1]
    inv_z = 1.0 / p[:, 2]
    x, y = p[:, 0] * inv_z, p[:, 1] * inv_z
    r2 = x * x + y * y
    r4, r6 = r2 * r2, r2 * r2 * r2
    num = 1.0 + k1 * r2 + k2 * r4 + k3 * r6
    den = 1.0 + k4 * r2 + k5 * r4 + k6 * r6
    radial = num / den
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    uv = np.stack([fx * xd + K[0, 2], fy * yd + K[1, 2]], axis=-1)

    # d(radial)/d(r2), then d(xd, yd)/d(x, y)
    dnum = k1 + 2 * k2 * r2 + 3 * k3 * r4
    dden = k4 + 2 * k5 * r2 + 3 * k6 * r4
    drad = (dnum * den - num * dden) / (den * den)
    dxd_dx = radial + x * drad * 2 * x + 2 * p1 * y + p2 * 6 * x
    dxd_dy = x * drad * 2 * y + 2 * p1 * x + p2 * 2 * y
    dyd_dx = y * drad * 2 * x + p1 * 2 * x + 2 * p2 * y
    dyd_dy = radial + y * drad * 2 * y + p1 * 6 * y + 2 * p2 * x
    # d(x, y)/d(X, Y, Z)
    m = len(p)
    dxy_dp = np.zeros((m, 2, 3))
    dxy_dp[:, 0, 0] = inv_z
    dxy_dp[:, 0, 2] = -x * inv_z
    dxy_dp[:, 1, 1] = inv_z
    dxy_dp[:, 1, 2] = -y * inv_z
    dd_dxy = np.stack(
        [np.stack([dxd_dx, dxd_dy], -1), np.stack([dyd_dx, dyd_dy], -1)], axis=-2
    )  # (m, 2, 2)
    J_points = np.array([fx, fy])[None, :, None] * (dd_dxy @ dxy_dp)

    # intrinsics: fx, fy, cx, cy, then the distortion coefficients present
    J_intr = np.zeros((m, 2, 4 + len(dist)))
    J_intr[:, 0, 0], J_intr[:, 1, 1] = xd, yd
    J_intr[:, 0, 2], J_intr[:, 1, 3] = 1.0, 1.0
    per_coefficient = {
        0: (x * r2 / den, y * r2 / den),  # k1
        1: (x * r4 / den, y * r4 / den),  # k2
        2: (2 * x * y, r2 + 2 * y * y),  # p1
        3: (r2 + 2 * x * x, 2 * x * y),  # p2
        4: (x * r6 / den, y * r6 / den),  # k3
        5: (-x * radial * r2 / den, -y * radial * r2 / den),  # k4
        6: (-x * radial * r4 / den, -y * radial * r4 / den),  # k5
        7: (-x * radial * r6 / den, -y * radial * r6 / den),  # k6
    }
    for j in range(len(dist)):
        dx, dy = per_coefficient[j]
        J_intr[:, 0, 4 + j], J_intr[:, 1, 4 + j] = fx * dx, fy * dy
    return uv, J_points, J_intr


def _equidistant(
    points: npt.ArrayLike, K: npt.ArrayLike, dist: npt.ArrayLike
) -> tuple[Array, Array, Array]:
    r"""The equidistant projection and its Jacobians (module docstring).

    With ``n = |p|``, ``rho = sqrt(X^2 + Y^2) = n sin(theta)``, ``f(theta) = theta_d`` and
    ``s = f(theta) / rho``, the distorted point is ``(x', y') = s (X, Y)`` and

    .. math::
        \frac{\partial s}{\partial (X, Y)} = \frac{(X, Y)}{n^3} q(\theta),\quad
        q = \frac{f'(\theta) \sin\theta \cos\theta - f(\theta)}{\sin^3\theta},\quad
        \frac{\partial s}{\partial Z} = -\frac{f'(\theta)}{n^2},

    where ``q -> 2 k1 - 2/3`` on the axis (its limit is taken below ``theta = 1e-3``), so nothing
    is divided by zero at ``theta = 0``."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    K = np.asarray(K, dtype=np.float64)
    dist = np.ravel(np.asarray(dist, dtype=np.float64))
    if len(dist) != 4:
        raise ValueError(f"the equidistant model has 4 coefficients (k1..k4), got {len(dist)}")
    k1, k2, k3, k4 = dist
    fx, fy = K[0, 0], K[1, 1]
    X, Y, Z = p[:, 0], p[:, 1], p[:, 2]
    rho = np.hypot(X, Y)
    n2 = rho * rho + Z * Z
    n = np.sqrt(n2)
    th = np.arctan2(rho, Z)
    t2 = th * th
    poly = 1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))  # theta_d / theta
    dpoly = 1.0 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))  # f'(theta)
    sin = np.maximum(np.sin(th), 1e-100)  # (the back axis, theta = pi, has no direction)
    small = th < 1e-3
    # theta / rho = theta / (n sin theta), and q; their limits near the axis
    t_over_rho = np.where(small, 1.0 + t2 / 6.0, th / sin) / np.maximum(n, 1e-100)
    f = th * poly
    q = np.where(small, 2.0 * k1 - 2.0 / 3.0, (dpoly * sin * np.cos(th) - f) / sin**3)
    s = poly * t_over_rho
    xd, yd = s * X, s * Y
    uv = np.stack([fx * xd + K[0, 2], fy * yd + K[1, 2]], axis=-1)

    m = len(p)
    qn3 = q / np.maximum(n2 * n, 1e-100)
    dsz = -dpoly / np.maximum(n2, 1e-100)
    dd = np.empty((m, 2, 3))
    dd[:, 0, 0] = s + X * X * qn3
    dd[:, 0, 1] = X * Y * qn3
    dd[:, 0, 2] = X * dsz
    dd[:, 1, 0] = dd[:, 0, 1]
    dd[:, 1, 1] = s + Y * Y * qn3
    dd[:, 1, 2] = Y * dsz
    J_points = np.array([fx, fy])[None, :, None] * dd

    J_intr = np.zeros((m, 2, 8))
    J_intr[:, 0, 0], J_intr[:, 1, 1] = xd, yd
    J_intr[:, 0, 2], J_intr[:, 1, 3] = 1.0, 1.0
    power = t2.copy()  # d(x', y')/dk_j = theta^(2j+1) (X, Y)/rho = (X, Y) (theta / rho) theta^2j
    for j in range(4):
        J_intr[:, 0, 4 + j] = fx * X * t_over_rho * power
        J_intr[:, 1, 4 + j] = fy * Y * t_over_rho * power
        power = power * t2
    return uv, J_points, J_intr


def equidistant_rays(pixels: npt.ArrayLike, K: npt.ArrayLike, dist: npt.ArrayLike) -> Array:
    r"""Unit rays (m, 3) in the camera frame of pixels (..., 2) under the equidistant model: the
    inverse of :func:`project` with ``model="equidistant"``. ``theta_d = |(x', y')|`` of
    ``(x', y') = ((u - c_x)/f_x, (v - c_y)/f_y)``; ``theta`` solves
    ``theta (1 + k1 theta^2 + ... + k4 theta^8) = theta_d`` by Newton's method from
    ``theta_d`` (clipped to ``[0, pi]``); the ray is
    ``(sin(theta) (x', y') / theta_d, cos(theta))``. Where the polynomial turns back (no
    solution) the ray is that of the last iterate."""
    uv = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    K = np.asarray(K, dtype=np.float64)
    k1, k2, k3, k4 = np.ravel(np.asarray(dist, dtype=np.float64))
    xd = (uv[:, 0] - K[0, 2]) / K[0, 0]
    yd = (uv[:, 1] - K[1, 2]) / K[1, 1]
    td = np.hypot(xd, yd)
    th = np.clip(td, 0.0, np.pi)
    for _ in range(20):
        t2 = th * th
        f = th * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
        df = 1.0 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
        step = (f - td) / np.where(np.abs(df) > 1e-12, df, 1e-12)
        th = np.clip(th - step, 0.0, np.pi)
        if np.max(np.abs(step), initial=0.0) < 1e-14:
            break
    scale = np.where(td > 1e-300, np.sin(th) / np.maximum(td, 1e-300), 1.0)
    return np.stack([scale * xd, scale * yd, np.cos(th)], axis=-1)
