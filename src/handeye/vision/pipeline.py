r"""Hand-eye calibration from images of a calibration board: the whole pipeline.

:func:`calibrate_from_images` goes from robot poses and images to a calibration:

1. **Detection** of the board's corners in every image, in parallel and cached
   (:func:`handeye.vision.detect_board`). Image k pairs with robot pose k (images in natural
   order of their names); an image without a usable board is reported and its robot pose dropped.
2. **Intrinsics**: given, or calibrated from the same images
   (:func:`handeye.vision.calibrate_intrinsics`).
3. **Pose candidates** per image: both IPPE solutions and, for a symmetric chessboard, every
   corner ordering (:func:`handeye.vision.pose_candidates`).
4. **The candidate consistent with the robot motion** per image
   (:func:`handeye.vision.selection.select_candidates`: screw congruence, then the chain's
   prediction), which also gives the pose-based start: :func:`handeye.calibrate` (``auto``) on the
   chosen poses. Images whose every candidate is far from the chain's prediction (a wrong robot
   pose, a misdetection) are reported and left out.
5. **Refinement on the corners** through the robot chain
   (:func:`handeye.estimation.reprojection.refine_reprojection`): X, Y and, when the intrinsics
   were calibrated from these images, the intrinsics, from every corner of every used image, the
   robot held fixed by default. This is the joint least squares of X, Y (and K, dist) on the
   corners, the smallest corner error reachable through the measured chain.

The figure of merit is the corner RMS through the robot chain (``reprojection_px``): the corners
projected with ``T_cam_target`` predicted from the MEASURED robot poses, X, Y and the intrinsics
(:func:`handeye.estimation.reprojection.chain_reprojection`).

The result, :class:`ImageCalibration`, is a :class:`~handeye.result.Calibration` whose
``to_dict()`` adds the keys of DESIGN.md:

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
from collections.abc import Iterator, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.calibration import FEW_POSES_WARNING
from handeye.diagnostics.quality import pose_residuals
from handeye.errors import InputError
from handeye.estimation.reprojection import (
    Corners,
    ReprojectionFit,
    chain_reprojection,
    refine_reprojection,
)
from handeye.poses import check_setup
from handeye.result import Calibration, Frames
from handeye.validation import check_transforms
from handeye.vision.boards import AutoChessboard, Board, parse_board
from handeye.vision.detection import Detection, detect_board, list_images, resolve_board
from handeye.vision.intrinsics import Intrinsics, calibrate_intrinsics, read_intrinsics
from handeye.vision.pnp import PoseCandidate, pose_candidates, refine_pose, reorder_corners
from handeye.vision.result import (
    CameraRecord,
    ImageCalibration,
    ImageRecord,
    SelectionSummary,
    corner_fit,
    corner_refinement,
)
from handeye.vision.selection import select_candidates

__all__ = [
    "ImageCalibration",
    "ImageRecord",
    "calibrate_from_images",
    "held_out_rms",
    "iter_detections",
]

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]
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
) -> Iterator[Detection]:
    """:func:`~handeye.vision.detect_board`, one image after the other in order, detected in
    chunks of ``chunk`` images (default: twice the workers) so that a caller can show progress.
    ``chessboard:auto`` is resolved once, from all the images, first."""
    paths = list_images(images)
    resolved = resolve_board(paths, board, workers=workers)
    size = chunk or 2 * (workers or _cpu_count())
    for start in range(0, len(paths), size):
        yield from detect_board(
            paths[start : start + size], resolved, workers=workers, cache_dir=cache_dir
        )


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _detections(
    images: ImagesLike,
    board: Board | str,
    workers: int | None,
    cache_dir: str | os.PathLike[str] | None,
) -> tuple[list[Detection], Board, str]:
    """The detections, the resolved board, and a description of where the images are."""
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
        return detections, board, "the given detections"
    where = os.fspath(images) if isinstance(images, (str, os.PathLike)) else "the list"
    paths = list_images(images)  # type: ignore[arg-type]
    detections = detect_board(paths, board, workers=workers, cache_dir=cache_dir)
    resolved = parse_board(detections[0].board) if detections else parse_board(board)
    return detections, resolved, where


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
    return (
        f"board {board.spec} not found in any of the {len(detections)} images ({where}) "
        f"({summary}); check the board SPEC (inner corners for a chessboard)"
    )


def calibrate_from_images(
    T_base_gripper: npt.ArrayLike,
    images: ImagesLike,
    board: Board | str,
    *,
    intrinsics: Intrinsics | str | os.PathLike[str] | None = None,
    setup: str = "eye-in-hand",
    refine_intrinsics: bool | None = None,
    robot_noise: tuple[float, float] | str = "fixed",
    loss: str = "none",
    method: str = "auto",
    cache_dir: str | os.PathLike[str] | None = None,
    workers: int | None = None,
    frames: Frames | None = None,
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
        The board (or its SPEC, DESIGN.md).
    intrinsics:
        The camera (an :class:`~handeye.vision.Intrinsics` or a file for
        :func:`~handeye.vision.read_intrinsics`); None to calibrate it from the same images.
    setup:
        ``"eye-in-hand"`` or ``"eye-to-hand"``.
    refine_intrinsics:
        Estimate the intrinsics jointly with X and Y in the refinement; None (default): when
        they were calibrated from these images.
    robot_noise, loss:
        Of the refinement (:func:`~handeye.estimation.reprojection.refine_reprojection`): hold the
        robot ``"fixed"`` (default: on real arms its error is mostly systematic, and this predicts
        new views best), ``"estimated"``, ``(rotation rad, translation m)``, or ``"auto"``: the
        robot model (and, with ``refine_intrinsics=None`` and intrinsics from these images,
        whether to refine them) of the lowest :func:`held_out_rms` over ``CV_FOLDS`` folds (with
        at least 6 images; else ``"fixed"``); robust loss ``"none"``, ``"huber"`` or
        ``"cauchy"`` on the corners.
    method:
        ``"auto"`` (the pipeline above) or a closed-form name: that solver on the chosen PnP
        poses with no refinement, for comparison with peers.
    cache_dir:
        Directory of the detection cache; None for none.
    workers:
        Detection threads (default one per CPU).
    frames:
        Frame names of the result.
    calibrate_options:
        Passed to :func:`handeye.calibrate` for the pose-based start: ``noise``, ``strict``,
        ``fix_conventions`` (robot-side fixes are then used throughout), ``seed``, ``pairing``.

    Returns
    -------
    ImageCalibration

    Raises
    ------
    InputError
        For unequal numbers of images and robot poses, no images, a board found in no image or
        in fewer than 3, bad robot poses or intrinsics.
    """
    import handeye

    G_all = check_transforms(T_base_gripper, "T_base_gripper")
    if method != "auto":
        handeye.solvers.get(method)  # an unknown name fails before any work
    if isinstance(images, (str, os.PathLike)) or not any(isinstance(d, Detection) for d in images):
        paths = list_images(images)  # type: ignore[arg-type]
        if len(paths) != len(G_all):
            raise InputError(
                f"{len(paths)} images but {len(G_all)} robot poses; image k pairs with robot "
                "pose k (images in natural order of their names), so the counts must be equal"
            )
        images = paths
    detections, board, where = _detections(images, board, workers, cache_dir)
    n = len(detections)
    if n != len(G_all):
        raise InputError(f"{n} detections but {len(G_all)} robot poses; the counts must be equal")
    found = [i for i, d in enumerate(detections) if d.found]
    if not found:
        raise InputError(_not_found_message(board, detections, where))
    reasons: dict[int, str] = {i: d.reason for i, d in enumerate(detections) if not d.found}
    camera, source, other_size = _intrinsics(intrinsics, detections, found, board)
    reasons.update(other_size)
    used = [i for i in found if i not in reasons]
    if len(used) < 3:
        summary = ", ".join(f"{k} {r}" for r, k in Counter(reasons.values()).most_common())
        raise InputError(
            f"only {len(used)} of the {n} images ({where}) can be used, at least 3 are needed "
            f"({summary})"
        )
    candidates = pose_candidates([detections[i] for i in used], board, camera)
    start_options = {**calibrate_options, "frames": frames}
    selection = select_candidates(
        G_all[used], candidates, board, setup=setup, method="auto", **start_options
    )
    chosen = [c[k] for c, k in zip(candidates, selection.chosen, strict=True)]
    G_all = _robot_fixed(G_all, used, selection, candidates, setup)
    # images that no candidate explains: far from the chain's prediction
    spread = board.object_points - board.object_points.mean(axis=0)
    size = float(np.sqrt(np.mean(np.sum(spread * spread, axis=1))))
    typical = float(np.median(selection.distance_m))
    gross = selection.distance_m > max(GROSS_FACTOR * typical, GROSS_FRACTION * size)
    if np.sum(~gross) >= 3:
        for k in np.flatnonzero(gross):
            reasons[used[k]] = (
                "inconsistent with the robot motion: its board pose is "
                f"{1e3 * selection.distance_m[k]:.1f} mm from the chain's prediction "
                f"(median {1e3 * typical:.1f} mm)"
            )
    keep = [k for k in range(len(used)) if used[k] not in reasons]
    final_used = [used[k] for k in keep]
    ordered = {
        i: reorder_corners(detections[i], board, c.rotation_deg)
        for i, c in zip(used, chosen, strict=True)
    }
    corners = Corners.from_views(
        [board.object_points[ordered[i].ids] for i in final_used],
        [ordered[i].image_points for i in final_used],
    )
    G = G_all[final_used]
    T = np.stack([chosen[k].T_cam_target for k in keep])
    start = selection.calibration
    if len(keep) < len(used):  # the start again, without the images left out
        options = {**start_options, "fix_conventions": False}
        start = handeye.calibrate(G, T, setup=setup, method="auto", **options)
    # the pose-level covariance is not the result's when the corners refine it
    warnings = [w for w in start.warnings if not (method == "auto" and FEW_POSES_WARNING in w)]
    selection_table: dict[str, float] = {}
    if robot_noise == "auto" and method == "auto":
        robot_noise, refine_intrinsics, selection_table = _choose_model(
            G, corners, camera, start, setup, loss, refine_intrinsics, source
        )
    if refine_intrinsics is None:
        refine_intrinsics = source == "calibrated"
    fit: ReprojectionFit | None = None
    covariance_X = covariance_Y = None
    if method == "auto":
        fit = refine_reprojection(
            G,
            corners,
            camera.K,
            camera.dist,
            start.X,
            start.Y,
            setup=setup,
            robot_noise=robot_noise,
            refine_intrinsics=refine_intrinsics,
            loss=loss,
        )
        X, Y = fit.X, fit.Y
        final = camera
        if refine_intrinsics:  # the calibration's figures belong to the camera before
            final = replace(camera, K=fit.K, dist=fit.dist, rms=None, per_image_rms=None, std=None)
            # the camera poses (and the pose residuals) under the intrinsics in the result
            T = np.stack(
                [
                    refine_pose(
                        board.object_points[ordered[i].ids],
                        ordered[i].image_points,
                        final.K,
                        final.dist,
                        T[k],
                    )
                    for k, i in enumerate(final_used)
                ]
            )
        covariance_X, covariance_Y = _covariances(fit, start)
        if not fit.converged:
            warnings.append(f"the refinement on the corners did not converge: {fit.message}")
    else:
        pairing = calibrate_options.get("pairing", "all")
        closed = handeye.calibrate(G, T, setup=setup, method=method, frames=frames, pairing=pairing)
        X, Y, final, refine_intrinsics = closed.X, closed.Y, camera, False
        method = closed.method
    err, per_image = chain_reprojection(G, corners, final.K, final.dist, X, Y, setup=setup)
    records = _records(
        detections,
        G_all,
        reasons,
        {
            i: (len(cands), int(e), c, float(d))
            for i, cands, e, c, d in zip(
                used, candidates, selection.eligible, chosen, selection.distance_m, strict=True
            )
        },
        ordered,
        dict(zip(final_used, per_image, strict=True)),
        (final, X, Y, setup, board),
    )
    not_used = [r for r in records if not r.used]
    if not_used:
        names = ", ".join(f"{r.name} ({r.reason})" for r in not_used[:5])
        more = f" and {len(not_used) - 5} more" if len(not_used) > 5 else ""
        warnings.insert(0, f"{len(not_used)} of {n} images not used: {names}{more}")
    return ImageCalibration(
        calibration=replace(
            start,
            X=X,
            Y=Y,
            setup=check_setup(setup),
            method=method,
            frames=frames or Frames(),
            residuals=pose_residuals(G, T, X, Y, setup),
            inliers=np.ones(len(G), dtype=bool),
            warnings=tuple(warnings),
            covariance_X=covariance_X,
            covariance_Y=covariance_Y,
            T_base_gripper=G,
            T_cam_target=T,
        ),
        camera=CameraRecord(
            final, camera, "given" if source == "given" else "calibrated", bool(refine_intrinsics)
        ),
        board=board.spec,
        images=tuple(records),
        reprojection_rms_px=float(np.sqrt(np.mean(np.sum(err * err, axis=1)))),
        selection=SelectionSummary.of(selection.congruence_deg, selection.distance_m),
        corner_refinement=corner_refinement(
            fit, robot_noise, loss, bool(refine_intrinsics), selection_table
        ),
        corner_fit=corner_fit(fit, loss, (G, corners, setup)),
        fit=fit,
    )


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
    loss: str = "none",
    folds: int = 5,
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
        )
        held_out = _subset(corners, test)
        err, _ = chain_reprojection(
            T_base_gripper[test], held_out, fit.K, fit.dist, fit.X, fit.Y, setup=setup
        )
        squared += float(np.sum(err * err))
        count += len(err)
    return math.sqrt(squared / count)


