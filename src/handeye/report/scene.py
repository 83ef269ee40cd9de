"""The 3-D view of the calibration: robot base, gripper, camera and target frames as RGB axis
triads, in the robot base frame (millimetres).

- eye-in-hand: the base and the target (``Y``) are fixed; at each pose the gripper
  ``T_base_gripper[i]`` and the camera ``T_base_gripper[i] @ X``;
- eye-to-hand: the base and the camera (``Y``) are fixed; at each pose the gripper and the target
  ``T_base_gripper[i] @ X``.

Dots mark where the camera measured the target's origin at each pose, carried into the base
frame by the calibrated chain (eye-in-hand ``T_base_gripper[i] @ X @ T_cam_target[i]``,
eye-to-hand ``Y @ T_cam_target[i]``): they cluster on the target for a good calibration, and
outliers stand apart.

The view is drawn twice from one compact JSON description (:func:`scene_data`): on a ``<canvas>``
by a small script (drag to rotate, wheel to zoom, shift-drag to pan), and as a static SVG
projection made here (:func:`static_view`), shown when scripts do not run. Both use the same
orthographic projection: azimuth ``az`` about the base z axis and elevation ``el`` above its xy
plane, screen right ``r = (-sin az, cos az, 0)``, up ``u = (-sin el cos az, -sin el sin az,
cos el)``, towards the viewer ``d = r x u``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from handeye.motions import spaced_indices
from handeye.report.markup import esc, script_json
from handeye.report.svg import AXIS_COLOURS, c, nice_ticks, points
from handeye.result import Calibration

__all__ = ["VIEWER_JS", "scene_data", "scene_section", "static_view"]

Array = NDArray[np.float64]

#: The initial view (degrees): from the front left, a little above.
AZIMUTH_DEG, ELEVATION_DEG = -55.0, 24.0
#: Axis lengths as fractions of the scene's size: fixed frames, and frames at each pose.
FIXED_AXIS, POSE_AXIS = 0.14, 0.055
#: Beyond this many poses their triads shrink (as (CROWD / n) ** 0.35), so that clouds stay legible.
CROWD = 20
#: The gripper's path through the poses is drawn up to this many poses (a web beyond).
PATH_UP_TO = 40
#: Beyond this many poses the view draws a sample of them (:func:`shown_poses`).
SCENE_POSES = 500
#: Opacity of the gripper triads (the camera or target triads at each pose are drawn opaque).
GRIPPER_OPACITY = 0.5
#: Static view size (SVG user units).
VIEW_W, VIEW_H = 1100, 600


def _frame_rows(T: Array) -> list[list[float]]:
    """Per transform (n, 4, 4): origin (mm, to 0.1) and rotation (row-major, to 0.001), 12
    numbers."""
    t = np.round(1e3 * T[:, :3, 3], 1)
    R = np.round(T[:, :3, :3].reshape(-1, 9), 3)
    return np.concatenate([t, R], axis=1).tolist()


def scene_data(calibration: Calibration) -> dict[str, Any] | None:
    """The JSON description of the view, or None when the calibration has no poses."""
    G, T = calibration.T_base_gripper, calibration.T_cam_target
    if G is None or T is None:
        return None
    shown = shown_poses(calibration.inliers)
    G, T, inliers = G[shown], T[shown], calibration.inliers[shown]
    f, X, Y = calibration.frames, calibration.X, calibration.Y
    if calibration.setup == "eye-in-hand":
        fixed = [(f.base, np.eye(4)), (f.target, Y)]
        moving_name, seen = f.camera, G @ X @ T
    else:
        fixed = [(f.base, np.eye(4)), (f.camera, Y)]
        moving_name, seen = f.target, Y[None] @ T
    moving = G @ X
    origins = np.concatenate([G[:, :3, 3], moving[:, :3, 3], [Y[:3, 3], np.zeros(3)]])
    size = 1e3 * float(np.max(np.ptp(origins, axis=0)))
    size = max(size, 1e3 * float(np.max(np.linalg.norm(origins, axis=1))), 1.0)
    crowd = min(1.0, (CROWD / len(G)) ** 0.35)
    return {
        "view": {"azimuth": AZIMUTH_DEG, "elevation": ELEVATION_DEG},
        "axis": {
            "fixed": round(FIXED_AXIS * size, 1),
            "pose": round(POSE_AXIS * crowd * size, 1),
            "gripperOpacity": GRIPPER_OPACITY,
        },
        "fixed": [{"name": name, "T": _frame_rows(M[None])[0]} for name, M in fixed],
        "gripper": _frame_rows(G),
        "moving": _frame_rows(moving),
        "names": {"gripper": f.gripper, "moving": moving_name},
        "seen": np.round(1e3 * seen[:, :3, 3], 1).tolist(),
        "outliers": np.flatnonzero(~inliers).tolist(),
        "shown": {"poses": len(shown), "of": len(calibration.inliers)},
        "path": len(G) <= PATH_UP_TO,
        "grid": _grid(origins),
    }


def shown_poses(inliers: NDArray[np.bool_]) -> NDArray[np.int64]:
    """The poses drawn: every pose up to ``SCENE_POSES``; beyond, ``SCENE_POSES`` evenly spaced
    ones and up to ``SCENE_POSES`` outliers (evenly spaced among them), in order."""
    n = len(inliers)
    if n <= SCENE_POSES:
        return np.arange(n)
    outliers = np.flatnonzero(~inliers)
    picked = outliers[spaced_indices(len(outliers), SCENE_POSES)] if len(outliers) else outliers
    return np.union1d(spaced_indices(n, SCENE_POSES), picked)


def _grid(origins: Array) -> dict[str, float]:
    """A square grid on the base's xy plane (mm) under every frame, on a round step."""
    xy = 1e3 * origins[:, :2]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    span = float(np.max(hi - lo)) * 1.15 + 1.0
    step = nice_ticks(span, 8)[1]
    centre = (lo + hi) / 2
    half = step * np.ceil(span / 2 / step)
    x0, y0 = (np.floor((centre - half) / step) * step).tolist()
    count = round(float(2 * half / step)) + 1
    return {"x0": x0, "y0": y0, "step": step, "count": count}


