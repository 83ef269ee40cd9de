"""The model-adequacy figures of the image pipeline under a CORRECT model, on rendered sets.

``calibrate_from_images`` tests its corner model twice (``handeye.vision.models``): (a) the
corners through the chain against the model's prediction from their PnP fit (``ratio``, bound
``ADEQUACY_RATIO_BOUND``), and (b) the jackknife over images against the linearised covariance
(``uncertainty.adequacy.statistic``, bound ``image_adequacy_bound(k)``, which is the poses' bound
of ``handeye.estimation.uncertainty``). A bound is right when a correct model passes it in about
99% of sets. Here the model is correct: rendered images (``handeye.sim.render_image_set``,
640x480, the default ``ImageNoise``) with white robot noise (0.005 deg, 0.02 mm per axis), the
true camera given and the robot noise estimated (``robot_noise="estimated"``, ``scale="fixed"``).

Each rendered pool of ``--pool`` views is cut into subsets of k images (disjoint where the pool
allows, then random), for both boards and both setups; per k: the quantiles of the two figures
and the share of sets within the bounds, with the X error's Mahalanobis distance under the
reported covariance (chi-square(6) 95% quantile 3.55: the share within it is the coverage of the
95% ellipsoid).

``--projected`` replaces the rendering by the board's corners projected through the true camera
with white Gaussian noise (0.1 px): the corner model then holds exactly, which the rendered
corners (found by a detector in blurred, noisy images) only approximate.

Run: ``python benchmarks/image_adequacy.py [--pools 3] [--pool 24] [--sizes 8 12 24]
[--projected]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import defaultdict

import numpy as np

from handeye.geometry import rotvec_from_matrix
from handeye.geometry.camera import project
from handeye.sim import Noise, simulate
from handeye.sim.images import board_frame, render_image_set
from handeye.vision import Detection, Intrinsics, detect_board, parse_board
from handeye.vision.models import ADEQUACY_RATIO_BOUND, image_adequacy_bound
from handeye.vision.pipeline import calibrate_from_images

BOARDS = ("chessboard:8x5:0.02", "charuco:6x5:0.024:0.018:DICT_4X4_50")
SETUPS = ("eye-in-hand", "eye-to-hand")
#: A 640x480 camera with barrel distortion (as the small camera of the test suite).
CAMERA = Intrinsics(
    np.array([[560.0, 0.0, 322.0], [0.0, 558.0, 238.0], [0.0, 0.0, 1.0]]),
    np.array([-0.15, 0.05, 0.0005, -0.0004, 0.0]),
    (640, 480),
)
CHI2_6_95 = float(np.sqrt(12.5916))


def subsets(n: int, k: int, count: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``count`` subsets of k of n indices: disjoint blocks first, then random draws."""
    order = rng.permutation(n)
    out = [np.sort(order[i : i + k]) for i in range(0, n - k + 1, k)]
    while len(out) < count:
        out.append(np.sort(rng.choice(n, k, replace=False)))
    return out[:count]


def projected(
    board_spec: str, setup: str, n: int, seed: int
) -> tuple[np.ndarray, list, np.ndarray]:
    """Robot poses (white noise 0.005 deg, 0.02 mm), detections of corners projected with
    0.1 px white noise, and the true X (in the board's frame)."""
    board = parse_board(board_spec)
    d = simulate(n, setup=setup, rng=seed, noise=Noise(0.005, 0.02, 0.0, 0.0))
    S = board_frame(board)
    X = d.X if setup == "eye-in-hand" else d.X @ S
    rng = np.random.default_rng(seed)
    dets = []
    for k, T_k in enumerate(d.true_T_cam_target @ S):
        uv = project(board.object_points @ T_k[:3, :3].T + T_k[:3, 3], CAMERA.K, CAMERA.dist)
        uv = uv + rng.normal(0.0, 0.1, uv.shape)
        dets.append(Detection(f"v{k}.png", board.spec, True, uv, board.ids, CAMERA.image_size))
    return d.T_base_gripper, dets, X


def mahalanobis(cal, X_true: np.ndarray) -> float:
    e = np.concatenate(
        [rotvec_from_matrix(X_true[:3, :3] @ cal.X[:3, :3].T), X_true[:3, 3] - cal.X[:3, 3]]
    )
    return float(np.sqrt(e @ np.linalg.solve(cal.covariance_X, e)))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pools", type=int, default=3, help="rendered pools per board, setup")
    parser.add_argument("--pool", type=int, default=24, help="views per pool")
    parser.add_argument("--sizes", type=int, nargs="+", default=[8, 12, 24])
    parser.add_argument("--per-pool", type=int, default=6, help="subsets per pool and size")
    parser.add_argument("--projected", action="store_true", help="projected corners, no images")
    args = parser.parse_args()
    started = time.perf_counter()
    rows: dict[int, list[tuple[float, float, float, float]]] = defaultdict(list)
    for b, board in enumerate(BOARDS):
        for s, setup in enumerate(SETUPS):
            for pool in range(args.pools):
                seed = 5000 + 100 * b + 10 * s + pool
                if args.projected:
                    G_all, dets, X_true = projected(board, setup, args.pool, seed)
                else:
                    with tempfile.TemporaryDirectory(prefix="handeye-adequacy-") as tmp:
                        rs = render_image_set(
                            tmp,
                            args.pool,
                            board=board,
                            setup=setup,
                            intrinsics=CAMERA,
                            robot_noise=Noise(0.005, 0.02),
                            rng=seed,
                        )
                        dets = detect_board(tmp, board, workers=2)
                    G_all, X_true = rs.T_base_gripper, rs.X
                rng = np.random.default_rng(seed)
                for k in args.sizes:
                    count = 1 if k >= args.pool else args.per_pool
                    for idx in subsets(args.pool, k, count, rng):
                        cal = calibrate_from_images(
                            G_all[idx],
                            [dets[i] for i in idx],
                            board,
                            setup=setup,
                            intrinsics=CAMERA,
                            robot_noise="estimated",
                            scale="fixed",
                        )
                        u = cal.calibration.uncertainty
                        assert u is not None and cal.adequacy is not None
                        rows[k].append(
                            (u.statistic, u.bound, cal.adequacy.ratio, mahalanobis(cal, X_true))
                        )
                print(f"  {board} {setup} pool {pool} done", file=sys.stderr)
    kind = "projected corners (0.1 px white)" if args.projected else "rendered views"
    print(
        f"Correct model (white robot noise estimated, true camera), {args.pools} pools of "
        f"{args.pool} {kind} per board and setup ({time.perf_counter() - started:.0f} s)\n"
    )
    print(
        "| images | sets | jackknife statistic median | p99 | bound | within | "
        "chain/predicted ratio median | p99 | bound | within | X within 95% ellipsoid |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for k in sorted(rows):
        a = np.array(rows[k])
        print(
            f"| {k} | {len(a)} | {np.median(a[:, 0]):.2f} | {np.percentile(a[:, 0], 99):.2f} | "
            f"{image_adequacy_bound(k):.2f} | {np.mean(a[:, 0] <= a[:, 1]):.0%} | "
            f"{np.median(a[:, 2]):.2f} | {np.percentile(a[:, 2], 99):.2f} | "
            f"{ADEQUACY_RATIO_BOUND:.2f} | {np.mean(a[:, 2] <= ADEQUACY_RATIO_BOUND):.0%} | "
            f"{np.mean(a[:, 3] <= CHI2_6_95):.0%} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
