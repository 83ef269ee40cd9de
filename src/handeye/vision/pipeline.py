r"""Hand-eye calibration from images of a calibration board: the whole pipeline.

:func:`calibrate_from_images` goes from robot poses and images to a calibration:

1. **Detection** of the board's corners in every image, in parallel and cached
   (:func:`handeye.vision.detect_board`). Image k pairs with robot pose k (images in natural
   order of their names); an image without a usable board is reported and its robot pose dropped.
2. **Intrinsics**: given, or calibrated from the same images
   (:func:`handeye.vision.calibrate_intrinsics`); then the board SPEC checked against the
   images and the intrinsics (:func:`handeye.vision.plausibility.check_board_spec`).
3. **Pose candidates** per image: both IPPE solutions and, for a symmetric chessboard, every
   corner ordering (:func:`handeye.vision.pose_candidates`).
4. **The candidate consistent with the robot motion** per image
   (:func:`handeye.vision.selection.choose_candidates`: screw congruence, the convention doctor,
   then the chain's prediction by the robust closed-form start).
5. **Images left out**: those whose every candidate is far from the chain's prediction (a wrong
   robot pose, a misdetection) are reported and left out.
6. **The pose-based start**: the ``auto`` pipeline (:func:`handeye.calibration.calibrate_auto`,
   with the selection's doctor) once, on the chosen poses of the images kept.
   With the joint readings and the robot's chain (``joints=``, ``kinematics=``), the robot's
   error model is then chosen on that start (:func:`handeye.robot_model.with_robot_model`: the
   poses as reported or the chain's inner link errors, by held-out prediction of the camera
   poses); with the link model chosen, every later step takes the corrected flange poses
   ``chain.forward(q, E)`` as the robot poses, the link errors ``E`` held at that estimate,
   and the refinement's interval gets their share (:func:`_link_share`).
7. **Refinement on the corners** through the robot chain
   (:func:`handeye.estimation.reprojection.refine_reprojection`): X, Y and, when the intrinsics
   were calibrated from these images, the intrinsics, from every corner of every used image, the
   robot held fixed by default. This is the joint least squares of X, Y (and K, dist) on the
   corners, the smallest corner error reachable through the measured chain.
8. **Records**: what became of every image (:class:`ImageRecord`).

The robot poses are validated once, at the door; every step takes the validated arrays. Each
step reports its start through ``progress(stage, detail)`` (:data:`STAGES`); nothing is printed.

The figure of merit is the corner RMS through the robot chain (``reprojection_px``): the corners
projected with ``T_cam_target`` predicted from the MEASURED robot poses, X, Y and the intrinsics
(:func:`handeye.estimation.reprojection.chain_reprojection`).

The result, :class:`~handeye.vision.result.ImageCalibration`, has a
:class:`~handeye.result.Calibration` (the pose-level part) and the image records; its
``to_dict()`` adds to the pose-level keys those of docs/formats.md:

- ``intrinsics``: ``K``, ``dist``, ``image_size``, ``model`` of the camera used in the end (refined
  through the chain when ``refined_through_chain``), ``rms`` (the per-corner RMS of the intrinsic
  calibration itself: ``cv2.calibrateCamera``'s, or a given file's, else null), ``source``
  (``"calibrated"`` or ``"given"``) and, when refined, ``before_refinement`` (``K``, ``dist``);
- ``reprojection_px``: ``rms`` over the used images' corners and ``per_image`` (null for an image
  not used), ``corners``;
- ``images``: per image ``name``, ``used``, ``reason`` (null when used), ``corners``, the chosen
  candidate's ``ordering_deg`` and ``ippe_solution``, ``candidates`` and
  ``eligible_candidates``, ``pnp_rms_px``, ``chain_rms_px`` (a prediction for an image left out)
  and ``consistency_mm`` (see :class:`ImageRecord`);
- ``board``: the board's SPEC.
"""

from __future__ import annotations

import logging
import math
import os
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from typing import Any, NamedTuple, cast

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye import solvers
from handeye.calibration import (
    FEW_POSES_WARNING,
    calibrate_auto,
    calibrate_poses,
    failed_fit_message,
)
from handeye.diagnostics.doctor import apply_fixes
from handeye.diagnostics.quality import pose_residuals, predicted_camera_poses
from handeye.errors import CalibrationFailedError, InputError
from handeye.estimation.kinematics import Chain
from handeye.estimation.model import Loss, NoiseModel, check_loss
from handeye.estimation.reprojection import (
    Corners,
    ReprojectionFit,
    chain_reprojection,
    refine_reprojection,
    scaled,
)
from handeye.motions import Pairing
from handeye.poses import Poses, check_setup
from handeye.records import ScaleEstimate, Uncertainty
from handeye.result import Calibration, Frames
from handeye.robot_model import (
    FLOORED,
    check_kinematics,
    check_robot_model,
    with_corner_link_share,
    with_robot_model,
)
from handeye.validation import check_transforms
from handeye.vision.boards import AutoChessboard, Board, parse_board
from handeye.vision.detection import Detection, detect_board, list_images, resolve_board
from handeye.vision.imagefile import ImageLimits
from handeye.vision.intrinsics import Intrinsics, calibrate_intrinsics, read_intrinsics
from handeye.vision.models import (
    FAILED_PX,
    FAILED_RATIO,
    candidates,
    choose_model,
    corner_adequacy,
    image_uncertainty,
    intrinsics_share,
    pnp_sigma_px,
    with_intrinsics_share,
)
from handeye.vision.plausibility import check_board_spec, spec_hint, visible_chessboard
from handeye.vision.pnp import PoseCandidate, pose_candidates, refine_pose, reorder_corners
from handeye.vision.result import (
    CameraRecord,
    CornerAdequacy,
    ImageCalibration,
    ImageRecord,
    IntrinsicsShare,
    ModelChoice,
    SelectionSummary,
    corner_fit,
    corner_refinement,
)
from handeye.vision.selection import Selection, candidate_distances, choose_candidates

