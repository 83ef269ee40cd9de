"""The result of :func:`~handeye.vision.pipeline.calibrate_from_images`:
:class:`ImageCalibration` (a :class:`~handeye.result.Calibration` and the camera, the board and
every image, as typed records) and its JSON contract (docs/formats.md).

``to_dict()`` gives the Calibration's keys and:

- ``intrinsics``: ``K``, ``dist``, ``image_size``, ``model`` of the camera used in the end (refined
  through the chain when ``refined_through_chain``), ``rms`` (the per-corner RMS of the intrinsic
  calibration itself: ``cv2.calibrateCamera``'s, or a given file's, else null), ``source``
  (``"calibrated"`` or ``"given"``) and, when refined, ``before_refinement`` (``K``, ``dist``);
- ``reprojection_px``: ``rms`` over the used images' corners and ``per_image`` (null for an image
  not used), ``corners``;
- ``images``: one :class:`ImageRecord` each;
- ``board``: the board's SPEC;

and under ``diagnostics``, after the pose-based start's keys (its fit as
``start_maximum_likelihood``): ``pipeline``, ``selection``, and for a refinement on the corners
``refinement`` (:class:`~handeye.records.CornerRefinement`) and ``maximum_likelihood``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal, cast

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.diagnostics import Residuals
from handeye.diagnostics.quality import predicted_camera_poses
from handeye.estimation.model import check_loss
from handeye.estimation.reprojection import Corners, ReprojectionFit, chain_reprojection, scaled
from handeye.geometry.camera import project
from handeye.motions import Setup
from handeye.records import (
    CornerRefinement,
    Refinement,
    RobotModel,
    jsonable,
    standard_deviations,
)
from handeye.result import Calibration, Frames
from handeye.vision.boards import parse_board
from handeye.vision.intrinsics import Intrinsics

__all__ = [
    "CORNER_FIT_ON",
    "CameraRecord",
    "CornerAdequacy",
    "ImageCalibration",
    "ImageRecord",
    "IntrinsicsShare",
    "ModelChoice",
    "SelectionSummary",
    "corner_cost",
    "corner_fit",
    "corner_refinement",
]

Array = NDArray[np.float64]

#: What the refinement on the corners is fitted on (``maximum_likelihood.on``).
CORNER_FIT_ON = "board corners through the robot chain"
#: What ``reprojection_px`` measures.
REPROJECTION_MEASURE = (
    "board corners projected through the robot chain with the measured robot poses"
)


@dataclass(frozen=True, eq=False)
class ImageRecord:
    """What became of one image.

    Attributes
    ----------
    name, path:
        The image file.
    T_base_gripper:
        (4, 4) the robot pose it pairs with.
    used:
        Whether its corners are in the calibration.
    reason:
        Why not ("" when used).
    corners:
        Number of detected corners.
    ordering_deg, ippe_solution:
        The chosen candidate: its corner ordering (degrees from the detected one) and IPPE
        solution index (None without a chosen candidate).
    candidates:
        Number of pose candidates (and how many were eligible, see
        :mod:`handeye.vision.selection`).
    pnp_rms_px:
        Reprojection RMS of the chosen candidate's own pose (pixels).
    chain_rms_px:
        RMS of its corners projected through the robot chain (pixels): the fit for a used image,
        a prediction for one left out.
    consistency_mm:
        RMS distance of the board's corners between the chosen pose and the pose-based start's
        chain prediction (millimetres).
    T_cam_target:
        (4, 4) the chosen candidate's pose, or None.
    ids, image_points:
        The detected corners in the chosen ordering (ids into ``board.object_points``).
    """

    name: str
    path: str
    T_base_gripper: Array
    used: bool
    reason: str = ""
    corners: int = 0
    ordering_deg: int | None = None
    ippe_solution: int | None = None
    candidates: int = 0
    eligible: int = 0
    pnp_rms_px: float = math.nan
    chain_rms_px: float = math.nan
    consistency_mm: float = math.nan
    T_cam_target: Array | None = field(default=None, repr=False)
    ids: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64), repr=False)
    image_points: Array = field(default_factory=lambda: np.zeros((0, 2)), repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (NaN as null)."""

        def num(x: float) -> float | None:
            return None if math.isnan(x) else float(x)

        return {
            "name": self.name,
            "used": self.used,
            "reason": self.reason or None,
            "corners": self.corners,
            "ordering_deg": self.ordering_deg,
            "ippe_solution": self.ippe_solution,
            "candidates": self.candidates,
            "eligible_candidates": self.eligible,
            "pnp_rms_px": num(self.pnp_rms_px),
            "chain_rms_px": num(self.chain_rms_px),
            "consistency_mm": num(self.consistency_mm),
        }


