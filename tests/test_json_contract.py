"""The JSON result is a public contract: no key of it is renamed or removed.

The key paths of ``to_dict()`` for fixed results (both setups, a closed form, a convention fixed,
a degenerate motion, images with given and with calibrated intrinsics) are compared with the
checked-in list ``tests/data/json_keys.txt``. A key removed or renamed fails; a key added fails
too, until it is added to the list (the list documents the contract: extend it, never edit a line).

Run ``python tests/test_json_contract.py`` to print the key paths of today's results.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import handeye
from handeye.sim import simulate

KEYS_FILE = Path(__file__).parent / "data" / "json_keys.txt"


def key_paths(value: Any, prefix: str = "") -> set[str]:
    """Dotted key paths of a JSON value; list elements that are objects as ``name[].key``."""
    paths: set[str] = set()
    if isinstance(value, dict):
        for key, item in value.items():
            path = f"{prefix}.{key}" if prefix else str(key)
            paths.add(path)
            paths |= key_paths(item, path)
    elif isinstance(value, list):
        for item in value:
            paths |= key_paths(item, f"{prefix}[]")
    return paths


def pose_results() -> dict[str, dict[str, Any]]:
    """The pose-based results whose keys are checked."""
    out = {}
    for setup, seed in (("eye-in-hand", 0), ("eye-to-hand", 1)):
        d = simulate(20, setup=setup, rng=seed, outlier_fraction=0.1)
        out[f"auto {setup}"] = handeye.calibrate(d.T_base_gripper, d.T_cam_target, setup=setup)
        out[f"tsai {setup}"] = handeye.calibrate(
            d.T_base_gripper, d.T_cam_target, setup=setup, method="tsai"
        )
    d = simulate(15, rng=2)
    G = d.T_base_gripper.copy()
    G[:, :3, 3] *= 1000.0  # the robot in millimetres: the doctor's finding, fixed
    out["auto fixed convention"] = handeye.calibrate(G, d.T_cam_target, fix_conventions=True)
    rng = np.random.default_rng(3)
    angles = rng.uniform(-1.5, 1.5, 12)
    from handeye.geometry import matrix_from_rotvec, transform_from, transform_inverse

    R = matrix_from_rotvec(np.outer(angles, [0, 0, 1.0]))
    t = np.column_stack([rng.uniform(0.3, 0.7, 12), rng.uniform(-0.3, 0.3, 12), np.full(12, 0.4)])
    G = transform_from(R, t)
    d = simulate(12, rng=3)
    C = transform_inverse(d.X) @ transform_inverse(G) @ d.Y
    from helpers import perturb

    C = perturb(C, 1e-3, 1e-3, rng)
    out["auto planar"] = handeye.calibrate(G, C)
    from handeye.sim.streams import simulate_streams

    s = simulate_streams(8.0, robot_rate=100.0, camera_rate=15.0, rng=4)
    out["streams auto"] = handeye.calibrate(
        s.T_base_gripper,
        s.T_cam_target,
        robot_stamps=s.robot_stamps,
        camera_stamps=s.camera_stamps,
        time_offset="auto",
    )
    from handeye.sim.cameras import simulate_cameras

    rig = simulate_cameras(12, 2, rng=5, missing=0.1)
    out["cameras"] = handeye.calibrate_cameras(rig.T_base_gripper, list(rig.T_cam_target))
    from handeye.sim.arms import ARMS, simulate_arm

    arm = simulate_arm("ur5e", 12, rng=6)
    out["joints"] = handeye.calibrate(
        arm.T_base_gripper,
        arm.T_cam_target,
        joints=arm.joint_readings,
        kinematics=ARMS["ur5e"].chain(),
        robot_model="links",
    )
    return {name: cal.to_dict() for name, cal in out.items()}


def image_results() -> dict[str, dict[str, Any]]:
    """Image results on projected corners (no rendering): given intrinsics, calibrated ones, and
    the robot model chosen by cross-validation."""
    pytest.importorskip("cv2")
    from handeye.vision import parse_board
    from handeye.vision.pipeline import calibrate_from_images
    from test_vision_pipeline import CAMERA, synthetic

    board = parse_board("chessboard:8x5:0.02")
    out = {}
    G, dets, _, _, _ = synthetic(board, "eye-in-hand", seed=0, n=12)
    out["images given"] = calibrate_from_images(G, dets, board, intrinsics=CAMERA)
    out["images calibrated"] = calibrate_from_images(G, dets, board, robot_noise="auto")
    # the keys of every corner model, whichever the cross-validation chooses on these data
    out["images estimated, refined"] = calibrate_from_images(
        G, dets, board, robot_noise="estimated", refine_intrinsics=True, scale="estimate"
    )
    out["images auto, refined"] = calibrate_from_images(G, dets, board, refine_intrinsics=True)
    # the robot held exact on a noisy robot: the model does not fit (uncertainty.note)
    out["images robot fixed"] = calibrate_from_images(
        G, dets, board, intrinsics=CAMERA, robot_noise="fixed", scale="fixed"
    )
    G, dets, _, _, _ = synthetic(board, "eye-to-hand", seed=1, n=12)
    out["images eye-to-hand"] = calibrate_from_images(
        G, dets, board, intrinsics=CAMERA, setup="eye-to-hand"
    )
    return {name: cal.to_dict() for name, cal in out.items()}


def current_keys() -> set[str]:
    keys: set[str] = set()
    for result in (*pose_results().values(), *image_results().values()):
        keys |= key_paths(result)
    return keys


def test_no_key_of_the_json_result_is_renamed_or_removed() -> None:
    expected = {line for line in KEYS_FILE.read_text().splitlines() if line.strip()}
    actual = current_keys()
    removed, added = sorted(expected - actual), sorted(actual - expected)
    assert not removed, f"keys removed or renamed (the JSON result is a contract): {removed}"
    assert not added, f"keys added: add them to {KEYS_FILE.name} (extend the contract): {added}"


def test_key_paths_of_a_small_value() -> None:
    value = {"a": {"b": 1}, "c": [{"d": 2}, {"e": 3}], "f": [1, 2]}
    assert key_paths(value) == {"a", "a.b", "c", "c[].d", "c[].e", "f"}


if __name__ == "__main__":
    print("\n".join(sorted(current_keys())))
