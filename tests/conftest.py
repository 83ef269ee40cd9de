"""Shared fixtures: the real data sets of ``../shared/data`` (skipped with a reason when absent)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

# One BLAS thread, set before numpy is first imported: the suite's matrices are small (6 to 50
# rows), where OpenBLAS's threads cost more than they give on 2 cores (the suite: 179 s against
# 196 s with its default of one thread per core). A value already set is kept.
if "numpy" not in sys.modules:
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

import pytest

REPO = Path(__file__).resolve().parents[1]


def shared_data_root() -> Path:
    """``$HANDEYE_SHARED_DATA``, else ``../shared/data`` beside the repository (or beside the
    folder of git worktrees that holds it)."""
    env = os.environ.get("HANDEYE_SHARED_DATA")
    if env:
        return Path(env)
    for parent in (REPO.parent, REPO.parent.parent):
        if (parent / "shared" / "data").is_dir():
            return parent / "shared" / "data"
    return REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def kuka_dir() -> Path:
    """The real eye-in-hand data set ``kuka_2`` (28 images, robot poses); skips when absent,
    fails instead when ``HANDEYE_REQUIRE_DATA`` is set (CI, where the data is present)."""
    path = shared_data_root() / "kuka_2"
    if not (path / "RobotPosesVec.txt").is_file():
        if os.environ.get("HANDEYE_REQUIRE_DATA"):
            pytest.fail(f"HANDEYE_REQUIRE_DATA is set but kuka_2 is not at {path}")
        pytest.skip(
            f"real data set kuka_2 not found at {path} (a user's clone has no ../shared; "
            "set HANDEYE_SHARED_DATA to its parent folder to run these tests)"
        )
    return path


KUKA_SPEC = "chessboard:17x24:0.015"


@pytest.fixture(scope="session")
def kuka_detections(kuka_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> list:
    """The board detections of the 28 kuka_2 images (cached in the session's base temp folder,
    shared with the other vision tests)."""
    from handeye.vision import detect_board

    cache = tmp_path_factory.getbasetemp() / "kuka-detections"
    return detect_board(kuka_dir, KUKA_SPEC, cache_dir=cache)


@pytest.fixture(scope="session")
def kuka_robot(kuka_dir: Path):
    """The kuka_2 robot poses ``T_base_gripper`` (28, 4, 4), as given."""
    from handeye import io

    return io.read_poses(kuka_dir / "RobotPosesVec.txt", "mat4").poses


@pytest.fixture(scope="session")
def kuka_calibration(kuka_robot, kuka_detections):
    """``calibrate_from_images`` on kuka_2 with its defaults (intrinsics from the images)."""
    from handeye.vision.pipeline import calibrate_from_images

    return calibrate_from_images(kuka_robot, kuka_detections, KUKA_SPEC)


#: A small camera for rendered test sets (fast to render, strong enough distortion to matter).
SMALL_CAMERA_K = [[520.0, 0.0, 321.0], [0.0, 520.0, 241.0], [0.0, 0.0, 1.0]]
SMALL_CAMERA_DIST = [-0.15, 0.05, 0.0, 0.0, 0.0]


@pytest.fixture(scope="session")
def small_camera():
    from handeye.vision import Intrinsics

    return Intrinsics(SMALL_CAMERA_K, SMALL_CAMERA_DIST, (640, 480))


@pytest.fixture(scope="session")
def render_small(tmp_path_factory: pytest.TempPathFactory, small_camera):
    """``render_small(board, setup)``: a rendered set of 8 views at 640x480 (seed 0, robot noise
    0.005 deg and 0.02 mm), rendered once per session."""
    pytest.importorskip("cv2")
    from handeye.sim import Noise
    from handeye.sim.images import render_image_set

    made: dict = {}

    def render(board: str, setup: str = "eye-in-hand"):
        if (board, setup) not in made:
            folder = tmp_path_factory.mktemp(f"rendered-{board.split(':')[0]}-{setup}")
            made[board, setup] = render_image_set(
                folder,
                8,
                board=board,
                setup=setup,
                intrinsics=small_camera,
                robot_noise=Noise(0.005, 0.02),
                rng=0,
            )
        return made[board, setup]

    return render


@pytest.fixture(scope="session")
def rendered_set(render_small):
    """A rendered eye-in-hand set: 8 views of an 8x5 chessboard (20 mm) at 640x480."""
    return render_small("chessboard:8x5:0.02", "eye-in-hand")
