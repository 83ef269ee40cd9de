"""Calibrations from images: the camera intrinsics, the reprojection error, and a grid of
thumbnails with the detected and predicted board corners drawn over each image.

An image entry (see :func:`handeye.report.render_report`) is a dict with ``name``, ``used``,
``png_base64`` (a PNG, ideally a thumbnail, or None), ``detected`` and ``predicted`` (lists of
``[x, y]``), ``rms_px`` and ``reason`` (why an image was not used), and optionally ``size``
(``[w, h]``, the pixel frame of the corners when the PNG is a scaled thumbnail).
"""

from __future__ import annotations

import base64
import binascii
import math
import struct
from collections.abc import Sequence
from typing import Any

import numpy as np

from handeye.report.markup import esc, number, numbers
from handeye.report.residuals import residual_chart
from handeye.report.svg import c

__all__ = ["DETECTED", "PREDICTED", "images_section", "intrinsics_table", "png_size"]

DETECTED, PREDICTED = "#12a150", "#d6249f"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: Corner markers have a radius of the image's larger side over this (legible in a thumbnail).
MARKER_FRACTION = 70.0


def png_size(data: bytes) -> tuple[int, int] | None:
    """Width and height from a PNG's IHDR chunk, or None when ``data`` is not a PNG."""
    if len(data) < 24 or not data.startswith(PNG_SIGNATURE) or data[12:16] != b"IHDR":
        return None
    w, h = struct.unpack(">II", data[16:24])
    return (int(w), int(h)) if w and h else None


def _decoded_png(text: str | None) -> tuple[str, tuple[int, int]] | None:
    """The base64 text and the PNG's size, when ``text`` is valid base64 of a PNG."""
    if not text:
        return None
    try:
        size = png_size(base64.b64decode(text, validate=True))
    except (binascii.Error, ValueError):
        return None
    return (text, size) if size else None


def _points(value: Any) -> np.ndarray:
    """``[[x, y], ...]`` as an (n, 2) array of the finite points."""
    if value is None:
        return np.zeros((0, 2))
    a = np.asarray(value, dtype=np.float64).reshape(-1, 2)
    return a[np.all(np.isfinite(a), axis=1)]


def _frame_size(
    image: dict[str, Any], png: tuple[str, tuple[int, int]] | None, fallback: Sequence[int] | None
) -> tuple[float, float]:
    """The pixel frame of the corners: ``size``, the intrinsics' image size, the PNG's, or the
    corners' extent."""
    for size in (image.get("size"), fallback, png[1] if png else None):
        if size is not None and len(size) == 2 and min(size) > 0:
            return float(size[0]), float(size[1])
    pts = np.concatenate([_points(image.get("detected")), _points(image.get("predicted"))])
    if len(pts):
        return float(max(pts[:, 0].max() * 1.05, 1.0)), float(max(pts[:, 1].max() * 1.05, 1.0))
    return 640.0, 480.0


def _thumbnail(image: dict[str, Any], fallback: Sequence[int] | None) -> str:
    png = _decoded_png(image.get("png_base64"))
    w, h = _frame_size(image, png, fallback)
    detected, predicted = _points(image.get("detected")), _points(image.get("predicted"))
    r = max(w, h) / MARKER_FRACTION
    parts = [f'<svg class="thumb" viewBox="0 0 {c(w)} {c(h)}" preserveAspectRatio="xMidYMid meet">']
    if png:
        parts.append(
            f'<image href="data:image/png;base64,{esc(png[0])}" x="0" y="0" width="{c(w)}" '
            f'height="{c(h)}" preserveAspectRatio="none"/>'
        )
    else:
        parts.append(f'<rect class="no-image" width="{c(w)}" height="{c(h)}"/>')
    if len(detected) == len(predicted):  # the error of each corner as a line
        parts.extend(
            f'<line class="err" x1="{c(a[0])}" y1="{c(a[1])}" x2="{c(b[0])}" y2="{c(b[1])}"/>'
            for a, b in zip(detected, predicted, strict=True)
        )
    parts.extend(
        f'<circle cx="{c(x)}" cy="{c(y)}" r="{c(r)}" fill="none" stroke="{DETECTED}" '
        f'stroke-width="{c(r / 3)}"/>'
        for x, y in detected
    )
    s = r * 0.75
    parts.extend(
        f'<path d="M{c(x - s)} {c(y - s)}L{c(x + s)} {c(y + s)}M{c(x - s)} {c(y + s)}'
        f'L{c(x + s)} {c(y - s)}" stroke="{PREDICTED}" stroke-width="{c(r / 3)}"/>'
        for x, y in predicted
    )
    parts.append("</svg>")
    used = bool(image.get("used"))
    return (
        f'<figure class="image{"" if used else " unused"}">{"".join(parts)}'
        f"{_caption(image, png is not None)}</figure>"
    )


