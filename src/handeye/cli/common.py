"""Shared pieces of the commands: reading robot and camera poses (files or a bag), frames, noise
levels, writing results and exports, and a progress line for long work on a terminal."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.frames import check_frame_name
from handeye.io.formats import FORMATS
from handeye.io.joints import JOINT_UNITS
from handeye.result import Frames

__all__ = [
    "EXPORTS",
    "Inputs",
    "StageLines",
    "add_input_arguments",
    "add_joint_arguments",
    "add_quiet_argument",
    "check_output_name",
    "check_outputs",
    "frames_from",
    "joint_options",
    "kinematics_from_args",
    "noise_from",
    "noise_levels",
    "nonnegative_int",
    "positive_int",
    "progress",
    "read_inputs",
    "write_outputs",
]

Array = NDArray[np.float64]
T = TypeVar("T")
R = TypeVar("R")

#: Export kinds for ``--export KIND=FILE``.
EXPORTS = ("yaml", "ros2-command", "ros2-launch", "urdf", "easy-handeye")


@dataclass
class Inputs:
    """Paired poses and where they came from."""

    T_base_gripper: Array
    T_cam_target: Array
    description: dict[str, Any]
    notes: list[str] = field(default_factory=list)
    robot_reordered: Array | None = None
    camera_reordered: Array | None = None
    joints: Array | None = None


def add_input_arguments(parser: argparse.ArgumentParser, *, cameras: bool = False) -> None:
    """Robot and camera poses from files (``--robot``, ``--camera``) or a bag (``--bag``); with
    ``cameras``, ``--camera`` is repeatable (a list: several cameras on one robot)."""
    files = parser.add_argument_group("poses from files")
    files.add_argument(
        "--robot", metavar="FILE", help="robot poses T_base_gripper (csv, tum, mat4, json, yaml)"
    )
    if cameras:
        files.add_argument(
            "--camera",
            action="append",
            metavar="FILE",
            help="camera poses T_cam_target (same formats); repeat for several cameras on one "
            "robot (camera 0 first; a view a camera missed: a row of nan, or no row with stamps)",
        )
        files.add_argument(
            "--camera-names",
            metavar="A,B,...",
            help="with several cameras: their frame names (default camera0, camera1, ...)",
        )
    else:
        files.add_argument(
            "--camera", metavar="FILE", help="camera poses T_cam_target (same formats)"
        )
    files.add_argument(
        "--robot-format",
        choices=FORMATS,
        help="format of --robot (default: from the extension or the content)",
    )
    files.add_argument(
        "--camera-format",
        choices=FORMATS,
        help="format of --camera (default: from the extension or the content)",
    )
    files.add_argument(
        "--units",
        choices=("m", "mm"),
        default="m",
        help="translation units of both files (default m)",
    )
    files.add_argument(
        "--robot-units", choices=("m", "mm"), help="units of --robot (overrides --units)"
    )
    files.add_argument(
        "--camera-units", choices=("m", "mm"), help="units of --camera (overrides --units)"
    )
    files.add_argument(
        "--quaternion-order",
        choices=("wxyz", "xyzw"),
        help="order of quaternions in files whose format does not name it",
    )
    files.add_argument(
        "--stamp-tolerance",
        type=float,
        metavar="SECONDS",
        help="pair poses by stamp within this tolerance (default: half the median "
        "camera period; files without stamps pair by order)",
    )
    bag = parser.add_argument_group("poses from a ROS bag")
    bag.add_argument("--bag", metavar="FILE", help="a ROS 1 .bag or ROS 2 bag (sqlite3 or mcap)")
    bag.add_argument(
        "--robot-frames",
        metavar="BASE:GRIPPER",
        help="tf frames of the robot, e.g. base_link:tool0",
    )
    bag.add_argument(
        "--camera-frames", metavar="CAMERA:TARGET", help="tf frames of the camera observation"
    )
    bag.add_argument(
        "--camera-topic",
        metavar="TOPIC",
        help="a PoseStamped or TransformStamped topic of camera observations",
    )


#: The arms of handeye.sim.arms (listed here so that building the parser imports no simulation).
ARM_NAMES = ("ur5e", "panda", "iiwa14")
ROBOT_MODELS = ("auto", "poses", "links")


def add_joint_arguments(parser: argparse.ArgumentParser) -> None:
    """The joint readings (``--joints FILE`` or ``--joints-topic TOPIC``) and the kinematics
    (``--urdf FILE --tip LINK [--base LINK]`` or ``--arm NAME``) of a robot-side error model."""
    group = parser.add_argument_group(
        "joint readings and kinematics (the robot's own error: its links estimated with X and Y; "
        "without --robot, the robot poses are the forward kinematics of the readings)"
    )
    group.add_argument(
        "--joints",
        metavar="FILE",
        help="joint readings, one row per robot pose (csv: optional stamp, then a column per "
        "joint, found by the chain's joint names; or json/yaml); paired with --robot by stamp "
        "or by order",
    )
    group.add_argument(
        "--joints-topic",
        metavar="TOPIC",
        help="with --bag: a sensor_msgs/JointState topic (e.g. /joint_states), matched to the "
        "robot poses by nearest stamp, the joints by name",
    )
    group.add_argument("--urdf", metavar="FILE", help="the arm's URDF (the 'urdf' extra)")
    group.add_argument("--tip", metavar="LINK", help="with --urdf: the link of the robot poses")
    group.add_argument("--base", metavar="LINK", help="with --urdf: the base link (the root)")
    group.add_argument(
        "--arm", choices=ARM_NAMES, help="a published DH table instead of a URDF (handeye.sim.arms)"
    )
    group.add_argument(
        "--joint-units", choices=tuple(JOINT_UNITS), help="units of --joints (default rad)"
    )
    group.add_argument(
        "--robot-model",
        choices=ROBOT_MODELS,
        help="the robot's error: poses (its poses' noise only), links (small errors of the inner "
        "links, estimated), or auto (default: the one that predicts left-out poses best)",
    )


def joint_options(args: argparse.Namespace) -> bool:
    """Whether joint readings are given, after the usage checks of the joint options.

    Raises
    ------
    InputError
        For joints without a kinematics or a kinematics without joints, ``--urdf`` without
        ``--tip``, ``--tip``/``--base`` without ``--urdf``, both ``--urdf`` and ``--arm``,
        ``--joints-topic`` without ``--bag``, ``--joints`` with ``--bag``, and the joint options
        without joints.
    """
    joints, topic = getattr(args, "joints", None), getattr(args, "joints_topic", None)
    urdf, arm = getattr(args, "urdf", None), getattr(args, "arm", None)
    if urdf and arm:
        raise InputError("give --urdf FILE --tip LINK or --arm NAME, not both")
    if urdf and not args.tip:
        raise InputError(f"--urdf {urdf} needs --tip LINK: the link whose poses the robot reports")
    if not urdf and (args.tip or args.base):
        raise InputError("--tip and --base name links of a URDF: give --urdf FILE")
    if joints and topic:
        raise InputError("give --joints FILE or --joints-topic TOPIC, not both")
    if topic and not args.bag:
        raise InputError(f"--joints-topic {topic} reads joint states from a bag: give --bag FILE")
    if joints and args.bag:
        raise InputError("with --bag, read the joints from the bag: --joints-topic TOPIC")
    if (joints or topic) and not (urdf or arm):
        option = f"--joints {joints}" if joints else f"--joints-topic {topic}"
        raise InputError(
            f"{option} needs the robot's kinematics: --urdf FILE --tip LINK or --arm NAME"
        )
    if (urdf or arm) and not (joints or topic):
        raise InputError(
            f"{'--urdf' if urdf else '--arm'} gives the kinematics of joint readings: give "
            "--joints FILE (or --joints-topic TOPIC with --bag)"
        )
    for option, value in (("--joint-units", args.joint_units), ("--robot-model", args.robot_model)):
        if value is not None and not (joints or topic):
            raise InputError(f"{option} applies to joint readings: give --joints FILE")
    return bool(joints or topic)


def kinematics_from_args(args: argparse.Namespace) -> Any:
    """The robot's kinematic chain (:class:`handeye.estimation.kinematics.Chain`) of ``--urdf
    FILE --tip LINK [--base LINK]`` or ``--arm NAME``, or None without either."""
    if getattr(args, "urdf", None):
        from handeye.sim.urdf import load_urdf

        return load_urdf(args.urdf, args.tip, args.base).chain()
    if getattr(args, "arm", None):
        from handeye.sim.arms import get_arm

        return get_arm(args.arm).chain()
    return None


def check_joint_poses(
    kinematics: Any, joints: Array, T_base_gripper: Array, where: Callable[[int], str]
) -> None:
    """The chain's forward kinematics of the readings must be the robot poses, to within the
    core's tolerance (:data:`handeye.robot_model.CONSISTENCY_MM` and ``CONSISTENCY_DEG``): the
    same check as ``handeye.calibrate``'s, its message naming the first pose beyond it by
    ``where(i)`` (its file and line) instead of its index.

    Raises
    ------
    InputError
        Naming the pose, the distance and the likely causes.
    """
    from handeye.robot_model import check_forward_kinematics

    check_forward_kinematics(
        kinematics,
        joints,
        T_base_gripper,
        where,
        "the wrong base or tip link (--base, --tip), the joints in another order, or in "
        "degrees (--joint-units)?",
    )


def read_inputs(args: argparse.Namespace, kinematics: Any = None) -> Inputs:
    """The paired poses the arguments name (exactly one of files or a bag); with a
    ``kinematics`` (a Chain), also the joint readings of the robot poses (``--joints`` or
    ``--joints-topic``), which give the robot poses when ``--robot`` is not given."""
    if args.bag:
        if args.robot or args.camera:
            raise InputError("give either --bag or --robot/--camera files, not both")
        return _read_bag(args, kinematics)
    joints = getattr(args, "joints", None) if kinematics is not None else None
    if not ((args.robot or joints) and args.camera):
        raise InputError("give --robot FILE and --camera FILE (or --bag FILE with its frames)")
    return _read_files(args, kinematics)


def _read_joint_file(args: argparse.Namespace, kinematics: Any) -> Any:
    from handeye import io

    return io.read_joints(args.joints, kinematics.joint_names, args.joint_units or "rad")


def _read_files(args: argparse.Namespace, kinematics: Any = None) -> Inputs:
    from handeye import io

    joints = _read_joint_file(args, kinematics) if kinematics is not None else None
    joint_note = None
    if args.robot:
        robot = io.read_poses(
            args.robot,
            args.robot_format,
            units=args.robot_units or args.units,
            quaternion_order=args.quaternion_order,
        )
        if joints is not None:
            joints, joint_note = io.joints_for_poses(joints, robot, tolerance=args.stamp_tolerance)
            check_joint_poses(
                kinematics,
                joints.values,
                robot.poses,
                lambda i: f"{robot.location(i)} (joints: {joints.location(i)})",
            )
    else:  # the robot logs joints only: its poses are their forward kinematics
        assert joints is not None
        robot = joints.as_poses(kinematics.forward(joints.values))
        joint_note = f"robot poses: the forward kinematics of {joints.source} ({kinematics.name})"
    camera = io.read_poses(
        args.camera,
        args.camera_format,
        units=args.camera_units or args.units,
        quaternion_order=args.quaternion_order,
    )
    matched = io.match_poses(robot, camera, tolerance=args.stamp_tolerance)
    notes = [*robot.warnings, *camera.warnings]

    def reordered(poses: Any, index: NDArray[np.int64]) -> Array | None:
        if poses.raw_quaternions is None:
            return None
        other = "wxyz" if poses.quaternion_order == "xyzw" else "xyzw"
        return np.asarray(poses.with_quaternion_order(other).poses[index])

    description: dict[str, Any] = {
        "robot": robot.source if args.robot else None,
        "camera": camera.source,
        "pairs": len(matched),
        "pairing": list(matched.report),
    }
    if joints is not None:
        description.update(joints=joints.source, kinematics=kinematics.name)
        description["pairing"].insert(0, joint_note)
    return Inputs(
        T_base_gripper=matched.T_base_gripper,
        T_cam_target=matched.T_cam_target,
        description=description,
        notes=notes,
        robot_reordered=reordered(robot, matched.robot_index),
        camera_reordered=reordered(camera, matched.camera_index),
        joints=None if joints is None else np.array(joints.values[matched.robot_index]),
    )


def _read_bag(args: argparse.Namespace, kinematics: Any = None) -> Inputs:
    from handeye.io import bags

    if not args.robot_frames:
        raise InputError("--bag needs --robot-frames BASE:GRIPPER")
    if bool(args.camera_frames) == bool(args.camera_topic):
        raise InputError(
            "--bag needs exactly one of --camera-frames CAMERA:TARGET or --camera-topic"
        )
    robot_frames = bags.parse_frame_pair(args.robot_frames, "--robot-frames")
    camera_frames = (
        bags.parse_frame_pair(args.camera_frames, "--camera-frames") if args.camera_frames else None
    )
    read = bags.read_bag_poses(
        args.bag,
        robot_frames=robot_frames,
        camera_frames=camera_frames,
        camera_topic=args.camera_topic,
    )
    inputs = Inputs(
        T_base_gripper=read.T_base_gripper,
        T_cam_target=read.T_cam_target,
        description={
            "bag": read.source,
            "robot_frames": list(read.robot_frames),
            "camera_frames": list(read.camera_frames),
            "pairs": len(read),
            "dropped": len(read.dropped),
        },
        notes=list(read.warnings),
    )
    topic = getattr(args, "joints_topic", None)
    if kinematics is None or not topic:
        return inputs
    return _bag_joints(args, inputs, read.stamps, kinematics)


def _bag_joints(args: argparse.Namespace, inputs: Inputs, stamps: Array, kinematics: Any) -> Inputs:
    """The bag's poses with the joint states of ``--joints-topic`` nearest each (within
    ``--stamp-tolerance``, default half the median spacing of the poses' stamps); poses with
    none within it are left out, with a note."""
    from handeye.io import bags, nearest_readings

    read = bags.read_bag_joints(args.bag, args.joints_topic, kinematics.joint_names)
    index, within, tolerance = nearest_readings(read, stamps, args.stamp_tolerance)
    assert read.stamps is not None
    if not within.any():
        raise InputError(
            f"no joint state of {read.source} is within {tolerance:.6g} s of a robot pose "
            f"(robot poses {stamps.min():.3f} to {stamps.max():.3f} s, joint states "
            f"{read.stamps.min():.3f} to {read.stamps.max():.3f} s)"
        )
    notes = [*inputs.notes, *read.warnings]
    if not within.all():
        notes.append(
            f"left out {int(np.sum(~within))} of {len(stamps)} robot poses without a joint state "
            f"of {read.source} within {tolerance:.6g} s"
        )
    largest = float(np.abs(read.stamps[index[within]] - stamps[within]).max())
    kept = np.flatnonzero(within)
    check_joint_poses(
        kinematics,
        read.values[index[kept]],
        inputs.T_base_gripper[kept],
        lambda i: f"{args.bag}: the robot pose at {stamps[kept[i]]:.6f} s (tf {args.robot_frames})",
    )
    description = {
        **inputs.description,
        "pairs": int(within.sum()),
        "joints": read.source,
        "kinematics": kinematics.name,
        "pairing": [
            f"joint states matched to {int(within.sum())} robot poses by nearest stamp "
            f"(tolerance {tolerance:.6g} s, largest offset {largest:.3g} s)"
        ],
    }
    return Inputs(
        T_base_gripper=inputs.T_base_gripper[within],
        T_cam_target=inputs.T_cam_target[within],
        description=description,
        notes=notes,
        joints=np.array(read.values[index[within]]),
    )


def frames_from(text: str | None, setup: str) -> Frames:
    """``--frames BASE,GRIPPER,CAMERA,TARGET`` (names for the result and the exports)."""
    if not text:
        return Frames()
    names = [s.strip() for s in text.split(",")]
    if len(names) != 4 or not all(names):
        raise InputError(f"--frames: expected four names BASE,GRIPPER,CAMERA,TARGET, got {text!r}")
    return Frames(*(check_frame_name(name, "--frames") for name in names))


#: Largest noise level a command accepts (1 sigma per axis): degrees, millimetres. Beyond these no
#: pose carries information and the numbers only overflow.
MAX_NOISE_DEG, MAX_NOISE_MM = 90.0, 1e5


def noise_levels(text: str, option: str = "--noise", *, zero: bool = False) -> list[float]:
    """``ROBOT_DEG,ROBOT_MM,CAMERA_DEG,CAMERA_MM``: four finite numbers, positive (or zero when
    ``zero``), at most ``MAX_NOISE_DEG`` and ``MAX_NOISE_MM``."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    expected = "non-negative" if zero else "positive"
    if len(values) != 4:
        raise InputError(
            f"{option}: expected four numbers ROBOT_DEG,ROBOT_MM,CAMERA_DEG,CAMERA_MM "
            f"({expected}), got {text!r}"
        )
    limits = (MAX_NOISE_DEG, MAX_NOISE_MM, MAX_NOISE_DEG, MAX_NOISE_MM)
    units = ("deg", "mm", "deg", "mm")
    for value, limit, unit in zip(values, limits, units, strict=True):
        low = value >= 0 if zero else value > 0
        if not (np.isfinite(value) and low and value <= limit):
            raise InputError(
                f"{option}: {value!r} {unit} is not a {expected} noise level of at most "
                f"{limit:g} {unit} (in {text!r})"
            )
    return values


