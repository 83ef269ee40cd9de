"""Several cameras on one robot: the joint estimate (:func:`handeye.calibrate_cameras`), its
camera-to-camera covariance, missing views, the rig simulator and the pose files' missing rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import handeye
from handeye import io
from handeye.cameras import relative_covariance
from handeye.estimation.cameras import block_layout
from handeye.geometry import (
    matrix_from_rotvec,
    rotvec_from_matrix,
    transform_from,
    transform_inverse,
)
from handeye.sim import Noise
from handeye.sim.cameras import SimulatedCameras, simulate_cameras, simulate_cameras_on_arm


def tangent(T: np.ndarray, T_ref: np.ndarray) -> np.ndarray:
    """``(log(R R_ref^T), t - t_ref)``: T in the left tangent of T_ref."""
    return np.concatenate(
        [rotvec_from_matrix(T[:3, :3] @ T_ref[:3, :3].T), T[:3, 3] - T_ref[:3, 3]]
    )


def retract(T: np.ndarray, d: np.ndarray) -> np.ndarray:
    return transform_from(matrix_from_rotvec(d[:3]) @ T[:3, :3], T[:3, 3] + d[3:])


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
def test_the_joint_fit_recovers_the_rig_with_a_shared_block(setup: str) -> None:
    d = simulate_cameras(25, 3, setup=setup, rng=4, missing=0.1)
    r = handeye.calibrate_cameras(d.T_base_gripper, list(d.T_cam_target), setup=setup)
    assert r.fit.report.converged
    shared = "Y" if setup == "eye-in-hand" else "X"
    est = getattr(r.fit, shared)
    assert np.array_equal(est[0], est[1]) and np.array_equal(est[0], est[2])  # one block
    for c in range(3):
        e = tangent(r.cameras[c].X, d.X[c]), tangent(r.cameras[c].Y, d.Y[c])
        assert np.linalg.norm(e[0][3:]) < 3e-3 and np.linalg.norm(e[1][3:]) < 3e-3
        assert np.array_equal(r.seen[c], d.seen[c])
        assert r.used[c].sum() <= d.seen[c].sum()
        err = tangent(d.T_cam0_cam[c], r.T_cam0_cam[c])
        if c == 0:
            assert np.allclose(r.T_cam0_cam[0], np.eye(4)) and not r.covariance_cam0_cam[0].any()
            continue
        chi2 = err @ np.linalg.inv(r.covariance_cam0_cam[c]) @ err
        assert chi2 < 30.0, chi2  # within the intervals (chi2 with 6 dof: 99.99% below 27.9)
    assert r.X is r.cameras[0].X and r.calibration is r.cameras[0]
    assert "cameras" in str(r)


def test_the_joint_fit_is_more_accurate_than_each_camera_alone() -> None:
    """Over seeded sets, the RMS translation error of each camera's X, joint vs alone (the
    Cramer-Rao bounds of this design allow about 0.8 with three cameras)."""
    joint, alone = [], []
    for seed in range(8):
        d = simulate_cameras(15, 3, rng=100 + seed)
        r = handeye.calibrate_cameras(d.T_base_gripper, list(d.T_cam_target))
        joint.append([np.linalg.norm(r.cameras[c].X[:3, 3] - d.X[c][:3, 3]) for c in range(3)])
        alone.append([np.linalg.norm(r.alone[c].X[:3, 3] - d.X[c][:3, 3]) for c in range(3)])
    ratio = np.sqrt(np.mean(np.square(joint)) / np.mean(np.square(alone)))
    assert ratio < 0.95, ratio


def test_relative_covariance_is_the_first_order_propagation() -> None:
    """``Z = A^-1 B``: the Jacobians of the module docstring against finite differences."""
    rng = np.random.default_rng(0)
    A = transform_from(matrix_from_rotvec(rng.normal(size=3)), rng.normal(size=3))
    B = transform_from(matrix_from_rotvec(rng.normal(size=3)), rng.normal(size=3))
    Z = transform_inverse(A) @ B
    h, J = 1e-6, np.zeros((6, 12))
    for j in range(12):
        d = np.zeros(12)
        d[j] = h
        Zp = transform_inverse(retract(A, d[:6])) @ retract(B, d[6:])
        J[:, j] = tangent(Zp, Z) / h
    M = rng.normal(size=(12, 12))
    cov = M @ M.T
    expected = J @ cov @ J.T
    got = relative_covariance(A, B, cov[:6, :6], cov[:6, 6:], cov[6:, 6:])
    assert np.allclose(got, expected, rtol=1e-4, atol=1e-6 * np.abs(expected).max())


def test_separate_targets_give_a_block_per_transform() -> None:
    assert block_layout(2, "Y")[2] == 3 and block_layout(2, "X")[2] == 3
    x, y, n = block_layout(3, None)
    assert n == 6 and list(x) == [0, 2, 4] and list(y) == [1, 3, 5]
    d = simulate_cameras(20, 2, rng=5)
    r = handeye.calibrate_cameras(d.T_base_gripper, list(d.T_cam_target), shared_target=False)
    assert not np.array_equal(r.fit.Y[0], r.fit.Y[1])  # two boards: two estimates
    assert np.linalg.norm(r.cameras[1].X[:3, 3] - d.X[1][:3, 3]) < 3e-3


def test_given_noise_is_used_and_not_estimated() -> None:
    d = simulate_cameras(15, 2, rng=6)
    model = Noise.typical().model()
    r = handeye.calibrate_cameras(d.T_base_gripper, list(d.T_cam_target), noise=model)
    assert np.allclose(r.fit.robot_noise, model.as_array()[:2])
    assert np.allclose(r.fit.camera_noise, model.as_array()[2:])
    assert r.cameras[1].noise is not None and r.cameras[1].noise.source == "given"


def test_missing_views_and_their_errors() -> None:
    d = simulate_cameras(12, 2, rng=7)
    G, (C0, C1) = d.T_base_gripper, d.T_cam_target
    C1 = C1.copy()
    C1[[2, 5]] = np.nan
    r = handeye.calibrate_cameras(G, [C0, C1], names=["left", "right"])
    assert list(np.flatnonzero(~r.seen[1])) == [2, 5] and r.seen[0].all()
    assert r.cameras[1].n_poses == r.used[1].sum() <= 10
    with pytest.raises(handeye.InputError, match=r"camera 1 \(right\): 11 poses, the robot has 12"):
        handeye.calibrate_cameras(G, [C0, C1[:11]], names=["left", "right"])
    bad = C1.copy()
    bad[3, 0, 0] = np.nan
    with pytest.raises(handeye.InputError, match=r"camera 1 \(camera1\) pose 3: partly NaN"):
        handeye.calibrate_cameras(G, [C0, bad])
    few = np.full_like(C1, np.nan)
    few[:2] = C1[:2]
    with pytest.raises(handeye.InputError, match="saw 2 poses; at least 3"):
        handeye.calibrate_cameras(G, [C0, few])
    with pytest.raises(handeye.InputError, match="at least 2 cameras"):
        handeye.calibrate_cameras(G, [C0])
    with pytest.raises(handeye.InputError, match="distinct camera names"):
        handeye.calibrate_cameras(G, [C0, C1], names=["a", "a"])


def test_the_json_result_keeps_camera_0_on_top() -> None:
    d = simulate_cameras(12, 2, setup="eye-to-hand", rng=8)
    r = handeye.calibrate_cameras(
        d.T_base_gripper, list(d.T_cam_target), setup="eye-to-hand", names=["top", "side"]
    )
    out = r.to_dict()
    assert out["X"] == r.cameras[0].to_dict()["X"] and out["Y"]["child"] == "top"
    assert [c["name"] for c in out["cameras"]] == ["top", "side"]
    rel = out["cameras"][1]["T_cam0_cam"]
    assert (rel["parent"], rel["child"]) == ("top", "side")
    assert set(rel) == set(out["X"]) and len(rel["std_translation_mm"]) == 3
    assert out["cameras"][1]["Y"]["child"] == "side"


def test_the_rig_simulator_holds_its_chains() -> None:
    for setup in ("eye-in-hand", "eye-to-hand"):
        d = simulate_cameras(6, 3, setup=setup, noise=Noise.none(), rng=9, missing=0.3)
        on_arm = simulate_cameras_on_arm(
            "ur5e",
            6,
            3,
            setup=setup,
            rng=9,
            missing=0.3,
            camera_rotation_deg=0.0,
            camera_translation_mm=0.0,
        )
        assert not np.allclose(on_arm.T_base_gripper, on_arm.true_T_base_gripper, atol=1e-5)
        check_chains(d)
        check_chains(on_arm)


def check_chains(d: SimulatedCameras) -> None:
    """``true_T_base_gripper X_c T_cam_target_c = Y_c`` (or ``G X_c = Y_c C_c``) per camera,
    missing views all NaN, and ``T_cam0_cam`` the camera's transform from camera 0's."""
    G, own = d.true_T_base_gripper, (d.X if d.setup == "eye-in-hand" else d.Y)
    for c in range(len(d.X)):
        seen = d.seen[c]
        assert seen.sum() >= 3 and np.isnan(d.T_cam_target[c][~seen]).all()
        C = d.T_cam_target[c][seen]
        lhs = G[seen] @ d.X[c] @ C if d.setup == "eye-in-hand" else G[seen] @ d.X[c]
        rhs = d.Y[c] if d.setup == "eye-in-hand" else d.Y[c] @ C
        assert np.allclose(lhs, rhs, atol=1e-9)
        assert np.allclose(own[0] @ d.T_cam0_cam[c], own[c])


def test_a_row_of_nan_is_a_missing_view(tmp_path: Path) -> None:
    path = tmp_path / "camera.csv"
    path.write_text(
        "x,y,z,qw,qx,qy,qz\n0.1,0,0.5,1,0,0,0\nnan,nan,nan,nan,nan,nan,nan\n0,0.1,0.4,0,1,0,0\n"
    )
    poses = io.read_poses(path, missing=True)
    assert np.isnan(poses.poses[1]).all() and np.isfinite(poses.poses[[0, 2]]).all()
    with pytest.raises(handeye.InputError, match="line 3: column 'x' is not finite"):
        io.read_poses(path)  # a single camera: still an error
    path.write_text("x,y,z,qw,qx,qy,qz\n0.1,0,0.5,1,0,0,0\nnan,0,0,1,0,0,0\n")
    with pytest.raises(handeye.InputError, match="line 3"):
        io.read_poses(path, missing=True)  # partly nan
    path.write_text("x,y,z,qw,qx,qy,qz\nnan,nan,nan,nan,nan,nan,nan\n")
    with pytest.raises(handeye.InputError, match="every pose is missing"):
        io.read_poses(path, missing=True)


def test_a_camera_whose_motions_are_degenerate_is_named() -> None:
    """Every robot rotation about one axis: X is not determined, and the error says which
    camera."""
    rng = np.random.default_rng(3)
    angles = rng.uniform(-1.5, 1.5, 10)
    R = matrix_from_rotvec(np.outer(angles, [0, 0, 1.0]))
    t = np.column_stack([rng.uniform(0.3, 0.7, 10), rng.uniform(-0.3, 0.3, 10), np.full(10, 0.4)])
    G = transform_from(R, t)
    d = simulate_cameras(10, 2, rng=3)
    C = [transform_inverse(d.X[c]) @ transform_inverse(G) @ d.Y[c] for c in range(2)]
    C = [retract_all(T, 1e-3, rng) for T in C]
    with pytest.raises(handeye.DegenerateMotionError, match="camera camera0: its motions"):
        handeye.calibrate_cameras(G, C)
    with pytest.raises(handeye.InputError, match=r"camera 1 \(camera1\): expected poses of shape"):
        handeye.calibrate_cameras(G, [C[0], C[1][:, :3]])


def retract_all(T: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    return np.stack([retract(Ti, sigma * rng.normal(size=6)) for Ti in T])
