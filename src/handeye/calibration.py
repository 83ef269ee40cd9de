"""Layer 6: ``handeye.calibrate``, the pipeline from poses to a :class:`Calibration`.

Setups (docs/conventions.md):

- eye-in-hand: ``T_base_gripper[i] @ X @ T_cam_target[i] = Y`` with ``X = T_gripper_cam``,
  ``Y = T_base_target``;
- eye-to-hand: ``T_base_gripper[i] @ X = Y @ T_cam_target[i]`` with ``X = T_gripper_target``,
  ``Y = T_base_cam``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Literal, cast

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye import solvers
from handeye.diagnostics import pose_residuals
from handeye.diagnostics.doctor import (
    SCALE_SIGNIFICANCE,
    SCALE_WARNING,
    SCALE_WARNING_PREFIX,
    Diagnosis,
    apply_fixes,
    convention_error,
    diagnose,
)
from handeye.errors import CalibrationFailedError, DegenerateMotionError, InputError
from handeye.estimation.kinematics import Chain
from handeye.estimation.likelihood import Fit, fit_maximum_likelihood
from handeye.estimation.model import Loss, NoiseModel, check_loss
from handeye.estimation.noise import NoiseEstimate, chain_mahalanobis, estimate_noise
from handeye.estimation.robust import INLIER_SHARE, congruence_outliers, ransac
from handeye.geometry import average_transforms
from handeye.motions import Pairing, PoseMotions
from handeye.poses import Poses, check_setup
from handeye.records import (
    NOISE_NOTE,
    ClosedFormSummary,
    NoiseLevels,
    Observability,
    Refinement,
    ScaleEstimate,
    Screening,
    Uncertainty,
)
from handeye.result import Calibration, Frames
from handeye.robot_model import check_kinematics, check_robot_model, with_robot_model
from handeye.solvers.daniilidis import DEFAULT_MIN_ROTATION, degeneracy_error, solve_motions
from handeye.solvers.registry import AUTO, Method
from handeye.streams import Stream, StreamOptions, TimeOffset, calibrate_streams

__all__ = [
    "FAILED_INLIER_SHARE",
    "FAILED_ROTATION_DEG",
    "FAILED_TRANSLATION_MM",
    "FAILED_TRANSLATION_SPREAD",
    "FEW_POSES_WARNING",
    "calibrate",
    "calibrate_auto",
    "calibrate_poses",
    "estimate_Y",
    "failed_fit_message",
    "fit_failure",
]

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]

#: With the noise estimated from fewer poses than this, the covariance is said to be optimistic
#: (95% intervals: about 90% coverage at 5 poses, 93% at 10; docs/benchmarks.md).
#: What ``scale=`` accepts (see :func:`calibrate`).
ScaleMode = Literal["fixed", "estimate", "auto"]
SCALE_MODES: tuple[ScaleMode, ...] = ("fixed", "estimate", "auto")

FEW_POSES = 10
FEW_POSES_WARNING = "the noise levels are estimated from only"
#: Rounds of (inlier test, noise estimate, fit) until the inliers no longer change.
MAX_INLIER_ROUNDS = 3
#: Accepted range of a given rotation noise level (1 sigma, degrees) and of a translation one
#: (millimetres): beyond it the weights of the fit overflow or its normal equations are singular.
NOISE_RANGE_DEG = (1e-4, 90.0)
NOISE_RANGE_MM = (1e-4, 1e3)

# The failed-fit test (:func:`fit_failure`): residuals no plausible noise explains. The figures
# are far beyond the noisiest regimes of the tests and benchmarks (0.5 deg / 5 mm camera noise
# gives about 1 deg / 9 mm RMS) and far below the failures seen (83 deg / 143 mm with the
# camera poses paired with the wrong instants, 112 mm with robot translations of zero).
#: RMS rotation residual (degrees, inliers) beyond any robot's or camera's error.
FAILED_ROTATION_DEG = 5.0
#: RMS translation residual (millimetres, inliers) beyond any robot's or camera's error.
FAILED_TRANSLATION_MM = 100.0
#: RMS translation residual, as a share of the spread of the gripper positions (RMS distance to
#: their mean), beyond which the robot's translations explain nothing (above
#: ``FAILED_TRANSLATION_FLOOR_MM``).
FAILED_TRANSLATION_SPREAD = 0.5
FAILED_TRANSLATION_FLOOR_MM = 10.0
#: Share of the poses the inlier test keeps below which no X fits most of the data.
FAILED_INLIER_SHARE = 0.5


def estimate_Y(T_base_gripper: Array, X: Array, C: Array) -> Array:
    """Y from X: the SE(3) mean of ``T_base_gripper[i] @ X @ C[i]`` over the poses."""
    return average_transforms(T_base_gripper @ X @ C)


def calibrate(
    T_base_gripper: npt.ArrayLike,
    T_cam_target: npt.ArrayLike,
    *,
    setup: str = "eye-in-hand",
    method: Method = AUTO,
    pairing: str = "all",
    frames: Frames | None = None,
    noise: NoiseModel | None = None,
    loss: str = "none",
    strict: bool = False,
    fix_conventions: bool = False,
    seed: int = 0,
    force: bool = False,
    scale: str = "fixed",
    time_offset: TimeOffset | None = None,
    robot_stamps: npt.ArrayLike | None = None,
    camera_stamps: npt.ArrayLike | None = None,
    stream: StreamOptions | None = None,
    joints: npt.ArrayLike | None = None,
    kinematics: Chain | None = None,
    robot_model: str = "auto",
) -> Calibration:
    """Calibrate X and Y from robot poses and camera poses.

    Parameters
    ----------
    T_base_gripper:
        (n, 4, 4) gripper poses in the robot base frame, metres.
    T_cam_target:
        (n, 4, 4) target poses in the camera frame (e.g. from PnP), metres.
    setup:
        ``"eye-in-hand"`` (camera on the gripper) or ``"eye-to-hand"`` (camera fixed).
    method:
        ``"auto"`` (default: the robust maximum-likelihood pipeline, :func:`calibrate_auto`) or a
        registered closed-form name (:func:`handeye.solvers.names`); a closed-form name runs that
        solver alone, with no refinement, so it can be compared with peers.
    pairing:
        Motions for the AX=XB solvers: ``"all"`` pairs (default), ``"consecutive"`` or
        ``"reference"`` (every pose against the first).
    frames:
        Frame names for the result and the exports.
    noise:
        ``auto`` only: the noise levels of the robot and the camera; estimated from the data
        when not given (the result says which). Rotation levels within
        :data:`NOISE_RANGE_DEG` (1e-4 to 90 degrees), translation levels within
        :data:`NOISE_RANGE_MM` (1e-4 to 1000 mm).
    loss:
        ``auto`` only: robust loss of the final refinement, ``"none"`` (Gaussian, the most
        accurate once outliers are removed), ``"huber"`` or ``"cauchy"`` (heavy tails).
    strict:
        ``auto`` only: raise :class:`~handeye.errors.DegenerateMotionError` when the motions do not
        determine X, instead of returning the observable part with the rest fixed by a documented
        choice (the closed-form methods always raise).
    fix_conventions:
        ``auto`` only: when the convention doctor (:func:`handeye.diagnose`) finds inverted poses,
        swapped files or mixed units, apply its fixes and record them in the result, instead of
        raising :class:`~handeye.errors.ConventionError`.
    seed:
        ``auto`` only: seed of the random minimal sets (results are repeatable).
    scale:
        ``auto`` only: the scale of the camera's translations (metres per camera unit).
        ``"fixed"`` (default): they are metric. ``"estimate"``: estimated with X and Y (a
        monocular camera, structure from motion, a board size in doubt) and reported with its
        1-sigma in ``result.scale``. ``"auto"``: estimated when the convention doctor's scale
        test finds the robot's and the camera's translations significantly (and by more than
        :data:`~handeye.diagnostics.doctor.SCALE_WARNING`) apart, held at 1 otherwise; a common
        unit factor (mm vs m) stays a convention finding.
    force:
        ``auto`` only: return a failed fit (:func:`fit_failure`) with a warning instead of
        raising :class:`~handeye.errors.CalibrationFailedError`.
    time_offset, robot_stamps, camera_stamps, stream:
        Continuous streams (:mod:`handeye.streams`): with ``robot_stamps`` (n,) and
        ``camera_stamps`` (m,) the poses are two streams of their own lengths, and
        ``time_offset`` is ``"auto"`` (estimated, with its 1-sigma) or the robot clock minus
        the camera clock in seconds (default 0): the robot stream is interpolated at each
        camera stamp plus the offset, keyframes are selected, and the result carries
        ``time_alignment``. ``stream``: the options (:class:`~handeye.streams.StreamOptions`).
    joints, kinematics, robot_model:
        ``auto`` only: the joint readings (n, dof) of each robot pose (radians) and the robot's
        chain (:class:`~handeye.estimation.kinematics.Chain`, e.g. from its URDF or DH table),
        whose forward kinematics of the readings must be the robot poses (to 1 mm / 0.1 deg).
        Then the robot's error model is chosen by held-out prediction (:mod:`handeye.robot_model`):
        ``robot_model="auto"`` (default) between the poses as reported and the chain's inner link
        errors estimated (joint offsets, link lengths, twists), ``"poses"`` or ``"links"`` as
        asked; the result carries the choice in ``robot_model``. With the poses chosen under
        ``"auto"``, the covariance of X and Y includes the share of the link errors of the
        sizes the link model's prior estimated (``robot_model.link_share``).

    Rotation blocks off orthonormal by at most :data:`~handeye.validation.REPAIR_ATOL` (printed
    matrices) are replaced by the nearest rotation, with a warning in the result.

    Returns
    -------
    Calibration

    Raises
    ------
    InputError
        Malformed poses (a translation beyond :data:`~handeye.validation.MAX_TRANSLATION`, a
        rotation off by more than :data:`~handeye.validation.REPAIR_ATOL`), fewer than 3 poses,
        mismatched lengths, unknown setup, method, pairing or loss.
    ConventionError
        ``auto``: the doctor found a convention mistake (its message says the fix), unless
        ``fix_conventions``.
    DegenerateMotionError
        The motions cannot determine X (closed forms, or ``strict``; every motion a pure
        translation always).
    CalibrationFailedError
        ``auto``: the fit's residuals are beyond any plausible noise (:func:`fit_failure`),
        unless ``force``.
    """
    check_setup(setup)
    checked_loss = check_loss(loss)
    scale_mode = check_scale(scale)
    check_robot_model(robot_model)
    streams = time_offset is not None or robot_stamps is not None or camera_stamps is not None
    if (joints is not None or kinematics is not None) and (
        method != AUTO or scale_mode != "fixed" or streams
    ):
        raise InputError(
            "joints= (the robot's link model) needs method='auto', scale='fixed' and no "
            "time_offset or stamps"
        )
    if method != AUTO:
        solvers.get(method)
        if scale_mode != "fixed":
            raise InputError(
                f"scale={scale!r} needs method='auto' (the closed forms take metric translations)"
            )
    if streams:
        if scale_mode != "fixed":
            raise InputError(f"scale={scale!r} is not available with streams (time_offset=)")
        if robot_stamps is None or camera_stamps is None:
            raise InputError("time_offset needs the streams' robot_stamps and camera_stamps")
        calibration = calibrate_streams(
            Stream.checked(robot_stamps, T_base_gripper, "T_base_gripper"),
            Stream.checked(camera_stamps, T_cam_target, "T_cam_target"),
            setup=setup,
            time_offset=0.0 if time_offset is None else time_offset,
            calibrate_poses=calibrate_poses,
            options=stream,
            method=method,
            pairing=cast(Pairing, pairing),
            frames=frames,
            noise=_noise_in_range(noise.checked()) if noise else None,
            loss=checked_loss,
            strict=strict,
            fix_conventions=fix_conventions,
            seed=seed,
        )
        return _judged(calibration, force)
    poses = Poses.checked(T_base_gripper, T_cam_target, setup)
    q = check_kinematics(joints, kinematics, poses.T_base_gripper)
    calibration = calibrate_poses(
        poses,
        method=method,
        pairing=cast(Pairing, pairing),  # checked where the motions are paired
        frames=frames,
        noise=_noise_in_range(noise.checked()) if noise else None,
        loss=checked_loss,
        strict=strict,
        fix_conventions=fix_conventions,
        seed=seed,
        scale=scale_mode,
    )
    if q is not None and kinematics is not None:
        calibration = with_robot_model(calibration, q, kinematics, robot_model)
    return _judged(calibration, force)


def check_scale(scale: str) -> ScaleMode:
    """``scale`` when it is one of :data:`SCALE_MODES` (InputError naming them otherwise)."""
    for mode in SCALE_MODES:
        if scale == mode:
            return mode
    raise InputError(f"unknown scale {scale!r}: use one of {', '.join(SCALE_MODES)}")


def _scale_plan(diagnosis: Diagnosis, mode: ScaleMode) -> ScaleEstimate:
    """The scale to start from and whether to estimate it (module docstring of ``scale=``):
    the doctor's estimate (robot translations over the camera's) as the start."""
    figure = diagnosis.translation_scale
    s, sd = figure if figure is not None else (float("nan"), None)
    start = s if np.isfinite(s) and s > 0 else 1.0
    if mode == "estimate":
        return ScaleEstimate(start, None, "estimated", "scale='estimate'")
    if mode == "fixed" or not np.isfinite(s) or sd is None or not np.isfinite(sd):
        return ScaleEstimate(1.0, None, "fixed")
    named = any(f.code == "units-mismatch" and f.scale for f in diagnosis.findings)
    significant = abs(s - 1.0) > SCALE_SIGNIFICANCE * sd and max(s, 1 / s) > SCALE_WARNING
    test = (
        f"the doctor's scale test: the robot's translations are {s:.4f} \u00b1 {sd:.4f} "
        "times the camera's"
    )
    if significant and not named:
        return ScaleEstimate(start, None, "estimated", f"scale='auto' and {test}")
    return ScaleEstimate(1.0, None, "fixed", f"scale='auto', held at 1 by {test}")


def _without_scale_findings(diagnosis: Diagnosis) -> Diagnosis:
    """The diagnosis without what an estimated scale answers: the units finding, the warning."""
    return replace(
        diagnosis,
        findings=[f for f in diagnosis.findings if f.code != "units-mismatch"],
        warnings=[w for w in diagnosis.warnings if not w.startswith(SCALE_WARNING_PREFIX)],
    )


def _noise_in_range(noise: NoiseModel) -> NoiseModel:
    """``noise`` when every level is within :data:`NOISE_RANGE_DEG` / :data:`NOISE_RANGE_MM`
    (InputError naming the level otherwise)."""
    levels = noise.to_dict()
    for name, value in levels.items():
        low, high = NOISE_RANGE_DEG if name.endswith("_deg") else NOISE_RANGE_MM
        if not low <= value <= high:
            unit = "degrees" if name.endswith("_deg") else "mm"
            raise InputError(
                f"noise level {name} = {value:.3g} is outside {low:g} to {high:g} {unit}: no "
                "robot or camera is that precise or that imprecise (1 sigma per axis)"
            )
    return noise


def _judged(calibration: Calibration, force: bool) -> Calibration:
    """``calibration``, unless :func:`fit_failure` finds it failed (``auto``: a closed form,
    run alone to compare with peers, has no inlier test, so outliers are in its residuals):
    then CalibrationFailedError, or with ``force`` the calibration with the reason as a
    warning."""
    failure = fit_failure(calibration) if calibration.method == AUTO else None
    if failure is None:
        return calibration
    reasons, figures = failure
    if force:
        return calibration.with_warnings(
            "the fit failed (forced): " + "; ".join(reasons) + ". Do not use this result."
        )
    raise CalibrationFailedError(failed_fit_message(reasons), reasons=reasons, figures=figures)


def failed_fit_message(reasons: Sequence[str], *, cli: bool = False) -> str:
    """The message of a failed fit, in the words of its caller: the API's ``force=True``, or
    the command line's ``--force``."""
    force = "--force" if cli else "force=True"
    return (
        "the fit failed: its residuals are beyond any plausible noise: "
        + "; ".join(reasons)
        + ". Check that each camera pose is paired with the robot pose of the same instant and "
        f"that both files hold full poses in metres; {force} returns the result anyway."
    )


