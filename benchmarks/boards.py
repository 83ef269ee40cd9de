"""Printed boards and single markers: the sheets at exact scale, and one tag seen by a fixed camera.

Part 1, printed boards (``--part print``). For each board kind (a 9x6 chessboard of 20 mm
squares, a 7x5 ChArUco board of 30 mm squares and 22 mm DICT_5X5_100 markers, a 5x4 AprilGrid of
25 mm tags, a 48 mm AprilTag 36h11 and a plate of two DICT_4X4_50 markers) the A4 sheet of
``handeye.vision.printing``:

- page size: the SVG's ``width``/``height`` (mm) and the PDF's ``MediaBox`` (points), against the
  paper's millimetres;
- pattern size: of the rectangles of the SVG's board path (as written), those of the SPEC's
  square size (chessboard and ChArUco squares, AprilGrid corner squares) or each marker's outer
  black square, the largest deviation;
- the sheet rasterised: the SVG by headless Chromium (``--screenshot``, the SVG in an image box of
  7 pixels per millimetre), detected with the SPEC printed on it, and the scale of the similarity
  from the board's corners to the detected ones (1 means exact) with its error over the board's
  extent in mm;
- a camera's view of the raster (1024x768, f = 900 px; ``--views`` poses tilted 20-35 degrees,
  the board about half the image wide): the raster warped into a view of twice the resolution
  (bilinear) and averaged 2 x 2, detected with the printed SPEC, the corner errors against the
  truth (the board's corners projected), RMS and largest over the views.

Part 2, a single marker (``--part marker``). Seeded eye-to-hand sets: a fixed camera (the default
rendered camera, 1024x768, 60 degrees, barrel distortion k1 = -0.21) and one AprilTag 36h11 on
the gripper, its side drawn from 4-6 cm per set; ``--images`` stations per set with the tag 0.5-1.5
m from the camera, anywhere in the image, turned up to 40 degrees from facing the camera and
rolled freely; the default image degradations (blur 0.8 px, sensor noise 2 grey levels, lighting)
and robot noise of 0.01 deg and 0.05 mm per axis. With the true intrinsics for every method:

- OpenCV: ``cv2.aruco.ArucoDetector`` (``CORNER_REFINE_SUBPIX``, and ``CORNER_REFINE_APRILTAG``)
  + ``cv2.solvePnP(..., SOLVEPNP_IPPE_SQUARE)`` (IPPE's lower-error pose) + every
  ``cv2.calibrateHandEye`` and ``cv2.calibrateRobotWorldHandEye`` method (the camera poses
  inverted, so that the result is X = T_gripper_target, docs/opencv.md); the best of these
  pipelines is the one of lowest median error over the sets;
- ours: ``calibrate_from_images`` with the marker SPEC, its defaults (both IPPE poses per view,
  the one that the robot motion agrees with chosen, then the corners refined through the chain).

Reported: median and 90th percentile over the sets of the X error against the truth (rotation in
degrees, translation in mm), the ratio of ours to the best OpenCV pipeline, the views whose
lower-error IPPE pose was the wrong one (more than 5 degrees from the truth), and the corner error
of each detector against the true corners.

Run: ``python benchmarks/boards.py [--part print marker] [--sets 10] [--images 20]``; ``--smoke``
for a quick pass.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from handeye.geometry import matrix_from_rotvec, rotation_distance, transform_from
from handeye.geometry.camera import project
from handeye.geometry.se3 import transform_inverse
from handeye.sim import Noise
from handeye.sim.images import CAMERA, ImageNoise, render_camera_view
from handeye.sim.trajectories import add_noise
from handeye.vision import detect_board, parse_board
from handeye.vision.pipeline import calibrate_from_images
from handeye.vision.printing import layout_sheet, pdf_bytes, svg_text
from rendered_sets import errors, opencv_X  # the same folder: run as a script

PRINTED = (
    "chessboard:9x6:0.02",
    "charuco:7x5:0.03:0.022:DICT_5X5_100",
    "aprilgrid:5x4:0.025:0.3",
    "marker:DICT_APRILTAG_36h11:10:0.048",
    "marker:DICT_4X4_50:3:0.05+marker:DICT_4X4_50:7:0.03:0.09:0.01",
)
PX_MM = 7
VIEW_K = np.array([[900.0, 0.0, 511.5], [0.0, 900.0, 383.5], [0.0, 0.0, 1.0]])
FACING = matrix_from_rotvec([np.pi, 0.0, 0.0])
REFINEMENTS = {
    "SUBPIX": cv2.aruco.CORNER_REFINE_SUBPIX,
    "APRILTAG": cv2.aruco.CORNER_REFINE_APRILTAG,
}


# ---------------------------------------------------------------------------------------------
# part 1: printed boards


def chromium_raster(svg: str, size_mm: tuple[float, float], folder: Path) -> np.ndarray:
    """The SVG drawn by headless Chromium in an image box of PX_MM pixels per millimetre."""
    binary = shutil.which("chromium") or shutil.which("chromium-browser")
    if binary is None:
        raise SystemExit("headless Chromium is needed for --part print")
    w, h = (round(v * PX_MM) for v in size_mm)
    (folder / "sheet.svg").write_text(svg)
    html = folder / "sheet.html"
    html.write_text(
        f'<html><body style="margin:0"><img src="sheet.svg" width="{w}" height="{h}" '
        'style="display:block"></body></html>'
    )
    shot = folder / "shot.png"
    subprocess.run(
        [binary, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
         "--force-device-scale-factor=1", f"--window-size={w},{h}", f"--screenshot={shot}",
         html.as_uri()],
        check=True, capture_output=True, timeout=120,
    )  # fmt: skip
    image = cv2.imread(str(shot), cv2.IMREAD_GRAYSCALE)
    if image is None or image.shape != (h, w):
        raise SystemExit(f"Chromium's screenshot is not {w}x{h}")
    return image.astype(np.float32)


def camera_view(raster: np.ndarray, sheet, T: np.ndarray) -> np.ndarray:
    """The raster seen by the pinhole VIEW_K at board pose T (module docstring)."""
    to_mm = np.array([[1 / PX_MM, 0, 0.5 / PX_MM], [0, 1 / PX_MM, 0.5 / PX_MM], [0, 0, 1]])
    K2 = np.diag([2.0, 2.0, 1.0]) @ VIEW_K
    K2[:2, 2] += 0.5
    H = K2 @ T[:3, [0, 1, 3]] @ np.linalg.inv(sheet.T_page_target) @ to_mm
    big = cv2.warpPerspective(raster, H, (2048, 1536), flags=cv2.INTER_LINEAR, borderValue=128)
    return np.rint(cv2.resize(big, (1024, 768), interpolation=cv2.INTER_AREA)).astype(np.uint8)


def similarity_scale(src: np.ndarray, dst: np.ndarray) -> float:
    a, b = src - src.mean(axis=0), dst - dst.mean(axis=0)
    return float(np.linalg.svd(b.T @ a, compute_uv=False).sum() / np.sum(a**2))


def svg_rects(svg: str) -> np.ndarray:
    """The rectangles (x, y, w, h in mm) of the SVG's board path, as written."""
    d = re.search(r'<path id="board" fill="#000000" d="([^"]*)"', svg)
    assert d is not None
    nums = re.findall(r"M(\S+) (\S+)h(\S+)v(\S+)h\S+v?z", d[1])
    return np.array(nums, dtype=np.float64).reshape(-1, 4)


