"""The HTML report: contents, escaping, atomic writes, size, and the page in headless Chromium
(no JavaScript errors, a screenshot that shows charts, frames and images)."""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import os
import re
import struct
import time
import zlib
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

import handeye
import handeye.io.files
from browser import Browser, decode_png, find_chromium
from handeye.geometry import matrix_from_rotvec, transform_from, transform_inverse
from handeye.report import render_report, write_report
from handeye.report.images import png_size
from handeye.report.markup import number, script_json
from handeye.sim import Noise, add_noise, simulate

MAX_BYTES = 5 * 1024 * 1024
WHEN = dt.datetime(2025, 1, 2, 3, 4, tzinfo=dt.timezone.utc)


def unchecked_frames(**names):
    """Frames with names the constructor refuses (it checks them): the report escapes them
    all the same (defence in depth)."""
    frames = object.__new__(handeye.Frames)
    for key, value in names.items():
        object.__setattr__(frames, key, value)
    return frames


HOSTILE = unchecked_frames(
    base="<script>alert('base')</script>",
    gripper="tool0 & <b>flange</b>",
    camera='"cam" </script><img src=x onerror=alert(1)>',
    target="board<!--",
)


# data -----------------------------------------------------------------------------------------


def calibrated(n=20, setup="eye-in-hand", seed=1, outliers=0.0, **kwargs):
    d = simulate(n, setup=setup, rng=seed, outlier_fraction=outliers)
    return handeye.calibrate(d.T_base_gripper, d.T_cam_target, setup=setup, **kwargs)


def planar(n=12, seed=0):
    """Eye-in-hand poses that all rotate about parallel vertical axes: X's offset along the axis
    is not determined."""
    rng = np.random.default_rng(seed)
    truth = simulate(n, rng=seed)
    angles = rng.uniform(-1.5, 1.5, n)
    R = matrix_from_rotvec(np.outer(angles, [0, 0, 1.0])) @ matrix_from_rotvec([0.3, -0.2, 0])
    t = np.column_stack([rng.uniform(0.3, 0.7, n), rng.uniform(-0.3, 0.3, n), np.full(n, 0.4)])
    G = transform_from(R, t)
    C = transform_inverse(truth.X) @ transform_inverse(G) @ truth.Y
    return handeye.calibrate(add_noise(G, 1e-4, 1e-4, rng), add_noise(C, 1e-3, 1e-3, rng))


def hostile(n=12, seed=5):
    """A calibration whose frame names are HTML and script fragments."""
    d = simulate(n, rng=seed)
    return handeye.calibrate(d.T_base_gripper, d.T_cam_target, frames=HOSTILE)


def png_bytes(width, height, pixel):
    """A small RGB PNG (filter 0 on every row) whose pixel (x, y) is ``pixel(x, y)``."""
    raw = b"".join(
        b"\0" + bytes(v for x in range(width) for v in pixel(x, y)) for y in range(height)
    )

    def chunk(kind, body):
        return (
            struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
        )

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(raw))
        + chunk(b"IEND", b"")
    )


def board_images(k=3):
    """Image entries: a grey gradient 80x60 thumbnail of a 640x480 image, a 4x3 grid of corners
    detected, and predicted 1-3 px off; the last one unused, without a picture."""
    import base64

    png = base64.b64encode(png_bytes(80, 60, lambda x, y: (90 + 2 * y,) * 3)).decode()
    gx, gy = np.meshgrid(np.linspace(160, 480, 4), np.linspace(140, 340, 3))
    detected = np.column_stack([gx.ravel(), gy.ravel()])
    out = []
    for i in range(k):
        used = i < k - 1
        out.append(
            {
                "name": f"img_{i:02d}<&>.png",
                "used": used,
                "png_base64": png if used else None,
                "detected": detected.tolist(),
                "predicted": (detected + np.array([1.0 + i, -2.0])).tolist() if used else [],
                "rms_px": 1.2 + 0.5 * i if used else None,
                "reason": None if used else "board not found <partial> & blurred",
                "size": [640, 480],
            }
        )
    return out