#: The keys of the noise levels in a simulation's ``truth.json`` (the order of ``--noise``).
NOISE_KEYS = (
    "robot_rotation_deg",
    "robot_translation_mm",
    "camera_rotation_deg",
    "camera_translation_mm",
)


def write_truth(folder: Path, truth: dict[str, Any], levels: Sequence[float]) -> Path:
    """A simulation's ``truth.json`` in ``folder``: ``truth`` with the noise ``levels`` (the
    four of ``--noise``) as ``noise``, written atomically; its path."""
    from handeye import io

    path = Path(folder) / "truth.json"
    record = {**truth, "noise": dict(zip(NOISE_KEYS, levels, strict=True))}
    io.atomic_write(path, json.dumps(record, indent=2) + "\n")
    return path


def noise_from(text: str | None) -> Any:
    """``--noise ROBOT_DEG,ROBOT_MM,CAMERA_DEG,CAMERA_MM`` (1 sigma per axis), or None."""
    if not text:
        return None
    from handeye.estimation.model import NoiseModel

    return NoiseModel.from_degrees_mm(*noise_levels(text)).checked()


def nonnegative_int(text: str) -> int:
    """An argparse type: an integer >= 0 (a seed, a count that may be zero)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {value}")
    return value


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1 (a number of poses, of workers)."""
    value = nonnegative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def parse_exports(items: Sequence[str] | None) -> list[tuple[str, str | None, Path]]:
    """``--export KIND[:X|:Y]=FILE`` items (kind, transform or None for the camera's, path),
    checked before any work is done."""
    out = []
    for item in items or []:
        spec, sep, path = item.partition("=")
        kind, _, which = spec.partition(":")
        if not sep or kind not in EXPORTS or not path or which not in ("", "X", "Y"):
            raise InputError(
                f"--export: expected KIND=FILE or KIND:X=FILE / KIND:Y=FILE with KIND one of "
                f"{', '.join(EXPORTS)}; got {item!r}"
            )
        out.append((kind, which or None, Path(path)))
    return out


