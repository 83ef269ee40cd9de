"""``handeye convert``: pose files from one format (or unit, or quaternion order) to another."""

from __future__ import annotations

import argparse
from typing import Any

from handeye.io.formats import FORMATS

EXAMPLES = """\
examples:
  handeye convert robot.tum robot.csv
  handeye convert poses.txt poses.json --from mat4 --units mm       # mm in, metres out
  handeye convert gripper_in_base.csv base_in_gripper.csv --invert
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
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from handeye import io
    from handeye.geometry import transform_inverse

    poses = io.read_poses(
        args.input, args.source_format, units=args.units, quaternion_order=args.quaternion_order
    )
    T = transform_inverse(poses.poses) if args.invert else poses.poses
    io.write_poses(
        args.output,
        T,
        stamps=poses.stamps,
        format=args.target_format,
        units=args.out_units,
        quaternion_order=args.out_quaternion_order,
    )
    for note in poses.warnings:
        print(f"note: {note}")
    print(f"handeye convert: {len(poses)} poses {args.input} -> {args.output}")
    return 0
