"""Joint readings: files (csv, json, yaml) with every user error named by file and line, their
pairing with robot poses, and a JointState topic of real ROS 1 and ROS 2 bags written with
rosbags (the station scene of test_cli_bags: the robot holds still at each camera sample)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from handeye import io
from handeye.errors import InputError
from handeye.estimation.kinematics import Chain
from handeye.io.joints import MAX_JOINT_RAD, JointReadings, joints_for_poses, nearest_readings
from helpers import assert_transforms_close

NAMES = ("shoulder", "elbow", "wrist")


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# -- files: good ------------------------------------------------------------------------------


def test_csv_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(0)
    q = rng.uniform(-3, 3, (7, 3))
    stamps = 1.7e9 + np.arange(7) * 0.1 + rng.uniform(0, 1e-3, 7)
    io.write_joints(tmp_path / "j.csv", NAMES, q, stamps=stamps)
    read = io.read_joints(tmp_path / "j.csv", NAMES)
    assert read.names == NAMES
    np.testing.assert_array_equal(read.values, q)
    np.testing.assert_array_equal(read.stamps, stamps)
    np.testing.assert_array_equal(read.lines, np.arange(2, 9))
    assert read.source == str(tmp_path / "j.csv")
    assert not read.values.flags.writeable


def test_columns_are_found_by_the_chains_names_in_any_order(tmp_path):
    text = "# a log\nwrist;stamp;gripper;shoulder;elbow\n0,3;10;9;0,1;0,2\n\n0,6;11;9;0,4;0,5\n"
    read = io.read_joints(write(tmp_path, "j.csv", text), NAMES)
    np.testing.assert_allclose(read.values, [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]])
    np.testing.assert_array_equal(read.stamps, [10.0, 11.0])
    np.testing.assert_array_equal(read.lines, [3, 5])  # comments and blank lines counted


def test_columns_not_named_by_the_chain_are_taken_in_file_order(tmp_path):
    path = write(tmp_path, "j.csv", "time,q1,q2,q3\n1,0.1,0.2,0.3\n2,0.4,0.5,0.6\n")
    read = io.read_joints(path, NAMES)
    assert read.names == NAMES  # in the chain's order: the file's columns are assumed so
    np.testing.assert_allclose(read.values[1], [0.4, 0.5, 0.6])
    np.testing.assert_array_equal(read.stamps, [1.0, 2.0])
    unnamed = io.read_joints(path)
    assert unnamed.names == ("q1", "q2", "q3") and unnamed.stamps is not None


def test_degrees_are_converted_at_the_door(tmp_path):
    path = write(tmp_path, "j.csv", "a,b\n90,-180\n720,45\n")
    read = io.read_joints(path, units="deg")
    np.testing.assert_allclose(read.values, np.radians([[90, -180], [720, 45]]))
    assert read.stamps is None


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_json_and_yaml_lists(tmp_path, suffix):
    readings = [{"stamp": 5.0 + i, "joints": [0.1 * i, 0.2, -0.3]} for i in range(4)]
    if suffix == ".json":
        text = json.dumps({"poses": readings})
    else:
        text = "".join(f"- {{stamp: {r['stamp']}, joints: {r['joints']}}}\n" for r in readings)
    read = io.read_joints(write(tmp_path, f"j{suffix}", text), NAMES)
    np.testing.assert_allclose(read.values[:, 0], [0.0, 0.1, 0.2, 0.3])
    np.testing.assert_array_equal(read.stamps, [5.0, 6.0, 7.0, 8.0])
    assert read.lines is None and read.location(2).endswith("j" + suffix + " poses[2]")


def test_json_without_names_or_stamps(tmp_path):
    path = write(tmp_path, "j.json", json.dumps([{"joints": [1, 2]}, {"joints": [3, 4.5]}]))
    read = io.read_joints(path)
    assert read.names == ("joint_1", "joint_2") and read.stamps is None
    np.testing.assert_array_equal(read.values, [[1.0, 2.0], [3.0, 4.5]])


# -- files: every error names the file and the line -------------------------------------------

BAD_CSV = [
    ("", "j.csv: file is empty"),
    ("# only a comment\n", "j.csv: no header row"),
    ("0.1,0.2,0.3\n", "j.csv: no header row"),
    ("shoulder,elbow,wrist\n", r"j.csv: no joint readings \(only the header, line 1\)"),
    ("stamp,a,b,c,d\n1,2,3,4,5\n", r"j.csv line 1: .*missing column\(s\) 'shoulder', 'elbow'"),
    ("stamp,a,b\n1,2,3\n", r"j.csv line 1: 2 joint columns \(a, b\) but the chain has 3 joints"),
    ("a,b,b,c\n1,2,3,4\n", "j.csv line 1: column 'b' appears twice"),
    ("stamp,time,a,b,c\n1,2,3,4,5\n", "j.csv line 1: columns 'stamp' and 'time' are both stamps"),
    ("stamp\n1\n", "j.csv line 1: no joint columns"),
    ("a,b,c\n0.1,0.2,0.3\n0.1,0.2\n", r"j.csv line 3: expected 3 values .* found 2"),
    ("a,b,c\n0.1,0.2,0.3\n\n0.1,abc,0.3\n", "j.csv line 4: column 'b' is not a number: 'abc'"),
    ("a,b,c\n0.1,0.2,nan\n", "j.csv line 2: column 'c' is not finite: nan"),
    ("a,b,c\n0.1,0.2,inf\n", "j.csv line 2: column 'c' is not finite: inf"),
    ("stamp,a,b,c\nnan,1,2,3\n", "j.csv line 2: column 'stamp' is not finite: nan"),
    ("stamp,a,b,c\n1,1,2,3\n2,1,2,3\n1,1,2,3\n", r"stamp 1.0 appears twice \(line 2 and line 4\)"),
    (
        "a,b,c\n0.1,0.2,0.3\n0.1,90,0.3\n",
        "j.csv line 3: column 'b' is 90, beyond .*--joint-units deg",
    ),
]


@pytest.mark.parametrize("text, message", BAD_CSV)
def test_csv_errors_name_the_file_and_the_line(tmp_path, text, message):
    with pytest.raises(InputError, match=message):
        io.read_joints(write(tmp_path, "j.csv", text), NAMES)


def test_radians_within_two_turns_are_read(tmp_path):
    ok = io.read_joints(write(tmp_path, "j.csv", f"a\n{MAX_JOINT_RAD}\n{-MAX_JOINT_RAD}\n"))
    assert len(ok) == 2
    with pytest.raises(InputError, match=r"line 3: column 'a' is -12.5664, beyond"):
        io.read_joints(write(tmp_path, "j.csv", f"a\n0\n{-MAX_JOINT_RAD - 1e-6}\n"))


BAD_DOCUMENTS = [
    ("[]", "j.json: no joint readings"),
    ('{"readings": []}', "j.json: expected a list of readings"),
    ('[{"joints": [1, 2, 3]}, {"q": [1]}]', r"j.json poses\[1\]: expected an object with 'joints'"),
    (
        '[{"joints": [1, 2, 3]}, {"joints": [1, 2]}]',
        r"poses\[1\]: 'joints' has 2 values, expected 3",
    ),
    ('[{"joints": [1, "x", 3]}]', r"j.json poses\[0\]: 'joints'\[1\] is not a number: 'x'"),
    ('[{"joints": [1, true, 3]}]', r"poses\[0\]: 'joints'\[1\] is not a number: True"),
    ('[{"joints": 3}]', r"poses\[0\]: 'joints' must be a list of numbers"),
    ('[{"stamp": 1, "joints": [1, 2, 3]}, {"joints": [1, 2, 3]}]', r"poses\[1\]: stamped or not"),
    ('[{"stamp": "a", "joints": [1, 2, 3]}]', r"poses\[0\]: 'stamp' is not a number: 'a'"),
    ('[{"joints": [1, 2, 30]}]', r"j.json poses\[0\]: 'joints'\[2\] is 30, beyond"),
    ('[{"joints": [1, 2, 3]}', "j.json line 1: not valid JSON"),
]


@pytest.mark.parametrize("text, message", BAD_DOCUMENTS)
def test_document_errors_name_the_file_and_the_reading(tmp_path, text, message):
    with pytest.raises(InputError, match=message):
        io.read_joints(write(tmp_path, "j.json", text), NAMES)


def test_other_errors(tmp_path):
    with pytest.raises(InputError, match=r"nothere.csv: no such file"):
        io.read_joints(tmp_path / "nothere.csv")
    with pytest.raises(InputError, match=r"joint units must be 'rad' or 'deg', got 'grad'"):
        io.read_joints(write(tmp_path, "j.csv", "a\n1\n"), units="grad")
    with pytest.raises(InputError, match=r"j.yaml line 2: key 'joints' appears twice"):
        io.read_joints(write(tmp_path, "j.yaml", "- joints: [1]\n  joints: [2]\n"))


# -- pairing with robot poses -----------------------------------------------------------------


def readings(stamps, n=None, source="joints.csv"):
    n = len(stamps) if stamps is not None else n
    values = np.arange(n * 2, dtype=np.float64).reshape(n, 2) * 0.01
    s = None if stamps is None else np.asarray(stamps, dtype=np.float64)
    return JointReadings(("a", "b"), values, s, source, np.arange(2, n + 2, dtype=np.int64))


def robot(stamps, n=None):
    n = len(stamps) if stamps is not None else n
    s = None if stamps is None else np.asarray(stamps, dtype=np.float64)
    return readings(s, n, "robot.csv").as_poses(np.broadcast_to(np.eye(4), (n, 4, 4)))


def test_pairing_by_order_needs_equal_counts():
    paired, note = joints_for_poses(readings(None, 4), robot(None, 4))
    assert len(paired) == 4 and "by order" in note
    message = "joints.csv has 5 joint readings but robot.csv has 4 poses; .* counts must be equal"
    with pytest.raises(InputError, match=message):
        joints_for_poses(readings(None, 5), robot([1.0, 2.0, 3.0, 4.0]))


def test_pairing_by_stamp_takes_the_nearest_reading():
    joint_stamps = np.arange(0.0, 10.0, 0.01)  # 100 Hz
    poses = robot([1.003, 2.5049, 7.0])
    paired, note = joints_for_poses(readings(joint_stamps), poses)
    np.testing.assert_allclose(paired.stamps, [1.0, 2.5, 7.0])
    np.testing.assert_array_equal(paired.lines, [102, 252, 702])
    assert "by nearest stamp" in note and "largest offset 0.0049 s" in note


def test_a_robot_pose_without_a_reading_within_the_tolerance_is_named():
    poses = robot([1.0, 2.0, 3.0, 4.0])
    with pytest.raises(InputError, match=r"robot.csv line 4: no joint reading within 0.5 s"):
        joints_for_poses(readings([1.0, 2.1, 4.0]), poses)
    index, within, tol = nearest_readings(readings([1.0, 2.1, 4.0]), [1.0, 2.0, 3.0, 4.0], 0.2)
    np.testing.assert_array_equal(index, [0, 1, 1, 2])  # 3.0 is nearer 2.1 than 4.0
    np.testing.assert_array_equal(within, [True, True, False, True])
    assert tol == 0.2
    with pytest.raises(InputError, match="tolerance must be a positive number"):
        nearest_readings(readings([1.0]), [1.0], -1.0)


def test_poses_from_the_readings_keep_their_lines():
    r = readings([1.0, 2.0])
    poses = r.as_poses(np.broadcast_to(np.eye(4), (2, 4, 4)))
    assert poses.location(1) == "joints.csv line 3"
    np.testing.assert_array_equal(poses.stamps, [1.0, 2.0])
    with pytest.raises(InputError, match=r"expected \(2, 4, 4\) poses"):
        r.as_poses(np.eye(4)[None])


# -- ROS bags ---------------------------------------------------------------------------------

rosbags = pytest.importorskip("rosbags", reason="rosbags is a test dependency")
from test_io_bags import POSE, T0_NS, TF, Messages, messages_for, write_bag  # noqa: E402

JOINTS = "sensor_msgs/msg/JointState"
HOLD_NS = 400_000_000


def joint_state(msgs: Messages, ns: int, names, positions) -> object:
    cls = msgs.ts.types[JOINTS]  # type: ignore[attr-defined]
    empty = np.zeros(0)
    return cls(msgs.header(ns, ""), list(names), np.array(positions, float), empty, empty)


def two_joint_chain() -> Chain:
    links = np.stack([np.eye(4)] * 3)
    links[1, :3, 3] = [0.4, 0.0, 0.1]
    links[2, :3, 3] = [0.3, 0.05, 0.0]
    return Chain(links, [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]], ("j1", "j2"), "two")


def station_bag(tmp_path: Path, storage: str, q: np.ndarray) -> Path:
    """tf base_link -> tool0 (the chain's forward kinematics) and /joint_states at 50 Hz, the
    states naming the joints in another order, with a gripper's own states between them; the
    robot holds still at each station, the camera's pose 0.2 s into each hold."""
    msgs = messages_for(storage)
    chain = two_joint_chain()
    records = []
    for i, qi in enumerate(q):
        start = T0_NS + i * 2 * HOLD_NS
        G = chain.forward(qi)
        for ns in range(start, start + HOLD_NS + 1, 20_000_000):
            records.append(("/tf", TF, ns, msgs.tf(msgs.transform(ns, "base_link", "tool0", G))))
            state = joint_state(msgs, ns, ["j2", "j1", "finger"], [qi[1], qi[0], 0.01])
            records.append(("/joint_states", JOINTS, ns, state))
            gripper = joint_state(msgs, ns + 5_000_000, ["finger"], [0.02])
            records.append(("/joint_states", JOINTS, ns + 5_000_000, gripper))
        ns = start + HOLD_NS // 2 + 1_234_567
        C = np.eye(4)
        C[:3, 3] = [0.0, 0.0, 0.5 + 0.01 * i]
        records.append(("/camera/pose", POSE, ns, msgs.pose(ns, "camera", C)))
    return write_bag(tmp_path / f"joints_{storage}", storage, records)


Q = np.array([[0.1, -0.2], [0.5, 0.3], [-0.4, 0.8], [1.0, -0.6], [0.2, 0.1]])


@pytest.mark.parametrize("storage", ["ros1", "sqlite3", "mcap"])
def test_bag_joint_states_by_name_matched_to_the_robot_poses(tmp_path, storage):
    bag = station_bag(tmp_path, storage, Q)
    read = io.read_bag_joints(bag, "/joint_states", ("j1", "j2"))
    assert read.names == ("j1", "j2") and len(read) == 5 * 21
    assert read.source == f"{bag} /joint_states"
    assert any("left out 105 messages" in w and "finger" in w for w in read.warnings)
    np.testing.assert_array_equal(read.values[:21], np.tile(Q[0], (21, 1)))  # reordered by name
    assert np.all(np.diff(read.stamps) > 0)
    poses = io.read_bag_poses(bag, robot_frames=("base_link", "tool0"), camera_topic="/camera/pose")
    index, within, _ = nearest_readings(read, poses.stamps)
    assert within.all()
    np.testing.assert_array_equal(read.values[index], Q)
    assert_transforms_close(two_joint_chain().forward(read.values[index]), poses.T_base_gripper)


def test_bag_errors(tmp_path):
    bag = station_bag(tmp_path, "sqlite3", Q[:2])
    with pytest.raises(InputError, match=r"no message names every joint .* missing 'j3'"):
        io.read_bag_joints(bag, "/joint_states", ("j1", "j3"))
    with pytest.raises(
        InputError, match=r"topic '/joints' is not in .*did you mean '/joint_states'"
    ):
        io.read_bag_joints(bag, "/joints", ("j1", "j2"))
    with pytest.raises(InputError, match=r"has type .*PoseStamped, which does not carry joint"):
        io.read_bag_joints(bag, "/camera/pose", ("j1", "j2"))
    without = io.read_bag_joints(bag, "joint_states")  # the names of the first message
    assert without.names == ("j2", "j1", "finger") and len(without) == 2 * 21
