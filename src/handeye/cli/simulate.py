"""``handeye simulate``: write a synthetic data set with known ground truth, in any pose format."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from handeye.cli.common import (
    ARM_NAMES,
    kinematics_from_args,
    noise_levels,
    nonnegative_int,
    positive_int,
    write_truth,
)
from handeye.cli.streams import add_stream_simulation_arguments, run_stream_simulation
from handeye.errors import InputError
from handeye.io.formats import DEFAULT_SUFFIX, FORMATS

EXAMPLES = """\
examples:
  handeye simulate -o sim/                      # sim/robot.csv, sim/camera.csv, sim/truth.json
  handeye simulate -o sim/ --poses 30 --format tum --setup eye-to-hand --outliers 0.1
  handeye simulate -o sim/ --noise 0.02,0.2,0.1,1.0 --units mm --seed 7
  handeye simulate -o streams/ --stream --format tum --robot-rate 500 --time-offset -0.08
  handeye simulate -o sim/ --arm panda --poses 20     # a Franka Panda with real-arm errors
                                                      # (and its joint readings: joints.csv)
  handeye simulate -o rig/ --cameras 2 --missing 0.1  # a stereo head: camera0.csv, camera1.csv
"""


def add_parser(commands: Any) -> None:
    p = commands.add_parser(
        "simulate",
        help="write a synthetic data set with known ground truth",
        description="Write robot and camera pose files of a simulated calibration, and the truth.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write into")
    p.add_argument("--poses", type=positive_int, default=20, help="number of poses (default 20)")
    p.add_argument("--setup", choices=("eye-in-hand", "eye-to-hand"), default="eye-in-hand")
    p.add_argument("--format", choices=FORMATS, default="csv", help="pose file format")
    p.add_argument(
        "--noise",
        metavar="RD,RMM,CD,CMM",
        default="0.02,0.2,0.1,1.0",
        help="noise 1-sigma per axis: robot deg, robot mm, camera deg, camera mm",
    )
    p.add_argument(
        "--outliers",
        type=float,
        default=0.0,
        metavar="FRACTION",
        help="fraction of camera poses replaced by gross errors",
    )
    p.add_argument(
        "--arm",
        choices=ARM_NAMES,
        help="take the poses with a simulated real arm (handeye.sim.arms: its kinematics, joint "
        "offsets 0.03 deg, links 0.5 mm, readings 0.01 deg); --noise then sets the camera only; "
        "also writes joints.csv, the joint readings (radians) of the robot poses",
    )
    p.add_argument("--units", choices=("m", "mm"), default="m", help="translation units to write")
    p.add_argument("--stamps", action="store_true", help="write stamps (always for tum)")
    p.add_argument("--seed", type=nonnegative_int, default=0)
    p.add_argument(
        "--cameras",
        type=positive_int,
        default=1,
        metavar="K",
        help="several cameras on the robot (handeye.sim.cameras): writes camera0 .. camera<K-1> "
        "and the camera-to-camera truth (default 1: camera.<ext>)",
    )
    p.add_argument(
        "--missing",
        type=float,
        default=0.0,
        metavar="FRACTION",
        help="with --cameras: share of views a camera did not see (left out of its file; the "
        "files are then stamped so that they pair by stamp)",
    )
    add_stream_simulation_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from handeye.sim import Noise, simulate

    levels = noise_levels(args.noise, zero=True)
    if args.stream:
        return run_stream_simulation(args, levels)
    if not 0.0 <= args.outliers < 1.0:
        raise InputError(f"--outliers: expected a fraction in [0, 1), got {args.outliers}")
    if args.arm is not None:
        return run_arm(args, levels)
    if args.cameras > 1 or args.missing:
        return run_cameras(args, levels)
    data = simulate(
        args.poses,
        setup=args.setup,
        noise=Noise(*levels),
        rng=args.seed,
        outlier_fraction=args.outliers,
    )
    robot, camera = write_pose_files(args, data.T_base_gripper, data.T_cam_target)
    folder = Path(args.output)
    truth = {
        "setup": data.setup,
        "X": data.X.tolist(),
        "Y": data.Y.tolist(),
        "outliers": np.flatnonzero(data.outliers).tolist(),
        "units": args.units,
        "seed": args.seed,
    }
    truth_file = write_truth(folder, truth, levels)
    print(f"handeye simulate: {args.poses} {args.setup} poses -> {robot}, {camera}, {truth_file}")
    return 0


def pose_stamps(args: argparse.Namespace) -> Any:
    """The stamps a simulation writes (one a second), or None when it writes none."""
    import numpy as np

    if not (args.stamps or args.format == "tum"):
        return None
    return np.arange(args.poses, dtype=np.float64) + 1700000000.0


def write_pose_files(
    args: argparse.Namespace, robot_poses: Any, camera_poses: Any
) -> tuple[Path, Path]:
    """``robot.<ext>`` and ``camera.<ext>`` in the output folder (created)."""
    from handeye import io

    folder = Path(args.output)
    folder.mkdir(parents=True, exist_ok=True)
    ext = DEFAULT_SUFFIX[args.format]
    stamps = pose_stamps(args)
    robot, camera = folder / f"robot{ext}", folder / f"camera{ext}"
    for path, poses in ((robot, robot_poses), (camera, camera_poses)):
        io.write_poses(path, poses, stamps=stamps, format=args.format, units=args.units)
    return robot, camera


def run_arm(args: argparse.Namespace, levels: list[float]) -> int:
    """``--arm``: the pose set of a simulated real arm; ``truth.json`` adds the arm, its drawn
    errors and the joints."""
    from handeye import io
    from handeye.sim.arms import simulate_arm

    if args.outliers:
        raise InputError("--outliers cannot be combined with --arm")
    data = simulate_arm(
        args.arm,
        args.poses,
        setup=args.setup,
        camera_rotation_deg=levels[2],
        camera_translation_mm=levels[3],
        rng=args.seed,
    )
    robot, camera = write_pose_files(args, data.T_base_gripper, data.T_cam_target)
    joints = Path(args.output) / "joints.csv"  # the readings behind the robot poses
    chain = kinematics_from_args(args)
    io.write_joints(joints, chain.joint_names, data.joint_readings, stamps=pose_stamps(args))
    truth = {**data.truth(), "units": args.units, "seed": args.seed}
    path = Path(args.output) / "truth.json"
    io.atomic_write(path, json.dumps(truth, indent=2) + "\n")
    print(
        f"handeye simulate: {args.poses} {args.setup} poses of a {args.arm} -> {robot}, "
        f"{camera}, {joints}, {path}"
    )
    return 0


def run_cameras(args: argparse.Namespace, levels: list[float]) -> int:
    """``--cameras K``: one robot file, a file per camera (the views a camera missed left out,
    stamped), and ``truth.json`` with X, Y and ``T_cam0_cam`` per camera."""
    import numpy as np

    from handeye import io
    from handeye.sim import Noise
    from handeye.sim.cameras import simulate_cameras

    if args.cameras < 2:
        raise InputError("--missing needs --cameras 2 or more")
    if args.outliers:
        raise InputError("--outliers cannot be combined with --cameras")
    if not 0.0 <= args.missing < 1.0:
        raise InputError(f"--missing: expected a fraction in [0, 1), got {args.missing}")
    data = simulate_cameras(
        args.poses,
        args.cameras,
        setup=args.setup,
        noise=Noise(*levels),
        rng=args.seed,
        missing=args.missing,
    )
    folder = Path(args.output)
    folder.mkdir(parents=True, exist_ok=True)
    ext = DEFAULT_SUFFIX[args.format]
    stamps = np.arange(args.poses, dtype=np.float64) + 1700000000.0
    stamped = args.stamps or args.format == "tum" or not data.seen.all()
    paths = [folder / f"robot{ext}"] + [folder / f"camera{c}{ext}" for c in range(args.cameras)]
    io.write_poses(
        paths[0], data.T_base_gripper, stamps=stamps if stamped else None,
        format=args.format, units=args.units,
    )  # fmt: skip
    for c in range(args.cameras):
        seen = data.seen[c]
        io.write_poses(
            paths[c + 1], data.T_cam_target[c][seen], stamps=stamps[seen] if stamped else None,
            format=args.format, units=args.units,
        )  # fmt: skip
    truth = {
        "setup": data.setup,
        "cameras": [
            {
                "name": f"camera{c}",
                "X": data.X[c].tolist(),
                "Y": data.Y[c].tolist(),
                "T_cam0_cam": data.T_cam0_cam[c].tolist(),
                "missing": np.flatnonzero(~data.seen[c]).tolist(),
            }
            for c in range(args.cameras)
        ],
        "units": args.units,
        "seed": args.seed,
    }
    truth_file = write_truth(folder, truth, levels)
    print(
        f"handeye simulate: {args.poses} {args.setup} poses, {args.cameras} cameras -> "
        f"{', '.join(map(str, paths))}, {truth_file}"
    )
    return 0
