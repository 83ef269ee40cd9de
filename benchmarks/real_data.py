"""The real ``kuka_2`` data set: OpenCV's pipeline against ours, on the same detections.

28 grey 1920x1200 views of a 17x24 chessboard (15 mm squares) from a camera on a KUKA arm, and
the robot poses ``RobotPosesVec.txt`` (``T_base_gripper`` as given: the convention doctor finds
the rotation fit at 0.07 degrees as given, and ``robot-inverted`` with the poses inverted).

In one run, on the same detections (``handeye.vision.detect_board``) and the same intrinsics
(``calibrate_intrinsics``, which is ``cv2.calibrateCamera``):

- OpenCV: ``cv2.solvePnP`` per image, then every ``cv2.calibrateHandEye`` method (Y by the SE(3)
  average of ``T_base_gripper X T_cam_target``, ``handeye.calibration.estimate_Y``) and both
  ``cv2.calibrateRobotWorldHandEye`` methods;
- the floor: the joint least squares of X, Y and the intrinsics on the corners with the robot fixed
  (``refine_reprojection(robot_noise="fixed", refine_intrinsics=True)``) from the best OpenCV
  start;
- ours: ``handeye.vision.pipeline.calibrate_from_images``.

Ours with its defaults chooses the corner model by held-out images (``handeye.vision.models``):
the table of candidates, the adequacy figures, and the reported sigma of X against the EXACT
leave-one-image-out jackknife spread of X per axis (the chosen model refitted 28 times on 27
images, and the whole pipeline run 28 times on 27 images), target 0.7-1.5 times.

The measure is the corner RMS through the robot chain: every corner projected with
``T_cam_target`` predicted from the MEASURED robot pose, X, Y and the method's intrinsics. Then
leave-one-image-out: each image predicted by the calibration of the 27 others (intrinsics from all
28 as the start; ours refines them on the 27 when it refines them). Timings: detection of the 28
images without cache on ``--workers`` threads; our pipeline after detection; the refinement alone;
``handeye calibrate --images`` end to end without the detection cache (target 10 s on 2 cores).

Run: ``python benchmarks/real_data.py [--data DIR] [--workers N]``; ``DIR`` defaults to
``$HANDEYE_SHARED_DATA/kuka_2`` or ``../shared/data/kuka_2`` beside the repository.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np

import handeye
from handeye import io
from handeye.calibration import estimate_Y
from handeye.estimation.engine import jackknife_covariance
from handeye.estimation.reprojection import (
    Corners,
    chain_reprojection,
    leave_one_image_out,
    refine_reprojection,
)
from handeye.geometry import tangent_difference, transform_from, transform_inverse
from handeye.vision import calibrate_intrinsics, detect_board, parse_board
from handeye.vision.pipeline import calibrate_from_images

SPEC = "chessboard:17x24:0.015"
SETUP = "eye-in-hand"
HAND_EYE = ("TSAI", "PARK", "HORAUD", "ANDREFF", "DANIILIDIS")
ROBOT_WORLD = ("SHAH", "LI")
T = TypeVar("T")


def timed(fn: Callable[[], T]) -> tuple[T, float]:
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def default_data() -> Path:
    """``$HANDEYE_SHARED_DATA/kuka_2``, else ``shared/data/kuka_2`` beside the repository or
    beside the folder of git worktrees that holds it (as ``tests/conftest.py`` finds it)."""
    root = os.environ.get("HANDEYE_SHARED_DATA")
    if root:
        return Path(root) / "kuka_2"
    repo = Path(__file__).resolve().parents[1]
    for parent in (repo.parent, repo.parent.parent):
        if (parent / "shared" / "data" / "kuka_2").is_dir():
            return parent / "shared" / "data" / "kuka_2"
    return repo.parent / "shared" / "data" / "kuka_2"


def opencv_poses(dets: list[Any], board: Any, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """``T_cam_target`` per image by ``cv2.solvePnP`` (iterative, OpenCV's default)."""
    out = []
    for d in dets:
        _, rvec, tvec = cv2.solvePnP(board.object_points[d.ids], d.image_points, K, dist)
        out.append(transform_from(cv2.Rodrigues(rvec)[0], tvec.ravel()))
    return np.stack(out)


def _rt(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (n, 3, 3) and translations (n, 3, 1), as OpenCV takes them."""
    return T[:, :3, :3], T[:, :3, 3:]


def opencv_calibrations(G: np.ndarray, C: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """X, Y of every OpenCV method (eye-in-hand, docs/opencv.md)."""
    out = {}
    for name in HAND_EYE:
        method = getattr(cv2, f"CALIB_HAND_EYE_{name}")
        R, t = cv2.calibrateHandEye(*_rt(G), *_rt(C), method=method)
        X = transform_from(R, t.ravel())
        out[name] = (X, estimate_Y(G, X, C))
    Gi = transform_inverse(G)
    for name in ROBOT_WORLD:
        method = getattr(cv2, f"CALIB_ROBOT_WORLD_HAND_EYE_{name}")
        R_bw, t_bw, R_gc, t_gc = cv2.calibrateRobotWorldHandEye(*_rt(C), *_rt(Gi), method=method)
        X = transform_inverse(transform_from(R_gc, t_gc.ravel()))
        Y = transform_inverse(transform_from(R_bw, t_bw.ravel()))
        out[name] = (X, Y)
    return out


def verdict(ok: bool) -> str:
    return "met" if ok else "missed"


def rms(err: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(err * err, axis=1))))


def cli_cold(data: Path) -> None:
    """``handeye calibrate --robot ... --images ... --board ...`` as the README runs it, without
    the detection cache, in a fresh interpreter (imports included)."""
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(
            [
                sys.executable,
                "-m",
                "handeye",
                "calibrate",
                "--robot",
                str(data / "RobotPosesVec.txt"),
                "--images",
                str(data),
                "--board",
                SPEC,
                "--no-cache",
                "--quiet",
                "-o",
                str(Path(tmp) / "result.json"),
            ],
            check=True,
            stdout=subprocess.DEVNULL,
        )


def print_choice(ours: Any) -> None:
    """The model chosen by held-out images: each candidate's figure, its difference from the
    chosen and the standard error of the difference; the adequacy figures."""
    choice = ours.model_choice
    print(f"\n### The corner model, chosen by held-out images ({choice.method})\n")
    print("| candidate | held-out RMS (px) | difference (px) | standard error (px) |")
    print("|---|---:|---:|---:|")
    for label, value in choice.held_out_rms_px.items():
        mark = "**" if label == choice.chosen else ""
        print(
            f"| {mark}{label}{mark} | {value:.3f} | {choice.difference_px[label]:+.3f} | "
            f"{choice.standard_error_px[label]:.3f} |"
        )
    print(f"\nchosen: {choice.chosen}: {choice.why}")
    a, u = ours.adequacy, ours.calibration.uncertainty
    print(
        f"\nadequacy (a): chain {a.chain_sigma_px:.3f} px 1 sigma ({a.dof_chain} dof) against "
        f"{a.predicted_sigma_px:.3f} px predicted from PnP ({a.pnp_sigma_px:.3f} px, "
        f"{a.dof_pnp} dof; PnP RMS {a.pnp_rms_px:.3f} px): ratio {a.ratio:.2f}, bound "
        f"{a.bound:.2f}: {'fits' if a.adequate else 'does not fit'}"
    )
    print(
        f"adequacy (b): jackknife over {u.n} images against the linearised covariance "
        f"{u.statistic:.1f}, bound {u.bound:.2f}: uncertainty.kind = {u.kind}"
    )
    share = ours.intrinsics_share
    if share is not None:
        print(f"intrinsics.share: included {share.included}, {share.reason}")


def print_uncertainty(ours: Any, G: np.ndarray, dets: list[Any], board: Any) -> None:
    """The reported sigma of X against the EXACT leave-one-image-out jackknife spread, per axis:
    the chosen model refitted 28 times on 27 images (from the full fit), and the whole pipeline
    (``calibrate_from_images`` with its defaults, intrinsics calibrated from the 27 images, the
    model chosen again) run 28 times."""
    n = len(dets)
    refits = leave_one_image_out(ours.fit, exact=True)
    one_step = leave_one_image_out(ours.fit)
    pipeline = []
    for k in range(n):
        keep = np.arange(n) != k
        rest = [d for d, m in zip(dets, keep, strict=True) if m]
        pipeline.append(tangent_difference(calibrate_from_images(G[keep], rest, board).X, ours.X))
    spreads = {
        "one-step jackknife of the chosen model alone": one_step.steps[:, :6],
        "exact jackknife: the chosen model refitted on 27 images": refits.steps[:, :6],
        "exact jackknife: the whole pipeline on 27 images": np.array(pipeline),
    }
    sd = np.sqrt(np.diag(ours.covariance_X))
    lin = np.sqrt(np.diag(ours.calibration.uncertainty.linearised_X))
    print("\n### Reported sigma of X against the leave-one-image-out jackknife spread\n")
    print("| | rot x | rot y | rot z (deg) | trans x | trans y | trans z (mm) |")
    print("|---|---:|---:|---:|---:|---:|---:|")

    def row(label: str, v: np.ndarray) -> None:
        cells = [f"{x:.3f}" for x in np.degrees(v[:3])] + [f"{x:.2f}" for x in 1e3 * v[3:]]
        print(f"| {label} | " + " | ".join(cells) + " |")

    row(f"reported sigma ({ours.calibration.uncertainty.kind})", sd)
    row("linearised sigma", lin)
    ratios = {}
    for label, steps in spreads.items():
        spread = np.sqrt(np.diag(jackknife_covariance(steps)))
        row(label, spread)
        ratios[label] = sd / spread
    print("\n| reported / spread | rot x | rot y | rot z | trans x | trans y | trans z | target |")
    print("|---|---:|---:|---:|---:|---:|---:|---|")
    for label, r in ratios.items():
        ok = bool(np.all((r >= 0.7) & (r <= 1.5)))
        cells = " | ".join(f"{x:.2f}" for x in r)
        print(f"| {label} | {cells} | 0.7-1.5: {verdict(ok)} |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=default_data())
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-loo", action="store_true", help="skip leave-one-out")
    args = parser.parse_args()
    if not (args.data / "RobotPosesVec.txt").is_file():
        print(f"kuka_2 not found at {args.data}; pass --data DIR", file=sys.stderr)
        return 2
    board = parse_board(SPEC)
    G = io.read_poses(args.data / "RobotPosesVec.txt", "mat4").poses
    dets, t_detect = timed(lambda: detect_board(args.data, SPEC, workers=args.workers))
    assert all(d.found for d in dets), [d.reason for d in dets if not d.found]
    intr, t_intr = timed(lambda: calibrate_intrinsics(dets, SPEC))
    K, dist = intr.K, intr.dist
    corners = Corners.from_views(
        [board.object_points[d.ids] for d in dets], [d.image_points for d in dets]
    )

    def chain_rms(
        X: np.ndarray, Y: np.ndarray, K: np.ndarray = K, dist: np.ndarray = dist
    ) -> float:
        return rms(chain_reprojection(G, corners, K, dist, X, Y, setup=SETUP)[0])

    C = opencv_poses(dets, board, K, dist)
    cv_results = opencv_calibrations(G, C)
    cv_rms = {name: chain_rms(X, Y) for name, (X, Y) in cv_results.items()}
    best = min(cv_rms, key=lambda k: cv_rms[k])
    floor = refine_reprojection(
        G, corners, K, dist, *cv_results[best], setup=SETUP, refine_intrinsics=True
    )
    ours, t_ours = timed(lambda: calibrate_from_images(G, dets, board))
    ours_fixed_K = calibrate_from_images(
        G, dets, board, intrinsics=intr, robot_noise="fixed", scale="fixed"
    )
    ours_estimated = calibrate_from_images(
        G, dets, board, robot_noise="estimated", scale="fixed", refine_intrinsics=True
    )
    start_doctor = ours.calibration.doctor  # the refinement alone, from our pose-based start
    assert start_doctor is not None
    assert ours.fit is not None
    auto = handeye.calibrate(G, C, setup=SETUP)  # the camera poses OpenCV was given
    _, t_refine = timed(
        lambda: refine_reprojection(
            G, corners, K, dist, auto.X, auto.Y, setup=SETUP, refine_intrinsics=True
        )
    )
    doctor_inverted = handeye.diagnose(transform_inverse(G), ours.T_cam_target, setup=SETUP)
    _, t_cli = timed(lambda: cli_cold(args.data))

    print(f"kuka_2 ({len(dets)} images, {SPEC}), OpenCV {cv2.__version__}, {os.cpu_count()} CPUs")
    print(
        f"\nintrinsics: {intr.model}, RMS {intr.rms:.3f} px; convention doctor: rotation fit "
        f"{start_doctor.figures['rotation_fit_rms_deg']['as given']:.3f} deg "
        f"as given, findings with the robot poses inverted: {doctor_inverted.codes()}"
    )
    print("\n### Corner RMS through the robot chain (all 28 images)\n")
    print("| method | intrinsics | corner RMS (px) |")
    print("|---|---|---:|")
    for name in sorted(cv_rms, key=lambda k: cv_rms[k]):
        print(f"| OpenCV {name} | calibrateCamera | {cv_rms[name]:.3f} |")
    auto_rms = chain_rms(auto.X, auto.Y)
    print(f"| handeye `calibrate` auto (PnP poses only) | calibrateCamera | {auto_rms:.3f} |")
    print(
        f"| floor: X, Y, K, dist jointly on the corners, robot fixed (from OpenCV {best}) | "
        f"refined | {floor.chain_rms_px:.3f} |"
    )
    print(
        f"| ours, intrinsics held (`intrinsics=` given) | calibrateCamera | "
        f"{ours_fixed_K.reprojection_rms_px:.3f} |"
    )
    print(f"| ours, robot noise estimated | refined | {ours_estimated.reprojection_rms_px:.3f} |")
    chosen = ours.model_choice.chosen if ours.model_choice else "?"
    print(f"| **ours** (defaults; chose: {chosen}) | | **{ours.reprojection_rms_px:.3f}** |")
    r_cv = ours.reprojection_rms_px / cv_rms[best]
    r_floor = ours.reprojection_rms_px / floor.chain_rms_px
    print(f"\nours / best OpenCV ({best}): {r_cv:.3f} (target <= 0.98: {verdict(r_cv <= 0.98)})")
    print(f"ours / floor: {r_floor:.4f} (target <= 1.01: {verdict(r_floor <= 1.01)})")
    print("\n### Timings\n")
    print("| step | time (s) | target |")
    print("|---|---:|---|")
    rows = [
        (f"detection, {len(dets)} images, {args.workers} threads, no cache", t_detect, "<= 30"),
        ("intrinsics (calibrateCamera, model auto: 5-fold choice)", t_intr, ""),
        (
            "ours after detection (intrinsics, candidates, selection, start, choice, refinement)",
            t_ours,
            "",
        ),
        (f"refinement alone (X, Y, K, dist on {len(corners)} corners)", t_refine, "<= 5"),
        ("`handeye calibrate --images` end to end, no detection cache", t_cli, "<= 10"),
    ]
    for label, seconds, target in rows:
        print(f"| {label} | {seconds:.2f} | {target} |")
    print_choice(ours)
    print_uncertainty(ours, G, dets, board)

    if args.no_loo:
        return 0
    n = len(dets)
    loo: dict[str, list[np.ndarray]] = {}
    fixed = {"robot_noise": "fixed", "scale": "fixed"}
    variants: dict[str, dict[str, Any]] = {
        "ours, robot fixed, intrinsics refined": {**fixed, "refine_intrinsics": True},
        "ours, intrinsics held": {**fixed, "refine_intrinsics": False},
        "ours, robot noise estimated": {
            "refine_intrinsics": True,
            "robot_noise": "estimated",
            "scale": "fixed",
        },
    }
    for k in range(n):
        keep = np.arange(n) != k
        held_out = Corners.from_views([board.object_points[dets[k].ids]], [dets[k].image_points])
        Gk = G[k : k + 1]
        for name, (X, Y) in opencv_calibrations(G[keep], C[keep]).items():
            err = chain_reprojection(Gk, held_out, K, dist, X, Y, setup=SETUP)[0]
            loo.setdefault(f"OpenCV {name}", []).append(err)
        rest = [d for d, m in zip(dets, keep, strict=True) if m]
        for label, options in variants.items():
            cal = calibrate_from_images(G[keep], rest, board, intrinsics=intr, **options)
            assert cal.intrinsics is not None
            Kc, dc = cal.intrinsics.K, cal.intrinsics.dist
            err = chain_reprojection(Gk, held_out, Kc, dc, cal.X, cal.Y, setup=SETUP)[0]
            loo.setdefault(label, []).append(err)
    print("\n### Leave one image out: corner RMS of the held-out image through the chain\n")
    print("| method | RMS (px) | median per image (px) | worst image (px) |")
    print("|---|---:|---:|---:|")
    for label, errs in sorted(loo.items(), key=lambda kv: rms(np.concatenate(kv[1]))):
        per = [rms(e) for e in errs]
        print(
            f"| {label} | {rms(np.concatenate(errs)):.3f} | {np.median(per):.3f} | {max(per):.3f} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
