"""Cross-validation with OpenCV (``calibrateHandEye``, ``calibrateRobotWorldHandEye``) on identical
inputs, both setups: the same formulation (agreement to 1e-9 with noise on OpenCV's own motions),
the same result without noise, errors no worse with noise, OpenCV's documented failures, and the
runnable examples of docs/opencv.md."""

import re
from pathlib import Path

import numpy as np
import pytest

import handeye
from handeye import DegenerateMotionError
from handeye.geometry import (
    matrix_from_rotvec,
    rotation_angle,
    rotation_distance,
    transform_from,
    transform_inverse,
    translation_distance,
)
from handeye.motions import MotionArrays, pair_indices
from handeye.sim import Noise, simulate
from helpers import eye_in_hand_poses, perturb, sample_transforms

cv2 = pytest.importorskip("cv2", reason="OpenCV (opencv-python-headless) is a test dependency")

DOCS = Path(__file__).resolve().parents[1] / "docs" / "opencv.md"
HAND_EYE = ["tsai", "park", "horaud", "andreff", "daniilidis"]
ROBOT_WORLD = ["shah", "li"]
SETUPS = ["eye-in-hand", "eye-to-hand"]
OPENCV_5_1 = cv2.__version__.startswith("5.1")


def T(R, t):
    return transform_from(R, np.asarray(t).ravel())


def hand_eye(method, G, C):
    """``cv2.calibrateHandEye`` with ``R_gripper2base = G`` and ``R_target2cam = C``."""
    flag = getattr(cv2, f"CALIB_HAND_EYE_{method.upper()}")
    R, t = cv2.calibrateHandEye(G[:, :3, :3], G[:, :3, 3], C[:, :3, :3], C[:, :3, 3], method=flag)
    return T(R, t)


def opencv(method, G, T_cam_target, setup):
    """OpenCV's X and Y (Y None when it gives none) for our setups, as docs/opencv.md maps them."""
    if method in HAND_EYE:
        if setup == "eye-in-hand":
            return hand_eye(method, G, T_cam_target), None
        Y = hand_eye(method, transform_inverse(G), T_cam_target)  # OpenCV's recipe: T_base_cam
        return hand_eye(method, G, transform_inverse(T_cam_target)), Y  # and T_gripper_target
    W = T_cam_target if setup == "eye-in-hand" else transform_inverse(T_cam_target)
    G_inv = transform_inverse(G)
    flag = getattr(cv2, f"CALIB_ROBOT_WORLD_HAND_EYE_{method.upper()}")
    R_bw, t_bw, R_gc, t_gc = cv2.calibrateRobotWorldHandEye(
        W[:, :3, :3], W[:, :3, 3:], G_inv[:, :3, :3], G_inv[:, :3, 3:], method=flag
    )
    return transform_inverse(T(R_gc, t_gc)), transform_inverse(T(R_bw, t_bw))


def data_set(rng, n, setup, kind, noise):
    """(T_base_gripper, T_cam_target, X, Y): the simulator's stations or uniform random poses."""
    if kind == "sim":
        d = simulate(n, setup=setup, noise=Noise.typical() if noise else Noise.none(), rng=rng)
        return d.T_base_gripper, d.T_cam_target, d.X, d.Y
    sigma = (np.radians(0.1), 1e-3) if noise else (0.0, 0.0)
    X, Y, G, C = eye_in_hand_poses(rng, n, *sigma)
    return G, (C if setup == "eye-in-hand" else transform_inverse(C)), X, Y


def opencv_tsai_fails(G, T_cam_target, setup, truth):
    """The documented failures of OpenCV 5.1's Tsai: the estimated transform a half turn, or fewer
    than two motions with ``0.3 < 2 sin(theta/2) < 1.7`` on both sides."""
    if np.degrees(rotation_angle(truth)) > 179.0:
        return True
    i, j = pair_indices(len(G), "all")
    C = T_cam_target if setup == "eye-in-hand" else transform_inverse(T_cam_target)
    p_a = 2 * np.sin(0.5 * rotation_angle(transform_inverse(G[i]) @ G[j]))
    p_b = 2 * np.sin(0.5 * rotation_angle(C[i] @ transform_inverse(C[j])))
    return np.sum((p_a > 0.3) & (p_a < 1.7) & (p_b > 0.3) & (p_b < 1.7)) < 2


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("method", HAND_EYE + ROBOT_WORLD)
def test_same_result_as_opencv_noise_free(method, setup):
    rng = np.random.default_rng(sum(map(ord, method + setup)))
    compared = 0
    for trial in range(24):
        kind = "sim" if trial % 2 else "uniform"
        G, C, X, Y = data_set(rng, int(rng.integers(3, 30)), setup, kind, noise=False)
        cal = handeye.calibrate(G, C, setup=setup, method=method)
        assert (
            rotation_distance(cal.X, X) < np.radians(1e-9) and translation_distance(cal.X, X) < 1e-9
        )
        X_cv, Y_cv = opencv(method, G, C, setup)
        for ours, theirs, truth in ((cal.X, X_cv, X), (cal.Y, Y_cv, Y)):
            if theirs is None or (method == "tsai" and opencv_tsai_fails(G, C, setup, truth)):
                continue
            assert rotation_distance(ours, theirs) < 1e-6, (trial, kind)
            assert translation_distance(ours, theirs) < 1e-6, (trial, kind)
            compared += 1
    assert compared >= 12


