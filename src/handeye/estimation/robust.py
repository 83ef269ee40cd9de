r"""A robust start: screw-congruence pre-filter, then RANSAC over minimal sets of poses.

1. **Pre-filter** (model-free). By the screw congruence theorem (eq. 15) every motion's camera
   angle equals its robot angle, whatever X is. A pose with a gross error spoils every motion it
   takes part in, so each pose is scored by the median, over its pairs, of the angle difference
   ``|theta_A - theta_B|``; poses scoring far above the typical pose are set aside. Pitches are
   compared the same way on motions that rotate enough to carry an axis.
2. **RANSAC** (model-based). Minimal sets of three poses (three motions, two of which determine X)
   are solved by the dual-quaternion method in one batched computation; each hypothesis predicts
   every camera pose through the chain and is scored by an order statistic of the squared
   prediction errors of the poses outside its minimal set (least median of squares: no
   threshold needed, correct up to 50% outliers). The inliers of the best hypothesis are the
   poses within a chi-square bound of the robust scale. A minimal set gives a hypothesis only
   when its motions determine X (two rotations about distinct axes): pure translations leave X
   free about the missing axes and would fit every pose of the same orientation.

Big inputs: every pair up to ``MAX_SCREEN_PAIRS`` (n <= 1000); beyond, each pose is compared
with a fixed sample of partner poses, and RANSAC scores on ``MAX_SCORED_POSES`` evenly spaced
poses (then judges every pose with the best hypothesis): O(n) time and memory.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from handeye.geometry import (
    dualquat_conjugate,
    dualquat_multiply,
    matrix_from_quat,
    rotation_distance,
    screw_congruence_dualquat,
    transform_from,
    transform_from_dualquat,
    transform_inverse,
)
from handeye.motions import MotionChunk, PoseMotions, pair_count, spaced_indices
from handeye.solvers.daniilidis import (
    DEGENERATE_SPREAD,
    line_coefficients,
    rank_deficiencies,
    solve_grams,
)

__all__ = [
    "INLIER_SHARE",
    "MAX_SCORED_POSES",
    "MAX_SCREEN_PAIRS",
    "SAMPLED_PAIRS",
    "RobustStart",
    "congruence_outliers",
    "ransac",
    "screening_pairs",
    "screening_partners",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: A pose is set aside when its median congruence error exceeds this many times the median pose's.
PREFILTER_FACTOR = 8.0
#: ... and exceeds this absolute floor (radians), so that noise-free data has no outliers.
PREFILTER_FLOOR = np.radians(0.05)
#: The share of correct poses an inlier test keeps (one in a thousand is set aside): RANSAC's
#: bound here, and the model-based test of :func:`handeye.calibration.inlier_bound`.
INLIER_SHARE = 0.999
#: A minimal set gives a hypothesis only when two of its motions rotate by at least this much
#: (radians, on both sides) about distinct axes (:func:`_rotations_determine_x`).
MIN_SET_ROTATION = np.radians(1.0)
#: Minimal sets solved together in one batched computation.
BATCH = 32
#: The pre-filter takes every pair up to this many (n <= 1000 poses); beyond, each pose is
#: paired with a fixed sample of partner poses (:func:`screening_partners`).
MAX_SCREEN_PAIRS = 500_000
#: ... and about this many pairs in all (``SAMPLED_PAIRS / n`` partners per pose) ...
SAMPLED_PAIRS = 200_000
#: ... at least this many partners per pose.
MIN_PARTNERS = 16
#: RANSAC scores its hypotheses on at most this many poses (evenly spaced); the inliers of the
#: best one are then judged on every pose.
MAX_SCORED_POSES = 1000


@dataclass(frozen=True)
class RobustStart:
    """The outcome of :func:`ransac`: a hypothesis and the poses consistent with it."""

    X: Array
    Y: Array
    inliers: NDArray[np.bool_]
    scale: float
    hypotheses: int


def congruence_outliers(
    motions: PoseMotions, *, use_pitch: bool = True
) -> tuple[NDArray[np.bool_], Array]:
    """Poses whose motions violate screw congruence (eq. 15): (flags (n,), scores (n,) radians).

    The score of a pose is the median over its pairs of ``|angle difference|`` (radians), or of
    the pitch difference scaled to radians by the typical translation where that is larger
    (``use_pitch``; angles alone do not depend on the units or on inverted poses). Every pair
    while there are at most ``MAX_SCREEN_PAIRS``; beyond, each pose is paired with
    :func:`screening_partners` (the pairs of a pose are then a sample, O(n) in all).
    """
    n = motions.n_poses
    if n < 2:  # no pair: nothing to judge
        return np.zeros(n, dtype=bool), np.zeros(n)
    exact = pair_count(n) <= MAX_SCREEN_PAIRS
    partners = np.arange(n) if exact else screening_partners(n)
    chunks = motions.chunks(max(motions.count, 1)) if exact else motions.partner_chunks(partners)
    parts = [(c.i, c.j, *_congruence_errors(c)) for c in chunks]
    i, j, angle_err, pitch_abs, pitched, length2 = (
        np.concatenate(x) for x in zip(*parts, strict=True)
    )
    # pitch differences in radian-equivalents: divide by the typical translation of the motions
    length = np.median(length2) + 1e-12
    pitch_err = np.where(pitched & use_pitch, pitch_abs / length, np.nan)
    angle_scores = _pose_medians(angle_err, i, j, n, partners, exact)
    pitch_scores = _pose_medians(pitch_err, i, j, n, partners, exact)
    # each test on the scale of the poses that can take it: motions too small to have a pitch
    # (poses of one orientation, a gantry's scan) must not set the scale of those that have one
    flags = _beyond_typical(angle_scores) | _beyond_typical(pitch_scores)
    return flags, np.fmax(angle_scores, pitch_scores)


def _pose_medians(
    err: Array, i: IntArray, j: IntArray, n: int, partners: IntArray, exact: bool
) -> Array:
    """Per pose, the median of ``err`` (NaN: not defined) over its pairs; NaN without any."""
    if exact:
        M = np.full((n, n), np.nan)
        M[i, j] = err
        M[j, i] = err
    else:  # rows: poses; columns: partners (a pose with itself is no pair)
        M = err.reshape(n, len(partners)).copy()
        M[i.reshape(n, -1) == j.reshape(n, -1)] = np.nan
    with warnings.catch_warnings():  # a pose without a defined pair: NaN, said by the caller
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(M, axis=1)


def _beyond_typical(scores: Array) -> NDArray[np.bool_]:
    """Scores beyond ``PREFILTER_FACTOR`` times the median score (of the poses that have one)
    and beyond ``PREFILTER_FLOOR``; a pose without a score is not flagged."""
    defined = np.isfinite(scores)
    if not defined.any():
        return np.zeros(len(scores), dtype=bool)
    typical = float(np.median(scores[defined]))
    bound = max(PREFILTER_FACTOR * typical, PREFILTER_FLOOR)
    return defined & (np.where(defined, scores, 0.0) > bound)


def screening_pairs(n: int) -> tuple[int, int]:
    """(pairs the pre-filter compares, all pairs ``n (n - 1) / 2``) for ``n`` poses."""
    total = int(pair_count(n))
    if total <= MAX_SCREEN_PAIRS:
        return total, total
    k = len(screening_partners(n))
    return n * k - k - k * (k - 1) // 2, total  # less self-pairs, partner pairs counted once


def screening_partners(n: int) -> IntArray:
    """The partner poses (evenly spaced, deterministic) each pose is paired with when the
    ``n (n - 1) / 2`` pairs exceed ``MAX_SCREEN_PAIRS``: ``SAMPLED_PAIRS / n`` of them, at
    least ``MIN_PARTNERS``."""
    return spaced_indices(n, max(MIN_PARTNERS, SAMPLED_PAIRS // n))


def _congruence_errors(chunk: MotionChunk) -> tuple[Array, Array, NDArray[np.bool_], Array]:
    """Per motion: |angle difference| (radians), |pitch difference| (m), whether the pitch is
    defined (the motion rotates by 10 degrees or more), and twice the gripper translation
    norm (m)."""
    cong = screw_congruence_dualquat(chunk.a, chunk.b)
    length2 = 2.0 * np.linalg.norm(chunk.a[:, 4:], axis=1)
    rotates = np.abs(np.linalg.norm(chunk.a[:, 1:4], axis=1)) > np.sin(np.radians(10.0) / 2)
    return np.abs(cong.angle_diff), np.abs(cong.pitch_diff), rotates & cong.axis_defined, length2


def _chordal_means(q: Array) -> Array:
    """Chordal L2 mean quaternions (h, 4) of quaternion sets (h, k, 4)."""
    return np.linalg.eigh(np.swapaxes(q, -1, -2) @ q)[1][..., -1]


def _hypotheses(
    motions: PoseMotions, triples: NDArray[np.int64]
) -> tuple[Array, Array, NDArray[np.bool_]]:
    """X (h, 4, 4), Y (h, 4, 4) from minimal sets of three poses, and which are well posed."""
    g, c = motions.g, motions.c
    i = triples[:, [0, 0, 1]]
    j = triples[:, [1, 2, 2]]
    a = dualquat_multiply(dualquat_conjugate(g[i]), g[j])  # (h, 3, 8)
    b = dualquat_multiply(c[i], dualquat_conjugate(c[j]))
    u = line_coefficients(a.reshape(-1, 8), b.reshape(-1, 8)).reshape(-1, 3, 12)
    sv, x = solve_grams(np.swapaxes(u, -1, -2) @ u)
    ok = (rank_deficiencies(sv) == 0) & _rotations_determine_x(a, b)
    X = transform_from_dualquat(x)
    # Y from the three poses: chordal mean of y_k = g_k x c_k (real parts), mean translation
    y = dualquat_multiply(dualquat_multiply(g[triples], x[:, None, :]), c[triples])
    qY = _chordal_means(y[..., :4])
    tY = np.mean(transform_from_dualquat(y)[..., :3, 3], axis=1)
    return X, transform_from(matrix_from_quat(qY), tY), ok


def _rotations_determine_x(a: Array, b: Array) -> NDArray[np.bool_]:
    """(h,) whether the three motions (h, 3, 8) of each minimal set determine X: two of them, at
    least, rotate by ``MIN_SET_ROTATION`` or more on both sides, about gripper axes spread by
    ``DEGENERATE_SPREAD`` or more (:func:`~handeye.solvers.daniilidis.axis_spread` of their
    vector parts ``sin(theta/2) n``).

    The rank test of the singular values is relative to the noise, and a set of (near) pure
    translations passes it on noisy data: its X is then free about (or along) the missing axis,
    and such a hypothesis fits every other pose that shares its orientations as well as the right
    one, so those poses could outvote the few that rotate (a gantry scan with a few tilted views).
    """
    sine = np.sin(0.5 * MIN_SET_ROTATION)
    va = (
        a[..., 1:4]
        * (
            (np.linalg.norm(a[..., 1:4], axis=-1) > sine)
            & (np.linalg.norm(b[..., 1:4], axis=-1) > sine)
        )[..., None]
    )
    eig = np.linalg.eigvalsh(np.swapaxes(va, -1, -2) @ va)  # (h, 3) ascending
    ratio = eig[:, 1] / np.maximum(np.sum(eig, axis=1), 1e-300)
    return np.arcsin(np.sqrt(np.clip(ratio, 0.0, 1.0))) >= DEGENERATE_SPREAD


def _prediction_errors(
    G: Array, T_cam_target: Array, X: Array, Y: Array, setup: str, length: float
) -> Array:
    """Squared prediction errors (h, n) of every camera pose under every hypothesis: rotation
    error times ``length`` (a typical camera-target distance) squared, plus translation error
    squared, in m^2."""
    if setup == "eye-in-hand":
        P = transform_inverse(X)[:, None] @ transform_inverse(G)[None] @ Y[:, None]
    else:
        P = transform_inverse(Y)[:, None] @ G[None] @ X[:, None]
    rot = rotation_distance(P, T_cam_target[None])
    trans = np.linalg.norm(P[..., :3, 3] - T_cam_target[None, :, :3, 3], axis=-1)
    return (rot * length) ** 2 + trans**2


def _chi2_3_quantile(p: float) -> float:
    """The p quantile of chi-square(3): 2 P^-1(3/2, p)."""
    from scipy.special import gammaincinv

    return 2.0 * float(gammaincinv(1.5, p))


def _held_out_scores(errors: Array, members: NDArray[np.bool_]) -> tuple[Array, float]:
    """Scores (h,) of the hypotheses and the quantile (a probability) a correct score sits at.

    ``errors`` (h, m) are the squared errors of the m scored poses, ``members`` (h, m) marks
    the poses of each hypothesis's own minimal set. A minimal set fits its own three poses almost
    exactly, so the plain median of the m squared errors is, with few poses, one of those (m = 5)
    and far too small as a scale. The score is instead the k-th smallest error over the poses
    outside the set, with k = ceil(m/2) - 3 (at least 1): the same breakdown as the plain median
    (right while half the poses are good), and for correct poses about the k/(m-2) quantile of
    the errors' distribution. With no pose outside (m = 3) the score is the plain median.
    """
    n = errors.shape[1]
    if n <= 3:
        return np.median(errors, axis=1), 0.5
    held_out = np.where(members, np.inf, errors)
    k = max(1, (n + 1) // 2 - 3)
    return np.sort(held_out, axis=1)[:, k - 1], k / (n - 2)


def _scored(
    G: Array,
    T: Array,
    X: Array,
    Y: Array,
    sets: NDArray[np.int64],
    scored: IntArray,
    setup: str,
    length: float,
) -> tuple[Array, Array, float, float]:
    """Scores (h,), squared errors (h, m) of the m ``scored`` poses (G, T), the quantile of a
    correct score and the inlier bound (in units of the score) of hypotheses from ``sets``."""
    errors = _prediction_errors(G, T, X, Y, setup, length)
    members = (scored[None, :, None] == sets[:, None, :]).any(axis=2)
    scores, share = _held_out_scores(errors, members)
    # the errors mix rotation and translation with unequal weights: their distribution lies
    # between chi-square(3) and chi-square(6) times a scale; chi-square(3) gives the wider
    # bound (this only gives the start)
    return scores, errors, share, _chi2_3_quantile(INLIER_SHARE) / _chi2_3_quantile(share)


def _minimal_sets(m: int, hypotheses: int, gen: np.random.Generator) -> Iterator[NDArray[np.int64]]:
    """Batches of minimal sets (sorted triples of indices into a pool of m poses): every triple
    when m <= 8; else random ones, ``BATCH`` a batch (a random permutation's first three up to
    ``MAX_SCORED_POSES`` poses, three distinct uniform draws beyond, O(1) per set)."""
    if m <= 8:  # few enough to try every triple
        yield np.array(list(itertools.combinations(range(m), 3)))
        return
    for _ in range(max(1, hypotheses // BATCH)):
        if m <= MAX_SCORED_POSES:
            yield np.sort(np.argsort(gen.random((BATCH, m)), axis=1)[:, :3], axis=1)
            continue
        sets = np.sort(gen.integers(0, m, (BATCH, 3)), axis=1)
        repeated = (sets[:, 0] == sets[:, 1]) | (sets[:, 1] == sets[:, 2])
        while repeated.any():  # redraw the few sets with a repeated pose
            sets[repeated] = np.sort(gen.integers(0, m, (int(repeated.sum()), 3)), axis=1)
            repeated = (sets[:, 0] == sets[:, 1]) | (sets[:, 1] == sets[:, 2])
        yield sets


def ransac(
    T_base_gripper: Array,
    T_cam_target: Array,
    motions: PoseMotions,
    *,
    setup: str,
    candidates: NDArray[np.bool_] | None = None,
    hypotheses: int = 256,
    rng: np.random.Generator | int | None = 0,
) -> RobustStart:
    """Least-median-of-squares RANSAC over minimal sets of three poses.

    Parameters
    ----------
    T_base_gripper, T_cam_target:
        (n, 4, 4) measured poses (validated).
    motions:
        The sign-synchronised poses (:class:`~handeye.motions.PoseMotions`) of the same data.
    setup:
        ``"eye-in-hand"`` or ``"eye-to-hand"``.
    candidates:
        (n,) poses to draw minimal sets from (e.g. those the pre-filter kept); default all.
    hypotheses:
        Most minimal sets to try, in batches of ``BATCH``; it stops as soon as an all-inlier set
        has been drawn with probability ``1 - 1e-6`` given the inlier share found (one batch for
        clean data, about 64 sets at 40% outliers).
    rng:
        Seed or generator (the default seed makes results repeatable).
    """
    n = len(T_base_gripper)
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    pool = np.flatnonzero(candidates) if candidates is not None else np.arange(n)
    if len(pool) < 3:
        pool = np.arange(n)
    length = float(np.median(np.linalg.norm(T_cam_target[:, :3, 3], axis=1)))
    scored = spaced_indices(n, MAX_SCORED_POSES)  # every pose up to MAX_SCORED_POSES
    G_s, T_s = T_base_gripper[scored], T_cam_target[scored]
    best_score, best, tried = np.inf, (np.eye(4), np.eye(4), np.zeros(len(scored))), 0
    bound, share = np.inf, 0.5
    batches = list(_minimal_sets(len(pool), hypotheses, gen))
    fallback = batches[0]
    for triples in batches:
        sets = pool[triples]
        X, Y, ok = _hypotheses(motions, sets)
        if not ok.any():  # no set of this batch determines X: the next batch
            continue
        X, Y, sets = X[ok], Y[ok], sets[ok]
        tried += len(X)
        scores, errors, share, bound = _scored(G_s, T_s, X, Y, sets, scored, setup, length)
        k = int(np.argmin(scores))
        if scores[k] < best_score:
            best_score, best = float(scores[k]), (X[k], Y[k], errors[k])
        # adaptive stop: the chance that no batch so far held an all-inlier set is below 1e-6
        inlier_share = np.mean(best[2] <= bound * max(best_score, 1e-30))
        if (1.0 - inlier_share**3) ** tried < 1e-6:
            break
    if not tried:  # no minimal set determines X: the best of the first batch as it is
        sets = pool[fallback]
        X, Y, _ = _hypotheses(motions, sets)
        tried = len(X)
        scores, errors, share, bound = _scored(G_s, T_s, X, Y, sets, scored, setup, length)
        k = int(np.argmin(scores))
        best_score, best = float(scores[k]), (X[k], Y[k], errors[k])
    X_best, Y_best, errors_best = best
    if len(scored) < n:  # the best hypothesis judged on every pose
        errors_best = _prediction_errors(
            T_base_gripper, T_cam_target, X_best[None], Y_best[None], setup, length
        )[0]
    inliers = errors_best <= bound * max(best_score, 1e-30)
    scale = float(np.sqrt(best_score / _chi2_3_quantile(share)))
    return RobustStart(X_best, Y_best, inliers, scale, tried)
