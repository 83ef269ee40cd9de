"""``handeye calibrate --joints`` and ``--joints-topic``: the joint readings and the kinematics
at the door (every usage error one line, exit 2), what reaches ``handeye.calibrate`` (the
readings of the robot poses, in their order, and the chain), and the calibrations end to end:
``handeye simulate --arm`` then ``handeye calibrate --joints``, from files, from joints alone,
through a URDF and from a ROS bag."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import handeye
from handeye import io
from handeye.cli import main
from handeye.estimation.kinematics import Chain
from handeye.geometry import rotation_distance, transform_inverse, translation_distance
from handeye.sim.arms import get_arm, simulate_arm
from handeye.sim.trajectories import add_noise


def ur5e_chain() -> Chain:
    a = get_arm("ur5e")
    return Chain.from_dh(a.convention, a.a, a.d, a.alpha, a.offset, a.flange, name=a.name)


@pytest.fixture(scope="module")
def sim(tmp_path_factory) -> Path:
    """``handeye simulate --arm ur5e``: robot.csv, camera.csv, joints.csv, truth.json."""
    folder = tmp_path_factory.mktemp("sim") / "d"
    assert main(["simulate", "--arm", "ur5e", "--poses", "15", "-o", str(folder)]) == 0
    return folder


def files(sim: Path, *names: str) -> list[str]:
    return [str(sim / name) for name in names]


def test_simulate_arm_writes_the_joint_readings_of_the_robot_poses(sim):
    chain = ur5e_chain()
    joints = io.read_joints(sim / "joints.csv", chain.joint_names)
    assert (sim / "joints.csv").read_text().splitlines()[0] == ",".join(chain.joint_names)
    truth = json.loads((sim / "truth.json").read_text())
    np.testing.assert_array_equal(joints.values, truth["joint_readings_rad"])
    robot = io.read_poses(sim / "robot.csv")
    np.testing.assert_allclose(chain.forward(joints.values), robot.poses, atol=1e-12)


def test_simulate_arm_stamps_the_joints_with_the_poses(tmp_path):
    args = ["simulate", "--arm", "panda", "--poses", "4", "--stamps", "-o", str(tmp_path)]
    assert main([*args, "--format", "tum"]) == 0
    joints, robot = io.read_joints(tmp_path / "joints.csv"), io.read_poses(tmp_path / "robot.tum")
    assert joints.names == tuple(f"joint_{k}" for k in range(1, 8))
    np.testing.assert_array_equal(joints.stamps, robot.stamps)


# -- usage errors -----------------------------------------------------------------------------

USAGE = [
    (["--joints", "J"], "--joints J needs the robot's kinematics: --urdf FILE --tip LINK or --arm"),
    (["--joints", "J", "--urdf", "arm.urdf"], "--urdf arm.urdf needs --tip LINK"),
    (["--joints", "J", "--urdf", "u", "--tip", "t", "--arm", "ur5e"], "not both"),
    (["--joints", "J", "--arm", "ur5e", "--tip", "t"], "--tip and --base name links of a URDF"),
    (["--arm", "ur5e"], "--arm gives the kinematics of joint readings: give --joints FILE"),
    (["--robot-model", "links"], "--robot-model applies to joint readings"),
    (["--joint-units", "deg"], "--joint-units applies to joint readings"),
    (["--joints-topic", "/joint_states", "--arm", "ur5e"], "reads joint states from a bag"),
    (["--joints", "J", "--joints-topic", "/j", "--arm", "ur5e"], "not both"),
]


@pytest.mark.parametrize("extra, message", USAGE)
def test_usage_errors_are_one_line(sim, capsys, extra, message):
    argv = ["calibrate", "--robot", *files(sim, "robot.csv"), "--camera", *files(sim, "camera.csv")]
    assert main([*argv, *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("handeye: error: ") and err.count("\n") == 1
    assert message in err


def test_joints_are_refused_where_they_do_not_go_yet(sim, capsys):
    joints = ["--joints", str(sim / "joints.csv"), "--arm", "ur5e"]
    robot, camera = files(sim, "robot.csv", "camera.csv")
    bag = ["--bag", str(sim), "--robot-frames", "a:b", "--camera-topic", "/c"]
    cases = [
        (["--robot", robot, "--camera", camera, "--camera", camera], "not yet with several"),
        (["--robot", robot, "--camera", camera, "--time-offset", "auto"], "not yet with --time"),
        (bag, "read the joints from the bag: --joints-topic TOPIC"),
        (["--robot", robot, "--camera", camera, "--method", "tsai"], "needs --method auto"),
        (["--robot", robot, "--camera", camera, "--scale", "auto"], "needs a fixed scale"),
    ]
    for argv, message in cases:
        assert main(["calibrate", *argv, *joints]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, err


def test_joints_and_poses_of_different_counts_name_both_files(sim, tmp_path, capsys):
    lines = (sim / "robot.csv").read_text().splitlines(keepends=True)
    short = tmp_path / "robot.csv"
    short.write_text("".join(lines[:11]))
    argv = ["calibrate", "--robot", str(short), "--camera", str(sim / "camera.csv")]
    assert main([*argv, "--joints", str(sim / "joints.csv"), "--arm", "ur5e"]) == 2
    err = capsys.readouterr().err
    assert f"{sim / 'joints.csv'} has 15 joint readings but {short} has 10 poses" in err


def test_a_joint_file_in_degrees_read_as_radians_says_so(sim, tmp_path, capsys):
    chain = ur5e_chain()
    joints = io.read_joints(sim / "joints.csv", chain.joint_names)
    io.write_joints(tmp_path / "deg.csv", chain.joint_names, np.degrees(joints.values))
    argv = ["calibrate", *("--camera", str(sim / "camera.csv"), "--arm", "ur5e")]
    assert main([*argv, "--joints", str(tmp_path / "deg.csv")]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'deg.csv'} line 2: column" in err and "--joint-units deg" in err


def test_joints_that_do_not_give_the_robot_poses_name_both_lines(sim, tmp_path, capsys):
    chain = ur5e_chain()
    q = io.read_joints(sim / "joints.csv", chain.joint_names).values.copy()
    q[6:, [1, 2]] = q[6:, [2, 1]]  # from the 7th reading on, two joints swapped
    io.write_joints(tmp_path / "joints.csv", chain.joint_names, q)
    argv = ["calibrate", "--robot", str(sim / "robot.csv"), "--camera", str(sim / "camera.csv")]
    assert main([*argv, "--joints", str(tmp_path / "joints.csv"), "--arm", "ur5e"]) == 2
    err = capsys.readouterr().err
    where = f"{sim / 'robot.csv'} line 8 (joints: {tmp_path / 'joints.csv'} line 8)"
    assert err.startswith(f"handeye: error: {where}: the forward kinematics of ur5e"), err
    assert "(9 of 15 poses beyond 1 mm / 0.1 deg)" in err and err.count("\n") == 1


# -- what reaches handeye.calibrate -----------------------------------------------------------


@pytest.fixture
def captured(monkeypatch):
    """``handeye.calibrate`` recording the joint arguments and calibrating without them (so that
    the wiring is tested whatever the core does with them)."""
    calls: list[dict] = []
    real = handeye.calibrate

    def calibrate(G, T, *, joints=None, kinematics=None, robot_model=None, **kwargs):
        calls.append({"G": G, "joints": joints, "kinematics": kinematics, "model": robot_model})
        return real(G, T, **kwargs)

    monkeypatch.setattr(handeye, "calibrate", calibrate)
    return calls


def test_the_readings_of_the_paired_poses_reach_calibrate(sim, tmp_path, captured, capsys):
    """Stamped files: the camera misses poses 3 and 8, the joints are logged at 50 Hz (in
    degrees, their columns in another order): each robot pose gets its own reading."""
    chain = ur5e_chain()
    q = io.read_joints(sim / "joints.csv", chain.joint_names).values
    robot, camera = io.read_poses(sim / "robot.csv"), io.read_poses(sim / "camera.csv")
    stamps = 100.0 + 2.0 * np.arange(15)
    io.write_poses(tmp_path / "robot.csv", robot.poses, stamps=stamps)
    seen = np.setdiff1d(np.arange(15), [3, 8])
    io.write_poses(tmp_path / "camera.csv", camera.poses[seen], stamps=stamps[seen] + 0.003)
    log = np.arange(99.0, 130.0, 0.02)
    nearest = np.abs(log[:, None] - stamps).argmin(axis=1)
    moving = np.degrees(q[nearest]) + 5.0 * (np.abs(log - stamps[nearest]) > 0.011)[:, None]
    order = [5, 0, 3, 1, 4, 2]
    names = [chain.joint_names[k] for k in order]
    io.write_joints(tmp_path / "joints.csv", names, moving[:, order], stamps=log + 0.004)
    argv = ["calibrate", *("--robot", str(tmp_path / "robot.csv")), "--json"]
    argv += ["--camera", str(tmp_path / "camera.csv"), "--joints", str(tmp_path / "joints.csv")]
    argv += ["--arm", "ur5e", "--joint-units", "deg", "--robot-model", "links"]
    assert main(argv) == 0, capsys.readouterr().err
    (call,) = captured
    np.testing.assert_allclose(call["joints"], q[seen], atol=1e-12)
    np.testing.assert_allclose(call["G"], robot.poses[seen], atol=1e-12)
    assert call["kinematics"].joint_names == chain.joint_names and call["model"] == "links"
    inputs = json.loads(capsys.readouterr().out)["inputs"]
    assert inputs["joints"] == str(tmp_path / "joints.csv") and inputs["kinematics"] == "ur5e"
    assert inputs["pairs"] == 13 and "by nearest stamp" in inputs["pairing"][0]


def test_without_robot_poses_they_are_the_forward_kinematics(sim, captured, capsys):
    argv = ["calibrate", "--camera", str(sim / "camera.csv"), "--joints", str(sim / "joints.csv")]
    assert main([*argv, "--arm", "ur5e", "--json"]) == 0, capsys.readouterr().err
    (call,) = captured
    robot = io.read_poses(sim / "robot.csv")
    np.testing.assert_allclose(call["G"], robot.poses, atol=1e-12)
    assert call["model"] == "auto" and call["joints"].shape == (15, 6)
    inputs = json.loads(capsys.readouterr().out)["inputs"]
    assert inputs["robot"] is None and "forward kinematics" in inputs["pairing"][0]


def test_no_joints_no_joint_arguments(sim, captured, capsys):
    argv = ["calibrate", "--robot", *files(sim, "robot.csv"), "--camera", *files(sim, "camera.csv")]
    assert main(argv) == 0
    assert captured[0]["joints"] is None and captured[0]["kinematics"] is None


# -- end to end: the core's robot model -------------------------------------------------------


def calibrated(argv: list[str], capsys) -> dict:
    code = main(["calibrate", *argv, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def assert_near_truth(result: dict, truth: dict, mm: float = 3.0, deg: float = 0.3) -> None:
    X, X_true = np.array(result["X"]["matrix"]), np.array(truth["X"])
    assert translation_distance(X, X_true) * 1e3 < mm
    assert np.degrees(rotation_distance(X, X_true)) < deg


def joint_files(sim: Path) -> list[str]:
    base = ["--robot", *files(sim, "robot.csv"), "--camera", *files(sim, "camera.csv")]
    return [*base, "--joints", str(sim / "joints.csv"), "--arm", "ur5e"]


@pytest.fixture(scope="module")
def from_files(sim) -> dict:
    """``handeye calibrate --robot --camera --joints --arm ur5e --json`` on ``sim``."""
    import contextlib
    import io as text_io

    out, err = text_io.StringIO(), text_io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["calibrate", *joint_files(sim), "--json"])
    assert code == 0, err.getvalue()
    return json.loads(out.getvalue())


def test_simulate_then_calibrate_with_joints(sim, from_files, capsys):
    truth = json.loads((sim / "truth.json").read_text())
    base = joint_files(sim)
    result = from_files
    model = result["robot_model"]
    names = [c["name"] for c in model["candidates"]]
    assert model["mode"] == "auto" and model["chosen"] in names and names[0] == "poses"
    assert model["chain"] == "ur5e" and model["joints"] == list(ur5e_chain().joint_names)
    assert_near_truth(result, truth)
    poses = calibrated([*base, "--robot-model", "poses"], capsys)["robot_model"]
    assert poses["mode"] == "poses" and poses["chosen"] == "poses"
    links = calibrated([*base, "--robot-model", "links"], capsys)["robot_model"]
    assert links["mode"] == "links" and links["chosen"].startswith("links")
    assert len(links["link_errors"]) == 5  # the inner links of a 6-joint arm


yourdfpy = pytest.importorskip("yourdfpy", reason="the optional extra 'urdf' is a test dependency")
from test_plan_urdf import UR5E  # noqa: E402


def test_joints_through_a_urdf(tmp_path, capsys):
    """Joint readings and camera poses of an arm known by its URDF; the robot poses are not
    given: they are the URDF chain's forward kinematics."""
    urdf = tmp_path / "ur5e.urdf"
    urdf.write_text(UR5E)
    from handeye.sim.urdf import load_urdf

    u = load_urdf(urdf, "tool0")
    chain = Chain.from_urdf(u.origins, u.axes, u.flange, joint_names=u.joint_names, name=u.name)
    d = simulate_arm("ur5e", 15, rng=4)  # views a UR5e reaches, its X and Y
    q = d.joints + np.radians(0.01) * np.random.default_rng(1).standard_normal(d.joints.shape)
    G = chain.forward(d.joints)
    C = add_noise(
        transform_inverse(d.X) @ transform_inverse(G) @ d.Y,
        np.radians(0.05),
        5e-4,
        np.random.default_rng(2),
    )
    io.write_poses(tmp_path / "camera.csv", C)
    names = list(reversed(chain.joint_names))  # by name, in any column order
    io.write_joints(tmp_path / "joints.csv", names, q[:, ::-1])
    argv = ["--camera", str(tmp_path / "camera.csv"), "--joints", str(tmp_path / "joints.csv")]
    argv += ["--urdf", str(urdf), "--tip", "tool0", "-o", str(tmp_path / "result.json")]
    assert main(["calibrate", *argv]) == 0
    out = capsys.readouterr().out
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["inputs"]["kinematics"] == chain.name
    assert_near_truth(result, {"X": d.X})
    chosen = result["robot_model"]["chosen"]
    assert f"  robot model (auto): {chosen}: {result['robot_model']['reason']}" in out