__all__ = [
    "STAGES",
    "ImageCalibration",
    "ImageRecord",
    "StageCallback",
    "calibrate_from_images",
    "held_out_rms",
    "iter_detections",
]

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]
#: ``progress(stage, detail)``: called as each stage of :func:`calibrate_from_images` starts.
StageCallback = Callable[[str, str], None]
#: The stages, in order ("detection" only when the function detects the corners itself).
STAGES = ("detection", "intrinsics", "selection", "start", "refinement")
ImagesLike = str | os.PathLike[str] | Sequence[str | os.PathLike[str]] | Sequence[Detection]

#: Folds of the cross-validation of ``robot_noise="auto"`` (fewer with fewer than twice as many
#: images: two images a fold, at least three folds).
CV_FOLDS = 5
#: An image is left out when its chosen pose is this many times the median distance from the
#: chain's prediction ...
GROSS_FACTOR = 10.0
#: ... and more than this fraction of the board's size (the RMS distance of its corners from
#: their centre).
GROSS_FRACTION = 0.1


def iter_detections(
    images: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    board: Board | str,
    *,
    workers: int | None = None,
    cache_dir: str | os.PathLike[str] | None = None,
    chunk: int | None = None,
    image_limits: ImageLimits | None = None,
) -> Iterator[Detection]:
    """:func:`~handeye.vision.detect_board`, one image after the other in order, detected in
    chunks of ``chunk`` images (default: twice the workers) so that a caller can show progress.
    ``chessboard:auto`` is resolved once, from all the images, first."""
    paths = list_images(images)
    resolved = resolve_board(paths, board, workers=workers, image_limits=image_limits)
    size = chunk or 2 * (workers or _cpu_count())
    for start in range(0, len(paths), size):
        yield from detect_board(
            paths[start : start + size],
            resolved,
            workers=workers,
            cache_dir=cache_dir,
            image_limits=image_limits,
        )


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _robot_poses(T_base_gripper: npt.ArrayLike, method: str) -> Array:
    """The robot poses validated (the only validation: every step below takes the arrays), and
    an unknown method name refused before any work."""
    G = check_transforms(T_base_gripper, "T_base_gripper")
    if method != "auto":
        solvers.get(method)
    return G


def _detections(
    images: ImagesLike,
    board: Board | str,
    run: tuple[int | None, str | os.PathLike[str] | None, ImageLimits | None],
    n_poses: int,
    report: StageCallback,
) -> tuple[list[Detection], Board, str]:
    """Step 1: the detections (one per robot pose: unequal counts are an error named before any
    detection; ``run`` is the workers, the cache folder and the image caps), the resolved board,
    and a description of where the images are."""
    if not isinstance(images, (str, os.PathLike)) and any(isinstance(d, Detection) for d in images):
        dets = list(images)
        if not all(isinstance(d, Detection) for d in dets):
            raise InputError("images: give image paths or Detection objects, not both")
        detections = [d for d in dets if isinstance(d, Detection)]
        spec = detections[0].board if detections else ""
        board = parse_board(board)
        if isinstance(board, AutoChessboard):
            board = parse_board(spec)
        other = next((d for d in detections if d.board != board.spec), None)
        if other is not None:
            raise InputError(f"{other.name}: detected with board {other.board}, not {board.spec}")
        resolved, where = board, "the given detections"
    else:
        where = os.fspath(images) if isinstance(images, (str, os.PathLike)) else "the list"
        paths = list_images(images)  # type: ignore[arg-type]
        if len(paths) != n_poses:
            raise InputError(
                f"{len(paths)} images but {n_poses} robot poses; image k pairs with robot "
                "pose k (images in natural order of their names), so the counts must be equal"
            )
        workers, cache_dir, limits = run
        report("detection", f"the board in {len(paths)} images")
        detections = detect_board(
            paths, board, workers=workers, cache_dir=cache_dir, image_limits=limits
        )
        resolved = parse_board(detections[0].board) if detections else parse_board(board)
    if len(detections) != n_poses:
        raise InputError(
            f"{len(detections)} detections but {n_poses} robot poses; the counts must be equal"
        )
    return detections, resolved, where


def _usable(
    detections: list[Detection],
    board: Board,
    intrinsics: Intrinsics | str | os.PathLike[str] | None,
    where: str,
    report: StageCallback,
) -> tuple[Intrinsics, str, dict[int, str], list[int]]:
    """Step 2: the camera (given or calibrated from the images), its source, why each image
    that cannot be used is not (no board, another image size), and the usable images (at least
    3)."""
    found = [i for i, d in enumerate(detections) if d.found]
    if not found:
        raise InputError(_not_found_message(board, detections, where))
    reasons: dict[int, str] = {i: d.reason for i, d in enumerate(detections) if not d.found}
    report("intrinsics", "given" if intrinsics is not None else f"from {len(found)} images")
    camera, source, other_size = _intrinsics(intrinsics, detections, found, board)
    check_board_spec(
        [detections[i] for i in found], board, camera if source == "calibrated" else None
    )
    reasons.update(other_size)
    used = [i for i in found if i not in reasons]
    if len(used) < 3:
        summary = ", ".join(f"{k} {r}" for r, k in Counter(reasons.values()).most_common())
        raise InputError(
            f"only {len(used)} of the {len(detections)} images ({where}) can be used, at least 3 "
            f"are needed ({summary})"
        )
    return camera, source, reasons, used


