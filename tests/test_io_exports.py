"""Exports: the JSON/YAML result, ROS 2 static transforms, URDF joints (rpy against scipy) and the
easy_handeye file."""

from __future__ import annotations

import ast
import doctest
import json
import shlex
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from handeye.errors import InputError
from handeye.geometry import matrix_from_quat, quat_from_matrix, transform_from
from handeye.io import exports
from handeye.io.exports import (
    easy_handeye_yaml,
    ros2_launch_snippet,
    ros2_static_transform_command,
    rpy_from_matrix,
    to_json,
    to_yaml,
    urdf_joint,
    write_result,
)
from helpers import sample_transforms

CONTRACT_KEYS = ["handeye_version", "setup", "method", "X", "Y", "residuals", "inliers"]


def transform_entry(T: np.ndarray, parent: str, child: str) -> dict:
    return {
        "std_translation_mm": [0.1, 0.2, 0.3],
        "quaternion_wxyz": quat_from_matrix(T[:3, :3]),
        "matrix": T,
        "child": child,
        "translation_m": T[:3, 3],
        "parent": parent,
        "std_rotation_deg": None,
    }


def a_result(setup: str = "eye-in-hand", seed: int = 0) -> dict:
    """A result shaped like the JSON contract, with numpy values and keys out of order."""
    rng = np.random.default_rng(seed)
    X, Y = sample_transforms(rng, (2,), "uniform", 0.3)
    frames = {"eye-in-hand": ("tool0", "camera", "base_link", "board")}.get(
        setup, ("tool0", "board", "base_link", "camera")
    )
    return {
        "inliers": np.array([True, True, False]),
        "residuals": {
            "rotation_deg": {"rms": np.float64(0.05), "per_pose": rng.uniform(size=3)},
            "translation_mm": {"rms": 0.4, "per_pose": [0.3, 0.5, 0.4]},
        },
        "Y": transform_entry(Y, frames[2], frames[3]),
        "warnings": [],
        "X": transform_entry(X, frames[0], frames[1]),
        "method": "auto",
        "notes": "an added key",
        "setup": setup,
        "diagnostics": {},
        "handeye_version": "0.1.0",
    }


# -- JSON and YAML ------------------------------------------------------------------------------


def test_json_keys_in_contract_order_and_numbers_exact():
    result = a_result()
    text = to_json(result)
    data = json.loads(text)
    assert list(data)[:7] == CONTRACT_KEYS
    assert list(data)[-3:] == ["diagnostics", "warnings", "notes"]
    assert list(data["X"]) == [
        "parent",
        "child",
        "matrix",
        "translation_m",
        "quaternion_wxyz",
        "std_rotation_deg",
        "std_translation_mm",
    ]
    assert data["X"]["matrix"] == result["X"]["matrix"].tolist()
    assert (
        data["residuals"]["rotation_deg"]["per_pose"]
        == result["residuals"]["rotation_deg"]["per_pose"].tolist()
    )
    assert data["inliers"] == [True, True, False]
    assert data["X"]["std_rotation_deg"] is None


def test_json_is_indented_with_one_matrix_row_a_line():
    lines = to_json(a_result()).splitlines()
    assert lines[0] == "{" and lines[1] == '  "handeye_version": "0.1.0",'
    rows = [line for line in lines if line.startswith("      [")]
    assert len(rows) == 8  # 4 rows of X, 4 of Y
    assert all(len(json.loads(row.strip().rstrip(","))) == 4 for row in rows)
    assert '    "translation_m": [' in to_json(a_result())


def test_json_refuses_nan_and_names_the_key():
    result = a_result()
    result["X"]["std_rotation_deg"] = np.array([0.1, np.nan, 0.2])
    with pytest.raises(InputError, match=r"^result\['X'\]\['std_rotation_deg'\]\[1\] is nan"):
        to_json(result)
    with pytest.raises(InputError, match=r"result\['method'\]: a object cannot be written"):
        to_json({"method": object()})
    with pytest.raises(InputError, match="a result must be a dict"):
        to_json([1, 2])  # type: ignore[arg-type]


def test_yaml_holds_the_same_values_as_json():
    result = a_result()
    assert yaml.safe_load(to_yaml(result)) == json.loads(to_json(result))
    assert list(yaml.safe_load(to_yaml(result)))[:7] == CONTRACT_KEYS


def test_write_result_by_extension(tmp_path):
    result = a_result()
    write_result(tmp_path / "result.json", result)
    write_result(tmp_path / "result.yml", result)
    assert json.loads((tmp_path / "result.json").read_text()) == json.loads(to_json(result))
    assert (tmp_path / "result.yml").read_text() == to_yaml(result)
    with pytest.raises(InputError, match=r"cannot tell the result format from '.*result\.txt'"):
        write_result(tmp_path / "result.txt", result)


# -- ROS 2 --------------------------------------------------------------------------------------


