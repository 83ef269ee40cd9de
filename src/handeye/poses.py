"""The validated input of a calibration: :class:`Poses` (checked once at the public door, then
passed inward and trusted)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.motions import SETUPS, Setup, camera_chain
from handeye.validation import check_same_length, check_transforms

__all__ = ["MIN_POSES", "Poses", "check_setup"]

Array = NDArray[np.float64]

#: Poses a calibration needs at least (two motions).
MIN_POSES = 3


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
    C:
        (n, 4, 4) the camera side of the chain, :func:`~handeye.motions.camera_chain`:
        ``T_cam_target`` eye-in-hand, its inverse eye-to-hand.
    """

    T_base_gripper: Array
    T_cam_target: Array
    setup: Setup
    C: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "C", camera_chain(self.T_cam_target, self.setup))

    @classmethod
    def checked(
        cls, T_base_gripper: npt.ArrayLike, T_cam_target: npt.ArrayLike, setup: str
    ) -> Poses:
        """The poses after every check of :mod:`handeye.validation`: shapes, rigid transforms,
        equal lengths, at least :data:`MIN_POSES`, a known setup (InputError otherwise)."""
        checked_setup = check_setup(setup)
        G = check_transforms(T_base_gripper, "T_base_gripper")
        T = check_transforms(T_cam_target, "T_cam_target")
        check_same_length(G, T, "T_base_gripper", "T_cam_target")
        if len(G) < MIN_POSES:
            raise InputError(f"at least 3 poses are needed (2 motions); got {len(G)}")
        return cls(G, T, checked_setup)

    def __len__(self) -> int:
        return len(self.T_base_gripper)

    def take(self, mask: NDArray[np.bool_]) -> Poses:
        """The poses where ``mask`` (n,) is true."""
        return Poses(self.T_base_gripper[mask], self.T_cam_target[mask], self.setup)