def size_error(sheet, r: np.ndarray) -> tuple[str, float]:
    """The SPEC's square size (mm) and the largest deviation of the printed ones: chessboard and
    ChArUco squares, AprilGrid corner squares (the rectangles of that size), or each marker's
    outer black square (the bounding box of its rectangles)."""
    board = sheet.board
    if board.kind == "marker":
        worst = 0.0
        for m in board.markers:
            (cx, cy), side = sheet.page_points(np.array([[m.x_m, m.y_m]]))[0], 1000 * m.side_m
            mid = r[:, :2] + 0.5 * r[:, 2:]
            own = r[np.all(np.abs(mid - [cx, cy]) < 0.5 * side, axis=1)]
            box = np.concatenate([own[:, :2].min(axis=0), (own[:, :2] + own[:, 2:]).max(axis=0)])
            worst = max(worst, float(np.abs(box[2:] - box[:2] - side).max()))
        return " / ".join(f"{1000 * m.side_m:.2f}" for m in board.markers), worst
    size = {"chessboard": 20.0, "charuco": 30.0, "aprilgrid": 7.5}[board.kind]
    sq = r[(np.abs(r[:, 2] - size) < 0.05) & (np.abs(r[:, 3] - size) < 0.05)]
    return f"{size:.2f}", float(np.abs(sq[:, 2:] - size).max())


