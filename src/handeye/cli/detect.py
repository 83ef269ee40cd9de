"""``handeye detect``: board poses ``T_cam_target`` from images, to a pose file, with a per-image
report; and the detection steps that ``handeye calibrate --images`` shares."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from handeye.cli.common import (
    StageLines,
    add_quiet_argument,
    check_outputs,
    positive_int,
    progress,
)
from handeye.errors import InputError
from handeye.io.formats import FORMATS

if TYPE_CHECKING:
    from handeye.vision.poses import BoardPoses


EXAMPLES = """\
examples:
  handeye detect --images shots/ --board chessboard:9x6:0.025 -o camera.csv
  handeye detect --images shots/ --board charuco:7x5:0.04:0.03:DICT_5X5_100 \\
                 --intrinsics camera.yaml -o camera.tum
  handeye detect --images kuka_2/ --board chessboard:17x24:0.015 -o camera.csv \\
                 --robot kuka_2/RobotPosesVec.txt --robot-out robot.csv   # robot-consistent poses

Without --robot each image's pose is its lower-error PnP solution in the detected corner ordering;
with --robot it is the candidate consistent with the robot motion (both IPPE solutions and every
ordering of a symmetric board). Images without a pose are left out of the pose file and listed.

exit codes: 0 success, 2 bad usage or bad input
"""


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/handeye``, else ``~/.cache/handeye``."""
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(root) / "handeye"


def add_parser(commands: Any) -> None:
    p = commands.add_parser(
        "detect",
        help="detect a board in images and write the camera poses T_cam_target",
        description="Detect a calibration board in every image, solve its pose (intrinsics "
        "given or calibrated from the same images) and write the poses to a pose file.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--images", required=True, metavar="DIR", help="a folder of images")
    p.add_argument(
        "--board",
        required=True,
        metavar="SPEC",
        help="chessboard:COLSxROWS:SQUARE_M (inner corners), chessboard:auto:SQUARE_M, "
        "charuco:SQUARES_XxSQUARES_Y:SQUARE_M:MARKER_M:DICT, aprilgrid:COLSxROWS:TAG_M:RATIO "
        "or marker:DICT:ID:SIDE_M (one marker; several joined by +)",
    )
    p.add_argument(
        "--intrinsics", metavar="FILE", help="camera intrinsics (default: from the same images)"
    )
    p.add_argument("-o", "--output", metavar="FILE", help="pose file of T_cam_target")
    p.add_argument("--format", choices=FORMATS, help="pose format (default: from the extension)")
    p.add_argument("--units", choices=("m", "mm"), default="m", help="translation units to write")
    p.add_argument("--intrinsics-out", metavar="FILE", help="also write the intrinsics used")
    robot = p.add_argument_group("robot-consistent poses")
    robot.add_argument(
        "--robot", metavar="FILE", help="robot poses T_base_gripper (pose k with image k)"
    )
    robot.add_argument("--robot-format", choices=FORMATS, help="format of --robot")
    robot.add_argument(
        "--robot-units", choices=("m", "mm"), default="m", help="units of --robot (default m)"
    )
    robot.add_argument(
        "--quaternion-order", choices=("wxyz", "xyzw"), help="quaternion order of --robot"
    )
    robot.add_argument("--setup", choices=("eye-in-hand", "eye-to-hand"), default="eye-in-hand")
    robot.add_argument(
        "--robot-out",
        metavar="FILE",
        help="the robot poses of the images written to -o, line for line",
    )
    run_options = p.add_argument_group("detection")
    run_options.add_argument(
        "--workers", type=positive_int, metavar="N", help="threads (default per CPU)"
    )
    run_options.add_argument(
        "--cache-dir", metavar="DIR", help=f"detection cache (default {default_cache_dir()})"
    )
    run_options.add_argument("--no-cache", action="store_true", help="detect without the cache")
    add_image_limit_arguments(run_options)
    add_quiet_argument(run_options)
    p.add_argument("--json", action="store_true", help="print the per-image report as JSON")
    p.set_defaults(run=run)


