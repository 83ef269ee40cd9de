"""Image files read within limits: the size from the header bytes before any decoding.

A small file can decode to a huge image (a 389 kB PNG of 20000 x 20000 pixels decodes to 400 MB
of grey and several GB inside the detectors) and a large file is read whole before decoding (a
sparse 6 GB file named ``.png``). So every image is checked at the door, in this order, and
nothing large is allocated for one that fails:

1. the file size (``os.stat``) against ``max_bytes``;
2. the width and height from the header bytes, parsed here (a few hundred bytes read, by seeks
   for a JPEG's segments): PNG (IHDR), JPEG (the SOF segment), BMP, TIFF (the first IFD, which is
   the page OpenCV decodes), PNM (P1-P6) and WebP (VP8, VP8L, VP8X); a file whose header is none
   of these, or gives no size, is not handed to a decoder;
3. ``width * height`` against ``max_pixels``.

Only then is the file read and decoded (8-bit grey). Defaults: :data:`MAX_IMAGE_PIXELS` (100
megapixels, 10000 x 10000; the largest machine-vision sensors are about 150 megapixels, give a
larger cap for them) and :data:`MAX_IMAGE_BYTES` (500 MB). A decoded grey image within the caps
takes at most 100 MB.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.vision.boards import require_opencv

__all__ = [
    "MAX_IMAGE_BYTES",
    "MAX_IMAGE_PIXELS",
    "TOO_LARGE",
    "ImageLimits",
    "header_size",
    "read_gray",
]

#: Default cap on an image's pixel count (width x height).
MAX_IMAGE_PIXELS = 100_000_000
#: Default cap on an image file's size in bytes.
MAX_IMAGE_BYTES = 500_000_000
#: How the reason of an image over a cap begins.
TOO_LARGE = "too large"
#: The reason for a file that is no image (no known header with a size, or not decodable).
UNDECODABLE = "unreadable image: not a decodable image file"
#: JPEG start-of-frame markers (C4 DHT, C8 JPG and CC DAC are not frames).
_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
#: Segments walked in a JPEG before its frame header must have been seen.
_JPEG_SEGMENTS = 4096


@dataclass(frozen=True)
class ImageLimits:
    """The caps an image must meet to be decoded (see the module docstring).

    Attributes
    ----------
    max_pixels:
        Largest ``width * height``.
    max_bytes:
        Largest file size, bytes.
    """

    max_pixels: int = MAX_IMAGE_PIXELS
    max_bytes: int = MAX_IMAGE_BYTES

    def __post_init__(self) -> None:
        for name in ("max_pixels", "max_bytes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InputError(f"image limits: {name} must be a positive integer, got {value!r}")


def read_gray(
    path: str | os.PathLike[str], limits: ImageLimits | None = None
) -> tuple[NDArray[np.uint8] | None, str]:
    """The image as 8-bit grey and ``""``, or None and why not (``"unreadable image: ..."`` or
    ``"too large (...)"``), decoding only a file within ``limits`` (default
    :class:`ImageLimits()`)."""
    limits = limits or ImageLimits()
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > limits.max_bytes:
            return None, (
                f"{TOO_LARGE} ({size / 1e6:.0f} MB; the cap is {limits.max_bytes / 1e6:.0f} MB, "
                "--max-image-bytes)"
            )
        with open(path, "rb") as f:
            shape = header_size(f)
    except FileNotFoundError:
        return None, "unreadable image: file not found"
    except OSError as exc:
        return None, f"unreadable image: {exc.strerror or exc}"
    if shape is None:  # not a PNG, JPEG, BMP, TIFF, PNM or WebP header with a size
        return None, UNDECODABLE
    width, height = shape
    if width * height > limits.max_pixels:
        return None, (
            f"{TOO_LARGE} ({width} x {height} pixels; the cap is {limits.max_pixels} pixels, "
            "--max-image-pixels)"
        )
    return _decode(path)


def _decode(path: Path) -> tuple[NDArray[np.uint8] | None, str]:
    cv2 = require_opencv()
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        return None, f"unreadable image: {exc.strerror or exc}"
    image = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE) if data.size else None
    if image is None:
        return None, UNDECODABLE
    return np.asarray(image, dtype=np.uint8), ""


def header_size(f: BinaryIO) -> tuple[int, int] | None:
    """``(width, height)`` in pixels from the header of the open binary file ``f`` (formats in the
    module docstring), reading a few hundred bytes; None when the header is none of them or
    gives no size."""
    head = f.read(64)
    if head.startswith(b"\x89PNG\r\n\x1a\n") and head[12:16] == b"IHDR" and len(head) >= 24:
        return _positive(*struct.unpack(">II", head[16:24]))
    if head.startswith(b"\xff\xd8"):
        return _jpeg_size(f)
    if head.startswith(b"BM") and len(head) >= 26:
        return _bmp_size(head)
    if head[:4] in (b"II*\x00", b"MM\x00*"):
        return _tiff_size(f, "<" if head[:2] == b"II" else ">", head)
    if len(head) >= 2 and head[0:1] == b"P" and head[1:2] in b"123456":
        return _pnm_size(head + f.read(960))
    if head[:4] == b"RIFF" and head[8:12] == b"WEBP" and len(head) >= 30:
        return _webp_size(head)
    return None


def _positive(width: int, height: int) -> tuple[int, int] | None:
    return (int(width), int(height)) if width > 0 and height > 0 else None


def _jpeg_size(f: BinaryIO) -> tuple[int, int] | None:
    """Walk the segments from the start of image to the first frame header (SOF)."""
    f.seek(2)
    for _ in range(_JPEG_SEGMENTS):
        byte = f.read(1)
        while byte == b"\xff":  # fill bytes before a marker
            byte = f.read(1)
        if not byte:
            return None
        marker = byte[0]
        if marker == 0x01 or 0xD0 <= marker <= 0xD8:  # no length
            continue
        length = f.read(2)
        if marker in (0xD9, 0xDA) or len(length) < 2:  # end of image or of the headers
            return None
        (n,) = struct.unpack(">H", length)
        if marker in _SOF:
            frame = f.read(5)
            if len(frame) < 5:
                return None
            height, width = struct.unpack(">HH", frame[1:5])
            return _positive(width, height)
        if n < 2:
            return None
        f.seek(n - 2, os.SEEK_CUR)
        if f.read(1) != b"\xff":  # a segment must end at the next marker
            return None
    return None


def _bmp_size(head: bytes) -> tuple[int, int] | None:
    (header,) = struct.unpack("<I", head[14:18])
    if header == 12:  # BITMAPCOREHEADER
        width, height = struct.unpack("<HH", head[18:22])
    else:
        width, height = struct.unpack("<ii", head[18:26])
    return _positive(width, abs(height))


def _tiff_size(f: BinaryIO, order: str, head: bytes) -> tuple[int, int] | None:
    """ImageWidth (256) and ImageLength (257) of the first IFD."""
    (offset,) = struct.unpack(order + "I", head[4:8])
    f.seek(offset)
    count_bytes = f.read(2)
    if len(count_bytes) < 2:
        return None
    (count,) = struct.unpack(order + "H", count_bytes)
    entries = f.read(12 * min(count, 4096))
    found: dict[int, int] = {}
    for k in range(len(entries) // 12):
        tag, kind = struct.unpack(order + "HH", entries[12 * k : 12 * k + 4])
        value = entries[12 * k + 8 : 12 * k + 12]
        if tag in (256, 257) and kind in (3, 4):
            fmt, width = ("H", 2) if kind == 3 else ("I", 4)
            found[tag] = struct.unpack(order + fmt, value[:width])[0]
    if 256 not in found or 257 not in found:
        return None
    return _positive(found[256], found[257])


def _pnm_size(head: bytes) -> tuple[int, int] | None:
    """The width and height tokens after the magic number, comments skipped."""
    lines = [line.split(b"#", 1)[0] for line in head[2:].split(b"\n")]
    tokens = b" ".join(lines).split()
    if len(tokens) < 2 or not (tokens[0].isdigit() and tokens[1].isdigit()):
        return None
    return _positive(int(tokens[0]), int(tokens[1]))


def _webp_size(head: bytes) -> tuple[int, int] | None:
    chunk = head[12:16]
    if chunk == b"VP8X":
        width = int.from_bytes(head[24:27], "little") + 1
        height = int.from_bytes(head[27:30], "little") + 1
        return _positive(width, height)
    if chunk == b"VP8L" and head[20] == 0x2F:
        (bits,) = struct.unpack("<I", head[21:25])
        return _positive((bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1)
    if chunk == b"VP8 " and head[23:26] == b"\x9d\x01\x2a":
        width, height = struct.unpack("<HH", head[26:30])
        return _positive(width & 0x3FFF, height & 0x3FFF)
    return None
