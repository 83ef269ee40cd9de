r"""Refinement on the board corners: X and Y (and optionally the intrinsics) from the corners'
reprojection error through the robot chain, the robot poses held exact or weighted measurements.

Model (Koide and Menegatti 2019; Tabb and Ahmad Yousef 2017). The camera's view of the target at
pose i is predicted through the chain, ``P_i = inv(X) inv(G_i) Y`` (eye-in-hand) or
``inv(Y) G_i X`` (eye-to-hand), from the true gripper pose ``G_i``; corner ``o_k`` of the target
then projects to ``pi(R_P o_k + t_P; K, dist)`` (:mod:`handeye.geometry.camera`). The negative
log-likelihood is half the sum of squares of

.. math::
    \frac{u_k - \pi(P_{i(k)} o_k)}{\sigma_{px}}, \qquad
    \frac{\log(R_{G_i}^T \tilde R_{G_i})}{\sigma_{r,rot}}, \qquad
    \frac{\tilde t_{G_i} - t_{G_i}}{\sigma_{r,trans}}

over X, Y, the true gripper poses and (``refine_intrinsics``) ``(fx, fy, cx, cy, *dist)``. The
corners replace the camera poses of :mod:`~handeye.estimation.likelihood`: PnP's pose errors are
correlated and anisotropic, the corners' are not. With ``robot_noise="fixed"`` (the default) the
robot poses are taken as exact: the "floor" fit, the smallest corner error reachable through the
measured chain (Koide and Menegatti's objective).

The parameters and their perturbations are those of the likelihood (global ``(a, b, c, d)`` of X
and Y, then the intrinsics; local ``(e_i, f_i)`` of each gripper pose): :class:`CornerProblem` is a
problem on the engine of :mod:`handeye.estimation.engine` (rows of 2 pixels mapped to their pose,
the robot measurements as priors on the local blocks, the same Schur complement). The noise
levels, when not given, are estimated in the loop by variance-component estimation (Förstner
1979): each group's (pixels, robot rotation, robot translation) weighted sum of squares equals its
share of the redundancy (one minus the leverages); with a robust loss the pixel noise is the robust
scale (1.4826 times the median absolute corner error) instead. The robust threshold is that of the
pose likelihood, ``k^2 = 12 scale^2`` on a corner's squared whitened error.

The measure to report is :func:`chain_reprojection`: the corners projected with ``T_cam_target``
predicted from the MEASURED robot poses, X, Y and the intrinsics: the ground-truth-free error of a
calibration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.estimation.engine import (
    NOISE_ADOPT,
    Block,
    Evaluation,
    Linearization,
    RobustLoss,
    ScalarBlock,
    SE3Block,
    Solution,
    State,
    VectorBlock,
    covariance_of,
    hat_diagonal,
    least_squares,
    leave_one_out,
    normal_equations,
    solve_reduced,
)
from handeye.estimation.likelihood import chain_derivatives, chain_prediction, robot_jacobian
from handeye.estimation.model import Loss
from handeye.geometry import rotvec_from_matrix, skew, tangent_difference
from handeye.geometry.camera import intrinsic_vector, project_with_jacobians, split_intrinsics

__all__ = [
    "Corners",
    "HeldOutImages",
    "ReprojectionFit",
    "chain_reprojection",
    "intrinsics_sensitivity",
    "leave_one_image_out",
    "pose_reprojection",
    "refine_reprojection",
    "row_response",
    "scaled",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Smallest noise level kept (radians, metres, pixels): a group whose variance estimate vanishes
#: is held here rather than at zero.
NOISE_FLOOR = 1e-7


@dataclass(frozen=True)
class Corners:
    """Board corners seen in the images: ``image`` (m,) the pose index of each corner,
    ``object_points`` (m, 3) in the target frame (metres), ``image_points`` (m, 2) in pixels."""

    image: IntArray
    object_points: Array
    image_points: Array

    @classmethod
    def from_views(
        cls, object_points: list[npt.ArrayLike], image_points: list[npt.ArrayLike]
    ) -> Corners:
        """From one (k_i, 3) and one (k_i, 2) array per pose, in pose order."""
        if len(object_points) != len(image_points):
            raise InputError(
                f"{len(object_points)} object point sets but {len(image_points)} image point sets"
            )
        counts = [len(np.asarray(o)) for o in object_points]
        for i, u in enumerate(image_points):
            found = len(np.asarray(u))
            if found != counts[i]:
                raise InputError(f"view {i}: {counts[i]} object points but {found} image points")
        return cls(
            np.repeat(np.arange(len(counts)), counts).astype(np.int64),
            np.concatenate([np.asarray(o, dtype=np.float64).reshape(-1, 3) for o in object_points]),
            np.concatenate([np.asarray(u, dtype=np.float64).reshape(-1, 2) for u in image_points]),
        )

    def __len__(self) -> int:
        return len(self.image)


def chain_reprojection(
    T_base_gripper: Array,
    corners: Corners,
    K: npt.ArrayLike,
    dist: npt.ArrayLike,
    X: Array,
    Y: Array,
    *,
    setup: str,
    model: str = "plumb_bob",
) -> tuple[Array, Array]:
    """Corner errors through the robot chain: the corners projected (camera ``model``, see
    :mod:`handeye.geometry.camera`) with ``T_cam_target`` predicted from ``T_base_gripper``
    (measured), X and Y. Returns the per-corner error vectors (m, 2) in pixels and the per-pose
    RMS of the error lengths (n,), as OpenCV reports reprojection errors (NaN for a pose without
    corners)."""
    P = chain_prediction(T_base_gripper, X, Y, setup)
    uv = _project(P, corners, K, dist, model)[0]
    err = corners.image_points - uv
    n = len(T_base_gripper)
    count = np.bincount(corners.image, minlength=n)
    sq = np.bincount(corners.image, weights=np.sum(err * err, axis=1), minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(sq / np.where(count > 0, count, np.nan))
    return err, rms


def _project(
    P: Array, corners: Corners, K: npt.ArrayLike, dist: npt.ArrayLike, model: str
) -> tuple[Array, Array, Array, Array]:
    """Pixels, d(pixels)/d(point), d(pixels)/d(intrinsics) and the camera-frame points."""
    R = P[corners.image, :3, :3]
    p = np.einsum("mij,mj->mi", R, corners.object_points) + P[corners.image, :3, 3]
    uv, Jp, Ji = project_with_jacobians(p, K, dist, model)
    return uv, Jp, Ji, p


@dataclass
class ReprojectionFit:
    """Result of :func:`refine_reprojection`.

    Attributes
    ----------
    X, Y:
        (4, 4) estimates.
    G:
        (n, 4, 4) estimated true gripper poses (the measured ones when the robot is fixed).
    K, dist:
        Intrinsics (refined when asked).
    covariance:
        Covariance of the global parameters: X rotation and translation, Y rotation and
        translation (radians, metres; rotations about the parent frames' axes), then the
        intrinsics when refined.
    pixel_sigma, robot_rotation_sigma, robot_translation_sigma:
        The noise levels used as weights at the end (estimated unless given).
    chain_rms_px, per_image_rms_px:
        Corner RMS through the robot chain with the MEASURED robot poses
        (:func:`chain_reprojection`).
    weights:
        (m,) robust-loss weights of the corners.
    iterations, converged, message:
        Convergence report.
    scale, scale_estimated:
        The board scale ``s`` (object points times ``s`` are metric; 1 unless estimated) and
        whether it was estimated (its variance is then the last entry of ``covariance``).
    problem, solution:
        The engine problem and its optimum (for :func:`leave_one_image_out`).
    model:
        The camera model of ``K``, ``dist`` (:mod:`handeye.geometry.camera`).
    """

    X: Array
    Y: Array
    G: Array
    K: Array
    dist: Array
    covariance: Array
    pixel_sigma: float
    robot_rotation_sigma: float
    robot_translation_sigma: float
    chain_rms_px: float
    per_image_rms_px: Array
    weights: Array
    iterations: int
    converged: bool
    message: str
    noise_source: str = "estimated"
    robot_model: str = "fixed"
    scale: float = 1.0
    scale_estimated: bool = False
    problem: CornerProblem | None = field(default=None, repr=False)
    solution: Solution | None = field(default=None, repr=False)
    model: str = "plumb_bob"

    @property
    def scale_std(self) -> float | None:
        """1-sigma of the board scale (linearised), None when held at 1."""
        if not self.scale_estimated:
            return None
        return float(np.sqrt(max(self.covariance[-1, -1], 0.0)))


class CornerProblem:
    """The corner model as an engine problem: global blocks X, Y (left SE(3)), with
    ``refine_intrinsics`` the intrinsic vector ``(fx, fy, cx, cy, *dist)`` (natural sizes 1 px
    and 0.01 for the stopping rule) and with ``estimate_scale`` the board scale ``s`` (a
    :class:`~handeye.estimation.engine.ScalarBlock`: the object points are ``s o_k``, which is
    the camera's translations times ``s``); local blocks the true gripper poses when the robot
    is adjusted, with the robot measurements as priors; one row of 2 whitened pixels per corner.
    The noise levels ``sigma`` (pixels, robot rotation, robot translation) whiten the residuals
    and are re-estimated by variance components when asked (:meth:`update_noise`). ``model`` is
    the camera model (:mod:`handeye.geometry.camera`): with ``"equidistant"`` the intrinsic block
    is ``(fx, fy, cx, cy, k1..k4)``."""

    def __init__(
        self,
        Gt: Array,
        corners: Corners,
        setup: str,
        theta: Array,
        refine_intrinsics: bool,
        adjust_robot: bool,
        loss: RobustLoss,
        sigma: Array,
        estimate: tuple[bool, bool],
        estimate_scale: bool = False,
        model: str = "plumb_bob",
    ) -> None:
        self.Gt, self.corners, self.setup, self.model = Gt, corners, setup, model
        self.adjust_robot, self.loss, self.sigma = adjust_robot, loss, sigma
        self.estimate_pixels, self.estimate_robot = estimate
        self.theta = theta  # the intrinsics (the start when refined)
        self.refine_intrinsics, self.estimate_scale = refine_intrinsics, estimate_scale
        intrinsics = VectorBlock(np.array([1.0] * 4 + [0.01] * (len(theta) - 4)))
        self.blocks: tuple[Block, ...] = (SE3Block(), SE3Block())
        if refine_intrinsics:
            self.blocks = (*self.blocks, intrinsics)
        if estimate_scale:
            self.blocks = (*self.blocks, ScalarBlock(1e-3))

    def values(self, state: State) -> tuple[Array, Array, Array, Array, float]:
        """X, Y, the camera matrix, the distortion and the board scale of a state."""
        X, Y, *rest = state.globals
        theta = rest[0] if self.refine_intrinsics else self.theta
        scale = float(rest[-1]) if self.estimate_scale else 1.0
        K, dist = split_intrinsics(theta)
        return X, Y, K, dist, scale

    def _camera(self, state: State) -> tuple[Array, Array, Array, Corners]:
        """The predicted camera poses (n, 4, 4), the intrinsics ``K``, ``dist`` and the corners
        with their object points scaled."""
        X, Y, K, dist, scale = self.values(state)
        corners = self.corners
        if self.estimate_scale:
            corners = Corners(corners.image, scale * corners.object_points, corners.image_points)
        return chain_prediction(state.local, X, Y, self.setup), K, dist, corners

    def evaluate(self, state: State) -> Evaluation:
        """Whitened corner rows (m, 2), robot priors (n, 6) when adjusted, and the robot rotation
        residuals (n, 3) as ``extra``."""
        P, K, dist, corners = self._camera(state)
        uv = _project(P, corners, K, dist, self.model)[0]
        rc = (corners.image_points - uv) / self.sigma[0]
        G, sig = state.local, self.sigma
        rot = rotvec_from_matrix(np.swapaxes(G[:, :3, :3], -1, -2) @ self.Gt[:, :3, :3])
        rr = np.concatenate([rot / sig[1], (self.Gt[:, :3, 3] - G[:, :3, 3]) / sig[2]], axis=1)
        return Evaluation(rc, rr if self.adjust_robot else None, rot)

    def linearize(self, state: State, evaluation: Evaluation) -> Linearization:
        """Whitened corner Jacobians, global (m, 2, g) and local (m, 2, 6), and the robot's."""
        P, K, dist, corners = self._camera(state)
        X, Y = state.globals[0], state.globals[1]
        _, Jp, Ji, _ = _project(P, corners, K, dist, self.model)
        d = chain_derivatives(state.local, X, Y, self.setup)
        img, sig = corners.image, self.sigma
        # dp = -R_P [o]x rho + dt  (the rotation of P perturbed on the right)
        RPo = -P[img, :3, :3] @ skew(corners.object_points)  # (m, 3, 3)
        Jg = -(Jp @ (RPo @ d.drho_g[img] + d.dtp_g[img])) / sig[0]
        if self.refine_intrinsics:
            Jg = np.concatenate([Jg, -Ji / sig[0]], axis=2)
        if self.estimate_scale:  # dp/ds = R_P o (the unscaled object point)
            Ro = np.einsum("mij,mj->mi", P[img, :3, :3], self.corners.object_points)
            Jg = np.concatenate([Jg, -(Jp @ Ro[:, :, None]) / sig[0]], axis=2)
        if not self.adjust_robot:
            return Linearization(Jg)
        Jl = -(Jp @ (RPo @ d.drho_l[img] + d.dtp_l[img])) / sig[0]
        Jr = robot_jacobian(evaluation.extra, sig[1], sig[2])
        return Linearization(Jg, Jl, img, len(self.Gt), Jr)

    def update_noise(
        self, evaluation: Evaluation, linearization: Linearization, weights: Array
    ) -> float:
        """One variance-component step on the noise levels asked for (a robust scale of the
        pixels with a robust loss); adopted when a log level moves by more than NOISE_ADOPT."""
        if not (self.estimate_pixels or self.estimate_robot):
            return 0.0
        if not self.adjust_robot:  # no priors: the redundancy is 2 m less the global parameters
            return self._update_pixels(evaluation, linearization, weights)
        reduced = normal_equations(linearization, evaluation, weights, 0.0)
        hc, hr = hat_diagonal(linearization, weights, reduced)
        rc, rr, sig = evaluation.rows, evaluation.prior, self.sigma
        new = _variance_components(rc, rr, hc, hr, weights, sig, self.estimate_robot)
        if not self.estimate_pixels:
            new[0] = sig[0]
        elif self.loss.kind != "none":  # with a robust loss, a robust scale: outliers must not
            new[0] = max(sig[0] * 1.4826 * float(np.median(np.abs(rc))), NOISE_FLOOR)
        change = float(np.max(np.abs(np.log(new / sig))))
        if change > NOISE_ADOPT:
            self.sigma = new
        return change

    def _update_pixels(
        self, evaluation: Evaluation, linearization: Linearization, weights: Array
    ) -> float:
        """The pixel level alone, the robot held exact: ``sum w r^2 / (2 m - g)`` (the leverages
        sum to the g global parameters), or the robust scale with a robust loss."""
        rc, sig = evaluation.rows, self.sigma
        if self.loss.kind != "none":
            new = sig[0] * 1.4826 * float(np.median(np.abs(rc)))
        else:
            redundancy = max(rc.size - linearization.Jg.shape[2], 1)
            new = sig[0] * math.sqrt(float(np.sum(weights[:, None] * rc * rc)) / redundancy)
        new = max(new, NOISE_FLOOR)
        change = abs(math.log(new / sig[0]))
        if change > NOISE_ADOPT:
            self.sigma = np.array([new, sig[1], sig[2]])
        return change


def _variance_components(
    rc: Array, rr: Array | None, hc: Array, hr: Array, w: Array, sig: Array, estimate_robot: bool
) -> Array:
    """One Förstner step: ``sigma_k^2 <- sigma_k^2 sum_k w r^2 / sum_k (1 - h)`` for the groups
    pixels, robot rotation, robot translation (the robot ones only when ``estimate_robot``)."""
    new = sig.copy()
    groups = [(w[:, None] * rc * rc, hc, 0)]
    if estimate_robot and rr is not None:
        groups += [(rr[:, 0:3] ** 2, hr[:, 0:3], 1), (rr[:, 3:6] ** 2, hr[:, 3:6], 2)]
    for sq, h, k in groups:
        redundancy = float(np.sum(1.0 - h))
        if redundancy > 1e-6:
            new[k] = max(sig[k] * np.sqrt(max(float(np.sum(sq)) / redundancy, 0.0)), NOISE_FLOOR)
    return new


def refine_reprojection(
    T_base_gripper: Array,
    corners: Corners,
    K: npt.ArrayLike,
    dist: npt.ArrayLike,
    X0: Array,
    Y0: Array,
    *,
    setup: str,
    pixel_sigma: float | None = None,
    robot_noise: tuple[float, float] | str = "fixed",
    refine_intrinsics: bool = False,
    estimate_scale: bool = False,
    loss: Loss = "none",
    loss_scale: float = 3.0,
    max_iterations: int = 50,
    tolerance: float = 1e-10,
    warm: ReprojectionFit | None = None,
    model: str = "plumb_bob",
) -> ReprojectionFit:
    """Refine X and Y (and the intrinsics) on the corners' reprojection error through the chain.

    Parameters
    ----------
    T_base_gripper:
        (n, 4, 4) measured robot poses, one per image with corners (validated).
    corners:
        The detected corners (:class:`Corners`), ``image`` indexing ``T_base_gripper``.
    K, dist:
        Intrinsics (the starting values when ``refine_intrinsics``).
    X0, Y0:
        Starting values (e.g. from :func:`handeye.calibrate` on PnP poses).
    setup:
        ``"eye-in-hand"`` or ``"eye-to-hand"``.
    pixel_sigma:
        Corner noise (pixels, 1 sigma per coordinate); estimated when None.
    robot_noise:
        How to treat the robot poses: ``"fixed"`` (default: exact, the floor fit of Koide and
        Menegatti), ``"estimated"`` (noisy measurements, levels by variance components) or
        ``(rotation rad, translation m)`` (noisy measurements with these levels).
    refine_intrinsics:
        Also refine ``(fx, fy, cx, cy, *dist)``.
    estimate_scale:
        Also estimate the board scale ``s`` (object points ``s o_k``; equivalently the camera's
        translations times ``s``): a printed board or a square size a few percent off.
    loss, loss_scale:
        Robust loss on each corner's whitened error (``"none"``, ``"huber"``, ``"cauchy"``) and its
        threshold in standard deviations.
    max_iterations, tolerance:
        Levenberg-Marquardt stopping rules.
    warm:
        A fit of the same data (another model) to start from: its X, Y, intrinsics, scale, true
        gripper poses (when the robot is adjusted) and noise levels replace the starting values.
    model:
        The camera model of ``K``, ``dist`` (``"equidistant"`` or a pinhole model, see
        :mod:`handeye.geometry.camera`).
    """
    robust = RobustLoss(loss, loss_scale, 12.0)  # the pose's threshold, k^2 = 12 scale^2
    if len(corners) == 0:
        raise InputError("no corners to refine on")
    Gt = np.asarray(T_base_gripper, dtype=np.float64)
    if isinstance(robot_noise, str) and robot_noise not in ("fixed", "estimated"):
        raise InputError(
            "robot_noise must be 'fixed', 'estimated' or (rotation, translation); "
            f"got {robot_noise!r}"
        )
    given = None if isinstance(robot_noise, str) else tuple(float(v) for v in robot_noise)
    theta0 = intrinsic_vector(K, dist) if warm is None else intrinsic_vector(warm.K, warm.dist)
    sigma = np.array([pixel_sigma or 1.0, given[0] if given else 1e-4, given[1] if given else 1e-4])
    if warm is not None and warm.robot_model != "fixed" and given is None:
        sigma[1:] = warm.robot_rotation_sigma, warm.robot_translation_sigma
    adjust = robot_noise != "fixed"
    problem = CornerProblem(
        Gt,
        corners,
        setup,
        theta0,
        refine_intrinsics,
        adjust,
        robust,
        sigma,
        (pixel_sigma is None, robot_noise == "estimated"),
        estimate_scale,
        model,
    )
    X = np.array(X0 if warm is None else warm.X, dtype=np.float64)
    Y = np.array(Y0 if warm is None else warm.Y, dtype=np.float64)
    values: tuple[Any, ...] = (X, Y, theta0) if refine_intrinsics else (X, Y)
    if estimate_scale:
        values = (*values, warm.scale if warm is not None else 1.0)
    G0 = warm.G if warm is not None and adjust and warm.robot_model != "fixed" else Gt
    start = State(values, G0.copy())
    if pixel_sigma is None:  # start from a robust scale of the corner errors at the initial values
        rc0 = problem.evaluate(start).rows * sigma[0]
        problem.sigma[0] = max(1.4826 * float(np.median(np.abs(rc0))), NOISE_FLOOR)
    sol = least_squares(
        problem, start, max_iterations=max_iterations, tolerance=tolerance, step_tolerance=1e-9
    )
    return _result(sol, problem, Gt, corners, setup, robot_noise)


def _result(
    sol: Solution,
    problem: CornerProblem,
    Gt: Array,
    corners: Corners,
    setup: str,
    robot_noise: tuple[float, float] | str,
) -> ReprojectionFit:
    """The fit record at the engine's optimum (the chain error with the measured robot poses)."""
    X, Y, K_fit, dist_fit, scale = problem.values(sol.state)
    err, per_image = chain_reprojection(
        Gt, scaled(corners, scale), K_fit, dist_fit, X, Y, setup=setup, model=problem.model
    )
    estimated = problem.estimate_pixels or problem.estimate_robot
    sig = problem.sigma
    return ReprojectionFit(
        X=X,
        Y=Y,
        G=sol.state.local,
        K=K_fit,
        dist=dist_fit,
        covariance=covariance_of(sol.reduced.S),
        pixel_sigma=float(sig[0]),
        robot_rotation_sigma=float(sig[1]),
        robot_translation_sigma=float(sig[2]),
        chain_rms_px=float(np.sqrt(np.mean(np.sum(err * err, axis=1)))),
        per_image_rms_px=per_image,
        weights=sol.weights,
        iterations=sol.report.iterations,
        converged=sol.report.converged,
        message=sol.report.message,
        noise_source="estimated" if estimated else "given",
        robot_model=robot_noise if isinstance(robot_noise, str) else "given",
        scale=scale,
        scale_estimated=problem.estimate_scale,
        problem=problem,
        solution=sol,
        model=problem.model,
    )


def scaled(corners: Corners, scale: float) -> Corners:
    """The corners with their object points times ``scale`` (themselves at 1)."""
    if scale == 1.0:
        return corners
    return Corners(corners.image, scale * corners.object_points, corners.image_points)


def pose_reprojection(
    T_cam_target: Array,
    corners: Corners,
    K: npt.ArrayLike,
    dist: npt.ArrayLike,
    model: str = "plumb_bob",
) -> Array:
    """Corner errors (m, 2) in pixels under each image's own pose ``T_cam_target`` (n, 4, 4)
    (PnP's), the measure the chain's errors are held against."""
    return corners.image_points - _project(np.asarray(T_cam_target), corners, K, dist, model)[0]


@dataclass(frozen=True)
class HeldOutImages:
    r"""Leave one image out, to one Gauss-Newton step from the optimum
    (:func:`~handeye.estimation.engine.leave_one_out` with the corners' image as the group).

    ``steps`` (n, g): the change of the global parameters when image v is left out;
    ``squared_px`` (n,): the sum of the squared errors (pixels^2) of image v's corners predicted
    through the chain with its MEASURED robot pose by the fit without it (the prediction
    linearised, ``e_v = r_v + J_v d_v``); ``counts`` (n,): its corners."""

    steps: Array
    squared_px: Array
    counts: IntArray

    @property
    def rms_px(self) -> float:
        """The held-out corner RMS over all images (pixels)."""
        return math.sqrt(float(np.sum(self.squared_px)) / max(int(np.sum(self.counts)), 1))


#: An image whose one-step held-out RMS is beyond this many times its RMS in the fit is beyond
#: the step's linear range (a direction the image alone determined): it is refitted instead.
LOO_TRUST = 5.0


def leave_one_image_out(fit: ReprojectionFit, *, exact: bool = False) -> HeldOutImages:
    """The leave-one-image-out changes and held-out errors of a fit (:class:`HeldOutImages`):
    one Gauss-Newton step from the optimum (O(n) batched solves, no refit), except for the
    images whose step is beyond its linear range (a held-out RMS beyond ``LOO_TRUST`` times the
    image's RMS in the fit), which are refitted without them from the optimum; with ``exact``,
    every image is refitted."""
    problem, sol = fit.problem, fit.solution
    if problem is None or sol is None:
        raise ValueError("the fit keeps no problem to leave images out of")
    corners = problem.corners
    steps = leave_one_out(problem, sol, groups=corners.image)
    measured = CornerProblem(
        problem.Gt,
        corners,
        problem.setup,
        problem.theta,
        problem.refine_intrinsics,
        False,
        RobustLoss(),
        problem.sigma.copy(),
        (False, False),
        problem.estimate_scale,
        problem.model,
    )
    state = State(sol.state.globals, problem.Gt)
    ev = measured.evaluate(state)
    lin = measured.linearize(state, ev)
    rows = ev.rows + np.einsum("mkg,mg->mk", lin.Jg, steps[corners.image])
    err = rows * problem.sigma[0]
    n = len(problem.Gt)
    squared = np.asarray(
        np.bincount(corners.image, weights=np.sum(err * err, axis=1), minlength=n), dtype=float
    )
    fitted = np.bincount(corners.image, weights=np.sum(ev.rows**2, axis=1), minlength=n)
    fitted = fitted * problem.sigma[0] ** 2
    beyond = ~(squared <= LOO_TRUST**2 * fitted + 1e-12)  # NaN too
    redo = np.arange(n) if exact else np.flatnonzero(beyond)
    for v in redo:  # a few images: a refit each
        steps[v], squared[v] = _refit_without(problem, sol, int(v))
    return HeldOutImages(steps, squared, np.bincount(corners.image, minlength=n).astype(np.int64))


def _refit_without(problem: CornerProblem, sol: Solution, v: int) -> tuple[Array, float]:
    """The fit without image ``v`` from the optimum ``sol``: the change of the global
    parameters (tangent space, block order) and the sum of squared errors (pixels^2) of image
    v's corners through the chain with its measured robot pose."""
    n = len(problem.Gt)
    keep = np.flatnonzero(np.arange(n) != v)
    where = np.full(n, -1)
    where[keep] = np.arange(n - 1)
    c = problem.corners
    rows = where[c.image] >= 0
    train = Corners(where[c.image[rows]], c.object_points[rows], c.image_points[rows])
    sub = CornerProblem(
        problem.Gt[keep],
        train,
        problem.setup,
        problem.theta,
        problem.refine_intrinsics,
        problem.adjust_robot,
        problem.loss,
        problem.sigma.copy(),
        (problem.estimate_pixels, problem.estimate_robot),
        problem.estimate_scale,
        problem.model,
    )
    start = State(sol.state.globals, sol.state.local[keep])
    out = least_squares(sub, start, max_iterations=20, tolerance=1e-10, step_tolerance=1e-9)
    step = _difference(problem.blocks, out.state.globals, sol.state.globals)
    X, Y, K, dist, scale = sub.values(out.state)
    one = Corners(
        np.zeros(int(np.sum(~rows)), dtype=np.int64), c.object_points[~rows], c.image_points[~rows]
    )
    err, _ = chain_reprojection(
        problem.Gt[v : v + 1],
        scaled(one, scale),
        K,
        dist,
        X,
        Y,
        setup=problem.setup,
        model=problem.model,
    )
    return step, float(np.sum(err * err))


def _difference(blocks: tuple[Block, ...], a: tuple[Any, ...], b: tuple[Any, ...]) -> Array:
    """``a - b`` in the blocks' tangent spaces: ``(log(R_a R_b^T), t_a - t_b)`` for an SE(3)
    block (perturbed on the left), the plain difference otherwise."""
    parts = []
    for block, x, y in zip(blocks, a, b, strict=True):
        if isinstance(block, SE3Block):
            parts.append(tangent_difference(x, y))
        else:
            parts.append(np.atleast_1d(np.asarray(x, dtype=np.float64) - y))
    return np.concatenate(parts)


def intrinsics_sensitivity(fit: ReprojectionFit) -> Array:
    r"""How a fit that HOLDS the intrinsics ``theta = (fx, fy, cx, cy, *dist)`` moves its global
    parameters with them: (g, p) ``dx / dtheta = -S^{-1} J^T W dr / dtheta``, ``S`` the fit's
    reduced normal equations at its optimum (the true gripper poses and the board scale it
    estimates eliminated or solved with X and Y), ``J^T W`` its Jacobian and weights there, and
    ``dr / dtheta`` the corner rows' derivative, the intrinsic columns of the same problem's
    Jacobian with the intrinsics freed (:meth:`CornerProblem.linearize`: no second projection
    Jacobian). The robot's priors do not depend on ``theta``. Intrinsics of covariance ``C``
    then add ``G C G^T`` to the fit's covariance (exactly, to first order)."""
    problem, sol = fit.problem, fit.solution
    if problem is None or sol is None:
        raise ValueError("the refinement's problem and solution are needed")
    if problem.refine_intrinsics:
        raise ValueError("the fit refines the intrinsics: its covariance already holds them")
    freed = CornerProblem(
        problem.Gt,
        problem.corners,
        problem.setup,
        problem.theta,
        True,
        problem.adjust_robot,
        problem.loss,
        problem.sigma.copy(),
        (False, False),
        problem.estimate_scale,
        problem.model,
    )
    X, Y, *rest = sol.state.globals
    state = State((X, Y, problem.theta, *rest), sol.state.local)
    p = len(problem.theta)
    dr = freed.linearize(state, freed.evaluate(state)).Jg[:, :, 12 : 12 + p]
    lin = problem.linearize(sol.state, sol.evaluation)
    prior = np.zeros((len(problem.Gt), 6)) if problem.adjust_robot else None
    return np.stack([row_response(fit, lin, Evaluation(dr[:, :, j], prior)) for j in range(p)], 1)


def row_response(fit: ReprojectionFit, lin: Linearization, derivative: Evaluation) -> Array:
    """(g,) how the fit's global parameters move with a change of its rows (and prior rows):
    ``dx = -S^{-1} J^T W dr``, ``derivative`` holding ``dr`` (the fit's reduced normal
    equations ``S`` and weights at its optimum, ``lin`` its linearisation there)."""
    assert fit.solution is not None
    sol = fit.solution
    rhs = normal_equations(lin, derivative, sol.weights, 0.0).rhs
    return np.asarray(solve_reduced(sol.reduced.S, rhs)[0], dtype=np.float64)
