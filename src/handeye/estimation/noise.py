r"""Noise levels from the data: maximum likelihood of the variance components of the pose chain.

At an estimate of X and Y, each pose's camera-side residual ``eps_i`` (6: rotation, translation;
:func:`~handeye.estimation.likelihood.chain_residual_model`) is, to first order, the camera noise
plus the robot noise carried through the chain, so its covariance is

.. math::
    \Sigma_i = \sigma_{r,rot}^2 A_i A_i^T + \sigma_{c,rot}^2\, \mathrm{diag}(I_3, 0)
             + \sigma_{trans}^2\, \mathrm{diag}(0, I_3),

where ``A_i`` maps the robot's rotation noise into the camera pose (a pure rotation plus the
translation it causes through the lever arm from the gripper to the target).

What the poses can and cannot tell apart:

- the robot's and the camera's translation noise enter identically (both isotropic, through
  rotations): only their combined level ``sigma_trans^2 = sigma_r,trans^2 + sigma_c,trans^2`` is
  identifiable, and only it matters for X and Y. It is reported split by ``translation_split``
  (the robot's share of the variance; default 0.5), and said so;
- the robot's and the camera's rotation noise differ only through the lever arm (robot rotation
  noise also moves the target sideways by ``|lever| sigma``), so they are separated, but with less
  certainty than their sum.

The three components are estimated by restricted maximum likelihood (REML: the Gaussian likelihood
of the ``eps_i`` corrected for the 12 parameters of X and Y fitted to the same residuals), by Fisher
scoring on the log-variances with an analytic gradient.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from handeye.estimation.likelihood import NULL_RTOL, chain_residual_model
from handeye.estimation.model import NoiseModel
from handeye.motions import spaced_indices

__all__ = ["NOISE_POSES", "NoiseEstimate", "chain_mahalanobis", "estimate_noise"]

#: Fisher-scoring iterations at most (linear convergence, 4-8 steps to the tolerance).
MAX_SCORING_STEPS = 50
#: The noise levels are estimated on at most this many poses (evenly spaced).
NOISE_POSES = 5000
#: Stop when no log-variance changes by more than this (0.05% in a standard deviation).
SCORING_TOLERANCE = 1e-3
#: Largest change of a log-variance in one scoring step (a factor of e^4, 55, in a variance).
MAX_LOG_STEP = 4.0

Array = NDArray[np.float64]


@dataclass(frozen=True)
class NoiseEstimate:
    """Estimated noise: the model used as weights, and the identifiable components.

    ``translation_total`` is ``sqrt(sigma_r,trans^2 + sigma_c,trans^2)`` (metres); the split of it
    into ``model.robot_translation`` and ``model.camera_translation`` is a convention, not data.
    """

    model: NoiseModel
    translation_total: float
    translation_split: float
    log_likelihood: float


def _chain_covariances(A: Array, p: Array) -> Array:
    """``Sigma_i`` (n, 6, 6) for the variances ``p = (robot rotation, camera rotation,
    translation)``: ``p_0 A A^T + p_1 diag(I, 0) + p_2 diag(0, I)``."""
    Sigma = p[0] * (A @ np.swapaxes(A, -1, -2))
    Sigma[:, 0:3, 0:3] += p[1] * np.eye(3)
    Sigma[:, 3:6, 3:6] += p[2] * np.eye(3)
    return Sigma


def _pseudo_inverse_and_logdet(F: Array) -> tuple[Array, float]:
    """Inverse and log-determinant of the information ``F`` of the fitted parameters, restricted
    to its informative directions (relative eigenvalue above ``NULL_RTOL``, Jacobi-scaled so that
    units do not matter): a direction the poses do not determine carries no REML correction,
    whatever rounding leaves in it."""
    d = np.sqrt(np.maximum(np.diag(F), 1e-300))
    evals, evecs = np.linalg.eigh(F / np.outer(d, d))
    keep = evals > NULL_RTOL * max(float(evals[-1]), 1e-300)
    inv = (evecs[:, keep] / evals[keep]) @ evecs[:, keep].T / np.outer(d, d)
    return inv, float(np.sum(np.log(evals[keep])) + 2.0 * np.sum(np.log(d)))


def _free_directions(fixed: Array | None, size: int = 12) -> Array:
    """An orthonormal basis (size, size - k) of the parameter directions orthogonal to the
    ``fixed`` ones (k, size): the gauge of a degenerate motion is not fitted, so the REML
    correction counts only the free parameters."""
    if fixed is None or len(fixed) == 0:
        return np.eye(size)
    u, s, _ = np.linalg.svd(np.asarray(fixed, dtype=np.float64).T, full_matrices=True)
    rank = int(np.sum(s > 1e-12 * s[0]))
    return u[:, rank:]


def _negative_restricted_log_likelihood(
    log_p: Array, A: Array, eps: Array, J: Array
) -> tuple[float, Array, Array]:
    """REML objective, gradient and expected information (3, 3) in the log-variances ``log p``.

    The objective is ``1/2 sum_i (log det S_i + eps_i^T S_i^-1 eps_i) + 1/2 log det F`` with the
    information ``F = sum_i J_i^T S_i^-1 J_i`` of the 12 parameters of X and Y fitted to the same
    residuals; the information (for Fisher scoring) is ``p_k p_l / 2 sum_i tr(S^-1 D_k S^-1 D_l)``.

    The covariance patterns are ``D_0 = A A^T`` (robot rotation), ``D_1 = diag(I, 0)`` and
    ``D_2 = diag(0, I)``, so every trace below is a sum of squares of small products.
    """
    p = np.exp(log_p)
    Sigma = _chain_covariances(A, p)
    Sigma_inv = np.linalg.inv(Sigma)
    _, logdet = np.linalg.slogdet(Sigma)
    z = np.einsum("nij,nj->ni", Sigma_inv, eps)
    SiJ = Sigma_inv @ J  # (n, 6, k)
    F_inv, logdet_F = _pseudo_inverse_and_logdet(np.einsum("nji,njk->ik", J, SiJ))
    value = 0.5 * float(np.sum(logdet) + np.sum(z * eps) + logdet_F)
    # d/dp_k = 1/2 [tr(S^-1 D_k) - z^T D_k z - tr(F^-1 sum_i (S^-1 J)^T D_k (S^-1 J))]
    AtSi = np.swapaxes(A, -1, -2) @ Sigma_inv  # (n, 3, 6)
    AtSiJ = AtSi @ J  # (n, 3, 12)
    Az = np.einsum("nji,nj->ni", A, z)
    trace = np.array(
        [
            np.einsum("nij,nji->", AtSi, A),
            np.einsum("nii->", Sigma_inv[:, 0:3, 0:3]),
            np.einsum("nii->", Sigma_inv[:, 3:6, 3:6]),
        ]
    )
    quad = np.array([np.sum(Az * Az), np.sum(z[:, 0:3] ** 2), np.sum(z[:, 3:6] ** 2)])
    restricted = np.array(
        [
            np.einsum("ij,nki,nkj->", F_inv, AtSiJ, AtSiJ),
            np.einsum("ij,nki,nkj->", F_inv, SiJ[:, 0:3], SiJ[:, 0:3]),
            np.einsum("ij,nki,nkj->", F_inv, SiJ[:, 3:6], SiJ[:, 3:6]),
        ]
    )
    D = np.zeros((3, *Sigma_inv.shape))
    D[0] = A @ np.swapaxes(A, -1, -2)
    D[1, :, 0:3, 0:3] = np.eye(3)
    D[2, :, 3:6, 3:6] = np.eye(3)
    M = (Sigma_inv[None] @ D).reshape(3, -1, 36)
    Mt = np.swapaxes((Sigma_inv[None] @ D), -1, -2).reshape(3, -1, 36)
    info = 0.5 * np.einsum("kna,lna->kl", M, Mt) * np.outer(p, p)
    return value, 0.5 * (trace - quad - restricted) * p, info


def estimate_noise(
    T_base_gripper: Array,
    T_cam_target: Array,
    X: Array,
    Y: Array,
    *,
    setup: str,
    translation_split: float = 0.5,
    start: NoiseEstimate | None = None,
    fixed: Array | None = None,
) -> NoiseEstimate:
    """Estimate the noise levels from the residuals of the poses at (X, Y).

    Parameters
    ----------
    T_base_gripper, T_cam_target:
        (n, 4, 4) measured poses (inliers only).
    X, Y:
        An estimate (closed form or maximum likelihood).
    setup:
        ``"eye-in-hand"`` or ``"eye-to-hand"``.
    translation_split:
        The robot's share of the (non-identifiable) split of the translation variance.
    start:
        A previous estimate to start from (the default starts from the residuals' own scale).
    fixed:
        (k, 12) parameter directions of X and Y held fixed (the gauge of a degenerate motion, as
        in :func:`~handeye.estimation.likelihood.fit_maximum_likelihood`): not counted as fitted.

    Returns
    -------
    NoiseEstimate

    Beyond ``NOISE_POSES`` poses the levels are estimated on ``NOISE_POSES`` evenly spaced ones
    (their relative standard error is then about 1%): the fits
    still use every pose.
    """
    if len(T_base_gripper) > NOISE_POSES:
        sample = spaced_indices(len(T_base_gripper), NOISE_POSES)
        T_base_gripper, T_cam_target = T_base_gripper[sample], T_cam_target[sample]
    eps, A_rot, _, J = chain_residual_model(T_base_gripper, T_cam_target, X, Y, setup)
    J = J @ _free_directions(fixed)
    rot_var = max(float(np.mean(eps[:, :3] ** 2)), 1e-16)
    trans_var = max(float(np.mean(eps[:, 3:] ** 2)), 1e-16)
    log_p = np.log([0.5 * rot_var, 0.5 * rot_var, trans_var])
    if start is not None:
        m = start.model
        log_p = 2.0 * np.log([m.robot_rotation, m.camera_rotation, start.translation_total])
    floor = np.log([1e-8 * rot_var, 1e-8 * rot_var, 1e-8 * trans_var])
    value, grad, info = _negative_restricted_log_likelihood(log_p, A_rot, eps, J)
    for _ in range(MAX_SCORING_STEPS):
        # Fisher scoring in the log-variances, halving the step until the objective decreases
        step = -np.linalg.lstsq(info, grad, rcond=1e-12)[0]
        step *= min(1.0, MAX_LOG_STEP / max(float(np.max(np.abs(step))), 1e-300))
        for _ in range(20):
            trial = np.clip(log_p + step, floor, floor + 40.0)
            try:
                trial_value, trial_grad, trial_info = _negative_restricted_log_likelihood(
                    trial, A_rot, eps, J
                )
            except np.linalg.LinAlgError:  # a covariance singular to rounding: step too far
                trial_value = np.inf
            if trial_value <= value:
                break
            step *= 0.5
        else:
            break
        converged = np.max(np.abs(trial - log_p)) < SCORING_TOLERANCE
        log_p, value, grad, info = trial, trial_value, trial_grad, trial_info
        if converged:
            break
    split = float(np.clip(translation_split, 1e-3, 1.0 - 1e-3))
    var = np.exp(log_p)
    trans_total = float(np.sqrt(var[2]))
    model = NoiseModel(
        robot_rotation=float(np.sqrt(var[0])),
        robot_translation=trans_total * float(np.sqrt(split)),
        camera_rotation=float(np.sqrt(var[1])),
        camera_translation=trans_total * float(np.sqrt(1.0 - split)),
    )
    return NoiseEstimate(model, trans_total, split, -float(value))


def chain_mahalanobis(
    T_base_gripper: Array, T_cam_target: Array, X: Array, Y: Array, *, setup: str, noise: NoiseModel
) -> Array:
    """Squared Mahalanobis distances (n,) of each pose's camera-side residual under ``noise``:
    ``eps_i^T Sigma_i^-1 eps_i``, chi-square with 6 degrees of freedom for a correct pose (the
    model-based inlier test)."""
    eps, A_rot, _, _ = chain_residual_model(T_base_gripper, T_cam_target, X, Y, setup)
    s = noise.as_array()
    p = np.array([s[0] ** 2, s[2] ** 2, s[1] ** 2 + s[3] ** 2])
    Sigma = _chain_covariances(A_rot, p)
    return np.einsum("ni,ni->n", eps, np.linalg.solve(Sigma, eps[..., None])[..., 0])
