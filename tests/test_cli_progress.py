"""Long runs say what they do (issue 10, item 12): a line per stage on stderr (a live line on a
terminal, plain lines otherwise), ``--quiet`` to silence, and a library that prints nothing."""

from __future__ import annotations

import io
import sys

import pytest

from handeye.cli import main
from handeye.cli.common import StageLines, progress
from handeye.io import read_poses
from handeye.vision.pipeline import STAGES, calibrate_from_images

pytest.importorskip("cv2")

CALIBRATE_STAGES = ["detection", "intrinsics", "selection", "start", "refinement"]


def calibrate_args(rs, *extra) -> list[str]:
    return [
        *("calibrate", "--robot", str(rs.robot_path), "--images", str(rs.folder)),
        *("--board", rs.board, "--cache-dir", str(rs.folder.parent / "cache"), *extra),
    ]


def stage_lines(err: str) -> list[str]:
    return [line.split(":")[1].strip() for line in err.splitlines() if line.startswith("handeye: ")]


def test_plain_stage_lines_when_stderr_is_not_a_terminal(rendered_set, capsys) -> None:
    assert main(calibrate_args(rendered_set)) == 0
    err = capsys.readouterr().err
    assert stage_lines(err) == CALIBRATE_STAGES
    assert "\r" not in err and "\x1b" not in err
    assert err.splitlines()[0] == "handeye: detection: 8 images"


def test_detect_has_stage_lines_too(rendered_set, capsys) -> None:
    argv = ["detect", "--images", str(rendered_set.folder), "--board", rendered_set.board]
    assert main([*argv, "--no-cache"]) == 0
    assert stage_lines(capsys.readouterr().err) == ["detection", "intrinsics"]
    robot = ["--robot", str(rendered_set.robot_path)]
    assert main([*argv, *robot, "--no-cache"]) == 0
    assert stage_lines(capsys.readouterr().err) == CALIBRATE_STAGES


@pytest.mark.parametrize("command", ["calibrate", "detect"])
def test_quiet_silences_the_stages(rendered_set, capsys, command: str) -> None:
    if command == "calibrate":
        argv = calibrate_args(rendered_set, "--quiet")
    else:
        argv = ["detect", "--images", str(rendered_set.folder), "--board", rendered_set.board]
        argv += ["--no-cache", "--quiet"]
    assert main(argv) == 0
    assert capsys.readouterr().err == ""


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_live_lines_on_a_terminal(rendered_set, capsys, monkeypatch) -> None:
    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    assert main(calibrate_args(rendered_set)) == 0
    text = terminal.getvalue()
    assert "\rdetection: [" in text and "] 8/8\n" in text
    lines = text.split("\n")
    tail = [line for line in lines if line.split(":")[0] in CALIBRATE_STAGES[1:]]
    assert [line.split(":")[0] for line in tail] == CALIBRATE_STAGES[1:]
    assert all(line.endswith(" s") and " ... " in line for line in tail), tail


def test_the_library_prints_nothing_and_reports_every_stage(rendered_set, capsys) -> None:
    seen: list[tuple[str, str]] = []
    robot = read_poses(rendered_set.robot_path).poses
    calibrate_from_images(
        robot,
        rendered_set.folder,
        rendered_set.board,
        progress=lambda stage, detail: seen.append((stage, detail)),
    )
    assert [stage for stage, _ in seen] == list(STAGES)
    assert seen[1] == ("intrinsics", "from 8 images")
    out, err = capsys.readouterr()
    assert out == "" and err == ""


def test_progress_helpers(capsys, monkeypatch) -> None:
    assert list(progress(iter([1, 2]), 2, "work")) == [1, 2]
    assert capsys.readouterr().err == "handeye: work: 2 images\n"
    assert list(progress(iter([1, 2]), 2, "work", quiet=True)) == [1, 2]
    stages = StageLines(quiet=True)
    stages("intrinsics", "from 3 images")
    stages.close()
    assert capsys.readouterr().err == ""
    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    stages = StageLines()
    stages("intrinsics", "from 3 images")
    stages("selection", "now")
    stages.close()
    lines = terminal.getvalue().split("\n")
    assert lines[0].startswith("intrinsics: from 3 images ... ") and lines[0].endswith(" s")
    assert lines[1].startswith("selection: now ... ") and lines[2] == ""
