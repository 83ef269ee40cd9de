r"""Keyframes: from thousands of stream samples, the few poses that carry information.

A stream of poses at 30 Hz holds thousands of near-duplicates; the calibration needs poses
spread over rotations (and positions), taken while the camera moves slowly (motion blur and
rolling shutter bias the camera poses of fast motion). Selection, in two steps:

1. **Slow.** Samples whose camera angular speed exceeds ``max_speed`` are left out (default:
   the median speed of the samples, so the slower half remains).
2. **Diverse.** Greedy farthest-point selection among the slow samples, from the slowest one:
   each next keyframe is the sample farthest from every keyframe chosen, by

   .. math:: d(i, j) = \angle(R_i^T R_j) + |p_i - p_j| / \ell,

   with ``\ell`` the RMS distance of the positions to their mean (one spread of positions
   counts as one radian), until ``count`` keyframes or until the farthest sample is within
   ``min_separation`` of a keyframe (the rest are near-duplicates of the keyframes).

Each step is batched over the samples; the loop runs once per keyframe chosen.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.geometry import quat_from_matrix

__all__ = [
    "DEFAULT_KEYFRAMES",
    "DEFAULT_MIN_SEPARATION_DEG",
    "KeyframeSelection",
    "sample_angular_speeds",
    "select_keyframes",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Keyframes selected by default.
DEFAULT_KEYFRAMES = 40
#: Samples closer than this to a keyframe (degrees, with positions scaled as in the module
#: docstring) are near-duplicates.
DEFAULT_MIN_SEPARATION_DEG = 2.0


@dataclass(frozen=True)
class KeyframeSelection:
    """The keyframes and why: ``index`` (k,) into the samples given, in time order; the speed
    limit (rad/s) and how many samples it left out (``too_fast``); how many slow samples were
    left as ``near_duplicates`` or beyond ``count`` (``not_needed``); the smallest distance
    between keyframes reached (radians, module docstring)."""

    index: IntArray
    speed_limit: float
    too_fast: int
    near_duplicates: int
    not_needed: int
    separation: float

    def to_dict(self) -> dict[str, float | int]:
        return {
            "selected": len(self.index),
            "too_fast": self.too_fast,
            "near_duplicates": self.near_duplicates,
            "not_needed": self.not_needed,
            "speed_limit_deg_s": float(np.degrees(self.speed_limit)),
            "min_separation_deg": float(np.degrees(self.separation)),
        }


def sample_angular_speeds(stamps: npt.ArrayLike, T: npt.ArrayLike) -> Array:
    """Angular speed (rad/s) of a stream at each sample, by central differences,
    ``|log(R_{i-1}^T R_{i+1})| / (t_{i+1} - t_{i-1})`` (one-sided at the ends)."""
    s = np.asarray(stamps, dtype=np.float64)
    q = quat_from_matrix(np.asarray(T, dtype=np.float64)[:, :3, :3])
    if len(s) < 2:
        return np.zeros(len(s))
    lo = np.concatenate([[0], np.arange(len(s) - 2), [len(s) - 2]])
    hi = np.concatenate([[1], np.arange(2, len(s)), [len(s) - 1]])
    cos = np.abs(np.sum(q[lo] * q[hi], axis=-1))
    angle = 2.0 * np.arccos(np.clip(cos, 0.0, 1.0))
    return np.asarray(angle / (s[hi] - s[lo]), dtype=np.float64)


def _distances(R: Array, p: Array, i: int, scale: float) -> Array:
    """``d(i, j)`` (module docstring) from sample ``i`` to every sample."""
    cos = (np.einsum("ji,kji->k", R[i], R) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0)) + np.linalg.norm(p - p[i], axis=1) / scale


def select_keyframes(
    T: npt.ArrayLike,
    speeds: npt.ArrayLike,
    *,
    count: int = DEFAULT_KEYFRAMES,
    max_speed: float | None = None,
    min_separation: float = np.radians(DEFAULT_MIN_SEPARATION_DEG),
) -> KeyframeSelection:
    """Select keyframes among samples (module docstring).

    Parameters
    ----------
    T : array_like, shape (n, 4, 4)
        The pose of each sample: the camera's ``T_cam_target`` or the gripper's (the rotation
        angles between two samples are the same on both sides of ``A X = X B``).
    speeds : array_like, shape (n,)
        The camera's angular speed at each sample, rad/s.
    count : int
        Keyframes wanted, at least 3.
    max_speed : float, optional
        Speed limit, rad/s; default the median of ``speeds``.
    min_separation : float
        Radians (module docstring).

    Raises
    ------
    InputError
        ``count`` below 3, or fewer than 3 samples.
    """
    G = np.asarray(T, dtype=np.float64)
    w = np.asarray(speeds, dtype=np.float64)
    if count < 3:
        raise InputError(f"keyframes: count must be at least 3, got {count}")
    if len(G) < 3:
        raise InputError(f"keyframes: need at least 3 samples, got {len(G)}")
    limit = float(np.median(w)) if max_speed is None else float(max_speed)
    slow = np.flatnonzero(w <= limit)
    if len(slow) < 3:
        slow = np.argsort(w, kind="stable")[:3]
    R, p = G[slow, :3, :3], G[slow, :3, 3]
    scale = float(np.sqrt(np.mean(np.sum((p - p.mean(axis=0)) ** 2, axis=1)))) or 1.0
    first = int(np.argmin(w[slow]))
    chosen = [first]
    nearest = _distances(R, p, first, scale)
    separation = float("inf")
    while len(chosen) < min(count, len(slow)):  # one round per keyframe chosen
        k = int(np.argmax(nearest))
        if nearest[k] < min_separation:
            break
        separation = min(separation, float(nearest[k]))
        chosen.append(k)
        nearest = np.minimum(nearest, _distances(R, p, k, scale))
    rest = np.ones(len(slow), dtype=bool)
    rest[chosen] = False
    duplicates = int(np.sum(rest & (nearest < min_separation)))
    return KeyframeSelection(
        index=np.sort(slow[chosen]).astype(np.int64),
        speed_limit=limit,
        too_fast=int(len(w) - len(slow)),
        near_duplicates=duplicates,
        not_needed=int(rest.sum()) - duplicates,
        separation=separation if np.isfinite(separation) else 0.0,
    )