def check_output_name(path: str | None) -> None:
    """Reject a result file name whose format cannot be told, before any work is done."""
    if path and Path(path).suffix.lower() not in (".json", ".yaml", ".yml"):
        raise InputError(f"-o {path}: the result is written as .json or .yaml; name it so")


def check_outputs(
    outputs: Sequence[tuple[str, str | os.PathLike[str] | None]],
    inputs: Sequence[str | os.PathLike[str] | None],
) -> None:
    """Check every output before any work: ``outputs`` are ``(option, path)`` (None: not asked
    for), ``inputs`` the files and folders read. An output must not be an input or another
    output (same resolved path, or the same file through a link), must not be a folder, and its
    folder must exist or be creatable (the one rule of every command: missing folders of an
    output are created when it is written).

    Raises
    ------
    InputError
        Naming the option, the path and what is wrong.
    """
    read = {_identity(Path(p)): os.fspath(p) for p in inputs if p is not None}
    seen: dict[tuple[object, ...], str] = {}
    for option, path in outputs:
        if path is None:
            continue
        target = Path(path)
        key = _identity(target)
        if key in read:
            raise InputError(f"{option} {path}: is an input ({read[key]}); name another file")
        if key in seen:
            raise InputError(f"{option} {path}: written twice (also {seen[key]}); one file each")
        seen[key] = f"{option} {path}"
        if target.is_dir():
            raise InputError(f"{option} {path}: is a folder; name a file")
        folder = next(
            p for p in (target.parent, *target.parent.parents) if p.exists() or p == p.parent
        )
        if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
            raise InputError(f"{option} {path}: cannot write in {folder} (not a writable folder)")