def fit_failure(calibration: Calibration) -> tuple[list[str], dict[str, float]] | None:
    """Whether a fit failed: its reasons and figures, or None when noise explains it.

    A fit has failed when (over the inliers) its RMS rotation residual exceeds
    :data:`FAILED_ROTATION_DEG`, its RMS translation residual exceeds
    :data:`FAILED_TRANSLATION_MM` or :data:`FAILED_TRANSLATION_SPREAD` times the spread of the
    gripper positions (RMS distance to their mean; above 10 mm), or, with the noise levels
    estimated, the inlier test keeps fewer than :data:`FAILED_INLIER_SHARE` of the poses (with
    levels given, a small share says the levels are too small: the report says so). The
    estimated noise levels are given with the reasons.
    """
    res, inliers = calibration.residuals, calibration.inliers
    rot, trans = float(res.rotation_rms_deg), float(res.translation_rms_mm)
    share = float(np.mean(inliers))
    spread_mm = _position_spread_mm(calibration)
    figures = {
        "rotation_rms_deg": rot,
        "translation_rms_mm": trans,
        "inlier_share": share,
        "gripper_spread_mm": spread_mm,
    }
    reasons = []
    if rot > FAILED_ROTATION_DEG:
        reasons.append(
            f"the rotation residuals are {rot:.3g} deg RMS, beyond any robot's or camera's "
            f"error (the bound is {FAILED_ROTATION_DEG:g} deg)"
        )
    if trans > max(FAILED_TRANSLATION_SPREAD * spread_mm, FAILED_TRANSLATION_FLOOR_MM):
        reasons.append(
            f"the translation residuals are {trans:.4g} mm RMS while the gripper positions "
            f"spread only {spread_mm:.4g} mm: the robot's translations explain nothing (a "
            "robot file without translations, or in other units?)"
        )
    elif trans > FAILED_TRANSLATION_MM:
        reasons.append(
            f"the translation residuals are {trans:.4g} mm RMS, beyond any robot's or camera's "
            f"error (the bound is {FAILED_TRANSLATION_MM:g} mm)"
        )
    estimated = calibration.noise is not None and calibration.noise.source == "estimated"
    if estimated and share < FAILED_INLIER_SHARE:  # given levels: the share judges them
        reasons.append(
            f"the inlier test keeps only {int(inliers.sum())} of {len(inliers)} poses: no X "
            "fits most of them"
        )
    if not reasons:
        return None
    if estimated:
        assert calibration.noise is not None
        m = calibration.noise.model
        reasons.append(
            "the noise levels this needs are "
            f"{np.degrees(m.robot_rotation):.3g} deg / {1e3 * m.robot_translation:.3g} mm "
            f"(robot) and {np.degrees(m.camera_rotation):.3g} deg / "
            f"{1e3 * m.camera_translation:.3g} mm (camera)"
        )
    return reasons, figures


