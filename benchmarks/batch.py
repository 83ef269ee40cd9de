"""``handeye batch``: sessions per second on the local process pool and on a local Dask cluster,
the same results on both, and a session with bad input failing alone.

Data: ``--sessions`` simulated sessions (``handeye.sim.simulate``, 20 poses each, typical
noise, eye-in-hand, seeds 0..), written as csv pose files in one folder per session; one of them
gets a broken camera file. Each executor runs the whole folder into its own output folder with
``--workers`` processes; then the second run of the local pool (everything done: resumed) is
timed too, and every ``result.json`` of the two executors is compared byte for byte.

Run: ``PYTHONPATH=src python benchmarks/batch.py [--sessions N] [--workers W] [--smoke]``.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from handeye import io  # noqa: E402
from handeye.batch import read_sessions, run_batch  # noqa: E402
from handeye.errors import InputError  # noqa: E402
from handeye.sim import simulate  # noqa: E402


def write_sessions(root: Path, n: int) -> None:
    for i in range(n):
        d = simulate(20, rng=i)
        folder = root / f"s{i:04d}"
        folder.mkdir(parents=True)
        io.write_poses(folder / "robot.csv", d.T_base_gripper)
        io.write_poses(folder / "camera.csv", d.T_cam_target)
    (root / "s0003" / "camera.csv").write_text("x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sessions", type=int, default=1000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--executors", default="local,dask:local", help="comma-separated (local,dask:local)"
    )
    parser.add_argument("--smoke", action="store_true", help="8 sessions")
    args = parser.parse_args()
    n = 8 if args.smoke else args.sessions
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        start = time.perf_counter()
        write_sessions(root / "sessions", n)
        print(f"{n} sessions of 20 poses written in {time.perf_counter() - start:.1f} s")
        sessions = read_sessions(root / "sessions")
        runs = {}
        labels = {"local": "local pool", "dask:local": "local Dask cluster"}
        for executor in args.executors.split(","):
            label = labels.get(executor, executor)
            try:
                runs[label] = run_batch(
                    sessions, root / label.replace(" ", "_").replace(":", "_"), executor=executor,
                    workers=args.workers,
                )  # fmt: skip
            except InputError as exc:  # no Dask installed: said in the table
                print(f"{label}: not run ({type(exc).__name__}: {exc})")
        again = run_batch(sessions, root / "local_pool", workers=args.workers)
        print(f"\n| executor ({args.workers} workers) | sessions | calibrated | failed | wall s "
              "| sessions per second |")  # fmt: skip
        print("|---|---|---|---|---|---|")
        for label, s in [*runs.items(), ("local pool, resumed (all done)", again)]:
            ok = n - len(s.failed)
            print(f"| {label} | {n} | {ok} | {len(s.failed)} | {s.seconds:.1f} | "
                  f"{n / s.seconds:.1f} |")  # fmt: skip
        for label, s in runs.items():
            for o in s.failed:
                print(f"- {label}: failed alone: {o.session.name}: {o.error[:120]}")
        if len(runs) == 2:
            a, b = (root / "local_pool", root / "local_Dask_cluster")
            names = [s.name for s in sessions]
            same = sum(
                (a / m / "result.json").read_bytes() == (b / m / "result.json").read_bytes()
                for m in names
                if (a / m / "result.json").exists()
            )
            done = sum((a / m / "result.json").exists() for m in names)
            print(f"- identical result.json on both executors: {same} of {done}")


if __name__ == "__main__":
    main()
