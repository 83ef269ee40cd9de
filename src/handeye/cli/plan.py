"""``handeye plan``: the next robot poses to record (:func:`handeye.planning.plan`)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from handeye.cli.common import (
    ARM_NAMES,
    add_input_arguments,
    check_outputs,
    positive_int,
    read_inputs,
)
from handeye.errors import InputError
from handeye.io.joints import JOINT_UNITS
from handeye.motions import SETUPS
from handeye.planning import CRITERIA, PLAN_EDGES, PLAN_EXCHANGE

EXAMPLES = """\
examples:
  handeye plan --robot robot.csv --camera camera.csv --poses 10 -o next_poses.csv
  handeye plan --robot robot.csv --camera camera.csv --poses 5 --target-sigma 0.05,0.5 -o next.csv
  handeye plan --setup eye-in-hand --fixed-at 0.6,0.1,0.0 --poses 12 -o first_poses.csv
  handeye plan --robot r.csv --camera c.csv --poses 8 --workspace 0.2,-0.4,0.1,0.8,0.4,0.7 \\
               --max-rotation 60 --criterion worst -o next.tum
  handeye plan --robot r.csv --camera c.csv --urdf ur5e.urdf --tip tool0 -o next.csv
  handeye plan --robot r.csv --camera c.csv --joints j.csv --arm ur5e -o next.csv \
               --joints-out next_joints.csv

