r"""Printable boards at exact physical scale: SVG, PDF and PNG sheets (``handeye board``).

A sheet is one page of a named paper (``A4`` 210 x 297 mm, ``A3`` 297 x 420 mm, ``letter``
215.9 x 279.4 mm) or a custom ``WxH`` in millimetres, turned to landscape when the board only
fits that way. On it: the board's printed pattern (:func:`handeye.vision.boards.render_board`'s
pattern; the white paper around it, at least the page margin, is its quiet zone) centred above a
caption band that holds the board SPEC (the
string ``--board`` reads), the sizes in millimetres, and a 100 mm check ruler (ticks every 10 mm,
their centres 100 mm apart end to end) to measure after printing.

Geometry. Every black part of the pattern is an axis-aligned rectangle in the target plane: the
pattern is constant on the cells of a grid of the board's edges (squares, marker bits, tag cells,
gaps), so each cell's colour is read at its centre (``boards._black``) and the black cells merged
into rectangles, row runs first, then equal runs of consecutive rows. The rectangles are then
placed by ``page_mm = o + 1000 diag(1, +-1) p_target`` (y flipped for the boards whose y points up
on the page: AprilGrid, markers) and written unchanged into each format:

- SVG: ``width``/``height`` in ``mm`` and a ``viewBox`` in millimetres, one ``<path>`` for the
  pattern (one path, so that abutting rectangles leave no anti-aliasing seam) and one for the ruler;
- PDF 1.4 written here (no dependency): a ``MediaBox`` in points (72 per inch), a content stream
  scaled by ``72 / 25.4`` so that its units are millimetres, rectangles filled with ``re f``, text
  in the standard Helvetica font;
- PNG: 8-bit grey at ``dpi`` (default 300), each rectangle's exact area coverage of the pixels
  (separable in x and y), the text drawn by OpenCV, and a ``pHYs`` chunk with the resolution so
  that an image viewer that honours it prints at scale.

``Sheet.T_page_target`` (3 x 3, target metres to page millimetres, y down) is the truth a test
compares a detection of the printed sheet against.
"""

from __future__ import annotations

import math
import os
import re
import struct
import tempfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.vision.boards import (
    AprilGrid,
    AutoChessboard,
    Board,
    CharucoBoard,
    Chessboard,
    MarkerBoard,
    _black,
    _marker_bits,
    parse_board,
    require_opencv,
)

__all__ = [
    "PAPERS",
    "RULER_MM",
    "Sheet",
    "layout_sheet",
    "paper_size",
    "pdf_bytes",
    "png_bytes",
    "svg_text",
    "write_sheet",
]

Array = NDArray[np.float64]

#: Named paper sizes (width, height) in millimetres, portrait.
PAPERS: dict[str, tuple[float, float]] = {
    "a4": (210.0, 297.0),
    "a3": (297.0, 420.0),
    "letter": (215.9, 279.4),
}
#: Length of the check ruler (millimetres).
RULER_MM = 100.0
#: Blank margin at the page edges that printers cannot reach (millimetres).
MARGIN_MM = 8.0
#: Height of the caption band at the bottom (text lines and ruler), millimetres.
CAPTION_MM = 26.0
#: Caption text height (millimetres) and the ruler's line width.
TEXT_MM = 3.2
#: Mean width of a caption character in font sizes (Helvetica's is about 0.55).
TEXT_WIDTH = 0.6
LINE_MM = 0.3
PT_PER_MM = 72.0 / 25.4
_CUSTOM = re.compile(r"^\s*(\d+(?:\.\d*)?)\s*[xX]\s*(\d+(?:\.\d*)?)\s*(?:mm)?\s*$")