def _intrinsics(
    intrinsics: Intrinsics | str | os.PathLike[str] | None,
    detections: list[Detection],
    usable: list[int],
    board: Board,
) -> tuple[Intrinsics, str, dict[int, str]]:
    """The intrinsics, their source, and the images skipped for another image size."""
    if intrinsics is not None:
        camera = intrinsics if isinstance(intrinsics, Intrinsics) else read_intrinsics(intrinsics)
        source = "given"
        size = camera.image_size
    else:
        sizes = Counter(detections[i].image_size for i in usable)
        size = max(sizes.items(), key=lambda kv: kv[1])[0]  # type: ignore[assignment]
        source = "calibrated"
    skipped = {}
    for i in usable:
        other = detections[i].image_size
        if other != size:
            assert other is not None
            skipped[i] = (
                f"image size {other[0]}x{other[1]} differs from the "
                f"{'intrinsics' if source == 'given' else 'other images'}' {size[0]}x{size[1]}"
            )
    if source == "calibrated":
        same = [detections[i] for i in usable if i not in skipped]
        if len(same) < 3:
            raise InputError(
                f"the board was found in only {len(same)} images of one size; calibrating the "
                "intrinsics needs at least 3 (or give them, --intrinsics FILE)"
            )
        camera = calibrate_intrinsics(same, board)
    return camera, source, skipped


def _not_found_message(board: Board, detections: list[Detection], where: str) -> str:
    reasons = Counter(d.reason for d in detections)
    summary = ", ".join(f"{n} {r}" for r, n in reasons.most_common())
    visible = visible_chessboard([d.path for d in detections], board)
    return (
        f"board {board.spec} not found in any of the {len(detections)} images ({where}) "
        f"({summary}); {spec_hint(board, visible)}"
    )