def _basis(az_deg: float, el_deg: float) -> tuple[Array, Array, Array]:
    az, el = np.radians(az_deg), np.radians(el_deg)
    r = np.array([-np.sin(az), np.cos(az), 0.0])
    u = np.array([-np.sin(el) * np.cos(az), -np.sin(el) * np.sin(az), np.cos(el)])
    return r, u, np.cross(r, u)


Segment = tuple[Array, Array, str, float, float]


def _segments(data: dict[str, Any]) -> list[Segment]:
    """World segments (start, end, colour, width, opacity) of every triad and link."""
    out: list[Segment] = []
    axis = data["axis"]

    def triad(row: list[float], length: float, width: float, opacity: float = 1.0) -> None:
        o = np.asarray(row[:3])
        R = np.asarray(row[3:]).reshape(3, 3)
        for k in range(3):
            out.append((o, o + length * R[:, k], AXIS_COLOURS[k], width, opacity))

    for g, m in zip(data["gripper"], data["moving"], strict=True):
        out.append((np.asarray(g[:3]), np.asarray(m[:3]), "#9aa3ad", 0.8, 1.0))
        triad(g, axis["pose"], 1.1, axis["gripperOpacity"])
        triad(m, axis["pose"], 1.3)
    for frame in data["fixed"]:
        triad(frame["T"], axis["fixed"], 3.0)
    return out


def _move_line(pairs: list[tuple[tuple[float, float], tuple[float, float]]]) -> str:
    """Path data ``M x y L x y ...`` of separate segments."""
    return "".join(f"M{c(a[0])} {c(a[1])}L{c(b[0])} {c(b[1])}" for a, b in pairs)


