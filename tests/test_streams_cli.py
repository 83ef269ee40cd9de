"""Streams at the command line: ``handeye simulate --stream``, ``handeye calibrate --time-offset``
on stamped files and on real ROS bags (written with rosbags), and the report's timeline in
headless Chromium."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from browser import Browser, decode_png, find_chromium
from handeye.cli import main
from handeye.sim.streams import simulate_streams


def simulated(tmp_path: Path, *extra: str) -> tuple[Path, dict]:
    folder = tmp_path / "sim"
    args = ["simulate", "-o", str(folder), "--stream", "--duration", "12", "--format", "tum"]
    assert main([*args, "--time-offset", "-0.25", "--seed", "2", *extra]) == 0
    return folder, json.loads((folder / "truth.json").read_text())


def test_simulate_then_calibrate_with_the_offset_estimated(tmp_path, capsys):
    folder, truth = simulated(tmp_path, "--robot-rate", "250", "--camera-rate", "25")
    capsys.readouterr()
    robot, camera = folder / "robot.tum", folder / "camera.tum"
    code = main(
        [
            "calibrate",
            "--robot",
            str(robot),
            "--camera",
            str(camera),
            "--time-offset",
            "auto",
            "--json",
        ]
    )
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    error = result["time_offset_s"] - truth["time_offset_s"]
    assert abs(error) < 5 * result["time_offset_std_s"] and result["time_offset_std_s"] < 1e-3
    assert result["time_alignment"]["mode"] == "auto"
    assert result["inputs"]["robot_samples"] > 2500 and result["time_alignment"]["keyframes"]
    np.testing.assert_allclose(result["X"]["matrix"], truth["X"], atol=0.02)
    code = main(
        [
            "calibrate",
            "--robot",
            str(robot),
            "--camera",
            str(camera),
            "--time-offset",
            "-0.25",
            "--keyframes",
            "25",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0 and "time offset (given): -250.000 ms" in out and "keyframes: 25 of" in out


def test_time_offset_needs_stamps_in_both_files(tmp_path, capsys):
    folder, _ = simulated(tmp_path)
    robot = folder / "robot.csv"
    assert main(["simulate", "-o", str(folder), "--poses", "10"]) == 0  # csv without stamps
    capsys.readouterr()
    code = main(
        [
            "calibrate",
            "--robot",
            str(robot),
            "--camera",
            str(folder / "camera.tum"),
            "--time-offset",
            "auto",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "robot.csv has no stamps: --time-offset needs a stamp" in err
    assert len(err.strip().splitlines()) == 1
    with pytest.raises(SystemExit) as exit_:
        main(["calibrate", "--robot", str(robot), "--camera", "x", "--time-offset", "soon"])
    assert exit_.value.code == 2
    assert "expected auto or a number of seconds" in capsys.readouterr().err


# -- bags ------------------------------------------------------------------------------------

rosbags = pytest.importorskip("rosbags", reason="rosbags is a test dependency")

from test_io_bags import POSE, T0_NS, Messages, messages_for, write_bag  # noqa: E402


def stream_bag(tmp_path: Path, storage: str, camera_from_tf: bool) -> tuple[Path, object]:
    s = simulate_streams(10.0, robot_rate=150.0, camera_rate=20.0, time_offset=0.4, rng=7)
    msgs: Messages = messages_for(storage)
    records = []
    for t, G in zip(s.robot_stamps, s.T_base_gripper, strict=True):
        ns = T0_NS + round(t * 1e9)
        records.append(
            ("/tf", msgs.tf_type, ns, msgs.tf(msgs.transform(ns, "base_link", "tool0", G)))
        )
    for t, C in zip(s.camera_stamps, s.T_cam_target, strict=True):
        ns = T0_NS + round(t * 1e9)
        if camera_from_tf:
            tf = msgs.tf(msgs.transform(ns, "camera", "target", C))
            records.append(("/tf", msgs.tf_type, ns, tf))
        else:
            records.append(("/target_pose", POSE, ns, msgs.pose(ns, "camera", C)))
    return write_bag(tmp_path / f"streams_{storage}", storage, records), s


@pytest.mark.parametrize(("storage", "camera_from_tf"), [("ros1", False), ("mcap", True)])
def test_bag_streams_with_the_offset_estimated(tmp_path, capsys, storage, camera_from_tf):
    bag, s = stream_bag(tmp_path, storage, camera_from_tf)
    camera = (
        ["--camera-frames", "camera:target"]
        if camera_from_tf
        else ["--camera-topic", "/target_pose"]
    )
    code = main(
        [
            "calibrate",
            "--bag",
            str(bag),
            "--robot-frames",
            "base_link:tool0",
            *camera,
            "--time-offset",
            "auto",
            "--json",
        ]
    )
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert abs(result["time_offset_s"] - 0.4) < 5 * result["time_offset_std_s"]
    assert result["inputs"]["robot_samples"] == len(s.robot_stamps)
    assert result["inputs"]["camera_samples"] == len(s.camera_stamps)


def test_bag_streams_reader_keeps_each_stream_at_its_stamps(tmp_path):
    from handeye.io.bags import read_bag_streams

    bag, s = stream_bag(tmp_path, "sqlite3", False)
    read = read_bag_streams(bag, robot_frames=("base_link", "tool0"), camera_topic="/target_pose")
    origin = (read.origin_ns - T0_NS) * 1e-9
    np.testing.assert_allclose(read.robot_stamps + origin, s.robot_stamps, atol=2e-9)
    np.testing.assert_allclose(read.camera_stamps + origin, s.camera_stamps, atol=2e-9)
    np.testing.assert_allclose(read.T_cam_target, s.T_cam_target, atol=1e-9)


# -- the report in a browser -----------------------------------------------------------------


@pytest.mark.skipif(find_chromium() is None, reason="chromium not installed; CI installs it")
def test_report_timeline_in_chromium(tmp_path, capsys):
    folder, _ = simulated(tmp_path)
    report = tmp_path / "report.html"
    code = main(
        [
            "calibrate",
            "--robot",
            str(folder / "robot.tum"),
            "--camera",
            str(folder / "camera.tum"),
            "--time-offset",
            "auto",
            "--report",
            str(report),
        ]
    )
    assert code == 0
    html = report.read_text()
    assert 'id="timeline"' in html and "95% interval" in html and 'class="keyframe"' in html
    with Browser(width=1280, height=900) as browser, browser.open(report) as page:
        assert page.errors == []
        pixels = decode_png(page.screenshot(1.0, page.box("#timeline")))
        rgb = pixels[..., :3].astype(int)
        for colour in ((74, 116, 201), (232, 113, 10), (30, 127, 79)):  # robot, camera, keyframes
            near = np.all(np.abs(rgb - colour) <= 40, axis=-1)
            assert near.mean() > 5e-4, f"no {colour} in the timeline"