def calibrate_from_images(
    T_base_gripper: npt.ArrayLike,
    images: ImagesLike,
    board: Board | str,
    *,
    intrinsics: Intrinsics | str | os.PathLike[str] | None = None,
    setup: str = "eye-in-hand",
    refine_intrinsics: bool | None = None,
    robot_noise: tuple[float, float] | str = "auto",
    scale: str = "auto",
    loss: Loss = "none",
    method: str = "auto",
    force: bool = False,
    cache_dir: str | os.PathLike[str] | None = None,
    workers: int | None = None,
    frames: Frames | None = None,
    image_limits: ImageLimits | None = None,
    progress: StageCallback | None = None,
    joints: npt.ArrayLike | None = None,
    kinematics: Chain | None = None,
    robot_model: str = "auto",
    **calibrate_options: Any,
) -> ImageCalibration:
    """Calibrate X and Y from robot poses and images of a calibration board.

    Parameters
    ----------
    T_base_gripper:
        (n, 4, 4) robot poses; pose k pairs with image k.
    images:
        A directory (its images in natural order of their names), image paths, or the
        :class:`~handeye.vision.Detection` objects of the images; n of them.
    board:
        The board (or its SPEC, docs/formats.md).
    intrinsics:
        The camera (an :class:`~handeye.vision.Intrinsics` or a file for
        :func:`~handeye.vision.read_intrinsics`); None to calibrate it from the same images.
        Intrinsics GIVEN here (a file, factory values) are taken as exact: the covariance of X
        and Y has no term for their error. Intrinsics calibrated from the images and HELD by
        the chosen corner model add their share ``G_K C_K G_K^T`` to it (``C_K`` their full
        covariance from their calibration, ``G_K`` the refinement's sensitivity to them:
        :func:`~handeye.vision.models.intrinsics_share`; recorded as ``intrinsics_share``, JSON
        ``intrinsics.share``); refined ones are in the refinement's own covariance.
    setup:
        ``"eye-in-hand"`` or ``"eye-to-hand"``.
    refine_intrinsics:
        Estimate the intrinsics jointly with X and Y in the refinement; None (default): when
        they were calibrated from these images.
    robot_noise, scale, loss:
        The corner model of the refinement
        (:func:`~handeye.estimation.reprojection.refine_reprojection`): the robot ``"fixed"``
        (held exact), ``"estimated"`` (noisy measurements, levels estimated jointly),
        ``(rotation rad, translation m)`` or ``"auto"`` (default); the board scale (object points
        times ``s``, equivalently the camera's translations) ``"fixed"`` at 1, ``"estimate"`` or
        ``"auto"`` (default). Each ``"auto"`` (and ``refine_intrinsics=None`` with intrinsics
        from these images) adds its choices to the candidates, of which the one that predicts
        held-out images best, by the one-standard-error rule, is fitted
        (:mod:`handeye.vision.models`; with at least 6 images, else the simplest). Robust loss
        ``"none"``, ``"huber"`` or ``"cauchy"`` on the corners.
    method:
        ``"auto"`` (the pipeline above) or a closed-form name: that solver on the chosen PnP
        poses with no refinement, for comparison with peers.
    cache_dir:
        Directory of the detection cache; None for none.
    workers:
        Detection threads (default one per CPU).
    frames:
        Frame names of the result.
    image_limits:
        The pixel and byte caps of an image (:class:`~handeye.vision.imagefile.ImageLimits`,
        None for the defaults); an image over a cap is not used, "too large".
    progress:
        ``progress(stage, detail)`` called as each stage starts (:data:`STAGES`, e.g.
        ``("intrinsics", "from 28 images")``); the library itself prints nothing.
    force:
        Return a failed fit (corners through the chain beyond any plausible error, many times
        their PnP error) with a warning instead of raising CalibrationFailedError.
    joints, kinematics, robot_model:
        The robot's joint readings (n, dof), one row per robot pose (so per image), and its
        chain (:class:`~handeye.estimation.kinematics.Chain`), whose forward kinematics of the
        readings must be the robot poses (to 1 mm / 0.1 deg); then the robot's error model is
        chosen on the pose-based start as :func:`handeye.calibrate` chooses it
        (:mod:`handeye.robot_model`; ``"auto"``, ``"poses"`` or ``"links"``). With the link
        model, the refinement on the corners and all after it take the corrected flange poses,
        the link errors held at the start's estimate, and the covariance of X and Y gets their
        share ``G_img C_E G_img^T`` (:func:`handeye.robot_model.with_corner_link_share`); with
        the poses chosen, the same share at the nominal links under the link model's prior
        (with ``robot_model="poses"`` asked, the result is the one without joints). The
        result carries the choice (``robot_model``). Needs ``method="auto"``.
    calibrate_options:
        The options of :func:`handeye.calibrate` for the pose-based start: ``noise``,
        ``strict``, ``fix_conventions`` (robot-side fixes are then used throughout), ``seed``
        (also of the selection's RANSAC), ``pairing`` (of a closed-form ``method``).

    Returns
    -------
    ImageCalibration

    Raises
    ------
    InputError
        For unequal numbers of images and robot poses, no images, a board found in no image or
        in fewer than 3, bad robot poses or intrinsics, an unknown ``scale``, joint readings
        that are not those of the robot poses (naming the first pose, i.e. image).
    CalibrationFailedError
        When the corners through the chain are many times what their PnP poses leave
        (:data:`handeye.vision.models.FAILED_RATIO`), unless ``force``.
    """
    G_all = _robot_poses(T_base_gripper, method)
    q_all = _joint_readings(joints, kinematics, robot_model, G_all, method)
    loss = check_loss(loss)
    if scale not in ("fixed", "estimate", "auto"):
        raise InputError(f"scale must be 'fixed', 'estimate' or 'auto'; got {scale!r}")
    report = progress or _silent
    detections, board, where = _detections(
        images, board, (workers, cache_dir, image_limits), len(G_all), report
    )
    n = len(detections)
    camera, source, reasons, used = _usable(detections, board, intrinsics, where, report)
    report("selection", f"the pose candidates of {len(used)} images, by the robot motion")
    candidates = pose_candidates([detections[i] for i in used], board, camera)
    selection = _select(G_all[used], candidates, board, setup, calibrate_options)
    chosen = [c[k] for c, k in zip(candidates, selection.chosen, strict=True)]
    G_all = _robot_fixed(G_all, selection)
    reasons.update(_left_out(selection, board, used))
    final_used = [i for i in used if i not in reasons]
    ordered, corners, T = _views(detections, board, used, chosen, final_used)
    G = G_all[final_used]
    report("start", f"the pose-based auto start on {len(final_used)} images")
    start = _start(G, T, setup, frames, selection, calibrate_options)
    if q_all is not None and kinematics is not None:
        robot = (q_all, final_used, kinematics, robot_model, bool(selection.diagnosis.findings))
        start, G_all = _link_model(start, robot, G_all)
        G = G_all[final_used]
    selection = _consistency(selection, start, G_all[used], candidates, board, setup)
    # the pose-level covariance is not the result's when the corners refine it
    warnings = [w for w in start.warnings if not (method == "auto" and FEW_POSES_WARNING in w)]
    report("refinement", _refinement_detail(method, robot_noise, len(final_used)))
    if method == "auto":
        solved = _refine(
            (G, T, corners, camera, start, setup),
            (board, ordered, final_used),
            model=(robot_noise, refine_intrinsics, scale, source, loss),
            force=force,
        )
        if q_all is not None and kinematics is not None:
            start, solved = _link_share(start, solved, kinematics, q_all[final_used])
    else:
        solved = _closed_form(G, T, camera, setup, method, frames, calibrate_options)
    X, Y, final, fit = solved.X, solved.Y, solved.camera, solved.fit
    warnings.extend(solved.warnings)
    s_board = fit.scale if fit is not None else 1.0
    err, per_image = chain_reprojection(
        G, scaled(corners, s_board), final.K, final.dist, X, Y, setup=setup, model=final.model
    )
    choices = _choices(used, candidates, chosen, selection)
    chain_rms = dict(zip(final_used, per_image, strict=True))
    model = (final, X, Y, setup, board, s_board)
    records = _records(detections, G_all, reasons, choices, ordered, chain_rms, model)
    _warn_not_used(warnings, records, n)
    refined = solved.refine_intrinsics
    return ImageCalibration(
        calibration=_calibration(start, solved, G, setup, frames, warnings),
        camera=CameraRecord(final, camera, "given" if source == "given" else "calibrated", refined),
        board=board.spec,
        images=tuple(records),
        reprojection_rms_px=float(np.sqrt(np.mean(np.sum(err * err, axis=1)))),
        selection=SelectionSummary.of(selection.congruence_deg, selection.distance_m),
        corner_refinement=corner_refinement(
            fit,
            robot_noise,
            loss,
            refined,
            dict(solved.choice.held_out_rms_px) if solved.choice is not None else {},
        ),
        corner_fit=corner_fit(fit, loss, (G, corners, setup)),
        fit=fit,
        adequacy=solved.adequacy,
        model_choice=solved.choice,
        intrinsics_share=solved.intrinsics_share,
    )


