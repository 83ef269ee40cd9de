r"""Seeded synthetic hand-eye data sets with ground truth and noise on both sides.

Geometry (eye-in-hand): the target sits at ``Y = T_base_target`` about 0.7 m from the base; the
camera, ``X = T_gripper_cam`` from the gripper (a 5-15 cm offset, arbitrary orientation), is placed
at stations on a spherical cap of radius 0.3-0.6 m above the target, looking at it with random tilt
and roll; the gripper pose follows, ``T_base_gripper = T_base_cam X^-1``. Eye-to-hand swaps the
roles: the camera is fixed at ``Y = T_base_cam`` and the target, ``X = T_gripper_target`` from the
gripper, is presented to it from the cap.

Noise model (the one the maximum-likelihood estimator assumes): a measured pose is
``T~ = (R exp([w]x), t + v)`` with ``w ~ N(0, s_rot^2 I)`` (radians, in the pose's own frame) and
``v ~ N(0, s_trans^2 I)`` (metres, in the parent frame), independent per pose, with separate levels
for the robot (``T_base_gripper``) and the camera (``T_cam_target``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.estimation.model import NoiseModel
from handeye.geometry import (
    matrix_from_rotvec,
    random_rotation,
    transform_from,
    transform_inverse,
)
from handeye.geometry.se3 import RandomLike, _rng

__all__ = ["Noise", "SimulatedData", "add_noise", "simulate"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Noise:
    """Noise levels, 1-sigma per axis: rotation in degrees, translation in millimetres."""

    robot_rotation_deg: float = 0.0
    robot_translation_mm: float = 0.0
    camera_rotation_deg: float = 0.0
    camera_translation_mm: float = 0.0

    @classmethod
    def none(cls) -> Noise:
        return cls()

    @classmethod
    def typical(cls) -> Noise:
        """A good industrial arm (0.02 deg, 0.2 mm) and PnP on a board (0.1 deg, 1 mm)."""
        return cls(0.02, 0.2, 0.1, 1.0)

    def model(self) -> NoiseModel:
        """The estimator's :class:`~handeye.estimation.model.NoiseModel` of these levels."""
        return NoiseModel.from_degrees_mm(
            self.robot_rotation_deg,
            self.robot_translation_mm,
            self.camera_rotation_deg,
            self.camera_translation_mm,
        )


@dataclass(frozen=True)
class SimulatedData:
    """A synthetic data set: the measurements and the truth behind them.

    ``T_base_gripper[i] @ X @ T_cam_target[i] = Y`` (eye-in-hand) or
    ``T_base_gripper[i] @ X = Y @ T_cam_target[i]`` (eye-to-hand) holds for the ``true_*`` poses.
    """

    setup: str
    X: Array
    Y: Array
    T_base_gripper: Array
    T_cam_target: Array
    true_T_base_gripper: Array
    true_T_cam_target: Array
    noise: Noise
    outliers: NDArray[np.bool_]


def add_noise(
    T: Array, rotation_rad: float, translation_m: float, rng: np.random.Generator
) -> Array:
    """Perturb poses (n, 4, 4) by the noise model of this module."""
    T = np.array(T, dtype=np.float64)
    n = T.shape[:-2]
    if rotation_rad > 0:
        T[..., :3, :3] = T[..., :3, :3] @ matrix_from_rotvec(
            rotation_rad * rng.standard_normal((*n, 3))
        )
    if translation_m > 0:
        T[..., :3, 3] += translation_m * rng.standard_normal((*n, 3))
    return T


