"""``handeye calibrate`` with several cameras: ``--camera C1 --camera C2 ...`` or ``--images D1
--images D2 ...`` (one ``--board``, ``--intrinsics`` once per camera), the joint estimate of
:func:`handeye.calibrate_cameras`.

Camera files pair with the robot file per camera (:func:`handeye.io.match_poses`: by stamp, or by
order with a row of ``nan`` for a view the camera missed). From images, each camera's folder goes
through the one-camera image pipeline (:func:`handeye.vision.pipeline.calibrate_from_images`) for
its board poses (images left out are missing views), then the joint estimate runs on the poses.
"""

from __future__ import annotations

import argparse
import copy
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from handeye.cli.common import calibrate_for_cli, deliver
from handeye.errors import InputError
from handeye.result import Frames

Array = NDArray[np.float64]

#: Options of the one-camera path that the joint estimate does not take, and their default.
UNSUPPORTED = (
    ("--bag", "bag", None),
    ("--method", "method", "auto"),
    ("--scale", "scale", None),
    ("--time-offset", "time_offset", None),
    ("--strict", "strict", False),
    ("--fix-conventions", "fix_conventions", False),
    ("--force", "force", False),
)


def camera_count(args: argparse.Namespace) -> int:
    """The number of cameras ``--camera`` or ``--images`` name; with one (or none), the repeated
    options become the plain values of the one-camera path (so that it runs exactly as before)."""
    cameras, images = args.camera or [], args.images or []
    intrinsics = args.intrinsics or []
    if cameras and images:
        raise InputError("give camera poses (--camera or --bag) or --images, not both")
    k = max(len(cameras), len(images))
    if k <= 1:
        if len(intrinsics) > 1:
            raise InputError(f"--intrinsics given {len(intrinsics)} times for one camera")
        args.camera = cameras[0] if cameras else None
        args.images = images[0] if images else None
        args.intrinsics = intrinsics[0] if intrinsics else None
        return 1
    if intrinsics and len(intrinsics) != len(images):
        raise InputError(
            f"--intrinsics: give it once per --images folder ({len(images)}), got {len(intrinsics)}"
        )
    if args.camera_names and not args.camera_names.strip():
        raise InputError("--camera-names: empty")
    for option, name, default in UNSUPPORTED:
        if getattr(args, name, default) != default:
            raise InputError(f"{option} is not available with several cameras")
    return k


def camera_frames(args: argparse.Namespace, k: int) -> tuple[Frames, list[str]]:
    """Base, gripper and target names and the camera names: ``--frames BASE,GRIPPER,CAM_1,...,
    CAM_k,TARGET`` (k + 3 names) and/or ``--camera-names a,b,...`` (they must agree)."""
    from handeye.frames import check_frame_name

    names = None
    frames = Frames()
    if args.frames:
        parts = [s.strip() for s in args.frames.split(",")]
        if len(parts) != k + 3 or not all(parts):
            cams = ",".join(f"CAMERA{c}" for c in range(k))
            raise InputError(
                f"--frames: with {k} cameras expected {k + 3} names BASE,GRIPPER,{cams},TARGET, "
                f"got {args.frames!r}"
            )
        parts = [check_frame_name(p, "--frames") for p in parts]
        frames = Frames(parts[0], parts[1], parts[2], parts[-1])
        names = parts[2:-1]
    if args.camera_names:
        given = [
            check_frame_name(s.strip(), "--camera-names") for s in args.camera_names.split(",")
        ]
        if len(given) != k:
            raise InputError(f"--camera-names: {k} names expected, got {len(given)}")
        if names is not None and names != given:
            raise InputError("--camera-names and the camera names of --frames differ")
        names = given
    return frames, names or [f"camera{c}" for c in range(k)]


