"""Simulation (layer 7): seeded synthetic data sets with known ground truth.

``simulate(...)`` draws a realistic robot trajectory (the camera or the target looking at the other
from a spherical cap of stations, tilted and rolled), the hand-eye transforms X and Y, and the
measurements with noise on both sides (robot and camera, rotation and translation).
``render_image_set(...)`` renders a calibration board along such a trajectory into image files
with known intrinsics and distortion (:mod:`handeye.sim.images`; needs OpenCV).
``simulate_arm(...)`` takes the pose set with a real arm (:mod:`handeye.sim.arms`): the published
kinematics of a UR5e, a Franka Panda or a KUKA LBR iiwa 14, with the systematic errors of a real
robot (joint offsets, link lengths, joint readings, sag), views reached by inverse kinematics;
``render_arm_images(...)`` renders a board along such a set.
"""

from typing import Any

from handeye.sim.arms import (
    ARMS,
    Arm,
    ArmData,
    ArmErrors,
    KinematicError,
    RenderedArmSet,
    board_visible,
    render_arm_images,
    simulate_arm,
)
from handeye.sim.trajectories import Noise, SimulatedData, add_noise, simulate

__all__ = [
    "ARMS",
    "CAMERA",
    "Arm",
    "ArmData",
    "ArmErrors",
    "ImageNoise",
    "KinematicError",
    "Noise",
    "RenderedArmSet",
    "RenderedSet",
    "SimulatedData",
    "add_noise",
    "board_visible",
    "render_arm_images",
    "render_camera_view",
    "render_image_set",
    "simulate",
    "simulate_arm",
]

_IMAGES = ("CAMERA", "ImageNoise", "RenderedSet", "render_camera_view", "render_image_set")


def __getattr__(name: str) -> Any:
    """The rendering names, imported on first use (they pull in handeye.vision)."""
    if name in _IMAGES:
        from handeye.sim import images

        return getattr(images, name)
    raise AttributeError(f"module 'handeye.sim' has no attribute {name!r}")