def rebuild_from_arguments(arguments: list[str]) -> tuple[np.ndarray, str, str]:
    """(T, parent, child) from static_transform_publisher's named arguments."""
    named = dict(zip(arguments[::2], arguments[1::2], strict=True))
    t = [float(named[k]) for k in ("--x", "--y", "--z")]
    q_wxyz = [float(named[k]) for k in ("--qw", "--qx", "--qy", "--qz")]
    return (
        transform_from(matrix_from_quat(q_wxyz), t),
        named["--frame-id"],
        named["--child-frame-id"],
    )


def test_ros2_static_transform_command():
    T = sample_transforms(np.random.default_rng(3), (), "uniform", 0.2)
    command = ros2_static_transform_command(T, "tool0", "camera_color_optical")
    words = shlex.split(command)
    assert words[:4] == ["ros2", "run", "tf2_ros", "static_transform_publisher"]
    assert words[4::2] == ["--x", "--y", "--z", "--qx", "--qy", "--qz", "--qw", "--frame-id",
                           "--child-frame-id"]  # fmt: skip
    rebuilt, parent, child = rebuild_from_arguments(words[4:])
    np.testing.assert_allclose(rebuilt, T, rtol=0, atol=1e-15)
    assert (parent, child) == ("tool0", "camera_color_optical")


def test_ros2_command_checks_the_transform():
    with pytest.raises(InputError, match=r"T must be one 4x4 transform; got shape \(3, 3\)"):
        ros2_static_transform_command(np.eye(3), "a", "b")
    with pytest.raises(InputError, match=r"T\[0\]: rotation part has determinant -1"):
        ros2_static_transform_command(np.diag([1.0, 1.0, -1.0, 1.0]), "a", "b")


def test_ros2_launch_snippet_is_python_with_the_command_arguments():
    T = sample_transforms(np.random.default_rng(4), (), "uniform", 0.2)
    snippet = ros2_launch_snippet(T, "tool0", "camera/optical")
    tree = ast.parse(snippet)
    call = next(
        n for n in ast.walk(tree) if isinstance(n, ast.Call) and ast.unparse(n.func) == "Node"
    )
    keywords = {k.arg: ast.literal_eval(k.value) for k in call.keywords}
    assert keywords["package"] == "tf2_ros"
    assert keywords["executable"] == "static_transform_publisher"
    assert keywords["name"] == "static_tf_tool0_to_camera_optical"
    command = shlex.split(ros2_static_transform_command(T, "tool0", "camera/optical"))
    assert keywords["arguments"] == command[4:]
    assert "def generate_launch_description():" in snippet


# -- URDF ---------------------------------------------------------------------------------------


def euler_matrix(rpy: np.ndarray) -> np.ndarray:
    """``Rz(yaw) Ry(pitch) Rx(roll)``: URDF's fixed axes x, y, z, as scipy's extrinsic "xyz"."""
    return Rotation.from_euler("xyz", rpy.reshape(-1, 3)).as_matrix().reshape(*rpy.shape, 3)


def test_rpy_equals_scipy_away_from_gimbal_lock():
    R = Rotation.random(5000, random_state=7).as_matrix()
    expected = Rotation.from_matrix(R).as_euler("xyz")
    clear = np.cos(expected[:, 1]) > 1e-3
    rpy = rpy_from_matrix(R)
    np.testing.assert_allclose(rpy[clear], expected[clear], rtol=0, atol=1e-9)
    np.testing.assert_allclose(euler_matrix(rpy), R, rtol=0, atol=1e-14)


@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("offset", [0.0, 1e-15, 1e-12, 1e-9, 1e-7, 1e-5, 1e-3])
def test_rpy_rebuilds_the_rotation_near_gimbal_lock(sign, offset):
    rng = np.random.default_rng(11)
    roll, yaw = rng.uniform(-np.pi, np.pi, (2, 200))
    pitch = sign * (np.pi / 2 - offset) * np.ones(200)
    R = euler_matrix(np.stack([roll, pitch, yaw], axis=-1))
    rpy = rpy_from_matrix(R)
    np.testing.assert_allclose(euler_matrix(rpy), R, rtol=0, atol=1e-14)
    assert np.all(np.abs(rpy[:, 1]) <= np.pi / 2)
    if offset == 0.0:
        np.testing.assert_array_equal(rpy[:, 0], 0.0)  # at the lock the yaw carries the roll


def test_rpy_batches_over_leading_axes():
    R = Rotation.random(6, random_state=1).as_matrix().reshape(2, 3, 3, 3)
    assert rpy_from_matrix(R).shape == (2, 3, 3)
    assert rpy_from_matrix(R[0, 0]).shape == (3,)


