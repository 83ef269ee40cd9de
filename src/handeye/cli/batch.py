"""``handeye batch DIR|MANIFEST -o OUTDIR``: many calibrations at once (:mod:`handeye.batch`)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from handeye.cli.common import add_quiet_argument, positive_int
from handeye.motions import SETUPS

EXAMPLES = """\
examples:
  handeye batch sessions/ -o results/
  handeye batch manifest.csv -o results/ --workers 2
  handeye batch manifest.yaml -o results/ --executor dask:tcp://scheduler:8786

A folder holds one subfolder per session with one robot.* and one camera.* pose file (and
optionally session.json with its options: rig, setup, method, units, ...). A manifest (csv or
yaml) has one row per session: session, robot, camera (paths relative to the manifest) and the
same optional columns. Sessions already done with the same inputs are skipped (--no-resume
redoes them); a failed session is reported and the others kept.

exit codes: 0 every session calibrated, 1 some sessions failed (see summary.csv), 2 bad usage
or bad input (the folder or manifest)
"""


def add_parser(commands: Any) -> None:
    p = commands.add_parser(
        "batch",
        help="calibrate many sessions (a folder or a manifest), with a summary table",
        description="Calibrate every session of a folder or a manifest, on a local process pool "
        "or a Dask cluster; write each result, summary.csv (and summary.parquet with pyarrow) "
        "and overview.html, comparing each session with the previous one of its rig.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("sessions", metavar="DIR|MANIFEST", help="a folder of sessions or a manifest")
    p.add_argument("-o", "--output", metavar="OUTDIR", required=True, help="folder to write into")
    p.add_argument(
        "--executor",
        default="local",
        metavar="local|dask:ADDRESS",
        help="local process pool (default), or a Dask scheduler (dask:tcp://host:8786; "
        "dask:local starts a local cluster)",
    )
    p.add_argument("--workers", type=positive_int, help="processes (default: the CPU count)")
    p.add_argument("--setup", choices=SETUPS, help="default setup of the sessions")
    p.add_argument("--method", help="default method of the sessions (auto)")
    p.add_argument("--units", choices=("m", "mm"), help="default translation units (m)")
    p.add_argument(
        "--no-resume", action="store_true", help="redo the sessions already done as well"
    )
    add_quiet_argument(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from handeye.batch import read_sessions, run_batch
    from handeye.errors import InputError

    defaults = {
        k: v for k, v in (("setup", args.setup), ("method", args.method), ("units", args.units))
        if v is not None
    }  # fmt: skip
    out = Path(args.output)
    sessions = read_sessions(args.sessions, exclude=[out], **defaults)
    if out.exists() and not out.is_dir():
        raise InputError(f"-o {args.output}: is a file; name a folder")
    total = len(sessions)
    count = 0

    def progress(outcome: Any) -> None:
        nonlocal count
        count += 1
        if args.quiet:
            return
        state = "done earlier" if outcome.resumed else outcome.status
        detail = f": {outcome.error}" if outcome.error else ""
        print(f"[{count}/{total}] {outcome.session.name}: {state}{detail}", file=sys.stderr)

    summary = run_batch(
        sessions,
        out,
        executor=args.executor,
        workers=args.workers,
        resume=not args.no_resume,
        progress=progress,
    )
    n_ok = total - len(summary.failed)
    resumed = sum(o.resumed for o in summary.outcomes)
    moved = [o.session.name for o in summary.outcomes if (o.comparison or {}).get("moved")]
    print(
        f"handeye batch: {n_ok} of {total} sessions calibrated ({resumed} done earlier), "
        f"{len(summary.failed)} failed, in {summary.seconds:.1f} s on {summary.executor}"
    )
    for o in summary.failed:
        print(f"  failed: {o.session.name}: {o.error}")
    if moved:
        print(f"  moved against the previous session of their rig: {', '.join(moved)}")
    for path in summary.files:
        print(f"  wrote {path}")
    return 1 if summary.failed else 0
