"""Continuous streams: the time offset and X from a robot stream and a camera stream.

Simulated streams (:func:`handeye.sim.streams.simulate_streams`, 20 s each): camera 10, 30 and
60 Hz, robot 100, 200 and 1000 Hz, offsets drawn uniformly in [-1, 1] s, stamp jitter 0.1 ms
(robot) and 0.5 ms (camera), 5% of the samples of each stream dropped, typical noise (robot 0.02
deg / 0.2 mm, camera 0.1 deg / 1 mm, 1 sigma per axis), eye-in-hand (``--setup``). Per run:

- ``calibrate(..., time_offset="auto")``: the refined offset's error and its 1-sigma (the 95%
  interval is +-1.96 sigma), and X's error against the truth;
- the cross-correlation alone, ETH hand_eye_calibration's method (``time_alignment.py``:
  both streams resampled at the longer mean period, angular velocities of consecutive samples
  clipped at the 99.5th / 99th percentile of their norms and smoothed by a 25-sample box, their
  norms correlated, the offset the best lag, a multiple of the period), written here with numpy,
  as published and on speeds minus their means; and handeye's own coarse estimate
  (normalised, parabolic peak), the start of the refinement;
- ``calibrate(..., time_offset=<the true offset>)``: X's error with the true offset, on
  keyframes selected the same way, the reference for X.

Then end to end: a 60 s stream (2000 camera poses, 12 000 robot poses) through
``handeye calibrate --time-offset auto -o r.json --report r.html``, from tum files and from a
ROS 2 mcap bag (tf and a PoseStamped topic, written with rosbags), both setups, each in its
own process timed with its peak resident memory (``os.wait4``).

    python benchmarks/streams.py                 # 12 runs per cell (108), and end to end
    python benchmarks/streams.py --runs 4 --section accuracy --setup eye-to-hand
    python benchmarks/streams.py --smoke         # a few seconds: 1 run, an 8 s stream, files
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from big_inputs import run_measured

CAMERA_RATES = (10.0, 30.0, 60.0)
ROBOT_RATES = (100.0, 200.0, 1000.0)
Z95 = 1.959963984540054


# -- the baseline: ETH's cross-correlation -----------------------------------------------------


def _resampled_rotations(stamps: np.ndarray, T: np.ndarray, dt: float) -> np.ndarray:
    from handeye.geometry import interpolate_transforms

    grid = np.arange(stamps[0], stamps[-1], dt)
    R, _ = interpolate_transforms(stamps, T, grid)
    return R[:, :3, :3]


def _smoothed_speed(R: np.ndarray, dt: float, clip_percentile: float) -> np.ndarray:
    from handeye.geometry import rotvec_from_matrix

    omega = rotvec_from_matrix(np.swapaxes(R[:-1], -1, -2) @ R[1:]) / dt
    limit = np.percentile(np.linalg.norm(omega, axis=1), clip_percentile)
    omega = np.clip(omega, -limit, limit)
    kernel = np.ones(25) / 25.0
    smooth = np.stack([np.convolve(omega[:, k], kernel, mode="same") for k in range(3)], axis=1)
    return np.asarray(np.linalg.norm(smooth, axis=1))


def eth_offset(s: Any, centred: bool = False) -> float:
    """The offset (robot clock minus camera clock) by ETH's cross-correlation; ``centred``:
    each speed signal minus its mean first (ETH correlates the raw norms, all positive, which
    favours the lag of the largest overlap)."""
    dt = max(np.mean(np.diff(s.camera_stamps)), np.mean(np.diff(s.robot_stamps)))
    a = _smoothed_speed(_resampled_rotations(s.camera_stamps, s.T_cam_target, dt), dt, 99.5)
    b = _smoothed_speed(_resampled_rotations(s.robot_stamps, s.T_base_gripper, dt), dt, 99.0)
    if centred:
        a, b = a - a.mean(), b - b.mean()
    correlation = np.correlate(b, a, mode="full")
    lags = np.arange(-len(a) + 1, len(b))
    return float(dt * lags[np.argmax(correlation)] + s.robot_stamps[0] - s.camera_stamps[0])


# -- accuracy ----------------------------------------------------------------------------------


def _x_errors(X: np.ndarray, X_true: np.ndarray) -> tuple[float, float]:
    from handeye.geometry import rotation_distance

    rot = float(np.degrees(rotation_distance(X[:3, :3], X_true[:3, :3])))
    return rot, float(1e3 * np.linalg.norm(X[:3, 3] - X_true[:3, 3]))


def one_run(
    camera_rate: float, robot_rate: float, seed: int, duration: float, setup: str = "eye-in-hand"
) -> dict[str, float]:
    import handeye
    from handeye.sim.streams import simulate_streams

    offset = float(np.random.default_rng([seed, 7]).uniform(-1.0, 1.0))
    s = simulate_streams(
        duration,
        robot_rate=robot_rate,
        camera_rate=camera_rate,
        time_offset=offset,
        rng=seed,
        setup=setup,
    )
    kwargs = {"robot_stamps": s.robot_stamps, "camera_stamps": s.camera_stamps, "setup": setup}
    start = time.perf_counter()
    auto = handeye.calibrate(s.T_base_gripper, s.T_cam_target, time_offset="auto", **kwargs)
    seconds = time.perf_counter() - start
    given = handeye.calibrate(s.T_base_gripper, s.T_cam_target, time_offset=offset, **kwargs)
    ta = auto.time_alignment
    assert ta is not None and ta.time_offset_std_s is not None and ta.coarse_offset_s is not None
    rot, trans = _x_errors(auto.X, s.X)
    rot0, trans0 = _x_errors(given.X, s.X)
    return {
        "error": ta.time_offset_s - offset,
        "sigma": ta.time_offset_std_s,
        "coarse": ta.coarse_offset_s - offset,
        "eth": eth_offset(s) - offset,
        "eth_centred": eth_offset(s, centred=True) - offset,
        "rot": rot,
        "trans": trans,
        "rot0": rot0,
        "trans0": trans0,
        "seconds": seconds,
    }


def _rms(values: list[float]) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def _row(label: str, rows: list[dict[str, float]], period_ms: float | None) -> str:
    err = 1e3 * np.abs([r["error"] for r in rows])
    covered = np.mean([abs(r["error"]) <= Z95 * r["sigma"] for r in rows])
    share = f"{np.median(err) / period_ms:.4f}" if period_ms else ""
    rot_ratio = _rms([r["rot"] for r in rows]) / _rms([r["rot0"] for r in rows])
    trans_ratio = _rms([r["trans"] for r in rows]) / _rms([r["trans0"] for r in rows])
    return (
        f"| {label} | {len(rows)} | {np.median(err):.3f} | {share} "
        f"| {1e3 * np.median(np.abs([r['eth'] for r in rows])):.2f} "
        f"| {1e3 * np.median(np.abs([r['eth_centred'] for r in rows])):.2f} "
        f"| {1e3 * np.median(np.abs([r['coarse'] for r in rows])):.2f} "
        f"| {1e3 * np.median([r['sigma'] for r in rows]):.3f} | {100 * covered:.0f}% "
        f"| {_rms([r['rot'] for r in rows]):.4f} / {_rms([r['rot0'] for r in rows]):.4f} "
        f"({rot_ratio:.3f}) "
        f"| {_rms([r['trans'] for r in rows]):.3f} / {_rms([r['trans0'] for r in rows]):.3f} "
        f"({trans_ratio:.3f}) | {np.median([r['seconds'] for r in rows]):.2f} |"
    )


def accuracy(runs: int, duration: float, camera_rates: tuple[float, ...],
             robot_rates: tuple[float, ...], setup: str = "eye-in-hand") -> None:  # fmt: skip
    print(f"## Offset and X, {setup}: {runs} runs per cell, {duration:g} s streams\n")
    print(
        "Offset error: |refined - true|, median (ms), and as a share of the camera period; "
        "the cross-correlation alone (ETH's as published, ETH's on mean-removed speeds, and "
        "handeye's coarse start), median |error| (ms); "
        "the median 1-sigma; the share of 95% intervals (+-1.96 sigma) holding the truth; "
        "X error, RMS over the runs, with the offset estimated / with the true offset "
        "(ratio); the median time of one `calibrate(time_offset='auto')`.\n"
    )
    header = (
        "| cell | runs | offset error (ms) | share of period | ETH xcorr (ms) "
        "| ETH, centred (ms) | coarse (ms) "
        "| 1-sigma (ms) | 95% coverage | X rot (deg) auto / true offset | "
        "X trans (mm) auto / true offset | time (s) |"
    )
    print(header)
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---|---:|")
    everything: list[dict[str, float]] = []
    by_camera: dict[float, list[dict[str, float]]] = {}
    seed = 0
    for cr in camera_rates:
        for rr in robot_rates:
            rows = []
            for _ in range(runs):
                rows.append(one_run(cr, rr, seed, duration, setup))
                seed += 1
            print(_row(f"camera {cr:g} Hz, robot {rr:g} Hz", rows, 1e3 / cr), flush=True)
            by_camera.setdefault(cr, []).extend(rows)
            everything.extend(rows)
    for cr, rows in by_camera.items():
        print(_row(f"**camera {cr:g} Hz** (period {1e3 / cr:.1f} ms)", rows, 1e3 / cr))
    print(_row("**all**", everything, None))
    print()


# -- end to end ----------------------------------------------------------------------------------


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "handeye", *args]


def write_mcap(path: Path, robot: np.ndarray, G: np.ndarray, camera: np.ndarray,
               C: np.ndarray) -> Path:  # fmt: skip
    """tf ``base_link -> tool0`` and a PoseStamped ``/target_pose`` in a ROS 2 mcap bag."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from handeye.geometry import quat_from_matrix

    ts = get_typestore(Stores.ROS2_HUMBLE)
    types = ts.types
    Time, Header = types["builtin_interfaces/msg/Time"], types["std_msgs/msg/Header"]
    Vector3, Quaternion = types["geometry_msgs/msg/Vector3"], types["geometry_msgs/msg/Quaternion"]
    Transform, TS = (
        types["geometry_msgs/msg/Transform"],
        types["geometry_msgs/msg/TransformStamped"],
    )
    TF, Point = types["tf2_msgs/msg/TFMessage"], types["geometry_msgs/msg/Point"]
    Pose, PoseStamped = types["geometry_msgs/msg/Pose"], types["geometry_msgs/msg/PoseStamped"]
    t0 = 1_700_000_000 * 10**9

    def header(ns: int, frame: str) -> Any:
        return Header(Time(sec=ns // 10**9, nanosec=ns % 10**9), frame)

    def quat(T: np.ndarray) -> Any:
        w, x, y, z = quat_from_matrix(T[:3, :3])
        return Quaternion(x, y, z, w)

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        tf = writer.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        pose = writer.add_connection("/target_pose", "geometry_msgs/msg/PoseStamped", typestore=ts)
        records = [(t0 + round(t * 1e9), 0, T) for t, T in zip(robot, G, strict=True)]
        records += [(t0 + round(t * 1e9), 1, T) for t, T in zip(camera, C, strict=True)]
        for ns, kind, T in sorted(records, key=lambda r: r[0]):
            if kind == 0:
                msg = TF(
                    [TS(header(ns, "base_link"), "tool0", Transform(Vector3(*T[:3, 3]), quat(T)))]
                )
                writer.write(tf, ns, bytes(ts.serialize_cdr(msg, "tf2_msgs/msg/TFMessage")))
            else:
                msg = PoseStamped(header(ns, "camera"), Pose(Point(*T[:3, 3]), quat(T)))
                data = ts.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped")
                writer.write(pose, ns, bytes(data))
    return path


def end_to_end(
    duration: float,
    camera_poses: int,
    robot_poses: int,
    bags: bool,
    setups: tuple[str, ...] = ("eye-in-hand", "eye-to-hand"),
) -> None:
    print(f"## End to end: a {duration:g} s stream, `handeye calibrate --time-offset auto "
          "-o r.json --report r.html`\n")  # fmt: skip
    print(f"load average before: {os.getloadavg()[0]:.1f}; {os.cpu_count()} cores\n")
    print("| setup | input | robot poses | camera poses | wall time (s) | CPU time (s) "
          "| peak RSS (MB) | offset error (ms) | 1-sigma (ms) | X error (deg / mm) |")  # fmt: skip
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---|")
    margin = 2 * (0.3 + 0.5)  # the simulator's robot margin on both sides, offset 0.3 s
    robot_rate = robot_poses / (duration + margin) / 0.95  # 5% dropped
    camera_rate = camera_poses / duration / 0.95
    with tempfile.TemporaryDirectory() as tmp:
        for setup in setups:
            folder = Path(tmp) / setup
            subprocess.run(
                _cli("simulate", "-o", str(folder), "--stream", "--setup", setup, "--format",
                     "tum", "--duration", str(duration), "--robot-rate", f"{robot_rate:.6f}",
                     "--camera-rate", f"{camera_rate:.6f}", "--time-offset", "0.3"),
                check=True, stdout=subprocess.DEVNULL,
            )  # fmt: skip
            truth = json.loads((folder / "truth.json").read_text())
            robot, camera = folder / "robot.tum", folder / "camera.tum"
            inputs = {"tum files": ["--robot", str(robot), "--camera", str(camera)]}
            if bags:
                from handeye import io

                r, c = io.read_poses(robot), io.read_poses(camera)
                assert r.stamps is not None and c.stamps is not None
                origin = 1_700_000_000.0
                bag = write_mcap(folder / "streams", r.stamps - origin, r.poses,
                                 c.stamps - origin, c.poses)  # fmt: skip
                inputs["mcap bag"] = ["--bag", str(bag), "--robot-frames", "base_link:tool0",
                                      "--camera-topic", "/target_pose"]  # fmt: skip
            for name, source in inputs.items():
                out = folder / f"{name.split()[1]}.json"
                argv = _cli("calibrate", *source, "--setup", setup, "--time-offset", "auto",
                            "-o", str(out), "--report", str(out.with_suffix(".html")))  # fmt: skip
                wall, cpu, rss = run_measured(argv)
                result = json.loads(out.read_text())
                rot, trans = _x_errors(np.array(result["X"]["matrix"]), np.array(truth["X"]))
                print(
                    f"| {setup} | {name} | {result['inputs']['robot_samples']} "
                    f"| {result['inputs']['camera_samples']} | {wall:.2f} | {cpu:.2f} "
                    f"| {rss:.0f} | {1e3 * (result['time_offset_s'] - 0.3):+.3f} "
                    f"| {1e3 * result['time_offset_std_s']:.3f} | {rot:.4f} / {trans:.3f} |",
                    flush=True,
                )
    print()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=12, help="runs per cell (default 12)")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds (default 20)")
    parser.add_argument("--section", nargs="*", choices=("accuracy", "end-to-end"),
                        default=("accuracy", "end-to-end"))  # fmt: skip
    parser.add_argument("--setup", choices=("eye-in-hand", "eye-to-hand"), default="eye-in-hand",
                        help="the setup of the accuracy section (default eye-in-hand)")  # fmt: skip
    parser.add_argument("--smoke", action="store_true", help="a few seconds: a smoke test")
    args = parser.parse_args(argv)
    try:
        import rosbags  # noqa: F401

        bags = True
    except ImportError:
        bags = False
    if args.smoke:
        if "accuracy" in args.section:
            accuracy(1, 8.0, (30.0,), (200.0,))
        if "end-to-end" in args.section:  # files only: the bags are tested in the suite
            end_to_end(8.0, 240, 1600, False, ("eye-in-hand",))
        return
    if "accuracy" in args.section:
        accuracy(args.runs, args.duration, CAMERA_RATES, ROBOT_RATES, args.setup)
    if "end-to-end" in args.section:
        end_to_end(60.0, 2000, 12000, bags)


if __name__ == "__main__":
    main()