@dataclass(frozen=True, eq=False)
class Sheet:
    """One printable page of a board.

    Attributes
    ----------
    board:
        The board.
    paper_mm:
        ``(width, height)`` of the page in millimetres, as printed (landscape if turned).
    paper:
        The paper's name (``A4``, ``A3``, ``letter`` or ``WxH mm``), ``landscape`` appended when
        turned.
    rects_mm:
        (k, 4) black rectangles of the pattern, ``(x, y, width, height)`` in page millimetres
        (origin at the top-left corner of the page, y down); disjoint.
    ruler_mm:
        (m, 4) black rectangles of the check ruler, same convention.
    ruler_origin_mm:
        ``(x, y)`` of the ruler's 0 mark (the centre of its first tick, on its base line).
    texts:
        Caption lines ``(x_mm, y_mm of the baseline, text)``.
    text_mm:
        Their font size (millimetres): ``TEXT_MM``, smaller when the longest line would not fit
        the page's width.
    T_page_target:
        3 x 3: ``(x_mm, y_mm, 1) = T_page_target @ (x_m, y_m, 1)`` for target-plane points.
    """

    board: Board
    paper_mm: tuple[float, float]
    paper: str
    rects_mm: Array
    ruler_mm: Array
    ruler_origin_mm: tuple[float, float]
    texts: tuple[tuple[float, float, str], ...]
    text_mm: float
    T_page_target: Array

    def page_points(self, points_m: NDArray[np.float64]) -> Array:
        """Page positions (k, 2) in millimetres of target-plane points (k, 2 or 3), metres."""
        p = np.asarray(points_m, dtype=np.float64)[:, :2]
        q = np.column_stack([p, np.ones(len(p))]) @ self.T_page_target.T
        return q[:, :2]


def paper_size(paper: str) -> tuple[str, tuple[float, float]]:
    """The name and portrait ``(width, height)`` in mm of ``A4``, ``A3``, ``letter`` or ``WxH``
    (millimetres, e.g. ``300x400``)."""
    key = paper.strip().lower()
    if key in PAPERS:
        return ("letter" if key == "letter" else key.upper()), PAPERS[key]
    m = _CUSTOM.match(paper)
    if not m:
        raise InputError(
            f"paper {paper!r}: expected A4, A3, letter or WxH in millimetres (e.g. 300x400)"
        )
    w, h = float(m[1]), float(m[2])
    smallest = 2 * MARGIN_MM + RULER_MM + 10.0
    if min(w, h) < smallest or max(w, h) > 5000.0:
        raise InputError(
            f"paper {paper!r}: {w:g} x {h:g} mm is outside {smallest:g} to 5000 mm a side "
            "(the 100 mm check ruler must fit)"
        )
    return f"{w:g}x{h:g} mm", (w, h)


# ---------------------------------------------------------------------------------------------
# the pattern as rectangles


def _edges(board: Board) -> tuple[Array, Array]:
    """Sorted x and y positions (metres, target frame) of every edge of the pattern."""
    xs: list[float] = []
    ys: list[float] = []
    if isinstance(board, Chessboard):
        s = board.square_m
        xs += [s * k for k in range(-1, board.cols + 1)]
        ys += [s * k for k in range(-1, board.rows + 1)]
    elif isinstance(board, CharucoBoard):
        s, n = board.square_m, len(_marker_bits(board.dictionary, 0, 1))
        off, cell = 0.5 * (s - board.marker_m), board.marker_m / n
        for count, out in ((board.squares_x, xs), (board.squares_y, ys)):
            out += [s * k for k in range(count + 1)]
            out += [s * i + off + cell * j for i in range(count) for j in range(n + 1)]
    elif isinstance(board, AprilGrid):
        tag, n = board.tag_m, len(_marker_bits(board.dictionary, 0, board.border_bits))
        pitch, cell = (1.0 + board.spacing_ratio) * tag, tag / n
        for count, out in ((board.cols, xs), (board.rows, ys)):
            out += [-board.spacing_ratio * tag] + [pitch * k for k in range(count + 1)]
            out += [pitch * t + cell * j for t in range(count) for j in range(n + 1)]
    elif isinstance(board, MarkerBoard):
        for m in board.markers:
            n = len(_marker_bits(m.dictionary, m.marker_id, 1))
            xs += [m.x_m - 0.5 * m.side_m + m.side_m * j / n for j in range(n + 1)]
            ys += [m.y_m - 0.5 * m.side_m + m.side_m * j / n for j in range(n + 1)]
    else:
        raise InputError(f"board {board.spec} cannot be printed")
    return _unique(xs), _unique(ys)