INTRINSICS = {
    "K": [[612.5, 0.0, 320.25], [0.0, 611.75, 240.5], [0.0, 0.0, 1.0]],
    "dist": [0.1, -0.05, 0.001, 0.0, 0.002],
    "image_size": [640, 480],
}
REPROJECTION = {"rms": 1.45, "per_image": [1.2, 1.7, None]}


# a small view of the HTML -----------------------------------------------------------------------


class Elements(HTMLParser):
    """Start tags (name, attributes) in order, and the text inside each element with an id."""

    def __init__(self, text):
        super().__init__(convert_charrefs=True)
        self.tags, self.text, self._open = [], {}, []
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.append((tag, attrs))
        if tag not in ("br", "meta", "img", "input", "link", "hr"):
            self._open.append((tag, attrs.get("id")))

    def handle_endtag(self, tag):
        while self._open:
            name, _ = self._open.pop()
            if name == tag:
                break

    def handle_data(self, data):
        for _, ident in self._open:
            if ident:
                self.text[ident] = self.text.get(ident, "") + data

    def find(self, tag, **attrs):
        return [
            a for t, a in self.tags if t == tag and all(a.get(k) == v for k, v in attrs.items())
        ]


def section(html, ident):
    """The HTML of ``<section ... id="ident">`` up to its end."""
    start = html.index(f'id="{ident}"')
    return html[start : html.index("</section>", start)]


def verdict_of(html):
    """The HTML of the verdict banner."""
    return html[html.index('class="verdict') : html.index('id="result"')]


# contents ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
def test_the_page_shows_the_numbers_of_the_json_result(setup):
    cal = calibrated(setup=setup)
    html, out = render_report(cal, generated=WHEN), cal.to_dict()
    for label in ("X", "Y"):
        block, card = out[label], section(html, f"transform-{label}")
        for row in block["matrix"]:
            for v in row:
                assert f"<td>{number(v, 6)}</td>" in card
        t_mm = "[" + ", ".join(number(1e3 * v, 3) for v in block["translation_m"]) + "]"
        q = "[" + ", ".join(number(v, 6) for v in block["quaternion_wxyz"]) + "]"
        sd = "[" + ", ".join(number(v, 3) for v in block["std_translation_mm"]) + "]"
        assert t_mm in card and q in card and sd in card
        # the full-precision block is the contract's, to the last digit
        assert repr(block["matrix"][0][3]) in card
        assert f"T_{block['parent']}_{block['child']}" in card
    header = html[: html.index('id="result"')]
    for word in (setup, "auto", f"{int(cal.inliers.sum())} inliers of 20", "0.1.0", "2025-01-02"):
        assert word in header


@pytest.mark.parametrize("outliers", [0.0, 0.2])
def test_one_bar_per_pose_and_outliers_in_their_own_colour(outliers):
    cal = calibrated(n=25, seed=3, outliers=outliers)
    html = render_report(cal)
    outlier_set = set(np.flatnonzero(~cal.inliers).tolist())
    assert bool(outlier_set) == (outliers > 0)
    for quantity in ("rotation_deg", "translation_mm"):
        figure = html[html.index(f'data-quantity="{quantity}"') :]
        figure = figure[: figure.index("</figure>")]
        bars = re.findall(r'<rect class="bar (inlier|outlier)" data-index="(\d+)"', figure)
        assert [int(i) for _, i in bars] == list(range(25))
        assert {int(i) for kind, i in bars if kind == "outlier"} == outlier_set
        assert 'class="band"' in figure and 'class="rms"' in figure
        values = cal.to_dict()["residuals"][quantity]["per_pose"]
        unit = quantity.split("_")[1]
        digits = 4 if unit == "deg" else 3
        assert f"<title>pose 7: {number(values[7], digits)} {unit}" in figure


