"""Many calibrations at once (:func:`run_batch`): sessions from a manifest or a folder, each
calibrated as ``handeye calibrate`` does, on a local process pool or a Dask cluster, resumable,
with a summary table and an overview page.

Sessions (:func:`read_sessions`):

- a folder: one subfolder per session (sorted by name), holding one ``robot.*`` and one
  ``camera.*`` pose file (any format of docs/formats.md) and optionally ``session.json`` with
  the session's options (the manifest's columns but ``session``, ``robot``, ``camera``);
- a manifest, ``.csv`` (a header row) or ``.yaml``/``.yml`` (a list of mappings, or
  ``sessions:`` holding one), one session per row: ``session`` (a unique name), ``robot``,
  ``camera`` (paths relative to the manifest's folder), optional ``rig``, ``setup``,
  ``method``, ``units``, ``robot_units``, ``camera_units``, ``quaternion_order``, ``seed``.

The work. The client reads and pairs each session's files (a bad file fails that session
alone), sends the poses to the executor, and writes each result as it comes back:
``OUTDIR/SESSION/result.json`` (the JSON of ``handeye calibrate``, with its ``inputs`` and
``covariance``) beside ``OUTDIR/SESSION/batch.json`` (the status, the time, the inputs'
fingerprint: SHA-256 of the files and options). A session whose ``result.json`` is there with
the same fingerprint is not redone (resume after an interruption); a failed one is retried.
The executor is ``local`` (:class:`concurrent.futures.ProcessPoolExecutor`) or
``dask:ADDRESS`` (an existing ``distributed`` scheduler, e.g. ``dask:tcp://host:8786``;
``dask:local`` starts a local cluster): the workers need handeye, not the files. The
calibration is seeded, so the results are the same on either.

Afterwards: each session of a ``rig`` is compared (:func:`handeye.compare`) with the previous
successful session of that rig (manifest order); ``OUTDIR/summary.csv`` (and
``summary.parquet`` when ``pyarrow`` is installed) and ``OUTDIR/overview.html`` hold one row
per session.
"""

from __future__ import annotations

import csv
import hashlib
import html
import io as _io
import json
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from handeye.errors import HandEyeError, InputError

__all__ = ["BatchSummary", "Session", "calibrate_payload", "read_sessions", "run_batch"]

OPTIONS = ("rig", "setup", "method", "units", "robot_units", "camera_units", "quaternion_order")
COLUMNS = ("session", "robot", "camera", *OPTIONS, "seed")
SUMMARY_COLUMNS = (
    "session", "rig", "status", "resumed", "error", "seconds", "n_poses", "n_inliers",
    "X_tx_mm", "X_ty_mm", "X_tz_mm", "X_std_rotation_deg", "X_std_translation_mm",
    "Y_tx_mm", "Y_ty_mm", "Y_tz_mm", "residual_rotation_deg", "residual_translation_mm",
    "uncertainty", "previous", "moved", "moved_sigma", "moved_p", "camera_moved_mm",
    "camera_moved_deg",
)  # fmt: skip


@dataclass(frozen=True)
class Session:
    """One calibration of a batch: its name, pose files and options (module docstring)."""

    name: str
    robot: str
    camera: str
    rig: str | None = None
    setup: str = "eye-in-hand"
    method: str = "auto"
    units: str = "m"
    robot_units: str | None = None
    camera_units: str | None = None
    quaternion_order: str | None = None
    seed: int = 0

    def fingerprint(self) -> str:
        """SHA-256 of the pose files' bytes and the options (what decides the result)."""
        h = hashlib.sha256()
        for path in (self.robot, self.camera):
            try:
                h.update(Path(path).read_bytes())
            except OSError:
                h.update(b"<unreadable>")
        options = {k: v for k, v in asdict(self).items() if k not in ("name", "robot", "camera")}
        h.update(json.dumps(options, sort_keys=True).encode())
        return h.hexdigest()


@dataclass
class Outcome:
    """What became of one session."""

    session: Session
    status: str  # "ok" or "failed"
    seconds: float = 0.0
    error: str | None = None
    result: dict[str, Any] | None = None
    resumed: bool = False
    comparison: dict[str, Any] | None = None
    previous: str | None = None


