"""The equidistant (fisheye) camera model through the image pipeline: projection and Jacobians,
files, calibration by held-out evidence, PnP on rays, the corner refinement, the renderer."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import handeye
from handeye.errors import InputError
from handeye.estimation.reprojection import Corners, chain_reprojection, refine_reprojection
from handeye.geometry import matrix_from_rotvec, transform_from
from handeye.geometry.camera import (
    equidistant_rays,
    intrinsic_vector,
    project,
    project_with_jacobians,
    split_intrinsics,
)
from handeye.sim import Noise, add_noise, simulate
from helpers import assert_transforms_close

cv2 = pytest.importorskip("cv2", reason="OpenCV is a test dependency")

from handeye.vision import (  # noqa: E402 - after the OpenCV check
    Detection,
    Intrinsics,
    calibrate_intrinsics,
    parse_board,
    read_intrinsics,
    solve_ippe,
    write_intrinsics,
)

FISH = "equidistant"
K = np.array([[300.0, 0.0, 515.3], [0.0, 301.0, 381.2], [0.0, 0.0, 1.0]])
D = np.array([0.03, -0.01, 0.002, -0.0003])
SIZE = (1024, 768)
BOARD = parse_board("chessboard:9x6:0.03")


def points(rng: np.random.Generator, m: int = 60) -> np.ndarray:
    """Camera-frame points in every direction up to 100 degrees from the axis, the axis itself
    and a point just off it."""
    theta = rng.uniform(0.0, np.radians(100.0), m)
    phi = rng.uniform(0.0, 2 * np.pi, m)
    r = rng.uniform(0.3, 2.0, m)
    p = r[:, None] * np.stack(
        [np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1
    )
    return np.vstack([p, [[0.0, 0.0, 1.0], [1e-9, -2e-9, 0.5], [1e-4, 2e-4, 1.0]]])


def test_projection_matches_cv2_fisheye_in_front_of_the_camera() -> None:
    p = points(np.random.default_rng(0))
    front = p[p[:, 2] > 0]
    uv = project(front, K, D, FISH)
    ref = cv2.fisheye.projectPoints(front.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)[0]
    np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-9)


def test_jacobians_match_finite_differences_everywhere() -> None:
    p = points(np.random.default_rng(1))  # beyond 90 degrees and on the axis too
    uv, Jp, Ji = project_with_jacobians(p, K, D, FISH)
    assert np.isfinite(uv).all() and np.isfinite(Jp).all() and np.isfinite(Ji).all()
    h = 1e-6
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        numeric = (project(p + d, K, D, FISH) - project(p - d, K, D, FISH)) / (2 * h)
        np.testing.assert_allclose(Jp[:, :, k], numeric, rtol=1e-6, atol=1e-4)
    theta = intrinsic_vector(K, D)
    for k in range(8):
        d = np.zeros(8)
        d[k] = h
        a = project(p, *split_intrinsics(theta + d), FISH)
        b = project(p, *split_intrinsics(theta - d), FISH)
        np.testing.assert_allclose(Ji[:, :, k], (a - b) / (2 * h), rtol=1e-6, atol=1e-4)
    # on the axis the equidistant camera is the pinhole one
    np.testing.assert_allclose(Jp[-3], [[300.0, 0, 0], [0, 301.0, 0]], atol=1e-9)


def test_rays_invert_the_projection_and_match_cv2_within_90_degrees() -> None:
    p = points(np.random.default_rng(2))
    rays = equidistant_rays(project(p, K, D, FISH), K, D)
    np.testing.assert_allclose(rays, p / np.linalg.norm(p, axis=1, keepdims=True), atol=1e-10)
    front = p[p[:, 2] > 0.2 * np.linalg.norm(p, axis=1)]
    uv = project(front, K, D, FISH).reshape(-1, 1, 2)
    normalized = cv2.fisheye.undistortPoints(uv, K, D).reshape(-1, 2)
    np.testing.assert_allclose(normalized, front[:, :2] / front[:, 2:], rtol=1e-5, atol=1e-6)


def test_an_unknown_model_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown camera model 'fisheye'"):
        project(np.ones((1, 3)), K, D, "fisheye")
    with pytest.raises(ValueError, match="4 coefficients"):
        project(np.ones((1, 3)), K, np.zeros(5), FISH)


# --- files ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "fmt"), [("c.json", None), ("c.yaml", None), ("c.yaml", "ros")])
def test_files_round_trip_the_equidistant_model(tmp_path: Path, name: str, fmt: str | None) -> None:
    intr = Intrinsics(K, D, SIZE, FISH)
    path = write_intrinsics(intr, tmp_path / name, format=fmt)
    text = path.read_text()
    assert "equidistant" in text
    back = read_intrinsics(path)
    assert back.model == FISH and back.image_size == SIZE
    np.testing.assert_allclose(back.K, K)
    np.testing.assert_allclose(back.dist, D)


def test_fisheye_name_and_ros_camera_info_are_read(tmp_path: Path) -> None:
    (tmp_path / "cv.yaml").write_text(
        "%YAML:1.0\n---\nimage_width: 1024\nimage_height: 768\n"
        "camera_matrix: !!opencv-matrix\n  rows: 3\n  cols: 3\n  dt: d\n"
        "  data: [300., 0., 515.3, 0., 301., 381.2, 0., 0., 1.]\n"
        "distortion_coefficients: !!opencv-matrix\n  rows: 1\n  cols: 4\n  dt: d\n"
        "  data: [0.03, -0.01, 0.002, -0.0003]\ndistortion_model: fisheye\n"
    )
    assert read_intrinsics(tmp_path / "cv.yaml").model == FISH
    (tmp_path / "ros.yaml").write_text(
        "image_width: 1024\nimage_height: 768\ncamera_name: wide\n"
        "camera_matrix:\n  rows: 3\n  cols: 3\n  data: [300, 0, 515.3, 0, 301, 381.2, 0, 0, 1]\n"
        "distortion_model: equidistant\n"
        "distortion_coefficients:\n  rows: 1\n  cols: 4\n  data: [0.03, -0.01, 0.002, -0.0003]\n"
    )
    ros = read_intrinsics(tmp_path / "ros.yaml")
    assert ros.model == FISH
    np.testing.assert_allclose(ros.dist, D)
    (tmp_path / "plain.yaml").write_text(
        (tmp_path / "ros.yaml").read_text().replace("distortion_model: equidistant\n", "")
    )
    assert read_intrinsics(tmp_path / "plain.yaml").model == "plumb_bob"  # k1 k2 p1 p2
    with pytest.raises(InputError, match="field 'dist' of model 'equidistant' needs 4"):
        Intrinsics(K, np.zeros(5), SIZE, FISH)


# --- PnP and calibration -------------------------------------------------------------------------


def view_pose(rng: np.random.Generator, off_axis_deg: float) -> np.ndarray:
    """A board pose facing the camera centre, its centre ``off_axis_deg`` from the axis."""
    a, phi = np.radians(off_axis_deg), rng.uniform(0, 2 * np.pi)
    d = np.array([np.sin(a) * np.cos(phi), np.sin(a) * np.sin(phi), np.cos(a)])
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d)
    turn = matrix_from_rotvec(axis / max(np.linalg.norm(axis), 1e-12) * a)
    R = turn @ matrix_from_rotvec(rng.normal(0.0, 0.3, 3))
    return transform_from(R, d * rng.uniform(0.3, 0.5) - R @ BOARD.object_points.mean(axis=0))


def fisheye_views(n: int, rng: np.random.Generator, noise_px: float) -> list[Detection]:
    dets: list[Detection] = []
    while len(dets) < n:
        T = view_pose(rng, rng.uniform(0.0, 88.0))
        p = BOARD.object_points @ T[:3, :3].T + T[:3, 3]
        uv = project(p, K, D, FISH)
        if not ((uv >= 5).all() and (uv < np.array(SIZE) - 5).all()):
            continue
        uv = uv + rng.normal(0.0, noise_px, uv.shape)
        dets.append(Detection(f"v{len(dets)}.png", BOARD.spec, True, uv, BOARD.ids, SIZE))
    return dets


@pytest.mark.parametrize("off_axis", [0.0, 60.0, 95.0])
def test_ippe_on_rays_recovers_the_pose_at_any_angle(off_axis: float) -> None:
    rng = np.random.default_rng(3)
    T = view_pose(rng, off_axis)
    o = BOARD.object_points
    uv = project(o @ T[:3, :3].T + T[:3, 3], K, D, FISH) + rng.normal(0, 0.05, (len(o), 2))
    cands = solve_ippe(o, uv, K, D, FISH)
    best = min(cands, key=lambda c: c.rms_px)
    assert len(cands) == 2 and best.rms_px < 0.1
    assert_transforms_close(best.T_cam_target, T, 2e-3, 2e-3)


def test_auto_picks_equidistant_for_a_wide_lens_by_held_out_views() -> None:
    dets = fisheye_views(12, np.random.default_rng(4), 0.1)
    intr = calibrate_intrinsics(dets, BOARD)  # model="auto": compare_models' held-out RMS
    assert intr.model == FISH and intr.std is not None
    std = intr.std_by_name()
    assert set(std) == {"fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"}
    truth = dict(zip(std, intrinsic_vector(K, D), strict=True))
    for name, value in zip(std, intrinsic_vector(intr.K, intr.dist), strict=True):
        assert abs(value - truth[name]) < 4 * std[name], (name, value, std[name])
    assert intr.rms == pytest.approx(0.1 * np.sqrt(2), rel=0.15)


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
def test_corner_refinement_with_the_equidistant_block(setup: str) -> None:
    d = simulate(10, setup=setup, rng=5, noise=Noise.none())
    rng = np.random.default_rng(5)
    o = BOARD.object_points - BOARD.object_points.mean(axis=0)
    uv = [project(o @ P[:3, :3].T + P[:3, 3], K, D, FISH) for P in d.true_T_cam_target]
    corners = Corners.from_views([o] * len(uv), uv)
    start = handeye.calibrate(
        d.T_base_gripper, add_noise(d.T_cam_target, 2e-3, 2e-3, rng), setup=setup, method="tsai"
    )
    fit = refine_reprojection(
        d.T_base_gripper,
        corners,
        K * np.array([[1.01, 1, 1], [1, 0.99, 1], [1, 1, 1]]),
        D * 0.8,
        start.X,
        start.Y,
        setup=setup,
        refine_intrinsics=True,
        pixel_sigma=0.1,
        model=FISH,
    )
    assert fit.model == FISH and fit.converged and fit.chain_rms_px < 1e-6
    assert_transforms_close(fit.X, d.X, 1e-8, 1e-8)
    np.testing.assert_allclose(fit.dist, D, atol=1e-7)
    err, _ = chain_reprojection(
        d.T_base_gripper, corners, fit.K, fit.dist, fit.X, fit.Y, setup=setup, model=FISH
    )
    assert np.abs(err).max() < 1e-6


def test_rendered_fisheye_views_put_the_corners_where_the_model_says(tmp_path: Path) -> None:
    from handeye.sim.images import ImageNoise, fisheye_camera, render_image_set
    from handeye.vision import detect_board

    camera = fisheye_camera(190.0)
    rs = render_image_set(
        tmp_path, 3, board="chessboard:9x6:0.03", intrinsics=camera, rng=7,
        image_noise=ImageNoise.none(), off_axis_deg=(60.0, 80.0),
    )  # fmt: skip
    assert (
        rs.intrinsics.model == FISH and read_intrinsics(tmp_path / "intrinsics.json").model == FISH
    )
    off_axis = np.degrees(
        np.arccos(rs.T_cam_target[:, 2, 3] / np.linalg.norm(rs.T_cam_target[:, :3, 3], axis=1))
    )
    assert np.all((off_axis > 55.0) & (off_axis < 85.0)), off_axis  # near the image edge
    dets = detect_board([str(p) for p in rs.image_paths], rs.board, workers=1)
    errors = [d.image_points - rs.corners[k][d.ids] for k, d in enumerate(dets) if d.found]
    assert len(errors) >= 2
    assert np.median(np.abs(np.concatenate(errors))) < 0.1  # pixels, against the model's truth


def test_the_report_names_the_fisheye_coefficients() -> None:
    from handeye.report.images import intrinsics_table

    html = intrinsics_table(Intrinsics(K, D, SIZE, FISH).to_dict())
    assert "equidistant, cv2.fisheye: k1, k2, k3, k4" in html and "p1, p2" not in html
    assert "p1, p2" in intrinsics_table(Intrinsics(K, np.zeros(5), SIZE).to_dict())


def test_fisheye_benchmark_smoke() -> None:
    from test_benchmarks import run_benchmark

    out = run_benchmark("fisheye.py", "--smoke")
    assert "### 190 deg, eye-in-hand: X error over 1 sets" in out, out[-2000:]
    assert "| ours |" in out and "| OpenCV DANIILIDIS |" in out
    assert "Ours chose the model {'equidistant': 1}" in out, out[-2000:]
    assert "| fx | 299.42 |" in out