@dataclass(frozen=True)
class CameraRecord:
    """The camera of a calibration from images: the ``intrinsics`` used in the end (refined
    through the chain when ``refined``), the ``initial`` ones (given, or calibrated from the
    images: their ``rms`` is the intrinsic calibration's) and their ``source``."""

    intrinsics: Intrinsics
    initial: Intrinsics
    source: Literal["given", "calibrated"]
    refined: bool

    def to_dict(self) -> dict[str, Any]:
        """``intrinsics`` of the JSON contract."""
        out = self.intrinsics.to_dict()
        out.update(rms=self.initial.rms, source=self.source, refined_through_chain=self.refined)
        if self.refined:
            out["before_refinement"] = {
                "K": self.initial.K.tolist(),
                "dist": self.initial.dist.tolist(),
            }
        return out


@dataclass(frozen=True)
class IntrinsicsShare:
    r"""The intrinsics' share of the covariance of (X, Y) of a corner model that HOLDS them:
    ``G_K C_K G_K^T`` (12, 12), ``G_K`` the refinement's sensitivity to the intrinsics
    (:func:`~handeye.estimation.reprojection.intrinsics_sensitivity`), ``C_K`` their full
    covariance from their own calibration on the same images
    (:attr:`~handeye.vision.intrinsics.Intrinsics.covariance`); whether it is ``included`` in
    the reported covariance and why (``reason``). Not included (and None) when the intrinsics
    are given (taken as exact) or refined (their uncertainty is then in the fit's own
    covariance). JSON ``intrinsics.share``."""

    included: bool
    reason: str
    share: Array | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"included": self.included, "reason": self.reason}
        if self.share is not None:
            for name, b in (("X", slice(0, 6)), ("Y", slice(6, 12))):
                rot, trans = standard_deviations(self.share[b, b])
                out[name] = {"std_rotation_deg": rot, "std_translation_mm": trans}
        return out


@dataclass(frozen=True)
class SelectionSummary:
    """The choice of pose candidates by the robot: medians over the used images of the screw
    congruence (degrees) and of the distance of the chosen pose from the chain's prediction
    (millimetres)."""

    congruence_deg_median: float
    consistency_mm_median: float

    @classmethod
    def of(cls, congruence_deg: Array, distance_m: Array) -> SelectionSummary:
        return cls(float(np.median(congruence_deg)), 1e3 * float(np.median(distance_m)))

    def to_dict(self) -> dict[str, float]:
        return {
            "congruence_deg_median": self.congruence_deg_median,
            "consistency_mm_median": self.consistency_mm_median,
        }


@dataclass(frozen=True)
class CornerAdequacy:
    r"""Whether the corners' errors through the chain are what the corner model predicts.

    The images' own poses (PnP) fit their corners with the fewest assumptions: their errors give
    the pixel noise, ``pnp_sigma_px^2 = SSE_pnp / (2 m - 6 n)`` (m corners, n images, 6 pose
    parameters an image). Through the robot chain with the MEASURED robot poses the model
    predicts ``predicted_sigma_px^2 = pnp_sigma_px^2 + v_robot``, with ``v_robot`` the robot's
    noise levels propagated to the pixels (0 with the robot held exact); the chain shows
    ``chain_sigma_px^2 = SSE_chain / (2 m - p)`` (p global parameters determined). The model fits
    while ``ratio = chain_sigma_px / predicted_sigma_px`` is within ``bound``; a ``ratio`` beyond
    ``failed_ratio`` (and a chain RMS beyond a few pixels) is a failed fit, not a model off."""

    pnp_rms_px: float
    chain_rms_px: float
    pnp_sigma_px: float
    chain_sigma_px: float
    predicted_sigma_px: float
    dof_pnp: int
    dof_chain: int
    bound: float

    @property
    def ratio(self) -> float:
        return self.chain_sigma_px / max(self.predicted_sigma_px, 1e-12)

    @property
    def adequate(self) -> bool:
        return bool(self.ratio <= self.bound)

    def to_dict(self) -> dict[str, Any]:
        return {
            "pnp_rms_px": self.pnp_rms_px,
            "chain_rms_px": self.chain_rms_px,
            "pnp_sigma_px": self.pnp_sigma_px,
            "chain_sigma_px": self.chain_sigma_px,
            "predicted_sigma_px": self.predicted_sigma_px,
            "dof_pnp": self.dof_pnp,
            "dof_chain": self.dof_chain,
            "ratio": self.ratio,
            "bound": self.bound,
            "adequate": self.adequate,
        }