def add_image_limit_arguments(group: Any) -> None:
    """``--max-image-pixels N`` and ``--max-image-bytes N``: the caps of an image, checked from its
    header and file size before it is decoded (an image over a cap is not used, "too large")."""
    from handeye.vision.imagefile import MAX_IMAGE_BYTES, MAX_IMAGE_PIXELS

    group.add_argument(
        "--max-image-pixels",
        type=positive_int,
        default=MAX_IMAGE_PIXELS,
        metavar="N",
        help=f"largest image, width x height (default {MAX_IMAGE_PIXELS})",
    )
    group.add_argument(
        "--max-image-bytes",
        type=positive_int,
        default=MAX_IMAGE_BYTES,
        metavar="N",
        help=f"largest image file, bytes (default {MAX_IMAGE_BYTES})",
    )


def read_robot(args: argparse.Namespace) -> tuple[NDArray[np.float64], str]:
    """The robot poses of ``--robot`` (with its format, units and quaternion order)."""
    from handeye import io

    units = str(getattr(args, "robot_units", None) or getattr(args, "units", "m"))
    poses = io.read_poses(
        args.robot, args.robot_format, units=units, quaternion_order=args.quaternion_order
    )
    for note in poses.warnings:
        print(f"note: {note}", file=sys.stderr)
    return poses.poses, poses.source


def detect_with_progress(
    args: argparse.Namespace, *, expected: int | None = None, robot_source: str = ""
) -> tuple[list[Any], Any]:
    """Detections of ``--images`` with a progress line on a terminal, and the resolved board;
    with ``expected`` robot poses, unequal counts are an error named before any detection."""
    from handeye.vision.boards import parse_board
    from handeye.vision.detection import list_images
    from handeye.vision.pipeline import iter_detections

    paths = list_images(args.images)
    if expected is not None and len(paths) != expected:
        raise InputError(
            f"{args.images}: {len(paths)} images but {expected} robot poses in {robot_source}; "
            "image k pairs with robot pose k (images in natural order of their names), so the "
            "counts must be equal"
        )
    from handeye.vision.imagefile import ImageLimits

    cache = None if args.no_cache else (args.cache_dir or default_cache_dir())
    limits = ImageLimits(args.max_image_pixels, args.max_image_bytes)
    found = iter_detections(
        paths, args.board, workers=args.workers, cache_dir=cache, image_limits=limits
    )
    detections = list(progress(found, len(paths), "detection", quiet=args.quiet))
    return detections, parse_board(detections[0].board)


def _number(x: float | None, digits: int) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def run(args: argparse.Namespace) -> int:
    from handeye.vision.poses import board_poses

    if args.robot_out and not args.robot:
        raise InputError("--robot-out needs --robot")
    _check_output_names(args)
    G, source = read_robot(args) if args.robot else (None, "")
    detections, board = detect_with_progress(
        args, expected=None if G is None else len(G), robot_source=source
    )
    stages = StageLines(args.quiet)
    try:
        poses = board_poses(
            detections,
            board,
            intrinsics=args.intrinsics,
            T_base_gripper=G,
            setup=args.setup,
            where=args.images,
            progress=stages,
        )
    finally:
        stages.close()
    written = _write(args, poses)
    _print_report(args, poses.rows, board.spec, poses.intrinsics, written)
    if not len(poses.T_cam_target):
        raise InputError(f"no image of {args.images} gave a pose; nothing written")
    return 0


def _check_output_names(args: argparse.Namespace) -> None:
    """Every output name checked before the (slow) detection, so that nothing is
    half-written."""
    from handeye import io
    from handeye.vision.intrinsics import intrinsics_format

    if args.output:
        io.pose_format(args.output, args.format)
    if args.robot_out:
        io.pose_format(args.robot_out)
    if args.intrinsics_out:
        intrinsics_format(args.intrinsics_out)
    outputs = [("-o", args.output), ("--robot-out", args.robot_out)]
    outputs.append(("--intrinsics-out", args.intrinsics_out))
    check_outputs(outputs, [args.images, args.robot, getattr(args, "intrinsics", None)])