rosbags = pytest.importorskip("rosbags", reason="rosbags is a test dependency")
from test_io_bags import POSE, T0_NS, TF, messages_for, write_bag  # noqa: E402
from test_io_joints import JOINTS, joint_state  # noqa: E402

HOLD_NS = 400_000_000


def station_bag(sim: Path, tmp_path: Path, without: tuple[int, ...] = ()) -> tuple[Path, list[str]]:
    """tf base_link -> tool0 and /joint_states (their names in reverse order) at 50 Hz while the
    arm holds each station of ``sim`` (none at the stations ``without``), the camera's pose in
    each hold; the bag and the options that read it."""
    chain = ur5e_chain()
    q = io.read_joints(sim / "joints.csv", chain.joint_names).values
    G, C = io.read_poses(sim / "robot.csv").poses, io.read_poses(sim / "camera.csv").poses
    msgs = messages_for("mcap")
    records = []
    for i in range(len(q)):
        start = T0_NS + i * 2 * HOLD_NS
        for ns in range(start, start + HOLD_NS + 1, 20_000_000):
            records.append(("/tf", TF, ns, msgs.tf(msgs.transform(ns, "base_link", "tool0", G[i]))))
            if i not in without:
                state = joint_state(msgs, ns + 1_000_000, chain.joint_names[::-1], q[i, ::-1])
                records.append(("/joint_states", JOINTS, ns + 1_000_000, state))
        ns = start + HOLD_NS // 2 + 1_234_567
        records.append(("/camera/pose", POSE, ns, msgs.pose(ns, "camera", C[i])))
    bag = write_bag(tmp_path / "session", "mcap", records)
    argv = [
        "--bag",
        str(bag),
        "--robot-frames",
        "base_link:tool0",
        "--camera-topic",
        "/camera/pose",
    ]
    return bag, [*argv, "--joints-topic", "/joint_states", "--arm", "ur5e"]


