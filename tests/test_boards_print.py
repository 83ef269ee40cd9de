"""Printable boards (``handeye board``): page and pattern sizes of the SVG, PDF and PNG, the
sheet rasterised (the SVG by headless Chromium, the PNG as written) and detected with the SPEC
printed on it, and the rasterised sheet seen by a simulated camera, its corners against the
truth."""

from __future__ import annotations

import base64
import math
import re
import zlib
from pathlib import Path

import numpy as np
import pytest

from browser import Browser, decode_png, find_chromium
from handeye.errors import InputError
from handeye.geometry import matrix_from_rotvec, transform_from
from handeye.geometry.camera import project
from handeye.vision.boards import parse_board
from handeye.vision.detection import detect_board
from handeye.vision.printing import (
    PAPERS,
    layout_sheet,
    paper_size,
    pdf_bytes,
    png_bytes,
    svg_text,
    write_sheet,
)

cv2 = pytest.importorskip("cv2")

SPECS = [
    "chessboard:9x6:0.02",
    "charuco:7x5:0.03:0.022:DICT_5X5_100",
    "aprilgrid:5x4:0.025:0.3:DICT_APRILTAG_36h11",
    "marker:DICT_APRILTAG_36h11:10:0.048",
]
#: Rasterisation scale (pixels per millimetre) of the sheets: a whole number of pixels for every
#: paper side in whole millimetres.
PX_MM = 7


def _svg_rects(svg: str, element: str) -> np.ndarray:
    d = re.search(rf'<path id="{element}" fill="#000000" d="([^"]*)"', svg)
    assert d is not None
    nums = re.findall(r"M(\S+) (\S+)h(\S+)v(\S+)h\S+v?z", d[1])
    return np.array(nums, dtype=np.float64).reshape(-1, 4)


def _pdf_rects(pdf: bytes) -> tuple[np.ndarray, np.ndarray, str]:
    """MediaBox (pt), the filled rectangles (x, y, w, h in the content's mm), and the text."""
    media = re.search(rb"/MediaBox \[0 0 (\S+) (\S+)\]", pdf)
    assert media is not None
    stream = re.search(rb"stream\n(.*)\nendstream", pdf, re.S)
    assert stream is not None
    content = zlib.decompress(stream[1]).decode("latin-1")
    rects = re.findall(r"^(\S+) (\S+) (\S+) (\S+) re$", content, re.M)
    return np.array(media.groups(), dtype=float), np.array(rects, dtype=float), content


def test_papers() -> None:
    assert paper_size("A4") == ("A4", (210.0, 297.0))
    assert paper_size("letter") == ("letter", (215.9, 279.4))
    assert paper_size("300x400") == ("300x400 mm", (300.0, 400.0))
    with pytest.raises(InputError, match="expected A4, A3, letter or WxH"):
        paper_size("B5")
    with pytest.raises(InputError, match="the 100 mm check ruler must fit"):
        paper_size("100x100")
    with pytest.raises(InputError, match="does not fit on A4"):
        layout_sheet("chessboard:17x24:0.015", "A4")
    with pytest.raises(InputError, match="no corner counts to print"):
        layout_sheet("chessboard:auto:0.02", "A4")


@pytest.mark.parametrize("paper", ["A4", "A3", "letter", "250x180"])
def test_page_size_exact_in_svg_pdf_png(paper: str) -> None:
    sheet = layout_sheet("charuco:5x4:0.03:0.022:DICT_4X4_50", paper)
    w, h = sheet.paper_mm
    portrait = PAPERS.get(paper.lower(), (250.0, 180.0))
    assert sorted((w, h)) == sorted(portrait)
    svg = svg_text(sheet)
    size = re.search(r'width="([\d.]+)mm" height="([\d.]+)mm" viewBox="0 0 ([\d.]+) ([\d.]+)"', svg)
    assert size is not None
    np.testing.assert_allclose(np.array(size.groups(), dtype=float), [w, h, w, h], atol=0.005)
    media, _, content = _pdf_rects(pdf_bytes(sheet))
    np.testing.assert_allclose(media * 25.4 / 72.0, [w, h], atol=0.005)
    assert f"(--board {sheet.board.spec})" in content
    png = png_bytes(sheet, dpi=50)
    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)
    assert image.shape == (math.ceil(h * 50 / 25.4 - 1e-6), math.ceil(w * 50 / 25.4 - 1e-6))
    phys = re.search(rb"pHYs(.{4})(.{4})\x01", png, re.S)
    assert phys is not None and int.from_bytes(phys[1], "big") == round(50 / 0.0254)