def print_row(spec: str, views: int, rng: np.random.Generator, folder: Path) -> str:
    sheet = layout_sheet(spec, "A4")
    svg = svg_text(sheet)
    w, h = sheet.paper_mm
    m = re.search(r'width="([\d.]+)mm" height="([\d.]+)mm"', svg)
    media = re.search(rb"/MediaBox \[0 0 (\S+) (\S+)\]", pdf_bytes(sheet))
    assert m is not None and media is not None
    page_err = max(
        abs(float(m[1]) - w), abs(float(m[2]) - h),
        abs(float(media[1]) * 25.4 / 72 - w), abs(float(media[2]) * 25.4 / 72 - h),
    )  # fmt: skip
    size, size_err = size_error(sheet, svg_rects(svg))
    raster = chromium_raster(svg, (w, h), folder)
    printed = re.search(r">--board (\S+)</text>", svg)
    assert printed is not None
    read = parse_board(printed[1])
    cv2.imwrite(str(folder / "page.png"), np.rint(raster).astype(np.uint8))
    (det,) = detect_board([folder / "page.png"], read, workers=1)
    obj = 1000 * read.object_points[det.ids, :2]
    scale = similarity_scale(obj, (det.image_points + 0.5) / PX_MM)
    extent = float(np.ptp(obj, axis=0).max())
    errs: list[np.ndarray] = []
    found = 0
    for _ in range(views):
        axis = rng.normal(size=3) * [1, 1, 0]
        tilt = np.radians(rng.uniform(20, 35)) * axis / np.linalg.norm(axis)
        face = FACING if read.kind in ("aprilgrid", "marker") else np.eye(3)
        R = face @ matrix_from_rotvec(tilt) @ matrix_from_rotvec([0, 0, rng.uniform(-0.5, 0.5)])
        centre = read.object_points.mean(axis=0)
        T = transform_from(R, np.array([0, 0, 2e-3 * extent]) - R @ centre)
        cv2.imwrite(str(folder / "view.png"), camera_view(raster, sheet, T))
        (seen,) = detect_board([folder / "view.png"], read, workers=1)
        if not seen.found:
            continue
        found += 1
        truth = project(read.object_points @ T[:3, :3].T + T[:3, 3], VIEW_K, np.zeros(5))
        errs.append(np.linalg.norm(seen.image_points - truth[seen.ids], axis=1))
    e = np.concatenate(errs) if errs else np.array([np.nan])
    return (
        f"| `{spec}` | {sheet.paper} | {page_err:.4f} | {size} | {size_err:.4f} | "
        f"{scale:.6f} ({abs(scale - 1) * extent:.4f} mm over {extent:.0f} mm) | "
        f"{found}/{views} | {np.sqrt(np.mean(e**2)):.3f} | {e.max():.3f} |"
    )