def test_outliers_are_listed_with_their_reason():
    cal = calibrated(n=20, seed=1, outliers=0.2)
    d = cal.diagnostics
    assert d["outliers"] and set(d["congruence_outliers"]) <= set(d["outliers"])
    diag = section(render_report(cal), "diagnostics")
    assert f"{len(d['outliers'])} of 20 poses set aside as outliers" in diag
    assert diag.count("screw-congruence pre-filter") == len(d["congruence_outliers"])
    assert "What to do:" in diag


def test_noise_band_follows_the_noise_model():
    from handeye.report.residuals import expected_band

    cal = calibrated(n=30, seed=2)
    band = expected_band(cal)
    assert band is not None
    # about 95% of the (correct) poses lie inside their bound, and the bound exceeds the RMS
    inside = np.mean(cal.residuals.translation_mm <= band.translation_mm)
    assert 0.8 <= inside <= 1.0
    assert np.all(band.translation_mm > band.expected_translation_mm)
    no_noise = calibrated(n=30, seed=2, method="daniilidis")
    assert expected_band(no_noise) is None
    assert 'class="band"' not in render_report(no_noise)


def test_degenerate_motion_shows_not_determined_with_the_reason():
    cal = planar()
    out = cal.to_dict()
    assert out["X"]["std_translation_mm"] is None and out["X"]["std_rotation_deg"] is not None
    html = render_report(cal)
    card = section(html, "transform-X")
    assert "not determined" in card and "translation along the rotation axis" in card
    verdict = verdict_of(html)
    assert "Check before use: Part of X is not determined" in verdict
    assert "problem" in verdict.split('"')[1]
    assert "What to do:" in section(html, "diagnostics")


def test_closed_form_says_there_is_no_uncertainty():
    html = render_report(calibrated(method="daniilidis"))
    assert "method daniilidis gives no uncertainty" in section(html, "transform-X")
    assert "Closed-form calibration (method daniilidis)" in html
    assert "The convention doctor did not run" in html


def test_verdict_of_a_good_calibration():
    verdict = verdict_of(render_report(calibrated(n=40, seed=4)))
    assert "Good calibration" in verdict
    assert re.search(r"X \(T_gripper_camera\) known to 0\.0\d\d deg / 0\.\d\d mm", verdict)


def test_eye_to_hand_verdict_is_about_the_camera_in_the_base():
    verdict = verdict_of(render_report(calibrated(setup="eye-to-hand")))
    assert "Y (T_base_camera) known to" in verdict


def test_given_noise_levels_are_checked_against_the_residuals():
    d = simulate(20, rng=1)
    right = handeye.NoiseModel.from_degrees_mm(0.02, 0.2, 0.1, 1.0)  # the simulated levels
    html = render_report(handeye.calibrate(d.T_base_gripper, d.T_cam_target, noise=right))
    assert "Noise levels given" in html and "larger than they predict" not in html
    small = handeye.NoiseModel.from_degrees_mm(0.006, 0.06, 0.03, 0.3)
    cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target, noise=small)
    html = render_report(cal)
    noise = html[html.index('id="diag-noise"') :]
    ratios = [
        float(v) for v in re.findall(r"residuals are ([\d.]+) \(rotation\) and ([\d.]+)", noise)[0]
    ]
    assert all(2.5 < r < 4.5 for r in ratios), ratios  # the levels are 3.3 times too small
    assert "but the residuals are larger than they predict" in noise
    assert "the given noise levels are too small" in html  # most poses fail the inlier test


def test_applied_convention_fixes_are_warnings_not_problems():
    d = simulate(20, rng=1)
    G = transform_inverse(d.T_base_gripper)
    html = render_report(handeye.calibrate(G, d.T_cam_target, fix_conventions=True))
    doctor = html[html.index('id="diag-doctor"') :]
    assert "Convention: robot-inverted (fixed automatically)" in doctor
    assert "Usable, with warnings: Convention: robot-inverted" in verdict_of(html)
    assert "applied fix for robot-inverted" in section(html, "diagnostics")


def test_a_fit_that_did_not_converge_is_a_problem():
    cal = calibrated()
    assert cal.refinement is not None
    ml = dataclasses.replace(cal.refinement, converged=False, message="max iter")
    cal = dataclasses.replace(cal, refinement=ml)
    html = render_report(cal)
    assert "Check before use: Maximum likelihood did not converge" in verdict_of(html)
    assert "try a robust loss" in html


