"""``handeye board``: a printable board (SVG, PDF, PNG) at exact physical scale."""

from __future__ import annotations

import argparse
from typing import Any

EXAMPLES = """\
examples:
  handeye board charuco:7x5:0.03:0.022:DICT_5X5_100 --paper A4 -o board.pdf
  handeye board aprilgrid:5x4:0.025:0.3 --paper A4 -o grid.svg -o grid.png
  handeye board chessboard:9x6:0.02 --paper 300x220 -o chess.svg
  handeye board marker:DICT_APRILTAG_36h11:10:0.048 -o tag10.pdf

Print at 100% (no "fit to page") and measure the 100 mm ruler in the margin: the sizes in the
SPEC printed under the board are then those of the sheet, and that SPEC is what --board reads.
"""


def add_parser(commands: Any) -> None:
    p = commands.add_parser(
        "board",
        help="write a printable board (SVG, PDF, PNG) at exact scale",
        description="Write a chessboard, ChArUco board, AprilGrid or marker as a printable sheet "
        "at exact physical scale, with its --board SPEC, its sizes and a 100 mm check ruler in "
        "the margin.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("spec", metavar="SPEC", help="the board SPEC, as --board reads it")
    p.add_argument(
        "--paper",
        default="A4",
        metavar="A4|A3|letter|WxH",
        help="paper: A4, A3, letter, or WxH in millimetres (default A4; turned to landscape "
        "when the board only fits that way)",
    )
    p.add_argument(
        "-o",
        "--output",
        action="append",
        required=True,
        metavar="FILE",
        help="FILE.svg, FILE.pdf or FILE.png (repeat for several)",
    )
    p.add_argument(
        "--dpi", type=float, default=300.0, help="resolution of a PNG (default 300 dots per inch)"
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from handeye.vision.printing import FORMATS, layout_sheet, write_sheet

    for path in args.output:  # every name checked before anything is written
        if not path.lower().endswith(FORMATS):
            from handeye.errors import InputError

            raise InputError(f"{path}: unknown sheet format; expected .svg, .pdf or .png")
    sheet = layout_sheet(args.spec, args.paper)
    for path in args.output:
        write_sheet(sheet.board, args.paper, path, dpi=args.dpi)
        w, h = sheet.paper_mm
        size = "" if "mm" in sheet.paper else f" ({w:g} x {h:g} mm)"
        print(f"wrote {path}: {sheet.board.spec} on {sheet.paper}{size}")
    print("print at 100% (no fit to page) and check that the ruler measures 100 mm")
    return 0
