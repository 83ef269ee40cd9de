r"""The time offset between a robot stream and a camera stream: a coarse estimate by
cross-correlation of angular speeds, refined as a parameter of the maximum-likelihood fit.

Sign. ``dt`` (``time_offset_s``) is the robot clock minus the camera clock at the same instant:
the robot pose that belongs to the camera sample stamped ``t`` is the robot stream at
``t + dt``. A camera whose stamps lag by a latency ``L`` (stamped when the image arrives, ``L``
after exposure) gives ``dt = -L``; a robot clock ahead of the camera's by ``c`` gives
``dt = +c``.

Coarse. The angular speed ``|omega(t)|`` of a rigid body is the same in every frame attached to
it, ``R_C(t) = R_X^T R_G(t)^T R_Y`` has the speed of ``R_G``, so the two streams' speeds agree
up to the offset and noise, whatever X is. Each stream's speed is taken over a common step ``h``
(the longer of the two median sample periods, at least :data:`MIN_STEP_S`),
``|log(R(t)^T R(t + h))| / h`` at ``t + h/2``, on a grid of spacing ``h/4``; the
normalised cross-correlation (Pearson's r over the overlap)

.. math:: \rho(L) = \operatorname{corr}_j\big(|\omega_c(\tau_j)|, |\omega_r(\tau_j + L)|\big)

is evaluated for lags ``L`` on that grid within the search range, and its peak refined by a
parabola through the three grid points around it. This is the method of ETH's
hand_eye_calibration (the baseline of ``benchmarks/streams.py``).

Refinement (:class:`TimeOffsetProblem`). The pose likelihood of
:mod:`handeye.estimation.likelihood` with the measured robot pose of camera sample ``i`` taken
from the interpolated (or smoothed) stream at ``t_i + dt``, ``G~_i(dt)``, and one
:class:`~handeye.estimation.engine.ScalarBlock` for ``dt``. Near ``t`` the stream moves as
``R~(t + d) = R~(t) exp([omega] d)``, ``p~(t + d) = p~(t) + v d`` with its velocity there
(:class:`~handeye.geometry.interpolation.PoseTrajectory`), so the whitened robot residuals
``r_rot = log(R_G^T R~)``, ``r_trans = p~ - p_G`` have the column

.. math:: \frac{\partial r_{rot}}{\partial dt} = J_r^{-1}(r_{rot})\,\omega / \sigma_{r,rot},
          \qquad \frac{\partial r_{trans}}{\partial dt} = v / \sigma_{r,trans},

with ``J_r^{-1}(r) = J_l^{-1}(-r)``; the camera residuals do not depend on ``dt``. The 1-sigma
of ``dt`` is the square root of its diagonal entry of ``S^-1`` (13 x 13, the true poses
marginalised).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.estimation.engine import (
    Evaluation,
    Linearization,
    RobustLoss,
    ScalarBlock,
    SE3Block,
    State,
    covariance_of,
    least_squares,
)
from handeye.estimation.likelihood import (
    _jacobians,
    _residuals,
    inverse_left_jacobian,
    pose_residuals_whitened,
)
from handeye.estimation.model import Loss, NoiseModel
from handeye.estimation.noise import chain_mahalanobis, estimate_noise
from handeye.estimation.robust import INLIER_SHARE
from handeye.geometry import rotation_angle, transform_inverse
from handeye.geometry.interpolation import PoseTrajectory

__all__ = [
    "DEFAULT_SEARCH_S",
    "MIN_CORRELATION",
    "MIN_SPEED_SPREAD_DEG_S",
    "CoarseOffset",
    "OffsetFit",
    "SpeedCurve",
    "TimeOffsetProblem",
    "angular_speed_curve",
    "coarse_time_offset",
    "fit_time_offset",
]

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]

#: Default search range of the offset, seconds either side of zero.
DEFAULT_SEARCH_S = 2.0
#: Below this spread (standard deviation over time) of the camera's angular speed, degrees per
#: second, the motion is too weak to tell the offset.
MIN_SPEED_SPREAD_DEG_S = 2.0
#: Below this peak correlation of the two speed curves, the offset cannot be told.
MIN_CORRELATION = 0.3
#: The offset is ambiguous when the correlation comes within this margin of its peak at a lag
#: outside the peak's own lobe (a motion that repeats within the search range).
AMBIGUITY_MARGIN = 0.05
#: A lag is scored only where the streams overlap for at least this share of the shorter one.
MIN_OVERLAP_SHARE = 0.5
#: The shortest step of the speed curves, seconds (a shorter one is mostly noise).
MIN_STEP_S = 0.05
#: The robot's noise levels in the refinement are at least this share of the camera's: REML
#: cannot always separate the two rotation levels and may return a robot level near zero, whose
#: weights make the fit stiff (tiny steps); a floor of a tenth adds 1% to the camera's variance.
ROBOT_NOISE_FLOOR = 0.1
#: Rounds of (noise levels, inlier test, fit) of the refinement.
REFINE_ROUNDS = 2


@dataclass(frozen=True)
class SpeedCurve:
    """Angular speed ``speed`` (m,) (rad/s) at ``times`` (m,) of a stream's clock."""

    times: Array
    speed: Array