def static_view(data: dict[str, Any]) -> str:
    """The initial view as an SVG projection (no script needed).

    The frames at each pose are drawn as one path per style (colour, width, opacity): compact
    for a thousand poses; the fixed frames go on top, nearest last.
    """
    r, u, d = _basis(data["view"]["azimuth"], data["view"]["elevation"])
    segs = _segments(data)
    grid = data["grid"]
    g0, g1 = (grid["x0"], grid["y0"]), grid["step"] * (grid["count"] - 1)
    corners = np.array([[g0[0] + a, g0[1] + b, 0.0] for a in (0, g1) for b in (0, g1)])
    every = np.concatenate([np.array([p for s in segs for p in s[:2]]), corners])
    sx, sy = every @ r, every @ u
    scale = 0.92 * min(VIEW_W / np.ptp(sx), VIEW_H / np.ptp(sy))
    cx, cy = (sx.max() + sx.min()) / 2, (sy.max() + sy.min()) / 2

    def screen(p: Array) -> tuple[float, float]:
        return (VIEW_W / 2 + scale * (p @ r - cx), VIEW_H / 2 - scale * (p @ u - cy))

    parts = [
        f'<svg class="scene-static" viewBox="0 0 {VIEW_W} {VIEW_H}" role="img" '
        f'aria-label="robot, camera and target frames (static view)">'
    ]
    ground = []
    for k in range(grid["count"]):  # grid lines along x and along y
        a, b = g0[0] + k * grid["step"], g0[1] + k * grid["step"]
        for p, q in (((a, g0[1]), (a, g0[1] + g1)), ((g0[0], b), (g0[0] + g1, b))):
            ground.append((screen(np.array([*p, 0.0])), screen(np.array([*q, 0.0]))))
    parts.append(f'<path class="ground" d="{_move_line(ground)}"/>')
    if data["path"]:
        path = points(screen(np.asarray(g[:3])) for g in data["gripper"])
        parts.append(f'<polyline class="path" points="{path}"/>')
    n_fixed = 3 * len(data["fixed"])
    styles: dict[tuple[str, float, float], list[Any]] = {}
    for a, b, colour, width, opacity in segs[: len(segs) - n_fixed]:
        styles.setdefault((colour, width, opacity), []).append((screen(a), screen(b)))
    for (colour, width, opacity), pairs in styles.items():
        fade = "" if opacity == 1.0 else f' stroke-opacity="{opacity}"'
        parts.append(
            f'<path d="{_move_line(pairs)}" stroke="{colour}" stroke-width="{width}"{fade}/>'
        )
    fixed = segs[len(segs) - n_fixed :]
    for a, b, colour, width, _ in sorted(fixed, key=lambda s: float((s[0] + s[1]) @ d)):
        (x1, y1), (x2, y2) = screen(a), screen(b)
        parts.append(
            f'<line x1="{c(x1)}" y1="{c(y1)}" x2="{c(x2)}" y2="{c(y2)}" stroke="{colour}" '
            f'stroke-width="{width}"/>'
        )
    outliers = set(data["outliers"])
    for kind, keep in (("seen", False), ("seen outlier", True)):
        marks = [
            screen(np.asarray(p)) for i, p in enumerate(data["seen"]) if (i in outliers) == keep
        ]
        if marks:
            parts.append(
                f'<path class="{kind}" d="{"".join(f"M{c(x)} {c(y)}h0" for x, y in marks)}"/>'
            )
    for i in sorted(outliers):
        x, y = screen(np.asarray(data["gripper"][i][:3]))
        parts.append(f'<circle class="outlier-ring" cx="{c(x)}" cy="{c(y)}" r="7"/>')
    for frame in data["fixed"]:
        x, y = screen(np.asarray(frame["T"][:3]))
        parts.append(
            f'<text class="frame-label" x="{c(x - 8)}" y="{c(y + 18)}" text-anchor="end">'
            f"{esc(frame['name'])}</text>"
        )
    parts.append("</svg>")
    return "".join(parts)