def _camera_poses_from_files(args: argparse.Namespace) -> tuple[Array, list[Array], dict[str, Any]]:
    """The robot poses and, per camera file, its poses at every robot pose (NaN where missing)."""
    from handeye import io

    units = args.robot_units or args.units
    robot = io.read_poses(
        args.robot, args.robot_format, units=units, quaternion_order=args.quaternion_order
    )
    poses, described = [], []
    for path in args.camera:
        camera = io.read_poses(
            path,
            args.camera_format,
            units=args.camera_units or args.units,
            quaternion_order=args.quaternion_order,
            missing=True,
        )
        matched = io.match_poses(robot, camera, tolerance=args.stamp_tolerance)
        full = np.full((len(robot), 4, 4), np.nan)
        full[matched.robot_index] = matched.T_cam_target
        poses.append(full)
        seen = int(np.isfinite(full[:, 0, 0]).sum())
        described.append({"camera": camera.source, "pairs": seen, "pairing": list(matched.report)})
    return np.asarray(robot.poses), poses, {"robot": robot.source, "cameras": described}


def _camera_poses_from_images(
    args: argparse.Namespace, frames: Frames, names: list[str], noise: Any
) -> tuple[Array, list[Array], dict[str, Any]] | None:
    """Per image folder, the one-camera image pipeline's board poses (NaN for the images it left
    out); None when one camera's calibration failed."""
    from handeye.cli.detect import detect_with_progress, read_robot

    if not (args.board and args.robot):
        raise InputError(
            "calibration from images needs --robot FILE, --images DIR and --board SPEC"
        )
    G, robot_source = read_robot(args)
    poses, described = [], []
    for c, folder in enumerate(args.images):
        frame_names = Frames(frames.base, frames.gripper, names[c], frames.target)
        one = copy.copy(args)
        one.images = folder
        one.intrinsics = args.intrinsics[c] if args.intrinsics else None
        detections, board = detect_with_progress(one, expected=len(G), robot_source=robot_source)
        calibration = calibrate_for_cli(
            args,
            partial(
                _images_pipeline, args, G, detections, board, one.intrinsics, frame_names, noise
            ),
        )
        if calibration is None:
            return None
        full = np.full((len(G), 4, 4), np.nan)
        for i, record in enumerate(calibration.images):
            if record.used and record.T_cam_target is not None:
                full[i] = record.T_cam_target
        poses.append(full)
        described.append(
            {"images": folder, "intrinsics": one.intrinsics or "calibrated from the images",
             "pairs": int(np.isfinite(full[:, 0, 0]).sum())}
        )  # fmt: skip
    return G, poses, {"robot": robot_source, "board": args.board, "cameras": described}


def _images_pipeline(
    args: argparse.Namespace,
    G: Array,
    detections: Any,
    board: Any,
    intrinsics: str | None,
    frames: Frames,
    noise: Any = None,
) -> Any:
    """One camera's :func:`~handeye.vision.pipeline.calibrate_from_images` with the command
    line's options."""
    from handeye.vision.pipeline import calibrate_from_images

    return calibrate_from_images(
        G,
        detections,
        board,
        intrinsics=intrinsics,
        setup=args.setup,
        refine_intrinsics=args.refine_intrinsics,
        robot_noise=args.robot_noise,
        loss=args.loss,
        frames=frames,
        noise=noise,
        seed=args.seed,
        pairing=args.pairing,
    )


def run_cameras(args: argparse.Namespace, exports: Any, noise: Any, k: int) -> int:
    """The joint calibration of ``k`` cameras: the result of camera 0 as today plus ``cameras``
    (:meth:`handeye.MultiCameraCalibration.to_dict`); the report and the exports show camera 0."""
    import handeye
    from handeye.compare import covariance_dict

    frames, names = camera_frames(args, k)
    if args.images:
        read = _camera_poses_from_images(args, frames, names, noise)
        if read is None:
            return 1
        G, poses, inputs = read
    else:
        if not args.robot:
            raise InputError("give --robot FILE with the --camera files")
        G, poses, inputs = _camera_poses_from_files(args)
    result = calibrate_for_cli(
        args,
        lambda: handeye.calibrate_cameras(
            G,
            poses,
            setup=args.setup,
            names=names,
            noise=noise,
            frames=frames,
            loss=args.loss,
            seed=args.seed,
        ),
    )
    if result is None:
        return 1
    out = result.to_dict()
    out["inputs"] = inputs
    out.update(covariance_dict(result.calibration))
    return deliver(args, out, result, exports)