def _position_spread_mm(calibration: Calibration) -> float:
    """RMS distance of the inlier gripper positions to their mean, millimetres."""
    if calibration.T_base_gripper is None:
        return float("inf")
    t = calibration.T_base_gripper[calibration.inliers, :3, 3]
    return 1e3 * float(np.sqrt(np.mean(np.sum((t - t.mean(axis=0)) ** 2, axis=1))))


def calibrate_poses(
    poses: Poses,
    *,
    method: Method = AUTO,
    pairing: Pairing = "all",
    frames: Frames | None = None,
    noise: NoiseModel | None = None,
    loss: Loss = "none",
    strict: bool = False,
    fix_conventions: bool = False,
    seed: int = 0,
    scale: ScaleMode = "fixed",
) -> Calibration:
    """:func:`calibrate` on poses validated at the door (:meth:`Poses.checked
    <handeye.poses.Poses.checked>`) and checked options (a known ``loss``, ``noise`` checked):
    the entry point of pipelines that validated their poses already (e.g. from images).

    ``auto``: the convention doctor (raise, or apply its fixes with ``fix_conventions``), then
    :func:`calibrate_auto` with the doctor's report and notes; a closed-form name: that solver.
    """
    frames = frames or Frames()
    if method != AUTO:
        closed = _calibrate_closed_form(poses, solvers.get(method), pairing=pairing, frames=frames)
        return closed.with_warnings(*poses.repairs)
    diagnosis = diagnose(poses.T_base_gripper, poses.T_cam_target, setup=poses.setup)
    plan = _scale_plan(diagnosis, scale)
    if plan.source == "estimated":
        diagnosis = _without_scale_findings(diagnosis)
    notes: list[str] = list(poses.repairs)
    if diagnosis.findings:
        if not fix_conventions:
            raise convention_error(diagnosis.findings)
        G, T_ct, fixes = apply_fixes(poses.T_base_gripper, poses.T_cam_target, diagnosis)
        notes += fixes
        poses = Poses(G, T_ct, poses.setup, poses.repairs)
    return calibrate_auto(
        poses,
        frames=frames,
        noise=noise,
        loss=loss,
        strict=strict,
        seed=seed,
        doctor=diagnosis,
        notes=(*notes, *diagnosis.warnings),
        scale=plan,
    )


