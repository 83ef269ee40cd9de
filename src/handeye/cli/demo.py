"""``handeye demo``: the main job on the bundled sample data set, in seconds, with no network."""

from __future__ import annotations

import argparse
import json
import time
from importlib import resources
from pathlib import Path
from typing import Any

EXAMPLES = """\
examples:
  handeye demo                       # writes handeye-demo/result.json and handeye-demo/report.html
  handeye demo --output-dir /tmp/he
"""


def add_parser(commands: Any) -> None:
    p = commands.add_parser(
        "demo",
        help="calibrate the bundled sample and write a result and a report",
        description="Run the whole job on the bundled sample data set: read the robot and camera "
        "files, check conventions, calibrate (robust maximum likelihood), write the result JSON "
        "and the HTML report, and print a summary.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--output-dir",
        default="handeye-demo",
        metavar="DIR",
        help="where to write result.json and report.html (default ./handeye-demo)",
    )
    p.set_defaults(run=run)


def sample_files() -> tuple[Path, Path, dict[str, Any]]:
    """The bundled sample: robot file, camera file and the truth it was simulated from."""
    root = resources.files("handeye") / "data"
    truth = json.loads((root / "sample_truth.json").read_text())
    return Path(str(root / "sample_robot.csv")), Path(str(root / "sample_camera.csv")), truth


def run(args: argparse.Namespace) -> int:
    import numpy as np

    import handeye
    from handeye import io
    from handeye.geometry import rotation_distance, translation_distance
    from handeye.report import write_report

    start = time.perf_counter()
    robot_file, camera_file, truth = sample_files()
    robot, camera = io.read_poses(robot_file), io.read_poses(camera_file)
    matched = io.match_poses(robot, camera)
    calibration = handeye.calibrate(matched.T_base_gripper, matched.T_cam_target)
    folder = Path(args.output_dir)
    folder.mkdir(parents=True, exist_ok=True)
    result = calibration.to_dict()
    result["inputs"] = {"robot": robot_file.name, "camera": camera_file.name, "pairs": len(matched)}
    io.write_result(folder / "result.json", result)
    write_report(folder / "report.html", calibration, title="handeye demo: the bundled sample")
    X_true = np.asarray(truth["X"])
    print(
        f"handeye demo: {len(matched)} poses of a simulated {truth['setup']} calibration "
        f"({truth['description']})"
    )
    print(calibration)
    err_deg = float(np.degrees(rotation_distance(calibration.X, X_true)))
    err_mm = 1e3 * float(translation_distance(calibration.X, X_true))
    screening = calibration.screening
    outliers = list(screening.outliers) if screening is not None else []
    print(f"  outliers found: {outliers} (planted: {truth['outliers']})")
    print(f"  error of X against the truth: {err_deg:.3f} deg, {err_mm:.2f} mm")
    print(
        f"  wrote {folder / 'result.json'} and {folder / 'report.html'} "
        f"in {time.perf_counter() - start:.2f} s"
    )
    return 0
