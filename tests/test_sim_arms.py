"""The simulated real arms (handeye.sim.arms): kinematics against reference numbers, inverse
kinematics, the error model, the pose sets of both setups, the CLI and the benchmark's smoke run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import REPO
from handeye.errors import InputError
from handeye.geometry import rotvec_from_matrix, transform_inverse
from handeye.sim import ARMS, ArmErrors, simulate_arm
from handeye.sim.arms import (
    END_PARAMETERS,
    Arm,
    KinematicError,
    draw_kinematic_error,
    inverse,
    sag,
    views,
)
from test_benchmarks import run_benchmark

#: Flange poses (rows 0-2 of T_base_gripper) computed with roboticstoolbox-python 1.5.0, not by
#: this package: UR5e with ``DHRobot`` of Universal Robots' standard DH table; Panda with the
#: toolbox's URDF model ``models.Panda`` (Franka's description), ``fkine(q, end="panda_link8")``;
#: iiwa 14 with ``DHRobot`` of the DH table of the module docstring (``DH``) and with the
#: toolbox's URDF model ``models.LBR`` (``URDF``; KUKA's description, whose links carry lateral
#: offsets of 0.44 mm that the DH table does not have).
REFERENCE = {
    "ur5e": (
        [0.1, -1.2, 1.4, -0.9, -1.6, 0.3],
        [
            [0.0728654357, 0.6484271046, 0.7577815769, -0.5108192681],
            [0.9670346874, -0.231817627, 0.1053778968, -0.1822992976],
            [0.2439970114, 0.725122664, -0.6439429948, 0.3403070116],
        ],
    ),
    "panda": (
        [0.2, -0.4, 0.1, -2.0, 0.3, 1.8, 0.7],
        [
            [0.9046456186, -0.4096393278, 0.11752415, 0.4177576349],
            [-0.4256229555, -0.8545610867, 0.2976078775, 0.1641962968],
            [-0.0214803256, -0.3192506385, -0.9474268444, 0.641806158],
        ],
    ),
    "iiwa14": (
        [0.3, 0.5, -0.2, -1.1, 0.4, 0.9, -0.6],
        [
            [-0.6082752223, -0.5493118112, 0.5729378571, 0.66149905],
            [-0.462232518, 0.831955278, 0.3069063613, 0.1468315198],
            [-0.6452459634, -0.0781469732, -0.7599675633, 0.624555716],
        ],
    ),
}
IIWA_URDF_TRANSLATION = [0.6614663534, 0.1467306862, 0.6243507404]


@pytest.mark.parametrize("name", list(REFERENCE))
def test_forward_kinematics_matches_the_reference_poses(name: str) -> None:
    q, T = REFERENCE[name]
    got = ARMS[name].forward(q)
    np.testing.assert_allclose(got[:3], T, atol=1e-9)
    np.testing.assert_allclose(got[3], [0, 0, 0, 1])
    # batched: leading axes broadcast
    batch = ARMS[name].forward(np.broadcast_to(q, (2, 3, len(q))))
    assert batch.shape == (2, 3, 4, 4)
    np.testing.assert_allclose(batch[1, 2], got, atol=1e-12)


def test_iiwa_table_agrees_with_kukas_urdf() -> None:
    q, T = REFERENCE["iiwa14"]
    got = ARMS["iiwa14"].forward(q)
    np.testing.assert_allclose(got[:3, 3], IIWA_URDF_TRANSLATION, atol=1e-3)  # the 0.44 mm offsets
    np.testing.assert_allclose(got[:3, :3], np.array(T)[:, :3], atol=1e-9)


@pytest.mark.parametrize("name", list(ARMS))
def test_jacobian_is_the_derivative_of_the_flange_pose(name: str) -> None:
    arm = ARMS[name]
    q = np.random.default_rng(1).uniform(arm.q_min, arm.q_max) * 0.5
    J, T = arm.jacobian(q)
    h = 1e-6
    for i in range(arm.dof):
        dq = np.zeros(arm.dof)
        dq[i] = h
        T2 = arm.forward(q + dq)
        w = (T2[:3, :3] @ T[:3, :3].T - (T[:3, :3] @ T2[:3, :3].T)) / (2 * h)
        np.testing.assert_allclose([w[2, 1], w[0, 2], w[1, 0]], J[:3, i], atol=1e-6)
        np.testing.assert_allclose((T2[:3, 3] - T[:3, 3]) / h, J[3:, i], atol=1e-5)


@pytest.mark.parametrize("name", list(ARMS))
def test_inverse_kinematics_round_trip_within_limits(name: str) -> None:
    arm = ARMS[name]
    rng = np.random.default_rng(2)
    q_true = rng.uniform(arm.q_min, arm.q_max, (30, arm.dof)) * 0.8 + 0.1 * (arm.q_min + arm.q_max)
    T = arm.forward(q_true)
    q, ok = inverse(arm, T, rng=3, restarts=6)
    assert ok.mean() >= 0.8, ok.mean()  # poses of random configurations: most are reached
    assert np.all(arm.within_limits(q))
    np.testing.assert_allclose(arm.forward(q[ok]), T[ok], atol=1e-8)
    # far out of reach: not reached, still within the limits
    far = T[:3].copy()
    far[:, :3, 3] += [3.0, 0.0, 0.0]
    q_far, ok_far = inverse(arm, far, rng=0)
    assert not ok_far.any() and np.all(arm.within_limits(q_far))


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
@pytest.mark.parametrize("name", list(ARMS))
def test_pose_sets_close_the_chain_and_respect_the_limits(name: str, setup: str) -> None:
    d = simulate_arm(name, 12, setup=setup, rng=4)
    G, C, X, Y = d.true_T_base_gripper, d.true_T_cam_target, d.X, d.Y
    if setup == "eye-in-hand":
        np.testing.assert_allclose(G @ X @ C, np.broadcast_to(Y, G.shape), atol=1e-12)
    else:
        np.testing.assert_allclose(G @ X, Y @ C, atol=1e-12)
    assert d.joints.shape == (12, ARMS[name].dof) and np.all(ARMS[name].within_limits(d.joints))
    distance = np.linalg.norm(C[:, :3, 3], axis=-1)
    assert np.all((distance > 0.25) & (distance < 0.85)), distance
    # the camera looks at the target: its centre is in front, near the line of sight
    ahead = C[:, :3, 3] / distance[:, None]
    assert np.all(ahead[:, 2] > np.cos(np.radians(15)))


@pytest.mark.parametrize("name", list(ARMS))
def test_the_chain_is_the_arm(name: str) -> None:
    arm = ARMS[name]
    chain = arm.chain()
    assert chain.joint_names == tuple(f"joint_{i + 1}" for i in range(arm.dof))
    q = np.random.default_rng(10).uniform(arm.q_min, arm.q_max, (20, arm.dof))
    np.testing.assert_allclose(chain.forward(q), arm.forward(q), rtol=0, atol=1e-12)
    true = draw_kinematic_error(arm, ArmErrors.realistic(), 3).apply(arm)
    np.testing.assert_allclose(true.chain().forward(q), true.forward(q), rtol=0, atol=1e-12)


_FIELD = {"offset": "offset_rad", "a": "a_m", "d": "d_m", "alpha": "alpha_rad"}


def _only(arm: Arm, row: int, parameter: str, size: float) -> KinematicError:
    """A kinematic error of ``size`` in one parameter of one row, none elsewhere."""
    values = {k: np.zeros(arm.dof) for k in ("offset_rad", "a_m", "d_m", "alpha_rad")}
    values[_FIELD[parameter]][row] = size
    return KinematicError(**values)


def _end_only(arm: Arm, gen: np.random.Generator, size: float) -> KinematicError:
    """Errors of ``size`` (1-sigma) in the end parameters of rows 1 and n, none elsewhere."""
    values = {k: np.zeros(arm.dof) for k in ("offset_rad", "a_m", "d_m", "alpha_rad")}
    for row, where in ((0, "first"), (arm.dof - 1, "last")):
        for parameter in END_PARAMETERS[arm.convention][where]:
            values[_FIELD[parameter]][row] = size * gen.standard_normal()
    return KinematicError(**values)


def _invariants(T: np.ndarray) -> np.ndarray:
    """(m, 2) the rotation angle and the shift along the screw axis of the motions from the
    first pose: equal for FK and L FK R whatever the constant L and R."""
    M = transform_inverse(T[0]) @ T[1:]
    w = rotvec_from_matrix(M[:, :3, :3])
    angle = np.linalg.norm(w, axis=-1)
    return np.c_[angle, np.einsum("ij,ij->i", w / angle[:, None], M[:, :3, 3])]


@pytest.mark.parametrize("name", list(ARMS))
def test_the_end_parts_are_exact_and_only_the_end_parameters_have_them(name: str) -> None:
    arm = ARMS[name]
    gen = np.random.default_rng(11)
    q = gen.uniform(arm.q_min, arm.q_max, (25, arm.dof))
    # realistic errors, larger: FK_true = L FK_inner R to 1e-12, and the inner arm still differs
    kin = draw_kinematic_error(arm, ArmErrors(0.3, 5.0, 0.3, 0.0), gen)
    L, R = kin.end_parts(arm)
    true, inner = kin.apply(arm).forward(q), kin.inner(arm).forward(q)
    np.testing.assert_allclose(true, L @ inner @ R, rtol=0, atol=1e-12)
    assert np.max(np.abs(inner - arm.forward(q))) > 1e-4
    assert np.max(np.abs(L - np.eye(4))) > 1e-4 and np.max(np.abs(R - np.eye(4))) > 1e-4
    # one parameter of row 1 or row n at a time: the end ones are absorbed by constant L, R
    # (the motions' screw invariants do not change); the others are not
    ends = END_PARAMETERS[arm.convention]
    for row, where in ((0, "first"), (arm.dof - 1, "last")):
        for parameter in ("offset", "a", "d", "alpha"):
            one = _only(arm, row, parameter, 0.01)
            L, R = one.end_parts(arm)
            moved = one.apply(arm).forward(q)
            np.testing.assert_allclose(moved, L @ one.inner(arm).forward(q) @ R, atol=1e-12)
            change = np.max(np.abs(_invariants(moved) - _invariants(arm.forward(q))))
            if parameter in ends[where]:
                assert change < 1e-12, (row, parameter, change)
                np.testing.assert_allclose(one.inner(arm).forward(q), arm.forward(q), atol=1e-12)
            else:
                assert change > 1e-5, (row, parameter, change)


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
@pytest.mark.parametrize("name", list(ARMS))
def test_the_effective_truth_closes_the_nominal_chain(name: str, setup: str) -> None:
    arm = ARMS[name]
    d = simulate_arm(arm, 8, setup=setup, rng=12)
    C, Xe, Ye = d.true_T_cam_target, d.effective_X, d.effective_Y
    np.testing.assert_allclose(Xe, d.flange_part @ d.X)
    np.testing.assert_allclose(transform_inverse(d.base_part) @ d.Y, Ye)
    G = d.kinematic_error.inner(arm).forward(d.joints)
    if setup == "eye-in-hand":
        np.testing.assert_allclose(G @ Xe @ C, np.broadcast_to(Ye, G.shape), atol=1e-12)
    else:
        np.testing.assert_allclose(G @ Xe, Ye @ C, atol=1e-12)
    # with only end errors, the NOMINAL kinematics close with the effective truth, the physical
    # truth does not
    gen = np.random.default_rng(13)
    kin = _end_only(arm, gen, 0.003)
    L, R = kin.end_parts(arm)
    G_true, G_nominal = kin.apply(arm).forward(d.joints), arm.forward(d.joints)
    X, Y = d.X, d.Y
    if setup == "eye-in-hand":
        C = transform_inverse(X) @ transform_inverse(G_true) @ Y
        np.testing.assert_allclose(
            G_nominal @ (R @ X) @ C, np.broadcast_to(transform_inverse(L) @ Y, C.shape), atol=1e-12
        )
        assert np.max(np.abs(G_nominal @ X @ C - Y)) > 1e-4
    else:
        C = transform_inverse(Y) @ G_true @ X
        np.testing.assert_allclose(G_nominal @ (R @ X), transform_inverse(L) @ Y @ C, atol=1e-12)
        assert np.max(np.abs(G_nominal @ X - Y @ C)) > 1e-4
    truth = d.truth()
    np.testing.assert_allclose(truth["X_effective"], Xe)
    np.testing.assert_allclose(truth["Y_effective"], Ye)


def test_no_error_reports_the_truth_and_the_errors_move_it() -> None:
    exact = simulate_arm(
        "panda", 10, errors=ArmErrors.none(), camera_rotation_deg=0, camera_translation_mm=0, rng=5
    )
    np.testing.assert_allclose(exact.T_base_gripper, exact.true_T_base_gripper, atol=1e-13)
    np.testing.assert_allclose(exact.T_cam_target, exact.true_T_cam_target, atol=1e-13)
    np.testing.assert_array_equal(exact.joint_readings, exact.joints)
    noisy = simulate_arm("panda", 10, rng=5)
    moved = np.linalg.norm(
        noisy.T_base_gripper[:, :3, 3] - noisy.true_T_base_gripper[:, :3, 3], axis=-1
    )
    assert 1e-5 < np.median(moved) < 5e-3, moved  # 0.5 mm links, 0.03 deg offsets: about 1 mm


def test_joint_readings_alone_follow_their_sigma() -> None:
    errors = ArmErrors(reading_deg=0.02)
    d = simulate_arm("ur5e", 40, errors=errors, rng=6)
    spread = np.degrees(np.std(d.joint_readings - d.joints))
    assert 0.015 < spread < 0.025
    k = d.kinematic_error
    assert not np.any(k.offset_rad) and not np.any(k.a_m) and not np.any(k.alpha_rad)


def test_seeded_sets_are_reproducible() -> None:
    a = simulate_arm("iiwa14", 10, setup="eye-to-hand", rng=7)
    b = simulate_arm("iiwa14", 10, setup="eye-to-hand", rng=7)
    c = simulate_arm("iiwa14", 10, setup="eye-to-hand", rng=8)
    np.testing.assert_array_equal(a.T_base_gripper, b.T_base_gripper)
    np.testing.assert_array_equal(a.T_cam_target, b.T_cam_target)
    np.testing.assert_array_equal(a.kinematic_error.offset_rad, b.kinematic_error.offset_rad)
    assert not np.allclose(a.T_base_gripper, c.T_base_gripper)


def test_kinematic_errors_have_their_levels() -> None:
    errors = ArmErrors(0.03, 0.5, 0.01, 0.0)
    k = [draw_kinematic_error("panda", errors, s) for s in range(200)]
    assert 0.025 < np.degrees(np.std([e.offset_rad for e in k])) < 0.035
    assert 0.43e-3 < np.std([np.r_[e.a_m, e.d_m] for e in k]) < 0.57e-3
    true = k[0].apply(ARMS["panda"])
    np.testing.assert_allclose(true.d - ARMS["panda"].d, k[0].d_m)


def test_sag_drops_the_flange_with_the_square_of_the_reach() -> None:
    T = np.tile(np.eye(4), (2, 1, 1))
    T[:, :3, 3] = [[0.3, 0.0, 0.5], [0.0, 0.6, 0.5]]
    kappa = np.radians(0.1)
    out = sag(T, kappa)
    np.testing.assert_allclose(
        T[:, 2, 3] - out[:, 2, 3], kappa * np.array([0.3, 0.6]) ** 2, rtol=1e-4
    )
    tilt = np.degrees(np.arccos(np.clip(out[:, 2, 2], -1, 1)))
    np.testing.assert_allclose(tilt, [0.03, 0.06], rtol=1e-4)
    np.testing.assert_array_equal(sag(T, 0.0), T)


def test_views_are_on_the_cap() -> None:
    V = views(500, 9)  # T_target_cam
    d = np.linalg.norm(V[:, :3, 3], axis=-1)
    tilt = np.degrees(np.arccos(V[:, 2, 3] / d))
    assert d.min() >= 0.3 and d.max() <= 0.8 and tilt.min() >= 10 and tilt.max() <= 40
    to_target = -V[:, :3, 3] / d[:, None]
    assert np.all(np.einsum("ni,ni->n", to_target, V[:, :3, 2]) > np.cos(np.radians(15)))


def test_bad_input_is_named() -> None:
    with pytest.raises(InputError, match="unknown arm 'ur10'"):
        simulate_arm("ur10")
    with pytest.raises(InputError, match="unknown setup"):
        simulate_arm("ur5e", setup="hand-in-eye")
    with pytest.raises(InputError, match="at least 2 poses"):
        simulate_arm("ur5e", 1)
    with pytest.raises(InputError, match="link_mm"):
        ArmErrors(link_mm=-1.0)


def test_rendered_images_show_the_board_where_the_truth_says() -> None:
    pytest.importorskip("cv2")
    from handeye.sim import ImageNoise, board_visible, render_arm_images
    from handeye.vision import detect_board

    board = "chessboard:9x6:0.025"
    d = simulate_arm("ur5e", 3, setup="eye-to-hand", rng=10, visible=board_visible(board))
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        rs = render_arm_images(tmp, d, board, image_noise=ImageNoise.none(), rng=0, supersample=1)
        dets = detect_board(tmp, board, workers=1)
        truth = json.loads((rs.folder / "truth.json").read_text())
    assert all(det.found for det in dets)
    np.testing.assert_allclose(truth["X_board"], rs.X)
    # eye-to-hand, board frame: G X_board = Y T_cam_board
    np.testing.assert_allclose(d.true_T_base_gripper @ rs.X, d.Y @ rs.T_cam_board, atol=1e-12)
    # and the effective truth of the board frame closes the inner chain
    G_inner = d.kinematic_error.inner(ARMS["ur5e"]).forward(d.joints)
    np.testing.assert_allclose(
        G_inner @ rs.effective_X, rs.effective_Y @ rs.T_cam_board, atol=1e-12
    )
    np.testing.assert_allclose(truth["X_board_effective"], rs.effective_X)
    np.testing.assert_allclose(truth["Y_board_effective"], rs.effective_Y)


def test_cli_simulate_arm(tmp_path) -> None:
    from handeye import io
    from handeye.cli import main

    out = tmp_path / "sim"
    assert main(["simulate", "-o", str(out), "--arm", "panda", "--poses", "12", "--setup",
                 "eye-to-hand", "--seed", "3"]) == 0  # fmt: skip
    truth = json.loads((out / "truth.json").read_text())
    assert truth["arm"] == "panda" and truth["setup"] == "eye-to-hand"
    G = io.read_poses(out / "robot.csv").poses
    C = io.read_poses(out / "camera.csv").poses
    d = simulate_arm("panda", 12, setup="eye-to-hand", rng=3, camera_rotation_deg=0.1,
                     camera_translation_mm=1.0)  # fmt: skip
    np.testing.assert_allclose(G, d.T_base_gripper, atol=1e-9)
    np.testing.assert_allclose(C, d.T_cam_target, atol=1e-9)
    X, Y = np.array(truth["X"]), np.array(truth["Y"])
    G_true = np.array(truth["true_T_base_gripper"])
    np.testing.assert_allclose(G_true @ X, Y @ np.array(truth["true_T_cam_target"]), atol=1e-9)
    assert np.max(np.abs(transform_inverse(G) @ G_true - np.eye(4))) < 0.01
    assert main(["simulate", "-o", str(out), "--arm", "panda", "--outliers", "0.1"]) == 2


def test_real_arms_benchmark_smoke_runs() -> None:
    pytest.importorskip("cv2")
    out = run_benchmark("real_arms.py", "--smoke", "--variant", 'huber={"loss": "huber"}')
    assert "### Level `realistic`" in out and "| ur5e | eye-to-hand | 10 | huber |" in out, out[
        -2000:
    ]
    assert "| OpenCV TSAI (base2gripper) |" in out
    assert "#### X error against the effective truth X_eff = R X" in out
    assert out.count("| floor (auto, camera exact) |") == 2  # both truths
    assert (REPO / "benchmarks" / "real_arms.py").is_file()
