"""Pose files: round trips of every format, files as other tools write them, every malformed input
with its message, and atomic writes."""

from __future__ import annotations

import json
import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from handeye import io
from handeye.errors import InputError
from handeye.geometry import matrix_from_quat, quat_from_matrix, rotvec_from_matrix
from handeye.io import files
from handeye.io.formats import (
    MissingDependencyError,
    PoseSet,
    format_poses,
    read_poses,
    write_poses,
)
from handeye.sim import simulate
from helpers import assert_transforms_close, sample_transforms, transforms


def put(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def some_poses(n: int = 4, seed: int = 0) -> np.ndarray:
    return sample_transforms(np.random.default_rng(seed), (n,), "uniform", 0.5)


# -- round trips --------------------------------------------------------------------------------

WRITE_OPTIONS = [
    ("csv", {}),
    ("csv", {"rotation": "rotvec"}),
    ("csv", {"quaternion_order": "xyzw"}),
    ("tum", {}),
    ("mat4", {}),
    ("json", {}),
    ("json", {"rotation": "matrix"}),
    ("json", {"quaternion_order": "xyzw"}),
    ("yaml", {}),
    ("yaml", {"rotation": "matrix"}),
]


@pytest.mark.parametrize(("fmt", "options"), WRITE_OPTIONS)
@settings(
    max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(T=transforms(shape=(6,)), stamped=st.booleans(), units=st.sampled_from(["m", "mm"]))
def test_round_trip_is_exact(tmp_path, fmt, options, T, stamped, units):
    stamped = {"tum": True, "mat4": False}.get(fmt, stamped)
    stamps = 1.7e9 + np.cumsum(np.random.default_rng(len(T)).uniform(0.01, 1.0, len(T)))
    stamps = stamps if stamped else None
    path = tmp_path / f"poses.{fmt}"
    write_poses(path, T, stamps=stamps, units=units, **options)
    ps = read_poses(path, units=units)
    np.testing.assert_allclose(ps.poses, T, rtol=0, atol=1e-12)
    if stamped:
        np.testing.assert_array_equal(ps.stamps, stamps)
    else:
        assert ps.stamps is None
    assert len(ps) == len(T)
    assert ps.units == units
    assert ps.warnings == []
    expected_rotation = options.get("rotation", "matrix" if fmt == "mat4" else "quaternion")
    assert ps.rotation == expected_rotation


@pytest.mark.parametrize(
    ("fmt", "first_line"), [("csv", 2), ("tum", 2), ("mat4", 1), ("json", None), ("yaml", None)]
)
def test_lines_name_each_pose(tmp_path, fmt, first_line):
    T = some_poses(3)
    stamps = None if fmt == "mat4" else np.arange(3.0)
    path = tmp_path / f"poses.{fmt}"
    write_poses(path, T, stamps=stamps)
    ps = read_poses(path)
    if first_line is None:
        assert ps.lines is None
        assert ps.location(2) == f"{path} poses[2]"
    else:
        np.testing.assert_array_equal(ps.lines, first_line + np.arange(3))
        assert ps.location(2) == f"{path} line {first_line + 2}"


def test_written_csv_headers(tmp_path):
    T = some_poses(2)
    assert format_poses(T, "csv", stamps=[0.0, 1.0]).startswith("stamp,x,y,z,qw,qx,qy,qz\n")
    assert format_poses(T, "csv", quaternion_order="xyzw").startswith("x,y,z,qx,qy,qz,qw\n")
    assert format_poses(T, "csv", rotation="rotvec").startswith("x,y,z,rx,ry,rz\n")
    tum = format_poses(T, "tum", stamps=[0.0, 1.0])
    assert tum.splitlines()[0] == "# timestamp tx ty tz qx qy qz qw"
    assert len(tum.splitlines()[1].split(" ")) == 8


def test_poses_are_read_only(tmp_path):
    path = tmp_path / "p.csv"
    write_poses(path, some_poses(2))
    ps = read_poses(path)
    with pytest.raises(ValueError, match="read-only"):
        ps.poses[0, 0, 0] = 2.0


# -- csv as people and tools write it ------------------------------------------------------------


def csv_text(T: np.ndarray, columns: list[str], extra: dict[str, str], delimiter: str = ",") -> str:
    """A csv of poses T with the given columns in that order; unknown names take ``extra``."""
    q = dict(zip(["qw", "qx", "qy", "qz"], quat_from_matrix(T[:, :3, :3]).T, strict=True))
    t = dict(zip(["x", "y", "z"], T[:, :3, 3].T, strict=True))
    r = dict(zip(["rx", "ry", "rz"], rotvec_from_matrix(T[:, :3, :3]).T, strict=True))
    known = {**q, **t, **r, "stamp": np.arange(len(T)) * 0.5}
    rows = [delimiter.join(columns)]
    for i in range(len(T)):
        key = [c.strip().lower() for c in columns]
        rows.append(
            delimiter.join(repr(float(known[k][i])) if k in known else extra[k] for k in key)
        )
    return "\n".join(rows) + "\n"


def test_csv_columns_in_any_order_with_extra_columns(tmp_path):
    T = some_poses(5)
    columns = [" QX ", "frame", " Z", "qw", "x", "Y ", "qz", "Stamp", "qy", "note"]
    path = put(tmp_path, "robot.csv", csv_text(T, columns, {"frame": "tool0", "note": "ok"}))
    ps = read_poses(path)
    np.testing.assert_allclose(ps.poses, T, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ps.stamps, np.arange(5) * 0.5)
    assert ps.quaternion_order == "xwzy"  # the positional order of the quaternion columns
    q = quat_from_matrix(T[:, :3, :3])
    np.testing.assert_array_equal(ps.raw_quaternions, q[:, [1, 0, 3, 2]])


def test_csv_rotation_vectors(tmp_path):
    T = some_poses(4)
    path = put(tmp_path, "robot.csv", csv_text(T, ["rz", "x", "y", "z", "rx", "ry"], {}))
    ps = read_poses(path)
    assert ps.rotation == "rotvec"
    assert ps.raw_quaternions is None and ps.quaternion_order is None
    np.testing.assert_allclose(ps.poses, T, rtol=0, atol=1e-12)


def test_csv_with_timestamp_semicolons_and_decimal_commas(tmp_path):
    # as a spreadsheet in a German or French locale exports it
    text = "timestamp;x;y;z;qw;qx;qy;qz\n12,5;0,1;-0,2;0,3;1;0;0;0\n13,0;1;2;3;0;1;0;0\n"
    ps = read_poses(put(tmp_path, "robot.csv", text))
    np.testing.assert_array_equal(ps.stamps, [12.5, 13.0])
    np.testing.assert_allclose(ps.poses[0, :3, 3], [0.1, -0.2, 0.3])
    np.testing.assert_allclose(ps.poses[1, :3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-15)


@pytest.mark.parametrize("name", ["time", "timestamp", "t", "TIME"])
def test_csv_stamp_aliases(tmp_path, name):
    text = f"{name}, x, y, z, qw, qx, qy, qz\n3.25, 0, 0, 0, 1, 0, 0, 0\n"
    assert read_poses(put(tmp_path, "robot.csv", text)).stamps.tolist() == [3.25]


def test_csv_as_numpy_savetxt_writes_it(tmp_path):
    T = some_poses(3)
    q = quat_from_matrix(T[:, :3, :3])
    table = np.column_stack([np.arange(3.0), T[:, :3, 3], q])
    path = tmp_path / "robot.csv"
    np.savetxt(path, table, delimiter=",", header="stamp,x,y,z,qw,qx,qy,qz", fmt="%.17g")
    assert path.read_text().startswith("# stamp,x,y,z")
    ps = read_poses(path)
    np.testing.assert_allclose(ps.poses, T, rtol=0, atol=1e-12)


def test_csv_as_pandas_writes_it(tmp_path):
    # DataFrame.to_csv() with its index: an unnamed first column
    text = ",x,y,z,qx,qy,qz,qw\n0,0.5,0.0,0.0,0.0,0.0,0.0,1.0\n1,0.0,0.5,0.0,0.0,0.0,1.0,0.0\n"
    ps = read_poses(put(tmp_path, "robot.csv", text))
    assert ps.quaternion_order == "xyzw"
    np.testing.assert_allclose(ps.poses[1, :3, :3], np.diag([-1.0, -1.0, 1.0]), atol=1e-15)


def test_whitespace_csv_in_a_txt_file(tmp_path):
    text = "stamp x y z qx qy qz qw\n0.0 1 2 3 0 0 0 1\n\n1.0 4 5 6 0 0 0 1\n"
    ps = read_poses(put(tmp_path, "robot.txt", text))
    np.testing.assert_array_equal(ps.poses[:, :3, 3], [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(ps.lines, [2, 4])


def test_named_quaternion_orders_agree(tmp_path):
    T = some_poses(4)
    wxyz = read_poses(
        put(tmp_path, "a.csv", csv_text(T, ["x", "y", "z", "qw", "qx", "qy", "qz"], {}))
    )
    xyzw = read_poses(
        put(tmp_path, "b.csv", csv_text(T, ["x", "y", "z", "qx", "qy", "qz", "qw"], {}))
    )
    assert (wxyz.quaternion_order, xyzw.quaternion_order) == ("wxyz", "xyzw")
    np.testing.assert_allclose(wxyz.poses, xyzw.poses, rtol=0, atol=1e-15)
    np.testing.assert_allclose(wxyz.poses, T, rtol=0, atol=1e-12)


def test_json_quaternion_keys_agree(tmp_path):
    w, x, y, z = 0.5, 0.5, -0.5, 0.5
    a = put(
        tmp_path,
        "a.json",
        json.dumps([{"translation": [1, 2, 3], "quaternion_wxyz": [w, x, y, z]}]),
    )
    b = put(
        tmp_path,
        "b.json",
        json.dumps([{"translation": [1, 2, 3], "quaternion_xyzw": [x, y, z, w]}]),
    )
    np.testing.assert_array_equal(read_poses(a).poses, read_poses(b).poses)
    np.testing.assert_allclose(read_poses(a).poses[0, :3, :3], matrix_from_quat([w, x, y, z]))


def test_json_top_level_object_with_poses(tmp_path):
    T = some_poses(2)
    document = {"units": "m", "poses": [{"matrix": T[0].tolist()}, {"matrix": T[1].tolist()}]}
    ps = read_poses(put(tmp_path, "cam.json", json.dumps(document)))
    np.testing.assert_allclose(ps.poses, T, rtol=0, atol=1e-15)


def test_yaml_as_written_by_hand(tmp_path):
    text = (
        "poses:\n"
        "  - stamp: 0.5\n"
        "    translation: [0.1, 0.2, 0.3]\n"
        "    quaternion_xyzw: [0, 0, 0, 1]\n"
        "  - stamp: 1.5\n"
        "    translation: [0.4, 0.5, 0.6]\n"
        "    quaternion_xyzw: [1, 0, 0, 0]\n"
    )
    ps = read_poses(put(tmp_path, "cam.yml", text))
    np.testing.assert_array_equal(ps.stamps, [0.5, 1.5])
    np.testing.assert_allclose(ps.poses[1, :3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-15)


# -- tum and mat4 as their tools write them --------------------------------------------------------


def test_tum_as_the_tum_tools_write_it(tmp_path):
    # the TUM RGB-D benchmark's groundtruth.txt: comment header, 4 decimals, quaternions xyzw
    q_xyzw = np.array([[0.6132, 0.5962, -0.3311, -0.3986], [0.6123, 0.5939, -0.3432, -0.3932]])
    text = (
        "# ground truth trajectory\n"
        "# file: 'rgbd_dataset_freiburg1_xyz.bag'\n"
        "# timestamp tx ty tz qx qy qz qw\n"
        "1305031098.6659 1.3563 0.6305 1.6380 0.6132 0.5962 -0.3311 -0.3986\n"
        "\n"
        "1305031098.6758 1.3543 0.6306 1.6360 0.6123 0.5939 -0.3432 -0.3932\n"
    )
    ps = read_poses(put(tmp_path, "groundtruth.txt", text))
    assert ps.quaternion_order == "xyzw"
    np.testing.assert_array_equal(ps.stamps, [1305031098.6659, 1305031098.6758])
    np.testing.assert_array_equal(ps.lines, [4, 6])
    q = q_xyzw[:, [3, 0, 1, 2]]
    expected = matrix_from_quat(q / np.linalg.norm(q, axis=-1, keepdims=True))
    np.testing.assert_allclose(ps.poses[:, :3, :3], expected, atol=1e-15)
    np.testing.assert_array_equal(ps.raw_quaternions, q_xyzw)
    # 4 decimals leave the norm off 1 by more than rounding: normalised, and said so
    assert len(ps.warnings) == 1
    assert re.fullmatch(
        r".*groundtruth\.txt lines 4, 6: quaternion norm off 1 .*normalised", ps.warnings[0]
    )


def test_mat4_comma_separated_with_comments(tmp_path):
    T = some_poses(2)
    rows = "\n".join(", ".join(repr(v) for v in M.ravel().tolist()) for M in T)
    ps = read_poses(put(tmp_path, "hand.mat4", f"# robot poses, row-major\n{rows}\n"))
    np.testing.assert_allclose(ps.poses, T, rtol=0, atol=1e-15)


def test_kuka_robot_poses(kuka_dir):
    path = kuka_dir / "RobotPosesVec.txt"
    ps = read_poses(path)
    expected = np.loadtxt(path).reshape(-1, 4, 4)
    assert len(ps) == 28
    assert ps.rotation == "matrix" and ps.stamps is None and ps.warnings == []
    np.testing.assert_array_equal(ps.lines, np.arange(1, 29))
    np.testing.assert_allclose(ps.poses, expected, rtol=0, atol=1e-8)  # printed to 9 decimals
    assert np.all(np.linalg.norm(ps.poses[:, :3, 3], axis=-1) < 3.0)  # metres, not millimetres


# -- quaternion order ---------------------------------------------------------------------------


def test_with_quaternion_order_re_reads_xyzw(tmp_path):
    # the classic mistake: a wxyz header over numbers in scipy's xyzw order
    T = some_poses(5)
    q_xyzw = quat_from_matrix(T[:, :3, :3])[:, [1, 2, 3, 0]]
    rows = [
        ",".join(repr(v) for v in [*T[i, :3, 3].tolist(), *q_xyzw[i].tolist()]) for i in range(5)
    ]
    path = put(tmp_path, "robot.csv", "x,y,z,qw,qx,qy,qz\n" + "\n".join(rows) + "\n")
    ps = read_poses(path)
    assert ps.quaternion_order == "wxyz"
    assert not np.allclose(ps.poses, T, atol=1e-6)
    fixed = ps.with_quaternion_order("xyzw")
    assert fixed.quaternion_order == "xyzw"
    assert_transforms_close(fixed.poses, T, 1e-12, 1e-12)
    np.testing.assert_array_equal(fixed.raw_quaternions, ps.raw_quaternions)
    assert "re-read as xyzw" in fixed.warnings[-1]
    back = fixed.with_quaternion_order("wxyz")
    np.testing.assert_allclose(back.poses, ps.poses, rtol=0, atol=1e-15)
    np.testing.assert_allclose(read_poses(path, quaternion_order="xyzw").poses, fixed.poses, atol=0)


def test_quaternion_order_override_on_tum(tmp_path):
    # a "TUM" file whose writer put w first
    text = "0.0 1 2 3 0.0 1.0 0.0 0.0\n"  # w=0, x=1: a half turn about x
    ps = read_poses(put(tmp_path, "traj.tum", text), quaternion_order="wxyz")
    np.testing.assert_allclose(ps.poses[0, :3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-15)
    assert read_poses(tmp_path / "traj.tum").quaternion_order == "xyzw"


def test_quaternion_order_needs_quaternions(tmp_path):
    path = tmp_path / "p.mat4"
    write_poses(path, some_poses(2))
    with pytest.raises(
        InputError, match=r"p\.mat4 has no quaternions \(its rotations are matrices\)"
    ):
        read_poses(path, quaternion_order="xyzw")
    with pytest.raises(InputError, match="has no quaternions"):
        read_poses(path).with_quaternion_order("xyzw")
    with pytest.raises(InputError, match="quaternion_order must be 'wxyz' or 'xyzw', got 'wzyx'"):
        read_poses(path, quaternion_order="wzyx")


# -- repairs, with warnings ---------------------------------------------------------------------


def test_near_unit_quaternions_are_normalised_with_a_warning(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = "x,y,z,qw,qx,qy,qz\n0,0,0,1.0005,0,0,0\n0,0,0,1,0,0,0\n0,0,0,0,0,0,0.9998\n"
    Path("robot.csv").write_text(text)
    ps = read_poses("robot.csv")
    assert ps.warnings == [
        "robot.csv lines 2, 4: quaternion norm off 1 by up to 5.0e-04; normalised"
    ]
    np.testing.assert_allclose(ps.poses[:, :3, :3], [np.eye(3), np.eye(3), np.diag([-1, -1, 1])])
    assert ps.raw_quaternions[0, 0] == 1.0005  # as in the file


def test_rounding_in_a_file_is_not_a_warning(tmp_path):
    text = "x,y,z,qw,qx,qy,qz\n0,0,0,0.70710678,0.70710678,0,0\n"
    ps = read_poses(put(tmp_path, "robot.csv", text))
    assert ps.warnings == []
    np.testing.assert_allclose(np.linalg.det(ps.poses[0, :3, :3]), 1.0, atol=1e-15)


def test_many_repaired_lines_are_summarised(tmp_path):
    rows = "".join("0,0,0,1.0002,0,0,0\n" for _ in range(12))
    ps = read_poses(put(tmp_path, "robot.csv", "x,y,z,qw,qx,qy,qz\n" + rows))
    assert "lines 2, 3, 4, 5, 6, 7, 8, 9, 10, 11 and 2 more:" in ps.warnings[0]


def test_near_rotation_matrices_are_projected_with_a_warning(tmp_path):
    T = some_poses(3)
    off = T.copy()
    off[1, :3, :3] *= 1.0 + 2e-4
    rows = "\n".join(" ".join(repr(v) for v in M.ravel().tolist()) for M in off)
    ps = read_poses(put(tmp_path, "hand.mat4", rows + "\n"))
    assert len(ps.warnings) == 1
    assert "hand.mat4 line 2: rotation off orthonormal by up to 4.0e-04" in ps.warnings[0]
    np.testing.assert_allclose(ps.poses, T, rtol=0, atol=1e-12)  # the nearest rotation


# -- malformed input: one message each -----------------------------------------------------------

Q = "0,0,0,1,0,0,0"
EYE = " ".join(repr(v) for v in np.eye(4).ravel().tolist())
BAD_FILES = [
    (
        "robot.csv",
        f"x,y,z,qw,qx,qy,qz\n{Q}\n0,0,0,abc,0,0,0\n",
        r"robot\.csv line 3: column 'qw' is not a number: 'abc'",
    ),
    (
        "robot.csv",
        "x,y,z,qw,qx,qy\n0,0,0,1,0,0\n",
        r"robot\.csv: missing column\(s\) 'qz' \(found: x, y, z, qw, qx, qy\)",
    ),
    (
        "robot.csv",
        "stamp,x,y,z\n0,1,2,3\n",
        r"robot\.csv: missing column\(s\) 'qw', 'qx', 'qy', 'qz' \(or rx, ry, rz for a rotation "
        r"vector\) \(found: stamp, x, y, z\)",
    ),
    ("robot.csv", "x,y,z,rx,ry\n0,0,0,0,0\n", r"robot\.csv: missing column\(s\) 'rz'"),
    (
        "robot.csv",
        f"x,y,z,qw,qx,qy,qz\n{Q}\n0,0,0,1,0,0\n",
        r"robot\.csv line 3: expected 7 values \(one per header column\), found 6",
    ),
    (
        "robot.csv",
        "x,y,z,qw,qx,qy,qz,rx,ry,rz\n0,0,0,1,0,0,0,0,0,0\n",
        r"robot\.csv line 1: both quaternion \(qw, qx, qy, qz\) and rotation-vector",
    ),
    (
        "robot.csv",
        "x,y,z,X,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n",
        r"robot\.csv line 1: column 'x' appears twice",
    ),
    (
        "robot.csv",
        "time,stamp,x,y,z,qw,qx,qy,qz\n0,0,0,0,0,1,0,0,0\n",
        r"robot\.csv line 1: columns 'stamp' and 'time' are both stamps",
    ),
    ("robot.csv", f"{Q}\n", r"robot\.csv: no header row"),
    ("robot.csv", "", r"robot\.csv: file is empty"),
    ("robot.csv", "  \n\n\t\n", r"robot\.csv: file is empty"),
    ("robot.csv", "x,y,z,qw,qx,qy,qz\n", r"robot\.csv: no poses"),
    (
        "robot.csv",
        f"stamp,x,y,z,qw,qx,qy,qz\n1.5,{Q}\n2,{Q}\n1.5,{Q}\n",
        r"robot\.csv: stamp 1\.5 appears twice \(line 2 and line 4\)",
    ),
    (
        "robot.csv",
        "x,y,z,qw,qx,qy,qz\nnan,0,0,1,0,0,0\n",
        r"robot\.csv line 2: column 'x' is not finite: nan",
    ),
    (
        "robot.csv",
        "x,y,z,qw,qx,qy,qz\n0,0,0,1.1,0,0,0\n",
        r"robot\.csv line 2: quaternion has norm 1\.1, not 1 \(tolerance 0\.001\)",
    ),
    (
        "robot.csv",
        "x,y,z,qw,qx,qy,qz\n0,0,0,0,0,0,0\n",
        r"robot\.csv line 2: quaternion has norm 0,",
    ),
    (
        "traj.tum",
        "0 0 0 0 0 0 0 1\n# comment\n1 0 0 0 0 0 1\n",
        r"traj\.tum line 3: expected 8 numbers, found 7 \(tum: stamp x y z qx qy qz qw\)",
    ),
    ("traj.tum", "0 0 0 0 inf 0 0 1\n", r"traj\.tum line 1: column 'qx' is not finite: inf"),
    ("traj.tum", "0 0 0 0 0 0 0 one\n", r"traj\.tum line 1: column 'qw' is not a number: 'one'"),
    (
        "poses.txt",
        f"{EYE}\n{EYE}\n{EYE.rsplit(' ', 1)[0]}\n",
        r"poses\.txt line 3: expected 16 numbers, found 15",
    ),
    (
        "poses.mat4",
        "1 0 0 0 0 1 0 0 0 0 1 0 0 0 1 1\n",
        r"poses\.mat4 line 1: last row is \[0 0 1 1\], expected \[0 0 0 1\]",
    ),
    (
        "poses.mat4",
        "1.1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n",
        r"poses\.mat4 line 1: rotation part is not orthonormal \(max \|R\^T R - I\| = 2\.1e-01",
    ),
    (
        "poses.mat4",
        "-1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n",
        r"poses\.mat4 line 1: rotation part has determinant -1\.000: a reflection",
    ),
    (
        "poses.mat4",
        "1 0 0 0 0 1 x 0 0 0 1 0 0 0 0 1\n",
        r"poses\.mat4 line 1: entry \[1, 2\] is not a number: 'x'",
    ),
    (
        "poses.json",
        '[{"matrix": [[1, 0, 0, 0], [0, 1, 0, 0]}]',
        r"poses\.json line 1: not valid JSON: .* \(column \d+\)",
    ),
    (
        "poses.json",
        '[{"translation": [0, 0, 0]}]',
        r"poses\.json poses\[0\]: expected 'matrix', or 'translation' with one of "
        r"'quaternion_wxyz' and 'quaternion_xyzw' \(found keys: 'translation'\)",
    ),
    (
        "poses.json",
        '[{"translation": [0, 0, 0], "quaternion_wxyz": [1, 0, 0, 0], '
        '"quaternion_xyzw": [0, 0, 0, 1]}]',
        r"poses\.json poses\[0\]: expected 'matrix', or",
    ),
    (
        "poses.json",
        f'[{{"matrix": {np.eye(4).tolist()}}}, '
        '{"translation": [0, 0, 0], "quaternion_wxyz": [1, 0, 0, 0]}]',
        r"poses\.json poses\[1\]: gives its rotation as 'quaternion_wxyz' but poses\[0\] as "
        r"'matrix'",
    ),
    (
        "poses.json",
        '[{"stamp": 1, "translation": [0, 0, 0], "quaternion_wxyz": [1, 0, 0, 0]}, '
        '{"translation": [0, 0, 0], "quaternion_wxyz": [1, 0, 0, 0]}]',
        r"poses\.json poses\[1\]: stamped or not unlike poses\[0\]",
    ),
    (
        "poses.json",
        f'[{{"matrix": {np.eye(4).tolist()}}}, {{"matrix": {np.eye(4)[:3].tolist()}}}]',
        r"poses\.json poses\[1\]: 'matrix' must be 4 x 4 numbers, got \[\[1\.0",
    ),
    (
        "poses.json",
        '[{"translation": [0, "a", 0], "quaternion_wxyz": [1, 0, 0, 0]}]',
        r"poses\.json poses\[0\]: 'translation'\[1\] is not a number: 'a'",
    ),
    (
        "poses.json",
        '[{"translation": [NaN, 0, 0], "quaternion_wxyz": [1, 0, 0, 0]}]',
        r"poses\.json poses\[0\]: 'translation'\[0\] is not finite: nan",
    ),
    (
        "poses.json",
        '[{"stamp": "a", "translation": [0, 0, 0], "quaternion_wxyz": [1, 0, 0, 0]}]',
        r"poses\.json poses\[0\]: 'stamp' is not a number: 'a'",
    ),
    (
        "poses.json",
        '[{"stamp": 1, "translation": [0, 0, 0], "quaternion_wxyz": [1, 0, 0, 0]}, '
        '{"stamp": 1.0, "translation": [0, 0, 0], "quaternion_wxyz": [1, 0, 0, 0]}]',
        r"poses\.json: stamp 1\.0 appears twice \(poses\[0\] and poses\[1\]\)",
    ),
    ("poses.json", '{"frames": []}', r"poses\.json: expected a list of poses or an object with"),
    ("poses.json", "[]", r"poses\.json: no poses"),
    ("poses.json", '["pose"]', r"poses\.json poses\[0\]: expected an object, found str"),
    ("poses.yaml", "- matrix: [1, 2\n- stamp: 3\n", r"poses\.yaml line \d+: not valid YAML"),
    (
        "poses.txt",
        "1 2 3 4 5 6 7\n",
        r"poses\.txt: cannot tell the format from the content: line 1 has 7 numbers",
    ),
    ("poses.txt", "# nothing yet\n", r"poses\.txt: no poses \(only comments\)"),
]


@pytest.mark.parametrize(("name", "text", "message"), BAD_FILES)
def test_malformed_files_name_file_line_and_problem(tmp_path, monkeypatch, name, text, message):
    monkeypatch.chdir(tmp_path)  # messages start with the name as given
    Path(name).write_text(text)
    with pytest.raises(InputError, match=f"^{message}"):
        read_poses(name)


def test_missing_and_unreadable_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputError, match=r"^absent\.csv: no such file$"):
        read_poses("absent.csv")
    Path("binary.csv").write_bytes(b"\xff\xfe\x00x,y")
    with pytest.raises(InputError, match=r"^binary\.csv: not a UTF-8 text file \(byte 0\)"):
        read_poses("binary.csv")


def test_bad_options(tmp_path):
    path = put(tmp_path, "robot.csv", f"x,y,z,qw,qx,qy,qz\n{Q}\n")
    with pytest.raises(InputError, match=r"units must be 'm' or 'mm', got 'cm'"):
        read_poses(path, units="cm")
    with pytest.raises(InputError, match=r"unknown pose format 'xml'; known: csv, tum, mat4, json"):
        read_poses(path, format="xml")


# -- format detection -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("fmt", "name"),
    [
        ("csv", "a.txt"),
        ("tum", "a.txt"),
        ("mat4", "a.txt"),
        ("json", "a.txt"),
        ("json", "a"),
        ("tum", "a"),
        ("mat4", "a.dat"),
        ("yaml", "a.yml"),
        ("yaml", "a.txt"),
        ("tum", "a.tum"),
    ],
)
def test_format_from_extension_or_content(tmp_path, fmt, name):
    T = some_poses(3)
    stamps = None if fmt == "mat4" else np.arange(3.0)
    path = tmp_path / name
    path.write_text(format_poses(T, fmt, stamps=stamps))
    ps = read_poses(path)
    np.testing.assert_allclose(ps.poses, T, rtol=0, atol=1e-12)


def test_format_argument_overrides_the_extension(tmp_path):
    T = some_poses(2)
    path = put(tmp_path, "trajectory.csv", format_poses(T, "tum", stamps=[0.0, 1.0]))
    with pytest.raises(InputError, match="no header row"):
        read_poses(path)
    np.testing.assert_allclose(read_poses(path, format="tum").poses, T, rtol=0, atol=1e-12)


def test_yaml_without_pyyaml(tmp_path, monkeypatch):
    path = tmp_path / "poses.yaml"
    write_poses(path, some_poses(2))
    monkeypatch.setitem(sys.modules, "yaml", None)  # import yaml now raises ImportError
    with pytest.raises(
        MissingDependencyError, match=r"needs PyYAML.*pip install 'handeye\[yaml\]'"
    ):
        read_poses(path)
    with pytest.raises(ImportError):
        write_poses(tmp_path / "other.yaml", some_poses(2))
    assert issubclass(MissingDependencyError, InputError)


# -- writer errors --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"format": "tum"}, r"the tum format needs stamps \(its first column\)"),
        ({"format": "mat4", "stamps": [0.0, 1.0]}, r"mat4 has no place for stamps"),
        (
            {"format": "csv", "rotation": "matrix"},
            r"csv cannot store rotations as 'matrix', only \('quaternion', 'rotvec'\)",
        ),
        (
            {"format": "tum", "stamps": [0.0, 1.0], "quaternion_order": "wxyz"},
            r"tum stores quaternions as xyzw by definition",
        ),
        (
            {"format": "mat4", "quaternion_order": "xyzw"},
            r"quaternion_order does not apply: mat4 writes matrices",
        ),
        (
            {"format": "csv", "stamps": [0.0]},
            r"stamps must have shape \(2,\) like the poses; got \(1,\)",
        ),
        ({"format": "csv", "stamps": [0.0, np.inf]}, r"stamps\[1\] is not finite: inf"),
        (
            {"format": "csv", "stamps": [3.0, 3.0]},
            r"stamps\[0\] and stamps\[1\] are equal \(3\.0\)",
        ),
        ({"format": "csv", "units": "inch"}, r"units must be 'm' or 'mm', got 'inch'"),
        ({"format": "xml"}, r"unknown pose format 'xml'"),
    ],
)
def test_writer_refuses_what_a_format_cannot_hold(kwargs, message):
    with pytest.raises(InputError, match=message):
        format_poses(some_poses(2), **kwargs)


def test_writer_checks_the_poses(tmp_path):
    T = some_poses(3)
    T[2, :3, :3] = T[2, :3, :3] @ np.diag([1.0, 1.0, -1.0])
    with pytest.raises(InputError, match=r"poses\[2\]: rotation part has determinant -1"):
        write_poses(tmp_path / "p.csv", T)
    with pytest.raises(InputError, match=r"cannot tell a pose format from the name '.*p\.dat'"):
        write_poses(tmp_path / "p.dat", some_poses(2))
    assert list(tmp_path.iterdir()) == []


# -- atomic writes --------------------------------------------------------------------------------


def test_atomic_write_replaces_the_file(tmp_path):
    path = tmp_path / "out.csv"
    files.atomic_write(path, "old\n")
    files.atomic_write(path, "new\n")
    assert path.read_text() == "new\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


@pytest.mark.parametrize("failing", ["fsync", "replace"])
def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch, failing):
    path = tmp_path / "robot.csv"
    write_poses(path, some_poses(3))
    before = path.read_text()

    def fail(*args: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(files.os, failing, fail)
    with pytest.raises(InputError, match=r"cannot write .*robot\.csv: No space left on device"):
        write_poses(path, some_poses(5, seed=1))
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["robot.csv"]


def test_interrupted_write_cleans_up_and_reraises(tmp_path, monkeypatch):
    path = tmp_path / "result.json"
    path.write_text("{}\n")

    def interrupt(fd: int) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(files.os, "fsync", interrupt)
    with pytest.raises(KeyboardInterrupt):
        files.atomic_write(path, "{" + '"a": 1, ' * 100_000 + "}")
    assert path.read_text() == "{}\n"
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]


def test_no_file_is_created_when_writing_fails(tmp_path, monkeypatch):
    monkeypatch.setattr(files.os, "replace", lambda *a: (_ for _ in ()).throw(OSError(5, "I/O")))
    with pytest.raises(InputError):
        files.atomic_write(tmp_path / "new.json", "{}")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(os.name != "posix", reason="POSIX permissions")
def test_atomic_write_keeps_permissions(tmp_path):
    path = tmp_path / "calib.json"
    path.write_text("{}")
    path.chmod(0o640)
    files.atomic_write(path, "[]")
    assert stat.S_IMODE(path.stat().st_mode) == 0o640
    old = os.umask(0o027)
    try:
        files.atomic_write(tmp_path / "fresh.json", "[]")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "fresh.json").stat().st_mode) == 0o640


def test_atomic_write_into_a_missing_directory(tmp_path):
    with pytest.raises(InputError, match=r"cannot write .*nowhere.*: No such file or directory"):
        files.atomic_write(tmp_path / "nowhere" / "x.json", "{}")


def test_pose_set_is_what_read_poses_returns(tmp_path):
    path = tmp_path / "p.json"
    write_poses(path, some_poses(2), stamps=[0.0, 1.0])
    ps = read_poses(path)
    assert isinstance(ps, PoseSet)
    assert ps.source == str(path)
    assert ps.locations([0, 1]) == f"{path} poses[0], poses[1]"


def test_io_is_an_edge_imported_lazily():
    # layer 7: `import handeye` does not load it, and it loads no PyYAML until a yaml file needs it
    code = (
        "import sys, handeye; assert 'handeye.io' not in sys.modules; "
        "import handeye.io; assert 'yaml' not in sys.modules, 'yaml imported eagerly'"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


@pytest.mark.parametrize("fmt", io.FORMATS)
def test_the_format_table_names_every_format_and_its_default_name_reads_back(fmt, tmp_path):
    """One table of formats and names (``io.SUFFIXES``, ``io.DEFAULT_SUFFIX``): a file written
    under the default name of its format is read back as that format without naming it."""
    assert set(io.SUFFIXES) == set(io.DEFAULT_SUFFIX) == set(io.FORMATS)
    d = simulate(4, rng=0)
    path = tmp_path / f"poses{io.DEFAULT_SUFFIX[fmt]}"
    stamps = np.arange(4.0) if fmt == "tum" else None
    io.write_poses(path, d.T_base_gripper, stamps=stamps, format=fmt)
    back = io.read_poses(path)
    np.testing.assert_allclose(back.poses, d.T_base_gripper, atol=1e-9)


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        (
            "bool.json",
            '[{"translation": [true, 0, 0], "quaternion_wxyz": [1, 0, 0, 0]}]',
            r"poses\[0\]: 'translation'\[0\] is not a number: True",
        ),
        (
            "string.json",
            '[{"translation": [0, 0, 0], "quaternion_wxyz": ["0.96", 0, 0, 0]}]',
            r"'quaternion_wxyz'\[0\] is not a number: '0.96'",
        ),
        (
            "matrix.json",
            '[{"matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, "0"], [0, 0, 0, 1]]}]',
            r"'matrix'\[2\]\[3\] is not a number: '0'",
        ),
        (
            "duplicate.json",
            '[{"translation": [0, 0, 0], "translation": [1, 0, 0], '
            '"quaternion_wxyz": [1, 0, 0, 0]}]',
            "key 'translation' appears twice",
        ),
        ("deep.json", "[" * 100000 + "]" * 100000, "nested too deeply"),
        (
            "long.json",
            '[{"translation": [%s, 0, 0], "quaternion_wxyz": [1, 0, 0, 0]}]' % ("9" * 5000),
            "an integer of 5000 digits",
        ),
        (
            "duplicate.yaml",
            "- translation: [0, 0, 0]\n  translation: [1, 0, 0]\n  quaternion_wxyz: [1, 0, 0, 0]\n",
            "line 2: key 'translation' appears twice",
        ),
        (
            "yes.yaml",
            "- translation: [yes, 0, 0]\n  quaternion_wxyz: [1, 0, 0, 0]\n",
            r"'translation'\[0\] is not a number: True",
        ),
        ("deep.yaml", "[" * 100000 + "]" * 100000, "not valid YAML|nested too deeply"),
    ],
)
def test_json_and_yaml_numbers_are_numbers_and_keys_unique(name, text, message, tmp_path):
    """No silent coercion (``true`` read as 1, ``"0.96"`` as a number), no last-key-wins, and a
    hostile document (nested 100000 deep, a 5000-digit integer) is a one-line error."""
    if name.endswith(".yaml"):
        pytest.importorskip("yaml")
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        read_poses(path)
