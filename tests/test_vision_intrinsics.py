"""Intrinsics: files (round trips, ROS camera_info, errors) and calibration (synthetic, real)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from handeye.errors import InputError
from handeye.geometry import matrix_from_rotvec, transform_from
from handeye.vision.boards import parse_board
from handeye.vision.detection import Detection, detect_board
from handeye.vision.intrinsics import (
    Intrinsics,
    calibrate_intrinsics,
    compare_models,
    read_intrinsics,
    write_intrinsics,
)

cv2 = pytest.importorskip("cv2")

KUKA_SPEC = "chessboard:17x24:0.015"

K_TRUE = np.array([[600.0, 0.0, 640.0], [0.0, 601.5, 400.0], [0.0, 0.0, 1.0]])
SIZE = (1280, 800)
PLUMB_BOB = [-0.3, 0.1, 0.001, -0.001, -0.02]
RATIONAL = [0.8, 0.3, 0.001, -0.001, 0.01, 1.1, 0.5, 0.05]


def example(model: str = "plumb_bob", rms: float | None = 0.123) -> Intrinsics:
    dist = {"plumb_bob": [0.1, -0.25, 1e-3, -2e-4, 0.05], "rational": [0.1 / 3, *RATIONAL[1:]]}
    K = np.array([[1056.388133, 0.25, 958.6835349], [0.0, 1056.5251787, 586.93438], [0, 0, 1]])
    return Intrinsics(K, np.array(dist[model]), (1920, 1200), model, rms)


def synthetic_views(
    dist: list[float], n: int = 16, noise_px: float = 0.1, seed: int = 1
) -> list[Detection]:
    """Detections of a 9x6 board at random poses spread over the image: the projections by
    ``K_TRUE`` and ``dist`` plus Gaussian noise of ``noise_px`` per coordinate."""
    rng = np.random.default_rng(seed)
    board = parse_board("chessboard:9x6:0.03")
    obj = board.object_points
    dets: list[Detection] = []
    while len(dets) < n:
        R = matrix_from_rotvec(rng.normal(0.0, 0.35, 3))
        pixel = rng.uniform([100, 100], [SIZE[0] - 100, SIZE[1] - 100])
        ray = np.linalg.solve(K_TRUE, [*pixel, 1.0])
        T = transform_from(R, ray / ray[2] * rng.uniform(0.35, 0.6) - R @ obj.mean(axis=0))
        uv, _ = cv2.projectPoints(obj, cv2.Rodrigues(R)[0], T[:3, 3], K_TRUE, np.array(dist))
        uv = uv.reshape(-1, 2)
        inside = (uv >= 0).all() and (uv[:, 0] < SIZE[0]).all() and (uv[:, 1] < SIZE[1]).all()
        if not inside or R[2, 2] < 0.3:
            continue
        uv = uv + rng.normal(0.0, noise_px, uv.shape)
        dets.append(Detection(f"v{len(dets)}.png", board.spec, True, uv, board.ids, SIZE))
    return dets


# --- files ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "fmt"),
    [
        ("cam.json", None),
        ("cam.yaml", None),
        ("cam.yml", "opencv"),
        ("cam.xml", None),
        ("cam.yaml", "ros"),
    ],
)
@pytest.mark.parametrize("model", ["plumb_bob", "rational"])
def test_round_trip(tmp_path: Path, name: str, fmt: str | None, model: str) -> None:
    intr = example(model, rms=None if fmt == "ros" else 0.123)
    path = write_intrinsics(intr, tmp_path / name, format=fmt)
    back = read_intrinsics(path)
    np.testing.assert_array_equal(back.K, intr.K)
    np.testing.assert_array_equal(back.dist, intr.dist)
    assert back.image_size == intr.image_size
    assert back.model == intr.model
    assert back.rms == intr.rms
    assert list(tmp_path.iterdir()) == [path]  # written atomically: no temporary left over


def test_json_is_the_contract(tmp_path: Path) -> None:
    path = write_intrinsics(example(), tmp_path / "cam.json")
    data = json.loads(path.read_text())
    assert set(data) == {"K", "dist", "image_size", "model", "rms"}
    assert data["image_size"] == [1920, 1200] and len(data["K"]) == 3
    # a calibration result with an "intrinsics" object reads too
    (tmp_path / "result.json").write_text(json.dumps({"X": {}, "intrinsics": data}))
    assert read_intrinsics(tmp_path / "result.json").image_size == (1920, 1200)


ROS_CAMERA_INFO = """\
image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [500.5, 0, 320.25, 0, 501.0, 240.75, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.1, -0.2, 0.001, 0.002, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [500.5, 0, 320.25, 0, 0, 501.0, 240.75, 0, 0, 0, 1, 0]
"""


def test_read_ros_camera_info(tmp_path: Path) -> None:
    (tmp_path / "cam.yaml").write_text(ROS_CAMERA_INFO)
    intr = read_intrinsics(tmp_path / "cam.yaml")
    assert (intr.fx, intr.fy, intr.cx, intr.cy) == (500.5, 501.0, 320.25, 240.75)
    assert intr.dist.tolist() == [0.1, -0.2, 0.001, 0.002, 0.0]
    assert intr.image_size == (640, 480) and intr.model == "plumb_bob"


def test_read_dumped_camera_info_message(tmp_path: Path) -> None:
    text = (
        "height: 480\nwidth: 640\ndistortion_model: rational_polynomial\n"
        "D: [0.1, -0.2, 0.001, 0.002, 0.0, 0.01, 0.02, 0.03]\n"
        "K: [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0]\n"
    )
    (tmp_path / "info.yaml").write_text(text)
    intr = read_intrinsics(tmp_path / "info.yaml")
    assert intr.model == "rational" and len(intr.dist) == 8 and intr.image_size == (640, 480)


def test_read_opencv_with_four_coefficients(tmp_path: Path) -> None:
    fs = cv2.FileStorage(str(tmp_path / "cam.yaml"), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("K", np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]))
    fs.write("D", np.array([[0.1, -0.2, 0.001, 0.002]]))
    fs.release()
    intr = read_intrinsics(tmp_path / "cam.yaml")
    assert intr.model == "plumb_bob" and intr.dist.tolist() == [0.1, -0.2, 0.001, 0.002, 0.0]


EYE = "[[1, 0, 0], [0, 1, 0], [0, 0, 1]]"


def as_json(K: str = EYE, dist: str = "[0, 0, 0, 0, 0]", size: str | None = "[4, 3]") -> str:
    fields = [f'"K": {K}', f'"dist": {dist}'] + ([f'"image_size": {size}'] if size else [])
    return "{" + ", ".join(fields) + "}"


def as_yaml(*lines: str) -> str:
    return "\n".join(lines) + "\n"


SIZE_YAML = ("image_width: 4", "image_height: 3")
K_YAML = "K: [1, 0, 0, 0, 1, 0, 0, 0, 1]"
K_8_NUMBERS = ("K:", "  rows: 3", "  cols: 3", "  data: [1, 0, 0, 0, 1, 0, 0, 1]")


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        ("a.json", as_json(size=None), "a.json: field 'image_size' missing"),
        (
            "a.json",
            as_json(K="[[1, 0], [0, 1]]"),
            r"a.json: field 'K' must be 3x3, got shape \(2, 2\)",
        ),
        (
            "a.json",
            as_json(K="[[1, 0, 0], [0, 1, 0], [0, 0, 2]]"),
            "a.json: field 'K' is not a camera matrix",
        ),
        (
            "a.json",
            as_json(dist="[0, 0, 0, 0, 0, 0]"),
            "a.json: field 'dist' has 6 coefficients; expected 4, 5, 8, 12 or 14",
        ),
        (
            "a.json",
            as_json(size="[4.5, 3]"),
            "a.json: field 'image_size' must be two positive integers",
        ),
        (
            "a.json",
            as_json(dist='["x", 0, 0, 0, 0]'),
            "a.json: field 'dist' is not a list of numbers",
        ),
        ("a.json", "[1, 2", "a.json: not readable as JSON"),
        (
            "a.yaml",
            as_yaml(*SIZE_YAML, "D: [0, 0, 0, 0]"),
            r"a.yaml: field 'camera_matrix' missing \(or K\)",
        ),
        (
            "a.yaml",
            as_yaml(*SIZE_YAML, K_YAML),
            r"a.yaml: field 'distortion_coefficients' missing \(or D\)",
        ),
        (
            "a.yaml",
            as_yaml(K_YAML, "D: [0, 0, 0, 0]"),
            "a.yaml: field 'image_width' or 'image_height' missing",
        ),
        (
            "a.yaml",
            as_yaml(*SIZE_YAML, *K_8_NUMBERS, "D: [0, 0, 0, 0]"),
            "a.yaml: field 'K' says 3x3 but has 8 numbers",
        ),
        (
            "a.yaml",
            as_yaml(*SIZE_YAML, K_YAML, "D: [0, 0, 0, 0, 0]", "distortion_model: equidistant"),
            "a.yaml: field 'dist' of model 'equidistant' needs 4 coefficients, got 5",
        ),
        (
            "a.yaml",
            as_yaml(*SIZE_YAML, K_YAML, "D: [0, 0, 0, 0]", "distortion_model: wobbly"),
            "a.yaml: field 'distortion_model' 'wobbly' unknown",
        ),
        ("a.yaml", as_yaml("a: [1, 2", "b: }}}"), "a.yaml: not readable as YAML/XML"),
        (
            "a.txt",
            "K: 1",
            r"a.txt: unknown intrinsics format \(expected .json, .yaml, .yml or .xml\)",
        ),
    ],
)
def test_read_errors_name_file_and_field(
    tmp_path: Path, name: str, text: str, message: str
) -> None:
    (tmp_path / name).write_text(text)
    with pytest.raises(InputError, match=message):
        read_intrinsics(tmp_path / name)


def test_read_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such intrinsics file"):
        read_intrinsics(tmp_path / "nope.yaml")


def test_write_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="cannot write intrinsics"):
        write_intrinsics(example(), tmp_path / "cam.txt")
    thin = Intrinsics(np.eye(3), np.zeros(12), (4, 3), "thin_prism")
    with pytest.raises(InputError, match="ROS camera_info has no 'thin_prism' model"):
        write_intrinsics(thin, tmp_path / "cam.yaml", format="ros")
    assert list(tmp_path.iterdir()) == []


def test_intrinsics_validates_at_the_door() -> None:
    with pytest.raises(
        InputError, match="field 'dist' of model 'rational' needs 8 coefficients, got 5"
    ):
        Intrinsics(np.eye(3), np.zeros(5), (4, 3), "rational")
    with pytest.raises(InputError, match="unknown distortion model 'fisheye'"):
        Intrinsics(np.eye(3), np.zeros(4), (4, 3), "fisheye")


# --- calibration ---------------------------------------------------------------------------------


def test_calibrate_recovers_synthetic_camera() -> None:
    dets = synthetic_views(PLUMB_BOB)
    intr = calibrate_intrinsics(dets, "chessboard:9x6:0.03", model="plumb_bob")
    std = intr.std_by_name()
    for name, value, truth in [
        ("fx", intr.fx, 600.0),
        ("fy", intr.fy, 601.5),
        ("cx", intr.cx, 640.0),
        ("cy", intr.cy, 400.0),
    ]:
        assert abs(value - truth) < 4 * std[name] + 1e-9, (name, value, std[name])
        assert std[name] < 1.0
    np.testing.assert_allclose(intr.dist, PLUMB_BOB, atol=0.01)
    # per-corner RMS of 2-D noise of 0.1 px per coordinate: 0.1 * sqrt(2)
    assert intr.rms == pytest.approx(0.1 * np.sqrt(2), rel=0.05)
    assert intr.per_image_rms is not None and intr.per_image_rms.shape == (16,)


@pytest.mark.parametrize(("dist", "model"), [(PLUMB_BOB, "plumb_bob"), (RATIONAL, "rational")])
def test_auto_model_follows_the_held_out_error(dist: list[float], model: str) -> None:
    dets = synthetic_views(dist)
    held_out = compare_models(dets, "chessboard:9x6:0.03")
    assert set(held_out) == {"plumb_bob", "rational", "equidistant"}
    assert held_out["equidistant"] > held_out[model]  # a normal lens keeps the pinhole
    intr = calibrate_intrinsics(dets, "chessboard:9x6:0.03", model="auto")
    assert intr.model == model, held_out
    assert len(intr.dist) == {"plumb_bob": 5, "rational": 8}[model]


def test_calibrate_input_errors() -> None:
    dets = synthetic_views(PLUMB_BOB, n=4)
    with pytest.raises(
        InputError, match=r"needs at least 3 views of the board, got 2 \(of 4 images\)"
    ):
        lost = [Detection(d.path, d.board, False, reason="board not found") for d in dets[:2]]
        calibrate_intrinsics(lost + dets[2:], "chessboard:9x6:0.03")
    other = Detection(
        "big.png", dets[0].board, True, dets[0].image_points, dets[0].ids, (1920, 1080)
    )
    with pytest.raises(InputError, match=r"big.png: image size \(1920, 1080\) differs"):
        calibrate_intrinsics([*dets, other], "chessboard:9x6:0.03")
    with pytest.raises(
        InputError, match=r"detected with board chessboard:9x6:0\.03, not chessboard:9x6:0\.02"
    ):
        calibrate_intrinsics(dets, "chessboard:9x6:0.02")
    with pytest.raises(InputError, match="has no corner counts; pass the resolved board"):
        calibrate_intrinsics(dets, "chessboard:auto:0.03")
    with pytest.raises(
        InputError, match="model must be 'auto', 'plumb_bob', 'rational' or 'equidistant'"
    ):
        calibrate_intrinsics(dets, "chessboard:9x6:0.03", model="tilted")


# --- real data: kuka_2 --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def kuka_intrinsics(kuka_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Intrinsics:
    cache = tmp_path_factory.getbasetemp() / "kuka-detections"
    dets = detect_board(kuka_dir, KUKA_SPEC, cache_dir=cache)
    return calibrate_intrinsics(dets, KUKA_SPEC)


def test_kuka_calibration(kuka_intrinsics: Intrinsics) -> None:
    """Measured: RMS 0.082 px, fx 1056.39, fy 1056.53, cx 958.68, cy 586.93 (plumb_bob; the
    rational model's held-out RMS is not 1% better). The bound 0.15 px is about twice the
    measured RMS: what sub-pixel corners of a sharp, well-lit board give; a wrong corner
    ordering or a bad detection in one view raises it far above."""
    intr = kuka_intrinsics
    assert intr.model == "plumb_bob"
    assert intr.rms is not None and intr.rms < 0.15
    assert intr.per_image_rms is not None and np.nanmax(intr.per_image_rms) < 0.2
    assert intr.fx == pytest.approx(1056.4, abs=2.0)
    assert intr.fy == pytest.approx(1056.5, abs=2.0)
    assert intr.cx == pytest.approx(958.7, abs=3.0)
    assert intr.cy == pytest.approx(586.9, abs=3.0)
    assert intr.image_size == (1920, 1200)
