r"""Each image's pose candidate chosen by consistency with the robot motion.

A planar target gives an image several poses that explain its corners (:mod:`handeye.vision.pnp`):
the two IPPE solutions, and for a symmetric chessboard every corner ordering, which fit the image
equally well. The image cannot always tell them apart; the robot can. With the chain
``C_i = camera_chain(T_cam_target_i)`` (``T_base_gripper_i @ X @ C_i = Y``), the robot motion
``A_ij = inv(G_i) G_j`` and the camera-side motion ``B_ij = C_i inv(C_j)`` are conjugate,
``A_ij = X B_ij inv(X)``.

1. **Eligible candidates.** Refined ones (a local minimum of the reprojection error) whose RMS is
   at most ``ELIGIBLE_FACTOR`` times the image's best plus ``ELIGIBLE_SLACK_PX``: the image's own
   evidence rules out the rest, whatever the robot says.
2. **Labelling by screw congruence** (independent of X and Y, of inverted robot poses and of
   units). Their rotation angles agree whatever X is (eq. 15 of the paper): with candidate ``a``
   in image i and ``b`` in image j, :math:`e_{ij}(a, b) = |\theta(A_{ij}) - \theta(B_{ij}(a, b))|`.
   The labelling ``l`` minimises the truncated cost

   .. math:: \sum_{i<j} \min(e_{ij}(l_i, l_j), \tau)^2,

   :math:`\tau` a multiple of the typical best-pair error: from each of up to ``ANCHORS`` anchor
   images and each of its candidates, every other image takes the candidate most congruent with
   the anchor's; then synchronous coordinate descent (every image its best candidate against all
   the others at once), keeping the cheapest labelling seen.
3. **Gauge.** Turning every ordering by the same symmetry is the same data with the target frame
   turned (``Y -> Y F``): the orderings are shifted so that the most common one is the detected one.
4. **Conventions.** The convention doctor (:func:`handeye.diagnose`) on the labelled poses: a
   finding is an error that names its fix (:class:`~handeye.errors.ConventionError`), or with
   ``fix_conventions`` its robot-side fix is applied (a fix of the camera side is an error: the
   camera poses come from the images and the board, so the setup or the robot's units are wrong).
5. **Chain prediction.** The robust closed-form start on the labelled poses: RANSAC over minimal
   sets of three poses (:func:`handeye.estimation.robust.ransac`), then the dual-quaternion solver
   on its inliers (:func:`handeye.solvers.daniilidis.solve_motions`) and
   :func:`handeye.calibration.estimate_Y`, gives X and Y; each image then takes the eligible
   candidate nearest the chain's prediction ``P_i`` in the mean squared displacement of the
   board's corners ``o_k``,

   .. math:: d^2(T, P) = \frac{1}{K}\sum_k |T o_k - P o_k|^2
      = |\Delta R\, \bar o + \Delta t|^2 + \operatorname{tr}(\Delta R\, \Sigma_o \Delta R^T),

   with :math:`\Delta R = R_T - R_P`, :math:`\Delta t = t_T - t_P` and :math:`\bar o`,
   :math:`\Sigma_o` the mean and covariance of the corners; the start is recomputed (up to twice)
   while a choice changes. The full ``auto`` pipeline (:func:`handeye.calibrate`) is not run here:
   the image pipeline runs it once, on the final choice.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from handeye.calibration import estimate_Y
from handeye.diagnostics.doctor import (
    SCALE_TOLERANCE,
    Diagnosis,
    apply_fixes,
    convention_error,
    diagnose,
)
from handeye.diagnostics.quality import predicted_camera_poses
from handeye.errors import InputError
from handeye.estimation.robust import ransac
from handeye.geometry import matrix_from_rotvec, quat_from_matrix, transform_from
from handeye.motions import PoseMotions, camera_chain
from handeye.solvers.daniilidis import solve_motions
from handeye.validation import check_transforms
from handeye.vision.boards import Board, parse_board
from handeye.vision.plausibility import board_size_message, units_message
from handeye.vision.pnp import PoseCandidate

__all__ = [
    "Selection",
    "candidate_distances",
    "choose_candidates",
    "congruence_errors",
    "select_candidates",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: How the convention doctor's warning on the robot/camera translation scale begins.
SCALE_WARNING_START = "the robot's translations are "
#: A candidate is eligible when its RMS is at most this factor times the image's best ...
ELIGIBLE_FACTOR = 2.0
#: ... plus this many pixels.
ELIGIBLE_SLACK_PX = 0.5
#: The truncation of the congruence cost is this many times the median best-pair error ...
TRUNCATION_FACTOR = 5.0
#: ... and at least this (radians).
TRUNCATION_FLOOR = np.radians(1.0)
#: Anchor images of the labelling (evenly spread), each with every one of its candidates.
ANCHORS = 16
#: Rounds of synchronous coordinate descent after each anchor's labelling.
DESCENT_ROUNDS = 5


@dataclass(frozen=True)
class Selection:
    """The outcome of :func:`select_candidates`.

    Attributes
    ----------
    chosen:
        (n,) index of the chosen candidate in each image's list.
    X, Y:
        (4, 4) the robust closed-form start on the chosen candidates' poses (step 5 of the module
        docstring), in the setup's meaning (docs/conventions.md).
    T_base_gripper:
        (n, 4, 4) the robot poses the start and the predictions used: as given, or with the
        convention doctor's robot-side fixes.
    diagnosis:
        The convention doctor on the labelled poses.
    notes:
        One note per fix applied (``fix_conventions``).
    distance_m:
        (n,) corner displacement ``d(T, P)`` (metres, RMS over the board's corners) of the chosen
        candidate from the chain's prediction.
    congruence_deg:
        (n,) median over the other images of the congruence error ``e_ij`` of the chosen labels.
    eligible:
        (n,) number of eligible candidates per image.
    """

    chosen: IntArray
    X: Array
    Y: Array
    T_base_gripper: Array
    diagnosis: Diagnosis
    notes: list[str]
    distance_m: Array
    congruence_deg: Array
    eligible: IntArray

    def poses(self, candidates: Sequence[Sequence[PoseCandidate]]) -> Array:
        """``T_cam_target`` (n, 4, 4) of the chosen candidates."""
        return np.stack([c[k].T_cam_target for c, k in zip(candidates, self.chosen, strict=True)])


def _padded(
    candidates: Sequence[Sequence[PoseCandidate]],
) -> tuple[Array, Array, NDArray[np.bool_], IntArray]:
    """Poses (n, m, 4, 4) (identity padding), RMS (n, m), eligibility (n, m), orderings (n, m)."""
    n, m = len(candidates), max(len(c) for c in candidates)
    T = np.broadcast_to(np.eye(4), (n, m, 4, 4)).copy()
    rms = np.full((n, m), np.inf)
    refined = np.zeros((n, m), dtype=bool)
    rotation = np.zeros((n, m), dtype=np.int64)
    for i, cands in enumerate(candidates):
        for k, c in enumerate(cands):
            T[i, k], rms[i, k], refined[i, k] = c.T_cam_target, c.rms_px, c.refined
            rotation[i, k] = c.rotation_deg % 360
    best = np.min(rms, axis=1, keepdims=True)
    eligible = refined & (rms <= ELIGIBLE_FACTOR * best + ELIGIBLE_SLACK_PX)
    eligible[np.arange(n), np.argmin(rms, axis=1)] = True  # the best always is
    return T, rms, eligible, rotation


def _angles(q1: Array, q2: Array) -> Array:
    """Rotation angle of ``R1 R2^T`` from unit quaternions: ``2 acos |q1 . q2|``."""
    return 2.0 * np.arccos(np.clip(np.abs(np.sum(q1 * q2, axis=-1)), 0.0, 1.0))


def congruence_errors(G: Array, C: Array) -> Array:
    """``e[i, a, j, b] = |theta(inv(G_i) G_j) - theta(C_i^a inv(C_j^b))|`` (radians) for robot
    poses G (n, 4, 4) and candidate chains C (n, m, 4, 4)."""
    qG = quat_from_matrix(G[:, :3, :3])
    qC = quat_from_matrix(C[..., :3, :3])
    theta_A = _angles(qG[:, None], qG[None, :])  # (n, n)
    theta_B = _angles(qC[:, :, None, None], qC[None, None])  # (n, m, n, m)
    return np.abs(theta_A[:, None, :, None] - theta_B)


def _label(E: Array, eligible: NDArray[np.bool_], anchor_images: IntArray) -> IntArray:
    """The labelling of least truncated congruence cost (step 2 of the module docstring)."""
    n, m = eligible.shape
    both = eligible[:, :, None, None] & eligible[None, None]
    E = np.where(both, E, np.inf)
    idx = np.arange(n)
    off = ~np.eye(n, dtype=bool)
    pair_best = np.min(E.transpose(0, 2, 1, 3).reshape(n, n, -1), axis=-1)[off]
    tau = max(TRUNCATION_FACTOR * float(np.median(pair_best)), TRUNCATION_FLOOR)
    rho = np.where(both, np.minimum(E, tau) ** 2, np.inf)  # an ineligible label costs infinity
    rho[idx, :, idx, :] = 0.0  # an image with itself costs nothing

    def cost(labels: IntArray) -> Array:
        """Costs (h,) of labellings (h, n)."""
        pair = rho[idx[None, :, None], labels[:, :, None], idx[None, None, :], labels[:, None, :]]
        return 0.5 * pair.sum(axis=(1, 2))

    # every anchor (image, candidate): the others take the candidate most congruent with it
    anchors = [(i, a) for i in anchor_images for a in range(m) if eligible[i, a]]
    ai = np.array([i for i, _ in anchors])
    aa = np.array([a for _, a in anchors])
    labels = np.argmin(rho[ai, aa], axis=-1)  # (h, n)
    labels[np.arange(len(anchors)), ai] = aa
    costs = cost(labels)
    for _ in range(DESCENT_ROUNDS):  # synchronous coordinate descent of every labelling
        # total cost of image j taking b against the others' current labels: (h, n, m)
        against = rho[idx[None, :], labels].sum(axis=1)
        proposal = np.argmin(against, axis=-1)
        proposal_cost = cost(proposal)
        better = proposal_cost < costs
        if not better.any():
            break
        labels[better], costs[better] = proposal[better], proposal_cost[better]
    return labels[int(np.argmin(costs))]


def _about_centre(board: Board, degrees: float) -> Array:
    """Rotation of the target frame by ``degrees`` about the normal through the corners' centre."""
    c = board.object_points.mean(axis=0)
    R = matrix_from_rotvec(np.array([0.0, 0.0, np.radians(degrees)]))
    return transform_from(R, c - R @ c)


def candidate_distances(T: Array, P: Array, board: Board) -> Array:
    """RMS displacement (metres) of the board's corners between poses ``T`` (..., 4, 4) and
    ``P`` (..., 4, 4): ``sqrt(|dR o_mean + dt|^2 + tr(dR Sigma dR^T))``."""
    o = board.object_points
    mean = o.mean(axis=0)
    cov = np.cov(o.T, bias=True)
    dR = T[..., :3, :3] - P[..., :3, :3]
    dt = T[..., :3, 3] - P[..., :3, 3]
    centre = np.einsum("...ij,j->...i", dR, mean) + dt
    spread = np.einsum("...ij,jk,...ik->...", dR, cov, dR)
    return np.sqrt(np.sum(centre * centre, axis=-1) + np.maximum(spread, 0.0))


def _normalise_gauge(
    T: Array, rotation: IntArray, eligible: NDArray[np.bool_], labels: IntArray, board: Board
) -> IntArray:
    """Shift every ordering by the most common one (step 3): the candidate of ordering
    ``r_j - s`` nearest the chosen pose turned by ``s``."""
    n = len(labels)
    chosen_rotation = rotation[np.arange(n), labels]
    values, counts = np.unique(chosen_rotation, return_counts=True)
    shift = int(values[np.argmax(counts)])
    if shift == 0:
        return labels
    target = T[np.arange(n), labels] @ _about_centre(board, shift)
    d = candidate_distances(T, target[:, None], board)
    wanted = (chosen_rotation - shift) % 360
    d = np.where(eligible & (rotation == wanted[:, None]), d, np.inf)
    shifted = np.argmin(d, axis=1)
    return np.where(np.isfinite(d[np.arange(n), shifted]), shifted, labels)


def _nearest(
    T: Array, eligible: NDArray[np.bool_], P: Array, board: Board
) -> tuple[IntArray, Array]:
    """Per image the eligible candidate nearest the prediction ``P`` (n, 4, 4), and its distance."""
    d = np.where(eligible, candidate_distances(T, P[:, None], board), np.inf)
    k = np.argmin(d, axis=1)
    return k, d[np.arange(len(k)), k]


def select_candidates(
    T_base_gripper: Any,
    candidates: Sequence[Sequence[PoseCandidate]],
    board: Board | str,
    *,
    setup: str = "eye-in-hand",
    fix_conventions: bool = False,
    seed: int = 0,
) -> Selection:
    """Choose each image's pose candidate by consistency with the robot motion.

    Parameters
    ----------
    T_base_gripper:
        (n, 4, 4) robot poses, one per image (validated here; :func:`choose_candidates` takes
        validated arrays).
    candidates:
        Per image, its pose candidates (:func:`handeye.vision.pnp.pose_candidates`; at least one
        each), lower RMS first.
    board:
        The board (its corners weigh the distances between poses; its symmetries are the
        orderings).
    setup:
        ``"eye-in-hand"`` or ``"eye-to-hand"``.
    fix_conventions:
        Apply the convention doctor's robot-side fixes instead of raising
        :class:`~handeye.errors.ConventionError`.
    seed:
        Seed of RANSAC's minimal sets (results are repeatable).

    Returns
    -------
    Selection
    """
    G = check_transforms(T_base_gripper, "T_base_gripper")
    return choose_candidates(
        G, candidates, parse_board(board), setup=setup, fix_conventions=fix_conventions, seed=seed
    )


def choose_candidates(
    G: Array,
    candidates: Sequence[Sequence[PoseCandidate]],
    board: Board,
    *,
    setup: str,
    fix_conventions: bool,
    seed: int,
) -> Selection:
    """:func:`select_candidates` on validated robot poses ``G`` (n, 4, 4): the steps of the module
    docstring in order."""
    n = len(G)
    if len(candidates) != n:
        raise InputError(f"{n} robot poses but {len(candidates)} candidate lists")
    empty = [i for i, c in enumerate(candidates) if not c]
    if empty:
        raise InputError(f"image {empty[0]} has no pose candidate")
    if n < 3:
        raise InputError(f"at least 3 images with the board are needed, got {n}")
    T, _, eligible, rotation = _padded(candidates)
    E = congruence_errors(G, camera_chain(T, setup))
    anchors = np.unique(np.linspace(0, n - 1, min(ANCHORS, n)).round().astype(np.int64))
    labels = _label(E, eligible, anchors)
    labels = _normalise_gauge(T, rotation, eligible, labels, board)
    rows = np.arange(n)
    diagnosis = diagnose(G, T[rows, labels], setup=setup)
    G, notes = _robot_fixed(G, T[rows, labels], diagnosis, fix_conventions, board)
    diagnosis, board_size = _board_size_note(diagnosis, board)
    notes += board_size
    X, Y = closed_form_start(G, T[rows, labels], setup=setup, seed=seed)
    for _ in range(2):  # choose by the chain's prediction; recompute while anything changed
        nearest, _ = _nearest(T, eligible, predicted_camera_poses(G, X, Y, setup), board)
        if np.array_equal(nearest, labels):
            break
        labels = nearest
        X, Y = closed_form_start(G, T[rows, labels], setup=setup, seed=seed)
    P = predicted_camera_poses(G, X, Y, setup)
    distance = candidate_distances(T[rows, labels], P, board)
    chosen_E = E[rows[:, None], labels[:, None], rows[None, :], labels[None, :]]
    np.fill_diagonal(chosen_E, np.nan)
    return Selection(
        chosen=labels,
        X=X,
        Y=Y,
        T_base_gripper=G,
        diagnosis=diagnosis,
        notes=notes,
        distance_m=distance,
        congruence_deg=np.degrees(np.nanmedian(chosen_E, axis=1)),
        eligible=eligible.sum(axis=1),
    )


def _robot_fixed(
    G: Array, T: Array, diagnosis: Diagnosis, fix_conventions: bool, board: Board
) -> tuple[Array, list[str]]:
    """The robot poses with the doctor's fixes (step 4), and a note per fix; a finding without
    ``fix_conventions``, or a fix that would change the camera poses ``T``, is an error. A
    ``units-mismatch`` that no unit factor of the robot explains is the board's size
    (:func:`~handeye.vision.plausibility.units_message`): an error naming the SPEC that fits,
    with or without ``fix_conventions``, which cannot fix it."""
    if not diagnosis.findings:
        return G, []
    board_size = [units_message(f, board) for f in diagnosis.findings if f.code == "units-mismatch"]
    if board_size and board_size[0] is not None:
        raise InputError(f"[units-mismatch] {board_size[0]}")
    fixed_G, fixed_T, notes = apply_fixes(G, T, diagnosis)
    if not np.array_equal(fixed_T, T):  # no option fixes this: never advise one
        raise InputError(
            "the poses break a convention: "
            + "; ".join(f"[{f.code}] {f.message}" for f in diagnosis.findings)
            + ". The doctor's fix would change the camera poses, which come from the images and "
            "the board: check the setup (eye-in-hand or eye-to-hand), the board SPEC and the "
            "units of the robot poses"
        )
    if not fix_conventions:
        raise convention_error(diagnosis.findings)
    return fixed_G, notes


def _board_size_note(diagnosis: Diagnosis, board: Board) -> tuple[Diagnosis, list[str]]:
    """A note naming the board size that fits when the robot/camera translation scale is beyond
    the doctor's ``SCALE_TOLERANCE`` but no finding (too small for a unit factor): in images the
    camera translations come from the board's size. The note replaces the doctor's warning on
    that scale (which says no board size explains it)."""
    scale = float(diagnosis.figures.get("translation_scale", math.nan))
    if diagnosis.findings or not (math.isfinite(scale) and scale > 0):
        return diagnosis, []
    if max(scale, 1.0 / scale) <= SCALE_TOLERANCE:
        return diagnosis, []
    others = [w for w in diagnosis.warnings if not w.startswith(SCALE_WARNING_START)]
    return replace(diagnosis, warnings=others), [board_size_message(scale, board)]


def closed_form_start(G: Array, T: Array, *, setup: str, seed: int) -> tuple[Array, Array]:
    """X, Y (4, 4) from validated poses ``G``, ``T`` (n, 4, 4) that resist outliers: RANSAC's
    inliers (least median of squares over minimal sets of three poses), then the dual-quaternion
    solver on their motions (the undetermined part of a degenerate motion left at the solver's
    choice) and Y the SE(3) mean of ``G_i X C_i`` over them, ``C_i = camera_chain(T_i)``."""
    C = camera_chain(T, setup)
    inliers = ransac(G, T, PoseMotions(G, C), setup=setup, rng=seed).inliers
    if inliers.sum() < 3:
        inliers = np.ones(len(G), dtype=bool)
    X = solve_motions(PoseMotions(G[inliers], C[inliers]), strict=False).X
    return X, estimate_Y(G[inliers], X, C[inliers])