def _check_rotation_content(poses: Poses) -> None:
    """DegenerateMotionError when every motion is (nearly) a pure translation on the robot's or
    the camera's side: no pose's rotation differs from the first one's by more than half of
    :data:`~handeye.solvers.daniilidis.DEFAULT_MIN_ROTATION` (so no motion rotates by more than
    it), and the rotation of X is unobservable. O(n): the angle of ``R_0^T R_i`` per pose."""
    half = 0.5 * DEFAULT_MIN_ROTATION
    for side, T in (("gripper", poses.T_base_gripper), ("camera", poses.C)):
        R = T[:, :3, :3]
        cos = (np.einsum("ji,kji->k", R[0], R) - 1.0) / 2.0
        if np.all(cos >= np.cos(half)):
            raise DegenerateMotionError(
                f"the motions cannot determine X: every motion is a pure translation (no "
                f"{side} pose rotates by more than {np.degrees(half):.3g} degrees from the "
                "first one), so the rotation of X is unobservable, and its translation with it. "
                "Add motions that rotate the gripper about two different axes (tilt the tool "
                "by 20 degrees or more, in two directions).",
                unobservable=["rotation", "translation"],
            )


def _calibrate_closed_form(
    poses: Poses, solver: solvers.Solver, *, pairing: Pairing, frames: Frames
) -> Calibration:
    """One registered closed form on the poses, Y from X for the AX=XB solvers."""
    G, C = poses.T_base_gripper, poses.C
    if solver.solve_motions is not None:
        result = solver.solve_motions(PoseMotions(G, C, pairing=pairing))
        X, Y = result.X, estimate_Y(G, result.X, C)
    else:
        assert solver.solve_poses is not None
        result = solver.solve_poses(G, C)
        assert result.Y is not None
        X, Y = result.X, result.Y
    summary = ClosedFormSummary(
        solver=solver.name,
        singular_values=result.singular_values,
        motions_used=result.motions_used,
        motions_excluded=result.motions_excluded,
        pairing=pairing if solver.solve_motions is not None else None,
        info=dict(result.info),
    )
    return Calibration(
        X=X,
        Y=Y,
        setup=poses.setup,
        method=solver.name,
        frames=frames,
        residuals=pose_residuals(G, poses.T_cam_target, X, Y, poses.setup),
        inliers=np.ones(len(G), dtype=bool),
        T_base_gripper=G,
        T_cam_target=poses.T_cam_target,
        closed_form=summary,
    )


