"""``handeye calibrate --time-offset auto|SECONDS``: a robot stream and a camera stream (stamped
files or a bag), aligned in time (:mod:`handeye.streams`), then calibrated on keyframes."""

from __future__ import annotations

import argparse
from typing import Any

from handeye.errors import InputError

__all__ = [
    "add_stream_arguments",
    "add_stream_simulation_arguments",
    "parse_time_offset",
    "print_time_alignment",
    "run_stream_simulation",
    "run_streams",
]


def parse_time_offset(text: str) -> Any:
    """``auto`` or a number of seconds (argparse type)."""
    if text == "auto":
        return "auto"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected auto or a number of seconds, got {text!r}"
        ) from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds, got {text!r}")
    return value


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _keyframe_count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 3, got {text!r}") from None
    if value < 3:
        raise argparse.ArgumentTypeError(f"expected an integer >= 3, got {text!r}")
    return value


def add_stream_arguments(p: argparse.ArgumentParser) -> None:
    """The options of continuous streams."""
    from handeye.estimation.time_offset import DEFAULT_SEARCH_S
    from handeye.keyframes import DEFAULT_KEYFRAMES

    group = p.add_argument_group(
        "continuous streams (stamped files or a bag; the robot stream interpolated at the "
        "camera stamps)"
    )
    group.add_argument(
        "--time-offset",
        type=parse_time_offset,
        metavar="auto|SECONDS",
        help="robot clock minus camera clock: auto (estimated, with its 1-sigma) or known "
        "seconds (a camera latency L is -L)",
    )
    group.add_argument(
        "--time-offset-range",
        type=_positive,
        default=DEFAULT_SEARCH_S,
        metavar="SECONDS",
        help=f"search the offset within +-SECONDS (default {DEFAULT_SEARCH_S:g})",
    )
    group.add_argument(
        "--keyframes",
        type=_keyframe_count,
        default=DEFAULT_KEYFRAMES,
        metavar="N",
        help=f"keyframes to calibrate on (default {DEFAULT_KEYFRAMES})",
    )
    group.add_argument(
        "--max-speed",
        type=_positive,
        metavar="DEG_S",
        help="keyframes only below this camera angular speed (default: the median speed)",
    )
    group.add_argument(
        "--max-gap",
        type=_positive,
        metavar="SECONDS",
        help="never interpolate the robot stream across a longer gap (default 4 robot periods)",
    )


def _read_file_streams(args: argparse.Namespace) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
    from handeye import io

    if not (args.robot and args.camera):
        raise InputError("--time-offset needs --robot FILE and --camera FILE, or --bag FILE")
    sets = []
    for path, fmt, units in (
        (args.robot, args.robot_format, args.robot_units),
        (args.camera, args.camera_format, args.camera_units),
    ):
        poses = io.read_poses(
            path, fmt, units=units or args.units, quaternion_order=args.quaternion_order
        )
        if poses.stamps is None:
            raise InputError(
                f"{poses.source} has no stamps: --time-offset needs a stamp for every pose "
                "of both files (a stamp column in csv, the first column of tum)"
            )
        sets.append(poses)
    robot, camera = sets
    description = {"robot": robot.source, "camera": camera.source}
    notes = [*robot.warnings, *camera.warnings]
    return robot.stamps, robot.poses, camera.stamps, camera.poses, description | {"_notes": notes}


def _read_bag_streams(args: argparse.Namespace) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
    from handeye.io import bags

    if args.robot or args.camera:
        raise InputError("give either --bag or --robot/--camera files, not both")
    if not args.robot_frames:
        raise InputError("--bag needs --robot-frames BASE:GRIPPER")
    if bool(args.camera_frames) == bool(args.camera_topic):
        raise InputError(
            "--bag needs exactly one of --camera-frames CAMERA:TARGET or --camera-topic"
        )
    read = bags.read_bag_streams(
        args.bag,
        robot_frames=bags.parse_frame_pair(args.robot_frames, "--robot-frames"),
        camera_frames=bags.parse_frame_pair(args.camera_frames, "--camera-frames")
        if args.camera_frames
        else None,
        camera_topic=args.camera_topic,
    )
    description = {
        "bag": read.source,
        "robot_frames": list(read.robot_frames),
        "camera_frames": list(read.camera_frames),
        "stamp_origin_ns": read.origin_ns,
        "_notes": list(read.warnings),
    }
    G, C = read.T_base_gripper, read.T_cam_target
    return read.robot_stamps, G, read.camera_stamps, C, description


def print_time_alignment(calibration: Any) -> None:
    """One line on the offset and one on the keyframes."""
    ta = calibration.time_alignment
    if ta is None:
        return
    sign = "robot clock minus camera clock"
    offset = f"{1e3 * ta.time_offset_s:+.3f}"
    if ta.time_offset_std_s is None:
        print(f"  time offset ({ta.mode}): {offset} ms ({sign})")
    else:
        sigma = f"{1e3 * ta.time_offset_std_s:.3f}"
        print(f"  time offset ({ta.mode}): {offset} +- {sigma} ms (1 sigma; {sign})")
    kf = ta.keyframes
    print(
        f"  keyframes: {kf['selected']} of {ta.samples['aligned']} aligned camera samples "
        f"({kf['too_fast']} faster than {kf['speed_limit_deg_s']:.3g} deg/s, "
        f"{kf['near_duplicates']} near-duplicates)"
    )


