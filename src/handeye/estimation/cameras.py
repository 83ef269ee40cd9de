r"""Maximum likelihood for several cameras on one robot: one robot trajectory, k camera streams.

Model. The robot reports ``T~_base_gripper[i]`` once per pose; camera ``c`` reports
``T~_cam_target[c, i]`` at the poses where it saw the target. The unknowns are the true gripper
poses ``G_i`` (shared by every camera: the robot's error at pose i is common to every camera's
residual at pose i), and per camera an ``X_c`` and a ``Y_c``, some of them one shared block:

- eye-in-hand, one board (``shared="Y"``): ``X_c = T_gripper_cam_c``, one ``Y = T_base_target``;
- eye-to-hand, one target on the gripper (``shared="X"``): one ``X = T_gripper_target``,
  ``Y_c = T_base_cam_c``;
- nothing shared (``shared=None``): an ``X_c`` and a ``Y_c`` per camera.

The negative log-likelihood is, up to a constant, half the sum of squares of the robot residual
of each pose (a prior on the local block ``G_i``) and of the camera residual of each observation

.. math::
    p_i = \Big(\tfrac{\log(R_{G_i}^T \tilde R_{G_i})}{\sigma_{r,rot}},
               \tfrac{\tilde t_{G_i} - t_{G_i}}{\sigma_{r,trans}}\Big),\qquad
    r_{ci} = \Big(\tfrac{\log(R_{P_{ci}}^T \tilde R_{C_{ci}})}{\sigma_{c,rot}},
               \tfrac{\tilde t_{C_{ci}} - t_{P_{ci}}}{\sigma_{c,trans}}\Big),

with ``P_ci`` the camera pose predicted by the chain of camera c (:func:`~handeye.estimation.
likelihood.chain_prediction`). The residuals and their Jacobians are those of the one-camera
:class:`~handeye.estimation.likelihood.PoseProblem`, evaluated per camera and scattered into the
columns of that camera's blocks; the rows of one pose share its local block, so the engine's
Schur complement marginalises the robot error that correlates the cameras. Tangent convention of
every block (and of the covariance): ``T <- (exp([a]) R, t + b)``, rotations in the parent
frame, as :attr:`handeye.Calibration.covariance_X`.

Noise levels. Given, or estimated in the loop by variance components (Förstner): before each
step ``sigma_k^2 <- sigma_k^2 sum_k w r^2 / sum_k (1 - h)`` over the groups robot rotation, robot
translation and, per camera, rotation and translation, with ``h`` the leverages
(:func:`~handeye.estimation.engine.hat_diagonal`), from the fit at the starting levels, for at
most :data:`NOISE_STEPS` steps. With two cameras or more the robot's
translation noise (common to the cameras) and each camera's (its own) are separable, which one
camera alone cannot tell apart.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from handeye.estimation.engine import (
    Convergence,
    Evaluation,
    Linearization,
    RobustLoss,
    SE3Block,
    State,
    covariance_of,
    hat_diagonal,
    least_squares,
    normal_equations,
)
from handeye.estimation.likelihood import (
    _jacobians,
    _log_rotations,
    _residuals,
    robot_jacobian,
)
from handeye.estimation.model import Loss, NoiseModel

__all__ = ["Observations", "RigFit", "RigProblem", "Shared", "block_layout", "fit_camera_rig"]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Which transform the cameras share: ``"Y"`` (eye-in-hand, one board), ``"X"`` (eye-to-hand,
#: one target on the gripper) or None.
Shared = Literal["X", "Y"] | None
#: Variance-component steps at most; the levels are then held while the fit converges (a level
#: the data hardly determines, as a robot rotation noise well below the cameras', creeps towards
#: its floor by a few percent a step, and matters as little).
NOISE_STEPS = 30
#: Floor of an estimated noise level (radians or metres): a level the data drives to zero stops
#: here, far below any real robot or camera.
NOISE_FLOOR = 1e-7


@dataclass(frozen=True)
class Observations:
    """The camera poses that were seen: camera index ``camera`` (m,), robot pose index ``pose``
    (m,) and ``T_cam_target`` (m, 4, 4)."""

    camera: IntArray
    pose: IntArray
    T_cam_target: Array


def block_layout(k: int, shared: Shared) -> tuple[IntArray, IntArray, int]:
    """The global block of each camera's X and Y, and the number of blocks: shared ``"Y"``:
    ``X_0..X_k-1, Y``; shared ``"X"``: ``X, Y_0..Y_k-1``; none: ``X_0, Y_0, X_1, Y_1, ...``."""
    c = np.arange(k, dtype=np.int64)
    if shared == "Y":
        return c, np.full(k, k, dtype=np.int64), k + 1
    if shared == "X":
        return np.zeros(k, dtype=np.int64), c + 1, k + 1
    return 2 * c, 2 * c + 1, 2 * k


class RigProblem:
    """The several-camera likelihood as an engine problem (module docstring): SE(3) global blocks
    for the Xs and Ys, one local block per robot pose (prior: the robot residual), one row of 6
    per observation (the camera residual), robust loss on the rows."""

    def __init__(
        self,
        Gt: Array,
        obs: Observations,
        setup: str,
        shared: Shared,
        robot_sigma: Array,
        camera_sigma: Array,
        loss: RobustLoss,
        estimate_noise: bool,
    ) -> None:
        self.Gt, self.obs, self.setup, self.loss = Gt, obs, setup, loss
        self.k = len(camera_sigma)
        self.x_block, self.y_block, n_blocks = block_layout(self.k, shared)
        self.blocks = tuple(SE3Block() for _ in range(n_blocks))
        self.robot_sigma = np.asarray(robot_sigma, dtype=np.float64).copy()
        self.camera_sigma = np.asarray(camera_sigma, dtype=np.float64).copy()
        self.estimate_noise, self.noise_steps = estimate_noise, 0
        self.selections = [np.flatnonzero(obs.camera == c) for c in range(self.k)]

    def _noise(self, c: int) -> NoiseModel:
        return NoiseModel.from_array(np.concatenate([self.robot_sigma, self.camera_sigma[c]]))

    def evaluate(self, state: State) -> Evaluation:
        G, obs = state.local, self.obs
        rows = np.zeros((len(obs.pose), 6))
        per_camera = []
        for c, sel in enumerate(self.selections):
            X, Y = state.globals[self.x_block[c]], state.globals[self.y_block[c]]
            p = obs.pose[sel]
            res = _residuals(self.Gt[p], obs.T_cam_target[sel], G[p], X, Y, self.setup)
            s = self.camera_sigma[c]
            rows[sel] = np.concatenate([res.camera_rot / s[0], res.camera_trans / s[1]], axis=1)
            per_camera.append(res)
        robot_rot = _log_rotations(np.swapaxes(G[:, :3, :3], -1, -2) @ self.Gt[:, :3, :3])
        prior = np.concatenate(
            [
                robot_rot / self.robot_sigma[0],
                (self.Gt[:, :3, 3] - G[:, :3, 3]) / self.robot_sigma[1],
            ],
            axis=1,
        )
        return Evaluation(rows, prior=prior, extra=(per_camera, robot_rot))

    def linearize(self, state: State, evaluation: Evaluation) -> Linearization:
        G, obs = state.local, self.obs
        per_camera, robot_rot = evaluation.extra
        m, g = len(obs.pose), 6 * len(self.blocks)
        Jg, Jl = np.zeros((m, 6, g)), np.zeros((m, 6, 6))
        for c, sel in enumerate(self.selections):
            X, Y = state.globals[self.x_block[c]], state.globals[self.y_block[c]]
            p = obs.pose[sel]
            Jg_c, Jl_c = _jacobians(per_camera[c], G[p], X, Y, self.setup, self._noise(c))
            bx, by = 6 * int(self.x_block[c]), 6 * int(self.y_block[c])
            Jg[sel, :, bx : bx + 6] = Jg_c[:, 6:, 0:6]
            Jg[sel, :, by : by + 6] = Jg_c[:, 6:, 6:12]
            Jl[sel] = Jl_c[:, 6:]
        Jp = robot_jacobian(robot_rot, self.robot_sigma[0], self.robot_sigma[1])
        return Linearization(Jg, Jl, index=obs.pose, n_local=len(G), Jp=Jp)

    def update_noise(
        self, evaluation: Evaluation, linearization: Linearization, weights: Array
    ) -> float:
        """One variance-component step on every level (module docstring); the new levels are
        adopted when a log level moves by more than the engine's ``NOISE_ADOPT``."""
        if not self.estimate_noise or self.noise_steps >= NOISE_STEPS:
            return 0.0
        self.noise_steps += 1
        reduced = normal_equations(linearization, evaluation, weights, 0.0)
        hc, hr = hat_diagonal(linearization, weights, reduced)
        rows, prior = evaluation.rows, evaluation.prior
        assert prior is not None
        old = np.concatenate([self.robot_sigma, self.camera_sigma.reshape(-1)])
        squares = [prior[:, 0:3] ** 2, prior[:, 3:6] ** 2]
        leverages = [hr[:, 0:3], hr[:, 3:6]]
        for sel in self.selections:
            w = weights[sel, None]
            squares += [w * rows[sel, 0:3] ** 2, w * rows[sel, 3:6] ** 2]
            leverages += [hc[sel, 0:3], hc[sel, 3:6]]
        new = old.copy()
        for j, (sq, h) in enumerate(zip(squares, leverages, strict=True)):
            redundancy = float(np.sum(1.0 - h))
            if redundancy > 1e-6:
                new[j] = max(old[j] * np.sqrt(float(np.sum(sq)) / redundancy), NOISE_FLOOR)
        change = float(np.max(np.abs(np.log(new / old))))
        if change > 1e-4:
            self.robot_sigma, self.camera_sigma = new[:2], new[2:].reshape(-1, 2)
        return change