@dataclass
class BatchSummary:
    """The outcome of :func:`run_batch`: one :class:`Outcome` per session (in order), the files
    written, the wall time and the executor."""

    outcomes: list[Outcome]
    outdir: Path
    executor: str
    seconds: float
    files: list[str] = field(default_factory=list)

    @property
    def failed(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.status != "ok"]

    def rows(self) -> list[dict[str, Any]]:
        return [_row(o) for o in self.outcomes]


# --------------------------------------------------------------------------------------------
# sessions


def _session(row: dict[str, Any], base: Path, where: str) -> Session:
    unknown = sorted(set(row) - set(COLUMNS))
    if unknown:
        raise InputError(f"{where}: unknown column(s) {', '.join(unknown)}; known: {COLUMNS}")
    values = {k: (None if v in ("", None) else str(v)) for k, v in row.items()}
    for key in ("session", "robot", "camera"):
        if not values.get(key):
            raise InputError(f"{where}: no {key!r}")
    options: dict[str, Any] = {k: values[k] for k in OPTIONS if values.get(k) is not None}
    if values.get("seed") is not None:
        try:
            options["seed"] = int(str(values["seed"]))
        except ValueError:
            raise InputError(f"{where}: seed must be an integer; got {values['seed']!r}") from None
    name = str(values["session"])
    if name in (".", "..") or "/" in name or "\\" in name:
        raise InputError(f"{where}: a session name must be a plain folder name; got {name!r}")
    return Session(
        name=name,
        robot=str(base / str(values["robot"])),
        camera=str(base / str(values["camera"])),
        **options,
    )


def _from_folder(folder: Path, exclude: Sequence[Path]) -> list[Session]:
    sessions = []
    skip = {p.resolve() for p in exclude}
    for sub in sorted(p for p in folder.iterdir() if p.is_dir() and p.resolve() not in skip):
        files = {}
        for kind in ("robot", "camera"):
            found = sorted(
                p for p in sub.glob(f"{kind}.*") if p.is_file() and p.suffix != ".json"
            ) or sorted(sub.glob(f"{kind}.json"))
            if len(found) != 1:
                raise InputError(
                    f"{sub}: expected one {kind}.* pose file; found {len(found)} "
                    f"({', '.join(p.name for p in found) or 'none'})"
                )
            files[kind] = found[0].name
        row: dict[str, Any] = {"session": sub.name, **files}
        options = sub / "session.json"
        if options.is_file():
            try:
                extra = json.loads(options.read_text(encoding="utf-8"))
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise InputError(f"{options}: not valid JSON: {exc}") from None
            if not isinstance(extra, dict):
                raise InputError(f"{options}: expected an object of options")
            row.update(extra)
        sessions.append(_session(row, sub, str(sub)))
    if not sessions:
        raise InputError(f"{folder}: no session folders (one subfolder per session)")
    return sessions


def _from_manifest(path: Path) -> list[Session]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror or exc}") from None
    base = path.parent
    if path.suffix.lower() in (".yaml", ".yml"):
        from handeye.io.formats import require_yaml

        yaml = require_yaml("a yaml manifest")
        try:
            document = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise InputError(f"{path}: not valid YAML: {exc}") from None
        if isinstance(document, dict) and "sessions" in document:
            document = document["sessions"]
        if not isinstance(document, list) or not all(isinstance(r, dict) for r in document):
            raise InputError(f"{path}: expected a list of sessions (mappings)")
        sessions = [_session(r, base, f"{path} session {i + 1}") for i, r in enumerate(document)]
    else:
        reader = csv.DictReader(_io.StringIO(text))
        if reader.fieldnames is None:
            raise InputError(f"{path}: empty manifest")
        reader.fieldnames = [f.strip() for f in reader.fieldnames]
        sessions = [
            _session({k: (v or "").strip() for k, v in r.items()}, base, f"{path} line {i + 2}")
            for i, r in enumerate(reader)
        ]
    if not sessions:
        raise InputError(f"{path}: no sessions")
    return sessions