def _identity(path: Path) -> tuple[object, ...]:
    """What makes two names the same file: device and inode when it exists, else the path."""
    try:
        info = path.stat()
    except OSError:
        return ("path", os.path.normcase(os.path.abspath(path)))
    return ("inode", info.st_dev, info.st_ino)


def calibrate_for_cli(args: argparse.Namespace, call: Callable[[], R]) -> R | None:
    """``call()`` (a calibration) with its errors in the command line's words: the doctor's
    findings raised as the CLI's ConventionError, a failed fit printed as an error and None
    returned (exit 1; raised with ``--debug``)."""
    from handeye.calibration import failed_fit_message
    from handeye.diagnostics.doctor import convention_error
    from handeye.errors import CalibrationFailedError, ConventionError

    try:
        return call()
    except ConventionError as exc:  # the same findings, in the command line's words
        raise convention_error(exc.findings, cli=True) from None
    except CalibrationFailedError as exc:  # a failed fit is a failed calibration: exit 1
        if args.debug:
            raise
        print(f"handeye: error: {failed_fit_message(exc.reasons, cli=True)}", file=sys.stderr)
        return None


def calibrate_poses_for_cli(
    args: argparse.Namespace, G: Any, T: Any, *, frames: Frames, noise: Any, **extra: Any
) -> Any:
    """``handeye.calibrate`` with the command line's calibration options (and ``extra``), through
    :func:`calibrate_for_cli`."""
    import handeye

    return calibrate_for_cli(
        args,
        lambda: handeye.calibrate(
            G,
            T,
            setup=args.setup,
            method=args.method,
            pairing=args.pairing,
            frames=frames,
            noise=noise,
            loss=args.loss,
            strict=args.strict,
            fix_conventions=args.fix_conventions,
            seed=args.seed,
            force=args.force,
            **extra,
        ),
    )


