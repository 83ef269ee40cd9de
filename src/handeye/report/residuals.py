r"""Per-pose residual charts (rotation in degrees, translation in millimetres) as inline SVG.

Each pose is one bar (hover: its exact value); outliers are drawn in a second colour, the RMS over
the inliers as a dashed line, and, when the calibration has a noise model, the band in which 95%
of correct poses fall.

The band comes from the first-order model of the residual of pose i (the camera pose measured
minus predicted through the robot chain,
:func:`handeye.estimation.likelihood.chain_residual_model`): its rotation and translation parts
have covariances

.. math::
    \Sigma_{rot,i} = \sigma_{r,rot}^2 A_{rot,i} A_{rot,i}^T + \sigma_{c,rot}^2 I, \qquad
    \Sigma_{trans,i} = \sigma_{r,rot}^2 A_{trans,i} A_{trans,i}^T + \sigma_{trans}^2 I

(robot rotation noise moves the target through the lever arm). The length of such a vector is
taken as ``c chi2(nu)`` (Satterthwaite: ``c = tr S^2 / tr S``, ``nu = (tr S)^2 / tr S^2``) and the
95% quantile of chi-square by Wilson and Hilferty's cube-root formula (within 3% for nu >= 1).
The uncertainty of X and Y is neglected (it shrinks the residuals by about ``12 / 6n``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from handeye.estimation.likelihood import chain_residual_model
from handeye.report.markup import esc, number
from handeye.report.svg import c, nice_ticks, points, tick_decimals
from handeye.result import Calibration, CalibrationResult

__all__ = ["Band", "expected_band", "residual_chart", "residuals_section"]

Array = NDArray[np.float64]

#: The band's coverage, and its standard normal quantile (for Wilson-Hilferty).
COVERAGE = 0.95
Z_COVERAGE = 1.6448536269514722
#: Chart geometry (SVG user units; the SVG scales to the page width).
WIDTH, HEIGHT = 1100, 230
LEFT, RIGHT, TOP, BOTTOM = 60, 44, 24, 34
#: Clipped bars get their value written above them when there are at most this many bars.
LABEL_CLIPPED_UP_TO = 60
#: At most this many bars per chart: beyond, a bar is the largest of consecutive poses.
MAX_BARS = 1000
#: The scale ends at this many times the largest inlier (or band) value; taller bars are clipped.
HEADROOM = 1.25


@dataclass(frozen=True)
class Band:
    """Per pose (n,): the bounds that 95% of correct poses stay below, and the expected RMS
    (the root of the expected squared residual) of a correct pose."""

    rotation_deg: Array
    translation_mm: Array
    expected_rotation_deg: Array
    expected_translation_mm: Array


def _chi2_quantile(nu: Array) -> Array:
    """Wilson-Hilferty approximation of the ``COVERAGE`` quantile of chi-square(nu)."""
    h = 2.0 / (9.0 * nu)
    return nu * (1.0 - h + Z_COVERAGE * np.sqrt(h)) ** 3


def _length_quantile(S: Array) -> Array:
    """``COVERAGE`` quantile of |e| for e ~ N(0, S[i]), S of shape (n, 3, 3)."""
    tr = np.trace(S, axis1=1, axis2=2)
    tr2 = np.einsum("nij,nji->n", S, S)
    nu = tr**2 / tr2
    return np.sqrt(tr2 / tr * _chi2_quantile(nu))


def expected_band(result: CalibrationResult) -> Band | None:
    """The noise band of the charts, or None without a noise model or the poses (or with
    levels that give no positive, finite band). A calibration refined on board corners has
    none: its model is in pixels, and the pose-level levels of its start do not describe the
    residuals of the refined X and Y."""
    calibration = result.calibration
    G, T = calibration.T_base_gripper, calibration.T_cam_target
    if calibration.noise is None or G is None or T is None:
        return None
    if result.corner_refinement is not None:
        return None
    s = calibration.noise.model.as_array()
    _, A, _, _ = chain_residual_model(G, T, calibration.X, calibration.Y, calibration.setup)
    AAt = s[0] ** 2 * (A @ np.swapaxes(A, -1, -2))
    S_rot = AAt[:, :3, :3] + s[2] ** 2 * np.eye(3)
    S_trans = AAt[:, 3:, 3:] + (s[1] ** 2 + s[3] ** 2) * np.eye(3)
    band = Band(
        rotation_deg=np.degrees(_length_quantile(S_rot)),
        translation_mm=1e3 * _length_quantile(S_trans),
        expected_rotation_deg=np.degrees(np.sqrt(np.trace(S_rot, axis1=1, axis2=2))),
        expected_translation_mm=1e3 * np.sqrt(np.trace(S_trans, axis1=1, axis2=2)),
    )
    values = np.concatenate([band.rotation_deg, band.translation_mm])
    return band if np.all(np.isfinite(values) & (values > 0)) else None


def _scale_top(values: Array, inliers: NDArray[np.bool_], rms: float, band: Array | None) -> float:
    """The top of the y scale: inliers, the RMS and the band fit; big outliers are clipped."""
    kept = values[inliers & np.isfinite(values)]
    candidates = [float(np.max(kept)) if len(kept) else float(np.nanmax(values)), rms]
    if band is not None:
        candidates.append(float(np.max(band)))
    finite = [v for v in candidates if np.isfinite(v)]
    top = HEADROOM * max(finite) if finite else 1.0
    return top if top > 0 else 1.0


def _index_step(n: int) -> int:
    """Label every k-th pose, k on a 1-2-5 step, at most ~25 labels."""
    for k in (1, 2, 5, 10, 20, 25, 50, 100, 200, 250, 500, 1000):
        if n / k <= 25:
            return k
    return max(1, n // 25)


@dataclass(frozen=True)
class _Frame:
    """The chart's vertical scale (``top`` in the values' unit) and the width of a bar's slot."""

    top: float
    slot: float

    @property
    def plot_w(self) -> int:
        return WIDTH - LEFT - RIGHT

    @property
    def plot_h(self) -> int:
        return HEIGHT - TOP - BOTTOM

    def y(self, v: float) -> float:
        """The SVG y of value ``v`` (clipped at the top)."""
        return TOP + self.plot_h * (1.0 - min(v, self.top) / self.top)


