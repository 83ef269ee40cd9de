"""The bound of ``benchmarks/rendered_sets.py`` (the corner model's covariance at the truth):
evaluated at the truth, the covariance of the model's estimate under the noise it assumes, and
its expected median errors; the script's bound row on one small set."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from conftest import REPO
from test_benchmarks import run_benchmark

pytest.importorskip("cv2")
sys.path.insert(0, str(REPO / "benchmarks"))  # the script's own imports (real_arms, real_data)
rendered_sets = pytest.importorskip("rendered_sets")

from handeye.estimation.reprojection import Corners  # noqa: E402
from handeye.geometry import tangent_difference  # noqa: E402
from handeye.sim import Noise  # noqa: E402
from handeye.sim.images import render_image_set  # noqa: E402
from handeye.sim.trajectories import add_noise  # noqa: E402

NOISE = Noise(0.005, 0.02)


@pytest.fixture(scope="module")
def small_set(tmp_path_factory):
    """Six rendered views of the 9x6 chessboard, eye-to-hand, and their detections."""
    from handeye.vision import detect_board, parse_board

    board = parse_board(rendered_sets.BOARDS[0])
    folder = tmp_path_factory.mktemp("bound")
    rs = render_image_set(folder, 6, board=board, setup="eye-to-hand", robot_noise=NOISE, rng=7)
    return rs, detect_board(folder, board, workers=1)


def test_the_bound_is_evaluated_at_the_truth(small_set) -> None:
    rs, dets = small_set
    corners, err = rendered_sets.true_corners(rs, dets)
    found = np.array([d.found for d in dets])
    assert found.sum() >= 5 and len(corners) == sum(len(d.image_points) for d in dets if d.found)
    sigma = float(np.sqrt(np.mean(err * err)))
    assert 0.02 < sigma < 0.3  # the detector's error, pixels per coordinate
    fit = rendered_sets.model_fit(
        rs, rs.true_T_base_gripper[found], corners, sigma, NOISE, max_iterations=0
    )
    assert fit.chain_rms_px < 1e-6  # the true chain projects the corners onto themselves
    cov = rendered_sets.bound_covariance(rs, corners, found, sigma, NOISE)
    np.testing.assert_array_equal(cov, fit.covariance)
    assert cov.shape == (12 + 9, 12 + 9)  # X, Y and (fx, fy, cx, cy, k1, k2, p1, p2, k3)
    held = rendered_sets.bound_covariance(rs, corners, found, sigma, NOISE, refine_intrinsics=False)
    # unknown intrinsics cannot make X better known; at most as well as with them known
    assert np.all(np.linalg.eigvalsh(cov[:6, :6] - held[:6, :6]) > -1e-12 * np.trace(cov[:6, :6]))
    # twice the pixel noise: the corners' share of the information is a quarter
    wider = rendered_sets.bound_covariance(rs, corners, found, 2 * sigma, NOISE)
    assert np.trace(wider[:6, :6]) > 1.5 * np.trace(cov[:6, :6])


def test_the_bound_is_the_covariance_of_the_estimate_under_its_noise(small_set) -> None:
    """Corners at their true projections plus white noise, the robot poses with the white noise
    of the simulation: the model's estimates scatter as the bound says (the mean of the
    whitened squared error of X's six coordinates is 6, within its spread over 40 draws)."""
    rs, dets = small_set
    corners, _ = rendered_sets.true_corners(rs, dets)
    found = np.array([d.found for d in dets])
    sigma = 0.08
    cov = rendered_sets.bound_covariance(rs, corners, found, sigma, NOISE)[:6, :6]
    info = np.linalg.inv(cov)
    rng = np.random.default_rng(3)
    G_true = rs.true_T_base_gripper[found]
    chi2 = []
    for _ in range(40):
        noisy = Corners(
            corners.image,
            corners.object_points,
            corners.image_points + sigma * rng.standard_normal(corners.image_points.shape),
        )
        G = add_noise(G_true, np.radians(NOISE.robot_rotation_deg), 1e-3 * 0.02, rng)
        fit = rendered_sets.model_fit(rs, G, noisy, sigma, NOISE)
        e = tangent_difference(rs.X, fit.X)
        chi2.append(float(e @ info @ e))
    # E = 6, sd of the mean of 40 chi2(6) values: sqrt(12 / 40) = 0.55
    assert 4.5 < np.mean(chi2) < 7.8, np.mean(chi2)


def test_expected_errors_of_an_isotropic_gaussian() -> None:
    """The norm of an isotropic 3-d Gaussian is Maxwell: median 1.5382 sigma, p90 2.5003 sigma."""
    s_rot, s_t = np.radians(0.01), 0.02e-3
    cov = np.diag([s_rot**2] * 3 + [s_t**2] * 3)
    med_r, med_t, p90_r, p90_t = rendered_sets.expected_errors(cov, np.random.default_rng(0))
    assert med_r == pytest.approx(1.5382 * 0.01, rel=0.02)
    assert med_t == pytest.approx(1.5382 * 0.02, rel=0.02)
    assert p90_r == pytest.approx(2.5003 * 0.01, rel=0.03)
    assert p90_t == pytest.approx(2.5003 * 0.02, rel=0.03)


def test_the_bound_row_of_the_script() -> None:
    out = run_benchmark(
        "rendered_sets.py", "--sets", "1", "--images", "6", "--workers", "1", "--bound-only",
        "--setups", "eye-to-hand", "--boards", rendered_sets.BOARDS[0], "--check-bound", "8",
        "--subpix", "5",
    )  # fmt: skip
    row = next(line for line in out.splitlines() if line.startswith(f"| {rendered_sets.BOUND} |"))
    cells = [float(c) for c in row.strip("|").split("|")[1:]]
    assert 0 < cells[0] < 0.2 and 0 < cells[2] < 0.5  # deg, mm: a bound, not a failure
    assert "corner noise measured" in out and "cornerSubPix, half-window 5 px" in out
    chi2 = float(out.split("mean e^T C^-1 e ")[1].split()[0])
    assert 1.0 < chi2 < 15.0  # 6 on average; 8 draws