def _unique(values: list[float]) -> Array:
    v = np.sort(np.asarray(values, dtype=np.float64))
    keep = np.concatenate([[True], np.diff(v) > 1e-10])
    return v[keep]


def pattern_rects(board: Board) -> Array:
    """Disjoint black rectangles (k, 4) ``(x0, y0, x1, y1)`` of the pattern in the target frame
    (metres): black grid cells merged along rows, then equal row runs merged down the rows."""
    xs, ys = _edges(board)
    cx, cy = 0.5 * (xs[1:] + xs[:-1]), 0.5 * (ys[1:] + ys[:-1])
    gx, gy = np.meshgrid(cx, cy)
    black = _black(board, gx.ravel(), gy.ravel()).reshape(gy.shape)
    runs: dict[tuple[int, int], list[float]] = {}  # (i0, i1) -> [y0, y1], open in the last row
    done: list[tuple[float, float, float, float]] = []
    for j, row in enumerate(black):
        padded = np.concatenate([[False], row, [False]])
        change = np.flatnonzero(np.diff(padded.astype(np.int8)))
        spans = {(int(a), int(b)) for a, b in change.reshape(-1, 2)}
        for key in list(runs):
            if key not in spans:
                y0, y1 = runs.pop(key)
                done.append((xs[key[0]], y0, xs[key[1]], y1))
        for key in spans:
            if key in runs:
                runs[key][1] = ys[j + 1]
            else:
                runs[key] = [ys[j], ys[j + 1]]
    done += [(xs[a], y0, xs[b], y1) for (a, b), (y0, y1) in runs.items()]
    return np.array(sorted(done), dtype=np.float64).reshape(-1, 4)


# ---------------------------------------------------------------------------------------------
# the sheet


def _sizes_text(board: Board) -> str:
    def mm(x: float) -> str:
        return f"{x * 1000.0:.2f} mm"

    if isinstance(board, Chessboard):
        return f"chessboard, {board.cols} x {board.rows} inner corners, square {mm(board.square_m)}"
    if isinstance(board, CharucoBoard):
        return (
            f"ChArUco {board.squares_x} x {board.squares_y} squares, square "
            f"{mm(board.square_m)}, marker {mm(board.marker_m)}, {board.dictionary}"
        )
    if isinstance(board, AprilGrid):
        return (
            f"AprilGrid {board.cols} x {board.rows} tags, tag {mm(board.tag_m)}, spacing "
            f"{mm(board.spacing_ratio * board.tag_m)}, {board.dictionary}"
        )
    if isinstance(board, MarkerBoard):
        each = ", ".join(f"{m.dictionary} {m.marker_id} of {mm(m.side_m)}" for m in board.markers)
        return f"marker {each} (the outer edge of the black border)"
    raise InputError(f"board {board.spec} cannot be printed")