def calibrate_auto(
    poses: Poses,
    *,
    frames: Frames,
    noise: NoiseModel | None,
    loss: Loss,
    strict: bool,
    seed: int,
    doctor: Diagnosis | None = None,
    notes: Sequence[str] = (),
    scale: ScaleEstimate | None = None,
) -> Calibration:
    """The ``auto`` pipeline on validated poses.

    1. Screw-congruence pre-filter (eq. 15): poses whose motions cannot be right, whatever X is.
    2. RANSAC over minimal sets of three poses (dual-quaternion solver), least median of squares.
    3. The dual-quaternion solver on the inliers (degeneracy checked: raise if ``strict``, else fix
       the undetermined part by :func:`_gauge_fixed` and hold it fixed below).
    4. Noise levels: given, or estimated by REML (:func:`~handeye.estimation.noise.estimate_noise`).
    5. Maximum likelihood on the absolute poses of every pose the pre-filter kept, with a Cauchy
       loss, from the closed-form start.
    6. The model-based inlier test (each pose's Mahalanobis distance within
       :func:`inlier_bound`) on every pose; noise re-estimated on the inliers; maximum likelihood
       on the inliers with ``loss``; repeated until the inliers no longer change. The covariance
       is that of the last fit.

    7. With a ``scale`` to estimate: the steps above on the camera translations times its start,
       then maximum likelihood on the inliers with the scale as a 13th parameter
       (:func:`_fit_scale`); the result's poses, residuals and covariance are those of that fit.

    ``doctor`` (the convention doctor's report on the poses as given) and ``notes`` (fixes
    applied, the doctor's warnings) go into the result after the pipeline's own warnings.
    Motions that are all pure translations raise DegenerateMotionError first.
    """
    _check_rotation_content(poses)
    if scale is not None and scale.source == "estimated":
        poses = poses.scaled(scale.value)
    robust = _robust_start(poses, seed)
    closed = _closed_start(poses, robust.inliers, strict)
    fitted = _fit_with_inlier_test(poses, robust, closed, noise, loss)
    if scale is not None and scale.source == "estimated":
        fitted, poses, scale = _fit_scale(poses, fitted, closed, loss, scale)
    fit, inliers = fitted.fit, fitted.inliers
    deficiency = closed.observability.rank_deficiency
    uncertainty = _uncertainty(fit, deficiency)
    covariance_X, covariance_Y = uncertainty.reported
    return Calibration(
        X=fit.X,
        Y=fit.Y,
        setup=poses.setup,
        method=AUTO,
        frames=frames,
        residuals=pose_residuals(
            poses.T_base_gripper, poses.T_cam_target, fit.X, fit.Y, poses.setup, inliers
        ),
        inliers=inliers,
        warnings=(*closed.warnings, *_fit_warnings(fitted, noise), *notes),
        covariance_X=covariance_X,
        covariance_Y=covariance_Y,
        T_base_gripper=poses.T_base_gripper,
        T_cam_target=poses.T_cam_target,
        doctor=doctor,
        screening=Screening(
            n_inliers=int(inliers.sum()),
            outliers=tuple(int(i) for i in np.flatnonzero(~inliers)),
            congruence_outliers=tuple(int(i) for i in np.flatnonzero(robust.flagged)),
            congruence_scores_deg=np.degrees(robust.scores),
            ransac_hypotheses=robust.hypotheses,
        ),
        closed_form=closed.summary,
        observability=closed.observability,
        noise=NoiseLevels("given", noise)
        if noise is not None
        else NoiseLevels("estimated", fitted.model, NOISE_NOTE),
        refinement=Refinement(fit.iterations, fit.converged, fit.message, fit.cost, loss),
        uncertainty=uncertainty,
        scale=scale,
    )