def _joint_readings(
    joints: npt.ArrayLike | None,
    kinematics: Chain | None,
    robot_model: str,
    G: Array,
    method: str,
) -> Array | None:
    """The joint readings (n, dof) validated at the door as :func:`handeye.calibrate` does
    (:func:`~handeye.robot_model.check_kinematics`: with the chain, one finite row per robot
    pose, its forward kinematics at the robot pose), or None without joints."""
    check_robot_model(robot_model)
    if joints is None and kinematics is None:
        return None
    if method != "auto":
        raise InputError(
            f"joints= (the robot's link model) needs method='auto'; not method={method!r} "
            "(a closed form takes the robot poses as reported)"
        )
    try:
        return check_kinematics(joints, kinematics, G)
    except InputError as error:
        message = str(error) if str(error).startswith("joints") else f"joints: {error}"
        raise InputError(
            f"{message} (robot pose k, and its joint readings k, pair with image k)"
        ) from error


def _link_model(
    start: Calibration,
    robot: tuple[Array, list[int], Chain, str, bool],
    G_all: Array,
) -> tuple[Calibration, Array]:
    """Stage 1 of the robot's link model: the pose-based start with the robot's error model
    chosen from the joint readings of the images kept
    (:func:`~handeye.robot_model.with_robot_model`, by held-out prediction of their camera
    poses), and every robot pose (n, 4, 4) the refinement then takes: as reported when the poses
    are chosen (the result is then the one without joints, plus the record), else the corrected
    flange poses ``chain.forward(q, E)`` at the link errors ``E`` of the chosen fit (held there
    in the corner refinement: their share of the interval is added after it, by
    :func:`_link_share`). ``robot``: the
    readings of every image, the images kept, the chain, the mode and whether the selection
    fixed the robot poses' conventions (then the readings no longer give them: not used)."""
    q_all, kept, chain, mode, fixed = robot
    if fixed:
        return start.with_warnings(
            "the robot's link model is not used: the selection fixed the robot poses' "
            "conventions, so the joint readings no longer give them"
        ), G_all
    linked = with_robot_model(start, q_all[kept], chain, mode)
    record = linked.robot_model
    if record is None or record.errors is None:
        return linked, G_all
    return linked, chain.forward(q_all, record.errors)


def _link_share(
    start: Calibration, solved: _Solved, chain: Chain, joints: Array
) -> tuple[Calibration, _Solved]:
    """Stage 2 of the robot's link model: the refinement on the corners held the link errors
    at the pose-level estimate (or at the nominal links, the poses as reported chosen), so its
    interval gets their share (:func:`~handeye.robot_model.with_corner_link_share`); nothing
    changes with ``robot_model="poses"`` asked (the result without joints) or without a
    record of the link errors' covariance. ``joints``: the readings of the images refined on."""
    record = start.robot_model
    if (
        record is None
        or record.mode == "poses"
        or record.errors_covariance is None
        or solved.fit is None
        or solved.uncertainty is None
        or solved.covariance_X is None
        or solved.covariance_Y is None
    ):
        return start, solved
    spread, before = _floored(solved.uncertainty), solved.uncertainty.joint
    record, uncertainty, share = with_corner_link_share(record, solved.fit, spread, chain, joints)
    assert before is not None and spread.joint is not None
    extra = spread.joint - before + share  # the floored jackknife's excess, and the share
    solved = solved._replace(
        covariance_X=solved.covariance_X + extra[0:6, 0:6],
        covariance_Y=solved.covariance_Y + extra[6:12, 6:12],
        uncertainty=uncertainty,
    )
    return replace(start, robot_model=record), solved


def _floored(uncertainty: Uncertainty) -> Uncertainty:
    """With the joint readings (the link model chosen or weighed), the interval over the images
    is the jackknife floored at the linearised covariance whatever the adequacy test says, as
    the link model's own over the poses (:data:`handeye.robot_model.FLOORED`): its prior
    describes the arm's errors only roughly, and the images' scatter shows what it misses (the
    corner model's test, at 12 images, does not see a scatter 1.5 times the predicted one)."""
    if uncertainty.kind != "linearised":
        return uncertainty
    note = (
        "the reported 1-sigma is the jackknife over the images floored at the linearised "
        f"covariance: {FLOORED}"
    )
    return replace(
        uncertainty,
        kind="jackknife",
        note=f"{uncertainty.note}; {note}" if uncertainty.note else note,
    )


def _calibration(
    start: Calibration,
    solved: _Solved,
    G: Array,
    setup: str,
    frames: Frames | None,
    warnings: list[str],
) -> Calibration:
    """The pose-level part of the result: the start's records with X, Y, the camera poses,
    their residuals, the covariances, the uncertainty and the scale of the refinement (or of
    the closed form)."""
    X, Y, T = solved.X, solved.Y, solved.T
    return replace(
        start,
        X=X,
        Y=Y,
        setup=check_setup(setup),
        method=solved.method,
        frames=frames or Frames(),
        residuals=pose_residuals(G, T, X, Y, setup),
        inliers=np.ones(len(G), dtype=bool),
        warnings=tuple(warnings),
        covariance_X=solved.covariance_X,
        covariance_Y=solved.covariance_Y,
        T_base_gripper=G,
        T_cam_target=T,
        uncertainty=solved.uncertainty,
        scale=solved.scale,
    )


def _silent(stage: str, detail: str) -> None:
    """The progress callback that reports nothing."""


def _refinement_detail(method: str, robot_noise: tuple[float, float] | str, n: int) -> str:
    if method != "auto":
        return f"none: the closed form {method} on {n} images"
    return f"on the corners of {n} images through the robot chain"


class _Solved(NamedTuple):
    """X, Y and what goes with them, from the refinement or a closed form."""

    X: Array
    Y: Array
    T: Array
    camera: Intrinsics
    fit: ReprojectionFit | None
    covariance_X: Array | None
    covariance_Y: Array | None
    method: str
    warnings: list[str]
    refine_intrinsics: bool = False
    adequacy: CornerAdequacy | None = None
    uncertainty: Uncertainty | None = None
    choice: ModelChoice | None = None
    scale: ScaleEstimate | None = None
    intrinsics_share: IntrinsicsShare | None = None