def _grid(frame: _Frame, ticks: list[float]) -> list[str]:
    """Horizontal grid lines and their y labels, each an exact value of its tick."""
    y, plot_w = frame.y, frame.plot_w
    return [
        f'<line class="grid" x1="{LEFT}" x2="{LEFT + plot_w}" y1="{c(y(t))}" y2="{c(y(t))}"/>'
        f'<text class="tick" x="{LEFT - 6}" y="{c(y(t) + 4)}" text-anchor="end">'
        f"{number(t, tick_decimals(ticks) if t else 0)}</text>"
        for t in ticks
    ]


def _band_area(frame: _Frame, band: Array) -> str:
    """A stepped area from 0 up to each pose's bound."""
    y, slot = frame.y, frame.slot
    outline: list[tuple[float, float]] = [(LEFT, y(0.0))]
    for i, b in enumerate(band):
        outline += [(LEFT + i * slot, y(b)), (LEFT + (i + 1) * slot, y(b))]
    outline.append((LEFT + frame.plot_w, y(0.0)))
    return (
        f'<polygon class="band" points="{points(outline)}"><title>expected for correct '
        f"poses ({100 * COVERAGE:.0f}%, noise model)</title></polygon>"
    )


def _bars(
    frame: _Frame,
    values: Array,
    inliers: NDArray[np.bool_],
    band: Array | None,
    labels: tuple[str, str, str, int],
) -> tuple[list[str], list[int]]:
    """One ``rect.bar`` per finite value (``labels``: item, unit, excluded, digits), a mark
    (and, for few bars, the value) above each clipped one; the parts and the clipped indices."""
    item, unit, excluded, digits = labels
    n, y, slot = len(values), frame.y, frame.slot
    width = max(slot * (0.72 if n <= 200 else 0.9), 0.4)
    parts, clipped = [], []
    for i, v in enumerate(values):
        if not np.isfinite(v):
            continue
        kind = "inlier" if inliers[i] else "outlier"
        x0 = LEFT + i * slot + (slot - width) / 2
        h = max(y(0.0) - y(float(v)), 0.6)
        title = f"{item} {i}: {number(float(v), digits + 1)} {unit}" + (
            "" if inliers[i] else f" ({excluded})"
        )
        if band is not None:
            title += f"; 95% bound {number(float(band[i]), digits + 1)} {unit}"
        parts.append(
            f'<rect class="bar {kind}" data-index="{i}" x="{c(x0)}" y="{c(y(0.0) - h)}" '
            f'width="{width:.2f}" height="{c(h)}"><title>{esc(title)}</title></rect>'
        )
        if v > frame.top:
            clipped.append(i)
            cx = x0 + width / 2
            mark = points([(cx - 4, TOP + 6), (cx + 4, TOP + 6), (cx, TOP - 1)])
            parts.append(f'<polygon class="clip-mark" points="{mark}"/>')
            if n <= LABEL_CLIPPED_UP_TO:
                parts.append(
                    f'<text class="clip-label" x="{c(cx)}" y="{TOP - 5}" text-anchor="middle">'
                    f"{number(float(v), 1 if v < 100 else 0)}</text>"
                )
    return parts, clipped