def test_an_imprecise_calibration_says_how_to_improve_it():
    d = simulate(8, rng=3, spread_deg=5, noise=Noise(0.1, 1.0, 0.5, 5.0))
    html = render_report(handeye.calibrate(d.T_base_gripper, d.T_cam_target))
    verdict = verdict_of(html)
    assert "The hand-eye transform is imprecise" in verdict and "larger rotations" in verdict


def test_hostile_frame_and_file_names_are_escaped():
    cal = hostile()
    images = board_images()
    html = render_report(cal, images=images, title="<h1>&title")
    for raw in (*dataclasses.astuple(HOSTILE), images[0]["name"], images[-1]["reason"]):
        assert raw not in html
    page = Elements(html)
    # nothing from the names became markup: the only scripts, images and bold tags are ours
    assert [a.get("type") for a in page.find("script")] == ["application/json", None]
    assert page.find("img") == [] and page.find("b", onerror="alert(1)") == []
    data = json.loads(page.text["scene-data"])
    assert [f["name"] for f in data["fixed"]] == [HOSTILE.base, HOSTILE.target]
    assert data["names"] == {"gripper": HOSTILE.gripper, "moving": HOSTILE.camera}
    assert page.text["transform-X"].count(f"T_{HOSTILE.gripper}_{HOSTILE.camera}") == 1
    assert "<title>&lt;h1&gt;&amp;title</title>" in html
    assert "<h1>&lt;h1&gt;&amp;title</h1>" in html


def test_script_json_cannot_close_its_script():
    text = script_json({"a": "</script><!-- & \u2028"})
    assert "<" not in text and ">" not in text and "&" not in text and "\u2028" not in text
    assert json.loads(text) == {"a": "</script><!-- & \u2028"}


class WithImageFields:
    """A result from images, as the report sees it: a Calibration and a JSON with the camera."""

    def __init__(self, calibration):
        self.calibration = calibration
        self.final_fit = calibration.final_fit
        self.corner_refinement = None

    def to_dict(self):
        return {
            **self.calibration.to_dict(),
            "intrinsics": INTRINSICS,
            "reprojection_px": REPROJECTION,
        }


def test_images_intrinsics_and_reprojection():
    cal = calibrated(n=12, seed=6)
    images = board_images()
    html = render_report(cal, images=images, intrinsics=INTRINSICS, reprojection_px=REPROJECTION)
    grid = section(html, "images")
    assert grid.count('<figure class="image') == 3 and grid.count("image unused") == 1
    assert grid.count("data:image/png;base64,") == 2
    assert grid.count('stroke="#12a150"') == 3 * 12  # detected corners, all images
    assert grid.count('stroke="#d6249f"') == 2 * 12  # predicted corners of the used ones
    assert 'viewBox="0 0 640 480"' in grid  # the corners' frame, not the thumbnail's
    for text in ("612.50, 611.75", "320.25, 240.50", "640 x 480", "1.450 px RMS", "not used"):
        assert text in grid
    assert len(re.findall(r'class="bar (?:inlier|outlier)" data-index', grid)) == 2
    # the same from the result's JSON, where an image pipeline puts them
    again = render_report(WithImageFields(cal), images=images)
    assert "612.50, 611.75" in again and "1.450 px RMS" in again
    assert 'id="images"' not in render_report(cal)


def test_png_size_and_broken_images():
    assert png_size(png_bytes(7, 5, lambda x, y: (0, 0, 0))) == (7, 5)
    assert png_size(b"GIF89a........................") is None
    image = {**board_images()[0], "png_base64": "not base64 at all!"}
    html = render_report(calibrated(n=8, seed=7), images=[image])
    assert "no image embedded" in html and "data:image/png" not in html


def test_self_contained():
    html = render_report(calibrated(), images=board_images())
    assert "<link" not in html and "@import" not in html and "url(" not in html
    for value in re.findall(r'(?:src|href)="([^"]*)"', html):
        assert value.startswith(("#", "data:image/png;base64,")), value


