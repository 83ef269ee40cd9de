"""Typed records of what a calibration knows besides X and Y, composed into
:class:`~handeye.result.Calibration` (layer 6, beside the result).

Each record is frozen, holds numbers in the units its fields name, and renders its part of the
JSON result (docs/formats.md) with ``to_dict()``; :meth:`Calibration.to_dict
<handeye.result.Calibration.to_dict>` assembles them under ``diagnostics``. The convention
doctor's record is :class:`~handeye.diagnostics.doctor.Diagnosis`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal, cast

import numpy as np
from numpy.typing import NDArray

from handeye.estimation.model import Loss, NoiseModel
from handeye.estimation.uncertainty import (
    adequacy_bound,
    adequacy_statistic,
    floored_jackknife,
    jackknife_covariance,
)
from handeye.motions import Pairing

__all__ = [
    "NOISE_NOTE",
    "ClosedFormSummary",
    "CornerRefinement",
    "LinkBias",
    "NoiseLevels",
    "NoiseSource",
    "Observability",
    "Refinement",
    "RobotModel",
    "ScaleEstimate",
    "Screening",
    "Uncertainty",
    "UncertaintyKind",
    "jsonable",
    "standard_deviations",
    "undetermined_covariance",
]

Array = NDArray[np.float64]

#: Where the noise levels of a fit come from.
NoiseSource = Literal["given", "estimated"]
#: The note on noise levels estimated from poses alone.
NOISE_NOTE = (
    "robot and camera translation noise are not separable from poses alone; their combined "
    "level is estimated and shown split equally"
)


@dataclass(frozen=True)
class NoiseLevels:
    """The noise levels a fit used: ``model`` (radians and metres inside, rendered in degrees and
    millimetres), their ``source`` and a ``note`` on how far the data determines them."""

    source: NoiseSource
    model: NoiseModel
    note: str | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"source": self.source, **self.model.to_dict()}
        if self.note:
            out["note"] = self.note
        return out


@dataclass(frozen=True)
class ClosedFormSummary:
    """A closed-form solve: the ``solver``'s name, the ``singular_values`` of its linear system
    (when it has one) and, for a closed-form method run alone, the motions (AX=XB) or poses
    (AX=YB) ``motions_used`` and ``motions_excluded``, the ``pairing`` (AX=XB) and the solver's
    own figures ``info`` (JSON-ready)."""

    solver: str
    singular_values: Array | None = None
    motions_used: int | None = None
    motions_excluded: int | None = None
    pairing: Pairing | None = None
    info: Mapping[str, Any] = field(default_factory=dict)

    def method_dict(self) -> dict[str, Any]:
        """The flat keys of a closed-form method's ``diagnostics`` (after ``n_poses``)."""
        out: dict[str, Any] = {"solver": self.solver}
        if self.pairing is not None:
            out["pairing"] = self.pairing
        out.update(
            motions_used=self.motions_used,
            motions_excluded=self.motions_excluded,
            singular_values=self.singular_values,
            **self.info,
        )
        return out


@dataclass(frozen=True)
class Observability:
    """What the motions determine: ``rank_deficiency`` (0 when X is determined, 1 for parallel
    rotation axes, 2 for a single screw axis), the common rotation ``axis`` (unit (3,), gripper
    frame; None when determined) and the names of the ``unobservable`` parts."""

    rank_deficiency: int = 0
    axis: Array | None = None
    unobservable: tuple[str, ...] = ()


@dataclass(frozen=True)
class Screening:
    """The robust steps of ``auto``: the final inlier set's ``n_inliers`` and ``outliers``
    (0-based pose indices), the screw-congruence pre-filter's ``congruence_outliers`` and its
    per-pose ``congruence_scores_deg`` (median congruence error over the pose's pairs, degrees),
    and the number of RANSAC ``ransac_hypotheses`` scored."""

    n_inliers: int
    outliers: tuple[int, ...]
    congruence_outliers: tuple[int, ...]
    congruence_scores_deg: Array
    ransac_hypotheses: int

    def to_dict(self) -> dict[str, Any]:
        return {
            "n_inliers": self.n_inliers,
            "outliers": list(self.outliers),
            "congruence_outliers": list(self.congruence_outliers),
            "congruence_scores_deg": self.congruence_scores_deg.tolist(),
            "ransac_hypotheses": self.ransac_hypotheses,
        }


