"""Layer 7: the ``handeye`` command line.

One parser, one module per command (``calibrate``, ``check``, ``detect``, ``simulate``,
``convert``, ``demo``, ``board``, ``plan``, ``compare``, ``batch``), each with ``add_parser`` and
``run(args)``. Errors are caught at one boundary and printed as one line, with the exit
codes of :data:`EXIT_CODES`: a known error as ``handeye: error: ...`` (2 bad usage or bad
input, 1 calibration failed: degenerate motion), any other exception as an internal error (3)
naming the command; ``--debug`` (before or after the command) shows the traceback instead.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from handeye.errors import DegenerateMotionError, HandEyeError

__all__ = ["EXIT_CODES", "build_parser", "main"]

#: What each exit code means (docs/cli.md).
EXIT_CODES = {
    0: "success",
    1: "calibration failed (the motions cannot determine X)",
    2: "bad usage or bad input",
    3: "internal error (a bug: please report it with the --debug traceback)",
    130: "interrupted",
}

DESCRIPTION = """\
Robot hand-eye calibration: the transform between a robot's gripper and a camera (AX = XB), and
between the robot and the world (AX = YB), from robot poses and camera poses.

Start with:  handeye demo
Then:        handeye calibrate --robot robot.csv --camera camera.csv -o result.json --report r.html
"""


def build_parser() -> argparse.ArgumentParser:
    from handeye import __version__
    from handeye.cli import (
        batch,
        board,
        calibrate,
        check,
        compare,
        convert,
        demo,
        detect,
        plan,
        simulate,
    )

    parser = argparse.ArgumentParser(
        prog="handeye",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"handeye {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (calibrate, detect, check, simulate, convert, demo, board, plan, compare, batch):
        module.add_parser(commands)
    for sub in commands.choices.values():  # --debug after the command too
        sub.add_argument(
            "--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS
        )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args))
    except HandEyeError as exc:
        if args.debug:
            raise
        print(f"handeye: error: {exc}", file=sys.stderr)
        return 1 if isinstance(exc, DegenerateMotionError) else 2
    except KeyboardInterrupt:
        print("handeye: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # the last resort: a bug, said in one line
        if args.debug:
            raise
        print(
            f"handeye: internal error in 'handeye {args.command}': {type(exc).__name__}: {exc} "
            "(a bug: rerun with --debug for the traceback and please report it)",
            file=sys.stderr,
        )
        return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