def _rms_line(frame: _Frame, rms: float, unit: str, digits: int) -> str:
    """The dashed RMS line and its label ("" when the RMS is not finite)."""
    if not np.isfinite(rms):
        return ""
    y, plot_w = frame.y, frame.plot_w
    return (
        f'<line class="rms" x1="{LEFT}" x2="{LEFT + plot_w}" y1="{c(y(rms))}" '
        f'y2="{c(y(rms))}"><title>RMS over the inliers: {number(rms, digits + 1)} {unit}'
        f'</title></line><text class="rms-label" x="{LEFT + plot_w + 6}" y="{c(y(rms) + 4)}">'
        f"RMS</text>"
    )


def _axes(frame: _Frame, n: int, unit: str, index_label: str) -> list[str]:
    """Index labels (every k-th), the x axis, both axis titles, and the end of the SVG."""
    y, slot, plot_w, plot_h = frame.y, frame.slot, frame.plot_w, frame.plot_h
    parts = [
        f'<text class="tick" x="{c(LEFT + (i + 0.5) * slot)}" y="{TOP + plot_h + 15}" '
        f'text-anchor="middle">{i}</text>'
        for i in range(0, n, _index_step(n))
    ]
    parts.append(
        f'<line class="axis" x1="{LEFT}" x2="{LEFT + plot_w}" y1="{c(y(0.0))}" y2="{c(y(0.0))}"/>'
        f'<text class="axis-label" x="{LEFT + plot_w / 2}" y="{HEIGHT - 3}" text-anchor="middle">'
        f"{esc(index_label)}</text>"
        f'<text class="axis-label" transform="translate(14 {TOP + plot_h / 2}) rotate(-90)" '
        f'text-anchor="middle">{esc(unit)}</text></svg>'
    )
    return parts


def _clipped_note(values: Array, clipped: list[int], item: str, unit: str, digits: int) -> str:
    """Below the chart: how many bars are beyond the scale, and the largest."""
    if not clipped:
        return ""
    worst = int(np.nanargmax(values))
    bars = f"{len(clipped)} bar{'s' if len(clipped) > 1 else ''}"
    return (
        f'<p class="note">{bars} beyond the scale, '
        f"marked \u25b2 (largest: {esc(item)} {worst}, {number(float(values[worst]), digits)} "
        f"{esc(unit)}); hover a bar for its value.</p>"
    )