@dataclass(frozen=True)
class Refinement:
    """A maximum-likelihood fit: ``iterations``, whether it ``converged`` and the optimiser's
    ``message``, the final ``cost`` (negative log-likelihood up to a constant), the robust
    ``loss``, and what it was fitted ``on`` when not the poses (e.g. the board corners)."""

    iterations: int
    converged: bool
    message: str
    cost: float
    loss: Loss
    on: str | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {} if self.on is None else {"on": self.on}
        out.update(
            iterations=self.iterations,
            converged=self.converged,
            message=self.message,
            cost=self.cost,
            loss=self.loss,
        )
        return out


@dataclass(frozen=True)
class CornerRefinement:
    """The model of a refinement on board corners through the robot chain: the ``robot_noise``
    asked for (``"fixed"``, ``"estimated"``, ``"auto"`` or (rotation, translation) levels), the
    ``robot_model`` used, whether the intrinsics were refined, the ``loss``, the corners'
    ``pixel_sigma`` (pixels, 1-sigma per coordinate), the robot's levels when it was not held
    fixed (radians, metres) and the held-out corner RMS (pixels) per candidate model when the
    model was chosen by cross-validation."""

    robot_noise: str | tuple[float, float]
    robot_model: str
    refine_intrinsics: bool
    loss: Loss
    pixel_sigma: float
    robot_rotation_sigma: float | None = None
    robot_translation_sigma: float | None = None
    model_selection: Mapping[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        robot_noise = self.robot_noise
        out: dict[str, Any] = {
            "robot_noise": robot_noise if isinstance(robot_noise, str) else list(robot_noise),
            "robot_model": self.robot_model,
            "refine_intrinsics": self.refine_intrinsics,
            "loss": self.loss,
            "pixel_sigma": self.pixel_sigma,
        }
        if self.model_selection:
            out["model_selection"] = {"held_out_rms_px": dict(self.model_selection)}
        if self.robot_rotation_sigma is not None and self.robot_translation_sigma is not None:
            out["robot_rotation_sigma_deg"] = math.degrees(self.robot_rotation_sigma)
            out["robot_translation_sigma_mm"] = 1e3 * self.robot_translation_sigma
        return out


#: Which covariance a result's 1-sigma figures are (the JSON's ``uncertainty.kind``).
UncertaintyKind = Literal["linearised", "sandwich", "jackknife", "bootstrap"]


def standard_deviations(cov: Array | None) -> tuple[list[float] | None, list[float] | None]:
    """1-sigma per axis of a (6, 6) tangent covariance: rotation in degrees and translation in
    millimetres, each None when not given or not determined (a NaN)."""
    std_rot = std_trans = None
    if cov is not None:
        sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        if np.all(np.isfinite(sd[:3])):
            std_rot = np.degrees(sd[:3]).tolist()
        if np.all(np.isfinite(sd[3:])):
            std_trans = (1e3 * sd[3:]).tolist()
    return std_rot, std_trans


def _sigmas(cov_X: Array | None, cov_Y: Array | None) -> dict[str, Any]:
    out = {}
    for name, cov in (("X", cov_X), ("Y", cov_Y)):
        rot, trans = standard_deviations(cov)
        out[name] = {"std_rotation_deg": rot, "std_translation_mm": trans}
    return out


def _block(covariance: Array | None, offset: int) -> Array | None:
    """X's (``offset`` 0) or Y's (6) (6, 6) block of a (12, 12) covariance of (X, Y)."""
    return None if covariance is None else covariance[offset : offset + 6, offset : offset + 6]


def undetermined_covariance(covariance: Array, deficiency: int) -> Array:
    """The (12, 12) covariance of (X, Y) with NaN for the parts fixed by choice (not
    determined): the translations with one rotation axis missing, everything with two."""
    covariance = covariance.copy()
    if deficiency:
        undetermined = [3, 4, 5, 9, 10, 11] + ([0, 1, 2, 6, 7, 8] if deficiency > 1 else [])
        covariance[undetermined, :] = np.nan
        covariance[:, undetermined] = np.nan
    return covariance


@dataclass(frozen=True)
class Uncertainty:
    """Which covariance the reported 1-sigma of X and Y is (``kind``), and the model-adequacy
    test behind the choice (:mod:`handeye.estimation.uncertainty`).

    The test compares the jackknife covariance over the ``n`` views ``over`` (``"poses"`` or
    ``"images"``), which holds whatever the noise, with the linearised one (the inverse
    information, right when the noise model is): ``statistic = tr(S C_jack) / p`` over the ``p``
    determined directions, 1 in expectation when the model holds; the model is ``adequate`` while
    the statistic is within ``bound``. ``linearised`` and ``jackknife`` are both kept: each the
    (12, 12) covariance of (X, Y) in the order of ``handeye.compare.COVARIANCE_PARAMETERS``
    (X's and Y's blocks and their correlations), NaN where the motions do not determine a part;
    ``linearised_X`` and the like are their (6, 6) blocks.

    ``link`` (12, 12; None without it): the share of the robot's link errors that the fit held
    fixed (``G Sigma_E G^T``, :mod:`handeye.robot_model`), added to the covariance of the
    ``kind`` in :attr:`joint`; its 1-sigma are in the JSON's ``robot_model.link_share``.

    ``sandwich`` (12, 12; None without): the leverage-corrected sandwich over the views floored
    at the linearised covariance, the covariance of kind ``sandwich``
    (:func:`~handeye.estimation.kinematics.pose_influence`: the link model's interval)."""

    kind: UncertaintyKind
    over: str
    n: int
    statistic: float
    bound: float
    linearised: Array | None = None
    jackknife: Array | None = None
    note: str | None = None
    link: Array | None = None
    sandwich: Array | None = None

    @property
    def adequate(self) -> bool:
        return bool(self.statistic <= self.bound)

    @property
    def joint(self) -> Array | None:
        """The (12, 12) covariance of (X, Y) of the ``kind`` reported, with the link errors'
        share when there is one."""
        C = {"linearised": self.linearised, "sandwich": self.sandwich}.get(
            self.kind, self.jackknife
        )
        return C if C is None or self.link is None else C + self.link

    @property
    def reported(self) -> tuple[Array | None, Array | None]:
        """The covariances of X and Y of :attr:`joint` (6, 6 each)."""
        return _block(self.joint, 0), _block(self.joint, 6)

    linearised_X = property(lambda self: _block(self.linearised, 0))
    linearised_Y = property(lambda self: _block(self.linearised, 6))
    jackknife_X = property(lambda self: _block(self.jackknife, 0))
    jackknife_Y = property(lambda self: _block(self.jackknife, 6))
    sandwich_X = property(lambda self: _block(self.sandwich, 0))
    sandwich_Y = property(lambda self: _block(self.sandwich, 6))
    link_X = property(lambda self: _block(self.link, 0))
    link_Y = property(lambda self: _block(self.link, 6))

    def with_link_errors(self, share: Array, note: str) -> Uncertainty:
        """This record with the link errors' share ``share`` (12, 12) of (X, Y) added to what
        it reports, and ``note`` (why) appended to its note."""
        return replace(
            self,
            link=share[:12, :12],
            note=f"{self.note}; {note}" if self.note else note,
        )

    @classmethod
    def over_poses(
        cls,
        information: Array,
        covariance: Array,
        leave_one_out: Array,
        deficiency: int = 0,
        *,
        floored: str | None = None,
        influence: Array | None = None,
    ) -> Uncertainty:
        """The test over the poses of a fit of (X, Y): its information and covariance (12, 12)
        and its one-step leave-one-pose-out steps (n, 12); the linearised covariance while the
        model is adequate, else the jackknife over the poses. With ``floored`` (the reason, for
        the note), the jackknife floored at the linearised covariance whatever the test
        (:func:`~handeye.estimation.uncertainty.floored_jackknife`); with ``influence`` too (the
        poses' leverage-corrected influences (n, 12),
        :func:`~handeye.estimation.kinematics.pose_influence`), the sandwich ``sum_v u_v u_v^T``
        floored at it instead, the kind ``sandwich``: the jackknife inflates each pose's residual
        by its leverage twice over, which at few poses and many parameters widens it (the
        floored jackknife stays in the record)."""
        n = len(leave_one_out)
        C_J = jackknife_covariance(leave_one_out)
        statistic, _ = adequacy_statistic(information, C_J, n_fixed=deficiency)
        bound = adequacy_bound(n)
        adequate = statistic <= bound
        sandwich = None
        kind: UncertaintyKind
        if floored:
            C_J = floored_jackknife(covariance, C_J)
            spread = "jackknife"
            if influence is not None:
                sandwich = floored_jackknife(covariance, influence.T @ influence)
                spread = "leverage-corrected sandwich"
            kind = "sandwich" if sandwich is not None else "jackknife"
            note: str | None = (
                f"the reported 1-sigma is the {spread} over the poses floored at the linearised "
                f"covariance: {floored}"
            )
        elif not adequate:
            kind = "jackknife"
            note = (
                f"the poses scatter {statistic:.1f} times more than the noise model predicts "
                f"(bound {bound:.2f} at {n} poses): the reported 1-sigma is the jackknife over "
                "the poses"
            )
        else:
            kind, note = "linearised", None
        lin, jack = (undetermined_covariance(C[:12, :12], deficiency) for C in (covariance, C_J))
        sand = None if sandwich is None else undetermined_covariance(sandwich[:12, :12], deficiency)
        return cls(
            kind=kind,
            over="poses",
            n=n,
            statistic=statistic,
            bound=bound,
            linearised=lin,
            jackknife=jack,
            note=note,
            sandwich=sand,
        )

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "kind": self.kind,
            "adequacy": {
                "over": self.over,
                "n": self.n,
                "statistic": self.statistic,
                "bound": self.bound,
                "adequate": self.adequate,
            },
            "linearised": _sigmas(self.linearised_X, self.linearised_Y),
            "jackknife": _sigmas(self.jackknife_X, self.jackknife_Y),
        }
        if self.sandwich is not None:
            out["sandwich"] = _sigmas(self.sandwich_X, self.sandwich_Y)
        if self.note:
            out["note"] = self.note
        return out