@dataclass(frozen=True)
class RigFit:
    """Result of :func:`fit_camera_rig`: ``X`` and ``Y`` per camera (k, 4, 4) each, the true
    gripper poses ``G`` (n, 4, 4), the covariance of the global blocks (6 b, 6 b) in block order
    (``x_block``, ``y_block``: each camera's blocks), the noise levels used (``robot`` (2,):
    rotation, translation; ``camera`` (k, 2)), the robust weights of the observations and the
    convergence report."""

    X: Array
    Y: Array
    G: Array
    covariance: Array
    x_block: IntArray
    y_block: IntArray
    robot_noise: Array
    camera_noise: Array
    weights: Array
    report: Convergence

    def block_covariance(self, i: int, j: int) -> Array:
        """The (6, 6) covariance between global blocks ``i`` and ``j``."""
        return self.covariance[6 * i : 6 * i + 6, 6 * j : 6 * j + 6]


def fit_camera_rig(
    T_base_gripper: Array,
    obs: Observations,
    X0: Array,
    Y0: Array,
    *,
    setup: str,
    shared: Shared,
    robot_noise: Array,
    camera_noise: Array,
    estimate_noise: bool = True,
    loss: Loss = "none",
    loss_scale: float = 3.0,
    max_iterations: int = 100,
) -> RigFit:
    """Maximise the likelihood of the robot poses and every camera's poses jointly.

    Parameters
    ----------
    T_base_gripper:
        (n, 4, 4) measured robot poses (validated).
    obs:
        The camera poses seen (validated), each naming its camera and robot pose.
    X0, Y0:
        (k, 4, 4) starts per camera; a shared block starts at camera 0's value.
    setup, shared:
        The setup and the shared transform (:func:`block_layout`).
    robot_noise, camera_noise:
        (2,) and (k, 2) noise levels (rotation rad, translation m): the start when
        ``estimate_noise``, else the levels used.
    loss, loss_scale:
        Robust loss on each observation's 6 whitened residuals.
    """
    k = len(camera_noise)
    problem = RigProblem(
        T_base_gripper,
        obs,
        setup,
        shared,
        robot_noise,
        camera_noise,
        RobustLoss(loss, loss_scale, 6.0),
        estimate_noise,
    )
    values: list[Array] = [np.eye(4)] * len(problem.blocks)
    for c in reversed(range(k)):  # camera 0's start wins for a shared block
        values[problem.x_block[c]] = X0[c].copy()
        values[problem.y_block[c]] = Y0[c].copy()
    start = State(tuple(values), T_base_gripper.copy())
    # the levels held first: at the start the true poses are the measured ones, so the robot
    # residuals are zero and would drive the robot's levels to the floor
    problem.estimate_noise = False
    sol = least_squares(problem, start, max_iterations=max_iterations, tolerance=1e-10)
    if estimate_noise:
        problem.estimate_noise = True
        sol = least_squares(problem, sol.state, max_iterations=max_iterations, tolerance=1e-10)
    blocks = sol.state.globals
    return RigFit(
        X=np.stack([blocks[b] for b in problem.x_block]),
        Y=np.stack([blocks[b] for b in problem.y_block]),
        G=sol.state.local,
        covariance=covariance_of(sol.reduced.S),
        x_block=problem.x_block,
        y_block=problem.y_block,
        robot_noise=problem.robot_sigma,
        camera_noise=problem.camera_sigma,
        weights=sol.weights,
        report=sol.report,
    )
