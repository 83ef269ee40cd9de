"""``handeye convert``: pose files from one format (or unit, or quaternion order) to another."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from handeye.cli.common import check_outputs
from handeye.errors import InputError
from handeye.io.formats import FORMATS

EXAMPLES = """\
examples:
  handeye convert robot.tum robot.csv
  handeye convert poses.txt poses.json --from mat4 --units mm       # mm in, metres out
  handeye convert gripper_in_base.csv base_in_gripper.csv --invert
  handeye convert robot.csv robot.tum --add-stamps 0,0.1                 # stamps 0, 0.1, 0.2 ... s
  handeye convert robot.tum robot.txt --drop-stamps                      # .txt is written as mat4
"""


def add_parser(commands: Any) -> None:
    p = commands.add_parser(
        "convert",
        help="convert a pose file to another format",
        description="Convert pose files between csv, tum, mat4, json and yaml.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("input", metavar="INPUT")
    p.add_argument("output", metavar="OUTPUT")
    p.add_argument("--from", dest="source_format", choices=FORMATS, help="format of INPUT")
    p.add_argument("--to", dest="target_format", choices=FORMATS, help="format of OUTPUT")
    p.add_argument("--units", choices=("m", "mm"), default="m", help="units of INPUT")
    p.add_argument("--out-units", choices=("m", "mm"), default="m", help="units of OUTPUT")
    p.add_argument("--quaternion-order", choices=("wxyz", "xyzw"), help="quaternion order of INPUT")
    p.add_argument("--out-quaternion-order", choices=("wxyz", "xyzw"), help="of OUTPUT")
    p.add_argument("--invert", action="store_true", help="write the inverse of every pose")
    stamps = p.add_mutually_exclusive_group()
    stamps.add_argument(
        "--add-stamps",
        metavar="START,STEP",
        help="give the poses stamps START + k STEP seconds (replacing any), e.g. 0,0.1",
    )
    stamps.add_argument("--drop-stamps", action="store_true", help="write the poses unstamped")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from handeye import io
    from handeye.geometry import transform_inverse

    io.pose_format(args.output, args.target_format)  # a name that says no format fails first
    check_outputs([("OUTPUT", args.output)], [args.input])
    poses = io.read_poses(
        args.input, args.source_format, units=args.units, quaternion_order=args.quaternion_order
    )
    T = transform_inverse(poses.poses) if args.invert else poses.poses
    stamps = poses.stamps
    if args.drop_stamps:
        stamps = None
    elif args.add_stamps:
        start, step = _start_step(args.add_stamps)
        stamps = start + step * np.arange(len(T), dtype=np.float64)
    io.write_poses(
        args.output,
        T,
        stamps=stamps,
        format=args.target_format,
        units=args.out_units,
        quaternion_order=args.out_quaternion_order,
    )
    for note in poses.warnings:
        print(f"note: {note}")
    print(f"handeye convert: {len(poses)} poses {args.input} -> {args.output}")
    return 0


def _start_step(text: str) -> tuple[float, float]:
    """``START,STEP`` of ``--add-stamps``: finite numbers, STEP > 0 (stamps must increase)."""
    try:
        start, step = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--add-stamps: expected START,STEP in seconds, got {text!r}") from None
    if not (np.isfinite(start) and np.isfinite(step) and step > 0):
        raise InputError(f"--add-stamps: START must be finite and STEP > 0, got {text!r}")
    return start, step