@dataclass(frozen=True)
class ScaleEstimate:
    """The scale of the camera's translations: metres per camera unit, so that ``value`` times
    a camera (or board) translation is metric; ``std`` its 1-sigma (None when not estimated);
    ``source`` ``"fixed"`` (held at 1) or ``"estimated"``; ``reason`` why (e.g. the doctor's
    scale test under ``scale="auto"``)."""

    value: float
    std: float | None
    source: Literal["fixed", "estimated"]
    reason: str | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"value": self.value, "std": self.std, "source": self.source}
        if self.reason:
            out["reason"] = self.reason
        return out


def jsonable(value: Any) -> Any:
    """``value`` with numpy arrays and scalars turned into lists and Python numbers."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


@dataclass(frozen=True)
class TimeAlignment:
    """How a robot stream and a camera stream were aligned in time (:mod:`handeye.streams`).

    ``time_offset_s`` is the robot clock minus the camera clock (the robot pose of the camera
    sample stamped ``t`` is the robot stream at ``t + time_offset_s``; a camera latency ``L``
    gives ``-L``), ``time_offset_std_s`` its 1-sigma (None when given). ``mode`` is ``"given"`` or
    ``"auto"`` (then ``coarse_offset_s`` and ``correlation`` of the cross-correlation, the
    ``search_range_s`` and the samples that served the refinement). ``samples`` counts the camera
    samples and where they went; ``keyframes`` says what was selected and why
    (:class:`handeye.keyframes.KeyframeSelection`) and ``keyframe_stamps`` when (camera clock).
    ``timeline`` holds the speed curves for the report (not in the JSON).
    """

    mode: Literal["given", "auto"]
    time_offset_s: float
    time_offset_std_s: float | None
    samples: Mapping[str, int | float]
    keyframes: Mapping[str, int | float]
    keyframe_stamps: Array
    coarse_offset_s: float | None = None
    correlation: float | None = None
    search_range_s: float | None = None
    timeline: Mapping[str, Array] = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The top-level keys ``time_offset_s``, ``time_offset_std_s`` and ``time_alignment``."""
        details: dict[str, Any] = {
            "mode": self.mode,
            "sign": "robot clock minus camera clock: the robot pose of the camera sample "
            "stamped t is the robot stream at t + time_offset_s",
            "samples": dict(self.samples),
            "keyframes": dict(self.keyframes),
            "keyframe_stamps": self.keyframe_stamps.tolist(),
        }
        if self.mode == "auto":
            details["coarse_offset_s"] = self.coarse_offset_s
            details["correlation"] = self.correlation
            details["search_range_s"] = self.search_range_s
        return {
            "time_offset_s": self.time_offset_s,
            "time_offset_std_s": self.time_offset_std_s,
            "time_alignment": jsonable(details),
        }