@pytest.mark.parametrize("spec", SPECS)
def test_svg_and_pdf_draw_the_same_exact_rectangles(spec: str) -> None:
    """The PDF holds the SVG's rectangles (y flipped), the ruler's ticks are 10 mm apart end to
    end 100 mm, and the pattern's squares (tags, markers) have the SPEC's size to 0.01 mm."""
    sheet = layout_sheet(spec, "A4")
    svg = svg_text(sheet)
    board, ruler = _svg_rects(svg, "board"), _svg_rects(svg, "ruler")
    _, pdf, _ = _pdf_rects(pdf_bytes(sheet))
    h = sheet.paper_mm[1]
    both = np.concatenate([board, ruler])
    flipped = np.column_stack([both[:, 0], h - both[:, 1] - both[:, 3], both[:, 2:]])
    np.testing.assert_allclose(pdf, flipped, atol=1e-4)
    ticks = ruler[1:, 0] + 0.5 * ruler[1:, 2]
    np.testing.assert_allclose(np.diff(ticks), 5.0, atol=1e-4)
    assert abs(ticks[-1] - ticks[0] - 100.0) < 0.01
    size = {
        "chessboard": 20.0,
        "charuco": 30.0,
        "aprilgrid": 0.3 * 25.0,  # the black squares at the tag corners
        "marker": 0.048 * 1000 / 8,  # the 36h11 marker's border cells: 8 to a side
    }[spec.split(":")[0]]
    squares = board[(np.abs(board[:, 2] - size) < 0.01) & (np.abs(board[:, 3] - size) < 0.01)]
    np.testing.assert_allclose(squares[:, 2:], size, atol=0.01)
    # the board's squares on a lattice of the SPEC's pitch, as many as the board has
    kind = spec.split(":")[0]
    pitch = {"chessboard": 20.0, "charuco": 30.0, "aprilgrid": 32.5, "marker": size}[kind]
    steps = (squares[:, :2] - squares[0, :2]) / pitch
    on_lattice = np.all(np.abs(steps - np.rint(steps)) < 1e-3, axis=1)
    expected = {"chessboard": 35, "charuco": 18, "aprilgrid": 30, "marker": 4}[kind]
    assert np.count_nonzero(on_lattice) >= expected


def _similarity_scale(src: np.ndarray, dst: np.ndarray) -> float:
    """Scale of the least-squares similarity taking points ``src`` to ``dst`` (Umeyama)."""
    a, b = src - src.mean(axis=0), dst - dst.mean(axis=0)
    s = np.linalg.svd(b.T @ a, compute_uv=False)
    return float(s.sum() / np.sum(a**2))


def _raster_svg(browser: Browser, sheet, folder: Path, name: str) -> np.ndarray:
    """The SVG as Chromium draws it in an image box of PX_MM pixels per millimetre."""
    svg = folder / f"{name}.svg"
    svg.write_text(svg_text(sheet))
    w, h = (round(v * PX_MM) for v in sheet.paper_mm)
    html = folder / f"{name}.html"
    html.write_text(
        f'<html><body style="margin:0"><img src="{svg.name}" width="{w}" height="{h}" '
        'style="display:block"></body></html>'
    )
    with browser.open(html, scripts=False) as page:
        metrics = {"width": w, "height": h, "deviceScaleFactor": 1, "mobile": False}
        page.send("Emulation.setDeviceMetricsOverride", metrics)
        shot = page.send("Page.captureScreenshot", {"format": "png"})["data"]
    return decode_png(base64.b64decode(shot))[..., :3].mean(axis=-1).astype(np.float32)


def _camera_view(raster: np.ndarray, sheet, T: np.ndarray, K: np.ndarray) -> np.ndarray:
    """The raster (PX_MM pixels a millimetre) as a pinhole camera K at pose T of the board sees
    it: warped into a view of twice the resolution (bilinear), then averaged 2 x 2."""
    to_mm = np.array([[1 / PX_MM, 0, 0.5 / PX_MM], [0, 1 / PX_MM, 0.5 / PX_MM], [0, 0, 1]])
    K2 = np.diag([2.0, 2.0, 1.0]) @ K
    K2[:2, 2] += 0.5  # pixel centres: u2 = 2 u + 0.5
    H = K2 @ T[:3, [0, 1, 3]] @ np.linalg.inv(sheet.T_page_target) @ to_mm
    big = cv2.warpPerspective(raster, H, (2048, 1536), flags=cv2.INTER_LINEAR, borderValue=128)
    small = cv2.resize(big, (1024, 768), interpolation=cv2.INTER_AREA)
    return np.rint(small).astype(np.uint8)


@pytest.fixture(scope="module")
def browser():
    if find_chromium() is None:
        pytest.skip("headless Chromium not found (set CHROMIUM)")
    with Browser(width=1200, height=1200) as b:
        yield b