def _caption(image: dict[str, Any], embedded: bool) -> str:
    """Name, used or not (and why), the image's reprojection RMS."""
    name, used, rms, reason = (image.get(k) for k in ("name", "used", "rms_px", "reason"))
    spans = [
        f'<span class="name" title="{esc(name or "")}">{esc(name or "")}</span>',
        f'<span class="status {"used" if used else "unused"}">'
        f"{'used' if used else 'not used'}</span>",
    ]
    if rms is not None:
        spans.append(f"<span>{number(rms, 2)} px RMS</span>")
    if reason:
        spans.append(f'<span class="reason">{esc(reason)}</span>')
    if not embedded:
        spans.append('<span class="reason">no image embedded; corners on a blank frame</span>')
    return f"<figcaption>{''.join(spans)}</figcaption>"


def intrinsics_table(intrinsics: dict[str, Any]) -> str:
    """The camera model (pinhole or equidistant fisheye): focal lengths, principal point,
    distortion, image size."""
    K = np.asarray(intrinsics["K"], dtype=np.float64)
    rows = [
        ("focal length fx, fy (px)", numbers([K[0, 0], K[1, 1]], 2)),
        ("principal point cx, cy (px)", numbers([K[0, 2], K[1, 2]], 2)),
    ]
    if abs(K[0, 1]) > 0:
        rows.append(("skew (px)", number(K[0, 1], 4)))
    dist = intrinsics.get("dist")
    if dist is not None:
        label = (
            "distortion (equidistant, cv2.fisheye: k1, k2, k3, k4)"
            if intrinsics.get("model") == "equidistant"
            else "distortion (OpenCV: k1, k2, p1, p2, k3, ...)"
        )
        rows.append((label, numbers(dist, 5)))
    size = intrinsics.get("image_size")
    if size is not None:
        rows.append(("image size w x h (px)", f"{int(size[0])} x {int(size[1])}"))
    for key, label in (("model", "model"), ("rms", "calibration RMS (px)")):
        if key in intrinsics and intrinsics[key] is not None:
            value = intrinsics[key]
            rows.append((label, number(value, 3) if key == "rms" else esc(value)))
    body = "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows)
    return f'<table class="values">{body}</table>'


def _reprojection_chart(reprojection: dict[str, Any], images: list[dict[str, Any]] | None) -> str:
    per_image = [math.nan if v is None else float(v) for v in reprojection.get("per_image", [])]
    if not per_image:
        return ""
    values = np.asarray(per_image)
    used = np.isfinite(values)
    if images is not None and len(images) == len(values):
        used &= np.array([bool(im.get("used")) for im in images])
    return (
        '<figure class="chart-figure"><figcaption><b>Reprojection</b> error per image (px)'
        "</figcaption>"
        + residual_chart(
            values,
            used,
            float(reprojection.get("rms", math.nan)),
            None,
            quantity="reprojection",
            unit="px",
            digits=2,
            item="image",
            excluded="not used",
            index_label="image index (0-based)",
        )
        + "</figure>"
    )


def images_section(
    images: list[dict[str, Any]] | None,
    intrinsics: dict[str, Any] | None,
    reprojection: dict[str, Any] | None,
) -> str:
    """The card for a calibration from images ("" when there is nothing to show)."""
    if not images and not intrinsics and not reprojection:
        return ""
    parts = ['<section class="card" id="images"><h2>Images</h2>']
    if reprojection and reprojection.get("rms") is not None:
        parts.append(
            f'<p class="sub">Board corners predicted through the robot chain (the camera pose '
            f"from <code>T_base_gripper</code>, X and Y) against the detected ones: "
            f"<b>{number(reprojection['rms'], 3)} px RMS</b>. This needs no ground truth.</p>"
        )
    if intrinsics:
        parts.append(f"<h3>Camera intrinsics</h3>{intrinsics_table(intrinsics)}")
    if reprojection:
        parts.append(_reprojection_chart(reprojection, images))
    if images:
        fallback = intrinsics.get("image_size") if intrinsics else None
        used = sum(bool(im.get("used")) for im in images)
        parts.append(
            f"<h3>{len(images)} images, {used} used</h3>"
            f'<p class="legend"><span class="ring-sw" style="border-color:{DETECTED}"></span>'
            f'detected corner &nbsp; <span class="cross-sw" style="color:{PREDICTED}">\u00d7'
            '</span> predicted through the robot chain &nbsp; <span class="sw-line solid">'
            "</span> error</p>"
            '<div class="image-grid">'
            + "".join(_thumbnail(im, fallback) for im in images)
            + "</div>"
        )
    parts.append("</section>")
    return "".join(parts)