@dataclass(frozen=True)
class LinkBias:
    """What a calibration with an arm's chain shares with any other calibration of the same
    arm (:func:`handeye.compare`): its (X, Y) moves with the arm's true inner link errors ``e``
    (off the directions X and Y absorb) by ``sensitivity @ e`` (12, 6 (n - 1)), a bias that the
    same errors give both; ``prior`` the covariance of ``e`` at the prior's estimated sizes
    (6 (n - 1) square); ``noise`` (12, 12) the covariance of (X, Y) that this data set's noise
    gives, without that part, and ``perturbations`` (m, 12, 12) its own uncertainty (the
    estimated camera levels', for :func:`handeye.compare`'s law). For the link model, the
    prior's shrinkage and the noise's part of its linearised covariance
    (:class:`~handeye.estimation.kinematics.LinkFit` ``prior_bias``, ``noise_covariance``: with
    the prior's part they make the linearised covariance); for the poses as reported, the pose
    fit's sensitivity ``G`` (:func:`~handeye.robot_model.link_share`) and its covariance of the
    kind it reports."""

    chain: str
    sensitivity: Array
    prior: Array
    noise: Array
    perturbations: Array = field(default_factory=lambda: np.zeros((0, 12, 12)), repr=False)


@dataclass(frozen=True)
class RobotModel:
    """The robot's error model, chosen by held-out prediction (:mod:`handeye.robot_model`):
    ``chosen`` (``"poses"``: the reported poses with white noise, as ``auto`` fits them; or
    ``"links ..."``: the chain's inner link errors estimated, with the prior size in the name),
    ``mode`` as asked (``auto``, ``poses``, ``links``) and ``reason``. ``candidates`` hold, per
    candidate, the held-out figures over the ``n`` poses (the sum of squared whitened camera
    residuals of each pose predicted without it, its difference to ``"poses"`` and the standard
    error of that difference) and the camera levels its fit estimated; ``link_errors`` the
    chosen fit's error of each inner link (rotation vector, degrees; translation, mm), empty
    for ``"poses"``, and ``errors`` the same as transforms ``E_i`` (n - 1, 4, 4) (not in the
    JSON; None for ``"poses"``).

    The link errors' share of the interval of (X, Y): ``errors_covariance`` (6 (n - 1) square,
    not in the JSON) the covariance of the link errors the result holds fixed (the link fit's
    for its estimate, the prior's for the nominal links), ``link_share`` (12, 12) what they add
    to the covariance of (X, Y) (``G Sigma_E G^T``, ``G`` the result's sensitivity to them), or,
    for the link model at the pose level, what marginalising them added; its ``source`` and
    whether it is ``included`` in the reported covariance (JSON ``link_share``: the 1-sigma of
    X and Y it accounts for, ``source``, ``included``); ``bias`` (:class:`LinkBias`, not in
    this record's JSON: in the result's ``covariance``) the part of that interval two
    calibrations of the arm share, at the pose level with the share included."""

    chain: str
    joint_names: tuple[str, ...]
    mode: str
    chosen: str
    reason: str
    n: int
    candidates: tuple[Mapping[str, Any], ...]
    link_errors: tuple[Mapping[str, Any], ...] = ()
    errors: Array | None = field(default=None, repr=False)
    errors_covariance: Array | None = field(default=None, repr=False)
    link_share: Array | None = field(default=None, repr=False)
    link_share_source: str | None = None
    link_share_included: bool = False
    bias: LinkBias | None = field(default=None, repr=False)

    def summary(self) -> str:
        """One line: the model chosen (with the prior's size for the link model) and why."""
        prior = next((c["prior"] for c in self.candidates if c["name"] == self.chosen), None)
        size = (
            f" (link errors of about: joint offsets {prior['offset_deg']:.2g} deg, axis "
            f"tilts {prior['tilt_deg']:.2g} deg, {prior['translation_mm']:.2g} mm)"
            if prior
            else ""
        )
        return f"{self.chosen}{size}: {self.reason}"

    def to_dict(self) -> dict[str, Any]:
        return cast(
            dict[str, Any],
            jsonable(
                {
                    "chain": self.chain,
                    "joints": list(self.joint_names),
                    "mode": self.mode,
                    "chosen": self.chosen,
                    "reason": self.reason,
                    "held_out": {"over": "poses", "n": self.n},
                    "candidates": [dict(c) for c in self.candidates],
                    "link_errors": [dict(e) for e in self.link_errors],
                    **self._share(),
                }
            ),
        )

    def _share(self) -> dict[str, Any]:
        if self.link_share is None:
            return {}
        cov = self.link_share
        return {
            "link_share": {
                **_sigmas(cov[0:6, 0:6], cov[6:12, 6:12]),
                "source": self.link_share_source,
                "included": self.link_share_included,
            }
        }
