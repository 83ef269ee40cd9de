"""handeye.batch and ``handeye batch``: sessions from a folder or a manifest, a failing session
alone, resuming, the summary, the comparison within a rig, and the same results on Dask."""

from __future__ import annotations

import csv
import json
import shutil

import pytest

from handeye import io
from handeye.batch import read_sessions, run_batch
from handeye.cli import main
from handeye.errors import InputError
from handeye.sim import simulate


def write_session(folder, data, part=slice(None), rig=None):
    folder.mkdir(parents=True, exist_ok=True)
    io.write_poses(folder / "robot.csv", data.T_base_gripper[part])
    io.write_poses(folder / "camera.csv", data.T_cam_target[part])
    if rig is not None:
        (folder / "session.json").write_text(json.dumps({"rig": rig}))


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    """Four sessions: a and b of rig r1 (the same X and Y), c of rig r2, bad with a broken
    camera file."""
    root = tmp_path_factory.mktemp("sessions")
    d = simulate(40, rng=7)
    write_session(root / "a", d, slice(0, 20), rig="r1")
    write_session(root / "b", d, slice(20, 40), rig="r1")
    write_session(root / "c", simulate(15, rng=8), rig="r2")
    write_session(root / "bad", d, slice(0, 10))
    (root / "bad" / "camera.csv").write_text("x,y,z\n1,2\n")
    return root


def test_a_folder_batch_keeps_the_good_sessions_and_reports_the_bad(sessions, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["batch", str(sessions), "-o", str(out), "--workers", "1", "--quiet"])
    text = capsys.readouterr().out
    assert code == 1 and "3 of 4 sessions calibrated" in text and "failed: bad:" in text
    rows = {r["session"]: r for r in csv.DictReader((out / "summary.csv").open())}
    assert rows["bad"]["status"] == "failed" and "camera.csv" in rows["bad"]["error"]
    assert all(rows[s]["status"] == "ok" for s in "abc")
    result = json.loads((out / "a" / "result.json").read_text())
    assert result["setup"] == "eye-in-hand" and len(result["covariance"]["matrix"]) == 12
    # b is compared with a (the same rig, unchanged): not moved; c has no earlier session
    assert rows["b"]["previous"] == "a" and rows["b"]["moved"] == "False"
    assert rows["c"]["previous"] == "" and rows["a"]["previous"] == ""
    assert "<td>b</td>" in (out / "overview.html").read_text()
    try:
        import pyarrow.parquet as pq
    except ImportError:  # the parquet extra is optional: the csv above is the summary then
        assert not (out / "summary.parquet").exists()
    else:
        table = pq.read_table(out / "summary.parquet").to_pylist()
        assert [r["session"] for r in table] == list(rows) and table[1]["previous"] == "a"
    inside = sessions / "results"  # an output folder inside the sessions' is not a session
    assert main(["batch", str(sessions), "-o", str(inside), "--workers", "1", "--quiet"]) == 1
    assert main(["batch", str(sessions), "-o", str(inside), "--workers", "1", "--quiet"]) == 1
    assert "3 of 4 sessions calibrated (3 done earlier)" in capsys.readouterr().out
    shutil.rmtree(inside)
    meta = json.loads((out / "bad" / "batch.json").read_text())
    assert meta["status"] == "failed" and not (out / "bad" / "result.json").exists()


def test_a_batch_resumes_and_redoes_what_changed(sessions, tmp_path):
    all_sessions = [s for s in read_sessions(sessions) if s.name != "bad"]
    out = tmp_path / "out"
    first = run_batch(all_sessions, out, workers=1)
    assert not first.failed and not any(o.resumed for o in first.outcomes)
    again = run_batch(all_sessions, out, workers=1)
    assert all(o.resumed for o in again.outcomes)
    assert [o.result for o in again.outcomes] == [o.result for o in first.outcomes]
    changed = [s if s.name != "c" else s.__class__(**{**s.__dict__, "method": "tsai"})
               for s in all_sessions]  # fmt: skip
    third = run_batch(changed, out, workers=1)
    assert [o.resumed for o in third.outcomes] == [True, True, False]
    assert third.outcomes[2].result["method"] == "tsai"


def test_a_manifest_with_relative_paths_and_its_errors(sessions, tmp_path, capsys):
    manifest = tmp_path / "m.csv"
    rel = sessions.relative_to(tmp_path) if sessions.is_relative_to(tmp_path) else sessions
    manifest.write_text(
        "session,robot,camera,rig,setup\n"
        f"one,{rel}/a/robot.csv,{rel}/a/camera.csv,r1,eye-in-hand\n"
        f"two,{rel}/b/robot.csv,{rel}/missing.csv,r1,\n"
    )
    out = tmp_path / "out"
    assert main(["batch", str(manifest), "-o", str(out), "--workers", "1", "--quiet"]) == 1
    rows = {r["session"]: r for r in csv.DictReader((out / "summary.csv").open())}
    assert rows["one"]["status"] == "ok"
    assert "missing.csv: no such file" in rows["two"]["error"]
    capsys.readouterr()
    (tmp_path / "dup.csv").write_text("session,robot,camera\nx,a,b\nx,c,d\n")
    assert main(["batch", str(tmp_path / "dup.csv"), "-o", str(out)]) == 2
    assert "session 'x' given twice" in capsys.readouterr().err
    (tmp_path / "cols.csv").write_text("session,robot,camera,colour\nx,a,b,red\n")
    with pytest.raises(InputError, match="unknown column"):
        read_sessions(tmp_path / "cols.csv")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no session folders"):
        read_sessions(tmp_path / "empty")
    with pytest.raises(InputError, match="unknown executor"):
        run_batch(read_sessions(manifest), out, executor="spark")


def test_a_yaml_manifest(sessions, tmp_path):
    pytest.importorskip("yaml")
    manifest = tmp_path / "m.yaml"
    manifest.write_text(
        f"sessions:\n  - session: one\n    robot: {sessions}/c/robot.csv\n"
        f"    camera: {sessions}/c/camera.csv\n    seed: 3\n"
    )
    (s,) = read_sessions(manifest)
    assert s.name == "one" and s.seed == 3 and s.camera.endswith("c/camera.csv")


def test_dask_gives_the_same_results_as_the_local_pool(sessions, tmp_path):
    distributed = pytest.importorskip("distributed", reason="the dask extra is not installed")
    chosen = read_sessions(sessions)
    local = run_batch(chosen, tmp_path / "local", workers=1)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        dask = run_batch(chosen, tmp_path / "dask", executor=f"dask:{cluster.scheduler_address}")
    assert [o.status for o in dask.outcomes] == [o.status for o in local.outcomes]
    for s in ("a", "b", "c"):
        assert (tmp_path / "dask" / s / "result.json").read_text() == (
            tmp_path / "local" / s / "result.json"
        ).read_text()


def test_the_benchmark_runs():
    from test_benchmarks import run_benchmark

    out = run_benchmark("batch.py", "--smoke", "--executors", "local")
    assert "| local pool | 8 | 7 | 1 |" in out and "failed alone: s0003" in out, out