def residual_chart(
    values: Array,
    inliers: NDArray[np.bool_],
    rms: float,
    band: Array | None,
    *,
    quantity: str,
    unit: str,
    digits: int,
    item: str = "pose",
    excluded: str = "outlier",
    index_label: str = "pose index (0-based, as in the JSON result)",
) -> str:
    """An SVG bar chart of per-``item`` ``values`` (n,): one ``rect.bar`` per finite value, with
    ``data-index``; ``inliers`` (n,) False draws the bar in the outlier colour, its title saying
    ``excluded``. NaN values get no bar."""
    n = len(values)
    ticks = nice_ticks(_scale_top(values, inliers, rms, band), 5)
    frame = _Frame(top=ticks[-1], slot=(WIDTH - LEFT - RIGHT) / n)
    bars, clipped = _bars(frame, values, inliers, band, (item, unit, excluded, digits))
    parts = [
        f'<svg class="chart" viewBox="0 0 {WIDTH} {HEIGHT}" role="img" '
        f'aria-label="{esc(quantity)} residual per pose, {esc(unit)}">',
        *_grid(frame, ticks),
        *([_band_area(frame, band)] if band is not None else []),
        *bars,
        _rms_line(frame, rms, unit, digits),
        *_axes(frame, n, unit, index_label),
    ]
    return "".join(parts) + _clipped_note(values, clipped, item, unit, digits)


def _legend(band: bool, outliers: bool) -> str:
    items = ['<span class="sw inlier"></span>inlier pose']
    if outliers:
        items.append('<span class="sw outlier"></span>outlier (not used in the estimate)')
    items.append('<span class="sw-line"></span>RMS over the inliers')
    if band:
        items.append(
            f'<span class="sw band"></span>{100 * COVERAGE:.0f}% of correct poses fall in this '
            "band (noise model)"
        )
    return '<p class="legend">' + " &nbsp; ".join(items) + "</p>"


def binned(
    values: Array, inliers: NDArray[np.bool_], band: Array | None, size: int
) -> tuple[Array, NDArray[np.bool_], Array | None]:
    """Bars of ``size`` consecutive poses each: the largest value (NaN-aware) and bound, and
    "inlier" only when every pose of the bar is one (an outlier shows)."""
    n = len(values)
    pad = -n % size

    def stack(a: Array, fill: float) -> Array:
        return np.concatenate([a, np.full(pad, fill)]).reshape(-1, size)

    top = np.max(np.where(np.isnan(v := stack(values, np.nan)), -np.inf, v), axis=1)
    top[top == -np.inf] = np.nan
    all_in = stack(inliers.astype(np.float64), 1.0).min(axis=1) > 0
    return top, all_in, None if band is None else stack(band, -np.inf).max(axis=1)


def residuals_section(calibration: Calibration, band: Band | None) -> str:
    """The card with both charts, their legend and what a residual is. Beyond ``MAX_BARS``
    poses a bar stands for ``ceil(n / MAX_BARS)`` consecutive poses (:func:`binned`)."""
    res, inliers = calibration.residuals, calibration.inliers
    charts = (
        ("Rotation", res.rotation_deg, res.rotation_rms_deg, "deg", 3, "rotation_deg"),
        ("Translation", res.translation_mm, res.translation_rms_mm, "mm", 2, "translation_mm"),
    )
    size = -(-len(inliers) // MAX_BARS)
    figures = []
    for name, values, rms, unit, digits, key in charts:
        bound = None if band is None else getattr(band, key)
        per = {"item": "pose", "index_label": "pose index (0-based, as in the JSON result)"}
        shown, shown_in = values, inliers
        if size > 1:
            shown, shown_in, bound = binned(values, inliers, bound, size)
            per = {
                "item": "bar",
                "index_label": f"bar k: the largest of poses {size}k to {size}k+{size - 1} "
                "(0-based, as in the JSON result)",
            }
        figures.append(
            f'<figure class="chart-figure" data-quantity="{key}"><figcaption><b>{name}</b> '
            f"residual per pose ({unit}): RMS {number(rms, digits)} {unit} over "
            f"{int(inliers.sum())} inliers, max {number(float(np.max(values[inliers])), digits)} "
            f"{unit}</figcaption>"
            + residual_chart(
                shown,
                shown_in,
                rms,
                bound,
                quantity=name.lower(),
                unit=unit,
                digits=digits,
                **per,
            )
            + "</figure>"
        )
    return f"""
<section class="card" id="residuals">
  <h2>Residuals per pose</h2>
  <p class="sub">How far each measured camera pose (<code>T_cam_target</code>) is from the one the
    robot chain predicts with X and Y: the rotation angle between them and the distance between
    their origins. Hover a bar for its exact value.</p>
  {_legend(band is not None, bool((~inliers).any()))}
  {"".join(figures)}
</section>"""
