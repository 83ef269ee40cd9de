r"""Interpolation of rotations and rigid transforms in time.

Rotations by spherical linear interpolation (slerp) of unit quaternions,

.. math:: \operatorname{slerp}(q_0, q_1, \alpha) = q_0\,(\bar q_0 q_1)^\alpha
          = q_0 \exp\!\big(\alpha \log(\bar q_0 q_1)\big),

the constant-angular-velocity path along the shortest great arc (the sign of ``q1`` is chosen
so that ``q0 . q1 >= 0``). Transforms interpolate rotation and translation separately (decoupled,
as tf2's ``TimeCache::interpolate`` does): slerp of the rotation and linear interpolation of
the translation. That is not the screw (ScLERP) path of the dual quaternion, but between dense
samples of a smooth trajectory both agree with the trajectory to ``O(h^2)`` in the sample spacing
``h``: the error of linear interpolation is at most ``h^2/8 max|f''|`` for the joint angle or the
coordinate ``f``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.geometry.quaternion import (
    matrix_from_quat,
    quat_conjugate,
    quat_from_matrix,
    quat_from_rotvec,
    quat_multiply,
    rotvec_from_quat,
)
from handeye.geometry.se3 import transform_from

__all__ = ["PoseTrajectory", "interpolate_transforms", "slerp"]

Array = NDArray[np.float64]


def slerp(q0: npt.ArrayLike, q1: npt.ArrayLike, alpha: npt.ArrayLike) -> Array:
    r"""Spherical linear interpolation of unit quaternions ``(..., 4)`` at fractions ``alpha``.

    ``q0``, ``q1`` (..., 4) and ``alpha`` (...) broadcast together. With ``q1`` replaced by
    ``-q1`` where ``q0 . q1 < 0`` (the same rotation, the short arc), the result is
    ``q0 exp(alpha log(conj(q0) q1))``: ``q0`` at ``alpha = 0``, ``q1`` at ``alpha = 1``, and the
    rotation angle from ``q0`` grows linearly with ``alpha``. Values outside ``[0, 1]``
    extrapolate along the same geodesic.

    It is evaluated from the nearer end (``q1 exp((1 - alpha) log(conj(q1) q0))`` for
    ``alpha > 1/2``; the same point, as ``conj(q1) q0 = conj(conj(q0) q1)``), so both ends are
    reproduced exactly, and through the rotation vector (``log``, ``exp`` in sinc form), so nearly
    equal quaternions need no special case. Antipodal inputs (``q1 ~ -q0``) are the same rotation
    and interpolate to it. Two rotations 180 degrees apart (``q0 . q1 = 0``) have two shortest
    arcs; the sign of ``q0 . q1`` picks one, so the result jumps between them as the dot product
    changes sign.

    Parameters
    ----------
    q0, q1 : array_like, shape (..., 4)
        Unit quaternions ``wxyz`` (not normalised here).
    alpha : array_like, shape (...)
        Interpolation fractions.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions; at ``alpha = 1`` the sign-aligned ``q1``.

    Examples
    --------
    >>> import numpy as np
    >>> q1 = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])  # 90 deg about z
    >>> np.round(slerp([1.0, 0.0, 0.0, 0.0], q1, 0.5), 6)  # 45 deg about z
    array([0.92388 , 0.      , 0.      , 0.382683])
    """
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    alpha = np.asarray(alpha, dtype=np.float64)
    q1 = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0.0, -q1, q1)
    near_end = (alpha > 0.5)[..., None]
    base = np.where(near_end, q1, q0)
    other = np.where(near_end, q0, q1)
    beta = np.where(alpha > 0.5, 1.0 - alpha, alpha)
    log_rel = rotvec_from_quat(quat_multiply(quat_conjugate(base), other))
    return quat_multiply(base, quat_from_rotvec(beta[..., None] * log_rel))


def interpolate_transforms(
    stamps: npt.ArrayLike,
    T: npt.ArrayLike,
    query_stamps: npt.ArrayLike,
    *,
    max_gap: float | None = None,
) -> tuple[Array, NDArray[np.bool_]]:
    r"""Rigid transforms of a time series, interpolated at query times; no extrapolation.

    For a query ``t`` in ``[stamps[k], stamps[k+1]]`` with
    ``alpha = (t - stamps[k]) / (stamps[k+1] - stamps[k])``:

    .. math:: R(t) = \operatorname{slerp}(R_k, R_{k+1}, \alpha), \qquad
              p(t) = (1 - \alpha)\, p_k + \alpha\, p_{k+1}

    (decoupled, as tf2). A query equal to a stamp returns that sample (to rounding of the
    quaternion round trip). The intervals are found with one ``searchsorted``: no loop over
    samples or queries.

    Parameters
    ----------
    stamps : array_like, shape (n,)
        Strictly increasing sample times (any unit; seconds relative to a nearby origin keep full
        precision, absolute Unix seconds in float64 resolve only ~0.2 microseconds).
    T : array_like, shape (n, 4, 4)
        The samples ``T_a_b(stamps[k])``.
    query_stamps : array_like, shape (...)
        Times to interpolate at, in the unit of ``stamps``.
    max_gap : float, optional
        Never interpolate across a gap: a query strictly inside an interval
        ``stamps[k+1] - stamps[k] > max_gap`` is not valid (a query equal to a stamp always is).
        Default: no limit.

    Returns
    -------
    T_q : ndarray, shape (..., 4, 4)
        The interpolated transforms; NaN where ``valid`` is False.
    valid : ndarray of bool, shape (...)
        True where ``stamps[0] <= t <= stamps[-1]`` (False for NaN queries) and, with
        ``max_gap``, not inside a longer gap.

    Raises
    ------
    InputError
        If ``stamps`` is not a non-empty, finite, strictly increasing 1-D array matching ``T``.
    """
    s = np.asarray(stamps, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    t = np.asarray(query_stamps, dtype=np.float64)
    n = len(s) if s.ndim == 1 else 0
    if n == 0:
        raise InputError(f"stamps must be a non-empty 1-D array; got shape {s.shape}")
    if T.shape != (n, 4, 4):
        raise InputError(f"T must have shape ({n}, 4, 4) to match the stamps; got {T.shape}")
    if not np.isfinite(s).all():
        raise InputError(f"stamps[{int(np.argmin(np.isfinite(s)))}] is not finite")
    steps = np.diff(s)
    if (steps <= 0).any():
        i = int(np.argmax(steps <= 0))
        raise InputError(
            f"stamps must be strictly increasing; stamps[{i + 1}] = {s[i + 1]:.17g} follows "
            f"stamps[{i}] = {s[i]:.17g}"
        )

    k = np.clip(np.searchsorted(s, t, side="right") - 1, 0, max(n - 2, 0))
    k1 = np.minimum(k + 1, n - 1)
    span = s[k1] - s[k]
    alpha = np.divide(t - s[k], span, out=np.zeros_like(t), where=span > 0)
    valid = (t >= s[0]) & (t <= s[-1])
    if max_gap is not None:
        valid &= (span <= max_gap) | (t == s[k]) | (t == s[k1])

    q = quat_from_matrix(T[:, :3, :3])
    R = matrix_from_quat(slerp(q[k], q[k1], alpha))
    p = (1.0 - alpha)[..., None] * T[k, :3, 3] + alpha[..., None] * T[k1, :3, 3]
    T_q = transform_from(R, p)
    T_q[~valid] = np.nan
    return T_q, valid


class PoseTrajectory:
    r"""A stamped pose stream ``T_a_b(t)``, interpolated and differentiated, its per-interval
    quantities computed once: for repeated queries (a time offset fitted by least squares
    queries it at every step).

    Interpolation (``smoothing=None``). On the interval ``[s_k, s_{k+1}]`` of length ``h_k``
    the path is that of :func:`interpolate_transforms`,
    ``R(t) = R_k exp(alpha [w_k]), p(t) = p_k + alpha (p_{k+1} - p_k)``,
    ``alpha = (t - s_k) / h_k``, ``w_k = log(R_k^T R_{k+1})`` (short arc), with the body angular
    velocity ``omega_k = w_k / h_k`` (``R(t + d) = R(t) exp([omega_k] d)``) and the linear
    velocity ``v_k = (p_{k+1} - p_k) / h_k``, constant on the interval.

    Smoothing (``smoothing=sigma``, seconds). A dense, noisy stream interpolated piecewise
    linearly has a kink at every sample and velocities made mostly of noise (0.02 deg of noise
    at 1 kHz is 28 deg/s of noise in ``omega_k``). With ``sigma`` the pose at ``t`` is a local
    linear regression on the samples around it, Gaussian weights
    ``u_k = exp(-(s_k - t)^2 / (2 sigma^2))`` over ``|s_k - t| <= 3 sigma``, in the tangent space
    of the nearest sample ``c``: with ``phi_k = log(R_c^T R_k)``,

    .. math:: (a, b) = \arg\min \sum_k u_k \,|y_k - a - b (s_k - t)|^2

    for ``y_k = phi_k`` and for ``y_k = p_k``; then ``R(t) = R_c exp([a_phi])``, ``p(t) = a_p``,
    ``omega = b_phi``, ``v = b_p`` (``omega`` to first order in ``|a_phi|``, a few samples' worth of
    rotation). It is smooth in ``t`` for ``sigma`` above a sample period, averages the noise of
    about ``3.5 sigma / h`` samples, and is unbiased for a linear motion; its bias for a curved
    one is about ``sigma^2 / 2`` times the second derivative. Where fewer than two samples carry
    weight (inside a gap of several ``sigma``) it falls back to interpolation.

    Parameters
    ----------
    stamps : array_like, shape (n,)
        Strictly increasing times, at least two (checked as by :func:`interpolate_transforms`).
    T : array_like, shape (n, 4, 4)
        The samples.
    smoothing : float, optional
        The kernel's ``sigma`` in the unit of ``stamps``; default None (interpolation).
    """

    def __init__(
        self, stamps: npt.ArrayLike, T: npt.ArrayLike, *, smoothing: float | None = None
    ) -> None:
        s = np.asarray(stamps, dtype=np.float64)
        T = np.asarray(T, dtype=np.float64)
        interpolate_transforms(s, T, s[:0] if s.ndim == 1 else s)  # the checks, nothing computed
        if len(s) < 2:
            raise InputError(f"a trajectory needs at least two samples; got {len(s)}")
        if smoothing is not None and not (np.isfinite(smoothing) and smoothing > 0):
            raise InputError(f"smoothing must be a positive number, got {smoothing!r}")
        self.stamps = s
        self.T = T
        self.smoothing = smoothing
        q = quat_from_matrix(T[:, :3, :3])
        rel = quat_multiply(quat_conjugate(q[:-1]), q[1:])
        rel = np.where(rel[:, :1] < 0.0, -rel, rel)  # the short arc
        self._q = q
        self._log = rotvec_from_quat(rel)  # (n-1, 3) w_k
        self.intervals = np.diff(s)  # (n-1,) h_k
        self._dp = np.diff(T[:, :3, 3], axis=0)
        if smoothing is not None:
            # samples within 3 sigma, with room for a locally denser stream (jitter)
            self._half = int(np.ceil(3.0 * smoothing / (0.6 * float(np.median(self.intervals)))))
            self._half += 1

    def __len__(self) -> int:
        return len(self.stamps)

    @property
    def span(self) -> tuple[float, float]:
        """``(first stamp, last stamp)``."""
        return float(self.stamps[0]), float(self.stamps[-1])

    def interval(self, t: npt.ArrayLike) -> tuple[NDArray[np.int64], Array]:
        """The interval ``k`` of each query (clamped to the first and last) and ``alpha``
        (not clamped: outside the span it extrapolates)."""
        t = np.asarray(t, dtype=np.float64)
        k = np.clip(np.searchsorted(self.stamps, t, side="right") - 1, 0, len(self.stamps) - 2)
        return k, (t - self.stamps[k]) / self.intervals[k]

    def valid(self, t: npt.ArrayLike, max_gap: float | None = None) -> NDArray[np.bool_]:
        """Queries within the span and, with ``max_gap``, not strictly inside a longer gap."""
        t = np.asarray(t, dtype=np.float64)
        ok = (t >= self.stamps[0]) & (t <= self.stamps[-1])
        if max_gap is not None:
            k, alpha = self.interval(t)
            ok &= (self.intervals[k] <= max_gap) | (alpha <= 0.0) | (alpha >= 1.0)
        return ok

    def at(self, t: npt.ArrayLike) -> Array:
        """The poses (..., 4, 4) at ``t``, clamped to the span (check :meth:`valid` first)."""
        return self._evaluate(t)[0]

    def at_with_velocity(self, t: npt.ArrayLike) -> tuple[Array, Array, Array]:
        """:meth:`at` and :meth:`velocity` in one evaluation: ``(T, omega, v)``."""
        return self._evaluate(t)

    def velocity(self, t: npt.ArrayLike) -> tuple[Array, Array]:
        """Body angular velocity ``omega`` (..., 3) (rad per unit of time, in frame b) and linear
        velocity ``v`` (..., 3) (in frame a) at ``t`` (clamped to the span)."""
        _, omega, v = self._evaluate(t)
        return omega, v

    def _evaluate(self, t: npt.ArrayLike) -> tuple[Array, Array, Array]:
        t = np.clip(np.asarray(t, dtype=np.float64), self.stamps[0], self.stamps[-1])
        if self.smoothing is not None:
            return self._smoothed(t)
        return self._interpolated(t)

    def _interpolated(self, t: Array) -> tuple[Array, Array, Array]:
        k, alpha = self.interval(t)
        q = quat_multiply(self._q[k], quat_from_rotvec(alpha[..., None] * self._log[k]))
        p = self.T[k, :3, 3] + alpha[..., None] * self._dp[k]
        h = self.intervals[k][..., None]
        return transform_from(matrix_from_quat(q), p), self._log[k] / h, self._dp[k] / h

    def _smoothed(self, t: Array) -> tuple[Array, Array, Array]:
        """The local linear regression of the class docstring, batched over the queries and a
        window of ``2 half + 1`` samples around the nearest one."""
        assert self.smoothing is not None
        n = len(self.stamps)
        k, alpha = self.interval(t)
        c = np.where(alpha > 0.5, k + 1, k)  # the nearest sample
        idx = c[..., None] + np.arange(-self._half, self._half + 1)
        inside = (idx >= 0) & (idx < n)
        idx = np.clip(idx, 0, n - 1)
        tau = self.stamps[idx] - t[..., None]
        u = np.where(inside, np.exp(-0.5 * (tau / self.smoothing) ** 2), 0.0)
        rel = quat_multiply(quat_conjugate(self._q[c])[..., None, :], self._q[idx])
        rel = np.where(rel[..., :1] < 0.0, -rel, rel)
        y = np.concatenate([rotvec_from_quat(rel), self.T[idx, :3, 3]], axis=-1)
        s0, s1, s2 = u.sum(-1), (u * tau).sum(-1), (u * tau**2).sum(-1)
        y0 = np.einsum("...k,...kj->...j", u, y)
        y1 = np.einsum("...k,...kj->...j", u * tau, y)
        det = (s0 * s2 - s1**2)[..., None]
        # fewer than two samples of weight (inside a gap of several sigma): interpolation
        ok = det > 1e-12 * np.maximum(s0 * s2, 1e-300)[..., None]
        det = np.where(ok, det, 1.0)
        a = (s2[..., None] * y0 - s1[..., None] * y1) / det
        b = (s0[..., None] * y1 - s1[..., None] * y0) / det
        q = quat_multiply(self._q[c], quat_from_rotvec(a[..., :3]))
        T = transform_from(matrix_from_quat(q), a[..., 3:])
        if ok.all():
            return T, b[..., :3], b[..., 3:]
        T_i, omega_i, v_i = self._interpolated(t)
        return (
            np.where(ok[..., None], T, T_i),
            np.where(ok, b[..., :3], omega_i),
            np.where(ok, b[..., 3:], v_i),
        )