def layout_sheet(board: Board | str, paper: str = "A4") -> Sheet:
    """The sheet of ``board`` on ``paper`` (module docstring).

    Raises
    ------
    InputError
        For an unknown paper, or a board (with its white quiet zone) that fits neither the
        portrait nor the landscape page above the caption band.
    """
    board = parse_board(board)
    if isinstance(board, AutoChessboard):
        raise InputError(
            f"board {board.spec} has no corner counts to print; give "
            "chessboard:COLSxROWS:SQUARE_M (inner corners)"
        )
    name, (pw, ph) = paper_size(paper)
    r = pattern_rects(board)
    x0, y0 = 1000.0 * r[:, :2].min(axis=0)
    x1, y1 = 1000.0 * r[:, 2:].max(axis=0)
    bw, bh = x1 - x0, y1 - y0
    fits = [
        (w, h, turned)
        for w, h, turned in ((pw, ph, False), (ph, pw, True))
        if bw <= w - 2 * MARGIN_MM and bh <= h - 2 * MARGIN_MM - CAPTION_MM
    ]
    if not fits:
        raise InputError(
            f"board {board.spec} is {bw:.1f} x {bh:.1f} mm and does not fit on {name} "
            f"({pw:g} x {ph:g} mm, {MARGIN_MM:g} mm margins and a {CAPTION_MM:g} mm caption); "
            "give a larger --paper (A3, or WxH in mm)"
        )
    w, h, turned = fits[0]
    up = isinstance(board, (AprilGrid, MarkerBoard))  # page y points up in the target frame
    ox = 0.5 * (w - bw) - x0
    top = MARGIN_MM + 0.5 * (h - 2 * MARGIN_MM - CAPTION_MM - bh)
    oy = top + y1 if up else top - y0
    sy = -1000.0 if up else 1000.0
    T = np.array([[1000.0, 0.0, ox], [0.0, sy, oy], [0.0, 0.0, 1.0]])
    a = np.column_stack([r[:, :2], np.ones(len(r))]) @ T.T
    b = np.column_stack([r[:, 2:], np.ones(len(r))]) @ T.T
    lo, hi = np.minimum(a[:, :2], b[:, :2]), np.maximum(a[:, :2], b[:, :2])
    rects = np.column_stack([lo, hi - lo])
    ruler_x, ruler_y = MARGIN_MM + 2.0, h - MARGIN_MM - 4.0
    texts = (
        (MARGIN_MM + 2.0, h - MARGIN_MM - CAPTION_MM + 5.0, f"--board {board.spec}"),
        (MARGIN_MM + 2.0, h - MARGIN_MM - CAPTION_MM + 10.0, _sizes_text(board)),
        (
            MARGIN_MM + 2.0,
            h - MARGIN_MM - CAPTION_MM + 15.0,
            f"{name}{' landscape' if turned else ''}: print at 100% (no fit to page); "
            f"the ruler must measure {RULER_MM:g} mm",
        ),
        (ruler_x + RULER_MM + 3.0, ruler_y, f"{RULER_MM:g} mm"),
    )
    return Sheet(
        board=board,
        paper_mm=(w, h),
        paper=name + (" landscape" if turned else ""),
        rects_mm=rects,
        ruler_mm=_ruler(ruler_x, ruler_y),
        ruler_origin_mm=(ruler_x, ruler_y),
        texts=texts,
        text_mm=min(
            TEXT_MM,
            (w - 2 * MARGIN_MM - 2.0)
            / (TEXT_WIDTH * max(len(t) for t in (x[2] for x in texts[:3]))),
        ),
        T_page_target=T,
    )


def _ruler(x: float, y: float) -> Array:
    """Rectangles of a ruler whose 0 mark is at ``(x, y)``: a base line from the centre of the
    0 tick to that of the 100 mm tick, and ticks every 10 mm (5 mm long, 3 mm at 5 mm)."""
    half = 0.5 * LINE_MM
    rects = [(x - half, y - half, RULER_MM + LINE_MM, LINE_MM)]
    for k in range(21):
        length = 5.0 if k % 2 == 0 else 3.0
        rects.append((x + 5.0 * k - half, y - length, LINE_MM, length - half))
    return np.array(rects, dtype=np.float64)


# ---------------------------------------------------------------------------------------------
# writers


def _f(x: float) -> str:
    """A length in millimetres for a file: 4 decimals (0.1 micrometre), no trailing zeros."""
    text = f"{x:.4f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _escape_xml(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _svg_path(rects: Array) -> str:
    return " ".join(f"M{_f(x)} {_f(y)}h{_f(w)}v{_f(h)}h{_f(-w)}z" for x, y, w, h in rects.tolist())


