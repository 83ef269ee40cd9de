"""A rig of several cameras on one robot, with known camera-to-camera truth.

:func:`simulate_cameras` takes one trajectory of :func:`handeye.sim.simulate` (camera 0, the
robot's noise) and adds cameras rigidly attached to camera 0: a stereo head on the gripper
(eye-in-hand, 5-15 cm baselines) or fixed cameras beside camera 0 (eye-to-hand, 15-40 cm), each
turned towards the point 0.45 m in front of camera 0 and rolled by up to 10 degrees. Since every
camera is rigid to camera 0, ``T_cam_target[c] = inv(T_cam0_cam[c]) @ T_cam0_target`` in both
setups; each camera has its own noise, and views may be missing (all NaN): at random, and always
where the target is not in that camera's view (:func:`in_view`).
:func:`simulate_cameras_on_arm` puts the rig on a real arm's trajectory (:mod:`handeye.sim.arms`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from handeye.diagnostics.doctor import FACING, VIEW_CONE
from handeye.errors import InputError
from handeye.geometry import matrix_from_rotvec, transform_from, transform_inverse
from handeye.geometry.se3 import RandomLike, _rng
from handeye.sim.trajectories import Noise, add_noise, simulate

__all__ = [
    "SimulatedCameras",
    "draw_camera_rig",
    "in_view",
    "simulate_cameras",
    "simulate_cameras_on_arm",
]

Array = NDArray[np.float64]

#: Baselines (metres) of the cameras from camera 0, per setup.
BASELINES_M = {"eye-in-hand": (0.05, 0.15), "eye-to-hand": (0.15, 0.40)}
#: Depth (metres) on camera 0's axis the other cameras look at.
CONVERGENCE_M = 0.45


@dataclass(frozen=True)
class SimulatedCameras:
    """A synthetic several-camera set: per camera ``X``, ``Y`` and ``T_cam0_cam`` (k, 4, 4), the
    measured robot poses (n, 4, 4), the camera poses (k, n, 4, 4; all NaN where not ``seen``) and
    the true robot poses. ``T_base_gripper @ X[c] @ T_cam_target[c] = Y[c]`` (eye-in-hand) or
    ``T_base_gripper @ X[c] = Y[c] @ T_cam_target[c]`` holds for the true poses."""

    setup: str
    X: Array
    Y: Array
    T_cam0_cam: Array
    T_base_gripper: Array
    T_cam_target: Array
    seen: NDArray[np.bool_]
    true_T_base_gripper: Array
    noise: Noise


def draw_camera_rig(k: int, setup: str, gen: np.random.Generator) -> Array:
    """``T_cam0_cam`` (k, 4, 4) of a rig of ``k`` cameras (the first the identity)."""
    lo, hi = BASELINES_M[setup]
    rig = [np.eye(4)]
    for _ in range(k - 1):
        direction = np.append(gen.normal(size=2), 0.2 * gen.normal())
        position = gen.uniform(lo, hi) * direction / np.linalg.norm(direction)
        z = np.array([0.0, 0.0, CONVERGENCE_M]) - position
        z /= np.linalg.norm(z)
        x = np.cross([0.0, 1.0, 0.0], z)
        x /= np.linalg.norm(x)
        R = np.stack([x, np.cross(z, x), z], axis=-1)
        roll = matrix_from_rotvec(np.radians(gen.uniform(-10.0, 10.0)) * np.array([0, 0, 1.0]))
        rig.append(transform_from(R @ roll, position))
    return np.stack(rig)


def simulate_cameras(
    n: int = 20,
    cameras: int = 2,
    *,
    setup: str = "eye-in-hand",
    noise: Noise | None = None,
    rng: RandomLike = None,
    missing: float = 0.0,
    spread_deg: float = 40.0,
) -> SimulatedCameras:
    """A synthetic set of ``n`` robot poses seen by ``cameras`` cameras (module docstring).

    Parameters
    ----------
    n, setup, noise, spread_deg:
        As :func:`handeye.sim.simulate` (the camera noise for every camera, drawn independently).
    cameras:
        Number of cameras (at least 1).
    missing:
        Probability that a camera did not see the target at a pose (its pose is then all NaN);
        views where the target is out of a camera's view (:func:`in_view`) are missing too;
        every camera keeps at least 3 views.
    """
    _check(cameras, missing)
    gen = _rng(rng)
    noise = Noise.typical() if noise is None else noise
    base = simulate(n, setup=setup, noise=noise, rng=gen, spread_deg=spread_deg)
    return _with_rig(base, cameras, missing, noise, gen)


def simulate_cameras_on_arm(
    arm: str,
    n: int = 20,
    cameras: int = 2,
    *,
    setup: str = "eye-in-hand",
    camera_rotation_deg: float = 0.05,
    camera_translation_mm: float = 0.5,
    rng: RandomLike = None,
    missing: float = 0.0,
) -> SimulatedCameras:
    """The rig of :func:`simulate_cameras` on the trajectory of a real arm
    (:func:`handeye.sim.simulate_arm`: its systematic kinematic errors, the same at a pose for
    every camera); ``noise`` of the result holds the camera levels only."""
    from handeye.sim.arms import simulate_arm

    _check(cameras, missing)
    gen = _rng(rng)
    base = simulate_arm(
        arm,
        n,
        setup=setup,
        camera_rotation_deg=camera_rotation_deg,
        camera_translation_mm=camera_translation_mm,
        rng=gen,
    )
    noise = Noise(0.0, 0.0, camera_rotation_deg, camera_translation_mm)
    return _with_rig(base, cameras, missing, noise, gen)


def in_view(T_cam_target: Array) -> NDArray[np.bool_]:
    """Which target poses (n, 4, 4) a camera sees: the target within ``VIEW_CONE`` of the
    optical axis and facing the camera within ``FACING`` (the convention doctor's test of a
    camera observation, :mod:`handeye.diagnostics.doctor`)."""
    t = T_cam_target[:, :3, 3]
    u = t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
    facing = np.abs(np.einsum("ni,ni->n", T_cam_target[:, :3, 2], u)) > np.cos(FACING)
    return np.asarray((u[:, 2] > np.cos(VIEW_CONE)) & facing, dtype=bool)


def _check(cameras: int, missing: float) -> None:
    if cameras < 1:
        raise InputError(f"simulate_cameras needs at least 1 camera; got {cameras}")
    if not 0.0 <= missing < 1.0:
        raise InputError(f"missing: expected a probability in [0, 1), got {missing}")


def _with_rig(
    base: Any, cameras: int, missing: float, noise: Noise, gen: np.random.Generator
) -> SimulatedCameras:
    """Cameras 1.. rigid to the camera of ``base`` (a one-camera set with ``X``, ``Y``,
    ``T_base_gripper``, ``T_cam_target`` and their ``true_*``), with noise and missing views."""
    n = len(base.T_base_gripper)
    rig = draw_camera_rig(cameras, base.setup, gen)
    true_C = transform_inverse(rig)[:, None] @ base.true_T_cam_target[None]  # (k, n, 4, 4)
    C = np.concatenate(
        [
            base.T_cam_target[None],
            add_noise(
                true_C[1:],
                np.radians(noise.camera_rotation_deg),
                noise.camera_translation_mm / 1e3,
                gen,
            ),
        ]
    )
    visible = np.stack([in_view(T) for T in true_C])
    seen = visible & (gen.uniform(size=(cameras, n)) >= missing)
    for c in range(cameras):
        if seen[c].sum() < 3:  # at least 3 views, visible ones first
            order = np.argsort(~visible[c] + gen.uniform(size=n) * 0.5, kind="stable")
            seen[c, order[:3]] = True
    C[~seen] = np.nan
    if base.setup == "eye-in-hand":
        X, Y = base.X @ rig, np.broadcast_to(base.Y, rig.shape).copy()
    else:
        X, Y = np.broadcast_to(base.X, rig.shape).copy(), base.Y @ rig
    return SimulatedCameras(
        base.setup, X, Y, rig, base.T_base_gripper, C, seen, base.true_T_base_gripper, noise
    )