With --urdf (the optional extra 'urdf') or --arm, only poses the arm's inverse kinematics
reaches within its joint limits are proposed: the chain from --base (default the URDF's root
link) to --tip, the robot poses being those of --tip in --base; --joints-out writes their
joint angles. With --joints (the recorded poses' joint readings), the plan is on the robot's
link model: the recorded poses are calibrated with the joints, and the information is that of
X, Y and the chain's inner link errors, the link errors marginalised.

Without --robot/--camera: a first plan from the nominal geometry (eye-in-hand: the camera on the
flange looking along its z, the target on the table at --fixed-at; eye-to-hand: the target on
the flange, the camera at --fixed-at looking down).

exit codes: 0 success, 1 the recorded poses cannot be calibrated (degenerate motion), 2 bad
usage or bad input (or constraints no candidate satisfies)
"""


def _floats(count: int, name: str) -> Any:
    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name}: expected {count} numbers, got {text!r}"
            ) from None
        if len(values) != count or not all(np.isfinite(values)):
            raise argparse.ArgumentTypeError(
                f"{name}: expected {count} finite numbers separated by commas, got {text!r}"
            )
        return values

    return parse


def add_parser(commands: Any) -> None:
    p = commands.add_parser(
        "plan",
        help="propose the next robot poses that most reduce the uncertainty of X",
        description="Propose the next robot poses to record: a D-optimal (or worst-direction) "
        "design on the Fisher information of the model that auto fits, chosen greedily among "
        "views of the target within the constraints.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_input_arguments(p)
    p.add_argument("--setup", choices=SETUPS, default="eye-in-hand")
    p.add_argument("--poses", type=positive_int, default=10, help="poses to propose (10)")
    p.add_argument("-o", "--output", metavar="FILE", help="the proposed robot poses (any format)")
    p.add_argument(
        "--criterion",
        choices=CRITERIA,
        default=None,
        help="D-optimal on X and Y (D), on X alone (DX), A-optimal on X (AX: the trace of its "
        "covariance, rotations at the lever of the mean distance), or the worst direction of "
        "X (worst); default D, and AX on the link model (--joints)",
    )
    p.add_argument(
        "--exchange", action=argparse.BooleanOptionalAction, default=PLAN_EXCHANGE,
        help="Fedorov's exchange after the greedy choice (default "
        f"{'on' if PLAN_EXCHANGE else 'off'})",
    )  # fmt: skip
    p.add_argument(
        "--edges", type=float, default=PLAN_EDGES, metavar="FRACTION",
        help=f"fraction of candidates on the constraints' edges ({PLAN_EDGES:g})",
    )  # fmt: skip
    p.add_argument("--urdf", metavar="FILE", help="the arm's URDF: keep the poses it reaches")
    p.add_argument("--tip", metavar="LINK", help="with --urdf: the link of the robot poses")
    p.add_argument("--base", metavar="LINK", help="with --urdf: the base link (the root)")
    p.add_argument(
        "--arm", choices=ARM_NAMES,
        help="a published DH table instead of a URDF (handeye.sim.arms): keep the poses it reaches",
    )  # fmt: skip
    p.add_argument(
        "--joints", metavar="FILE",
        help="the recorded poses' joint readings (as calibrate reads them; needs --urdf or "
        "--arm): plan on the robot's link model",
    )  # fmt: skip
    p.add_argument(
        "--joint-units", choices=tuple(JOINT_UNITS), help="units of --joints (default rad)"
    )
    p.add_argument(
        "--joints-out", metavar="FILE",
        help="with --urdf or --arm: also write the proposed poses' joint angles (csv, radians)",
    )  # fmt: skip
    p.add_argument(
        "--distance", type=_floats(2, "--distance"), default=(0.3, 0.8), metavar="MIN,MAX",
        help="camera-target distance range, metres (0.3,0.8)",
    )  # fmt: skip
    p.add_argument(
        "--tilt", type=_floats(2, "--tilt"), default=(0.0, 40.0), metavar="MIN,MAX",
        help="angle of the line of sight from the target's normal, degrees (0,40)",
    )  # fmt: skip
    p.add_argument(
        "--workspace", type=_floats(6, "--workspace"), metavar="X0,Y0,Z0,X1,Y1,Z1",
        help="box of gripper positions in the base frame, metres (default: the recorded "
        "poses' box grown by 0.1 m; none for a first plan)",
    )  # fmt: skip
    p.add_argument(
        "--max-rotation", type=float, metavar="DEG",
        help="largest angle of a gripper orientation from the mean recorded one",
    )  # fmt: skip
    p.add_argument(
        "--target-sigma", type=_floats(2, "--target-sigma"), metavar="DEG,MM",
        help="also report how many poses bring the largest 1-sigma of X within it",
    )  # fmt: skip
    p.add_argument(
        "--fixed-at", type=_floats(3, "--fixed-at"), metavar="X,Y,Z",
        help="first plan: where the target (eye-in-hand) or the camera (eye-to-hand) is, in "
        "the base frame, metres",
    )  # fmt: skip
    p.add_argument("--candidates", type=positive_int, default=2000, help="views drawn (2000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the candidates (0)")
    p.add_argument("--json", action="store_true", help="print the plan as JSON on stdout")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from handeye import io
    from handeye.planning import ViewConstraints, nominal_geometry, plan

    arm = _arm(args)
    if args.output:
        io.pose_format(args.output)
    check_outputs(
        [("-o", args.output), ("--joints-out", args.joints_out)],
        [args.robot, args.camera, args.bag, args.joints, args.urdf],
    )
    box = args.workspace
    constraints = ViewConstraints(
        distance_m=args.distance,
        tilt_deg=args.tilt,
        workspace_min=None if box is None else box[:3],
        workspace_max=None if box is None else box[3:],
        max_rotation_deg=args.max_rotation,
    )
    common: dict[str, Any] = dict(
        n_poses=args.poses,
        criterion=args.criterion,
        exchange=args.exchange,
        edges=args.edges,
        inverse=None if arm is None else _inverse(arm, args.seed),
        constraints=constraints,
        target=args.target_sigma,
        candidates=args.candidates,
        rng=args.seed,
    )
    if args.robot or args.camera or args.bag:
        if args.fixed_at is not None:
            raise InputError("--fixed-at is for a first plan, without --robot/--camera")
        chain = None if args.joints is None else arm.chain()
        inputs = read_inputs(args, chain)
        result = plan(
            inputs.T_base_gripper,
            inputs.T_cam_target,
            setup=args.setup,
            kinematics=chain,
            joints=inputs.joints,
            **common,
        )
    else:
        X, Y = nominal_geometry(args.setup)
        if args.fixed_at is not None:
            Y = Y.copy()
            Y[:3, 3] = args.fixed_at
        result = plan(setup=args.setup, X=X, Y=Y, **common)
    if args.output:
        n = len(result.T_base_gripper)  # tum needs stamps: the order, 0, 1, ...
        stamps = np.arange(n, dtype=np.float64) if io.pose_format(args.output) == "tum" else None
        io.write_poses(args.output, result.T_base_gripper, stamps=stamps)
    if args.joints_out:
        assert arm is not None and result.joints is not None
        io.write_joints(args.joints_out, arm.chain().joint_names, result.joints)
    if args.json:
        out = result.to_dict()
        out["output"] = args.output
        sys.stdout.write(_json(out))
    else:
        print(result)
        for path in (args.output, args.joints_out):
            if path:
                print(f"  wrote {path}")
    return 0


def _arm(args: argparse.Namespace) -> Any:
    """The arm of ``--urdf FILE --tip LINK`` or ``--arm NAME`` (None without either), after the
    usage checks of the joint options."""
    if args.urdf and args.arm:
        raise InputError("give --urdf FILE --tip LINK or --arm NAME, not both")
    if args.urdf is None and (args.tip or args.base):
        raise InputError("--tip and --base go with --urdf FILE")
    if args.urdf is not None and not args.tip:
        raise InputError("--urdf needs --tip LINK: the link whose poses the robot reports")
    if args.joint_units and not args.joints:
        raise InputError("--joint-units applies to joint readings: give --joints FILE")
    if args.joints and not (args.urdf or args.arm):
        raise InputError(
            f"--joints {args.joints} needs the robot's kinematics: --urdf FILE --tip LINK or "
            "--arm NAME"
        )
    if args.joints and not (args.robot or args.camera):
        raise InputError("--joints are the recorded poses' readings: give --robot and --camera")
    if args.joints and args.bag:
        raise InputError("--joints: not with --bag; give --robot FILE --camera FILE")
    if args.joints_out and not (args.urdf or args.arm):
        raise InputError("--joints-out needs the arm's inverse kinematics: --urdf or --arm")
    if args.urdf:
        from handeye.sim.urdf import load_urdf

        return load_urdf(args.urdf, args.tip, args.base)
    if args.arm:
        from handeye.sim.arms import get_arm

        return get_arm(args.arm)
    return None


def _inverse(arm: Any, seed: int) -> Any:
    """The arm's inverse kinematics as :func:`handeye.plan`'s ``inverse`` (the joints and
    whether each pose is reached within the joint limits, :func:`handeye.sim.arms.inverse`),
    seeded as ``handeye.sim.urdf.reachable``."""
    from handeye.sim.arms import inverse

    gen = np.random.default_rng(seed)
    return lambda G: inverse(arm, G, rng=gen, restarts=4)


def _json(value: dict[str, Any]) -> str:
    import json

    return json.dumps(value, indent=2) + "\n"