@dataclass(frozen=True)
class ModelChoice:
    """The corner model chosen by held-out prediction: each candidate's held-out corner RMS
    (pixels; ``held_out_rms_px``, the table of ``CornerRefinement.model_selection``), its
    difference from the chosen one and the standard error of that difference (pixels), the
    ``chosen`` label, ``why`` in words and the ``method`` of the cross-validation."""

    held_out_rms_px: Mapping[str, float]
    difference_px: Mapping[str, float]
    standard_error_px: Mapping[str, float]
    chosen: str
    why: str
    method: str
    rechosen: Mapping[int, str] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The keys added to ``diagnostics.refinement.model_selection``; ``rechosen``: the
        images (indices among the used ones) without which the rule chooses another model."""
        return {
            "chosen": self.chosen,
            "why": self.why,
            "method": self.method,
            "difference_px": dict(self.difference_px),
            "standard_error_px": dict(self.standard_error_px),
            "rechosen": [{"image": v, "chosen": c} for v, c in sorted(self.rechosen.items())],
        }


@dataclass(frozen=True)
class ImageCalibration:
    """The result of :func:`~handeye.vision.pipeline.calibrate_from_images`.

    The Calibration's poses (``T_base_gripper``, ``T_cam_target``, ``residuals``, ``inliers``) are
    those of the used images, in order; ``covariance_X``/``covariance_Y`` are the refinement's
    (with the robot fixed they count the corners' error alone); its records (doctor, screening,
    noise, fit...) are the pose-based start's. The Calibration's attributes read through
    (``cal.X``, ``cal.setup``, ...). With joint readings and the link model chosen
    (:attr:`robot_model`), the robot poses (of the Calibration and of the image records) are
    the corrected flange poses the refinement on the corners took.

    Attributes
    ----------
    calibration:
        The pose-level part.
    camera:
        The intrinsics used, initial, their source and whether refined.
    board:
        The board's SPEC (resolved).
    images:
        One :class:`ImageRecord` per image, in order.
    reprojection_rms_px:
        Corner RMS through the robot chain over the used images.
    selection:
        The choice of pose candidates.
    corner_refinement:
        The model of the refinement on the corners, when there was one.
    corner_fit:
        Its convergence and cost.
    fit:
        The refinement itself, when there was one.
    adequacy:
        The chain's corner errors against the model's prediction (:class:`CornerAdequacy`).
    model_choice:
        How the corner model was chosen (:class:`ModelChoice`), when by cross-validation.
    intrinsics_share:
        The intrinsics' share of the covariance of X and Y (:class:`IntrinsicsShare`), when
        there was a refinement.
    """

    calibration: Calibration
    camera: CameraRecord
    board: str
    images: tuple[ImageRecord, ...]
    reprojection_rms_px: float
    selection: SelectionSummary
    corner_refinement: CornerRefinement | None = None
    corner_fit: Refinement | None = None
    fit: ReprojectionFit | None = field(default=None, repr=False)
    adequacy: CornerAdequacy | None = None
    model_choice: ModelChoice | None = None
    intrinsics_share: IntrinsicsShare | None = None

    # --- the Calibration's attributes -----------------------------------------------------------
    @property
    def X(self) -> Array:
        return self.calibration.X

    @property
    def Y(self) -> Array:
        return self.calibration.Y

    @property
    def setup(self) -> Setup:
        return self.calibration.setup

    @property
    def method(self) -> str:
        return self.calibration.method

    @property
    def frames(self) -> Frames:
        return self.calibration.frames

    @property
    def residuals(self) -> Residuals:
        return self.calibration.residuals

    @property
    def inliers(self) -> NDArray[np.bool_]:
        return self.calibration.inliers

    @property
    def warnings(self) -> tuple[str, ...]:
        return self.calibration.warnings

    @property
    def covariance_X(self) -> Array | None:
        return self.calibration.covariance_X

    @property
    def covariance_Y(self) -> Array | None:
        return self.calibration.covariance_Y

    @property
    def T_base_gripper(self) -> Array | None:
        return self.calibration.T_base_gripper

    @property
    def T_cam_target(self) -> Array | None:
        return self.calibration.T_cam_target

    @property
    def robot_model(self) -> RobotModel | None:
        """The robot's error model chosen from the joint readings on the pose-based start
        (:mod:`handeye.robot_model`), None without joints; with the link model chosen, the
        robot poses of the result are the corrected flange poses, the link errors held at
        their pose-level estimate in the refinement on the corners."""
        return self.calibration.robot_model

    @property
    def final_fit(self) -> Refinement | None:
        """The fit that gave X and Y: the refinement on the corners (None for a closed form)."""
        return self.corner_fit

    # --- the camera -----------------------------------------------------------------------------
    @property
    def intrinsics(self) -> Intrinsics:
        """The camera used in the end (refined through the chain when ``intrinsics_refined``)."""
        return self.camera.intrinsics

    @property
    def initial_intrinsics(self) -> Intrinsics:
        """The camera before the refinement: given, or calibrated from the images."""
        return self.camera.initial

    @property
    def intrinsics_source(self) -> str:
        """``"given"`` or ``"calibrated"`` (from these images)."""
        return self.camera.source

    @property
    def intrinsics_refined(self) -> bool:
        """Whether the refinement estimated the intrinsics too."""
        return self.camera.refined

    @property
    def used(self) -> NDArray[np.bool_]:
        """(n_images,) which images are in the calibration."""
        return np.array([r.used for r in self.images], dtype=bool)

    @property
    def board_scale(self) -> float:
        """The board scale the result uses (object points times it are metric): 1 unless
        estimated (``scale``)."""
        sc = self.calibration.scale
        return 1.0 if sc is None else float(sc.value)

    def predicted_corners(self, index: int, ids: npt.ArrayLike | None = None) -> Array:
        """Pixels (k, 2) of the board's corners ``ids`` (default: those detected in the image,
        else all) in image ``index``, projected through the robot chain from its measured robot
        pose; NaN for corners behind the camera (a fisheye's: beyond its image, never NaN)."""
        record = self.images[index]
        board = parse_board(self.board)
        if ids is None:
            ids = record.ids if len(record.ids) else board.ids
        o = self.board_scale * board.object_points[np.asarray(ids, dtype=np.int64)]
        P = predicted_camera_poses(record.T_base_gripper[None], self.X, self.Y, self.setup)[0]
        p = o @ P[:3, :3].T + P[:3, 3]
        camera = self.intrinsics
        if camera.model == "equidistant":
            return project(p, camera.K, camera.dist, camera.model)
        uv = project(np.where(p[:, 2:] > 0, p, 1.0), camera.K, camera.dist)
        return np.where(p[:, 2:] > 0, uv, np.nan)

    @property
    def diagnostics(self) -> dict[str, Any]:
        """``to_dict()["diagnostics"]``: the pose-based start's figures (its fit as
        ``start_maximum_likelihood``), then ``pipeline``, ``selection`` and, for the refinement
        on the corners, ``refinement`` and ``maximum_likelihood``."""
        start = self.calibration
        d = replace(start, refinement=None).diagnostics
        if start.refinement is not None:
            d["start_maximum_likelihood"] = start.refinement.to_dict()
        d["pipeline"] = "images"
        d["selection"] = self.selection.to_dict()
        if self.corner_refinement is not None:
            d["refinement"] = self.corner_refinement.to_dict()
            if self.model_choice is not None:
                d["refinement"].setdefault("model_selection", {}).update(
                    self.model_choice.to_dict()
                )
        if self.corner_fit is not None:
            d["maximum_likelihood"] = self.corner_fit.to_dict()
        return cast(dict[str, Any], jsonable(d))

    def to_dict(self) -> dict[str, Any]:
        """The JSON contract with the image fields (docs/formats.md)."""
        d = self.calibration.to_dict()
        d["diagnostics"] = self.diagnostics
        d["intrinsics"] = self.camera.to_dict()
        if self.intrinsics_share is not None:
            d["intrinsics"]["share"] = self.intrinsics_share.to_dict()
        d["reprojection_px"] = {
            "rms": self.reprojection_rms_px,
            "per_image": [r.chain_rms_px if r.used else None for r in self.images],
            "corners": int(sum(r.corners for r in self.images if r.used)),
            "measure": REPROJECTION_MEASURE,
        }
        if self.adequacy is not None:
            d["reprojection_px"]["adequacy"] = self.adequacy.to_dict()
        d["board"] = self.board
        d["images"] = [r.to_dict() for r in self.images]
        return d

    def __str__(self) -> str:
        lines = str(self.calibration).splitlines()
        at = next((k for k, line in enumerate(lines) if line.startswith("  warning:")), len(lines))
        i, c = self.intrinsics, self.initial_intrinsics
        origin = (
            f"calibrated from the images, RMS {c.rms:.3f} px"
            if self.intrinsics_source == "calibrated" and c.rms is not None
            else self.intrinsics_source
        )
        refined = "; refined through the chain" if self.intrinsics_refined else ""
        extra = [
            f"  intrinsics ({i.model}, {origin}{refined}): fx {i.fx:.2f}, fy {i.fy:.2f}, "
            f"cx {i.cx:.2f}, cy {i.cy:.2f} px, {i.image_size[0]}x{i.image_size[1]}"
        ]
        used = [r for r in self.images if r.used]
        extra.append(
            f"  corners through the robot chain: RMS {self.reprojection_rms_px:.3f} px over "
            f"{len(used)} of {len(self.images)} images ({sum(r.corners for r in used)} corners)"
        )
        if self.adequacy is not None:
            a = self.adequacy
            extra.append(
                f"  model adequacy: corners through the chain {a.chain_sigma_px:.3f} px 1 sigma "
                f"against {a.predicted_sigma_px:.3f} px predicted (PnP {a.pnp_sigma_px:.3f} px): "
                f"ratio {a.ratio:.2f}, bound {a.bound:.2f}, "
                + ("fits" if a.adequate else "does not fit")
            )
        if self.model_choice is not None:
            extra.append(f"  corner model: {self.model_choice.chosen} ({self.model_choice.why})")
        extra.extend(f"  not used: {r.name} ({r.reason})" for r in self.images if not r.used)
        return "\n".join(lines[:at] + extra + lines[at:])


def corner_refinement(
    fit: ReprojectionFit | None,
    robot_noise: tuple[float, float] | str,
    loss: str,
    refine_intrinsics: bool,
    model_selection: dict[str, float],
) -> CornerRefinement | None:
    """The record of the refinement on the corners (None without one)."""
    if fit is None:
        return None
    free = fit.robot_model != "fixed"
    return CornerRefinement(
        robot_noise=robot_noise,
        robot_model=fit.robot_model,
        refine_intrinsics=refine_intrinsics,
        loss=check_loss(loss),
        pixel_sigma=fit.pixel_sigma,
        robot_rotation_sigma=fit.robot_rotation_sigma if free else None,
        robot_translation_sigma=fit.robot_translation_sigma if free else None,
        model_selection=dict(model_selection),
    )


def corner_fit(
    fit: ReprojectionFit | None, loss: str, data: tuple[Array, Corners, str]
) -> Refinement | None:
    """The convergence and cost (:func:`corner_cost`) of the refinement (None without one)."""
    if fit is None:
        return None
    return Refinement(
        iterations=fit.iterations,
        converged=fit.converged,
        message=fit.message,
        cost=corner_cost(fit, *data),
        loss=check_loss(loss),
        on=CORNER_FIT_ON,
    )


def corner_cost(fit: ReprojectionFit, G: Array, corners: Corners, setup: str) -> float:
    """The Gaussian negative log-likelihood of the refinement at its end (module docstring of
    :mod:`~handeye.estimation.reprojection`): half the whitened sum of squares of the corners
    (at the measured robot poses when fixed, at the estimated ones otherwise) and of the robot."""
    corners = scaled(corners, fit.scale)
    err, _ = chain_reprojection(
        fit.G, corners, fit.K, fit.dist, fit.X, fit.Y, setup=setup, model=fit.model
    )
    cost = 0.5 * float(np.sum(err * err)) / fit.pixel_sigma**2
    if fit.robot_model != "fixed":
        from handeye.geometry import rotvec_from_matrix

        rot = rotvec_from_matrix(np.swapaxes(fit.G[:, :3, :3], -1, -2) @ G[:, :3, :3])
        trans = G[:, :3, 3] - fit.G[:, :3, 3]
        cost += 0.5 * float(np.sum(rot * rot)) / fit.robot_rotation_sigma**2
        cost += 0.5 * float(np.sum(trans * trans)) / fit.robot_translation_sigma**2
    return cost
