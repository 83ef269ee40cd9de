r"""Maximum likelihood on the absolute poses: errors in variables over X, Y and the true poses.

Model. The robot reports ``T~_base_gripper[i]`` and the camera ``T~_cam_target[i]``, both noisy. The
unknowns are X, Y and the true gripper poses ``G_i``; the true camera pose is then fixed by the
chain, ``P_i = inv(X) inv(G_i) Y`` (eye-in-hand) or ``P_i = inv(Y) G_i X`` (eye-to-hand). With the
noise model of :mod:`handeye.sim` (rotation noise in the pose's own frame, translation noise in the
parent frame, separate levels for robot and camera) the negative log-likelihood is, up to a
constant, half the sum of squares of the whitened residuals

.. math::
    r_i = \Big(\tfrac{\log(R_{G_i}^T \tilde R_{G_i})}{\sigma_{r,rot}},\;
               \tfrac{\tilde t_{G_i} - t_{G_i}}{\sigma_{r,trans}},\;
               \tfrac{\log(R_{P_i}^T \tilde R_{C_i})}{\sigma_{c,rot}},\;
               \tfrac{\tilde t_{C_i} - t_{P_i}}{\sigma_{c,trans}}\Big) \in \mathbb{R}^{12}.

Parameters and their perturbations (the tangent space of the reported covariances):
``X <- (exp([a]) R_X, t_X + b)`` and ``Y <- (exp([c]) R_Y, t_Y + d)`` (rotations in the parent
frame: gripper for X, base for Y), ``G_i <- (R_G exp([e_i]), t_G + f_i)``. The Jacobian is
analytic and block-arrow shaped: 12 global columns (a, b, c, d) and 6 local columns (e_i, f_i)
per pose.

Solver. A problem (:class:`PoseProblem`) on the least-squares engine of
:mod:`handeye.estimation.engine`: two global SE(3) blocks (X, Y), one local SE(3) block per pose
(G_i), one residual row of 12 per pose; Levenberg-Marquardt with the local blocks eliminated by the
Schur complement, ``S = H_gg - sum_i H_gl,i H_ll,i^-1 H_lg,i`` (12 x 12): each iteration costs O(n)
batched 6x6 solves. At the optimum ``S^-1`` is the covariance of (X, Y) with the true poses
marginalised (the Cramer-Rao bound evaluated at the estimate).

Heavy tails: an optional robust loss on each pose's squared whitened residual ``s_i = |r_i|^2``
(Huber or Cauchy, scale in units of the noise), by iteratively reweighted least squares.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from handeye.estimation.engine import (
    LOSSES,
    NULL_RTOL,
    Block,
    Evaluation,
    Linearization,
    RobustLoss,
    ScalarBlock,
    SE3Block,
    State,
    covariance_of,
    least_squares,
    leave_one_out,
    normal_equations,
    solve_reduced,
)
from handeye.estimation.model import Loss, NoiseModel
from handeye.geometry import rotvec_from_matrix, skew, transform_from

__all__ = [
    "LOSSES",
    "NULL_RTOL",
    "Fit",
    "PoseProblem",
    "Residuals12",
    "chain_prediction",
    "chain_residual_model",
    "cramer_rao_bound",
    "fit_maximum_likelihood",
    "information",
    "pose_residuals_whitened",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Residuals12:
    """Unwhitened residual blocks (n, 3) each, and the chain quantities the Jacobian needs."""

    robot_rot: Array
    robot_trans: Array
    camera_rot: Array
    camera_trans: Array


@dataclass
class Fit:
    """Result of :func:`fit_maximum_likelihood`.

    Attributes
    ----------
    X, Y:
        (4, 4) estimates.
    G:
        (n, 4, 4) estimated true gripper poses.
    covariance:
        (12, 12) covariance of ``(a, b, c, d)`` (X rotation, X translation, Y rotation, Y
        translation; 13 x 13 with the scale last when estimated), rotations in radians and
        translations in metres; ``S^-1`` at the optimum. Unobservable directions (see
        ``null_directions``) are excluded by a pseudo-inverse.
    noise:
        The noise model used for the final weights.
    weights:
        (n,) robust-loss weights of the poses (1 without a robust loss).
    cost:
        Half the sum of squared whitened (and robustly weighted) residuals.
    iterations, converged, message:
        Convergence report.
    null_directions:
        (k, 12) unit directions of the parameters that the data does not determine (empty when
        every direction is determined).
    information_eigenvalues:
        Eigenvalues of the scaled Schur complement, ascending (for diagnostics).
    information:
        (12, 12) the undamped Schur complement ``S`` at the optimum.
    leave_one_out:
        (n, 12) the one-step change of ``(a, b, c, d)`` (and the scale) when each pose is left
        out (:func:`~handeye.estimation.engine.leave_one_out`).
    scale, scale_std:
        The camera translation scale (1 when not estimated) and its 1-sigma (None then).
    """

    X: Array
    Y: Array
    G: Array
    covariance: Array
    noise: NoiseModel
    weights: Array
    cost: float
    iterations: int
    converged: bool
    message: str
    residuals: Residuals12
    null_directions: Array = field(default_factory=lambda: np.zeros((0, 12)))
    information_eigenvalues: Array = field(default_factory=lambda: np.zeros(12))
    information: Array = field(default_factory=lambda: np.zeros((12, 12)))
    leave_one_out: Array = field(default_factory=lambda: np.zeros((0, 12)))
    scale: float = 1.0
    scale_std: float | None = None


def _log_rotations(R: Array) -> Array:
    return rotvec_from_matrix(R)


def inverse_left_jacobian(phi: Array) -> Array:
    """``J_l(phi)^-1`` (n, 3, 3) of SO(3): ``log(exp(-d) exp(phi)) = phi - J_l^-1(phi) d + O(d^2)``.

    ``J_l^-1 = I - [phi]/2 + (1/theta^2 - (1 + cos theta) / (2 theta sin theta)) [phi]^2``, with the
    series ``1/12 + theta^2/720`` for the last coefficient near 0.
    """
    theta = np.linalg.norm(phi, axis=-1)
    small = theta < 1e-4
    t = np.where(small, 1.0, theta)
    coef = np.where(
        small,
        1.0 / 12.0 + theta**2 / 720.0,
        1.0 / t**2 - (1.0 + np.cos(t)) / (2.0 * t * np.sin(np.where(small, 1.0, t))),
    )
    P = skew(phi)
    return np.eye(3) - 0.5 * P + coef[:, None, None] * (P @ P)


def chain_prediction(G: Array, X: Array, Y: Array, setup: str) -> Array:
    """Predicted ``T_cam_target`` (n, 4, 4) through the chain."""
    RX, tX, RY, tY = X[:3, :3], X[:3, 3], Y[:3, :3], Y[:3, 3]
    RG, tG = G[:, :3, :3], G[:, :3, 3]
    if setup == "eye-in-hand":  # P = inv(X) inv(G) Y
        RP = RX.T @ np.swapaxes(RG, -1, -2) @ RY
        u = np.einsum("nji,nj->ni", RG, tY - tG)  # R_G^T (t_Y - t_G)
        tP = (u - tX) @ RX  # R_X^T (u - t_X)
    else:  # P = inv(Y) G X
        RP = RY.T @ RG @ RX
        v = np.einsum("nij,j->ni", RG, tX) + tG - tY
        tP = v @ RY  # R_Y^T v
    return transform_from(RP, tP)


def _residuals(
    Gt: Array, Ct: Array, G: Array, X: Array, Y: Array, setup: str, scale: float = 1.0
) -> Residuals12:
    """The residual blocks; with a camera translation ``scale`` (metres per camera unit) the
    camera's translation residual is ``t~_C - t_P / scale``, in the camera's units."""
    P = chain_prediction(G, X, Y, setup)
    RGt = np.swapaxes(G[:, :3, :3], -1, -2)
    RPt = np.swapaxes(P[:, :3, :3], -1, -2)
    return Residuals12(
        robot_rot=_log_rotations(RGt @ Gt[:, :3, :3]),
        robot_trans=Gt[:, :3, 3] - G[:, :3, 3],
        camera_rot=_log_rotations(RPt @ Ct[:, :3, :3]),
        camera_trans=Ct[:, :3, 3] - P[:, :3, 3] / scale,
    )


def pose_residuals_whitened(res: Residuals12, noise: NoiseModel) -> Array:
    """Whitened residual vectors (n, 12) in the order robot rot, robot trans, camera rot, trans."""
    s = noise.as_array()
    return np.concatenate(
        [
            res.robot_rot / s[0],
            res.robot_trans / s[1],
            res.camera_rot / s[2],
            res.camera_trans / s[3],
        ],
        axis=1,
    )


@dataclass(frozen=True)
class ChainDerivatives:
    """How the predicted camera pose ``P_i`` moves with the parameters: its rotation
    ``R_P exp([rho])`` and translation ``t_P + dt`` to first order, ``rho = drho_g theta +
    drho_l eta_i`` and ``dt = dtp_g theta + dtp_l eta_i`` with the global ``theta = (a, b, c, d)``
    (n, 3, 12 each) and the local ``eta_i = (e_i, f_i)`` (n, 3, 6 each)."""

    drho_g: Array
    dtp_g: Array
    drho_l: Array
    dtp_l: Array


def chain_derivatives(G: Array, X: Array, Y: Array, setup: str) -> ChainDerivatives:
    """The derivatives of the predicted camera poses (see :class:`ChainDerivatives`)."""
    n = len(G)
    RX, tX, RY, tY = X[:3, :3], X[:3, 3], Y[:3, :3], Y[:3, 3]
    RG, tG = G[:, :3, :3], G[:, :3, 3]
    RGt = np.swapaxes(RG, -1, -2)
    drho_g = np.zeros((n, 3, 12))
    dtp_g = np.zeros((n, 3, 12))
    drho_l = np.zeros((n, 3, 6))
    dtp_l = np.zeros((n, 3, 6))
    if setup == "eye-in-hand":
        RYtRG = RY.T @ RG  # (n, 3, 3)
        u = np.einsum("nij,nj->ni", RGt, tY - tG)
        w = u - tX
        RXt = RX.T
        drho_g[:, :, 0:3] = -RYtRG
        drho_g[:, :, 6:9] = RY.T
        drho_l[:, :, 0:3] = -RYtRG
        dtp_g[:, :, 0:3] = RXt @ skew(w)
        dtp_g[:, :, 3:6] = -RXt
        dtp_g[:, :, 9:12] = RXt @ RGt
        dtp_l[:, :, 0:3] = RXt @ skew(u)
        dtp_l[:, :, 3:6] = -(RXt @ RGt)
    else:
        RXt = RX.T
        v = np.einsum("nij,j->ni", RG, tX) + tG - tY
        drho_g[:, :, 0:3] = RXt
        drho_g[:, :, 6:9] = -(RXt @ RGt)
        drho_l[:, :, 0:3] = RXt
        dtp_g[:, :, 3:6] = RY.T @ RG
        dtp_g[:, :, 6:9] = RY.T @ skew(v)
        dtp_g[:, :, 9:12] = -RY.T
        dtp_l[:, :, 0:3] = -(RY.T @ RG @ skew(tX))
        dtp_l[:, :, 3:6] = RY.T
    return ChainDerivatives(drho_g, dtp_g, drho_l, dtp_l)


def robot_jacobian(robot_rot: Array, s_rot: float, s_trans: float) -> Array:
    """Whitened Jacobian (n, 6, 6) of the robot residuals with respect to the local parameters."""
    J = np.zeros((len(robot_rot), 6, 6))
    J[:, 0:3, 0:3] = -inverse_left_jacobian(robot_rot) / s_rot
    J[:, 3:6, 3:6] = -np.eye(3) / s_trans
    return J


def _jacobians(
    res: Residuals12,
    G: Array,
    X: Array,
    Y: Array,
    setup: str,
    noise: NoiseModel,
    scale: float | None = None,
) -> tuple[Array, Array]:
    """Whitened Jacobians of r_i: global (n, 12, 12) and local (n, 12, 6); with a ``scale``
    block, a 13th global column ``t_P / scale^2`` on the camera translation rows."""
    n = len(G)
    s = noise.as_array()
    k = 1.0 if scale is None else scale
    Jg = np.zeros((n, 12, 12 if scale is None else 13))
    Jl = np.zeros((n, 12, 6))
    Jl[:, 0:6] = robot_jacobian(res.robot_rot, s[0], s[1])  # robot residuals: local only
    d = chain_derivatives(G, X, Y, setup)
    Jinv = inverse_left_jacobian(res.camera_rot)
    Jg[:, 6:9, :12] = -(Jinv @ d.drho_g) / s[2]
    Jl[:, 6:9] = -(Jinv @ d.drho_l) / s[2]
    Jg[:, 9:12, :12] = -d.dtp_g / (k * s[3])
    Jl[:, 9:12] = -d.dtp_l / (k * s[3])
    if scale is not None:
        Jg[:, 9:12, 12] = chain_prediction(G, X, Y, setup)[:, :3, 3] / (k * k * s[3])
    return Jg, Jl


def chain_residual_model(
    T_base_gripper: Array, T_cam_target: Array, X: Array, Y: Array, setup: str
) -> tuple[Array, Array, Array, Array]:
    """The camera-side residual of each pose at the measured robot pose, how robot noise enters
    it, ``eps_i ~ -A_rot,i e_i - A_trans,i f_i + camera noise`` to first order, and its Jacobian
    with respect to the parameters of X and Y.

    Returns ``eps`` (n, 6) (rotation, translation), ``A_rot`` (n, 6, 3), ``A_trans`` (n, 6, 3) and
    ``J`` (n, 6, 12).
    """
    unit = NoiseModel(1.0, 1.0, 1.0, 1.0)
    res = _residuals(T_base_gripper, T_cam_target, T_base_gripper, X, Y, setup)
    Jg, Jl = _jacobians(res, T_base_gripper, X, Y, setup, unit)
    eps = np.concatenate([res.camera_rot, res.camera_trans], axis=1)
    return eps, -Jl[:, 6:, 0:3], -Jl[:, 6:, 3:6], Jg[:, 6:, :]


class PoseProblem:
    """The absolute-pose likelihood as an engine problem: global blocks X and Y (left SE(3)) and,
    with ``scale``, the camera translation scale (a :class:`ScalarBlock`, metres per camera unit);
    local blocks the true gripper poses, one row of 12 whitened residuals per pose, no priors (the
    robot residuals are in the row, under the robust loss with the camera's)."""

    blocks: tuple[Block, ...] = (SE3Block(), SE3Block())

    def __init__(
        self,
        Gt: Array,
        Ct: Array,
        setup: str,
        noise: NoiseModel,
        loss: RobustLoss,
        scale: bool = False,
    ) -> None:
        self.Gt, self.Ct, self.setup, self.noise, self.loss = Gt, Ct, setup, noise, loss
        self.scale = scale
        if scale:
            self.blocks = (SE3Block(), SE3Block(), ScalarBlock(0.01))

    def evaluate(self, state: State) -> Evaluation:
        X, Y = state.globals[:2]
        k = float(state.globals[2]) if self.scale else 1.0
        res = _residuals(self.Gt, self.Ct, state.local, X, Y, self.setup, k)
        return Evaluation(pose_residuals_whitened(res, self.noise), extra=res)

    def linearize(self, state: State, evaluation: Evaluation) -> Linearization:
        X, Y = state.globals[:2]
        k = float(state.globals[2]) if self.scale else None
        Jg, Jl = _jacobians(evaluation.extra, state.local, X, Y, self.setup, self.noise, k)
        return Linearization(Jg, Jl)

    def update_noise(
        self, evaluation: Evaluation, linearization: Linearization, weights: Array
    ) -> float:
        return 0.0


def fit_maximum_likelihood(
    T_base_gripper: Array,
    T_cam_target: Array,
    X0: Array,
    Y0: Array,
    *,
    setup: str,
    noise: NoiseModel,
    loss: Loss = "none",
    loss_scale: float = 3.0,
    fixed: Array | None = None,
    scale: float | None = None,
    max_iterations: int = 50,
    tolerance: float = 1e-9,
) -> Fit:
    """Maximise the likelihood of the absolute poses over X, Y and the true gripper poses.

    Parameters
    ----------
    T_base_gripper, T_cam_target:
        (n, 4, 4) measured poses (validated).
    X0, Y0:
        Initial estimates (e.g. from a closed-form solver); the true poses start at the measured.
    setup:
        ``"eye-in-hand"`` or ``"eye-to-hand"``.
    noise:
        Noise levels used as weights (see :func:`handeye.estimation.noise.estimate_noise`).
    loss:
        ``"none"``, ``"huber"`` or ``"cauchy"`` on each pose's whitened residual; ``loss_scale`` is
        the threshold in standard deviations (per residual component).
    fixed:
        (k, 12) parameter directions held at their initial values (a gauge for degenerate motion:
        the directions the motions cannot determine); excluded from the covariance too.
    scale:
        None (the camera's translations are metric), or the start of the camera translation
        scale to estimate with X and Y (a 13th parameter, metres per camera unit).
    max_iterations, tolerance:
        Stop after so many Levenberg-Marquardt iterations, or when the relative decrease of the
        cost and the step are below ``tolerance``.

    Returns
    -------
    Fit
    """
    problem = PoseProblem(
        T_base_gripper,
        T_cam_target,
        setup,
        noise,
        RobustLoss(loss, loss_scale, 12.0),
        scale=scale is not None,
    )
    g = 12 if scale is None else 13
    fixed = None if fixed is None else np.asarray(fixed, dtype=np.float64)
    if fixed is not None and fixed.shape[1] < g:
        fixed = np.pad(fixed, ((0, 0), (0, g - fixed.shape[1])))
    values: tuple[object, ...] = (X0.copy(), Y0.copy())
    if scale is not None:
        values = (*values, float(scale))
    start = State(values, T_base_gripper.copy())
    sol = least_squares(
        problem, start, fixed=fixed, max_iterations=max_iterations, tolerance=tolerance
    )
    X, Y = sol.state.globals[:2]
    _, evals, null = solve_reduced(sol.reduced.S, sol.reduced.rhs, fixed)
    covariance = covariance_of(sol.reduced.S, fixed)
    return Fit(
        X=X,
        Y=Y,
        G=sol.state.local,
        covariance=covariance,
        noise=noise,
        weights=sol.weights,
        cost=sol.report.cost,
        iterations=sol.report.iterations,
        converged=sol.report.converged,
        message=sol.report.message,
        residuals=sol.evaluation.extra,
        null_directions=null,
        information_eigenvalues=evals,
        information=sol.reduced.S,
        leave_one_out=leave_one_out(problem, sol, fixed=fixed),
        scale=1.0 if scale is None else float(sol.state.globals[2]),
        scale_std=None if scale is None else float(np.sqrt(max(covariance[12, 12], 0.0))),
    )


def information(
    T_base_gripper: Array,
    T_cam_target: Array,
    X: Array,
    Y: Array,
    *,
    setup: str,
    noise: NoiseModel,
    scale: float | None = None,
) -> Array:
    """The Schur complement ``S`` (12, 12) at (X, Y) with the true poses at the measured ones:
    the information about (X, Y) the data holds (its inverse is the Cramér-Rao bound there);
    with a camera translation ``scale`` (metres per camera unit) estimated too, (13, 13) with
    the scale last."""
    problem = PoseProblem(
        T_base_gripper, T_cam_target, setup, noise, RobustLoss(), scale=scale is not None
    )
    state = State((X, Y) if scale is None else (X, Y, float(scale)), T_base_gripper)
    ev = problem.evaluate(state)
    return normal_equations(problem.linearize(state, ev), ev, np.ones(len(ev.rows)), 0.0).S


def cramer_rao_bound(
    T_base_gripper: Array,
    T_cam_target: Array,
    X: Array,
    Y: Array,
    *,
    setup: str,
    noise: NoiseModel,
    scale: float | None = None,
) -> Array:
    """The Cramér-Rao bound (12, 12) on (X, Y) at noise-free poses: the inverse of
    :func:`information` (the true gripper poses marginalised); (13, 13) with the camera
    translation ``scale`` estimated too. Pass the TRUE poses, X, Y (and scale)."""
    S = information(T_base_gripper, T_cam_target, X, Y, setup=setup, noise=noise, scale=scale)
    return covariance_of(S)