def scene_section(calibration: Calibration) -> str:
    """The card with the interactive view, its static fallback and the legend."""
    data = scene_data(calibration)
    if data is None:
        return (
            '<section class="card" id="scene"><h2>Robot, camera and target</h2>'
            '<p class="muted">This calibration does not carry its poses, so there is no 3-D view.'
            "</p></section>"
        )
    names = data["names"]
    fixed = " and ".join(f"<b>{esc(f['name'])}</b>" for f in data["fixed"])
    return f"""
<section class="card" id="scene">
  <h2>Robot, camera and target</h2>
  <div class="scene-toolbar" hidden>
    <button type="button" data-view="reset">Reset view</button>
    <button type="button" data-view="top">Top</button>
    <button type="button" data-view="front">Front</button>
    <button type="button" data-view="side">Side</button>
    <span class="hint">drag to rotate, wheel to zoom, shift-drag to pan, double-click to reset
    </span>
  </div>
  <figure class="scene" id="scene-figure">
    {static_view(data)}
  </figure>
  <ul class="legend scene-legend">
    <li><span class="sw" style="background:{AXIS_COLOURS[0]}"></span>x
      <span class="sw" style="background:{AXIS_COLOURS[1]}"></span>y
      <span class="sw" style="background:{AXIS_COLOURS[2]}"></span>z</li>
    <li>large triads: {fixed} (fixed)</li>
    <li>small triads: <b>{esc(names["moving"])}</b> and, paler, <b>{esc(names["gripper"])}</b>
      at each pose, joined by a grey line</li>
    <li><span class="dot"></span>target origin as the camera measured it</li>
    <li><span class="dot outlier"></span><span class="ring"></span>outlier poses</li>
    <li>base frame, millimetres; grid step {c(data["grid"]["step"])} mm on the base xy plane</li>
    {_sample_note(data["shown"])}
  </ul>
  <script type="application/json" id="scene-data">{script_json(data)}</script>
</section>"""


def _sample_note(shown: dict[str, int]) -> str:
    """The legend's line on a sample of the poses ("" when every pose is drawn)."""
    if shown["poses"] == shown["of"]:
        return ""
    return (
        f"<li>{shown['poses']} of the {shown['of']} poses drawn (evenly spaced, and the "
        "outliers)</li>"
    )