def _write(args: argparse.Namespace, poses: BoardPoses) -> list[str]:
    """Write the poses (``-o``), the robot poses of the same images (``--robot-out``) and the
    intrinsics (``--intrinsics-out``) as one transaction; the files written."""
    from handeye import io
    from handeye.vision.intrinsics import intrinsics_text

    files: list[tuple[str, str, bool]] = []
    T, G = poses.T_cam_target, poses.T_base_gripper
    for name, P, fmt, units in (
        (args.output, T, args.format, args.units),
        (args.robot_out, G, None, args.robot_units),
    ):
        if name and P is not None and len(P):
            fmt = io.pose_format(name, fmt)
            stamps = np.arange(len(P), dtype=np.float64) if fmt == "tum" else None
            files.append((name, io.format_poses(P, fmt, stamps=stamps, units=units), False))
    if args.intrinsics_out:
        files.append(
            (args.intrinsics_out, intrinsics_text(poses.intrinsics, args.intrinsics_out), False)
        )
    for name, _, _ in files:
        Path(name).parent.mkdir(parents=True, exist_ok=True)
    io.write_files(files)
    return [name for name, _, _ in files]


def _print_report(
    args: argparse.Namespace,
    rows: list[dict[str, Any]],
    spec: str,
    intrinsics: Any,
    written: list[str],
) -> None:
    """The per-image table (or JSON) on stdout."""
    if args.json:
        out = {
            "board": spec,
            "intrinsics": intrinsics.to_dict(),
            "images": [
                {
                    k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                    for k, v in r.items()
                    if k not in ("T_cam_target", "T_base_gripper")
                }
                for r in rows
            ],
            "written": written,
        }
        sys.stdout.write(json.dumps(out, indent=2) + "\n")
        return
    robot = bool(args.robot)
    with_pose = sum(r["pose"] for r in rows)
    print(f"handeye detect: {spec}, {with_pose} of {len(rows)} images with a pose")
    i = intrinsics
    origin = "given" if args.intrinsics else f"calibrated, RMS {_number(i.rms, 3)} px"
    print(
        f"  intrinsics ({i.model}, {origin}): fx {i.fx:.2f}, fy {i.fy:.2f}, cx {i.cx:.2f}, "
        f"cy {i.cy:.2f} px"
    )
    width = max(len(r["name"]) for r in rows)
    last = "chain px  cons. mm" if robot else "ambiguity"
    print(f"  {'image':<{width}}  corners  order  ippe  pnp px  {last}  status")
    for r in rows:
        if robot:
            tail = (
                f"{_number(r.get('chain_rms_px'), 3):>8}  {_number(r.get('consistency_mm'), 2):>8}"
            )
        else:
            tail = f"{_number(r.get('ambiguity'), 3):>9}"
        order = "-" if r.get("ordering_deg") is None else str(r["ordering_deg"])
        ippe = "-" if r.get("ippe_solution") is None else str(r["ippe_solution"])
        status = "ok" if r["pose"] else r.get("reason", "")
        print(
            f"  {r['name']:<{width}}  {r['corners']:>7}  {order:>5}  {ippe:>4}  "
            f"{_number(r.get('pnp_rms_px'), 3):>6}  {tail}  {status}"
        )
    missing = [r["name"] for r in rows if not r["pose"]]
    if missing and args.output:
        hint = (
            " (--robot-out has the matching robot poses)"
            if args.robot_out
            else (
                "; drop the same lines from the robot file before pairing by order, or pass "
                "--robot FILE --robot-out FILE"
            )
        )
        print(f"  {len(missing)} images without a pose are not in {args.output}{hint}")
    for path in written:
        print(f"  wrote {path}")