def _fit_scale(
    poses: Poses, fitted: _Fitted, closed: _ClosedStart, loss: Loss, start: ScaleEstimate
) -> tuple[_Fitted, Poses, ScaleEstimate]:
    """Step 7: maximum likelihood with the camera translation scale (relative to the start, on
    the poses already scaled by it) on the inliers; the poses rescaled by the estimate."""
    fit = _fit_on(
        poses,
        fitted.inliers,
        fitted.fit.X,
        fitted.fit.Y,
        fitted.model,
        loss,
        closed.fixed,
        scale=1.0,
    )
    value = start.value * fit.scale
    std = None if fit.scale_std is None else start.value * fit.scale_std
    estimate = ScaleEstimate(value, std, "estimated", start.reason)
    return replace(fitted, fit=fit), poses.scaled(fit.scale), estimate


def _uncertainty(fit: Fit, deficiency: int) -> Uncertainty:
    """The model-adequacy test of the last fit (:meth:`Uncertainty.over_poses`)."""
    return Uncertainty.over_poses(fit.information, fit.covariance, fit.leave_one_out, deficiency)


def inlier_bound(n_poses: int, *, estimated: bool) -> float:
    """The bound on a pose's squared Mahalanobis distance ``d^2`` (6 residuals) in the inlier test.

    With the noise levels given, ``d^2`` is chi-square(6): the bound is its 99.9% quantile
    (22.46). With the levels estimated from the same ``n`` poses (REML, ``nu = 6n - 12 - 3``
    degrees of freedom left), ``d^2 / 6`` is an F(6, nu) variate, whose tail is wider at small n:
    the bound is ``6 F_0.999(6, nu)`` (42.6 at 5 poses, 27.6 at 10, 23.2 at 50).
    """
    from scipy.special import fdtri, gammaincinv

    if not estimated:
        return 2.0 * float(gammaincinv(3.0, INLIER_SHARE))
    nu = max(6 * n_poses - 15, 1)
    return 6.0 * float(fdtri(6.0, nu, INLIER_SHARE))


