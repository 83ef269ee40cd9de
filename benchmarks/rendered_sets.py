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

``--known-intrinsics`` gives every method the true camera instead (ours then holds it): a
diagnosis of what the intrinsics calibrated from 12 views cost.

Run: ``python benchmarks/rendered_sets.py [--sets 20] [--images 12]`` (about 17 s a set on 2 cores).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from handeye.geometry import rotation_distance, transform_from, transform_inverse
from handeye.sim import Noise
from handeye.sim.images import CAMERA, ImageNoise, render_image_set
from handeye.vision import calibrate_intrinsics, detect_board, parse_board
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
    )
    started = time.perf_counter()
    summary = []
    for spec in args.boards:
        board = parse_board(spec)
        for setup in args.setups:
            err: dict[str, list[tuple[float, float]]] = defaultdict(list)
            cover: dict[str, list[dict[str, Any]]] = defaultdict(list)
            chosen: Counter[str] = Counter()
            for seed in range(args.sets):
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
                found = [d for d in dets if d.found]
                G = rs.T_base_gripper[[d.found for d in dets]]
                known = rs.intrinsics if args.known_intrinsics else None
                intr = known or calibrate_intrinsics(found, board)
                C = opencv_poses(found, board, intr.K, intr.dist)
                for name, X in opencv_X(G, C, setup).items():
                    err[f"OpenCV {name}"].append(errors(X, rs.X))
                for label, options in VARIANTS.items():
                    ours = calibrate_from_images(
                        rs.T_base_gripper, dets, board, setup=setup, intrinsics=known, **options
                    )
                    err[label].append(errors(ours.X, rs.X))
                    cover[label].append(uncertainty(ours, rs.X))
                    bare = without_intrinsics_share(ours)
                    cover[label + INTRINSICS_LEFT_OUT].append(uncertainty(bare, rs.X))
                    if label == "ours":
                        choice = ours.model_choice
                        chosen[choice.chosen if choice else "(one candidate)"] += 1
                if not args.known_intrinsics:
                    held = calibrate_from_images(
                        rs.T_base_gripper, dets, board, setup=setup, intrinsics=intr, scale="fixed"
                    )
                    err["ours, intrinsics held"].append(errors(held.X, rs.X))
                print(
                    f"  {spec} {setup} seed {seed}: {len(found)}/{len(dets)} found, "
                    f"ours {err['ours'][-1][0]:.4f} deg {err['ours'][-1][1]:.3f} mm, "
                    f"TSAI {err['OpenCV TSAI'][-1][0]:.4f} deg {err['OpenCV TSAI'][-1][1]:.3f} mm",
                    file=sys.stderr,
                )
            summary.append((spec, setup, err, chosen, cover))
    print(f"\n({time.perf_counter() - started:.0f} s)\n")
    pooled: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for spec, setup, err, chosen, cover in summary:
        print(f"### {spec}, {setup}: X error over {args.sets} sets\n")
        print("| method | rotation median (deg) | p90 | translation median (mm) | p90 |")
        print("|---|---:|---:|---:|---:|")
        stats = {}
        for name, values in err.items():
            a = np.array(values)
            stats[name] = (np.median(a, axis=0), np.percentile(a, 90, axis=0))
        for name in sorted(stats, key=lambda k: stats[k][0][1]):
            med, p90 = stats[name]
            print(f"| {name} | {med[0]:.4f} | {p90[0]:.4f} | {med[1]:.3f} | {p90[1]:.3f} |")
        cv = [k for k in stats if k.startswith("OpenCV")]
        best_r = min(cv, key=lambda k: stats[k][0][0])
        best_t = min(cv, key=lambda k: stats[k][0][1])
        print()
        for label in VARIANTS:
            rr = stats[label][0][0] / stats[best_r][0][0]
            rt = stats[label][0][1] / stats[best_t][0][1]
            print(
                f"- {label} / best OpenCV: rotation {rr:.2f} (vs {best_r}), translation "
                f"{rt:.2f} (vs {best_t}); target <= 0.5: rotation {verdict(rr)}, translation "
                f"{verdict(rt)}"
            )
        if chosen:
            print(
                "\nmodels chosen by ours: " + ", ".join(f"{k} {v}" for k, v in chosen.most_common())
            )
        print()
        for label, flags in cover.items():
            pooled[label] += flags
            print(coverage_line(label, flags))
        print()
    print(f"#### Coverage pooled over the {len(summary)} configurations\n")
    for label, flags in pooled.items():
        print(coverage_line(label, flags))
    return 0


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