def read_sessions(
    path: str | os.PathLike[str],
    *,
    exclude: Sequence[str | os.PathLike[str]] = (),
    **defaults: Any,
) -> list[Session]:
    """The sessions of a folder or a manifest (module docstring); ``defaults`` (e.g.
    ``setup="eye-to-hand"``) for the options a session does not give; ``exclude``: folders that
    are not sessions (the output folder, when it is inside the folder of sessions).

    Raises
    ------
    InputError
        For a missing path, an unknown column, a row without its files, duplicate names.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(f"{os.fspath(path)}: no such file or folder")
    sessions = _from_folder(p, [Path(e) for e in exclude]) if p.is_dir() else _from_manifest(p)
    names: dict[str, int] = {}
    for i, s in enumerate(sessions):
        if s.name in names:
            raise InputError(f"{os.fspath(path)}: session {s.name!r} given twice")
        names[s.name] = i
    if defaults:
        given = {f for f in COLUMNS}
        bad = sorted(set(defaults) - given)
        if bad:
            raise InputError(f"unknown session default(s): {', '.join(bad)}")
        base = Session("", "", "")
        sessions = [
            replace(s, **{k: v for k, v in defaults.items() if getattr(s, k) == getattr(base, k)})
            for s in sessions
        ]
    return sessions


# --------------------------------------------------------------------------------------------
# one session


def _payload(session: Session) -> dict[str, Any]:
    """Read and pair the session's files (on the client): what a worker needs."""
    from handeye import io

    robot = io.read_poses(
        session.robot,
        units=session.robot_units or session.units,
        quaternion_order=session.quaternion_order,
    )
    camera = io.read_poses(
        session.camera,
        units=session.camera_units or session.units,
        quaternion_order=session.quaternion_order,
    )
    matched = io.match_poses(robot, camera)
    return {
        "name": session.name,
        "setup": session.setup,
        "method": session.method,
        "seed": session.seed,
        "T_base_gripper": matched.T_base_gripper,
        "T_cam_target": matched.T_cam_target,
        "warnings": [*robot.warnings, *camera.warnings],
        "inputs": {
            "robot": session.robot,
            "camera": session.camera,
            "pairs": len(matched),
            "pairing": list(matched.report),
        },
    }


def calibrate_payload(payload: dict[str, Any]) -> dict[str, Any]:
    """Calibrate one session's poses (on a worker): ``{"status", "seconds", "result" | "error"}``.
    Known errors (bad input, degenerate motion, a failed fit) fail the session, in one line."""
    import handeye
    from handeye.compare import covariance_dict

    start = time.perf_counter()
    try:
        cal = handeye.calibrate(
            payload["T_base_gripper"],
            payload["T_cam_target"],
            setup=payload["setup"],
            method=payload["method"],
            seed=payload["seed"],
        ).with_warnings(*payload["warnings"])
        result = cal.to_dict()
        result["inputs"] = payload["inputs"]
        result.update(covariance_dict(cal))
        return {"status": "ok", "seconds": time.perf_counter() - start, "result": result}
    except HandEyeError as exc:
        return {
            "status": "failed",
            "seconds": time.perf_counter() - start,
            "error": f"{type(exc).__name__}: {exc}",
        }


# --------------------------------------------------------------------------------------------
# executors


def _local(workers: int | None) -> Callable[[list[dict[str, Any]]], Iterator[tuple[int, Any]]]:
    from concurrent.futures import ProcessPoolExecutor, as_completed

    def run(payloads: list[dict[str, Any]]) -> Iterator[tuple[int, Any]]:
        with ProcessPoolExecutor(max_workers=workers or os.cpu_count()) as pool:
            futures = {pool.submit(calibrate_payload, p): i for i, p in enumerate(payloads)}
            for f in as_completed(futures):
                yield futures[f], f.result()

    return run