def _select(
    G: Array,
    candidates: list[list[PoseCandidate]],
    board: Board,
    setup: str,
    options: dict[str, Any],
) -> Selection:
    """Step 4: each used image's candidate chosen by the robot, on its validated robot poses
    ``G`` (:func:`~handeye.vision.selection.choose_candidates`, with the options
    ``fix_conventions`` and ``seed`` of the start)."""
    fix_conventions = bool(options.get("fix_conventions", False))
    seed = int(options.get("seed", 0))
    return choose_candidates(
        G, candidates, board, setup=setup, fix_conventions=fix_conventions, seed=seed
    )


def _left_out(selection: Selection, board: Board, used: list[int]) -> dict[int, str]:
    """Step 5: the images that no candidate explains (why, by image index): their chosen pose
    is more than ``GROSS_FACTOR`` times the median distance from the chain's prediction and
    more than ``GROSS_FRACTION`` of the board's size (the RMS distance of its corners from their
    centre) away; none when fewer than 3 images would be left."""
    spread = board.object_points - board.object_points.mean(axis=0)
    size = float(np.sqrt(np.mean(np.sum(spread * spread, axis=1))))
    typical = float(np.median(selection.distance_m))
    gross = selection.distance_m > max(GROSS_FACTOR * typical, GROSS_FRACTION * size)
    if np.sum(~gross) < 3:
        return {}
    return {
        used[k]: (
            "inconsistent with the robot motion: its board pose is "
            f"{1e3 * selection.distance_m[k]:.1f} mm from the chain's prediction "
            f"(median {1e3 * typical:.1f} mm)"
        )
        for k in np.flatnonzero(gross)
    }


def _views(
    detections: list[Detection],
    board: Board,
    used: list[int],
    chosen: list[PoseCandidate],
    kept: list[int],
) -> tuple[dict[int, Detection], Corners, Array]:
    """The detections of the used images in their chosen corner ordering (by image index), the
    corners of the images ``kept`` and their chosen poses ``T_cam_target`` (k, 4, 4)."""
    by_image = dict(zip(used, chosen, strict=True))
    ordered = {
        i: reorder_corners(detections[i], board, c.rotation_deg) for i, c in by_image.items()
    }
    corners = Corners.from_views(
        [board.object_points[ordered[i].ids] for i in kept], [ordered[i].image_points for i in kept]
    )
    return ordered, corners, np.stack([by_image[i].T_cam_target for i in kept])


def _start_options(
    *,
    noise: NoiseModel | None = None,
    strict: bool = False,
    seed: int = 0,
    fix_conventions: bool = False,
    pairing: str = "all",
) -> tuple[NoiseModel | None, bool, int]:
    """The options of :func:`handeye.calibrate` the start takes (``fix_conventions`` was the
    selection's, ``pairing`` is the closed forms'); another name is a TypeError."""
    return noise.checked() if noise is not None else None, strict, seed


def _start(
    G: Array,
    T: Array,
    setup: str,
    frames: Frames | None,
    selection: Selection,
    options: dict[str, Any],
) -> Calibration:
    """Step 6: the pose-based start, the ``auto`` pipeline
    (:func:`handeye.calibration.calibrate_auto`) once, on the robot poses ``G`` (convention
    fixes applied) and chosen poses ``T`` (k, 4, 4) of the images kept; its result carries the
    convention doctor's diagnosis of the selection (its ``doctor`` record, the fixes' notes and
    the doctor's warnings), as :func:`handeye.calibrate` would."""
    noise, strict, seed = _start_options(**options)
    return calibrate_auto(
        Poses(G, T, check_setup(setup)),
        frames=frames or Frames(),
        noise=noise,
        loss="none",
        strict=strict,
        seed=seed,
        doctor=selection.diagnosis,
        notes=[*selection.notes, *selection.diagnosis.warnings],
    )


def _consistency(
    selection: Selection,
    start: Calibration,
    G: Array,
    candidates: list[list[PoseCandidate]],
    board: Board,
    setup: str,
) -> Selection:
    """The selection with ``distance_m`` (the records' ``consistency_mm``) measured from the
    pose-based start's chain prediction ``P_i`` from the robot poses ``G`` (n, 4, 4) of the used
    images (a prediction for an image left out), rather than from the selection's closed form:
    :func:`~handeye.vision.selection.candidate_distances` of each chosen pose from ``P_i``."""
    P = predicted_camera_poses(G, start.X, start.Y, setup)
    return replace(selection, distance_m=candidate_distances(selection.poses(candidates), P, board))