def run_streams(args: argparse.Namespace, exports: Any, noise: Any, frames: Any) -> int:
    """Calibrate from two streams with ``--time-offset`` (files with stamps, or a bag)."""
    from handeye.cli.common import calibrate_poses_for_cli, deliver
    from handeye.streams import StreamOptions

    if args.images or args.board:
        raise InputError("--time-offset takes poses from stamped files or a bag, not images")
    read = _read_bag_streams if args.bag else _read_file_streams
    robot_stamps, G, camera_stamps, C, description = read(args)
    notes = description.pop("_notes")
    options = StreamOptions(
        search_range_s=args.time_offset_range,
        max_gap_s=args.max_gap,
        keyframes=args.keyframes,
        max_speed_deg_s=args.max_speed,
    )
    calibration = calibrate_poses_for_cli(
        args,
        G,
        C,
        frames=frames,
        noise=noise,
        robot_stamps=robot_stamps,
        camera_stamps=camera_stamps,
        time_offset=args.time_offset,
        stream=options,
    )
    if calibration is None:
        return 1
    calibration = calibration.with_warnings(*notes)
    result = calibration.to_dict()
    result["inputs"] = description | {
        "robot_samples": len(robot_stamps),
        "camera_samples": len(camera_stamps),
    }
    return deliver(args, result, calibration, exports, more=print_time_alignment)


# -- handeye simulate --stream ---------------------------------------------------------------


def add_stream_simulation_arguments(p: argparse.ArgumentParser) -> None:
    """``handeye simulate --stream`` and its options."""
    group = p.add_argument_group(
        "streams (--stream: a continuous motion recorded at two rates on two clocks)"
    )
    group.add_argument(
        "--stream", action="store_true", help="write stamped robot and camera streams"
    )
    group.add_argument(
        "--duration", type=_positive, default=20.0, metavar="SECONDS", help="default 20"
    )
    group.add_argument(
        "--robot-rate", type=_positive, default=200.0, metavar="HZ", help="default 200"
    )
    group.add_argument(
        "--camera-rate", type=_positive, default=30.0, metavar="HZ", help="default 30"
    )
    group.add_argument(
        "--time-offset",
        type=parse_time_offset,
        default=0.05,
        metavar="SECONDS",
        help="robot clock minus camera clock (default 0.05)",
    )
    group.add_argument(
        "--jitter",
        type=float,
        nargs=2,
        default=(1e-4, 5e-4),
        metavar=("ROBOT_S", "CAMERA_S"),
        help="1-sigma of the stamp errors (default 0.0001 0.0005)",
    )
    group.add_argument(
        "--drop", type=float, default=0.05, metavar="FRACTION", help="samples dropped (0.05)"
    )


def run_stream_simulation(args: argparse.Namespace, levels: list[float]) -> int:
    """Write ``robot``/``camera`` streams (stamps from 1700000000 s) and ``truth.json``."""
    from pathlib import Path

    from handeye import io
    from handeye.cli.common import write_truth
    from handeye.io.formats import DEFAULT_SUFFIX
    from handeye.sim import Noise
    from handeye.sim.streams import simulate_streams

    if args.time_offset == "auto":
        raise InputError("simulate --stream: --time-offset takes a number of seconds")
    if getattr(args, "arm", None) is not None:
        raise InputError("--stream cannot be combined with --arm")
    if args.format == "mat4":
        raise InputError("simulate --stream writes stamps: choose csv, tum, json or yaml")
    if any(j < 0 for j in args.jitter):
        raise InputError(f"--jitter: expected non-negative seconds, got {args.jitter}")
    data = simulate_streams(
        args.duration,
        robot_rate=args.robot_rate,
        camera_rate=args.camera_rate,
        time_offset=args.time_offset,
        robot_jitter=args.jitter[0],
        camera_jitter=args.jitter[1],
        drop=args.drop,
        setup=args.setup,
        noise=Noise(*levels),
        rng=args.seed,
    )
    folder = Path(args.output)
    folder.mkdir(parents=True, exist_ok=True)
    ext = DEFAULT_SUFFIX[args.format]
    epoch = 1700000000.0
    robot, camera = folder / f"robot{ext}", folder / f"camera{ext}"
    for path, stamps, poses in (
        (robot, data.robot_stamps, data.T_base_gripper),
        (camera, data.camera_stamps, data.T_cam_target),
    ):
        io.write_poses(path, poses, stamps=stamps + epoch, format=args.format, units=args.units)
    truth = {
        "setup": data.setup,
        "X": data.X.tolist(),
        "Y": data.Y.tolist(),
        "time_offset_s": data.time_offset,
        "robot_rate_hz": args.robot_rate,
        "camera_rate_hz": args.camera_rate,
        "jitter_s": list(args.jitter),
        "drop": args.drop,
        "units": args.units,
        "seed": args.seed,
    }
    truth_file = write_truth(folder, truth, levels)
    print(
        f"handeye simulate --stream: {len(data.robot_stamps)} robot and "
        f"{len(data.camera_stamps)} camera samples ({args.setup}, offset "
        f"{data.time_offset:+g} s) -> {robot}, {camera}, {truth_file}"
    )
    return 0