def test_without_poses_the_view_says_so():
    cal = dataclasses.replace(calibrated(), T_base_gripper=None, T_cam_target=None)
    html = render_report(cal)
    assert "does not carry its poses" in html and 'class="band"' not in html


# files ----------------------------------------------------------------------------------------


def test_write_report_is_atomic(tmp_path, monkeypatch):
    cal = calibrated(n=10)
    target = tmp_path / "report.html"
    write_report(target, cal, title="first")
    first = target.read_bytes()
    assert first.startswith(b"<!DOCTYPE html>") and first.rstrip().endswith(b"</html>")

    class Full:
        """A stream that takes half the text and then fails, like a full disk."""

        def __init__(self, fd, mode):
            self.stream = open(fd, mode)  # noqa: SIM115 - closed by __exit__

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.stream.close()

        def write(self, data):
            self.stream.write(data[: len(data) // 2])
            self.stream.flush()
            raise OSError(28, "No space left on device")

    monkeypatch.setattr(handeye.io.files.os, "fdopen", Full)
    with pytest.raises(handeye.InputError, match="No space left on device"):
        write_report(target, cal, title="second")
    assert target.read_bytes() == first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html"]
    # a new file that fails is not created at all
    with pytest.raises(handeye.InputError):
        write_report(tmp_path / "new.html", cal)
    assert not (tmp_path / "new.html").exists()
    monkeypatch.undo()
    write_report(target, cal, title="second")
    assert b"<title>second</title>" in target.read_bytes()


@pytest.mark.parametrize("n", [100, 1000])
def test_size_stays_small(n):
    cal = calibrated(n=n, seed=8, outliers=0.05)
    start = time.perf_counter()
    html = render_report(cal)
    seconds = time.perf_counter() - start
    size = len(html.encode("utf-8"))
    print(f"report for {n} poses: {size / 1e3:.0f} kB, rendered in {seconds:.2f} s")
    assert size < (MAX_BYTES / 10 if n == 100 else MAX_BYTES)
    assert seconds < 5.0


# the page in a browser ------------------------------------------------------------------------

needs_chromium = pytest.mark.skipif(
    find_chromium() is None,
    reason="chromium not installed (apt-get install -y chromium); CI installs it",
)

AXIS_RGB = {"red": (214, 39, 40), "green": (44, 160, 44), "blue": (31, 111, 209)}


def colour_share(pixels, rgb, tol=40):
    """Share of pixels within ``tol`` (per channel) of ``rgb``."""
    near = np.all(np.abs(pixels[..., :3].astype(int) - rgb) <= tol, axis=-1)
    return float(near.mean())


def distinct_colours(pixels):
    flat = pixels[..., :3].reshape(-1, 3).astype(np.int64)
    return len(np.unique(flat[:, 0] << 16 | flat[:, 1] << 8 | flat[:, 2]))


def region(pixels, box, scale):
    x, y, w, h = (round(v * scale) for v in box)
    return pixels[y : y + h, x : x + w]


def assert_not_blank(pixels):
    """Many colours overall, and every sixth of the page has ink: pixels that are neither the
    page's background nor the cards' white."""
    assert distinct_colours(pixels) > 300
    rgb = pixels[..., :3].astype(int)
    ink = np.ones(rgb.shape[:2], dtype=bool)
    for paper in ([244, 246, 248], [255, 255, 255]):
        ink &= np.any(np.abs(rgb - paper) > 24, axis=-1)
    for k, (strip, strip_ink) in enumerate(
        zip(np.array_split(pixels, 6), np.array_split(ink, 6), strict=True)
    ):
        assert strip_ink.mean() > 0.005, f"sixth {k + 1} of the page is empty"
        assert distinct_colours(strip) > 40


@pytest.fixture(scope="module")
def browser():
    if find_chromium() is None:
        pytest.skip("chromium not installed (apt-get install -y chromium); CI installs it")
    with Browser(width=1280, height=900) as b:
        yield b


CASES = {
    "eye-in-hand": lambda: (calibrated(), None),
    "eye-to-hand": lambda: (calibrated(setup="eye-to-hand", seed=2), None),
    "outliers": lambda: (calibrated(n=30, seed=1, outliers=0.2), None),
    "planar": lambda: (planar(), None),
    "images": lambda: (calibrated(n=3, seed=6), board_images()),
    "hostile-names": lambda: (hostile(), board_images()),
}


def check_page(page, cal, images):
    """No errors; the screenshot shows text, charts, outliers, the drawn 3-D view and the
    images; dragging and the wheel change the view without errors."""
    assert page.errors == []
    assert page.evaluate(
        "document.getElementById('scene-figure').classList.contains('interactive')"
    )
    scale = 0.5
    before = decode_png(page.screenshot(scale))
    assert_not_blank(before)
    scene = region(before, page.box("#scene-figure canvas"), scale)
    for name, rgb in AXIS_RGB.items():  # the script drew the triads
        assert colour_share(scene, rgb) > 2e-4, f"no {name} axes in the 3-D view"
    charts = region(before, page.box("#residuals"), scale)
    assert colour_share(charts, (74, 116, 201)) > 0.01  # inlier bars
    if (~cal.inliers).any():
        assert colour_share(charts, (232, 113, 10)) > 1e-3  # outlier bars
    if images:
        grid = decode_png(page.screenshot(1.0, page.box(".image-grid")))
        assert colour_share(grid, (18, 161, 80)) > 1e-4  # detected corners
        assert colour_share(grid, (214, 36, 159)) > 1e-4  # predicted corners
    centre = page.viewport_point("#scene-figure canvas")
    assert page.drag(centre, (centre[0] + 150, centre[1] + 60))
    assert page.wheel(centre, -240)  # the view took the wheel: the page does not scroll
    assert page.errors == []
    after = region(decode_png(page.screenshot(scale)), page.box("#scene-figure canvas"), scale)
    assert after.shape == scene.shape and np.mean(np.any(after != scene, axis=-1)) > 0.01


@needs_chromium
@pytest.mark.parametrize("case", list(CASES))
def test_in_chromium_no_errors_and_a_full_screenshot(browser, tmp_path, case):
    cal, images = CASES[case]()
    path = tmp_path / f"{case}.html"
    write_report(path, cal, images=images, intrinsics=INTRINSICS if images else None)
    with browser.open(path) as page:
        check_page(page, cal, images)


def test_a_doubtful_scale_is_a_warning():
    d = simulate(20, rng=3, noise=Noise(0.02, 0.2, 0.05, 0.5))
    T = d.T_cam_target.copy()
    T[:, :3, 3] *= 0.96  # a board printed at 96%
    html = render_report(handeye.calibrate(d.T_base_gripper, T))
    assert "Usable, with warnings" in html and "see the warning" in html
    assert "times the camera&#x27;s (4." in html or "times the camera's (4." in html


def test_corner_refinement_has_its_own_noise_model(kuka_calibration):
    """A calibration refined on corners: no pose-level band (the start's levels do not describe
    the refined residuals), the pixel model named instead."""
    html = render_report(kuka_calibration)
    assert 'class="band"' not in section(html, "residuals")
    assert "Refined on the board corners" in html and "robot poses held as measured" in html
    assert "No noise model" not in html


@needs_chromium
def test_in_chromium_real_images(browser, tmp_path, kuka_calibration):
    """The report of the real kuka_2 calibration from images: 28 thumbnails with detected and
    predicted corners, under 5 MB, no errors in the page."""
    pytest.importorskip("cv2")
    from handeye.vision.overlays import report_images

    images = report_images(kuka_calibration)
    path = tmp_path / "kuka.html"
    write_report(path, kuka_calibration, images=images)
    assert path.stat().st_size < 5e6
    with browser.open(path) as page:
        check_page(page, kuka_calibration, images)


@needs_chromium
def test_in_chromium_without_javascript_the_static_view_shows(browser, tmp_path):
    path = tmp_path / "static.html"
    write_report(path, calibrated(n=30, seed=1, outliers=0.2))
    with browser.open(path, scripts=False) as page:
        pixels = decode_png(page.screenshot(0.5))
        assert_not_blank(pixels)
        scene = region(pixels, page.box("#scene-figure svg.scene-static"), 0.5)
        for rgb in AXIS_RGB.values():
            assert colour_share(scene, rgb) > 2e-4
        assert page.errors == []


@needs_chromium
def test_browser_helper_reports_errors(browser, tmp_path):
    path = tmp_path / "broken.html"
    path.write_text("<p>x</p><script>console.error('boom'); missing();</script>")
    with browser.open(path) as page:
        errors = page.errors
    assert any("boom" in e for e in errors) and any("missing" in e for e in errors)


def test_png_decoder_undoes_every_filter():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (6, 5, 3)).astype(np.int64)
    stride = 15
    rows = image.reshape(6, stride)
    encoded = []
    for r, kind in enumerate([0, 1, 2, 3, 4, 4]):
        line, prev = rows[r], rows[r - 1] if r else np.zeros(stride, dtype=np.int64)
        left = np.concatenate([np.zeros(3, dtype=np.int64), line[:-3]])
        upleft = np.concatenate([np.zeros(3, dtype=np.int64), prev[:-3]])
        if kind == 0:
            pred = np.zeros(stride, dtype=np.int64)
        elif kind == 1:
            pred = left
        elif kind == 2:
            pred = prev
        elif kind == 3:
            pred = (left + prev) // 2
        else:
            p = left + prev - upleft
            pa, pb, pc = abs(p - left), abs(p - prev), abs(p - upleft)
            pred = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, prev, upleft))
        encoded.append(bytes([kind]) + bytes(((line - pred) % 256).astype(np.uint8)))
    header = struct.pack(">IIBBBBB", 5, 6, 8, 2, 0, 0, 0)

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + b"\0\0\0\0"

    png = (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(b"".join(encoded)))
    )
    np.testing.assert_array_equal(decode_png(png), image)


