"""The timeline of a stream calibration (``calibrate(..., time_offset=...)``): the angular speed of
both streams over time before and after the alignment, the offset with its 95% interval, and the
keyframes on the time axis. Inline SVG; the section is empty for poses without streams."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from handeye.records import TimeAlignment
from handeye.report.markup import esc, number
from handeye.report.svg import c, nice_ticks, points, tick_decimals
from handeye.result import Calibration

__all__ = ["CAMERA_COLOUR", "KEYFRAME_COLOUR", "ROBOT_COLOUR", "timeline_section"]

Array = NDArray[np.float64]

ROBOT_COLOUR, CAMERA_COLOUR, KEYFRAME_COLOUR = "#4a74c9", "#e8710a", "#1e7f4f"
WIDTH, HEIGHT = 1100, 210
LEFT, RIGHT, TOP, BOTTOM = 60, 24, 16, 36
#: At most this many points per drawn curve (every k-th point beyond).
MAX_POINTS = 1500
Z95 = 1.959963984540054


def _thinned(t: Array, v: Array) -> tuple[Array, Array]:
    step = max(1, -(-len(t) // MAX_POINTS))
    return t[::step], v[::step]


def _chart(
    curves: list[tuple[Array, Array, str, str]],
    span: tuple[float, float],
    top: float,
    keyframes: Array | None,
    label: str,
) -> str:
    """Speed curves ``(times, deg/s, colour, name)`` over ``span`` (seconds on the axis)."""
    t0, t1 = span
    ticks = nice_ticks(top, 4)
    top = ticks[-1]
    plot_w, plot_h = WIDTH - LEFT - RIGHT, HEIGHT - TOP - BOTTOM

    def x(t: float) -> float:
        return LEFT + plot_w * (t - t0) / max(t1 - t0, 1e-9)

    def y(v: float) -> float:
        return TOP + plot_h * (1.0 - min(v, top) / top)

    parts = [
        f'<svg class="chart timeline" viewBox="0 0 {WIDTH} {HEIGHT}" role="img" '
        f'aria-label="{esc(label)}">'
    ]
    decimals = tick_decimals(ticks)
    for tick in ticks:
        parts.append(
            f'<line class="grid" x1="{LEFT}" x2="{LEFT + plot_w}" y1="{c(y(tick))}" '
            f'y2="{c(y(tick))}"/><text class="tick" x="{LEFT - 6}" y="{c(y(tick) + 4)}" '
            f'text-anchor="end">{number(tick, decimals if tick else 0)}</text>'
        )
    for tick in nice_ticks(t1 - t0, 8):
        parts.append(
            f'<text class="tick" x="{c(x(t0 + tick))}" y="{TOP + plot_h + 15}" '
            f'text-anchor="middle">{number(tick, tick_decimals(nice_ticks(t1 - t0, 8)))}</text>'
        )
    if keyframes is not None:
        for k in keyframes:
            parts.append(
                f'<line class="keyframe" x1="{c(x(k))}" x2="{c(x(k))}" y1="{TOP}" '
                f'y2="{TOP + plot_h}" stroke="{KEYFRAME_COLOUR}" stroke-width="1.5">'
                f"<title>keyframe at {number(k - t0, 3)} s</title></line>"
            )
    for times, speed, colour, name in curves:
        tt, vv = _thinned(times, speed)
        inside = (tt >= t0) & (tt <= t1)
        xy = [(x(a), y(b)) for a, b in zip(tt[inside], vv[inside], strict=True)]
        parts.append(
            f'<polyline class="speed" fill="none" stroke="{colour}" stroke-width="1.6" '
            f'points="{points(xy)}"><title>{esc(name)}</title></polyline>'
        )
    parts.append(
        f'<line class="axis" x1="{LEFT}" x2="{LEFT + plot_w}" y1="{c(y(0.0))}" '
        f'y2="{c(y(0.0))}"/><text class="axis-label" x="{LEFT + plot_w / 2}" y="{HEIGHT - 3}" '
        f'text-anchor="middle">camera clock, seconds from the first camera sample</text>'
        f'<text class="axis-label" transform="translate(14 {TOP + plot_h / 2}) rotate(-90)" '
        f'text-anchor="middle">deg/s</text></svg>'
    )
    return "".join(parts)


def _offset_text(ta: TimeAlignment) -> str:
    ms = 1e3 * ta.time_offset_s
    if ta.time_offset_std_s is None:
        return f"<b>{number(ms, 3)} ms</b>, given"
    half = 1e3 * Z95 * ta.time_offset_std_s
    return (
        f"<b>{number(ms, 3)} ms</b> &plusmn; {number(1e3 * ta.time_offset_std_s, 3)} ms (1 sigma);"
        f" 95% interval [{number(ms - half, 3)}, {number(ms + half, 3)}] ms"
    )


def timeline_section(calibration: Calibration) -> str:
    """The card (empty string without a :class:`~handeye.records.TimeAlignment`)."""
    ta = calibration.time_alignment
    if ta is None or not ta.timeline:
        return ""
    tl, dt = ta.timeline, ta.time_offset_s
    cam_t, cam_v = tl["camera_times"], np.degrees(tl["camera_speed"])
    rob_t, rob_v = tl["robot_times"], np.degrees(tl["robot_speed"])
    if len(cam_t) == 0:
        return ""
    span = (float(cam_t[0]), float(cam_t[-1]))
    top = float(np.percentile(np.concatenate([cam_v, rob_v]), 99.5)) * 1.1 or 1.0
    before = _chart(
        [
            (rob_t, rob_v, ROBOT_COLOUR, "robot, at its own stamps"),
            (cam_t, cam_v, CAMERA_COLOUR, "camera"),
        ],
        span,
        top,
        None,
        "angular speed before alignment",
    )
    after = _chart(
        [
            (rob_t - dt, rob_v, ROBOT_COLOUR, "robot, shifted by the offset"),
            (cam_t, cam_v, CAMERA_COLOUR, "camera"),
        ],
        span,
        top,
        ta.keyframe_stamps,
        "angular speed after alignment, with the keyframes",
    )
    kf, samples = ta.keyframes, ta.samples
    coarse = ""
    if ta.coarse_offset_s is not None and ta.correlation is not None:
        coarse = (
            f" The cross-correlation of the speeds gave {number(1e3 * ta.coarse_offset_s, 2)} ms "
            f"(peak correlation {number(ta.correlation, 3)}); maximum likelihood refined it on "
            f"{samples.get('used_for_offset', 0)} camera samples."
        )
    legend = (
        f'<p class="legend"><span class="sw" style="background:{ROBOT_COLOUR}"></span>robot '
        f'&nbsp; <span class="sw" style="background:{CAMERA_COLOUR}"></span>camera &nbsp; '
        f'<span class="sw" style="background:{KEYFRAME_COLOUR}"></span>keyframe</p>'
    )
    return f"""
<section class="card" id="timeline">
  <h2>Time alignment</h2>
  <p class="sub">Time offset (robot clock minus camera clock; the robot pose of the camera sample
    stamped t is the robot stream at t + offset): {_offset_text(ta)}.{esc(coarse)}</p>
  <p class="sub">Keyframes: {kf["selected"]} of {samples["aligned"]} aligned camera samples
    ({kf["too_fast"]} faster than {number(float(kf["speed_limit_deg_s"]), 3)} deg/s,
    {kf["near_duplicates"]} near-duplicates of a keyframe, {kf["not_needed"]} not needed);
    {samples["outside_robot_stream"]} camera samples outside the robot stream,
    {samples["in_robot_gaps"]} in its gaps.</p>
  {legend}
  <figure class="chart-figure" data-quantity="speed-before"><figcaption><b>Before</b> alignment:
    angular speed of both streams at their own stamps</figcaption>{before}</figure>
  <figure class="chart-figure" data-quantity="speed-after"><figcaption><b>After</b> alignment:
    the robot shifted by the offset, and the keyframes</figcaption>{after}</figure>
</section>"""