@pytest.mark.parametrize("method", ["tsai", "park", "horaud", "andreff"])
def test_same_formulation_as_opencv_on_its_own_motions_with_noise(method):
    # On the same motions our function gives OpenCV's numbers with noise too, which checks the
    # formulation term by term (both write the translation step for the motions from pose j to
    # pose i, handeye.solvers.moments.MatrixMoments). Tsai also gets OpenCV's motion filter,
    # 0.3 < 2 sin(theta/2) < 1.7 on both sides. (Gripper orientations within 60 degrees of one
    # keep every motion below 120 degrees, where OpenCV's per-motion w >= 0 for Horaud agrees with
    # the synchronised signs.)
    rng = np.random.default_rng(20)
    for _ in range(10):
        X = sample_transforms(rng, (), "uniform", 0.1)
        Y = sample_transforms(rng, (), "uniform", 1.0)
        axis = rng.standard_normal((10, 3))
        angle = rng.uniform(0, np.radians(60), (10, 1))
        G = transform_from(
            matrix_from_rotvec(angle * axis / np.linalg.norm(axis, axis=1)[:, None]),
            rng.normal(0, 0.3, (10, 3)),
        )
        C = transform_inverse(X) @ transform_inverse(G) @ Y
        G, C = perturb(G, np.radians(0.2), 2e-3, rng), perturb(C, np.radians(0.2), 2e-3, rng)
        i, j = pair_indices(10, "all")
        A, B = transform_inverse(G[i]) @ G[j], C[i] @ transform_inverse(C[j])
        if method == "tsai":
            p_a, p_b = 2 * np.sin(0.5 * rotation_angle(A)), 2 * np.sin(0.5 * rotation_angle(B))
            keep = (p_a > 0.3) & (p_a < 1.7) & (p_b > 0.3) & (p_b < 1.7)
            A, B = A[keep], B[keep]
        ours = getattr(handeye.solvers, method)(A, B)
        theirs = hand_eye(method, G, C)
        assert rotation_distance(ours, theirs) < 1e-9 and translation_distance(ours, theirs) < 1e-9


@pytest.mark.parametrize("method", ROBOT_WORLD)
def test_robot_world_same_formulation_as_opencv_with_noise(method):
    rng = np.random.default_rng(21)
    for setup in SETUPS:
        for _ in range(10):
            G, C, _, _ = data_set(rng, 10, setup, "uniform", noise=True)
            cal = handeye.calibrate(G, C, setup=setup, method=method)
            X_cv, Y_cv = opencv(method, G, C, setup)
            for ours, theirs in ((cal.X, X_cv), (cal.Y, Y_cv)):
                assert rotation_distance(ours, theirs) < 1e-9
                assert translation_distance(ours, theirs) < 1e-9


@pytest.mark.parametrize("kind", ["sim", "uniform"])
@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("method", HAND_EYE + ROBOT_WORLD)
def test_median_errors_within_5_percent_of_opencv_or_better(method, setup, kind):
    rng = np.random.default_rng(sum(map(ord, method + setup + kind)))
    errors = []
    for _ in range(100):
        G, C, X, Y = data_set(rng, int(rng.integers(5, 20)), setup, kind, noise=True)
        cal = handeye.calibrate(G, C, setup=setup, method=method)
        X_cv, Y_cv = opencv(method, G, C, setup)
        row = [rotation_distance(cal.X, X), translation_distance(cal.X, X)]
        row += [rotation_distance(X_cv, X), translation_distance(X_cv, X)]
        # Y: the same estimator in both only for the robot-world methods (for the hand-eye ones
        # OpenCV's eye-to-hand recipe solves another AX = XB for Y, calibrate averages Y from X;
        # both are tabulated in docs/benchmarks.md)
        if method in ROBOT_WORLD:
            row += [rotation_distance(cal.Y, Y), translation_distance(cal.Y, Y)]
            row += [rotation_distance(Y_cv, Y), translation_distance(Y_cv, Y)]
        errors.append(row)
    med = np.median(errors, axis=0)
    ratios = med[0::4] / med[2::4], med[1::4] / med[3::4]  # (rotation, translation), X then Y
    assert np.all(np.concatenate(ratios) <= 1.05), ratios