def svg_text(sheet: Sheet) -> str:
    """The sheet as an SVG document, ``width``/``height`` in mm and a viewBox in millimetres."""
    w, h = sheet.paper_mm
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{_f(w)}mm" height="{_f(h)}mm" '
        f'viewBox="0 0 {_f(w)} {_f(h)}">',
        f"<title>{_escape_xml(sheet.board.spec)}</title>",
        f'<rect x="0" y="0" width="{_f(w)}" height="{_f(h)}" fill="#ffffff"/>',
        f'<path id="board" fill="#000000" d="{_svg_path(sheet.rects_mm)}"/>',
        f'<path id="ruler" fill="#000000" d="{_svg_path(sheet.ruler_mm)}"/>',
    ]
    for x, y, text in sheet.texts:
        lines.append(
            f'<text x="{_f(x)}" y="{_f(y)}" font-family="Helvetica, Arial, sans-serif" '
            f'font-size="{_f(sheet.text_mm)}" fill="#000000">{_escape_xml(text)}</text>'
        )
    lines.append("</svg>")
    return "\n".join(lines) + "\n"


def _pdf_string(text: str) -> str:
    safe = text.encode("latin-1", "replace").decode("latin-1")
    return safe.replace("\\", "\\\\").replace("(", "\\(").replace(")", "\\)")


def pdf_bytes(sheet: Sheet) -> bytes:
    """The sheet as a one-page PDF 1.4 (module docstring): ``MediaBox`` in points, content in
    millimetres (``cm`` by ``72 / 25.4``), y flipped to PDF's upward axis."""
    w, h = sheet.paper_mm
    ops = [f"{PT_PER_MM:.10f} 0 0 {PT_PER_MM:.10f} 0 0 cm", "0 g"]
    for x, y, rw, rh in np.concatenate([sheet.rects_mm, sheet.ruler_mm]).tolist():
        ops.append(f"{_f(x)} {_f(h - y - rh)} {_f(rw)} {_f(rh)} re")
    ops.append("f")
    for x, y, text in sheet.texts:
        ops.append(
            f"BT /F1 {_f(sheet.text_mm)} Tf {_f(x)} {_f(h - y)} Td ({_pdf_string(text)}) Tj ET"
        )
    content = zlib.compress("\n".join(ops).encode("latin-1"))
    title = _pdf_string(sheet.board.spec)
    objects = [
        b"<< /Type /Catalog /Pages 2 0 R >>",
        b"<< /Type /Pages /Kids [3 0 R] /Count 1 >>",
        (
            f"<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {w * PT_PER_MM:.4f} "
            f"{h * PT_PER_MM:.4f}] /Contents 4 0 R /Resources << /Font << /F1 5 0 R >> >> >>"
        ).encode(),
        f"<< /Length {len(content)} /Filter /FlateDecode >>\nstream\n".encode()
        + content
        + b"\nendstream",
        b"<< /Type /Font /Subtype /Type1 /BaseFont /Helvetica /Encoding /WinAnsiEncoding >>",
        f"<< /Title ({title}) /Producer (handeye) >>".encode("latin-1"),
    ]
    out = bytearray(b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n")
    offsets = []
    for k, body in enumerate(objects, start=1):
        offsets.append(len(out))
        out += f"{k} 0 obj\n".encode() + body + b"\nendobj\n"
    xref = len(out)
    out += f"xref\n0 {len(objects) + 1}\n0000000000 65535 f \n".encode()
    out += b"".join(f"{o:010d} 00000 n \n".encode() for o in offsets)
    out += (
        f"trailer\n<< /Size {len(objects) + 1} /Root 1 0 R /Info {len(objects)} 0 R >>\n"
        f"startxref\n{xref}\n%%EOF\n"
    ).encode()
    return bytes(out)


def raster(sheet: Sheet, dpi: float = 300.0) -> NDArray[np.uint8]:
    """The sheet as an 8-bit grey image at ``dpi``: black ``0``, white ``255``; pixel ``(r, c)``
    covers page millimetres ``[c, c + 1) x [r, r + 1)`` times ``25.4 / dpi``. The rectangles
    are drawn by their exact area coverage, the text by OpenCV."""
    if not (math.isfinite(dpi) and 10.0 <= dpi <= 2400.0):
        raise InputError(f"dpi must be between 10 and 2400, got {dpi}")
    px = dpi / 25.4
    w, h = (math.ceil(v * px - 1e-6) for v in sheet.paper_mm)
    ink = np.zeros((h, w), dtype=np.float64)
    for x, y, rw, rh in np.concatenate([sheet.rects_mm, sheet.ruler_mm]).tolist():
        c0, c1 = math.floor(x * px), math.ceil((x + rw) * px)
        r0, r1 = math.floor(y * px), math.ceil((y + rh) * px)
        cols = _coverage(np.arange(c0, c1), x * px, (x + rw) * px)
        rows = _coverage(np.arange(r0, r1), y * px, (y + rh) * px)
        ink[max(r0, 0) : r1, max(c0, 0) : c1] += np.outer(rows, cols)[
            max(0, -r0) : max(0, -r0) + max(0, min(r1, h) - max(r0, 0)),
            max(0, -c0) : max(0, -c0) + max(0, min(c1, w) - max(c0, 0)),
        ]
    image = np.rint(255.0 * (1.0 - np.clip(ink, 0.0, 1.0))).astype(np.uint8)
    cv2 = require_opencv()
    for x, y, text in sheet.texts:
        scale = sheet.text_mm * px / 22.0  # Hershey simplex capitals are about 22 units high
        room = (sheet.paper_mm[0] - MARGIN_MM - x) * px
        width = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 1.0, 1)[0][0]
        scale = min(scale, room / max(width, 1))
        thick = max(1, round(scale * 1.5))
        cv2.putText(
            image,
            text,
            (round(x * px), round(y * px)),
            cv2.FONT_HERSHEY_SIMPLEX,
            scale,
            0,
            thick,
            cv2.LINE_AA,
        )
    return image


