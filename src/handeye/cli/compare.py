"""``handeye compare OLD NEW``: has the rig changed between two calibrations
(:func:`handeye.compare`)? Exit 0 same rig, 1 moved, 2 bad input."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

EXAMPLES = """\
examples:
  handeye compare last_week.json today.json
  handeye compare old.json new.json --alpha 0.01 --json

The test: the change of X and Y (12 tangent components) against the sum of both calibrations'
covariances; X and Y each tested for "only it changed" (chi-square, 6 dof), moved when the
smaller p-value doubled is below alpha (the joint 12-dof test reported beside). The full
covariance is in results written by
handeye calibrate (key "covariance"); results without it are compared on their per-axis 1-sigma
alone (no correlations: approximate, said so).

exit codes: 0 the same rig (within the uncertainties), 1 moved (p < alpha), 2 bad usage or bad
input (not results, no uncertainty, different setups or frame names)
"""


def add_parser(commands: Any) -> None:
    p = commands.add_parser(
        "compare",
        help="has the rig changed between two calibrations? (exit 1 if it moved)",
        description="Compare two calibrations of the same rig: how far X and Y moved, and "
        "whether that exceeds what their uncertainties explain.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("old", metavar="OLD", help="the earlier result (.json or .yaml)")
    p.add_argument("new", metavar="NEW", help="the later result")
    p.add_argument(
        "--alpha", type=float, default=0.05, help="level of the test (0.05): moved if p < alpha"
    )
    p.add_argument("--json", action="store_true", help="print the comparison as JSON")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import handeye
    from handeye.io.results import read_result

    old, new = read_result(args.old), read_result(args.new)
    result = handeye.compare(old, new, alpha=args.alpha)
    if args.json:
        out = {"old": args.old, "new": args.new, **result.to_dict()}
        sys.stdout.write(json.dumps(out, indent=2) + "\n")
    else:
        print(f"handeye compare {args.old} -> {args.new} ({result.setup})")
        print(f"  {result.summary()}")
        for note in result.notes:
            print(f"  note: {note}")
    return 1 if result.moved else 0