def _dask(address: str, workers: int | None) -> Callable[..., Iterator[tuple[int, Any]]]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise InputError(
            "--executor dask:... needs the 'distributed' package: pip install 'handeye[dask]'"
        ) from None

    def run(payloads: list[dict[str, Any]]) -> Iterator[tuple[int, Any]]:
        cluster = None
        if address == "local":
            cluster = LocalCluster(
                n_workers=workers or os.cpu_count() or 1,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            )
        try:
            client = Client(cluster if cluster is not None else address, timeout="10s")
        except OSError as exc:
            raise InputError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        try:
            futures = client.map(calibrate_payload, payloads, pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            for f in as_completed(futures):
                yield index[f.key], f.result()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

    return run


def _executor(spec: str, workers: int | None) -> Callable[..., Iterator[tuple[int, Any]]]:
    if spec == "local":
        return _local(workers)
    if spec.startswith("dask:") and len(spec) > 5:
        return _dask(spec[5:], workers)
    raise InputError(f"unknown executor {spec!r}: use local or dask:ADDRESS (or dask:local)")


# --------------------------------------------------------------------------------------------
# the batch


def _done(session: Session, folder: Path, fingerprint: str) -> Outcome | None:
    """The outcome of a session already done with these inputs, else None."""
    meta, result = folder / "batch.json", folder / "result.json"
    try:
        info = json.loads(meta.read_text(encoding="utf-8"))
        if info.get("fingerprint") != fingerprint or info.get("status") != "ok":
            return None
        data = json.loads(result.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    return Outcome(session, "ok", float(info.get("seconds", 0.0)), result=data, resumed=True)


def _write(outcome: Outcome, folder: Path, fingerprint: str) -> None:
    from handeye.io import atomic_write, to_json

    folder.mkdir(parents=True, exist_ok=True)
    if outcome.result is not None:
        atomic_write(folder / "result.json", to_json(outcome.result))
    meta = {
        "session": outcome.session.name,
        "status": outcome.status,
        "seconds": outcome.seconds,
        "error": outcome.error,
        "fingerprint": fingerprint,
    }
    atomic_write(folder / "batch.json", json.dumps(meta, indent=2) + "\n")


def run_batch(
    sessions: Sequence[Session],
    outdir: str | os.PathLike[str],
    *,
    executor: str = "local",
    workers: int | None = None,
    resume: bool = True,
    progress: Callable[[Outcome], None] | None = None,
) -> BatchSummary:
    """Calibrate every session (module docstring); returns the :class:`BatchSummary` and
    writes the results, ``summary.csv`` (``summary.parquet`` with pyarrow) and
    ``overview.html`` into ``outdir``.

    Parameters
    ----------
    sessions:
        From :func:`read_sessions`.
    executor:
        ``"local"`` (a process pool of ``workers``, default the CPU count) or
        ``"dask:ADDRESS"`` (``"dask:local"``: a local cluster of ``workers`` processes).
    resume:
        Skip the sessions already done with the same inputs.
    progress:
        Called with each session's outcome as it is known.
    """
    start = time.perf_counter()
    out = Path(outdir)
    run = _executor(executor, workers)
    outcomes: list[Outcome | None] = [None] * len(sessions)
    prints = [s.fingerprint() for s in sessions]
    todo: list[int] = []
    payloads: list[dict[str, Any]] = []
    for i, s in enumerate(sessions):
        done = _done(s, out / s.name, prints[i]) if resume else None
        if done is not None:
            outcomes[i] = done
        else:
            try:
                payloads.append(_payload(s))
                todo.append(i)
                continue
            except HandEyeError as exc:
                outcomes[i] = Outcome(s, "failed", error=f"{type(exc).__name__}: {exc}")
                _write(outcomes[i], out / s.name, prints[i])  # type: ignore[arg-type]
        if progress is not None:
            progress(outcomes[i])  # type: ignore[arg-type]
    if payloads:
        for k, reply in run(payloads):
            i = todo[k]
            s = sessions[i]
            o = Outcome(
                s, reply["status"], reply["seconds"], reply.get("error"), reply.get("result")
            )
            _write(o, out / s.name, prints[i])
            outcomes[i] = o
            if progress is not None:
                progress(o)
    final = [o for o in outcomes if o is not None]
    _compare_rigs(final)
    summary = BatchSummary(final, out, executor, time.perf_counter() - start)
    summary.files = _write_tables(summary)
    return summary


def _compare_rigs(outcomes: list[Outcome]) -> None:
    """Each successful session of a rig against the previous successful one of that rig."""
    import handeye

    last: dict[str, Outcome] = {}
    for o in outcomes:
        rig = o.session.rig
        if rig is None or o.status != "ok" or o.result is None:
            continue
        prev = last.get(rig)
        if prev is not None and prev.result is not None:
            try:
                c = handeye.compare(prev.result, o.result)
                o.comparison = c.to_dict()
                o.comparison["summary"] = c.summary()
            except HandEyeError as exc:
                o.comparison = {"error": str(exc)}
            o.previous = prev.session.name
        last[rig] = o


def _std_max(part: dict[str, Any], key: str) -> float | None:
    v = part.get(key)
    if not v or any(x is None for x in v):
        return None
    return float(max(v))


def _row(o: Outcome) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(SUMMARY_COLUMNS)
    row.update(
        session=o.session.name,
        rig=o.session.rig,
        status=o.status,
        resumed=o.resumed,
        error=o.error,
        seconds=round(o.seconds, 4),
        previous=o.previous,
    )
    r = o.result
    if r is not None:
        tx, ty = np.asarray(r["X"]["matrix"])[:3, 3], np.asarray(r["Y"]["matrix"])[:3, 3]
        row.update(
            n_poses=len(r["inliers"]),
            n_inliers=int(sum(bool(v) for v in r["inliers"])),
            X_tx_mm=1e3 * tx[0], X_ty_mm=1e3 * tx[1], X_tz_mm=1e3 * tx[2],
            Y_tx_mm=1e3 * ty[0], Y_ty_mm=1e3 * ty[1], Y_tz_mm=1e3 * ty[2],
            X_std_rotation_deg=_std_max(r["X"], "std_rotation_deg"),
            X_std_translation_mm=_std_max(r["X"], "std_translation_mm"),
            residual_rotation_deg=r["residuals"]["rotation_deg"]["rms"],
            residual_translation_mm=r["residuals"]["translation_mm"]["rms"],
            uncertainty=(r.get("uncertainty") or {}).get("kind"),
        )  # fmt: skip
    c = o.comparison
    if c is not None and "total" in c:
        cam = c[c["camera"]]
        row.update(
            moved=c["moved"],
            moved_sigma=c["sigma"],
            moved_p=c["p_value"],
            camera_moved_mm=cam["translation_mm"],
            camera_moved_deg=cam["rotation_deg"],
        )
    elif c is not None:
        row["error"] = f"compare: {c['error']}"
    return row


def _csv_text(rows: list[dict[str, Any]]) -> str:
    buffer = _io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(SUMMARY_COLUMNS), lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if v is None else v) for k, v in r.items()})
    return buffer.getvalue()


