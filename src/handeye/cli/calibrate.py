"""``handeye calibrate``: poses (files or a bag) to X and Y, a result file, a report, exports."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
from numpy.typing import NDArray

from handeye.cli.common import (
    EXPORTS,
    Inputs,
    StageLines,
    add_input_arguments,
    add_joint_arguments,
    add_quiet_argument,
    calibrate_for_cli,
    calibrate_poses_for_cli,
    check_joint_poses,
    check_output_name,
    check_outputs,
    deliver,
    frames_from,
    joint_options,
    kinematics_from_args,
    noise_from,
    nonnegative_int,
    parse_exports,
    positive_int,
    read_inputs,
)
from handeye.cli.detect import (
    add_image_limit_arguments,
    default_cache_dir,
    detect_with_progress,
    read_robot,
)
from handeye.cli.streams import add_stream_arguments, run_streams
from handeye.compare import covariance_dict
from handeye.diagnostics.doctor import convention_error
from handeye.errors import InputError
from handeye.estimation.model import LOSSES
from handeye.motions import PAIRINGS, SETUPS
from handeye.poses import Poses

Array = NDArray[np.float64]

EXAMPLES = """\
examples:
  handeye calibrate --robot robot.csv --camera camera.csv -o result.json --report report.html
  handeye calibrate --robot robot.tum --camera marker.tum --setup eye-to-hand --units mm
  handeye calibrate --bag session.bag --robot-frames base_link:tool0 \\
                    --camera-topic /marker/pose --json
  handeye calibrate --robot r.csv --camera c.csv --method tsai   # a closed form, no refinement
  handeye calibrate --robot tf.tum --camera marker.tum --time-offset auto   # two streams
  handeye calibrate --robot r.csv --camera c.csv --export urdf=camera_joint.urdf \\
                    --frames base_link,tool0,camera_link,board
  handeye calibrate --robot RobotPosesVec.txt --images kuka_2/ --board chessboard:17x24:0.015 \\
                    -o result.json --report report.html    # image k pairs with robot pose k
  handeye calibrate --robot r.csv --camera left.csv --camera right.csv \\
                    --camera-names left,right -o rig.json  # several cameras, jointly
  handeye calibrate --robot robot.csv --camera camera.csv --joints joints.csv --arm ur5e
                    # the robot's link errors estimated with X and Y (--robot-model auto)
  handeye calibrate --camera camera.csv --joints joints.csv --urdf arm.urdf --tip tool0
                    # joints only: the robot poses are the URDF's forward kinematics
  handeye calibrate --bag session.bag --robot-frames base_link:tool0 --camera-topic /pose \\
                    --joints-topic /joint_states --urdf arm.urdf --tip tool0

