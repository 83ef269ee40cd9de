"""Report entries of a calibration from images: a thumbnail of each image with its detected
corners and the corners predicted through the robot chain, for
:func:`handeye.report.write_report` (``images=...``).

Coordinates are those of the thumbnail with the origin at its top-left corner (pixel ``k`` spans
``[k, k + 1)``), which is how the report draws them over the stretched image: an OpenCV pixel
coordinate ``x`` (integers at pixel centres) of the full image becomes ``(x + 0.5) s`` with
``s`` the thumbnail's scale.
"""

from __future__ import annotations

import base64
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from handeye.vision.boards import require_opencv
from handeye.vision.imagefile import read_gray
from handeye.vision.pipeline import ImageCalibration

__all__ = ["THUMBNAIL_SIDE", "report_images"]

#: Longer side of a thumbnail, pixels: 28 grey 1920x1200 views make a report of about 2 MB.
THUMBNAIL_SIDE = 320


def _read(path: str) -> NDArray[np.uint8] | None:
    """The image as 8-bit grey (within the default caps of
    :mod:`handeye.vision.imagefile`), or None when it cannot be read."""
    return read_gray(path)[0]


def _png_base64(image: NDArray[np.uint8]) -> str:
    cv2 = require_opencv()
    ok, data = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    return base64.b64encode(data.tobytes()).decode("ascii") if ok else ""


def report_images(
    calibration: ImageCalibration, *, max_side: int = THUMBNAIL_SIDE
) -> list[dict[str, Any]]:
    """One entry per image (in order): ``name``, ``used``, ``reason``, ``rms_px`` (through the
    chain), ``png_base64`` (a grey PNG thumbnail, None when the file cannot be read), ``size``
    (the thumbnail's ``[w, h]``), ``detected`` and ``predicted`` (``[[x, y], ...]`` in thumbnail
    coordinates, corner k of one matching corner k of the other)."""
    cv2 = require_opencv()
    assert calibration.intrinsics is not None
    w, h = calibration.intrinsics.image_size
    entries = []
    for k, record in enumerate(calibration.images):
        gray = _read(record.path)
        size = (w, h) if gray is None else (int(gray.shape[1]), int(gray.shape[0]))
        scale = min(1.0, max_side / max(size))
        thumb_size = (max(1, round(size[0] * scale)), max(1, round(size[1] * scale)))
        png = None
        if gray is not None:
            thumb = cv2.resize(gray, thumb_size, interpolation=cv2.INTER_AREA)
            png = _png_base64(thumb)
        sx, sy = thumb_size[0] / size[0], thumb_size[1] / size[1]

        def to_thumb(points: NDArray[np.float64], sx: float = sx, sy: float = sy) -> list[Any]:
            p = (np.asarray(points, dtype=np.float64).reshape(-1, 2) + 0.5) * [sx, sy]
            return [[float(x), float(y)] for x, y in p if math.isfinite(x) and math.isfinite(y)]

        predicted = calibration.predicted_corners(k)
        rms = record.chain_rms_px
        entries.append(
            {
                "name": record.name,
                "used": record.used,
                "reason": record.reason or None,
                "rms_px": None if math.isnan(rms) else float(rms),
                "png_base64": png,
                "size": list(thumb_size),
                "detected": to_thumb(record.image_points),
                "predicted": to_thumb(predicted),
            }
        )
    return entries
