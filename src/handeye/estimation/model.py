"""The noise model of the measurements (radians and metres inside; degrees and millimetres only
through the named constructors and :meth:`NoiseModel.describe`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np
from numpy.typing import NDArray

from handeye.errors import InputError

__all__ = ["LOSSES", "Loss", "NoiseModel", "check_loss"]

Array = NDArray[np.float64]

#: Robust loss of a maximum-likelihood fit on the squared Mahalanobis distances ``s``: none
#: (Gaussian, ``s/2``), Huber or Cauchy (heavy tails).
Loss = Literal["none", "huber", "cauchy"]
LOSSES: tuple[Loss, ...] = get_args(Loss)


def check_loss(loss: str) -> Loss:
    """``loss`` as a :data:`Loss` (InputError when it is none)."""
    if loss not in LOSSES:
        raise InputError(f"unknown robust loss {loss!r}; expected one of: {', '.join(LOSSES)}")
    return loss


@dataclass(frozen=True)
class NoiseModel:
    """1-sigma noise per axis of the robot's and the camera's poses: rotations in radians (in the
    pose's own frame), translations in metres (in the parent frame)."""

    robot_rotation: float
    robot_translation: float
    camera_rotation: float
    camera_translation: float

    @classmethod
    def from_degrees_mm(
        cls,
        robot_rotation_deg: float,
        robot_translation_mm: float,
        camera_rotation_deg: float,
        camera_translation_mm: float,
    ) -> NoiseModel:
        """Build from degrees and millimetres (e.g. robot 0.02 deg / 0.2 mm)."""
        return cls(
            float(np.radians(robot_rotation_deg)),
            robot_translation_mm / 1e3,
            float(np.radians(camera_rotation_deg)),
            camera_translation_mm / 1e3,
        )

    def as_array(self) -> Array:
        """``(robot_rotation, robot_translation, camera_rotation, camera_translation)``."""
        return np.array(
            [
                self.robot_rotation,
                self.robot_translation,
                self.camera_rotation,
                self.camera_translation,
            ]
        )

    @classmethod
    def from_array(cls, s: Array) -> NoiseModel:
        return cls(float(s[0]), float(s[1]), float(s[2]), float(s[3]))

    def checked(self) -> NoiseModel:
        """Self, after checking every level is finite and positive (InputError otherwise)."""
        s = self.as_array()
        if not np.all(np.isfinite(s) & (s > 0)):
            names = ["robot_rotation", "robot_translation", "camera_rotation", "camera_translation"]
            bad = [
                f"{k}={float(v)!r}"
                for k, v in zip(names, s, strict=True)
                if not (np.isfinite(v) and v > 0)
            ]
            raise InputError(f"noise levels must be positive and finite; got {', '.join(bad)}")
        return self

    def to_dict(self) -> dict[str, float]:
        """Degrees and millimetres, named so."""
        s = self.as_array()
        return {
            "robot_rotation_deg": float(np.degrees(s[0])),
            "robot_translation_mm": float(1e3 * s[1]),
            "camera_rotation_deg": float(np.degrees(s[2])),
            "camera_translation_mm": float(1e3 * s[3]),
        }

    def describe(self) -> str:
        d = self.to_dict()
        return (
            f"robot {d['robot_rotation_deg']:.4f} deg / {d['robot_translation_mm']:.3f} mm, "
            f"camera {d['camera_rotation_deg']:.4f} deg / {d['camera_translation_mm']:.3f} mm "
            "(1 sigma per axis)"
        )
