"""``handeye check``: the convention doctor alone."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from handeye.cli.common import add_input_arguments, read_inputs
from handeye.motions import SETUPS

EXAMPLES = """\
examples:
  handeye check --robot robot.csv --camera camera.csv
  handeye check --robot robot.csv --camera camera.csv --setup eye-to-hand --json

exit codes: 0 no findings, 1 findings (each with its fix), 2 bad usage or bad input
"""


def add_parser(commands: Any) -> None:
    p = commands.add_parser(
        "check",
        help="check poses for convention mistakes (the convention doctor)",
        description="Detect inverted robot or camera poses, swapped files, mixed units and the "
        "wrong quaternion order, from the data alone.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_input_arguments(p)
    p.add_argument("--setup", choices=SETUPS, default="eye-in-hand")
    p.add_argument("--json", action="store_true", help="print the findings as JSON on stdout")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import handeye
    from handeye.diagnostics.doctor import fix_text
    from handeye.poses import check_pose_count
    from handeye.validation import check_same_length, repaired_transforms

    inputs = read_inputs(args)
    G, robot_repair = repaired_transforms(inputs.T_base_gripper, "robot poses")
    T, camera_repair = repaired_transforms(inputs.T_cam_target, "camera poses")
    check_same_length(G, T, "robot poses", "camera poses")
    check_pose_count(len(G))
    inputs.notes += [w for w in (robot_repair, camera_repair) if w]
    diagnosis = handeye.diagnose(
        G,
        T,
        setup=args.setup,
        robot_reordered=inputs.robot_reordered,
        camera_reordered=inputs.camera_reordered,
    )
    if args.json:
        out = {"inputs": inputs.description, "setup": args.setup, **diagnosis.to_dict()}
        sys.stdout.write(json.dumps(out, indent=2) + "\n")
    elif diagnosis.ok:
        print(
            f"handeye check: no convention problems found in {inputs.description.get('pairs')} "
            f"pose pairs ({args.setup})"
        )
    else:
        print(f"handeye check: {len(diagnosis.findings)} finding(s) ({args.setup}):")
        for f in diagnosis.findings:
            print(f"  [{f.code}] {f.message}")
            print(f"      fix: {fix_text(f, cli=True)}")
    if not args.json:
        for warning in diagnosis.warnings:
            print(f"  warning: {warning}")
    for note in inputs.notes:
        print(f"  note: {note}", file=sys.stderr)
    return 0 if diagnosis.ok else 1