exit codes: 0 success, 1 calibration failed (degenerate motion, or a failed fit: residuals
beyond any plausible noise, unless --force), 2 bad usage or bad input, 3 internal error
"""


def add_parser(commands: Any) -> None:
    from handeye import solvers

    p = commands.add_parser(
        "calibrate",
        help="calibrate X and Y from robot and camera poses",
        description="Calibrate the hand-eye transform X and the robot-world transform Y.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_input_arguments(p, cameras=True)
    add_joint_arguments(p)
    add_image_arguments(p)
    add_calibration_arguments(p, solvers.names())
    add_stream_arguments(p)
    add_output_arguments(p)
    p.set_defaults(run=run)


def add_calibration_arguments(p: argparse.ArgumentParser, methods: list[str]) -> None:
    """The options of the calibration itself (setup, method, noise, loss, ...); ``methods``
    are the registered closed forms."""
    model = p.add_argument_group("calibration")
    model.add_argument(
        "--setup",
        choices=SETUPS,
        default="eye-in-hand",
        help="camera on the gripper (default) or fixed, looking at a target on it",
    )
    model.add_argument(
        "--method",
        default="auto",
        metavar="NAME",
        help="auto (default: robust maximum likelihood with uncertainty) or a "
        f"closed form: {', '.join(methods)}",
    )
    model.add_argument(
        "--pairing",
        choices=PAIRINGS,
        default="all",
        help="motions for the closed forms (default all pairs)",
    )
    model.add_argument(
        "--noise",
        metavar="RD,RMM,CD,CMM",
        help="noise 1-sigma per axis: robot deg, robot mm, camera deg, camera mm "
        "(default: estimated from the data)",
    )
    model.add_argument(
        "--loss",
        choices=LOSSES,
        default="none",
        help="robust loss of the final refinement (default none)",
    )
    model.add_argument(
        "--scale",
        choices=("fixed", "estimate", "auto"),
        default=None,
        help="the camera's translation scale: fixed (default from poses: metric), estimate "
        "(with X and Y: a monocular camera, a board size in doubt), auto (from poses: estimated "
        "when the doctor finds the robot's and camera's translations apart; from images, the "
        "default: estimated when that predicts held-out images better)",
    )
    model.add_argument(
        "--strict",
        action="store_true",
        help="fail (exit 1) when the motions cannot determine X, instead of "
        "returning the determined part",
    )
    model.add_argument(
        "--fix-conventions",
        action="store_true",
        help="apply the convention doctor's fixes (inverted poses, swapped files, "
        "units, quaternion order) instead of stopping with the fix to make",
    )
    model.add_argument(
        "--force",
        action="store_true",
        help="return a failed fit (residuals beyond any plausible noise; from images, corners "
        "through the chain many times their PnP error) with a warning, instead of exit 1",
    )
    model.add_argument(
        "--seed", type=nonnegative_int, default=0, help="seed of the robust start (default 0)"
    )
    model.add_argument(
        "--frames",
        metavar="BASE,GRIPPER,CAMERA,TARGET",
        help="frame names for the result and the exports; with k cameras k + 3 names, "
        "BASE,GRIPPER,CAMERA0,...,TARGET",
    )


def add_output_arguments(p: argparse.ArgumentParser) -> None:
    """The result file, the report, the exports and the JSON on stdout."""
    out = p.add_argument_group("output")
    out.add_argument("-o", "--output", metavar="FILE", help="result file (.json or .yaml)")
    out.add_argument("--report", metavar="FILE", help="an HTML report (one self-contained file)")
    out.add_argument(
        "--export",
        action="append",
        metavar="KIND=FILE",
        help=f"also write X as KIND ({', '.join(EXPORTS)}); repeatable",
    )
    out.add_argument("--json", action="store_true", help="print the result as JSON on stdout")


def add_image_arguments(p: argparse.ArgumentParser) -> None:
    """``--images DIR --board SPEC [--intrinsics FILE]`` and the options of that path."""
    images = p.add_argument_group(
        "poses from images (with --robot; image k pairs with robot pose k, images in natural "
        "order of their names)"
    )
    images.add_argument(
        "--images",
        action="append",
        metavar="DIR",
        help="a folder of images of the board; repeat for several cameras (one folder each)",
    )
    images.add_argument(
        "--board",
        metavar="SPEC",
        help="chessboard:COLSxROWS:SQUARE_M (inner corners), chessboard:auto:SQUARE_M, "
        "charuco:SQUARES_XxSQUARES_Y:SQUARE_M:MARKER_M:DICT, aprilgrid:COLSxROWS:TAG_M:RATIO "
        "or marker:DICT:ID:SIDE_M (one marker; several joined by +)",
    )
    images.add_argument(
        "--intrinsics",
        action="append",
        metavar="FILE",
        help="camera intrinsics (.json, OpenCV .yaml/.xml, ROS camera_info .yaml); default: "
        "calibrated from the same images; with several --images, once per folder in order",
    )
    images.add_argument(
        "--refine-intrinsics",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="estimate the intrinsics jointly with X and Y on the corners (default: when "
        "calibrated from the same images)",
    )
    images.add_argument(
        "--robot-noise",
        choices=("fixed", "estimated", "auto"),
        default="auto",
        help="robot poses in the corner refinement: held exact, noisy measurements with "
        "estimated levels, or auto (default): the one that predicts held-out images best",
    )
    images.add_argument(
        "--workers", type=positive_int, metavar="N", help="detection threads (default one per CPU)"
    )
    images.add_argument(
        "--cache-dir",
        metavar="DIR",
        help=f"detection cache (default {default_cache_dir()})",
    )
    images.add_argument("--no-cache", action="store_true", help="detect without the cache")
    add_image_limit_arguments(images)
    add_quiet_argument(images)


def run(args: argparse.Namespace) -> int:
    from handeye.cli.cameras import camera_count, run_cameras

    cameras = camera_count(args)  # one camera: the plain options of the path below
    joints = joint_options(args)
    if joints:
        _refuse_joints_with(args, cameras)
    exports = parse_exports(args.export)
    check_output_name(args.output)
    outputs = [("-o", args.output), ("--report", args.report)]
    outputs += [(f"--export {kind}", path) for kind, _, path in exports]
    if cameras > 1:
        files = [args.robot, *(args.camera or []), *(args.images or []), *(args.intrinsics or [])]
        check_outputs(outputs, files)
        return run_cameras(args, exports, noise_from(args.noise), cameras)
    if args.camera_names:
        raise InputError("--camera-names needs several cameras (--camera or --images repeated)")
    check_outputs(
        outputs,
        [args.robot, args.camera, args.bag, args.images, args.intrinsics, args.joints, args.urdf],
    )
    noise = noise_from(args.noise)
    frames = frames_from(args.frames, args.setup)
    if args.time_offset is not None:
        return run_streams(args, exports, noise, frames)
    if args.images or args.board:
        return run_images(args, exports, noise, frames)
    kinematics = kinematics_from_args(args) if joints else None
    inputs = read_inputs(args, kinematics)
    Poses.checked(inputs.T_base_gripper, inputs.T_cam_target, args.setup)  # before the doctor
    G, T, notes = _quaternion_order_fixed(args, inputs)
    extra: dict[str, Any] = {}
    if inputs.joints is not None:
        extra = {
            "joints": inputs.joints,
            "kinematics": kinematics,
            "robot_model": args.robot_model or "auto",
        }
    calibration = calibrate_poses_for_cli(
        args, G, T, frames=frames, noise=noise, scale=args.scale or "fixed", **extra
    )
    if calibration is None:
        return 1
    calibration = calibration.with_warnings(*notes)
    result = calibration.to_dict()
    result["inputs"] = inputs.description
    result.update(covariance_dict(calibration))  # the 12x12 that handeye compare reads
    return deliver(args, result, calibration, exports)


def _refuse_joints_with(args: argparse.Namespace, cameras: int) -> None:
    """Joint readings go with one camera: its poses from files or a bag, or its images."""
    option = "--joints" if args.joints else "--joints-topic"
    if cameras > 1:
        raise InputError(f"{option}: not yet with several cameras; give one --camera")
    if args.time_offset is not None:
        raise InputError(f"{option}: not yet with --time-offset (two streams)")
    if args.method != "auto":
        raise InputError(
            f"{option}: the robot's link model needs --method auto (a closed form takes the "
            f"poses as reported); not --method {args.method}"
        )
    if args.scale not in (None, "fixed") and not (args.images or args.board):
        raise InputError(
            f"{option}: the robot's link model needs a fixed scale; not --scale {args.scale}"
        )


def _quaternion_order_fixed(
    args: argparse.Namespace, inputs: Inputs
) -> tuple[Array, Array, list[str]]:
    """The poses, with the file read in the other quaternion order when the doctor finds that
    order right (``auto``, poses read from quaternions; ConventionError unless
    ``--fix-conventions``), and the notes of the inputs and of the fixes applied."""
    import handeye

    G, T = inputs.T_base_gripper, inputs.T_cam_target
    notes = list(inputs.notes)
    if args.method != "auto" or (
        inputs.robot_reordered is None and inputs.camera_reordered is None
    ):
        return G, T, notes
    diagnosis = handeye.diagnose(
        G,
        T,
        setup=args.setup,
        robot_reordered=inputs.robot_reordered,
        camera_reordered=inputs.camera_reordered,
    )
    order = [f for f in diagnosis.findings if f.code == "quaternion-order"]
    if order and not args.fix_conventions:
        raise convention_error(
            diagnosis.findings,
            cli=True,
            closing="Give --quaternion-order, or --fix-conventions to apply the fixes.",
        )
    for f in order:
        if "robot" in f.fix and inputs.robot_reordered is not None:
            G = inputs.robot_reordered
        elif inputs.camera_reordered is not None:
            T = inputs.camera_reordered
        notes.append(f"applied fix for quaternion-order: {f.fix}")
    return G, T, notes


def run_images(args: argparse.Namespace, exports: Any, noise: Any, frames: Any) -> int:
    """``--robot FILE --images DIR --board SPEC``: the pipeline of
    :func:`handeye.vision.pipeline.calibrate_from_images`."""
    from handeye.vision.pipeline import calibrate_from_images

    if not (args.images and args.board and (args.robot or args.joints)):
        raise InputError(
            "calibration from images needs --robot FILE, --images DIR and --board SPEC (or, for "
            "--robot, --joints FILE with the kinematics)"
        )
    if args.camera or args.bag:
        raise InputError("give camera poses (--camera or --bag) or --images, not both")
    G, robot_source, robot = _image_robot(args)
    detections, board = detect_with_progress(args, expected=len(G), robot_source=robot_source)
    stages = StageLines(args.quiet)
    try:
        calibration = calibrate_for_cli(
            args,
            lambda: calibrate_from_images(
                G,
                detections,
                board,
                intrinsics=args.intrinsics,
                setup=args.setup,
                refine_intrinsics=args.refine_intrinsics,
                robot_noise=args.robot_noise,
                scale=args.scale or "auto",
                loss=args.loss,
                method=args.method,
                force=args.force,
                frames=frames,
                noise=noise,
                strict=args.strict,
                fix_conventions=args.fix_conventions,
                seed=args.seed,
                pairing=args.pairing,
                progress=stages,
                **robot,
            ),
        )
    finally:
        stages.close()
    if calibration is None:
        return 1
    result = calibration.to_dict()
    result["inputs"] = {
        "robot": robot_source,
        "images": args.images,
        "board": calibration.board,
        "intrinsics": args.intrinsics or "calibrated from the images",
        "pairs": len(G),
    }
    if robot:
        result["inputs"].update(joints=args.joints, kinematics=robot["kinematics"].name)
    images = None
    if args.report:
        from handeye.vision.overlays import report_images

        images = report_images(calibration)
    return deliver(args, result, calibration, exports, images=images)


def _image_robot(args: argparse.Namespace) -> tuple[Array, str, dict[str, Any]]:
    """The robot poses of the images (``--robot``; with ``--joints`` and no ``--robot``, the
    chain's forward kinematics of the readings), where they come from and, with ``--joints``,
    the keywords ``joints``, ``kinematics`` and ``robot_model`` of ``calibrate_from_images``:
    the readings paired with the robot poses by stamp or by order
    (:func:`handeye.io.joints_for_poses`) and checked against them, naming the file lines."""
    from handeye import io

    if not args.joints:
        G, source = read_robot(args)
        return G, source, {}
    kinematics = kinematics_from_args(args)
    joints = io.read_joints(args.joints, kinematics.joint_names, args.joint_units or "rad")
    if args.robot:
        G, source = read_robot(args)
        robot = io.read_poses(
            args.robot,
            args.robot_format,
            units=str(args.robot_units or args.units or "m"),
            quaternion_order=args.quaternion_order,
        )
        joints, _ = io.joints_for_poses(joints, robot, tolerance=args.stamp_tolerance)
        check_joint_poses(
            kinematics,
            joints.values,
            G,
            lambda i: f"{robot.location(i)} (image {i}; joints: {joints.location(i)})",
        )
    else:  # the robot logs joints only: its poses are their forward kinematics
        G = kinematics.forward(joints.values)
        source = f"the forward kinematics of {joints.source} ({kinematics.name})"
    model = args.robot_model or "auto"
    return G, source, {"joints": joints.values, "kinematics": kinematics, "robot_model": model}