def write_outputs(
    result: dict[str, Any],
    calibration: Any,
    *,
    output: str | None,
    report: str | None,
    exports: list[tuple[str, str | None, Path]],
    images: list[dict[str, Any]] | None = None,
) -> list[str]:
    """Write the result file, the report and the exports as one transaction (every file or
    none: :func:`handeye.io.files.write_files`); the paths written. Missing folders of an output
    are created first."""
    from handeye import io

    files: list[tuple[str, str, bool]] = []
    if output:
        files.append((output, io.result_text(output, result), False))
    for kind, which, path in exports:
        files.append((str(path), _export_text(kind, which, result), kind == "ros2-command"))
    if report:
        from handeye.report import render_report

        files.append((report, render_report(calibration, images=images), False))
    for name, _, _ in files:
        Path(name).parent.mkdir(parents=True, exist_ok=True)
    io.write_files(files)
    return [name for name, _, _ in files]


def deliver(
    args: argparse.Namespace,
    result: dict[str, Any],
    calibration: Any,
    exports: list[tuple[str, str | None, Path]],
    *,
    images: list[dict[str, Any]] | None = None,
    more: Callable[[Any], None] | None = None,
) -> int:
    """Write the outputs (:func:`write_outputs`), then print the result as JSON (``--json``) or
    the calibration's summary (and ``more`` of it) with the files written; exit code 0."""
    if "covariance" not in result:  # images, streams: the 12x12 that handeye compare reads
        from handeye.compare import covariance_dict

        result.update(covariance_dict(calibration))
    written = write_outputs(
        result, calibration, output=args.output, report=args.report, exports=exports, images=images
    )
    if args.json:
        from handeye.io import to_json

        sys.stdout.write(to_json(result))
    else:
        print(calibration)
        if more is not None:
            more(calibration)
        for path in written:
            print(f"  wrote {path}")
    return 0


