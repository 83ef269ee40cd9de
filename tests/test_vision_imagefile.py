"""Images at the door: the size from the header before decoding, caps on pixels and bytes, and
a decompression bomb and a huge sparse file refused under a memory limit (issue 10, item 2)."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from handeye.errors import InputError
from handeye.vision.imagefile import (
    MAX_IMAGE_BYTES,
    MAX_IMAGE_PIXELS,
    ImageLimits,
    header_size,
    read_gray,
)

cv2 = pytest.importorskip("cv2")

BOMB_SIDE = 20000


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def write_png_bomb(path: Path, side: int = BOMB_SIDE) -> Path:
    """A valid grey PNG of side x side black pixels, compressed row by row (a few hundred kB)."""
    z = zlib.compressobj(9)
    row = b"\x00" * (side + 1)  # filter byte 0, then the pixels
    parts = [z.compress(row * 100) for _ in range(side // 100)]
    data = b"".join(parts) + z.flush()
    header = struct.pack(">IIBBBBB", side, side, 8, 0, 0, 0, 0)
    png = b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header) + _chunk(b"IDAT", data)
    path.write_bytes(png + _chunk(b"IEND", b""))
    return path


@pytest.mark.parametrize(
    ("suffix", "params"),
    [
        (".png", []),
        (".jpg", []),
        (".jpg", [cv2.IMWRITE_JPEG_PROGRESSIVE, 1]),
        (".bmp", []),
        (".tif", []),
        (".pgm", []),
        (".ppm", []),
        (".webp", [cv2.IMWRITE_WEBP_QUALITY, 80]),
        (".webp", [cv2.IMWRITE_WEBP_QUALITY, 101]),  # lossless
    ],
)
def test_header_size_of_every_format(tmp_path: Path, suffix: str, params: list[int]) -> None:
    image = np.random.default_rng(0).integers(0, 255, (37, 53, 3), dtype=np.uint8)
    if suffix == ".pgm":
        image = image[..., 0]
    path = tmp_path / f"a{suffix}"
    assert cv2.imwrite(str(path), image, params)
    with open(path, "rb") as f:
        assert header_size(f) == (53, 37)
    gray, reason = read_gray(path)
    assert reason == "" and gray is not None and gray.shape == (37, 53)


def test_tiff_big_endian_and_bmp_top_down(tmp_path: Path) -> None:
    ifd = struct.pack(">H", 2) + struct.pack(">HHII", 256, 4, 1, 70000)
    ifd += struct.pack(">HHIHH", 257, 3, 1, 3000, 0)
    tiff = tmp_path / "b.tif"
    tiff.write_bytes(b"MM\x00*" + struct.pack(">I", 8) + ifd + struct.pack(">I", 0))
    with open(tiff, "rb") as f:
        assert header_size(f) == (70000, 3000)
    bmp = tmp_path / "c.bmp"
    bmp.write_bytes(b"BM" + bytes(12) + struct.pack("<Iii", 40, 640, -480) + bytes(40))
    with open(bmp, "rb") as f:
        assert header_size(f) == (640, 480)


@pytest.mark.parametrize(
    "data",
    [b"", b"GIF89a" + bytes(100), b"\x89PNG\r\n\x1a\n" + bytes(8), b"\xff\xd8\xff\xd9", b"P5 x"],
)
def test_unknown_or_broken_header_is_not_decoded(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "x.png"
    path.write_bytes(data)
    gray, reason = read_gray(path)
    assert gray is None and reason.startswith("unreadable image: ")


def test_pixel_cap_from_the_header(tmp_path: Path) -> None:
    path = tmp_path / "a.png"
    cv2.imwrite(str(path), np.zeros((100, 200), np.uint8))
    gray, reason = read_gray(path, ImageLimits(max_pixels=19999))
    assert gray is None
    assert reason == "too large (200 x 100 pixels; the cap is 19999 pixels, --max-image-pixels)"
    assert read_gray(path, ImageLimits(max_pixels=20000))[0] is not None


def test_byte_cap_from_the_file_size(tmp_path: Path) -> None:
    path = tmp_path / "a.png"
    cv2.imwrite(str(path), np.zeros((100, 200), np.uint8))
    gray, reason = read_gray(path, ImageLimits(max_bytes=10))
    assert gray is None and reason.startswith("too large (0 MB; the cap is 0 MB")


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "10"])
def test_limits_must_be_positive_integers(bad: object) -> None:
    with pytest.raises(InputError, match="max_pixels must be a positive integer"):
        ImageLimits(max_pixels=bad)  # type: ignore[arg-type]


def test_defaults_are_documented() -> None:
    assert (MAX_IMAGE_PIXELS, MAX_IMAGE_BYTES) == (100_000_000, 500_000_000)
    text = (Path(__file__).parents[1] / "docs" / "formats.md").read_text(encoding="utf-8")
    assert "100 000 000" in text and "500 000 000" in text


def test_bomb_is_small_and_valid(tmp_path: Path) -> None:
    path = write_png_bomb(tmp_path / "bomb.png")
    assert path.stat().st_size < 1_000_000
    with open(path, "rb") as f:
        assert header_size(f) == (BOMB_SIDE, BOMB_SIDE)


MEMORY_LIMIT = 1_500_000_000

CHILD = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, ({limit}, {limit}))
from handeye.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _limited(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    code = CHILD.format(limit=MEMORY_LIMIT)
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture(scope="module")
def hostile_images(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with a 20000 x 20000 PNG bomb and a sparse 6 GB file named .png."""
    folder = tmp_path_factory.mktemp("hostile")
    write_png_bomb(folder / "im_01.png")
    with open(folder / "im_02.png", "wb") as f:
        f.truncate(6 * 10**9)
    return folder


def test_detect_under_a_memory_limit_reports_both_too_large(
    hostile_images: Path, tmp_path: Path
) -> None:
    out = _limited(
        ["detect", "--images", str(hostile_images), "--board", "chessboard:9x6:0.025"], tmp_path
    )
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr and "cv2.error" not in out.stderr
    assert "20000 x 20000 pixels; the cap is 100000000 pixels" in out.stderr
    assert "(6000 MB; the cap is 500 MB" in out.stderr
    assert "board chessboard:9x6:0.025 not found in any of the 2 images" in out.stderr


def test_raised_caps_are_used_and_named(hostile_images: Path, tmp_path: Path) -> None:
    """The byte cap raised over the sparse file's size: it is then read and is no image; the pixel
    cap raised does not stop the byte cap of the other."""
    out = _limited(
        [
            "detect",
            "--images",
            str(hostile_images),
            "--board",
            "chessboard:9x6:0.025",
            "--max-image-bytes",
            str(7 * 10**9),
            "--max-image-pixels",
            "1000",
        ],
        tmp_path,
    )
    assert out.returncode == 2, out.stderr
    assert "the cap is 1000 pixels" in out.stderr
    assert "unreadable image: not a decodable image file" in out.stderr


def test_too_large_is_not_cached(tmp_path: Path) -> None:
    """A larger cap takes effect on the next run: an image over the cap is not cached."""
    from handeye.vision.detection import detect_board

    path = tmp_path / "a.png"
    cv2.imwrite(str(path), np.zeros((100, 200), np.uint8))
    small = ImageLimits(max_pixels=100)
    first = detect_board([path], "chessboard:9x6:0.02", cache_dir=tmp_path, image_limits=small)
    assert first[0].reason.startswith("too large (200 x 100 pixels")
    second = detect_board([path], "chessboard:9x6:0.02", cache_dir=tmp_path)
    assert second[0].reason == "board not found"
