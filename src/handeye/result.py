"""The result of a calibration: :class:`Calibration` (X, Y, residuals, uncertainty,
diagnostics) and its JSON contract (DESIGN.md), and :class:`Frames` (the user's frame names)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from handeye._version import __version__
from handeye.diagnostics import Residuals
from handeye.geometry import quat_from_matrix

__all__ = ["Calibration", "Frames"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Frames:
    """Names of the four frames, as the user's stack calls them (used by exports)."""

    base: str = "base"
    gripper: str = "gripper"
    camera: str = "camera"
    target: str = "target"

    def of_X(self, setup: str) -> tuple[str, str]:
        """(parent, child) of X: gripper->camera (eye-in-hand) or gripper->target."""
        return (self.gripper, self.camera if setup == "eye-in-hand" else self.target)

    def of_Y(self, setup: str) -> tuple[str, str]:
        """(parent, child) of Y: base->target (eye-in-hand) or base->camera."""
        return (self.base, self.target if setup == "eye-in-hand" else self.camera)


@dataclass(frozen=True)
class Calibration:
    """The result of :func:`calibrate`.

    Attributes
    ----------
    X, Y:
        (4, 4) transforms in metres (see the module docstring for their frames per setup).
    setup, method:
        As requested.
    frames:
        Frame names.
    residuals:
        Per-pose residuals of the absolute-pose equation (:mod:`handeye.diagnostics.quality`).
    inliers:
        (n,) poses used in the estimate.
    diagnostics:
        Figures of the solve (motions used and excluded, singular values, ...), JSON-ready.
    warnings:
        Human-readable warnings.
    T_base_gripper, T_cam_target:
        (n, 4, 4) the poses the calibration was computed from (after any convention fix), for
        reports and further analysis; not part of the JSON contract.
    covariance_X, covariance_Y:
        (6, 6) covariances in the tangent space, when the method gives them (else ``None``):
        ``X <- (exp([dr]) R_X, t_X + dt)`` with ``(dr, dt)`` in radians and metres, rotations
        about the parent frame's axes (gripper for X, base for Y). Entries are NaN for the parts
        the motions do not determine.
    """

    X: Array
    Y: Array
    setup: str
    method: str
    frames: Frames
    residuals: Residuals
    inliers: NDArray[np.bool_]
    diagnostics: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    covariance_X: Array | None = None
    covariance_Y: Array | None = None
    T_base_gripper: Array | None = field(default=None, repr=False)
    T_cam_target: Array | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The JSON contract of DESIGN.md (keys may be added, never renamed or removed)."""
        return {
            "handeye_version": __version__,
            "setup": self.setup,
            "method": self.method,
            "X": _transform_dict(self.X, *self.frames.of_X(self.setup), self.covariance_X),
            "Y": _transform_dict(self.Y, *self.frames.of_Y(self.setup), self.covariance_Y),
            "residuals": {
                "rotation_deg": {
                    "rms": self.residuals.rotation_rms_deg,
                    "per_pose": self.residuals.rotation_deg.tolist(),
                },
                "translation_mm": {
                    "rms": self.residuals.translation_rms_mm,
                    "per_pose": self.residuals.translation_mm.tolist(),
                },
            },
            "inliers": self.inliers.tolist(),
            "diagnostics": _jsonable(self.diagnostics),
            "warnings": list(self.warnings),
        }

    def __str__(self) -> str:
        (xp, xc), (yp, yc) = self.frames.of_X(self.setup), self.frames.of_Y(self.setup)
        lines = [f"handeye calibration ({self.setup}, method {self.method})"]
        for label, T, parent, child, cov in (
            ("X", self.X, xp, xc, self.covariance_X),
            ("Y", self.Y, yp, yc, self.covariance_Y),
        ):
            t = 1e3 * T[:3, 3]
            q = quat_from_matrix(T[:3, :3])
            lines.append(
                f"  {label} = T_{parent}_{child}: t = [{t[0]:.2f}, {t[1]:.2f}, {t[2]:.2f}] mm, "
                f"q_wxyz = [{q[0]:.5f}, {q[1]:.5f}, {q[2]:.5f}, {q[3]:.5f}]"
            )
            if cov is not None:
                sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
                rot = (
                    "not determined"
                    if np.isnan(sd[:3]).any()
                    else ("[" + ", ".join(f"{v:.3f}" for v in np.degrees(sd[:3])) + "] deg")
                )
                trans = (
                    "not determined"
                    if np.isnan(sd[3:]).any()
                    else ("[" + ", ".join(f"{v:.2f}" for v in 1e3 * sd[3:]) + "] mm")
                )
                lines.append(f"      1 sigma: rotation {rot}, translation {trans}")
        lines.append(
            f"  residuals: {self.residuals.rotation_rms_deg:.3f} deg, "
            f"{self.residuals.translation_rms_mm:.2f} mm RMS over {int(self.inliers.sum())} poses"
        )
        lines.extend(f"  warning: {w}" for w in self.warnings)
        return "\n".join(lines)


def _transform_dict(T: Array, parent: str, child: str, cov: Array | None) -> dict[str, Any]:
    std_rot = std_trans = None
    if cov is not None:
        sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        if np.all(np.isfinite(sd[:3])):
            std_rot = np.degrees(sd[:3]).tolist()
        if np.all(np.isfinite(sd[3:])):
            std_trans = (1e3 * sd[3:]).tolist()
    return {
        "parent": parent,
        "child": child,
        "matrix": T.tolist(),
        "translation_m": T[:3, 3].tolist(),
        "quaternion_wxyz": quat_from_matrix(T[:3, :3]).tolist(),
        "std_rotation_deg": std_rot,
        "std_translation_mm": std_trans,
    }


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value