@dataclass(frozen=True)
class CoarseOffset:
    """The cross-correlation estimate: the offset (seconds), its peak correlation, the lags and
    correlations scored, the step ``h`` and the two speed curves."""

    offset_s: float
    correlation: float
    lags: Array
    correlations: Array
    step_s: float
    robot: SpeedCurve
    camera: SpeedCurve


def angular_speed_curve(
    trajectory: PoseTrajectory, step: float, spacing: float, max_gap: float | None = None
) -> SpeedCurve:
    """``|log(R(t)^T R(t + step))| / step`` at ``t + step/2`` for ``t`` on a grid of
    ``spacing`` over the stream; points whose ends fall in a gap longer than ``max_gap`` are
    left out."""
    t0, t1 = trajectory.span
    tau = np.arange(t0, t1 - step, spacing)
    ok = trajectory.valid(tau, max_gap) & trajectory.valid(tau + step, max_gap)
    tau = tau[ok]
    rel = transform_inverse(trajectory.at(tau)) @ trajectory.at(tau + step)
    return SpeedCurve(tau + 0.5 * step, rotation_angle(rel) / step)


def _median_interval(trajectory: PoseTrajectory) -> float:
    return float(np.median(trajectory.intervals))


def _correlations(camera: SpeedCurve, robot: SpeedCurve, lags: Array, minimum: int) -> Array:
    """Pearson's r of the camera speeds and the robot speeds at ``camera.times + lag`` per lag
    (NaN where fewer than ``minimum`` points overlap); chunks of lags bound the memory."""
    out = np.full(len(lags), np.nan)
    x_all = camera.speed
    chunk = max(1, 2_000_000 // max(len(x_all), 1))
    lo, hi = robot.times[0], robot.times[-1]
    for start in range(0, len(lags), chunk):  # chunks of lags, not a loop over samples
        L = lags[start : start + chunk, None]
        t = camera.times[None, :] + L
        inside = (t >= lo) & (t <= hi)
        y = np.interp(t, robot.times, robot.speed)
        w = inside.astype(np.float64)
        n = w.sum(axis=1)
        nz = np.maximum(n, 1.0)
        mx = (w * x_all).sum(axis=1) / nz
        my = (w * y).sum(axis=1) / nz
        dx = (x_all - mx[:, None]) * w
        dy = (y - my[:, None]) * w
        sxy = (dx * dy).sum(axis=1)
        sxx = (dx * dx).sum(axis=1)
        syy = (dy * dy).sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            r = sxy / np.sqrt(sxx * syy)
        out[start : start + chunk] = np.where(n >= minimum, r, np.nan)
    return out


def _span_text(trajectory: PoseTrajectory) -> str:
    t0, t1 = trajectory.span
    return f"[{t0:.3f}, {t1:.3f}] s"


def coarse_time_offset(
    robot: PoseTrajectory,
    camera: PoseTrajectory,
    *,
    search_s: float = DEFAULT_SEARCH_S,
    robot_max_gap: float | None = None,
    camera_max_gap: float | None = None,
) -> CoarseOffset:
    """The offset by cross-correlation of the angular speeds (module docstring), within
    ``[-search_s, search_s]``.

    Raises
    ------
    InputError
        The streams do not overlap in time at any lag of the search range (both spans named);
        the camera's angular speed hardly varies (its spread named: the motion is too weak to
        tell the offset); the correlation peak is weak, at the edge of the search range, or
        ambiguous (within :data:`AMBIGUITY_MARGIN` of it at a lag outside its lobe: a motion
        that repeats within the search range).
    """
    if not (np.isfinite(search_s) and search_s > 0):
        raise InputError(f"the search range must be a positive number of seconds, got {search_s}")
    step = max(_median_interval(robot), _median_interval(camera), MIN_STEP_S)
    spacing = step / 4.0
    rc = angular_speed_curve(robot, step, spacing, robot_max_gap)
    cc = angular_speed_curve(camera, step, spacing, camera_max_gap)
    if len(rc.times) < 4 or len(cc.times) < 4:
        short = "robot" if len(rc.times) < 4 else "camera"
        raise InputError(
            f"the {short} stream is too short for a time offset: fewer than 4 speed samples "
            f"over a step of {step:.3g} s (robot {_span_text(robot)}, camera {_span_text(camera)})"
        )
    spread = float(np.degrees(np.std(cc.speed)))
    if spread < MIN_SPEED_SPREAD_DEG_S:
        raise InputError(
            f"the motion is too weak to tell the time offset: the camera's angular speed varies "
            f"by only {spread:.2g} deg/s (standard deviation over {_span_text(camera)}; at least "
            f"{MIN_SPEED_SPREAD_DEG_S:g} needed): start, stop and turn the robot during the "
            "recording, or give the offset in seconds"
        )
    overlap = MIN_OVERLAP_SHARE * min(cc.times[-1] - cc.times[0], rc.times[-1] - rc.times[0])
    lags = np.arange(-search_s, search_s + 0.5 * spacing, spacing)
    rho = _correlations(cc, rc, lags, max(4, int(overlap / spacing)))
    if not np.isfinite(rho).any():
        raise InputError(
            f"the robot and camera streams do not overlap in time within the search range "
            f"+-{search_s:g} s: robot {_span_text(robot)}, camera {_span_text(camera)} (do both "
            "use the same clock and the same unit? widen the search range for a larger offset)"
        )
    k = int(np.nanargmax(rho))
    peak = float(rho[k])
    if peak < MIN_CORRELATION:
        raise InputError(
            f"the motion is too weak to tell the time offset: the angular speeds of the two "
            f"streams correlate by at most {peak:.2f} at any lag within +-{search_s:g} s (at "
            f"least {MIN_CORRELATION:g} needed): check that both streams show the same motion"
        )
    if k == 0 or k == len(lags) - 1 or not np.isfinite(rho[k - 1 : k + 2]).all():
        raise InputError(
            f"the best time offset, {lags[k]:+.3f} s, is at the edge of the search range "
            f"+-{search_s:g} s (or of the overlap): widen the search range"
        )
    _check_unambiguous(lags, rho, k, search_s)
    a, b, c = rho[k - 1], rho[k], rho[k + 1]
    denom = a - 2.0 * b + c
    shift = 0.5 * (a - c) / denom if denom < 0 else 0.0
    return CoarseOffset(float(lags[k] + shift * spacing), peak, lags, rho, step, rc, cc)


def _check_unambiguous(lags: Array, rho: Array, k: int, search_s: float) -> None:
    """InputError when the correlation rises within :data:`AMBIGUITY_MARGIN` of its peak
    outside the peak's lobe (the run of lags around ``k`` above that level)."""
    above = np.nan_to_num(rho, nan=-np.inf) > rho[k] - AMBIGUITY_MARGIN
    gaps = np.flatnonzero(~above)
    lo = int(gaps[gaps < k].max()) + 1 if (gaps < k).any() else 0
    hi = int(gaps[gaps > k].min()) - 1 if (gaps > k).any() else len(rho) - 1
    outside = np.flatnonzero(above)
    outside = outside[(outside < lo) | (outside > hi)]
    if outside.size:
        j = int(outside[np.argmax(rho[outside])])
        raise InputError(
            f"the time offset is ambiguous: the angular speeds correlate almost as well at "
            f"{lags[j]:+.3f} s (r = {rho[j]:.3f}) as at {lags[k]:+.3f} s (r = {rho[k]:.3f}): "
            f"the motion repeats within the search range +-{search_s:g} s; narrow it below the "
            "repetition period, or record a motion that does not repeat"
        )


class TimeOffsetProblem:
    """The pose likelihood with the robot poses taken from the stream at ``stamps + dt``:
    global blocks X, Y (left SE(3)) and ``dt`` (a scalar, seconds), local blocks the true gripper
    poses, one row of 12 whitened residuals per camera sample (module docstring)."""

    blocks = (SE3Block(), SE3Block(), ScalarBlock(scale=0.01))

    def __init__(
        self,
        robot: PoseTrajectory,
        stamps: Array,
        Ct: Array,
        setup: str,
        noise: NoiseModel,
        loss: RobustLoss,
    ) -> None:
        self.robot, self.stamps, self.Ct = robot, stamps, Ct
        self.setup, self.noise, self.loss = setup, noise, loss

    def evaluate(self, state: State) -> Evaluation:
        X, Y, dt = state.globals
        Gt, omega, v = self.robot.at_with_velocity(self.stamps + dt)
        res = _residuals(Gt, self.Ct, state.local, X, Y, self.setup)
        return Evaluation(pose_residuals_whitened(res, self.noise), extra=(res, omega, v))

    def linearize(self, state: State, evaluation: Evaluation) -> Linearization:
        X, Y, _ = state.globals
        res, omega, v = evaluation.extra
        Jg, Jl = _jacobians(res, state.local, X, Y, self.setup, self.noise)
        s = self.noise.as_array()
        column = np.zeros((len(self.stamps), 12, 1))
        column[:, 0:3, 0] = np.einsum("nij,nj->ni", inverse_left_jacobian(-res.robot_rot), omega)
        column[:, 0:3, 0] /= s[0]
        column[:, 3:6, 0] = v / s[1]
        return Linearization(np.concatenate([Jg, column], axis=2), Jl)

    def update_noise(
        self, evaluation: Evaluation, linearization: Linearization, weights: Array
    ) -> float:
        return 0.0


@dataclass(frozen=True)
class OffsetFit:
    """The refined offset: X, Y, ``time_offset_s`` and its 1-sigma ``std_s`` (None when the data
    does not determine it), the noise levels, the samples used (``inliers`` among those given),
    the convergence report."""

    X: Array
    Y: Array
    time_offset_s: float
    std_s: float | None
    noise: NoiseModel
    inliers: Mask
    iterations: int
    converged: bool
    message: str


def _floored(model: NoiseModel) -> NoiseModel:
    """``model`` with the robot's levels at least :data:`ROBOT_NOISE_FLOOR` of the camera's."""
    return NoiseModel(
        max(model.robot_rotation, ROBOT_NOISE_FLOOR * model.camera_rotation),
        max(model.robot_translation, ROBOT_NOISE_FLOOR * model.camera_translation),
        model.camera_rotation,
        model.camera_translation,
    )


def _inlier_bound(n: int) -> float:
    """The bound of the model-based inlier test with estimated levels (as
    :func:`handeye.calibration.inlier_bound`): ``6 F_0.999(6, 6n - 15)``."""
    from scipy.special import fdtri

    return 6.0 * float(fdtri(6.0, max(6 * n - 15, 1), INLIER_SHARE))


def fit_time_offset(
    robot: PoseTrajectory,
    stamps: Array,
    T_cam_target: Array,
    X0: Array,
    Y0: Array,
    dt0: float,
    *,
    setup: str,
    noise: NoiseModel | None = None,
    loss: Loss = "none",
    fixed: Array | None = None,
) -> OffsetFit:
    """Maximum likelihood over X, Y and ``dt`` from the start ``(X0, Y0, dt0)``, on the camera
    samples at ``stamps`` (whose ``stamps + dt`` stay inside the robot stream).

    :data:`REFINE_ROUNDS` rounds of: the noise levels at the current estimate (given, or REML,
    :func:`~handeye.estimation.noise.estimate_noise`, the robot's levels floored at
    :data:`ROBOT_NOISE_FLOOR` of the camera's), the model-based inlier test on every
    sample, the fit on the inliers. ``fixed`` (k, 12): gauge directions of X and Y held fixed.
    """
    n = len(stamps)
    gauge = None if fixed is None else np.pad(np.asarray(fixed, dtype=np.float64), ((0, 0), (0, 1)))
    X, Y, dt = X0, Y0, float(dt0)
    inliers = np.ones(n, dtype=bool)
    model = noise
    for _ in range(REFINE_ROUNDS):
        Gt = robot.at(stamps + dt)
        if noise is None:
            estimate = estimate_noise(Gt[inliers], T_cam_target[inliers], X, Y, setup=setup)
            model = _floored(estimate.model)
        assert model is not None
        d2 = chain_mahalanobis(Gt, T_cam_target, X, Y, setup=setup, noise=model)
        tested = d2 <= _inlier_bound(int(inliers.sum()))
        inliers = tested if tested.sum() >= 3 else np.ones(n, dtype=bool)
        problem = TimeOffsetProblem(
            robot, stamps[inliers], T_cam_target[inliers], setup, model, RobustLoss(loss, 3.0, 12.0)
        )
        start = State((X, Y, dt), Gt[inliers].copy())
        sol = least_squares(problem, start, fixed=gauge)
        X, Y, dt = sol.state.globals
    cov = covariance_of(sol.reduced.S, gauge)
    var = float(cov[12, 12])
    assert model is not None
    return OffsetFit(
        X=X,
        Y=Y,
        time_offset_s=float(dt),
        std_s=float(np.sqrt(var)) if np.isfinite(var) and var > 0 else None,
        noise=model,
        inliers=inliers,
        iterations=sol.report.iterations,
        converged=sol.report.converged,
        message=sol.report.message,
    )