def _refine(
    data: tuple[Array, Array, Corners, Intrinsics, Calibration, str],
    views: tuple[Board, dict[int, Detection], list[int]],
    *,
    model: tuple[tuple[float, float] | str, bool | None, str, str, Loss],
    force: bool,
) -> _Solved:
    """Step 7: the corner model chosen by held-out images and X, Y (with the intrinsics and
    the board scale it frees) refined on the corners through the robot chain from the start
    (:func:`~handeye.vision.models.choose_model`); with the intrinsics refined, the camera poses
    re-solved under them (so the pose residuals are those of the camera in the result), and
    their translations times the board scale; the model's adequacy, the uncertainty (linearised
    while adequate, else the jackknife over images) and the failed-fit check."""
    G, T, corners, camera, start, setup = data
    robot_noise, refine_intrinsics, scale, source, loss = model
    cands = candidates(robot_noise, refine_intrinsics, scale, source)
    fit, held, chosen, choice = choose_model(
        cands,
        robot_noise,
        (G, corners, camera.K, camera.dist, start.X, start.Y, setup, loss, camera.model),
        pnp_sigma_px(T, corners, camera.K, camera.dist, camera.model),
    )
    final = camera
    if chosen.refine_intrinsics:  # the calibration's figures belong to the camera before
        final = replace(
            camera, K=fit.K, dist=fit.dist, rms=None, per_image_rms=None, std=None, covariance=None
        )
        board, ordered, kept = views
        T = np.stack(
            [
                refine_pose(
                    board.object_points[ordered[i].ids],
                    ordered[i].image_points,
                    final.K,
                    final.dist,
                    T[k],
                    final.model,
                )
                for k, i in enumerate(kept)
            ]
        )
    adequacy = corner_adequacy(fit, T, corners, final.K, final.dist)
    rechosen = len(choice.rechosen) if choice is not None else 0
    uncertainty, covariance = image_uncertainty(fit, held, adequacy, rechosen)
    warnings = _model_warnings(fit, adequacy, uncertainty, force)
    share_record, share = intrinsics_share(fit, camera, source)
    if share is not None:  # the held intrinsics' own uncertainty, on either kind
        covariance = covariance + share
        uncertainty = with_intrinsics_share(uncertainty, share)
    covariance_X, covariance_Y = _covariances(covariance, start)
    if fit.scale != 1.0:
        T = T.copy()
        T[:, :3, 3] *= fit.scale
    return _Solved(
        fit.X,
        fit.Y,
        T,
        final,
        fit,
        covariance_X,
        covariance_Y,
        "auto",
        warnings,
        chosen.refine_intrinsics,
        adequacy,
        uncertainty,
        choice,
        _scale_record(fit, scale, choice, covariance),
        share_record,
    )


def _scale_record(
    fit: ReprojectionFit, scale: str, choice: ModelChoice | None, covariance: Array
) -> ScaleEstimate | None:
    """The board scale of the result (None with ``scale="fixed"``), its 1-sigma from the
    covariance the result reports (the last global parameter)."""
    if scale == "fixed":
        return None
    if fit.scale_estimated:
        reason = (
            "scale='estimate'"
            if scale == "estimate"
            else "it predicts the held-out images better (model_selection)"
        )
        std = float(np.sqrt(max(covariance[-1, -1], 0.0)))
        return ScaleEstimate(fit.scale, std, "estimated", reason)
    reason = "held at 1: estimating it does not predict the held-out images better"
    if choice is None:
        reason = "held at 1: too few images to choose the model by held-out images"
    return ScaleEstimate(1.0, None, "fixed", reason)


def _model_warnings(
    fit: ReprojectionFit, adequacy: CornerAdequacy, uncertainty: Uncertainty, force: bool
) -> list[str]:
    """The refinement's warnings: not converged, the model does not fit (naming the figure),
    the uncertainty moved to the jackknife; a failed fit raises unless ``force``."""
    warnings = []
    if not fit.converged:
        warnings.append(f"the refinement on the corners did not converge: {fit.message}")
    reasons = _failure(adequacy)
    if reasons:
        if not force:
            raise CalibrationFailedError(
                failed_fit_message(reasons),
                reasons=reasons,
                figures={"chain_rms_px": adequacy.chain_rms_px, "pnp_rms_px": adequacy.pnp_rms_px},
            )
        warnings.append(
            "the fit failed (forced): " + "; ".join(reasons) + ". Do not use this result."
        )
    elif not adequacy.adequate:
        warnings.append(
            f"the corner model does not fit: the corners through the robot chain scatter "
            f"{adequacy.chain_sigma_px:.3g} px (1 sigma) where the model predicts "
            f"{adequacy.predicted_sigma_px:.3g} px from their PnP fit (ratio {adequacy.ratio:.1f}, "
            f"bound {adequacy.bound:g}): the robot or the camera has an error the model lacks"
        )
    if uncertainty.kind == "jackknife" and uncertainty.note:
        warnings.append(uncertainty.note)
    return warnings


def _failure(adequacy: CornerAdequacy) -> list[str]:
    """Why the fit failed (none when it did not): the corners through the chain beyond
    :data:`~handeye.vision.models.FAILED_RATIO` times what the model predicts and beyond
    :data:`~handeye.vision.models.FAILED_PX` pixels RMS."""
    if adequacy.ratio <= FAILED_RATIO or adequacy.chain_rms_px <= FAILED_PX:
        return []
    return [
        f"the corners through the robot chain are {adequacy.chain_rms_px:.3g} px RMS, "
        f"{adequacy.ratio:.0f} times what their own PnP poses leave ({adequacy.pnp_rms_px:.3g} px "
        f"RMS; the bound is {FAILED_RATIO:g} times): no robot or camera error explains it "
        "(images paired with the wrong robot poses, or robot poses of another frame?)"
    ]


def _closed_form(
    G: Array,
    T: Array,
    camera: Intrinsics,
    setup: str,
    method: str,
    frames: Frames | None,
    options: dict[str, Any],
) -> _Solved:
    """Step 7 for a closed-form ``method``: that solver on the chosen poses, no refinement."""
    pairing = cast(Pairing, options.get("pairing", "all"))  # checked where motions are paired
    poses = Poses(G, T, check_setup(setup))
    closed = calibrate_poses(poses, method=method, frames=frames, pairing=pairing)
    return _Solved(closed.X, closed.Y, T, camera, None, None, None, closed.method, [])


