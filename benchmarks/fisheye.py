"""Rendered fisheye sets: the X error of ours against the best OpenCV fisheye pipeline, and the
intrinsics against the Monte-Carlo spread of ``cv2.fisheye.calibrate``.

For each field of view (``--fovs``, horizontal, across the 1024 px width of a 1024x768 image:
``handeye.sim.images.fisheye_camera``, equidistant with k = (0.03, -0.01, 0.002, -0.0003)),
each setup and each seed, ``render_image_set`` renders ``--images`` views of a 9x6 chessboard of
30 mm squares, each turned about the camera's centre so that the board's centre is 0 to
``fov/2 - 15`` degrees from the optical axis (``off_axis_deg``: boards near the image edge), with
the default ``ImageNoise`` and the robot noise of a good arm (0.005 deg, 0.02 mm per axis).

On the same detections:

- OpenCV, the pipeline a user could assemble: ``cv2.fisheye.calibrate`` (flags
  ``RECOMPUTE_EXTRINSIC | FIX_SKEW``; when it fails, as it does on views whose corners reach
  90 degrees, the view farthest from the image centre is dropped and it is run again), then per
  image ``cv2.fisheye.undistortPoints`` and ``cv2.solvePnP`` on the normalized points, then every
  ``cv2.calibrateHandEye`` method and both ``cv2.calibrateRobotWorldHandEye`` methods; the best
  method is chosen after the fact (lowest median error over the sets, separately for rotation
  and translation);
- ours: ``calibrate_from_images`` with its defaults: the intrinsics calibrated from the images
  with the model chosen by held-out views (``calibrate_intrinsics(model="auto")``: plumb_bob,
  rational or equidistant), PnP on the rays, the corner model chosen by held-out images.

Reported: per field of view and setup, the median and 90th percentile of the X error (degrees,
mm) and the ratio of ours to the best OpenCV method (target: at most 0.5); the models ours
chose; and per field of view, the intrinsics: ours' RMS error against the truth for each of
``fx, fy, cx, cy, k1..k4`` beside the standard deviation of ``cv2.fisheye.calibrate``'s estimates
over the sets (its Monte-Carlo spread; target: ours' RMS error within it); and, since the four
coefficients are strongly correlated one by one, the lens model as a whole: the RMS over the
image (where the boards were) of the distance between where the true and the estimated camera
put the same rays (:func:`mapping_error_px`), ours against cv2.fisheye.calibrate's.

Run: ``python benchmarks/fisheye.py [--sets 6] [--images 14]`` (about 15 s a set on 2 cores);
``--smoke``: one set of 8 images at 190 degrees, eye-in-hand.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

import cv2
import numpy as np

from handeye.geometry import rotation_distance, transform_from, transform_inverse
from handeye.geometry.camera import equidistant_rays, project, split_intrinsics
from handeye.sim import Noise
from handeye.sim.images import fisheye_camera, render_image_set
from handeye.vision import Intrinsics, detect_board, parse_board
from handeye.vision.pipeline import calibrate_from_images
from rendered_sets import HAND_EYE, ROBOT_WORLD, _rt  # the same folder: run as a script

SETUPS = ("eye-in-hand", "eye-to-hand")
BOARD = "chessboard:9x6:0.03"
PARAMS = ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4")


def errors(X: np.ndarray, X_true: np.ndarray) -> tuple[float, float]:
    return float(np.degrees(rotation_distance(X, X_true))), 1e3 * float(
        np.linalg.norm(X[:3, 3] - X_true[:3, 3])
    )


def opencv_fisheye(
    obj: list[np.ndarray], img: list[np.ndarray], size: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """``cv2.fisheye.calibrate``, dropping the view farthest from the image centre while it
    fails; K, D and the views kept."""
    keep = list(range(len(obj)))
    centre = (np.array(size) - 1) / 2.0
    flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    while len(keep) >= 3:
        try:
            _, K, D, _, _ = cv2.fisheye.calibrate(
                [obj[i].reshape(-1, 1, 3) for i in keep],
                [img[i].reshape(-1, 1, 2) for i in keep],
                size,
                None,
                None,
                flags=flags,
                criteria=criteria,
            )
            return K, D.ravel(), keep
        except cv2.error:
            far = max(keep, key=lambda i: float(np.max(np.linalg.norm(img[i] - centre, axis=1))))
            keep.remove(far)
    raise RuntimeError("cv2.fisheye.calibrate failed on every subset")


def opencv_poses(
    obj: list[np.ndarray], img: list[np.ndarray], K: np.ndarray, D: np.ndarray
) -> tuple[np.ndarray, list[int]]:
    """``T_cam_target`` per view: ``cv2.solvePnP`` on ``cv2.fisheye.undistortPoints``; the views
    whose points it cannot undistort (non-finite) or solve are left out."""
    out, kept = [], []
    for k, (o, u) in enumerate(zip(obj, img, strict=True)):
        normalized = cv2.fisheye.undistortPoints(u.reshape(-1, 1, 2), K, D).reshape(-1, 2)
        if not np.isfinite(normalized).all():
            continue
        ok, rvec, tvec = cv2.solvePnP(o, normalized, np.eye(3), None)
        if not ok:
            continue
        T = np.eye(4)
        T[:3, :3] = cv2.Rodrigues(rvec)[0]
        T[:3, 3] = tvec.ravel()
        out.append(T)
        kept.append(k)
    return np.stack(out), kept


def opencv_errors(
    G: np.ndarray, T: np.ndarray, setup: str, X_true: np.ndarray
) -> dict[str, tuple[float, float]]:
    """The X error of every OpenCV method (as ``rendered_sets.opencv_X`` calls them: eye-to-hand
    with the camera poses inverted), infinite for a method that fails (``cv2.error``, or a
    non-finite X)."""
    C = T if setup == "eye-in-hand" else transform_inverse(T)
    Gi = transform_inverse(G)
    out = {}
    for name in (*HAND_EYE, *ROBOT_WORLD):
        try:
            if name in HAND_EYE:
                method = getattr(cv2, f"CALIB_HAND_EYE_{name}")
                R, t = cv2.calibrateHandEye(*_rt(G), *_rt(C), method=method)
                X = transform_from(R, t.ravel())
            else:
                method = getattr(cv2, f"CALIB_ROBOT_WORLD_HAND_EYE_{name}")
                _, _, R_gc, t_gc = cv2.calibrateRobotWorldHandEye(*_rt(C), *_rt(Gi), method=method)
                X = transform_inverse(transform_from(R_gc, t_gc.ravel()))
        except cv2.error:
            out[name] = (np.inf, np.inf)
            continue
        out[name] = errors(X, X_true) if np.isfinite(X).all() else (np.inf, np.inf)
    return out


def mapping_error_px(camera: Intrinsics, theta: np.ndarray, theta_max: float) -> float:
    """RMS (pixels) over a 64 x 48 grid of the image, where the true ray is within
    ``theta_max`` of the axis (the field the boards covered), of the distance between where the
    true camera and the camera ``theta`` (``fx, fy, cx, cy, k1..k4``) put the same rays: the
    error of the lens model as a whole (its coefficients are correlated one by one)."""
    w, h = camera.image_size
    u, v = np.meshgrid(np.linspace(0, w - 1, 64), np.linspace(0, h - 1, 48))
    uv = np.stack([u.ravel(), v.ravel()], axis=-1)
    rays = equidistant_rays(uv, camera.K, camera.dist)
    inside = rays[:, 2] >= np.cos(theta_max)
    uv, rays = uv[inside], rays[inside]
    K, dist = split_intrinsics(theta)
    return float(
        np.sqrt(np.mean(np.sum((project(rays, K, dist, "equidistant") - uv) ** 2, axis=1)))
    )


def one_set(fov: float, setup: str, seed: int, images: int) -> dict[str, object]:
    camera = fisheye_camera(fov)
    with tempfile.TemporaryDirectory() as folder:
        rs = render_image_set(
            folder,
            images,
            board=BOARD,
            setup=setup,
            intrinsics=camera,
            rng=seed,
            robot_noise=Noise(0.005, 0.02),
            off_axis_deg=(0.0, fov / 2 - 15.0),
        )
        paths = [str(p) for p in rs.image_paths]
        dets = detect_board(paths, BOARD, workers=1)
        found = [i for i, d in enumerate(dets) if d.found]
        board = parse_board(BOARD)
        obj = [board.object_points[dets[i].ids] for i in found]
        img = [dets[i].image_points for i in found]
        K, D, kept = opencv_fisheye(obj, img, camera.image_size)
        T, solved = opencv_poses([obj[i] for i in kept], [img[i] for i in kept], K, D)
        G = rs.T_base_gripper[[found[kept[i]] for i in solved]]
        cv_errors = opencv_errors(G, T, setup, rs.X)
        ours = calibrate_from_images(rs.T_base_gripper, paths, BOARD, setup=setup)
    truth = np.concatenate([camera.K[[0, 1, 0, 1], [0, 1, 2, 2]], camera.dist])
    cv_theta = np.concatenate([K[[0, 1, 0, 1], [0, 1, 2, 2]], D])
    intr = ours.intrinsics  # the camera of the result (refined through the chain if chosen)
    our_theta = np.concatenate([intr.K[[0, 1, 0, 1], [0, 1, 2, 2]], intr.dist])
    fisheye = intr.model == "equidistant"
    p = np.einsum("nij,kj->nki", rs.T_cam_target[:, :3, :3], board.object_points)
    p = p + rs.T_cam_target[:, None, :3, 3]
    theta_max = float(np.max(np.arctan2(np.hypot(p[..., 0], p[..., 1]), p[..., 2])))
    return {
        "ours": errors(ours.X, rs.X),
        "opencv": cv_errors,
        "model": intr.model,
        "truth": truth,
        "cv_theta": cv_theta,
        "our_theta": our_theta if fisheye else np.full(8, np.nan),
        "cv_px": mapping_error_px(camera, cv_theta, theta_max),
        "our_px": mapping_error_px(camera, our_theta, theta_max) if fisheye else np.nan,
        "cv_views": f"{len(solved)}/{len(found)}",
    }


def table(fov: float, setup: str, runs: list[dict[str, object]]) -> list[str]:
    ours = np.array([r["ours"] for r in runs])
    methods = list(runs[0]["opencv"])  # type: ignore[arg-type]
    cv = {m: np.array([r["opencv"][m] for r in runs]) for m in methods}  # type: ignore[index]
    lines = [
        f"### {fov:.0f} deg, {setup}: X error over {len(runs)} sets",
        "",
        "| method | rotation median (deg) | rotation p90 | translation median (mm) | p90 "
        "| failed |",
        "|---|---|---|---|---|---|",
    ]
    for name, e in [("ours", ours), *((f"OpenCV {m}", cv[m]) for m in methods)]:
        med, p90 = np.median(e, axis=0), np.percentile(e, 90, axis=0, method="higher")
        failed = int(np.sum(~np.isfinite(e[:, 0])))
        lines.append(
            f"| {name} | {med[0]:.4f} | {p90[0]:.4f} | {med[1]:.3f} | {p90[1]:.3f} | {failed} |"
        )
    best_r = min(methods, key=lambda m: float(np.median(cv[m][:, 0])))
    best_t = min(methods, key=lambda m: float(np.median(cv[m][:, 1])))
    ratio_r = float(np.median(ours[:, 0]) / np.median(cv[best_r][:, 0]))
    ratio_t = float(np.median(ours[:, 1]) / np.median(cv[best_t][:, 1]))
    models = Counter(str(r["model"]) for r in runs)
    views = ", ".join(str(r["cv_views"]) for r in runs)
    lines += [
        "",
        f"Ratio ours / best OpenCV (median): rotation {ratio_r:.2f} (best {best_r}), "
        f"translation {ratio_t:.2f} (best {best_t}); target <= 0.5: "
        f"{'met' if max(ratio_r, ratio_t) <= 0.5 else 'missed'}. "
        f"Ours chose the model {dict(models)}; views cv2.fisheye.calibrate kept: {views}.",
        "",
    ]
    return lines


def intrinsics_table(fov: float, runs: list[dict[str, object]]) -> list[str]:
    truth = np.asarray(runs[0]["truth"])
    cv = np.stack([np.asarray(r["cv_theta"]) for r in runs])
    ours = np.stack([np.asarray(r["our_theta"]) for r in runs])
    ours = ours[np.all(np.isfinite(ours), axis=1)]
    lines = [
        f"### {fov:.0f} deg: intrinsics over {len(runs)} sets (both setups)",
        "",
        "| parameter | truth | ours RMS error | cv2.fisheye RMS error | cv2.fisheye spread (std) "
        "| ours within the spread |",
        "|---|---|---|---|---|---|",
    ]
    within = []
    for k, name in enumerate(PARAMS):
        e_ours = float(np.sqrt(np.mean((ours[:, k] - truth[k]) ** 2))) if len(ours) else np.nan
        e_cv = float(np.sqrt(np.mean((cv[:, k] - truth[k]) ** 2)))
        spread = float(np.std(cv[:, k], ddof=1)) if len(cv) > 1 else np.nan
        ok = bool(e_ours <= spread)
        within.append(ok)
        lines.append(
            f"| {name} | {truth[k]:.5g} | {e_ours:.3g} | {e_cv:.3g} | {spread:.3g} | "
            f"{'yes' if ok else 'no'} |"
        )
    our_px = np.array([r["our_px"] for r in runs], dtype=float)
    cv_px = np.array([r["cv_px"] for r in runs], dtype=float)
    our_px = our_px[np.isfinite(our_px)]
    ok = np.sqrt(np.mean(our_px**2)) <= np.sqrt(np.mean(cv_px**2))
    lines += [
        "",
        f"Ours within the Monte-Carlo spread of cv2.fisheye.calibrate for {sum(within)} of "
        f"{len(PARAMS)} parameters ({len(ours)} of {len(runs)} sets chose equidistant).",
        "",
        "The lens model as a whole (`mapping_error_px`: RMS over the image of the distance "
        "between where the true and the estimated camera put the same rays), over the sets: "
        f"ours median {np.median(our_px):.3f} px, RMS {np.sqrt(np.mean(our_px**2)):.3f} px; "
        f"cv2.fisheye.calibrate median {np.median(cv_px):.3f} px, RMS "
        f"{np.sqrt(np.mean(cv_px**2)):.3f} px; ours within cv2's spread (RMS of ours <= RMS "
        f"of cv2's): {'yes' if ok else 'no'}.",
        "",
    ]
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", type=int, default=6, help="seeded sets per FOV and setup")
    parser.add_argument("--images", type=int, default=14)
    parser.add_argument("--fovs", type=float, nargs="+", default=[150.0, 170.0, 190.0])
    parser.add_argument("--setups", nargs="+", default=list(SETUPS))
    parser.add_argument("--smoke", action="store_true", help="one set of 8 images, 190 deg")
    args = parser.parse_args()
    if args.smoke:
        args.sets, args.images, args.fovs, args.setups = 1, 8, [190.0], ["eye-in-hand"]
    start = time.perf_counter()
    runs: dict[tuple[float, str], list[dict[str, object]]] = defaultdict(list)
    for fov in args.fovs:
        for setup in args.setups:
            for seed in range(args.sets):
                runs[fov, setup].append(one_set(fov, setup, 1000 + seed, args.images))
                print(f"{fov:.0f} deg {setup} set {seed}: {runs[fov, setup][-1]['ours']}",
                      file=sys.stderr, flush=True)  # fmt: skip
    lines = [
        f"## Fisheye sets: {args.sets} sets of {args.images} images per FOV and setup "
        f"({time.perf_counter() - start:.0f} s)",
        "",
    ]
    for fov in args.fovs:
        for setup in args.setups:
            lines += table(fov, setup, runs[fov, setup])
        lines += intrinsics_table(fov, [r for s in args.setups for r in runs[fov, s]])
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.exit(main())