def _look_at(eye: Array, target: Array, up_hint: Array) -> Array:
    """Rotations (n, 3, 3) of camera frames at ``eye`` with +z towards ``target`` (OpenCV camera:
    z forward, x right, y down)."""
    z = target - eye
    z /= np.linalg.norm(z, axis=-1, keepdims=True)
    x = np.cross(up_hint, z)
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def _stations(n: int, rng: np.random.Generator, spread_deg: float) -> Array:
    """Poses (n, 4, 4) of a viewer in the frame of what it looks at: positions on a spherical cap
    (polar angle up to ``spread_deg``, radius 0.3-0.6 m) above it, +z pointing at it, with a random
    tilt of the line of sight (up to 10 degrees) and roll (+-90 degrees)."""
    polar = np.radians(spread_deg) * np.sqrt(rng.uniform(0.0, 1.0, n))
    azimuth = rng.uniform(0.0, 2 * np.pi, n)
    radius = rng.uniform(0.3, 0.6, n)
    eye = radius[:, None] * np.stack(
        [np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)], -1
    )
    aim = rng.normal(0.0, 0.05, (n, 3)) * [1.0, 1.0, 0.0]
    R = _look_at(eye, aim, np.array([0.0, 1.0, 0.0]))
    roll = matrix_from_rotvec(np.outer(rng.uniform(-np.pi / 2, np.pi / 2, n), [0.0, 0.0, 1.0]))
    tilt = matrix_from_rotvec(np.radians(5.0) * rng.standard_normal((n, 3)) * [1.0, 1.0, 0.0])
    return transform_from(R @ tilt @ roll, eye)


def draw_rig(gen: np.random.Generator) -> tuple[Array, Array]:
    """A hand-eye transform X (a 5-15 cm offset, any orientation) and the fixed object about
    0.7 m from the base, facing up (in that order from ``gen``)."""
    offset = gen.standard_normal(3)
    offset *= gen.uniform(0.05, 0.15) / np.linalg.norm(offset)
    X = transform_from(random_rotation(gen), offset)
    fixed = transform_from(
        matrix_from_rotvec(np.array([0.0, 0.0, gen.uniform(-np.pi, np.pi)])),
        [gen.uniform(0.4, 0.8), gen.uniform(-0.3, 0.3), gen.uniform(0.0, 0.3)],
    )
    return X, fixed


def simulate(
    n: int = 20,
    *,
    setup: str = "eye-in-hand",
    noise: Noise | None = None,
    rng: RandomLike = None,
    spread_deg: float = 40.0,
    outlier_fraction: float = 0.0,
) -> SimulatedData:
    """A synthetic data set of ``n`` stations.

    Parameters
    ----------
    n:
        Number of poses (at least 2).
    setup:
        ``"eye-in-hand"`` or ``"eye-to-hand"``.
    noise:
        Noise levels (default :meth:`Noise.typical`).
    rng:
        Seed or generator.
    spread_deg:
        Half-angle of the cap of stations: smaller gives less rotation diversity (harder data).
    outlier_fraction:
        Fraction of camera poses replaced by gross errors (random poses in front of the camera).

    Examples
    --------
    >>> data = simulate(10, rng=0)
    >>> data.T_base_gripper.shape, data.T_cam_target.shape
    ((10, 4, 4), (10, 4, 4))
    """
    if setup not in ("eye-in-hand", "eye-to-hand"):
        raise InputError(f"unknown setup {setup!r}; expected one of: eye-in-hand, eye-to-hand")
    if n < 2:
        raise InputError(f"simulate needs at least 2 poses; got {n}")
    gen = _rng(rng)
    noise = Noise.typical() if noise is None else noise
    X, fixed = draw_rig(gen)
    viewer = _stations(n, gen, spread_deg)  # T_target_cam: the camera on a cap above the target
    C = transform_inverse(viewer)  # T_cam_target
    if setup == "eye-in-hand":  # Y = T_base_target; the camera moves with the gripper
        Y = fixed
        G = Y @ viewer @ transform_inverse(X)
    else:  # Y = T_base_cam, 0.9 m above the workspace looking down; the target moves
        Y = fixed @ transform_from(matrix_from_rotvec([np.pi, 0.0, 0.0]), [0.0, 0.0, 0.9])
        G = Y @ C @ transform_inverse(X)
    G_meas = add_noise(
        G, np.radians(noise.robot_rotation_deg), noise.robot_translation_mm / 1e3, gen
    )
    C_meas = add_noise(
        C, np.radians(noise.camera_rotation_deg), noise.camera_translation_mm / 1e3, gen
    )
    outliers = np.zeros(n, dtype=bool)
    if outlier_fraction > 0:
        k = round(outlier_fraction * n)
        idx = gen.choice(n, size=k, replace=False)
        outliers[idx] = True
        C_meas[idx] = transform_inverse(_stations(k, gen, 60.0))
    return SimulatedData(setup, X, Y, G_meas, C_meas, G, C, noise, outliers)