def _robot_fixed(G: Array, selection: Selection) -> Array:
    """Every robot pose (n, 4, 4) with the robot-side fixes the selection applied to the used
    ones (``fix_conventions``; the selection refused any fix of the camera side)."""
    if not selection.diagnosis.findings:
        return G
    identity = np.broadcast_to(np.eye(4), G.shape).copy()
    return apply_fixes(G, identity, selection.diagnosis)[0]


def _choices(
    used: list[int],
    candidates: list[list[PoseCandidate]],
    chosen: list[PoseCandidate],
    selection: Selection,
) -> dict[int, tuple[int, int, PoseCandidate, float]]:
    """Per used image: its number of candidates, of eligible ones, the chosen one and its
    distance from the chain's prediction (metres)."""
    return {
        i: (len(cands), int(e), c, float(d))
        for i, cands, e, c, d in zip(
            used, candidates, selection.eligible, chosen, selection.distance_m, strict=True
        )
    }


def _warn_not_used(warnings: list[str], records: list[ImageRecord], n: int) -> None:
    """The first warning: the images not used (up to five named, with why)."""
    not_used = [r for r in records if not r.used]
    if not_used:
        names = ", ".join(f"{r.name} ({r.reason})" for r in not_used[:5])
        more = f" and {len(not_used) - 5} more" if len(not_used) > 5 else ""
        warnings.insert(0, f"{len(not_used)} of {n} images not used: {names}{more}")


def _subset(corners: Corners, images: NDArray[np.int64]) -> Corners:
    """The corners of ``images`` (indices into the views), renumbered ``0 .. len(images)-1``."""
    where = np.full(int(corners.image.max()) + 1, -1)
    where[images] = np.arange(len(images))
    keep = where[corners.image] >= 0
    return Corners(
        where[corners.image[keep]], corners.object_points[keep], corners.image_points[keep]
    )


def held_out_rms(
    T_base_gripper: Array,
    corners: Corners,
    K: Array,
    dist: Array,
    X0: Array,
    Y0: Array,
    *,
    setup: str,
    robot_noise: tuple[float, float] | str,
    refine_intrinsics: bool,
    loss: Loss = "none",
    folds: int = 5,
    model: str = "plumb_bob",
) -> float:
    r"""Corner RMS (pixels) of images predicted through the chain by a refinement without them:
    the views are dealt into ``folds`` folds (view i into fold ``i % folds``); each fold's corners
    are projected with the MEASURED robot poses and the X, Y (and intrinsics) refined on the
    other folds (:func:`~handeye.estimation.reprojection.refine_reprojection` from ``X0``,
    ``Y0``), and the errors of all folds pooled."""
    n = len(T_base_gripper)
    fold = np.arange(n) % folds
    squared, count = 0.0, 0
    for f in range(folds):
        train, test = np.flatnonzero(fold != f), np.flatnonzero(fold == f)
        fit = refine_reprojection(
            T_base_gripper[train],
            _subset(corners, train),
            K,
            dist,
            X0,
            Y0,
            setup=setup,
            robot_noise=robot_noise,
            refine_intrinsics=refine_intrinsics,
            loss=loss,
            model=model,
        )
        held_out = _subset(corners, test)
        err, _ = chain_reprojection(
            T_base_gripper[test],
            held_out,
            fit.K,
            fit.dist,
            fit.X,
            fit.Y,
            setup=setup,
            model=fit.model,
        )
        squared += float(np.sum(err * err))
        count += len(err)
    return math.sqrt(squared / count)


def _covariances(covariance: Array, start: Calibration) -> tuple[Array, Array]:
    """The refinement's covariance of X and Y (of the global parameters ``covariance``), NaN
    where the start found the motions do not determine a part (a degenerate motion: the corners
    do not determine it either)."""
    cov = covariance[:12, :12].copy()
    for offset, reference in ((0, start.covariance_X), (6, start.covariance_Y)):
        if reference is not None:
            bad = offset + np.flatnonzero(np.isnan(np.diag(reference)))
            cov[bad, :] = np.nan
            cov[:, bad] = np.nan
    return cov[0:6, 0:6], cov[6:12, 6:12]


def _records(
    detections: list[Detection],
    G: Array,
    reasons: dict[int, str],
    choice: dict[int, tuple[int, int, PoseCandidate, float]],
    ordered: dict[int, Detection],
    chain_rms: dict[int, float],
    model: tuple[Intrinsics, Array, Array, str, Board, float],
) -> list[ImageRecord]:
    """One record per image (``model``: the camera, X, Y, the setup, the board and its scale)."""
    camera, X, Y, setup, board, s_board = model
    records = []
    for i, det in enumerate(detections):
        record = ImageRecord(
            name=det.name,
            path=det.path,
            T_base_gripper=G[i],
            used=i not in reasons,
            reason=reasons.get(i, ""),
            corners=len(det.ids) if det.found else 0,
            ids=det.ids,
            image_points=det.image_points,
        )
        if i in choice:
            count, eligible, c, distance = choice[i]
            view = ordered[i]
            rms = chain_rms.get(i)
            if rms is None:  # left out: its corners predicted through the chain
                one = Corners.from_views(
                    [s_board * board.object_points[view.ids]], [view.image_points]
                )
                one_rms = chain_reprojection(
                    G[i : i + 1], one, camera.K, camera.dist, X, Y, setup=setup, model=camera.model
                )[1]
                rms = float(one_rms[0])
            record = replace(
                record,
                ordering_deg=int(c.rotation_deg),
                ippe_solution=int(c.solution),
                candidates=count,
                eligible=eligible,
                pnp_rms_px=float(c.rms_px),
                chain_rms_px=float(rms),
                consistency_mm=1e3 * distance,
                T_cam_target=c.T_cam_target,
                ids=view.ids,
                image_points=view.image_points,
            )
        records.append(record)
    return records