#: The interactive view: reads ``#scene-data`` and draws on a canvas placed over the static SVG.
VIEWER_JS = r"""
(function () {
  "use strict";
  var source = document.getElementById("scene-data");
  var figure = document.getElementById("scene-figure");
  if (!source || !figure || !window.HTMLCanvasElement) { return; }
  var S = JSON.parse(source.textContent);
  var canvas = document.createElement("canvas");
  canvas.className = "scene-canvas";
  canvas.setAttribute("role", "img");
  canvas.setAttribute("aria-label", "robot, camera and target frames (interactive view)");
  var ctx = canvas.getContext("2d");
  if (!ctx) { return; }
  figure.appendChild(canvas);
  figure.classList.add("interactive");
  var toolbar = document.querySelector("#scene .scene-toolbar");
  if (toolbar) { toolbar.hidden = false; }

  var DEG = Math.PI / 180, AXIS = ["#d62728", "#2ca02c", "#1f6fd1"];
  var PRESETS = {
    reset: [S.view.azimuth, S.view.elevation], top: [-90, 89.9],
    front: [0, 0], side: [-90, 0]
  };
  var view = { az: S.view.azimuth, el: S.view.elevation, zoom: 1, px: 0, py: 0 };
  var outliers = {};
  S.outliers.forEach(function (i) { outliers[i] = true; });

  var segs = [], dots = [], rings = [], labels = [], ground = [], path = [];
  function add(a, b, colour, width, alpha) {
    segs.push({ a: a, b: b, c: colour, w: width, o: alpha });
  }
  function triad(f, len, width, alpha) {
    var o = [f[0], f[1], f[2]];
    for (var k = 0; k < 3; k++) {
      add(o, [o[0] + len * f[3 + k], o[1] + len * f[6 + k], o[2] + len * f[9 + k]],
          AXIS[k], width, alpha);
    }
  }
  S.gripper.forEach(function (g, i) {
    var m = S.moving[i];
    add([g[0], g[1], g[2]], [m[0], m[1], m[2]], "#9aa3ad", 0.8, 1);
    triad(g, S.axis.pose, 1.1, S.axis.gripperOpacity);
    triad(m, S.axis.pose, 1.3, 1);
    if (S.path) { path.push([g[0], g[1], g[2]]); }
    if (outliers[i]) { rings.push([g[0], g[1], g[2]]); }
  });
  S.fixed.forEach(function (f) {
    triad(f.T, S.axis.fixed, 3, 1);
    labels.push({ p: [f.T[0], f.T[1], f.T[2]], text: f.name });
  });
  S.seen.forEach(function (p, i) { dots.push({ p: p, out: !!outliers[i] }); });
  var G = S.grid, span = G.step * (G.count - 1);
  for (var k = 0; k < G.count; k++) {
    var a = G.x0 + k * G.step, b = G.y0 + k * G.step;
    ground.push([[a, G.y0, 0], [a, G.y0 + span, 0]]);
    ground.push([[G.x0, b, 0], [G.x0 + span, b, 0]]);
  }

  function basis() {
    var az = view.az * DEG, el = view.el * DEG;
    var r = [-Math.sin(az), Math.cos(az), 0];
    var u = [-Math.sin(el) * Math.cos(az), -Math.sin(el) * Math.sin(az), Math.cos(el)];
    var d = [r[1] * u[2] - r[2] * u[1], r[2] * u[0] - r[0] * u[2], r[0] * u[1] - r[1] * u[0]];
    return { r: r, u: u, d: d };
  }
  function dot3(p, q) { return p[0] * q[0] + p[1] * q[1] + p[2] * q[2]; }

  // the initial fit (tight, as the static view) sets the scale; rotating keeps it
  var fit = (function () {
    var B = basis(), xs = [], ys = [];
    segs.forEach(function (s) { [s.a, s.b].forEach(function (p) {
      xs.push(dot3(p, B.r)); ys.push(dot3(p, B.u)); }); });
    ground.forEach(function (l) { l.forEach(function (p) {
      xs.push(dot3(p, B.r)); ys.push(dot3(p, B.u)); }); });
    var x0 = Math.min.apply(null, xs), x1 = Math.max.apply(null, xs);
    var y0 = Math.min.apply(null, ys), y1 = Math.max.apply(null, ys);
    var mid = [(x0 + x1) / 2, (y0 + y1) / 2];
    // the centre in the world: the point that projects to mid at the initial view
    var centre = [0, 1, 2].map(function (j) { return mid[0] * B.r[j] + mid[1] * B.u[j]; });
    var along = (function () {
      var s = 0; segs.forEach(function (g) { s += dot3(g.a, B.d); }); return s / segs.length;
    })();
    centre = [0, 1, 2].map(function (j) { return centre[j] + along * B.d[j]; });
    return { w: Math.max(x1 - x0, 1e-9), h: Math.max(y1 - y0, 1e-9), centre: centre };
  })();

  var width = 0, height = 0, scale = 1, B = basis(), pending = false;
  function project(p) {
    var q = [p[0] - fit.centre[0], p[1] - fit.centre[1], p[2] - fit.centre[2]];
    return [width / 2 + view.px + scale * dot3(q, B.r),
            height / 2 + view.py - scale * dot3(q, B.u), dot3(q, B.d)];
  }
  function resize() {
    var rect = canvas.getBoundingClientRect(), dpr = window.devicePixelRatio || 1;
    width = rect.width; height = rect.height;
    canvas.width = Math.round(width * dpr); canvas.height = Math.round(height * dpr);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  }
  function draw() {
    pending = false;
    if (!width) { resize(); }
    B = basis();
    scale = 0.92 * Math.min(width / fit.w, height / fit.h) * view.zoom;
    ctx.clearRect(0, 0, width, height);
    ctx.lineCap = "round";
    ctx.strokeStyle = "#e3e7ec"; ctx.lineWidth = 1;
    ctx.beginPath();
    ground.forEach(function (l) {
      var a = project(l[0]), b = project(l[1]);
      ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]);
    });
    ctx.stroke();
    ctx.strokeStyle = "rgba(90,100,115,0.35)"; ctx.setLineDash([3, 3]);
    ctx.beginPath();
    path.forEach(function (p, i) {
      var s = project(p);
      if (i) { ctx.lineTo(s[0], s[1]); } else { ctx.moveTo(s[0], s[1]); }
    });
    ctx.stroke(); ctx.setLineDash([]);
    var items = segs.map(function (s) {
      var a = project(s.a), b = project(s.b);
      return { a: a, b: b, z: a[2] + b[2], c: s.c, w: s.w, o: s.o };
    });
    items.sort(function (p, q) { return p.z - q.z; });
    items.forEach(function (s) {
      ctx.globalAlpha = s.o; ctx.strokeStyle = s.c; ctx.lineWidth = s.w;
      ctx.beginPath(); ctx.moveTo(s.a[0], s.a[1]); ctx.lineTo(s.b[0], s.b[1]); ctx.stroke();
    });
    ctx.globalAlpha = 1;
    dots.forEach(function (d) {
      var s = project(d.p);
      ctx.fillStyle = d.out ? "#e8710a" : "rgba(60,70,85,0.55)";
      ctx.beginPath(); ctx.arc(s[0], s[1], d.out ? 3 : 2, 0, 2 * Math.PI); ctx.fill();
    });
    ctx.strokeStyle = "#e8710a"; ctx.lineWidth = 1.5;
    rings.forEach(function (p) {
      var s = project(p);
      ctx.beginPath(); ctx.arc(s[0], s[1], 7, 0, 2 * Math.PI); ctx.stroke();
    });
    ctx.fillStyle = "#1d2430"; ctx.textAlign = "right";
    ctx.font = "600 13px system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif";
    labels.forEach(function (l) {
      var s = project(l.p);
      ctx.fillText(l.text, s[0] - 8, s[1] + 18);
    });
  }
  function redraw() {
    if (!pending) { pending = true; window.requestAnimationFrame(draw); }
  }
  function setView(name) {
    var p = PRESETS[name];
    if (!p) { return; }
    view.az = p[0]; view.el = p[1];
    if (name === "reset") { view.zoom = 1; view.px = 0; view.py = 0; }
    redraw();
  }

  var drag = null;
  canvas.addEventListener("pointerdown", function (e) {
    drag = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button !== 0 };
    try { canvas.setPointerCapture(e.pointerId); } catch (err) { /* not an active pointer */ }
    e.preventDefault();
  });
  canvas.addEventListener("pointermove", function (e) {
    if (!drag) { return; }
    var dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) { view.px += dx; view.py += dy; }
    else {
      view.az -= 0.4 * dx;
      view.el = Math.max(-89.9, Math.min(89.9, view.el + 0.4 * dy));
    }
    redraw();
  });
  function release() { drag = null; }
  canvas.addEventListener("pointerup", release);
  canvas.addEventListener("pointercancel", release);
  canvas.addEventListener("wheel", function (e) {  // zoom about the point under the cursor
    e.preventDefault();
    var zoom = Math.max(0.2, Math.min(40, view.zoom * Math.exp(-0.0015 * e.deltaY)));
    var rect = canvas.getBoundingClientRect(), f = zoom / view.zoom;
    var mx = e.clientX - rect.left - width / 2, my = e.clientY - rect.top - height / 2;
    view.px = mx - f * (mx - view.px); view.py = my - f * (my - view.py);
    view.zoom = zoom;
    redraw();
  }, { passive: false });
  canvas.addEventListener("dblclick", function () { setView("reset"); });
  canvas.addEventListener("contextmenu", function (e) { e.preventDefault(); });
  if (toolbar) {
    toolbar.addEventListener("click", function (e) {
      var name = e.target && e.target.getAttribute && e.target.getAttribute("data-view");
      if (name) { setView(name); }
    });
  }
  window.addEventListener("resize", function () { resize(); redraw(); });
  resize();
  draw();
})();
"""