def test_the_joint_states_of_the_bag_poses_reach_calibrate(sim, tmp_path, captured, capsys):
    bag, argv = station_bag(sim, tmp_path)
    assert main(["calibrate", *argv, "--json"]) == 0, capsys.readouterr().err
    (call,) = captured
    chain = ur5e_chain()
    np.testing.assert_array_equal(
        call["joints"], io.read_joints(sim / "joints.csv", chain.joint_names).values
    )
    np.testing.assert_allclose(call["G"], io.read_poses(sim / "robot.csv").poses, atol=1e-9)
    inputs = json.loads(capsys.readouterr().out)["inputs"]
    assert inputs["joints"] == f"{bag} /joint_states" and inputs["pairs"] == 15
    pairing = inputs["pairing"][0]  # the camera 0.234567 ms after the nearest joint state
    assert "by nearest stamp" in pairing and "largest offset 0.000235 s" in pairing


def test_bag_poses_without_joint_states_are_left_out(sim, tmp_path, captured, capsys):
    _, argv = station_bag(sim, tmp_path, without=(0, 7))
    assert main(["calibrate", *argv, "--json", "--stamp-tolerance", "0.05"]) == 0
    (call,) = captured
    chain = ur5e_chain()
    kept = np.setdiff1d(np.arange(15), [0, 7])
    q = io.read_joints(sim / "joints.csv", chain.joint_names).values
    np.testing.assert_array_equal(call["joints"], q[kept])
    result = json.loads(capsys.readouterr().out)
    assert result["inputs"]["pairs"] == 13
    assert any(
        "left out 2 of 15 robot poses without a joint state" in w for w in result["warnings"]
    )