def _gauge_fixed(X: Array, deficiency: int, axis: Array) -> Array:
    """The documented choice for the undetermined part of X: its translation along the common
    rotation axis is set to zero (the camera origin in the plane through the gripper origin
    perpendicular to the axis). The rotation about the axis (one screw axis) is left as the
    closed form returned it and reported as undetermined."""
    X = X.copy()
    X[:3, 3] -= (X[:3, 3] @ axis) * axis
    return X


@dataclass(frozen=True)
class _RobustStart:
    """Steps 1-2: the poses the pre-filter ``flagged`` and its per-pose ``scores`` (radians), the
    RANSAC ``hypotheses``, and the ``inliers`` of the start (at least 3 poses)."""

    flagged: Mask
    scores: Array
    hypotheses: int
    inliers: Mask


@dataclass(frozen=True)
class _ClosedStart:
    """Step 3: the start (X0, Y0), what the motions determine, the closed form's figures, the
    parameters held ``fixed`` in the fits ((k, 12) directions, None when X is determined) and
    the warning of a documented choice."""

    X0: Array
    Y0: Array
    observability: Observability
    summary: ClosedFormSummary
    fixed: Array | None
    warnings: tuple[str, ...]


@dataclass(frozen=True)
class _Fitted:
    """Steps 5-6: the last fit, its noise levels and the final inlier set."""

    fit: Fit
    model: NoiseModel
    inliers: Mask
    fell_back: bool


def _robust_start(poses: Poses, seed: int) -> _RobustStart:
    """Screw-congruence pre-filter (eq. 15), then RANSAC over minimal sets of three poses."""
    n = len(poses)
    motions = PoseMotions(poses.T_base_gripper, poses.C)
    flagged, scores = congruence_outliers(motions)
    start = ransac(
        poses.T_base_gripper,
        poses.T_cam_target,
        motions,
        setup=poses.setup,
        candidates=~flagged,
        rng=seed,
    )
    inliers = start.inliers & ~flagged
    if inliers.sum() < 3:
        inliers = start.inliers if start.inliers.sum() >= 3 else np.ones(n, dtype=bool)
    return _RobustStart(flagged, scores, start.hypotheses, inliers)


def _closed_start(poses: Poses, inliers: Mask, strict: bool) -> _ClosedStart:
    """The dual-quaternion solver on the start's inliers, the degeneracy checked: raise when
    ``strict``, else the undetermined part fixed by :func:`_gauge_fixed` (and held fixed)."""
    start = poses.take(inliers)
    closed = solve_motions(PoseMotions(start.T_base_gripper, start.C), strict=False)
    deficiency, axis = closed.rank_deficiency, closed.axis
    X0, fixed = closed.X, None
    unobservable: list[str] = []
    warnings: tuple[str, ...] = ()
    if deficiency:
        error = degeneracy_error(deficiency, axis)
        if strict:
            raise error
        unobservable = error.unobservable
        warnings = (f"{error} X is returned with that part fixed by a documented choice.",)
        X0 = _gauge_fixed(X0, deficiency, axis)
        # hold the documented choice: X's offset along (and rotation about) the axis
        fixed = np.zeros((deficiency, 12))
        fixed[0, 3:6] = axis
        if deficiency > 1:
            fixed[1, 0:3] = axis
    return _ClosedStart(
        X0=X0,
        Y0=estimate_Y(start.T_base_gripper, X0, start.C),
        observability=Observability(deficiency, axis if deficiency else None, tuple(unobservable)),
        summary=ClosedFormSummary("daniilidis", closed.singular_values),
        fixed=fixed,
        warnings=warnings,
    )