def _choose_model(
    G: Array,
    corners: Corners,
    camera: Intrinsics,
    start: Calibration,
    setup: str,
    loss: str,
    refine_intrinsics: bool | None,
    source: str,
) -> tuple[str, bool | None, dict[str, float]]:
    """``robot_noise="auto"``: the robot model (fixed or estimated) and, when not given and the
    intrinsics come from these images, whether to refine them: the choice of the lowest
    :func:`held_out_rms` over ``CV_FOLDS`` folds."""
    folds = min(CV_FOLDS, len(G) // 2)
    if folds < 3:
        return "fixed", refine_intrinsics, {}
    if refine_intrinsics is None and source == "calibrated":
        refine: tuple[bool, ...] = (True, False)
    else:
        refine = (bool(refine_intrinsics),)
    table = {}
    for robot in ("fixed", "estimated"):
        for r in refine:
            table[f"robot {robot}, intrinsics {'refined' if r else 'held'}"] = held_out_rms(
                G,
                corners,
                camera.K,
                camera.dist,
                start.X,
                start.Y,
                setup=setup,
                robot_noise=robot,
                refine_intrinsics=r,
                loss=loss,
                folds=folds,
            )
    best = min(table, key=lambda k: table[k])
    robot = "estimated" if "estimated" in best else "fixed"
    return robot, best.endswith("refined"), table


def _robot_fixed(
    G: Array,
    used: list[int],
    selection: Any,
    candidates: list[list[PoseCandidate]],
    setup: str,
) -> Array:
    """Every robot pose with the convention doctor's robot-side fixes, when the start applied
    them (``fix_conventions``); a fix of the camera side is an error: the camera poses come from
    the images and the board, so the setup or the robot's units must be wrong instead."""
    import handeye
    from handeye.diagnostics.doctor import apply_fixes

    start = selection.calibration
    fixed_G, fixed_T = start.T_base_gripper, start.T_cam_target
    if fixed_T is not None and not np.array_equal(fixed_T, selection.poses(candidates)):
        codes = [f["code"] for f in start.diagnostics.get("doctor", {}).get("findings", [])]
        raise InputError(
            f"the convention doctor's fix ({', '.join(codes)}) would change the camera poses, "
            "which come from the images and the board: check the setup (eye-in-hand or "
            "eye-to-hand) and the units of the robot poses"
        )
    if fixed_G is None or np.array_equal(fixed_G, G[used]):
        return G
    diagnosis = handeye.diagnose(G[used], selection.poses(candidates), setup=setup)
    return apply_fixes(G, np.broadcast_to(np.eye(4), G.shape).copy(), diagnosis)[0]


def _covariances(fit: ReprojectionFit, start: Calibration) -> tuple[Array, Array]:
    """The refinement's covariance of X and Y, NaN where the start found the motions do not
    determine a part (a degenerate motion: the corners do not determine it either)."""
    cov = fit.covariance[:12, :12].copy()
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
    model: tuple[Intrinsics, Array, Array, str, Board],
) -> list[ImageRecord]:
    """One record per image."""
    camera, X, Y, setup, board = model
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
                one = Corners.from_views([board.object_points[view.ids]], [view.image_points])
                one_rms = chain_reprojection(
                    G[i : i + 1], one, camera.K, camera.dist, X, Y, setup=setup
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
