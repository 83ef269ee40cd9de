"""The validated input of a calibration: :class:`Poses` (checked once at the public door, then
passed inward and trusted)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.motions import SETUPS, Setup, camera_chain
from handeye.validation import (
    REPAIR_ATOL,
    check_same_length,
    check_transforms,
    nearest_rotations,
)

__all__ = ["MIN_POSES", "Poses", "check_pose_count", "check_setup"]

Array = NDArray[np.float64]

#: Poses a calibration needs at least (two motions).
MIN_POSES = 3


def check_pose_count(n: int) -> None:
    """InputError unless ``n >= MIN_POSES``: X has 6 unknowns and one motion (a pair of poses)
    determines only 5 of them (its rotation axis leaves the rotation about it and the
    translation along it free), so two motions about different axes are needed."""
    if n < MIN_POSES:
        raise InputError(
            f"at least {MIN_POSES} poses are needed, got {n}: a calibration needs two motions "
            "(pairs of poses) that rotate about different axes, since one motion leaves the "
            "rotation of X about its axis and the translation along it free"
        )


def check_setup(setup: str) -> Setup:
    """``setup`` as a :data:`~handeye.motions.Setup` (InputError when it is none)."""
    if setup not in SETUPS:
        raise InputError(f"unknown setup {setup!r}; expected one of: {', '.join(SETUPS)}")
    return setup


@dataclass(frozen=True)
class Poses:
    """Robot and camera poses of one calibration, validated, with the camera chain.

    Build with :meth:`checked` at the door; the constructor itself trusts its arguments (poses
    derived from validated ones: a subset, a convention fix).

    Attributes
    ----------
    T_base_gripper:
        (n, 4, 4) gripper poses in the robot base frame, metres.
    T_cam_target:
        (n, 4, 4) target poses in the camera frame, metres.
    setup:
        The setup.
    repairs:
        Warnings of the repairs made at the door (rotations replaced by the nearest rotation,
        :func:`~handeye.validation.repaired_transforms`).
    C:
        (n, 4, 4) the camera side of the chain, :func:`~handeye.motions.camera_chain`:
        ``T_cam_target`` eye-in-hand, its inverse eye-to-hand.
    """

    T_base_gripper: Array
    T_cam_target: Array
    setup: Setup
    repairs: tuple[str, ...] = ()
    C: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "C", camera_chain(self.T_cam_target, self.setup))

    @classmethod
    def checked(
        cls, T_base_gripper: npt.ArrayLike, T_cam_target: npt.ArrayLike, setup: str
    ) -> Poses:
        """The poses after every check of :mod:`handeye.validation`: shapes, rigid transforms
        (printed rotations repaired, :func:`~handeye.validation.repaired_transforms`), equal
        lengths, at least :data:`MIN_POSES`, a known setup (InputError otherwise)."""
        checked_setup = check_setup(setup)
        G = check_transforms(T_base_gripper, "T_base_gripper", rotation_atol=REPAIR_ATOL)
        T = check_transforms(T_cam_target, "T_cam_target", rotation_atol=REPAIR_ATOL)
        G, robot_repair = nearest_rotations(G, "T_base_gripper")
        T, camera_repair = nearest_rotations(T, "T_cam_target")
        check_same_length(G, T, "T_base_gripper", "T_cam_target")
        check_pose_count(len(G))
        repairs = tuple(w for w in (robot_repair, camera_repair) if w)
        return cls(G, T, checked_setup, repairs)

    def __len__(self) -> int:
        return len(self.T_base_gripper)

    def scaled(self, scale: float) -> Poses:
        """The poses with the camera's translations multiplied by ``scale`` (metres per camera
        unit); the chain ``C`` scales with them in both setups."""
        T = self.T_cam_target.copy()
        T[:, :3, 3] *= scale
        return Poses(self.T_base_gripper, T, self.setup, self.repairs)

    def take(self, mask: NDArray[np.bool_]) -> Poses:
        """The poses where ``mask`` (n,) is true."""
        return Poses(self.T_base_gripper[mask], self.T_cam_target[mask], self.setup, self.repairs)