def _noise_at(
    poses: Poses,
    X: Array,
    Y: Array,
    mask: Mask,
    given: NoiseModel | None,
    previous: NoiseEstimate | None,
    fixed: Array | None,
) -> tuple[NoiseModel, NoiseEstimate | None]:
    """The noise levels at (X, Y) on the poses of ``mask``: ``given``, or estimated by REML
    (:func:`~handeye.estimation.noise.estimate_noise`, from the ``previous`` estimate)."""
    if given is not None:
        return given, previous
    estimate = estimate_noise(
        poses.T_base_gripper[mask],
        poses.T_cam_target[mask],
        X,
        Y,
        setup=poses.setup,
        start=previous,
        fixed=fixed,
    )
    return estimate.model, estimate


def _fit_on(
    poses: Poses,
    mask: Mask,
    fit_X: Array,
    fit_Y: Array,
    model: NoiseModel,
    loss: Loss,
    fixed: Array | None,
    scale: float | None = None,
) -> Fit:
    """Maximum likelihood on the absolute poses of ``mask`` from (``fit_X``, ``fit_Y``) (with the
    camera translation ``scale`` from that start, when given)."""
    return fit_maximum_likelihood(
        poses.T_base_gripper[mask],
        poses.T_cam_target[mask],
        fit_X,
        fit_Y,
        setup=poses.setup,
        noise=model,
        loss=loss,
        fixed=fixed,
        scale=scale,
    )


def _fit_with_inlier_test(
    poses: Poses,
    robust: _RobustStart,
    closed: _ClosedStart,
    given: NoiseModel | None,
    loss: Loss,
) -> _Fitted:
    """Steps 4-6: noise levels at the start; a Cauchy fit on every pose the pre-filter kept
    (RANSAC only gave the start); then (model-based inlier test within :func:`inlier_bound` on
    every pose, noise on the inliers, fit with ``loss`` on the inliers) until the inliers no
    longer change, at most :data:`MAX_INLIER_ROUNDS` times."""
    n, fixed = len(poses), closed.fixed
    model, estimate = _noise_at(poses, closed.X0, closed.Y0, robust.inliers, given, None, fixed)
    kept = ~robust.flagged if np.sum(~robust.flagged) >= 3 else np.ones(n, dtype=bool)
    fit = _fit_on(poses, kept, closed.X0, closed.Y0, model, "cauchy", fixed)
    previous: Mask | None = None
    fell_back = False
    for _ in range(MAX_INLIER_ROUNDS):
        bound = inlier_bound(int(kept.sum()), estimated=given is None)
        distances = chain_mahalanobis(
            poses.T_base_gripper, poses.T_cam_target, fit.X, fit.Y, setup=poses.setup, noise=model
        )
        tested = distances <= bound
        if tested.sum() < 3:
            tested, fell_back = np.ones(n, dtype=bool), True
        if previous is not None and np.array_equal(tested, previous):
            break
        previous = tested
        model, estimate = _noise_at(poses, fit.X, fit.Y, tested, given, estimate, fixed)
        fit = _fit_on(poses, tested, fit.X, fit.Y, model, loss, fixed)
    assert previous is not None
    return _Fitted(fit, model, previous, fell_back)


def _fit_warnings(fitted: _Fitted, given: NoiseModel | None) -> list[str]:
    """The warnings of steps 5-6: the inlier test's fallback, few poses for the noise levels,
    no convergence."""
    warnings = []
    if fitted.fell_back:
        warnings.append("the inlier test kept fewer than 3 poses; all poses were used")
    n_inliers = int(fitted.inliers.sum())
    if given is None and n_inliers < FEW_POSES:
        warnings.append(
            f"{FEW_POSES_WARNING} {n_inliers} poses, so the reported uncertainty is "
            "optimistic (in simulation the 95% intervals held the truth "
            "in about 90% of trials at 5 poses, 93% at 10, 95% from 20): give the noise levels "
            "(noise=, --noise) if they are known, or add poses"
        )
    if not fitted.fit.converged:
        warnings.append(f"maximum likelihood did not converge: {fitted.fit.message}")
    return warnings