def test_report_module_is_not_imported_by_handeye():
    import subprocess
    import sys

    code = "import handeye, sys; print('handeye.report' in sys.modules)"
    env = {**os.environ, "PYTHONPATH": str(Path(handeye.__file__).parents[1])}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("top", [0.011, 0.23, 0.9, 1.2, 4.4, 12.0, 130.0])
def test_chart_ticks_are_exact_readable_values(top: float) -> None:
    """Every y label of a residual chart is its tick's exact value (a 0.25 step reads 0.25,
    0.50, 0.75, not 0.2, 0.5, 0.8): labels step evenly and match the grid lines."""
    from handeye.report.residuals import residual_chart

    values = np.linspace(0.1, 1.0, 12) * top
    rms = float(np.sqrt(np.mean(values**2)))
    svg = residual_chart(
        values, np.ones(12, dtype=bool), rms, None, quantity="rotation", unit="deg", digits=3
    )
    labels = re.findall(r'text-anchor="end">([^<]*)</text>', svg)
    ticks = [float(t) for t in labels]
    steps = np.diff(ticks)
    assert len(ticks) >= 3 and ticks[0] == 0.0 and ticks[-1] >= top
    np.testing.assert_allclose(steps, steps[0], rtol=1e-12)
    assert len(set(labels)) == len(labels)


def test_the_diagnostics_do_not_deny_the_banners_warnings() -> None:
    """A calibration with outliers set aside raises no warning of its own, while the banner says
    "Usable, with warnings": the diagnostics must not say "no warnings" without qualification."""
    d = handeye.sim.simulate(20, rng=3, outlier_fraction=0.1)
    html = render_report(handeye.calibrate(d.T_base_gripper, d.T_cam_target))
    assert "Usable, with warnings: 2 of 20 poses set aside as outliers" in html
    assert "The calibration raised no warnings." not in html
    assert "The calibration itself raised no warnings; the items below say what needs" in html