needs_opencv_5_1 = pytest.mark.skipif(
    not OPENCV_5_1, reason=f"documents OpenCV 5.1's behaviour; this is {cv2.__version__}"
)


@needs_opencv_5_1
def test_opencv_tsai_is_a_half_turn_off_for_a_half_turn_X():
    rng = np.random.default_rng(22)
    X = transform_from(
        np.diag([1.0, -1.0, -1.0]), [0.05, 0.02, 0.1]
    )  # camera flipped on the flange
    Y = sample_transforms(rng, (), "uniform", 1.0)
    G = sample_transforms(rng, (10,), "uniform", 0.5)
    C = transform_inverse(X) @ transform_inverse(G) @ Y
    assert np.degrees(rotation_distance(hand_eye("tsai", G, C), X)) > 90
    cal = handeye.calibrate(G, C, method="tsai")
    assert rotation_distance(cal.X, X) < 1e-12


@needs_opencv_5_1
def test_opencv_daniilidis_near_half_turns():
    rng = np.random.default_rng(23)
    errors = []
    for _ in range(20):
        X = sample_transforms(rng, (), "uniform", 0.1)
        Y = sample_transforms(rng, (), "uniform", 1.0)
        G = sample_transforms(rng, (8,), "uniform", 0.5)
        axis = rng.standard_normal(3)
        G[1::2] = G[0::2] @ transform_from(
            matrix_from_rotvec(np.pi * axis / np.linalg.norm(axis)), [0.1, 0, 0]
        )
        C = transform_inverse(X) @ transform_inverse(G) @ Y
        G, C = perturb(G, np.radians(0.05), 1e-4, rng), perturb(C, np.radians(0.05), 1e-4, rng)
        ours = handeye.calibrate(G, C, method="daniilidis").X
        errors.append(
            (rotation_distance(hand_eye("daniilidis", G, C), X), rotation_distance(ours, X))
        )
    opencv_median, ours_median = np.degrees(np.median(errors, axis=0))
    assert opencv_median > 1.0 and ours_median < 0.1, (opencv_median, ours_median)


def test_andreff_without_translation_fails_in_both_and_says_why():
    rng = np.random.default_rng(24)
    X = transform_from(sample_transforms(rng, (), "uniform")[:3, :3], np.zeros(3))
    G = transform_from(sample_transforms(rng, (6,), "uniform")[:, :3, :3], np.zeros(3))
    C = transform_inverse(X) @ transform_inverse(G)
    with pytest.raises(cv2.error):
        hand_eye("andreff", G, C)
    with pytest.raises(DegenerateMotionError, match="translations of the motions"):
        handeye.calibrate(G, C, method="andreff")


def test_motion_arrays_from_opencv_direction_give_the_same_X():
    # the direction of the motions does not matter without noise: (A, B) and (inv A, inv B)
    rng = np.random.default_rng(25)
    X, _, G, C = eye_in_hand_poses(rng, 6)
    i, j = pair_indices(6, "all")
    A, B = transform_inverse(G[i]) @ G[j], C[i] @ transform_inverse(C[j])
    for name in HAND_EYE:
        solver = handeye.solvers.get(name)
        forward = solver.solve_motions(MotionArrays(A, B)).X
        backward = solver.solve_motions(MotionArrays(transform_inverse(A), transform_inverse(B))).X
        assert rotation_distance(forward, X) < 1e-10 and rotation_distance(backward, X) < 1e-10


@needs_opencv_5_1  # the page states OpenCV 5.1's failures, and checks them
def test_the_examples_of_docs_opencv_md_run():
    blocks = re.findall(r"```python\n(.*?)```", DOCS.read_text(), re.S)
    assert len(blocks) >= 8
    namespace: dict = {}
    for k, block in enumerate(blocks):
        exec(compile(block, f"{DOCS.name} block {k}", "exec"), namespace)