def test_joints_from_a_bag(sim, from_files, tmp_path, capsys):
    """The same calibration from the bag as from the files."""
    _, argv = station_bag(sim, tmp_path)
    from_bag = calibrated(argv, capsys)
    np.testing.assert_allclose(from_bag["X"]["matrix"], from_files["X"]["matrix"], atol=1e-6)
    assert from_bag["robot_model"]["chosen"] == from_files["robot_model"]["chosen"]


def test_compare_two_calibrations_with_the_arms_chain(tmp_path, capsys):
    """``handeye calibrate --joints --arm`` writes the part of the interval the arm's link
    errors account for (``covariance.link_errors``), and ``handeye compare`` of two such files
    takes it out of the covariance of the difference, and says so; without it (a file of an
    older version) the same pair is compared on the whole intervals."""
    results = []
    for seed in (1, 2):
        folder = tmp_path / f"s{seed}"
        args = ["simulate", "--arm", "ur5e", "--poses", "20", "--seed", str(seed)]
        assert main([*args, "-o", str(folder)]) == 0
        out = tmp_path / f"s{seed}.json"
        assert main(["calibrate", *joint_files(folder), "-o", str(out)]) == 0
        results.append(out)
    shared = json.loads(results[0].read_text())["covariance"]["link_errors"]
    assert shared["chain"] == "ur5e" and len(shared["sensitivity"]) == 12
    assert len(shared["sensitivity"][0]) == 30 and len(shared["prior"]) == 30  # 5 inner links
    capsys.readouterr()
    assert main(["compare", *map(str, results)]) in (0, 1)
    assert "is taken out of the covariance of the difference" in capsys.readouterr().out
    older = json.loads(results[0].read_text())
    del older["covariance"]["link_errors"]
    results[0].write_text(json.dumps(older))
    assert main(["compare", *map(str, results)]) in (0, 1)
    assert "taken out" not in capsys.readouterr().out
