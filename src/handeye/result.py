"""The result of a calibration: :class:`Calibration` (X, Y, residuals, uncertainty, the typed
records) and its JSON contract (docs/formats.md), and :class:`Frames` (the user's frame names)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Protocol, cast

import numpy as np
from numpy.typing import NDArray

from handeye._version import __version__
from handeye.diagnostics import Residuals
from handeye.diagnostics.doctor import Diagnosis
from handeye.frames import check_frame_name
from handeye.geometry import quat_from_matrix
from handeye.motions import Setup
from handeye.records import (
    ClosedFormSummary,
    CornerRefinement,
    NoiseLevels,
    Observability,
    Refinement,
    RobotModel,
    ScaleEstimate,
    Screening,
    TimeAlignment,
    Uncertainty,
    jsonable,
    standard_deviations,
)

__all__ = ["Calibration", "CalibrationResult", "Frames", "standard_deviations"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Frames:
    """Names of the four frames, as the user's stack calls them (used by exports); each is
    checked by :func:`handeye.frames.check_frame_name` (InputError naming the field)."""

    base: str = "base"
    gripper: str = "gripper"
    camera: str = "camera"
    target: str = "target"

    def __post_init__(self) -> None:
        for name in ("base", "gripper", "camera", "target"):
            check_frame_name(getattr(self, name), f"Frames.{name}")

    def of_X(self, setup: Setup) -> tuple[str, str]:
        """(parent, child) of X: gripper->camera (eye-in-hand) or gripper->target."""
        return (self.gripper, self.camera if setup == "eye-in-hand" else self.target)

    def of_Y(self, setup: Setup) -> tuple[str, str]:
        """(parent, child) of Y: base->target (eye-in-hand) or base->camera."""
        return (self.base, self.target if setup == "eye-in-hand" else self.camera)


class CalibrationResult(Protocol):
    """What the report and the exports read of a result, from poses (:class:`Calibration`) or
    from images (:class:`handeye.vision.ImageCalibration`, which has a Calibration)."""

    @property
    def calibration(self) -> Calibration:
        """The pose-level part: X, Y, residuals, covariances, warnings and records."""

    @property
    def final_fit(self) -> Refinement | None:
        """The fit that gave X and Y (on the poses, or on the board corners), if any."""

    @property
    def corner_refinement(self) -> CornerRefinement | None:
        """The model of a refinement on board corners, if there was one."""

    def to_dict(self) -> dict[str, Any]:
        """The JSON contract."""


@dataclass(frozen=True)
class Calibration:
    """The result of :func:`calibrate`, built once and never changed.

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
    warnings:
        Human-readable warnings.
    covariance_X, covariance_Y:
        (6, 6) covariances in the tangent space, when the method gives them (else ``None``):
        ``X <- (exp([dr]) R_X, t_X + dt)`` with ``(dr, dt)`` in radians and metres, rotations
        about the parent frame's axes (gripper for X, base for Y). Entries are NaN for the parts
        the motions do not determine.
    T_base_gripper, T_cam_target:
        (n, 4, 4) the poses the calibration was computed from (after any convention fix), for
        reports and further analysis; not part of the JSON contract.
    doctor:
        The convention doctor's report (``auto``), else None.
    screening:
        The robust steps of ``auto`` (outliers, pre-filter, RANSAC), else None.
    closed_form:
        The closed-form solve: the method's own, or ``auto``'s start.
    observability:
        What the motions determine (``auto``), else None.
    noise:
        The noise levels of the fit (``auto``), else None.
    refinement:
        The maximum-likelihood fit (``auto``), else None.
    uncertainty:
        Which covariance ``covariance_X`` and ``covariance_Y`` are and the model-adequacy test
        (``auto``), else None.
    scale:
        The camera translation scale (``auto``), else None (1 by construction).
    time_alignment:
        How a robot stream and a camera stream were aligned in time (:mod:`handeye.streams`),
        else None.
    robot_model:
        The robot's error model chosen from the joint readings (:mod:`handeye.robot_model`),
        else None.
    """

    X: Array
    Y: Array
    setup: Setup
    method: str
    frames: Frames
    residuals: Residuals
    inliers: NDArray[np.bool_]
    warnings: tuple[str, ...] = ()
    covariance_X: Array | None = None
    covariance_Y: Array | None = None
    T_base_gripper: Array | None = field(default=None, repr=False)
    T_cam_target: Array | None = field(default=None, repr=False)
    doctor: Diagnosis | None = field(default=None, repr=False)
    screening: Screening | None = field(default=None, repr=False)
    closed_form: ClosedFormSummary | None = field(default=None, repr=False)
    observability: Observability | None = field(default=None, repr=False)
    noise: NoiseLevels | None = field(default=None, repr=False)
    refinement: Refinement | None = field(default=None, repr=False)
    uncertainty: Uncertainty | None = field(default=None, repr=False)
    scale: ScaleEstimate | None = field(default=None, repr=False)
    time_alignment: TimeAlignment | None = field(default=None, repr=False)
    robot_model: RobotModel | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "warnings", tuple(self.warnings))

    @property
    def calibration(self) -> Calibration:
        """Itself: the pose-level part (see :class:`CalibrationResult`)."""
        return self

    @property
    def final_fit(self) -> Refinement | None:
        """The fit that gave X and Y: the maximum likelihood on the poses (``auto``)."""
        return self.refinement

    @property
    def corner_refinement(self) -> CornerRefinement | None:
        """None: no refinement on board corners (see :class:`CalibrationResult`)."""
        return None

    @property
    def n_poses(self) -> int:
        """The number of poses calibrated from."""
        return len(self.inliers)

    @property
    def diagnostics(self) -> dict[str, Any]:
        """The figures of the solve as in the JSON contract (``to_dict()["diagnostics"]``):
        rendered from the records, read-only (a new dict on each access)."""
        d: dict[str, Any] = {"n_poses": self.n_poses}
        if self.screening is not None:
            d.update(self.screening.to_dict())
        if self.closed_form is not None and self.observability is None:
            d.update(self.closed_form.method_dict())
        if self.closed_form is not None and self.observability is not None:
            obs = self.observability
            d["closed_form"] = {
                "solver": self.closed_form.solver,
                "singular_values": self.closed_form.singular_values,
                "rank_deficiency": obs.rank_deficiency,
                "rotation_axis": obs.axis,
            }
        if self.observability is not None:
            d["unobservable"] = list(self.observability.unobservable)
        if self.noise is not None:
            d["noise"] = self.noise.to_dict()
        if self.refinement is not None:
            d["maximum_likelihood"] = self.refinement.to_dict()
        if self.doctor is not None:
            d["doctor"] = self.doctor.to_dict()
        return cast(dict[str, Any], jsonable(d))

    def with_warnings(self, *notes: str) -> Calibration:
        """A copy with ``notes`` appended to the warnings (e.g. fixes applied before)."""
        return replace(self, warnings=(*self.warnings, *notes))

    def to_dict(self) -> dict[str, Any]:
        """The JSON contract of docs/formats.md (keys may be added, never renamed or removed)."""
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
            **self._model_dict(),
            "diagnostics": self.diagnostics,
            "warnings": list(self.warnings),
            **(self.time_alignment.to_dict() if self.time_alignment is not None else {}),
        }

    def _model_dict(self) -> dict[str, Any]:
        """The optional top-level keys: ``uncertainty``, ``scale`` and ``robot_model``."""
        out: dict[str, Any] = {}
        if self.uncertainty is not None:
            out["uncertainty"] = jsonable(self.uncertainty.to_dict())
        if self.scale is not None:
            out["scale"] = self.scale.to_dict()
        if self.robot_model is not None:
            out["robot_model"] = self.robot_model.to_dict()
        return out

    def __repr__(self) -> str:
        """One line: setup, method, poses (inliers), residual RMS and the translation of X (mm);
        ``str()`` (``print``) is the full summary."""
        t = 1e3 * self.X[:3, 3]
        return (
            f"<Calibration {self.setup}, method {self.method}, {int(self.inliers.sum())} of "
            f"{self.n_poses} poses, residuals {self.residuals.rotation_rms_deg:.3f} deg / "
            f"{self.residuals.translation_rms_mm:.2f} mm RMS, "
            f"X.t = [{t[0]:.2f}, {t[1]:.2f}, {t[2]:.2f}] mm>"
        )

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
                kind = f" ({self.uncertainty.kind})" if self.uncertainty is not None else ""
                lines.append(f"      1 sigma{kind}: rotation {rot}, translation {trans}")
        if self.scale is not None and self.scale.source == "estimated":
            std = f" \u00b1 {self.scale.std:.5f}" if self.scale.std is not None else ""
            lines.append(f"  camera translation scale: {self.scale.value:.5f}{std} m per unit")
        if self.robot_model is not None:
            lines.append(f"  robot model ({self.robot_model.mode}): {self.robot_model.summary()}")
        if self.uncertainty is not None and self.uncertainty.note:
            lines.append(f"  uncertainty: {self.uncertainty.note}")
        lines.append(
            f"  residuals: {self.residuals.rotation_rms_deg:.3f} deg, "
            f"{self.residuals.translation_rms_mm:.2f} mm RMS over {int(self.inliers.sum())} poses"
        )
        lines.extend(f"  warning: {w}" for w in self.warnings)
        return "\n".join(lines)


def _transform_dict(T: Array, parent: str, child: str, cov: Array | None) -> dict[str, Any]:
    std_rot, std_trans = standard_deviations(cov)
    return {
        "parent": parent,
        "child": child,
        "matrix": T.tolist(),
        "translation_m": T[:3, 3].tolist(),
        "quaternion_wxyz": quat_from_matrix(T[:3, :3]).tolist(),
        "std_rotation_deg": std_rot,
        "std_translation_mm": std_trans,
    }