def part_print(args: argparse.Namespace) -> None:
    print("## Printed boards (A4)\n")
    print(
        "| SPEC | paper | page size error (mm) | square (mm) | square error (mm) | "
        "raster scale (error) | views detected | corner RMS (px) | corner max (px) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    rng = np.random.default_rng(args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        for spec in PRINTED[3:4] if args.smoke else PRINTED:
            print(print_row(spec, args.views, rng, Path(tmp)), flush=True)
    print()


# ---------------------------------------------------------------------------------------------
# part 2: one tag, eye-to-hand


def stations(n: int, side: float, rng: np.random.Generator) -> np.ndarray:
    """T_cam_marker (n, 4, 4): 0.5-1.5 m away, inside the image with a margin, up to 40 degrees
    from facing the camera, any roll."""
    out: list[np.ndarray] = []
    corners = parse_board(f"marker:DICT_APRILTAG_36h11:0:{side}").object_points * 1.6
    w, h = CAMERA.image_size
    while len(out) < n:
        z = rng.uniform(0.5, 1.5)
        u, v = rng.uniform(80, w - 80), rng.uniform(80, h - 80)
        ray = np.linalg.solve(CAMERA.K, [u, v, 1.0])
        axis = rng.normal(size=3)
        tilt = np.radians(40) * np.sqrt(rng.uniform()) * axis / np.linalg.norm(axis)
        roll = matrix_from_rotvec([0, 0, rng.uniform(-np.pi, np.pi)])
        T = transform_from(matrix_from_rotvec(tilt) @ FACING @ roll, ray * z)
        p = corners @ T[:3, :3].T + T[:3, 3]
        uv = project(p, CAMERA.K, CAMERA.dist)
        normal = T[:3, 2]
        if (
            np.all((uv > 10) & (uv < [w - 10, h - 10]))
            and np.dot(normal, -T[:3, 3]) > np.cos(np.radians(60)) * z
        ):
            out.append(T)
    return np.stack(out)


def eye_to_hand_set(seed: int, n: int, folder: Path) -> dict:
    rng = np.random.default_rng(seed)
    side = float(np.round(rng.uniform(0.04, 0.06), 4))
    spec = f"marker:DICT_APRILTAG_36h11:{int(rng.integers(0, 587))}:{side}"
    board = parse_board(spec)
    C = stations(n, side, rng)
    offset = rng.normal(size=3)
    X = transform_from(
        matrix_from_rotvec(rng.normal(size=3)), 0.08 * offset / np.linalg.norm(offset)
    )
    Y = transform_from(matrix_from_rotvec([np.pi, 0, 0]), [0.6, 0.0, 1.2])  # T_base_cam
    G_true = Y @ C @ transform_inverse(X)
    noise = Noise(0.01, 0.05)
    G = add_noise(
        G_true, np.radians(noise.robot_rotation_deg), noise.robot_translation_mm / 1e3, rng
    )
    paths = []
    for k, T in enumerate(C):
        image = render_camera_view(board, CAMERA, T, noise=ImageNoise(), rng=rng)
        path = folder / f"image_{k:03d}.png"
        cv2.imwrite(str(path), image)
        paths.append(path)
    return {"spec": spec, "board": board, "C": C, "X": X, "G": G, "paths": paths}


def opencv_poses_single(paths: list[Path], board, refinement: int) -> tuple[list, list, list]:
    """Per image: T_cam_target of IPPE_SQUARE's pose (or None), and the corner errors source."""
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, board.markers[0].dictionary))
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = refinement
    detector = cv2.aruco.ArucoDetector(dictionary, params)
    obj = board.object_points
    poses, corners, kept = [], [], []
    for k, path in enumerate(paths):
        gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        found, ids, _ = detector.detectMarkers(gray)
        if ids is None or board.markers[0].marker_id not in ids.ravel():
            continue
        c = np.asarray(found[list(ids.ravel()).index(board.markers[0].marker_id)], dtype=np.float64)
        c = c.reshape(4, 2)
        ok, rvec, tvec = cv2.solvePnP(obj, c, CAMERA.K, CAMERA.dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        if ok:
            poses.append(transform_from(matrix_from_rotvec(rvec.ravel()), tvec.ravel()))
            corners.append(c)
            kept.append(k)
    return poses, corners, kept


def true_corners(s: dict) -> np.ndarray:
    obj = s["board"].object_points
    return np.stack([project(obj @ T[:3, :3].T + T[:3, 3], CAMERA.K, CAMERA.dist) for T in s["C"]])


def run_set(seed: int, n: int) -> dict:
    out: dict = {"X": {}, "corner_px": {}, "flips": {}}
    with tempfile.TemporaryDirectory() as tmp:
        s = eye_to_hand_set(seed, n, Path(tmp))
        truth = true_corners(s)
        for name, refinement in REFINEMENTS.items():
            poses, corners, kept = opencv_poses_single(s["paths"], s["board"], refinement)
            T = np.stack(poses)
            wrong = rotation_distance(T, s["C"][kept]) > np.radians(5)
            out["flips"][f"OpenCV {name}"] = (int(np.count_nonzero(wrong)), len(kept))
            out["corner_px"][f"ArucoDetector {name}"] = np.linalg.norm(
                np.stack(corners) - truth[kept], axis=-1
            ).ravel()
            for method, X in opencv_X(s["G"][kept], T, "eye-to-hand").items():
                out["X"][f"OpenCV {name} + {method}"] = errors(X, s["X"])
        cal = calibrate_from_images(
            s["G"], s["paths"], s["board"], intrinsics=CAMERA, setup="eye-to-hand", workers=1
        )
        out["X"]["ours"] = errors(cal.X, s["X"])
        dets = detect_board(s["paths"], s["board"], workers=1)
        out["corner_px"]["ours (edges)"] = np.concatenate(
            [
                np.linalg.norm(d.image_points - truth[k][d.ids], axis=-1)
                for k, d in enumerate(dets)
                if d.found
            ]
        )
        used = [r for r in cal.images if r.used]
        T_ours = np.stack([r.T_cam_target for r in used])
        index = [k for k, r in enumerate(cal.images) if r.used]
        wrong = rotation_distance(T_ours, s["C"][index]) > np.radians(5)
        out["flips"]["ours"] = (int(np.count_nonzero(wrong)), len(used))
        out["spec"] = s["spec"]
    return out


def part_marker(args: argparse.Namespace) -> None:
    sets, n = (1, 5) if args.smoke else (args.sets, args.images)
    print(f"## One tag, eye-to-hand: X error over {sets} sets of {n} views\n")
    X: dict[str, list[tuple[float, float]]] = defaultdict(list)
    corners: dict[str, list[np.ndarray]] = defaultdict(list)
    flips: dict[str, list[tuple[int, int]]] = defaultdict(list)
    start = time.perf_counter()
    for k in range(sets):
        r = run_set(args.seed + k, n)
        for key, v in r["X"].items():
            X[key].append(v)
        for key, v in r["corner_px"].items():
            corners[key].append(v)
        for key, v in r["flips"].items():
            flips[key].append(v)
        print(f"set {k + 1}/{sets} {r['spec']}: ours {r['X']['ours'][1]:.2f} mm "
              f"({time.perf_counter() - start:.0f} s)", file=sys.stderr, flush=True)  # fmt: skip
    med = {key: np.median(np.array(v), axis=0) for key, v in X.items()}
    p90 = {key: np.percentile(np.array(v), 90, axis=0) for key, v in X.items()}
    cv_keys = [key for key in X if key != "ours"]
    best_r = min(cv_keys, key=lambda key: med[key][0])
    best_t = min(cv_keys, key=lambda key: med[key][1])
    print(
        "| pipeline | rotation median (deg) | rotation p90 | translation median (mm) "
        "| translation p90 |"
    )
    print("|---|---|---|---|---|")
    for key in sorted(X, key=lambda key: med[key][1]):
        mark = " (best OpenCV, translation)" if key == best_t else ""
        mark += " (best OpenCV, rotation)" if key == best_r else ""
        print(f"| {key}{mark} | {med[key][0]:.3f} | {p90[key][0]:.3f} | {med[key][1]:.2f} | "
              f"{p90[key][1]:.2f} |")  # fmt: skip
    print()
    ratio_r, ratio_t = med["ours"][0] / med[best_r][0], med["ours"][1] / med[best_t][1]
    print(f"ours / best OpenCV, median: rotation {ratio_r:.2f} ({best_r}), "
          f"translation {ratio_t:.2f} ({best_t})\n")  # fmt: skip
    print("| views | wrong IPPE pose (> 5 deg from the truth) |")
    print("|---|---|")
    for key, v in flips.items():
        wrong, total = np.sum(np.array(v), axis=0)
        print(f"| {key} | {wrong} of {total} ({100 * wrong / max(total, 1):.0f}%) |")
    print()
    print("| corner detector | corners | RMS (px) | median (px) | p90 (px) |")
    print("|---|---|---|---|---|")
    for key, v in corners.items():
        e = np.concatenate(v)
        print(f"| {key} | {len(e)} | {np.sqrt(np.mean(e**2)):.3f} | {np.median(e):.3f} | "
              f"{np.percentile(e, 90):.3f} |")  # fmt: skip
    print()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--part", nargs="+", choices=("print", "marker"), default=["print", "marker"]
    )
    parser.add_argument("--sets", type=int, default=10)
    parser.add_argument("--images", type=int, default=20)
    parser.add_argument("--views", type=int, default=5, help="camera views of each raster")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--smoke", action="store_true", help="a quick pass (a test)")
    args = parser.parse_args()
    if args.smoke:
        args.views = 1
    start = time.perf_counter()
    if "print" in args.part:
        part_print(args)
    if "marker" in args.part:
        part_marker(args)
    print(f"({time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
