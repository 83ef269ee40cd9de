"""``handeye simulate``: write a synthetic data set with known ground truth, in any pose format."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from handeye.cli.common import noise_levels, nonnegative_int, positive_int
from handeye.cli.streams import add_stream_simulation_arguments, run_stream_simulation
from handeye.errors import InputError
from handeye.io.formats import DEFAULT_SUFFIX, FORMATS

EXAMPLES = """\
examples:
  handeye simulate -o sim/                      # sim/robot.csv, sim/camera.csv, sim/truth.json
  handeye simulate -o sim/ --poses 30 --format tum --setup eye-to-hand --outliers 0.1
  handeye simulate -o sim/ --noise 0.02,0.2,0.1,1.0 --units mm --seed 7
  handeye simulate -o streams/ --stream --format tum --robot-rate 500 --time-offset -0.08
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
    p.add_argument("--units", choices=("m", "mm"), default="m", help="translation units to write")
    p.add_argument("--stamps", action="store_true", help="write stamps (always for tum)")
    p.add_argument("--seed", type=nonnegative_int, default=0)
    add_stream_simulation_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from handeye import io
    from handeye.sim import Noise, simulate

    levels = noise_levels(args.noise, zero=True)
    if args.stream:
        return run_stream_simulation(args, levels)
    if not 0.0 <= args.outliers < 1.0:
        raise InputError(f"--outliers: expected a fraction in [0, 1), got {args.outliers}")
    data = simulate(
        args.poses,
        setup=args.setup,
        noise=Noise(*levels),
        rng=args.seed,
        outlier_fraction=args.outliers,
    )
    folder = Path(args.output)
    folder.mkdir(parents=True, exist_ok=True)
    ext = DEFAULT_SUFFIX[args.format]
    stamps = np.arange(args.poses, dtype=np.float64) + 1700000000.0
    use_stamps = args.stamps or args.format == "tum"
    robot, camera = folder / f"robot{ext}", folder / f"camera{ext}"
    for path, poses in ((robot, data.T_base_gripper), (camera, data.T_cam_target)):
        io.write_poses(
            path, poses, stamps=stamps if use_stamps else None, format=args.format, units=args.units
        )
    truth = {
        "setup": data.setup,
        "X": data.X.tolist(),
        "Y": data.Y.tolist(),
        "noise": {
            "robot_rotation_deg": levels[0],
            "robot_translation_mm": levels[1],
            "camera_rotation_deg": levels[2],
            "camera_translation_mm": levels[3],
        },
        "outliers": np.flatnonzero(data.outliers).tolist(),
        "units": args.units,
        "seed": args.seed,
    }
    io.atomic_write(folder / "truth.json", json.dumps(truth, indent=2) + "\n")
    print(
        f"handeye simulate: {args.poses} {args.setup} poses -> {robot}, {camera}, "
        f"{folder / 'truth.json'}"
    )
    return 0
