"""Rendered image sets with ground truth: the X error of ours against OpenCV's pipeline.

For each board (a 9x6 chessboard of 15 mm squares, asymmetric, 150 x 105 mm printed; a ChArUco
board of 8x6 squares of 20 mm with 15 mm DICT_4X4_50 markers), each setup and each seed,
``handeye.sim.render_image_set`` renders ``--images`` views (1024x768, 60 degrees horizontal field
of view, barrel distortion k1 = -0.21; the board 0.3 to 0.6 m away, from a 40-degree cap of
stations) with the default ``ImageNoise`` (Gaussian blur 0.8 px, sensor noise 2 grey levels,
contrast 0.6-1.0, offset -10 to +25 grey levels, illumination fall-off up to 30% across the
image) and the robot noise of a good industrial arm (``--robot-deg``, ``--robot-mm`` per axis;
default 0.005 deg and 0.02 mm, white), so that the camera side (corner detection, PnP on a small
board) limits the accuracy of the pose-based methods.

On the same detections and the same intrinsics (``calibrate_intrinsics``: ``cv2.calibrateCamera``):

- OpenCV: ``cv2.solvePnP`` per image, every ``cv2.calibrateHandEye`` method and both
  ``cv2.calibrateRobotWorldHandEye`` methods (eye-to-hand: the camera poses inverted, so that the
  result is X = T_gripper_target, docs/opencv.md);
- ours: ``calibrate_from_images`` with its defaults (the corner model chosen by held-out images:
  robot fixed or estimated, intrinsics held or refined, board scale held or estimated), with the
  robot held fixed (the defaults before), with ``robot_noise="estimated"`` (the model of the
  simulation: white robot noise), and with the intrinsics held (robot model chosen).

Reported: median and 90th percentile over the sets of the X error against the truth (rotation in
degrees, translation in mm) per method, and the ratio of ours to the best OpenCV method (the one
with the lowest median, chosen separately for rotation and translation); the COVERAGE of each
variant of ours: the share of sets whose true X is inside the 95% interval of
``covariance_X`` per tangent axis (least and largest over the rotation and the translation
axes) and inside the 6-dof 95% ellipsoid (``real_arms.uncertainty``), target 90-97%, also with
the interval less the share of the intrinsics calibrated from the same images
(``intrinsics.share``: the interval before it was added), per configuration and pooled.

THE BOUND (corner model at the truth): per set, the Cramer-Rao bound of X for the data as
generated: the covariance the corner refinement reports (``refine_reprojection``, the model
``calibrate_from_images`` fits, here with the intrinsics refined, the robot's white noise at its
true levels, the board scale known) evaluated AT THE TRUTH (true X, Y, intrinsics, gripper poses,
the corners each image shows) with the corner noise measured on the set (detected corners
against their true projections, per coordinate). Its expected median errors: the median of the
rotation-vector norm and of the translation norm over Monte Carlo draws of a Gaussian with the
bound's 6x6 covariance of X (:func:`expected_errors`), per set; the rows show the median over
the sets (p90: the median of the sets' 90th percentiles); also with the intrinsics known. And
the bound's model fitted on the corners AS DETECTED, started at the truth (``ORACLE``): where
it lands on the bound the detections' errors are the white noise the bound assumes; where it
lands above, they are not (and no estimator of the corner model reaches the bound on them).

``--known-intrinsics`` gives every method the true camera instead (ours then holds it): a
diagnosis of what the intrinsics calibrated from 12 views cost. ``--variant NAME=JSON`` adds a
variant of ours (keywords of ``calibrate_from_images`` as a JSON object, e.g.
``'intrinsics refined={"refine_intrinsics": true}'``).

``--check-bound DRAWS`` checks the bound against the model's own estimates on data drawn from the
model at the truth (:func:`check_bound`); ``--subpix HALF_WINDOW`` refines the chessboard corners
by ``cv2.cornerSubPix`` for every method (a diagnosis of the detector's per-image error).

Run: ``python benchmarks/rendered_sets.py [--sets 20] [--images 12]`` (about 17 s a set on 2 cores;
``--bound-only``: the bound and the measured corner noise alone, no calibration).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections import Counter, defaultdict
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from handeye.estimation.reprojection import Corners, ReprojectionFit, refine_reprojection
from handeye.geometry import (
    rotation_distance,
    tangent_difference,
    transform_from,
    transform_inverse,
)
from handeye.sim import Noise
from handeye.sim.images import CAMERA, ImageNoise, RenderedSet, render_image_set
from handeye.sim.trajectories import add_noise
from handeye.vision import Detection, calibrate_intrinsics, detect_board, parse_board
from handeye.vision.pipeline import calibrate_from_images
from real_arms import INTRINSICS_LEFT_OUT, uncertainty, without_intrinsics_share
from real_data import opencv_poses  # the same folder: run as a script

BOARDS = ("chessboard:9x6:0.015", "charuco:8x6:0.02:0.015:DICT_4X4_50")
SETUPS = ("eye-in-hand", "eye-to-hand")
HAND_EYE = ("TSAI", "PARK", "HORAUD", "ANDREFF", "DANIILIDIS")
ROBOT_WORLD = ("SHAH", "LI")
VARIANTS: dict[str, dict[str, Any]] = {
    "ours": {},
    "ours, robot fixed (the old default)": {"robot_noise": "fixed", "scale": "fixed"},
    'ours, robot_noise="estimated"': {"robot_noise": "estimated", "scale": "fixed"},
}


BOUND = "the bound (corner model at the truth)"
BOUND_KNOWN = "the bound, intrinsics known"
BOUND_MODEL = "ours, the bound's model (robot noise given, intrinsics refined)"
#: The bound's model fitted on the corners as detected, started at the truth with the true
#: noise levels: what the model reaches on these corners (their errors not white: above the bound).
ORACLE = "the bound's model fitted on the detections from the truth"
#: Monte Carlo draws per set of the bound's Gaussian (the median to about 1%).
DRAWS = 20000


def true_corners(rs: RenderedSet, detections: list[Detection]) -> tuple[Corners, np.ndarray]:
    """The corners of the images where the board was found, at their TRUE projections (each
    detected corner matched to the nearest true one, so that a flipped ordering does not
    matter), and the detection errors (m, 2): detected less true, pixels (the corners as
    detected are ``image_points`` plus the errors)."""
    objects, pixels, errs = [], [], []
    board = parse_board(rs.board)
    for d, uv_true in zip(detections, rs.corners, strict=True):
        if not d.found:
            continue
        gap = d.image_points[:, None, :] - uv_true[None, :, :]
        nearest = np.argmin(np.sum(gap * gap, axis=2), axis=1)
        objects.append(board.object_points[nearest])
        pixels.append(uv_true[nearest])
        errs.append(d.image_points - uv_true[nearest])
    return Corners.from_views(objects, pixels), np.concatenate(errs)


def model_fit(
    rs: RenderedSet,
    G: np.ndarray,
    corners: Corners,
    pixel_sigma: float,
    noise: Noise,
    *,
    refine_intrinsics: bool = True,
    max_iterations: int = 50,
) -> ReprojectionFit:
    """The corner model of the bound (the robot's white noise at its true levels, the pixel
    noise ``pixel_sigma`` per coordinate, the intrinsics refined or held, the board scale known)
    fitted to the robot poses ``G`` and ``corners`` from the truth (X, Y, the intrinsics)."""
    robot = (float(np.radians(noise.robot_rotation_deg)), noise.robot_translation_mm / 1e3)
    return refine_reprojection(
        G,
        corners,
        rs.intrinsics.K,
        rs.intrinsics.dist,
        rs.X,
        rs.Y,
        setup=rs.setup,
        pixel_sigma=pixel_sigma,
        robot_noise=robot,
        refine_intrinsics=refine_intrinsics,
        max_iterations=max_iterations,
        model=rs.intrinsics.model,
    )


def bound_covariance(
    rs: RenderedSet,
    corners: Corners,
    found: np.ndarray,
    pixel_sigma: float,
    noise: Noise,
    *,
    refine_intrinsics: bool = True,
) -> np.ndarray:
    r"""The Cramer-Rao bound of the globals (X rotation, translation, Y rotation, translation,
    then the intrinsics when refined): the covariance ``S^{-1}`` the corner refinement reports
    (the reduced normal equations, the true gripper poses marginalised), evaluated at the truth
    without a step (``max_iterations=0``): ``corners`` at their true projections, the measured
    robot poses equal to the true ones (the robot residuals zero, their Jacobian at the truth),
    the noise levels given (``pixel_sigma`` per coordinate; the robot's white noise, which
    ``add_noise`` applies as ``R exp([w])``, ``t + v``: the model's robot residuals)."""
    G = rs.true_T_base_gripper[found]
    fit = model_fit(
        rs, G, corners, pixel_sigma, noise, refine_intrinsics=refine_intrinsics, max_iterations=0
    )
    return fit.covariance


def expected_errors(
    cov_X: np.ndarray, rng: np.random.Generator, draws: int = DRAWS
) -> tuple[float, float, float, float]:
    """Median and 90th percentile of the rotation error (deg, the rotation vector's norm) and of
    the translation error (mm) of X drawn from ``N(0, cov_X)`` (6x6, rotation first)."""
    e = rng.multivariate_normal(np.zeros(6), cov_X, size=draws, method="eigh")
    rot = np.degrees(np.linalg.norm(e[:, :3], axis=1))
    trans = 1e3 * np.linalg.norm(e[:, 3:], axis=1)
    return (
        float(np.median(rot)),
        float(np.median(trans)),
        float(np.percentile(rot, 90)),
        float(np.percentile(trans, 90)),
    )


def set_bound(
    rs: RenderedSet, detections: list[Detection], noise: Noise, rng: np.random.Generator
) -> dict[str, Any]:
    """The measured corner noise and the bound's expected errors of one set (both rows)."""
    found = np.array([d.found for d in detections])
    corners, err = true_corners(rs, detections)
    sigma = float(np.sqrt(np.mean(err * err)))  # per coordinate, the bias included
    out: dict[str, Any] = {"sigma_px": sigma, "bias_px": np.mean(err, axis=0)}
    for label, refine in ((BOUND, True), (BOUND_KNOWN, False)):
        cov = bound_covariance(rs, corners, found, sigma, noise, refine_intrinsics=refine)
        out[label] = expected_errors(cov[:6, :6], rng)
    detected = Corners(corners.image, corners.object_points, corners.image_points + err)
    fit = model_fit(rs, rs.T_base_gripper[found], detected, sigma, noise)
    out[ORACLE] = errors(fit.X, rs.X)
    return out


def check_bound(
    rs: RenderedSet,
    detections: list[Detection],
    noise: Noise,
    draws: int,
    rng: np.random.Generator,
) -> tuple[float, tuple[float, float], tuple[float, float]]:
    """The bound against the model's own estimates: ``draws`` data sets drawn from the model at
    the truth (the corners at their true projections plus white noise of the measured level,
    the robot poses with the simulation's white noise), each fitted by :func:`model_fit`.
    Returns the mean of ``e^T C^-1 e`` over the draws (6 when the bound ``C`` is the estimate's
    covariance), their median errors (deg, mm) and the bound's expected ones."""
    found = np.array([d.found for d in detections])
    corners, err = true_corners(rs, detections)
    sigma = float(np.sqrt(np.mean(err * err)))
    cov = bound_covariance(rs, corners, found, sigma, noise)[:6, :6]
    info = np.linalg.inv(cov)
    G_true = rs.true_T_base_gripper[found]
    chi2, errs = [], []
    for _ in range(draws):
        uv = corners.image_points + sigma * rng.standard_normal(corners.image_points.shape)
        G = add_noise(
            G_true, np.radians(noise.robot_rotation_deg), noise.robot_translation_mm / 1e3, rng
        )
        fit = model_fit(rs, G, Corners(corners.image, corners.object_points, uv), sigma, noise)
        e = tangent_difference(rs.X, fit.X)
        chi2.append(float(e @ info @ e))
        errs.append(errors(fit.X, rs.X))
    med = np.median(np.array(errs), axis=0)
    expected = expected_errors(cov, rng)
    return float(np.mean(chi2)), (float(med[0]), float(med[1])), expected[:2]


def subpixel(detections: list[Detection], window: int) -> list[Detection]:
    """The detections with their corners refined by ``cv2.cornerSubPix`` (half-window
    ``window`` px) on their images: a diagnosis of the chessboard detector's error."""
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
    out = []
    for d in detections:
        if not d.found:
            out.append(d)
            continue
        gray = cv2.imread(d.path, cv2.IMREAD_GRAYSCALE)
        start = d.image_points.astype(np.float32).reshape(-1, 1, 2)
        uv = cv2.cornerSubPix(gray, start, (window, window), (-1, -1), criteria)
        out.append(replace(d, image_points=uv.reshape(-1, 2).astype(np.float64)))
    return out


def _rt(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return T[:, :3, :3], T[:, :3, 3:]


def opencv_X(G: np.ndarray, T_cam_target: np.ndarray, setup: str) -> dict[str, np.ndarray]:
    """X of every OpenCV method: eye-in-hand T_gripper_cam, eye-to-hand T_gripper_target."""
    C = T_cam_target if setup == "eye-in-hand" else transform_inverse(T_cam_target)
    out = {}
    for name in HAND_EYE:
        R, t = cv2.calibrateHandEye(*_rt(G), *_rt(C), method=getattr(cv2, f"CALIB_HAND_EYE_{name}"))
        out[name] = transform_from(R, t.ravel())
    Gi = transform_inverse(G)
    for name in ROBOT_WORLD:
        method = getattr(cv2, f"CALIB_ROBOT_WORLD_HAND_EYE_{name}")
        _, _, R_gc, t_gc = cv2.calibrateRobotWorldHandEye(*_rt(C), *_rt(Gi), method=method)
        out[name] = transform_inverse(transform_from(R_gc, t_gc.ravel()))
    return out


def verdict(ratio: float) -> str:
    return "met" if ratio <= 0.5 else "missed"


def errors(X: np.ndarray, X_true: np.ndarray) -> tuple[float, float]:
    return float(np.degrees(rotation_distance(X, X_true))), 1e3 * float(
        np.linalg.norm(X[:3, 3] - X_true[:3, 3])
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", type=int, default=20, help="seeded sets per board and setup")
    parser.add_argument("--images", type=int, default=12, help="images per set")
    parser.add_argument("--robot-deg", type=float, default=0.005)
    parser.add_argument("--robot-mm", type=float, default=0.02)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--known-intrinsics",
        action="store_true",
        help="give every method the true camera (a diagnosis: what the intrinsics cost)",
    )
    parser.add_argument(
        "--bound-only", action="store_true", help="the bound and the corner noise alone"
    )
    parser.add_argument(
        "--subpix",
        type=int,
        default=0,
        metavar="HALF_WINDOW",
        help="refine the chessboard corners by cv2.cornerSubPix for every method (a diagnosis)",
    )
    parser.add_argument(
        "--check-bound",
        type=int,
        default=0,
        metavar="DRAWS",
        help="on the first set of each configuration, the bound against the model's estimates "
        "on DRAWS data sets drawn from the model at the truth",
    )
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="NAME=JSON",
        help="another variant of ours: keywords of calibrate_from_images as a JSON object",
    )
    parser.add_argument("--setups", nargs="+", choices=SETUPS, default=list(SETUPS))
    parser.add_argument("--boards", nargs="+", choices=BOARDS, default=list(BOARDS))
    args = parser.parse_args()
    noise = Noise(args.robot_deg, args.robot_mm)
    print(
        f"{args.sets} sets of {args.images} images per board and setup; camera "
        f"{CAMERA.image_size[0]}x{CAMERA.image_size[1]}, f {CAMERA.fx:.0f} px, dist "
        f"{np.round(CAMERA.dist, 4).tolist()}; robot noise {args.robot_deg} deg, "
        f"{args.robot_mm} mm per axis; {ImageNoise()}; OpenCV {cv2.__version__}"
        + ("; every method given the TRUE intrinsics" if args.known_intrinsics else "")
        + (
            f"; chessboard corners refined by cv2.cornerSubPix, half-window {args.subpix} px"
            if args.subpix
            else ""
        )
    )
    variants = dict(VARIANTS)
    robot = (float(np.radians(args.robot_deg)), args.robot_mm / 1e3)
    variants[BOUND_MODEL] = {"robot_noise": robot, "refine_intrinsics": True, "scale": "fixed"}
    for spec in args.variant:
        name, _, options = spec.partition("=")
        variants[f"ours, {name}"] = json.loads(options)
    started = time.perf_counter()
    summary = []
    for spec in args.boards:
        board = parse_board(spec)
        for setup in args.setups:
            runs = Runs()
            for seed in range(args.sets):
                one_set(args, noise, board, spec, setup, seed, variants, runs)
            summary.append((spec, setup, runs))
    print(f"\n({time.perf_counter() - started:.0f} s)\n")
    pooled: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for spec, setup, runs in summary:
        print_configuration(spec, setup, runs, args.sets, variants)
        for label, flags in runs.cover.items():
            pooled[label] += flags
    if pooled:
        print(f"#### Coverage pooled over the {len(summary)} configurations\n")
    for label, flags in pooled.items():
        print(coverage_line(label, flags))
    return 0


@dataclass
class Runs:
    """The figures of one configuration over its sets."""

    err: dict[str, list[tuple[float, float]]] = field(default_factory=lambda: defaultdict(list))
    cover: dict[str, list[dict[str, Any]]] = field(default_factory=lambda: defaultdict(list))
    chosen: Counter[str] = field(default_factory=Counter)
    bound: dict[str, list[tuple[float, float, float, float]]] = field(
        default_factory=lambda: defaultdict(list)
    )
    sigma_px: list[float] = field(default_factory=list)
    bias_px: list[np.ndarray] = field(default_factory=list)
    check: tuple[float, tuple[float, float], tuple[float, float]] | None = None


def one_set(
    args: argparse.Namespace,
    noise: Noise,
    board: Any,
    spec: str,
    setup: str,
    seed: int,
    variants: dict[str, dict[str, Any]],
    runs: Runs,
) -> None:
    """Render, detect and calibrate one set (every method), the bound of its data."""
    err, cover = runs.err, runs.cover
    with tempfile.TemporaryDirectory(prefix="handeye-rendered-") as tmp:
        rs = render_image_set(
            Path(tmp),
            args.images,
            board=board,
            setup=setup,
            robot_noise=noise,
            rng=1000 * BOARDS.index(spec) + 100 * SETUPS.index(setup) + seed,
        )
        dets = detect_board(tmp, board, workers=args.workers)
        if args.subpix and spec.startswith("chessboard"):
            dets = subpixel(dets, args.subpix)
    found = [d for d in dets if d.found]
    if args.check_bound and seed == 0:
        runs.check = check_bound(rs, dets, noise, args.check_bound, np.random.default_rng(seed))
    bound = set_bound(rs, dets, noise, np.random.default_rng(seed))
    runs.sigma_px.append(bound["sigma_px"])
    runs.bias_px.append(bound["bias_px"])
    for label in (BOUND, BOUND_KNOWN):
        runs.bound[label].append(bound[label])
    runs.err[ORACLE].append(bound[ORACLE])
    line = (
        f"  {spec} {setup} seed {seed}: {len(found)}/{len(dets)} found, corner noise "
        f"{bound['sigma_px']:.4f} px per coordinate, bound {bound[BOUND][0]:.4f} deg "
        f"{bound[BOUND][1]:.3f} mm, oracle {bound[ORACLE][0]:.4f} deg {bound[ORACLE][1]:.3f} mm"
    )
    if args.bound_only:
        print(line, file=sys.stderr)
        return
    G = rs.T_base_gripper[[d.found for d in dets]]
    known = rs.intrinsics if args.known_intrinsics else None
    intr = known or calibrate_intrinsics(found, board)
    C = opencv_poses(found, board, intr.K, intr.dist)
    for name, X in opencv_X(G, C, setup).items():
        err[f"OpenCV {name}"].append(errors(X, rs.X))
    for label, options in variants.items():
        if known is not None and "refine_intrinsics" in options:
            continue
        ours = calibrate_from_images(
            rs.T_base_gripper, dets, board, setup=setup, intrinsics=known, **options
        )
        err[label].append(errors(ours.X, rs.X))
        cover[label].append(uncertainty(ours, rs.X))
        bare = without_intrinsics_share(ours)
        cover[label + INTRINSICS_LEFT_OUT].append(uncertainty(bare, rs.X))
        if label == "ours":
            choice = ours.model_choice
            runs.chosen[choice.chosen if choice else "(one candidate)"] += 1
    if not args.known_intrinsics:
        held = calibrate_from_images(
            rs.T_base_gripper, dets, board, setup=setup, intrinsics=intr, scale="fixed"
        )
        err["ours, intrinsics held"].append(errors(held.X, rs.X))
    print(
        f"{line}, ours {err['ours'][-1][0]:.4f} deg {err['ours'][-1][1]:.3f} mm, "
        f"TSAI {err['OpenCV TSAI'][-1][0]:.4f} deg {err['OpenCV TSAI'][-1][1]:.3f} mm",
        file=sys.stderr,
    )


def print_configuration(
    spec: str, setup: str, runs: Runs, sets: int, variants: dict[str, dict[str, Any]]
) -> None:
    """The table of one configuration: the bound's rows, then every method by its translation
    median; the ratios to the best OpenCV method; the reading against the 0.5x target."""
    sig = np.array(runs.sigma_px)
    bias = np.abs(np.array(runs.bias_px))
    print(f"### {spec}, {setup}: X error over {sets} sets\n")
    print(
        f"corner noise measured (detected less true projection, per coordinate, RMS): median "
        f"{np.median(sig):.4f} px (sets {sig.min():.4f}-{sig.max():.4f}), |mean| at most "
        f"{bias.max():.4f} px\n"
    )
    if runs.check is not None:
        chi2, med, expected = runs.check
        print(
            f"the bound against the model's estimates on data drawn from the model at the truth "
            f"(set 0): mean e^T C^-1 e {chi2:.2f} (6 when the bound is their covariance); median "
            f"errors {med[0]:.4f} deg, {med[1]:.3f} mm; the bound's {expected[0]:.4f} deg, "
            f"{expected[1]:.3f} mm\n"
        )
    print("| method | rotation median (deg) | p90 | translation median (mm) | p90 |")
    print("|---|---:|---:|---:|---:|")
    bound = {k: np.median(np.array(v), axis=0) for k, v in runs.bound.items()}
    for label, b in bound.items():
        print(f"| {label} | {b[0]:.4f} | {b[2]:.4f} | {b[1]:.3f} | {b[3]:.3f} |")
    stats = {}
    for name, values in runs.err.items():
        a = np.array(values)
        stats[name] = (np.median(a, axis=0), np.percentile(a, 90, axis=0))
    for name in sorted(stats, key=lambda k: stats[k][0][1]):
        med, p90 = stats[name]
        print(f"| {name} | {med[0]:.4f} | {p90[0]:.4f} | {med[1]:.3f} | {p90[1]:.3f} |")
    print()
    cv = [k for k in stats if k.startswith("OpenCV")]
    if not cv:
        return
    best_r = min(cv, key=lambda k: stats[k][0][0])
    best_t = min(cv, key=lambda k: stats[k][0][1])
    b = bound[BOUND]
    for label in (*[v for v in variants if v in stats], BOUND):
        med = stats[label][0] if label in stats else b[:2]
        rr, rt = med[0] / stats[best_r][0][0], med[1] / stats[best_t][0][1]
        tail = (
            f"; target <= 0.5: rotation {verdict(rr)}, translation {verdict(rt)}"
            if label != BOUND
            else ""
        )
        versus = f"; / the bound: rotation {med[0] / b[0]:.2f}, translation {med[1] / b[1]:.2f}"
        print(
            f"- {label} / best OpenCV: rotation {rr:.2f} (vs {best_r}), translation "
            f"{rt:.2f} (vs {best_t}){tail}{versus if label != BOUND else ''}"
        )
    goal_r, goal_t = 0.5 * stats[best_r][0][0], 0.5 * stats[best_t][0][1]
    print(
        f"- the target, 0.5x best OpenCV: rotation {goal_r:.4f} deg, translation {goal_t:.3f} mm; "
        f"the bound {b[0]:.4f} deg, {b[1]:.3f} mm: rotation "
        f"{feasible(goal_r, b[0])}, translation {feasible(goal_t, b[1])}"
    )
    if runs.chosen:
        print(
            "\nmodels chosen by ours: "
            + ", ".join(f"{k} {v}" for k, v in runs.chosen.most_common())
        )
    print()
    for label, flags in runs.cover.items():
        print(coverage_line(label, flags))
    print()


def feasible(goal: float, bound: float) -> str:
    """Whether a median error ``goal`` is above the bound's expected median (reachable)."""
    if goal < bound:
        return f"INFEASIBLE (the target is {goal / bound:.2f}x the bound)"
    return f"feasible (the target is {goal / bound:.2f}x the bound)"


def coverage_line(label: str, flags: list[dict[str, Any]]) -> str:
    """The 95% coverage of X of a variant over its sets (``real_arms.uncertainty`` flags)."""
    usable = [f for f in flags if f.get("inside") is not None]
    if not usable:
        return f"- coverage, {label}: no covariance"
    inside = 100 * np.mean([f["inside"] for f in usable], axis=0)
    ellipsoid = 100 * float(np.mean([f["ellipsoid"] for f in usable]))
    kinds = Counter(str(f["kind"]) for f in usable)
    return (
        f"- coverage of the 95% intervals, {label} ({len(usable)} sets): rotation per axis "
        f"{inside[:3].min():.0f}-{inside[:3].max():.0f}%, translation "
        f"{inside[3:].min():.0f}-{inside[3:].max():.0f}%, 6-dof ellipsoid {ellipsoid:.0f}% "
        f"(target 90-97%; kinds {dict(kinds)})"
    )


if __name__ == "__main__":
    sys.exit(main())