def test_urdf_joint():
    T = sample_transforms(np.random.default_rng(5), (), "uniform", 0.2)
    joint = ET.fromstring(urdf_joint(T, "tool0", "camera_link"))
    assert joint.tag == "joint" and joint.attrib == {
        "name": "tool0_to_camera_link",
        "type": "fixed",
    }
    assert joint.find("parent").attrib == {"link": "tool0"}
    assert joint.find("child").attrib == {"link": "camera_link"}
    origin = joint.find("origin").attrib
    xyz = np.array(origin["xyz"].split(), dtype=float)
    rpy = np.array(origin["rpy"].split(), dtype=float)
    np.testing.assert_array_equal(xyz, T[:3, 3])
    np.testing.assert_allclose(euler_matrix(rpy), T[:3, :3], rtol=0, atol=1e-14)


def test_urdf_joint_names():
    joint = ET.fromstring(urdf_joint(np.eye(4), "/robot1/base_link", "c_d", name="my_joint"))
    assert joint.attrib["name"] == "my_joint"
    assert joint.find("parent").attrib["link"] == "/robot1/base_link"
    assert joint.find("child").attrib["link"] == "c_d"
    with pytest.raises(InputError, match="joint name: 'my joint' is not a valid frame name"):
        urdf_joint(np.eye(4), "a", "b", name="my joint")


# -- easy_handeye -------------------------------------------------------------------------------

# The keys easy_handeye's HandeyeCalibrationParameters takes (IFL-CAMP/easy_handeye,
# easy_handeye/src/easy_handeye/handeye_calibration.py); its from_dict passes them as keywords.
EASY_HANDEYE_PARAMETERS = {
    "eye_on_hand",
    "freehand_robot_movement",
    "move_group",
    "move_group_namespace",
    "namespace",
    "robot_base_frame",
    "robot_effector_frame",
    "tracking_base_frame",
    "tracking_marker_frame",
}


@pytest.mark.parametrize(
    ("setup", "published", "frames"),
    [
        ("eye-in-hand", "X", ("base_link", "tool0", "camera", "board")),
        ("eye-to-hand", "Y", ("base_link", "tool0", "camera", "board")),
    ],
)
def test_easy_handeye_file(setup, published, frames):
    result = a_result(setup)
    text = easy_handeye_yaml(result)
    data = yaml.safe_load(text)
    assert set(data) == {"parameters", "transformation"}
    parameters = data["parameters"]
    assert set(parameters) == EASY_HANDEYE_PARAMETERS
    assert parameters["eye_on_hand"] is (setup == "eye-in-hand")
    names = (
        "robot_base_frame",
        "robot_effector_frame",
        "tracking_base_frame",
        "tracking_marker_frame",
    )
    assert tuple(parameters[k] for k in names) == frames
    suffix = "eye_on_hand" if setup == "eye-in-hand" else "eye_on_base"
    assert parameters["namespace"] == f"/handeye_{suffix}/"
    tr = data["transformation"]
    assert set(tr) == {"x", "y", "z", "qx", "qy", "qz", "qw"}
    rebuilt = transform_from(
        matrix_from_quat([tr["qw"], tr["qx"], tr["qy"], tr["qz"]]), [tr["x"], tr["y"], tr["z"]]
    )
    np.testing.assert_allclose(rebuilt, result[published]["matrix"], rtol=0, atol=1e-15)
    # the layout of yaml.dump(..., default_flow_style=False), as easy_handeye writes it
    assert text.startswith(f"parameters:\n  eye_on_hand: {str(setup == 'eye-in-hand').lower()}\n")
    assert "\ntransformation:\n  qw: " in text


def test_easy_handeye_reads_our_file_as_it_reads_its_own():
    # easy_handeye's from_dict: HandeyeCalibrationParameters(**d["parameters"]) and the
    # transformation ((x, y, z), (qx, qy, qz, qw)); mimic both with its signature.
    def parameters(namespace, move_group_namespace="/", move_group="manipulator",
                   eye_on_hand=None, robot_base_frame=None, robot_effector_frame=None,
                   tracking_base_frame=None, tracking_marker_frame=None,
                   freehand_robot_movement=None):  # fmt: skip
        return namespace, eye_on_hand, robot_effector_frame, tracking_base_frame

    data = yaml.safe_load(easy_handeye_yaml(a_result(), namespace="/ur5_eye_on_hand/"))
    assert parameters(**data["parameters"]) == ("/ur5_eye_on_hand/", True, "tool0", "camera")


def test_easy_handeye_defaults_and_errors():
    result = a_result()
    result["Y"] = None
    del result["X"]["parent"], result["X"]["child"]
    data = yaml.safe_load(easy_handeye_yaml(result))["parameters"]
    assert (data["robot_effector_frame"], data["tracking_base_frame"]) == ("gripper", "camera")
    assert (data["robot_base_frame"], data["tracking_marker_frame"]) == ("base", "target")
    with pytest.raises(InputError, match=r"result\['setup'\] must be 'eye-in-hand' or"):
        easy_handeye_yaml({**result, "setup": "eye-on-base"})
    with pytest.raises(InputError, match=r"result\['Y'\]\['matrix'\] is missing"):
        easy_handeye_yaml({**result, "setup": "eye-to-hand"})


def test_docstring_examples():
    assert doctest.testmod(exports).failed == 0
