"""Rigid transforms as 4x4 matrices (..., 4, 4): ``T_a_b`` maps points of frame b to frame a,
``p_a = T_a_b @ p_b``, and ``T_a_c = T_a_b @ T_b_c``.

Also the rotation-vector (axis-angle) conversions, rotation and transform distances, and random
samples for tests and simulation. Batched over leading axes.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.geometry.quaternion import (
    matrix_from_quat,
    quat_angle,
    quat_from_matrix,
    quat_from_rotvec,
    rotvec_from_quat,
)

__all__ = [
    "average_transforms",
    "matrix_from_rotvec",
    "random_rotation",
    "random_transform",
    "rotation_angle",
    "rotation_distance",
    "rotation_with_z",
    "rotvec_from_matrix",
    "skew",
    "tangent_difference",
    "transform_from",
    "transform_inverse",
    "translation_distance",
]

Array = NDArray[np.float64]
RandomLike = np.random.Generator | int | None


def transform_from(R: npt.ArrayLike, t: npt.ArrayLike) -> Array:
    """Assemble transforms (..., 4, 4) from rotations (..., 3, 3) and translations (..., 3)."""
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    shape = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros((*shape, 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def rotation_with_z(axis: npt.ArrayLike) -> Array:
    """A rotation (3, 3) whose z column is the unit ``axis`` (3,) (its x column across it, from
    the world x axis, or y when ``axis`` is near x)."""
    z = np.asarray(axis, dtype=np.float64)
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=-1)


def transform_inverse(T: npt.ArrayLike) -> Array:
    """Inverse of rigid transforms: ``(R, t) -> (R^T, -R^T t)``."""
    T = np.asarray(T, dtype=np.float64)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return transform_from(Rt, -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


def skew(v: npt.ArrayLike) -> Array:
    """Cross-product matrices ``[v]x`` (..., 3, 3) with ``[v]x w = v x w``."""
    v = np.asarray(v, dtype=np.float64)
    S = np.zeros((*v.shape[:-1], 3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def matrix_from_rotvec(rotvec: npt.ArrayLike) -> Array:
    """Rotation matrices of rotation vectors ``theta n`` (the exponential map of SO(3))."""
    return matrix_from_quat(quat_from_rotvec(rotvec))


def rotvec_from_matrix(R: npt.ArrayLike) -> Array:
    """Rotation vectors (``theta`` in ``[0, pi]``) of rotation matrices (the logarithm of SO(3))."""
    return rotvec_from_quat(quat_from_matrix(R))


def rotation_angle(R: npt.ArrayLike) -> Array:
    """Rotation angle in ``[0, pi]`` of rotation matrices (..., 3, 3) or transforms (..., 4, 4);
    accurate near 0 and near pi."""
    return quat_angle(quat_from_matrix(np.asarray(R, dtype=np.float64)[..., :3, :3]))


def rotation_distance(R1: npt.ArrayLike, R2: npt.ArrayLike) -> Array:
    """Geodesic distance (radians) between rotations: the angle of ``R1^T R2``.

    Accepts rotation matrices (..., 3, 3) or transforms (..., 4, 4). Exact to rounding below a
    half turn; within 1e-7 rad of a half turn, to about 2e-8 rad (use :func:`rotation_angle` of
    ``R1^T R2`` there when that matters).
    """
    A = np.asarray(R1, dtype=np.float64)[..., :3, :3]
    B = np.asarray(R2, dtype=np.float64)[..., :3, :3]
    # 2 atan2(sin(theta/2), cos(theta/2)) with |A - B|_F = 2 sqrt(2) sin(theta/2) (accurate near
    # 0) and tr(A^T B) = 4 cos^2(theta/2) - 1 (accurate near pi), elementwise: no matrix product
    sin_half = np.sqrt(np.sum((A - B) ** 2, axis=(-2, -1))) / (2.0 * np.sqrt(2.0))
    cos_half = 0.5 * np.sqrt(np.clip(np.sum(A * B, axis=(-2, -1)) + 1.0, 0.0, None))
    return 2.0 * np.arctan2(sin_half, cos_half)


def translation_distance(T1: npt.ArrayLike, T2: npt.ArrayLike) -> Array:
    """Euclidean distance between the translations of two transforms (..., 4, 4)."""
    a = np.asarray(T1, dtype=np.float64)[..., :3, 3]
    b = np.asarray(T2, dtype=np.float64)[..., :3, 3]
    return np.linalg.norm(a - b, axis=-1)


def tangent_difference(A: npt.ArrayLike, B: npt.ArrayLike) -> Array:
    """``A - B`` (..., 6) in the tangent convention of the covariances of X and Y
    (``X <- (exp([a]) R, t + b)``): ``(log(R_A R_B^T), t_A - t_B)``."""
    a = np.asarray(A, dtype=np.float64)
    b = np.asarray(B, dtype=np.float64)
    rot = rotvec_from_matrix(a[..., :3, :3] @ np.swapaxes(b[..., :3, :3], -1, -2))
    return np.concatenate([rot, a[..., :3, 3] - b[..., :3, 3]], axis=-1)


def average_transforms(T: npt.ArrayLike, weights: npt.ArrayLike | None = None) -> Array:
    """The mean (4, 4) of transforms (n, 4, 4) on SE(3), not of the matrices.

    Rotation: the chordal L2 mean, ``argmin_R sum_i w_i |R - R_i|_F^2``, which is the dominant
    eigenvector of ``sum_i w_i q_i q_i^T`` (Markley et al. 2007; sign-free, so ``q`` and ``-q``
    count alike). Translation: the weighted mean of the translations.
    """
    T = np.asarray(T, dtype=np.float64)
    w = np.ones(len(T)) if weights is None else np.asarray(weights, dtype=np.float64)
    q = quat_from_matrix(T[:, :3, :3])
    q_mean = np.linalg.eigh((q * w[:, None]).T @ q)[1][:, -1]
    t_mean = w @ T[:, :3, 3] / np.sum(w)
    return transform_from(matrix_from_quat(q_mean), t_mean)


def _rng(rng: RandomLike) -> np.random.Generator:
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def random_rotation(rng: RandomLike = None, shape: tuple[int, ...] = ()) -> Array:
    """Rotation matrices drawn uniformly (Haar measure) with the given batch shape."""
    q = _rng(rng).standard_normal((*shape, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return matrix_from_quat(q)


def random_transform(
    rng: RandomLike = None, shape: tuple[int, ...] = (), translation_scale: float = 1.0
) -> Array:
    """Rigid transforms with uniform rotation and Gaussian translation of the given scale."""
    gen = _rng(rng)
    R = random_rotation(gen, shape)
    t = translation_scale * gen.standard_normal((*shape, 3))
    return transform_from(R, t)
