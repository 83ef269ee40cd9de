"""Layer 7, the HTML report: one self-contained file a robotics engineer can trust at a glance.

numpy and the standard library only; nothing is fetched when the page is opened (inline
stylesheet, inline SVG charts, one small inline script for the 3-D view, which has a static SVG
fallback). Imported on first use: ``from handeye.report import write_report``.

The page, top to bottom:

1. a header (setup, method, poses and inliers, handeye version, date) and a verdict in plain
   language, problems first (:mod:`handeye.report.findings`);
2. X and Y: 4x4 matrix, translation (mm), quaternion (wxyz), roll-pitch-yaw (deg) and 1-sigma
   uncertainty per axis, "not determined" with the reason when the data cannot tell
   (:mod:`handeye.report.transforms`);
3. per-pose residual charts, outliers marked, RMS lines and the band expected from the noise
   model (:mod:`handeye.report.residuals`);
4. a 3-D view of the base, gripper, camera and target frames, rotatable, with a static fallback
   (:mod:`handeye.report.scene`);
5. the diagnostics: convention doctor, outliers and why, observability, noise levels, the
   maximum-likelihood fit, the warnings, each with what to do;
6. for calibrations from images: intrinsics, reprojection error and thumbnails with detected and
   predicted corners (:mod:`handeye.report.images`).

Modules: ``markup`` (escaping, numbers), ``svg`` (drawing helpers), one module per section,
``page`` (the document and its stylesheet).
"""

import datetime as _dt
import os as _os
from typing import Any as _Any

from handeye.result import CalibrationResult as _CalibrationResult

__all__ = ["render_report", "write_report"]


def render_report(
    calibration: _CalibrationResult,
    *,
    title: str | None = None,
    images: list[dict[str, _Any]] | None = None,
    intrinsics: dict[str, _Any] | None = None,
    reprojection_px: dict[str, _Any] | None = None,
    generated: _dt.datetime | None = None,
) -> str:
    """The report of ``calibration`` as one self-contained HTML document.

    Parameters
    ----------
    calibration:
        The result of :func:`handeye.calibrate` (a :class:`~handeye.result.Calibration`) or of
        :func:`handeye.vision.calibrate_from_images`. The residual band and the 3-D view need
        the poses it keeps (``T_base_gripper``, ``T_cam_target``); without them those parts say
        so.
    title:
        The page title (default: "Hand-eye calibration (<setup>)").
    images:
        For calibrations from images, one dict per image, in the order of the poses:

        - ``"name"`` (str): file name;
        - ``"used"`` (bool): whether the image gave a pose used in the calibration;
        - ``"png_base64"`` (str or None): the image as base64 PNG (a thumbnail keeps the report
          small; it is stretched to the pixel frame below);
        - ``"detected"``, ``"predicted"`` (lists of ``[x, y]`` pixels): board corners found in
          the image and projected through the robot chain; drawn as circles and crosses, joined
          when the lists have the same length (corner i to corner i);
        - ``"rms_px"`` (float or None): the image's reprojection RMS;
        - ``"reason"`` (str or None): why the image was not used;
        - ``"size"`` (optional ``[w, h]``): the pixel frame of the corners, when the PNG is a
          scaled thumbnail (default: ``intrinsics["image_size"]``, else the PNG's size).
    intrinsics:
        ``{"K": 3x3, "dist": [...], "image_size": [w, h]}`` (the JSON contract), optionally
        ``"model"`` and ``"rms"``. Default: ``to_dict()["intrinsics"]`` when present.
    reprojection_px:
        ``{"rms": float, "per_image": [float or None, ...]}`` (the JSON contract). Default:
        ``to_dict()["reprojection_px"]`` when present.
    generated:
        The time stamp shown (default: now, local time).

    Returns
    -------
    str
        The HTML text. Every string from outside (frame and file names, messages) is escaped.
    """
    from handeye.report.page import render_page

    return render_page(
        calibration,
        title=title,
        images=images,
        intrinsics=intrinsics,
        reprojection_px=reprojection_px,
        generated=generated,
    )


def write_report(
    path: str | _os.PathLike[str],
    calibration: _CalibrationResult,
    *,
    title: str | None = None,
    images: list[dict[str, _Any]] | None = None,
    intrinsics: dict[str, _Any] | None = None,
    reprojection_px: dict[str, _Any] | None = None,
) -> None:
    """Write :func:`render_report` to ``path`` atomically: a reader sees the old file or the new
    one, never half of either (a temporary file in the same directory, then ``os.replace``).

    Raises
    ------
    InputError
        When the file cannot be written; the message names the path and the reason.
    """
    from handeye.io.files import atomic_write

    text = render_report(
        calibration,
        title=title,
        images=images,
        intrinsics=intrinsics,
        reprojection_px=reprojection_px,
    )
    atomic_write(path, text)
