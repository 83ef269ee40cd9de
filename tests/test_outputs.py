"""Outputs are checked before any work and written as one transaction: all new or all old."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from handeye.cli.common import check_outputs
from handeye.errors import InputError
from handeye.io import files

SRC = Path(__file__).resolve().parents[1] / "src"


def names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_a_set_of_files_is_written_whole(tmp_path: Path) -> None:
    a, b = tmp_path / "a.json", tmp_path / "b.html"
    files.write_files([(a, "A\n", False), (b, "B\n", True)])
    assert a.read_text() == "A\n" and b.read_text() == "B\n"
    assert b.stat().st_mode & 0o100 and not a.stat().st_mode & 0o100
    assert names(tmp_path) == ["a.json", "b.html"]


@pytest.mark.parametrize("failure", ["oserror", "interrupt"])
def test_a_failure_while_staging_keeps_every_old_file(tmp_path, monkeypatch, failure) -> None:
    a, b = tmp_path / "a.json", tmp_path / "b.html"
    a.write_text("old a\n")
    b.write_text("old b\n")
    calls = []

    def fsync(fd: int) -> None:
        calls.append(fd)
        if len(calls) == 2:  # the second file: after the first was staged
            if failure == "oserror":
                raise OSError(28, "No space left on device")
            raise KeyboardInterrupt

    monkeypatch.setattr(files.os, "fsync", fsync)
    expected = InputError if failure == "oserror" else KeyboardInterrupt
    with pytest.raises(expected):
        files.write_files([(a, "new a\n", False), (b, "new b\n", False)])
    assert a.read_text() == "old a\n" and b.read_text() == "old b\n"
    assert names(tmp_path) == ["a.json", "b.html"]  # no staged file left


def test_a_missing_folder_fails_before_anything_is_replaced(tmp_path: Path) -> None:
    a = tmp_path / "r.json"
    a.write_text("old\n")
    with pytest.raises(InputError, match=r"cannot write .*nonexistent.*tf\.sh"):
        files.write_files([(a, "new\n", False), (tmp_path / "nonexistent" / "tf.sh", "x", True)])
    assert a.read_text() == "old\n"
    assert names(tmp_path) == ["r.json"]


@pytest.mark.skipif(not hasattr(signal, "SIGTERM") or os.name != "posix", reason="POSIX signals")
def test_sigterm_while_staging_leaves_no_temporary_and_the_old_files(tmp_path: Path) -> None:
    """A kill (SIGTERM) while writing: the staged files are removed, the old ones kept."""
    (tmp_path / "a.json").write_text("old a\n")
    (tmp_path / "b.html").write_text("old b\n")
    script = textwrap.dedent(
        f"""
        import os, signal, sys
        sys.path.insert(0, {str(SRC)!r})
        from handeye.io import files
        real = files._stage
        def stage(target, text, executable, staged):
            temp = real(target, text, executable, staged)
            if target.name == "a.json":
                os.kill(os.getpid(), signal.SIGTERM)
            return temp
        files._stage = stage
        files.write_files([({str(tmp_path / "a.json")!r}, "new a", False),
                           ({str(tmp_path / "b.html")!r}, "new b", False)])
        """
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode != 0 and "KeyboardInterrupt" in done.stderr
    assert (tmp_path / "a.json").read_text() == "old a\n"
    assert (tmp_path / "b.html").read_text() == "old b\n"
    assert names(tmp_path) == ["a.json", "b.html"]


def test_an_output_that_is_an_input_or_another_output_is_refused(tmp_path: Path) -> None:
    robot = tmp_path / "robot.csv"
    robot.write_text("x\n")
    link = tmp_path / "link.csv"
    link.symlink_to(robot)
    with pytest.raises(InputError, match=r"-o .*robot\.csv: is an input"):
        check_outputs([("-o", robot)], [robot])
    with pytest.raises(InputError, match=r"--report .*link\.csv: is an input"):
        check_outputs([("--report", link)], [robot])  # the same file through a link
    with pytest.raises(InputError, match=r"--export urdf .*same\.json: written twice"):
        check_outputs(
            [("-o", tmp_path / "same.json"), ("--export urdf", tmp_path / "same.json")], []
        )
    with pytest.raises(InputError, match="is a folder"):
        check_outputs([("-o", tmp_path)], [])
    check_outputs([("-o", tmp_path / "new" / "dir" / "r.json"), ("--report", None)], [robot])


def test_an_output_under_a_file_is_refused_first(tmp_path: Path) -> None:
    """The folder of an output must be a folder (or creatable): a path under a file is not."""
    plain = tmp_path / "notes.txt"
    plain.write_text("x\n")
    with pytest.raises(InputError, match="not a writable folder"):
        check_outputs([("-o", plain / "sub" / "r.json")], [])


def simulated_files(tmp_path: Path) -> tuple[Path, Path]:
    from handeye import io
    from handeye.sim import simulate

    d = simulate(8, rng=0)
    robot, camera = tmp_path / "robot.json", tmp_path / "camera.csv"
    io.write_poses(robot, d.T_base_gripper)
    io.write_poses(camera, d.T_cam_target)
    return robot, camera


@pytest.mark.parametrize(
    "outputs",
    [
        ["-o", "{robot}"],
        ["--report", "{camera}"],
        ["-o", "{dir}/same.json", "--report", "{dir}/same.json"],
        ["-o", "{dir}/same.json", "--export", "urdf={dir}/same.json"],
        ["-o", "{dir}/r.json", "--export", "ros2-command={dir}/notes.txt/tf.sh"],
    ],
)
def test_calibrate_refuses_bad_outputs_before_any_work(tmp_path, capsys, outputs) -> None:
    from handeye.cli import main

    robot, camera = simulated_files(tmp_path)
    (tmp_path / "notes.txt").write_text("notes\n")
    (tmp_path / "r.json").write_text("old\n")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    args = [a.format(robot=robot, camera=camera, dir=tmp_path) for a in outputs]
    code = main(["calibrate", "--robot", str(robot), "--camera", str(camera), *args])
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and (
        "is an input" in err or "written twice" in err or "writable" in err
    )
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_calibrate_writes_every_output_or_none(tmp_path, capsys, monkeypatch) -> None:
    from handeye.cli import main

    robot, camera = simulated_files(tmp_path)
    args = ["calibrate", "--robot", str(robot), "--camera", str(camera)]
    outputs = ["-o", str(tmp_path / "new" / "r.json"), "--report", str(tmp_path / "r.html")]
    outputs += ["--export", f"urdf={tmp_path / 'x.urdf'}"]
    assert main([*args, *outputs]) == 0  # a missing folder of an output is created
    before = {p: p.read_bytes() for p in (tmp_path / "new" / "r.json", tmp_path / "r.html")}
    calls = []

    def fsync(fd: int) -> None:
        calls.append(fd)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")

    monkeypatch.setattr(files.os, "fsync", fsync)
    assert main([*args, "--seed", "3", *outputs]) == 2
    assert "No space left on device" in capsys.readouterr().err
    assert {p: p.read_bytes() for p in before} == before  # every old output as it was
    assert not [p for p in tmp_path.rglob("*.tmp")]
