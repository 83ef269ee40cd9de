"""Hostile input: a frame name cannot become code in any export, and every door refuses it.

Frame names reach a shell script, a Python launch file, URDF and YAML. Every door (the export
functions, ``Frames`` through ``--frames``, bag frame pairs) checks them against ROS's naming rule
(:mod:`handeye.frames`), and the exports are built so that a name is only ever an escaped literal.
"""

from __future__ import annotations

import json
import py_compile
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from handeye import io
from handeye.cli import main
from handeye.errors import InputError
from handeye.frames import FRAME_NAME_RULE, check_frame_name
from handeye.sim import simulate

HOSTILE = [
    'base,tool0""";import os;os.system("touch PWNED");"""',
    'tool0"""\nimport os\nos.system("touch PWNED")\n"""',
    "tool0; touch PWNED",
    "$(touch PWNED)",
    "`touch PWNED`",
    "tool0' && touch PWNED && echo '",
    'a"/><joint name="x',
    "camera\nframe",
    "camera frame",
    "",
    "1camera",
    "a//b",
    "a/",
    "camera-link",
    "x" * 300,
]
VALID = ["base_link", "tool0", "camera_color_optical_frame", "/robot1/base", "_private", "a/b_2"]


@pytest.mark.parametrize("name", VALID)
def test_valid_names_pass(name: str) -> None:
    assert check_frame_name(name) == name


@pytest.mark.parametrize("name", HOSTILE)
def test_hostile_names_are_refused_by_every_export(name: str) -> None:
    T = np.eye(4)
    result = {
        "setup": "eye-in-hand",
        "X": {"parent": "tool0", "child": name, "matrix": T.tolist()},
        "Y": {"parent": "base", "child": "board", "matrix": T.tolist()},
    }
    exports = [
        lambda: io.ros2_static_transform_command(T, "tool0", name),
        lambda: io.ros2_static_transform_script(T, name, "camera"),
        lambda: io.ros2_launch_snippet(T, "tool0", name),
        lambda: io.ros2_launch_snippet(T, name, "camera"),
        lambda: io.urdf_joint(T, name, "camera"),
        lambda: io.easy_handeye_yaml(result),
    ]
    if name:  # an empty joint name means the default one
        exports.append(lambda: io.urdf_joint(T, "tool0", "camera", name=name))
    for export in exports:
        with pytest.raises(InputError, match=r"not a valid frame name|must be a string"):
            export()


@pytest.mark.parametrize("name", HOSTILE[:8])
def test_hostile_frames_on_the_command_line_write_nothing(name: str, tmp_path: Path) -> None:
    d = simulate(8, rng=0)
    robot, camera = tmp_path / "robot.csv", tmp_path / "camera.csv"
    io.write_poses(robot, d.T_base_gripper)
    io.write_poses(camera, d.T_cam_target)
    launch, script = tmp_path / "x.launch.py", tmp_path / "tf.sh"
    code = main(
        [
            "calibrate",
            "--robot",
            str(robot),
            "--camera",
            str(camera),
            "--frames",
            f"base,{name},cam,board" if "," not in name else name,
            "--export",
            f"ros2-launch={launch}",
            "--export",
            f"ros2-command={script}",
            "-o",
            str(tmp_path / "r.json"),
        ]
    )
    assert code == 2
    assert not launch.exists() and not script.exists() and not (tmp_path / "r.json").exists()
    assert not (tmp_path / "PWNED").exists() and not Path("PWNED").exists()


@pytest.mark.parametrize("name", HOSTILE[:6])
def test_hostile_bag_frame_pairs_are_refused(name: str) -> None:
    with pytest.raises(InputError, match="not a valid frame name"):
        io.parse_frame_pair(f"base:{name}") if ":" not in name else check_frame_name(name)


def test_every_export_of_valid_tricky_names_parses(tmp_path: Path) -> None:
    """Names at the edge of the rule (slashes, leading underscore) give outputs that parse: the
    launch file compiles, the URDF is XML, the script is valid sh and the YAML loads."""
    T = simulate(3, rng=1).X
    parent, child = "/robot1/tool0", "_cam/optical_frame"
    launch = tmp_path / "tf.launch.py"
    launch.write_text(io.ros2_launch_snippet(T, parent, child))
    py_compile.compile(str(launch), doraise=True)
    assert f"PARENT_FRAME = {parent!r}" in launch.read_text()
    joint = ET.fromstring(io.urdf_joint(T, parent, child))
    assert joint.find("parent").attrib["link"] == parent
    script = tmp_path / "tf.sh"
    script.write_text(io.ros2_static_transform_script(T, parent, child))
    if shutil.which("sh"):
        subprocess.run(["sh", "-n", str(script)], check=True)
    yaml = pytest.importorskip("yaml")
    result = {
        "setup": "eye-in-hand",
        "X": {"parent": parent, "child": child, "matrix": T.tolist()},
        "Y": {"parent": "base", "child": "board", "matrix": np.eye(4).tolist()},
    }
    parameters = yaml.safe_load(io.easy_handeye_yaml(result))["parameters"]
    assert parameters["tracking_base_frame"] == child
    assert json.loads(json.dumps(FRAME_NAME_RULE)) == FRAME_NAME_RULE


def test_ros2_command_export_is_an_executable_script(tmp_path: Path) -> None:
    d = simulate(8, rng=0)
    robot, camera = tmp_path / "robot.csv", tmp_path / "camera.csv"
    io.write_poses(robot, d.T_base_gripper)
    io.write_poses(camera, d.T_cam_target)
    script = tmp_path / "publish.sh"
    args = ["calibrate", "--robot", str(robot), "--camera", str(camera)]
    assert main([*args, "--export", f"ros2-command={script}"]) == 0
    text = script.read_text()
    assert text.startswith("#!/bin/sh\n") and "exec ros2 run tf2_ros" in text
    assert script.stat().st_mode & 0o100