def _coverage(index: NDArray[np.int64], a: float, b: float) -> Array:
    """Fraction of each pixel ``[i, i + 1)`` inside ``[a, b]``."""
    return np.clip(np.minimum(index + 1.0, b) - np.maximum(index.astype(np.float64), a), 0.0, 1.0)


def png_bytes(sheet: Sheet, dpi: float = 300.0) -> bytes:
    """The :func:`raster` as an 8-bit grey PNG with its resolution in a ``pHYs`` chunk."""
    image = raster(sheet, dpi)
    h, w = image.shape

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data))
            + kind
            + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
        )

    rows = np.column_stack([np.zeros(h, dtype=np.uint8), image]).tobytes()  # filter 0 a row
    per_metre = round(dpi / 0.0254)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
        + chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1))
        + chunk(b"IDAT", zlib.compress(rows, 6))
        + chunk(b"IEND", b"")
    )


#: The formats :func:`write_sheet` writes, by file suffix.
FORMATS = (".svg", ".pdf", ".png")


def write_sheet(
    board: Board | str, paper: str, path: str | os.PathLike[str], *, dpi: float = 300.0
) -> Sheet:
    """Write the sheet of ``board`` on ``paper`` to ``path`` (``.svg``, ``.pdf`` or ``.png``,
    by suffix), atomically (never a half-written file), and return it."""
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in FORMATS:
        raise InputError(f"{target}: unknown sheet format {suffix!r}; expected .svg, .pdf or .png")
    sheet = layout_sheet(board, paper)
    if suffix == ".svg":
        data = svg_text(sheet).encode("utf-8")
    elif suffix == ".pdf":
        data = pdf_bytes(sheet)
    else:
        data = png_bytes(sheet, dpi)
    _write_atomically(target, data)
    return sheet


def _write_atomically(target: Path, data: bytes) -> None:
    """``data`` into ``target`` through a temporary file beside it and a rename."""
    try:
        fd, temp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise InputError(f"cannot write {target}: {exc.strerror or exc}") from exc
    try:
        with os.fdopen(fd, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(temp, 0o666 & ~_umask())
        os.replace(temp, target)
    except OSError as exc:
        Path(temp).unlink(missing_ok=True)
        raise InputError(f"cannot write {target}: {exc.strerror or exc}") from exc
    except BaseException:
        Path(temp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