def _export_text(kind: str, which: str | None, result: dict[str, Any]) -> str:
    """The export ``kind`` of transform ``which`` (default: the camera's mounting, X eye-in-hand
    (gripper -> camera) and Y eye-to-hand (base -> camera): what a ROS stack publishes)."""
    from handeye import io

    key = which or ("X" if result["setup"] == "eye-in-hand" else "Y")
    X = np.asarray(result[key]["matrix"])
    parent, child = result[key]["parent"], result[key]["child"]
    if kind == "yaml":
        return io.to_yaml(result)
    if kind == "ros2-command":
        return io.ros2_static_transform_script(X, parent, child)
    if kind == "ros2-launch":
        return io.ros2_launch_snippet(X, parent, child)
    if kind == "urdf":
        return io.urdf_joint(X, parent, child) + "\n"
    return io.easy_handeye_yaml(result)


def add_quiet_argument(parser: Any) -> None:
    """``--quiet``: no progress or stage lines on stderr (errors and warnings still)."""
    parser.add_argument("--quiet", action="store_true", help="no progress or stage lines on stderr")


def progress(items: Iterable[T], total: int, label: str, *, quiet: bool = False) -> Iterator[T]:
    """Yield ``items``, drawing ``label: [###...] k/total`` on stderr when it is a terminal; when
    it is not (a log, a pipe), one plain line ``handeye: label: total images`` first, with no
    control characters; nothing with ``quiet``."""
    live = sys.stderr.isatty() and not quiet
    if not quiet and not live:
        _line(f"handeye: {label}: {total} images\n")
    for k, item in enumerate(items, 1):
        if live:
            width = 30
            done = int(width * k / max(total, 1))
            _line(f"\r{label}: [{'#' * done}{'.' * (width - done)}] {k}/{total}")
        yield item
    if live:
        _line("\n")


class StageLines:
    """The ``progress(stage, detail)`` callback of the library's long functions
    (:data:`handeye.vision.pipeline.STAGES`), printed on stderr: on a terminal one line per stage,
    ended with its time when the next one starts (:meth:`close` ends the last); otherwise one
    plain line per stage as it starts, ``handeye: stage: detail``; nothing with ``quiet``."""

    def __init__(self, quiet: bool = False) -> None:
        self.quiet = quiet
        self.live = sys.stderr.isatty()
        self.started: float | None = None

    def __call__(self, stage: str, detail: str) -> None:
        if self.quiet:
            return
        self.close()
        if self.live:
            _line(f"{stage}: {detail} ...")
            self.started = time.perf_counter()
        else:
            _line(f"handeye: {stage}: {detail}\n")

    def close(self) -> None:
        """End the stage line drawn last (on a terminal) with its time."""
        if self.started is not None:
            _line(f" {time.perf_counter() - self.started:.1f} s\n")
            self.started = None


def _line(text: str) -> None:
    sys.stderr.write(text)
    sys.stderr.flush()