def _html(summary: BatchSummary, rows: list[dict[str, Any]]) -> str:
    shown = ("session", "rig", "status", "n_inliers", "n_poses", "X_std_rotation_deg",
             "X_std_translation_mm", "residual_translation_mm", "previous", "moved",
             "moved_sigma", "camera_moved_mm", "error")  # fmt: skip

    def cell(v: Any) -> str:
        if isinstance(v, float):
            v = f"{v:.4g}"
        style = ' class="bad"' if v in ("failed", True) else ""
        return f"<td{style}>{html.escape('' if v is None else str(v))}</td>"

    head = "".join(f"<th>{html.escape(k)}</th>" for k in shown)
    body = "\n".join("<tr>" + "".join(cell(r[k]) for k in shown) + "</tr>" for r in rows)
    n_ok = sum(r["status"] == "ok" for r in rows)
    return (
        "<!doctype html>\n<html><head><meta charset='utf-8'><title>handeye batch</title>"
        "<style>body{font-family:sans-serif}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:2px 6px;font-size:13px}.bad{background:#fdd}"
        "</style></head><body>\n"
        f"<h1>handeye batch: {n_ok} of {len(rows)} sessions calibrated</h1>\n"
        f"<p>executor {html.escape(summary.executor)}, {summary.seconds:.1f} s; "
        "moved: the session against the previous one of its rig (handeye compare, p &lt; 0.05)"
        f"</p>\n<table><tr>{head}</tr>\n{body}\n</table></body></html>\n"
    )


def _write_tables(summary: BatchSummary) -> list[str]:
    from handeye.io import atomic_write

    rows = summary.rows()
    out = summary.outdir
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "summary.csv", _csv_text(rows))
    atomic_write(out / "overview.html", _html(summary, rows))
    files = [str(out / "summary.csv"), str(out / "overview.html")]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return files
    table = pa.Table.from_pylist(rows)
    tmp = out / ".summary.parquet.tmp"
    pq.write_table(table, tmp)
    os.replace(tmp, out / "summary.parquet")
    return [*files, str(out / "summary.parquet")]