@pytest.mark.parametrize("spec", SPECS)
def test_rasterised_sheet_detected_with_the_printed_spec(
    spec: str, browser: Browser, tmp_path: Path
) -> None:
    """Chromium's raster of the SVG, detected with the SPEC read back from the sheet: the corners
    are where the board puts them at scale 1 (0.01 mm over the board), and a simulated camera's
    view of the raster gives corners within 0.1 px RMS of the truth."""
    sheet = layout_sheet(spec, "A4")
    raster = _raster_svg(browser, sheet, tmp_path, "sheet")
    printed = re.search(r">--board (\S+)</text>", svg_text(sheet))
    assert printed is not None
    board = parse_board(printed[1])
    assert board == parse_board(spec)
    # the raster's board region with 12 mm of white around it (the whole page is slow to search)
    lo = np.floor((sheet.rects_mm[:, :2].min(axis=0) - 12) * PX_MM).astype(int)
    hi = np.ceil((sheet.rects_mm[:, :2] + sheet.rects_mm[:, 2:]).max(axis=0) + 12) * PX_MM
    page = tmp_path / "page.png"
    crop = raster[lo[1] : int(hi[1]), lo[0] : int(hi[0])]
    cv2.imwrite(str(page), np.rint(crop).astype(np.uint8))
    (det,) = detect_board([page], board, workers=1)
    assert det.found
    mm = (det.image_points + lo + 0.5) / PX_MM
    truth_mm = sheet.page_points(board.object_points[det.ids])
    assert np.abs(mm - truth_mm).max() < 0.02  # 0.14 px of the raster
    if len(det.ids) > 4:
        assert abs(_similarity_scale(1000 * board.object_points[det.ids, :2], mm) - 1) < 1e-4
    K = np.array([[900.0, 0.0, 511.5], [0.0, 900.0, 383.5], [0.0, 0.0, 1.0]])
    centre = board.object_points.mean(axis=0)
    extent = np.ptp(board.object_points[:, :2], axis=0).max()
    face = matrix_from_rotvec([np.pi, 0, 0]) if board.kind in ("aprilgrid", "marker") else np.eye(3)
    R = face @ matrix_from_rotvec([0.35, -0.25, 0.1])
    T = transform_from(R, np.array([0.0, 0.0, 2.0 * extent]) - R @ centre)
    view = tmp_path / "view.png"
    cv2.imwrite(str(view), _camera_view(raster, sheet, T, K))
    (seen,) = detect_board([view], board, workers=1)
    assert seen.found and len(seen.ids) == len(board.object_points)
    truth = project(board.object_points @ T[:3, :3].T + T[:3, 3], K, np.zeros(5))
    err = np.linalg.norm(seen.image_points - truth[seen.ids], axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.1, err
    assert err.max() < 0.2, err


def test_png_sheet_detected_at_scale(tmp_path: Path) -> None:
    """The PNG as written (150 dpi), detected: the board's corners at scale 1 to 1e-4."""
    path = tmp_path / "board.png"
    sheet = write_sheet("aprilgrid:5x4:0.025:0.3", "A4", path, dpi=150)
    (det,) = detect_board([path], sheet.board, workers=1)
    assert det.found and len(det.ids) == len(sheet.board.object_points)
    mm = (det.image_points + 0.5) * 25.4 / 150
    truth_mm = sheet.page_points(sheet.board.object_points[det.ids])
    assert np.abs(mm - truth_mm).max() < 0.03
    assert abs(_similarity_scale(1000 * sheet.board.object_points[det.ids, :2], mm) - 1) < 1e-4


def test_cli_board(tmp_path: Path, capsys) -> None:
    from handeye.cli import main

    out = [tmp_path / "tag.svg", tmp_path / "tag.pdf", tmp_path / "tag.png"]
    args = ["board", "marker:DICT_APRILTAG_36h11:10:0.048", "--paper", "letter"]
    assert main([*args, *(a for p in out for a in ("-o", str(p))), "--dpi", "72"]) == 0
    printed = capsys.readouterr().out
    assert "marker:DICT_APRILTAG_36h11:10:0.048 on letter (215.9 x 279.4 mm)" in printed
    assert all(p.stat().st_size > 0 for p in out)
    assert 'width="215.9mm" height="279.4mm"' in out[0].read_text()
    assert out[1].read_bytes().startswith(b"%PDF-1.4") and out[1].read_bytes().endswith(b"%%EOF\n")
    assert main(["board", "chessboard:9x6:0.02", "-o", str(tmp_path / "x.jpg")]) == 2
    assert main(["board", "chessboard:9x6:0.02", "--paper", "B5", "-o", str(out[0])]) == 2
    err = capsys.readouterr().err
    assert "x.jpg: unknown sheet format" in err and "paper 'B5'" in err
    assert not (tmp_path / "x.jpg").exists()


def test_pdf_cross_reference_table_points_at_the_objects() -> None:
    pdf = pdf_bytes(layout_sheet("chessboard:9x6:0.02", "A4"))
    start = int(re.search(rb"startxref\n(\d+)", pdf)[1])  # type: ignore[index]
    assert pdf[start:].startswith(b"xref\n0 7\n")
    offsets = re.findall(rb"(\d{10}) 00000 n ", pdf[start:])
    for k, offset in enumerate(offsets, start=1):
        assert pdf[int(offset) :].startswith(f"{k} 0 obj\n".encode())
