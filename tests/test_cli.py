"""The command line, end to end in-process: every command, formats, bags, exits and errors."""

import json

import numpy as np
import pytest

import handeye
from handeye import io
from handeye.cli import main
from handeye.geometry import (
    matrix_from_rotvec,
    rotation_distance,
    transform_from,
    transform_inverse,
    translation_distance,
)
from handeye.sim import simulate

FORMATS = ["csv", "tum", "mat4", "json", "yaml"]


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def truth(folder):
    t = json.loads((folder / "truth.json").read_text())
    return np.asarray(t["X"]), np.asarray(t["Y"])


@pytest.mark.parametrize("fmt", FORMATS)
def test_simulate_then_calibrate_every_format(tmp_path, capsys, fmt):
    code, out, _ = run(
        capsys, "simulate", "-o", tmp_path, "--format", fmt, "--poses", 15, "--seed", 3
    )
    assert code == 0 and "15 eye-in-hand poses" in out
    ext = {"mat4": ".txt"}.get(fmt, f".{fmt}")
    result = tmp_path / "result.json"
    code, out, err = run(
        capsys,
        "calibrate",
        "--robot",
        tmp_path / f"robot{ext}",
        "--camera",
        tmp_path / f"camera{ext}",
        "--robot-format",
        fmt,
        "--camera-format",
        fmt,
        "-o",
        result,
    )
    assert code == 0, err
    data = json.loads(result.read_text())
    X, _ = truth(tmp_path)
    assert rotation_distance(np.asarray(data["X"]["matrix"]), X) < np.radians(0.2)
    assert data["inputs"]["pairs"] == 15 and data["method"] == "auto"
    assert "handeye calibration (eye-in-hand, method auto)" in out and f"wrote {result}" in out


def test_json_on_stdout_and_exports(tmp_path, capsys):
    run(
        capsys, "simulate", "-o", tmp_path, "--poses", 12, "--setup", "eye-to-hand", "--units", "mm"
    )
    urdf, cmd = tmp_path / "x.urdf", tmp_path / "x.sh"
    code, out, err = run(
        capsys,
        "calibrate",
        "--robot",
        tmp_path / "robot.csv",
        "--camera",
        tmp_path / "camera.csv",
        "--setup",
        "eye-to-hand",
        "--units",
        "mm",
        "--json",
        "--frames",
        "base_link,tool0,cam,board",
        "--export",
        f"urdf={urdf}",
        "--export",
        f"ros2-command={cmd}",
    )
    assert code == 0, err
    result = json.loads(out)
    assert (result["X"]["parent"], result["X"]["child"]) == ("tool0", "board")
    assert (result["Y"]["parent"], result["Y"]["child"]) == ("base_link", "cam")
    # eye-to-hand, the exports are the camera's mounting: Y (base_link -> cam)
    assert (
        '<parent link="base_link"/>' in urdf.read_text()
        and "--child-frame-id cam" in cmd.read_text()
    )
    _, Y = truth(tmp_path)
    assert translation_distance(np.asarray(result["Y"]["matrix"]), Y) < 5e-3


def test_closed_form_method_and_pairing(tmp_path, capsys):
    run(capsys, "simulate", "-o", tmp_path, "--poses", 10)
    for method in handeye.solvers.names():
        code, out, err = run(
            capsys,
            "calibrate",
            "--robot",
            tmp_path / "robot.csv",
            "--camera",
            tmp_path / "camera.csv",
            "--method",
            method,
            "--pairing",
            "consecutive",
            "--json",
        )
        assert code == 0, (method, err)
        assert json.loads(out)["method"] == method


def test_check_finds_and_clears(tmp_path, capsys):
    run(capsys, "simulate", "-o", tmp_path, "--poses", 15)
    code, out, _ = run(
        capsys, "check", "--robot", tmp_path / "robot.csv", "--camera", tmp_path / "camera.csv"
    )
    assert code == 0 and "no convention problems" in out
    robot = io.read_poses(tmp_path / "robot.csv")
    io.write_poses(tmp_path / "inverted.csv", transform_inverse(robot.poses))
    code, out, _ = run(
        capsys,
        "check",
        "--robot",
        tmp_path / "inverted.csv",
        "--camera",
        tmp_path / "camera.csv",
        "--json",
    )
    assert code == 1
    assert [f["code"] for f in json.loads(out)["findings"]] == ["robot-inverted"]
    # calibrate stops with the fix, or applies it
    code, _, err = run(
        capsys,
        "calibrate",
        "--robot",
        tmp_path / "inverted.csv",
        "--camera",
        tmp_path / "camera.csv",
    )
    assert code == 2 and err.startswith(
        "handeye: error: the poses break a convention: [robot-inverted]"
    )
    assert err.count("\n") == 1 and "--fix-conventions" in err
    code, out, err = run(
        capsys,
        "calibrate",
        "--robot",
        tmp_path / "inverted.csv",
        "--camera",
        tmp_path / "camera.csv",
        "--fix-conventions",
    )
    assert code == 0 and "applied fix for robot-inverted" in out


def test_quaternion_order_is_found_in_files(tmp_path, capsys):
    run(capsys, "simulate", "-o", tmp_path, "--poses", 15)
    robot = io.read_poses(tmp_path / "robot.csv")
    # the same numbers under a header that claims xyzw: the reader takes them in the wrong order
    text = (tmp_path / "robot.csv").read_text().replace("qw,qx,qy,qz", "qx,qy,qz,qw")
    (tmp_path / "wrong.csv").write_text(text)
    code, out, _ = run(
        capsys, "check", "--robot", tmp_path / "wrong.csv", "--camera", tmp_path / "camera.csv"
    )
    assert code == 1 and "[quaternion-order] the robot file's quaternions" in out
    code, _, err = run(
        capsys, "calibrate", "--robot", tmp_path / "wrong.csv", "--camera", tmp_path / "camera.csv"
    )
    assert code == 2 and "[quaternion-order]" in err
    code, out, err = run(
        capsys,
        "calibrate",
        "--robot",
        tmp_path / "wrong.csv",
        "--camera",
        tmp_path / "camera.csv",
        "--fix-conventions",
        "--json",
    )
    assert code == 0, err
    assert any("quaternion-order" in w for w in json.loads(out)["warnings"])
    assert len(robot) == 15


def test_convert_round_trip(tmp_path, capsys):
    run(capsys, "simulate", "-o", tmp_path, "--poses", 6, "--format", "tum")
    code, out, _ = run(
        capsys, "convert", tmp_path / "robot.tum", tmp_path / "robot.json", "--invert"
    )
    assert code == 0 and "6 poses" in out
    back = io.read_poses(tmp_path / "robot.json")
    original = io.read_poses(tmp_path / "robot.tum")
    np.testing.assert_allclose(back.poses, transform_inverse(original.poses), atol=1e-12)
    np.testing.assert_allclose(back.stamps, original.stamps)


def test_convert_adds_and_drops_stamps_and_writes_txt_as_mat4(tmp_path, capsys):
    run(capsys, "simulate", "-o", tmp_path, "--poses", 5)
    csv, tum, txt = tmp_path / "robot.csv", tmp_path / "robot.tum", tmp_path / "robot.txt"
    code, _, err = run(capsys, "convert", csv, tum)
    assert code == 2 and "--add-stamps" in err and not tum.exists()
    assert run(capsys, "convert", csv, tum, "--add-stamps", "10,0.5")[0] == 0
    np.testing.assert_allclose(io.read_poses(tum).stamps, 10.0 + 0.5 * np.arange(5))
    code, _, err = run(capsys, "convert", tum, txt)
    assert code == 2 and "--drop-stamps" in err and not txt.exists()
    assert run(capsys, "convert", tum, txt, "--drop-stamps")[0] == 0
    assert len(txt.read_text().split("\n")[0].split()) == 16  # one 4x4 per line: mat4
    np.testing.assert_allclose(io.read_poses(txt).poses, io.read_poses(csv).poses, atol=1e-12)
    for bad in ("0,0", "x", "1,nan"):
        assert run(capsys, "convert", csv, tmp_path / "b.tum", "--add-stamps", bad)[0] == 2
    code, _, err = run(capsys, "convert", csv, csv)
    assert code == 2 and "is an input" in err


BAD_CASES = {
    "missing column": ("x,y,z,qw,qx,qy\n1,2,3,1,0,0\n", "missing column"),
    "not a number": ("x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\n0,0,abc,1,0,0,0\n", "line 3"),
    "empty": ("", "empty"),
}


@pytest.mark.parametrize("case", list(BAD_CASES))
def test_bad_files_exit_2_with_one_line_and_write_nothing(tmp_path, capsys, case):
    run(capsys, "simulate", "-o", tmp_path, "--poses", 5)
    text, needle = BAD_CASES[case]
    (tmp_path / "bad.csv").write_text(text)
    result = tmp_path / "result.json"
    code, out, err = run(
        capsys,
        "calibrate",
        "--robot",
        tmp_path / "bad.csv",
        "--camera",
        tmp_path / "camera.csv",
        "-o",
        result,
    )
    assert code == 2 and out == ""
    assert err.startswith("handeye: error: ") and err.count("\n") == 1 and needle in err
    assert "bad.csv" in err and not result.exists()


def test_lengths_units_and_options_are_checked(tmp_path, capsys):
    run(capsys, "simulate", "-o", tmp_path, "--poses", 6)
    robot = io.read_poses(tmp_path / "robot.csv")
    io.write_poses(tmp_path / "short.csv", robot.poses[:4])
    code, _, err = run(
        capsys, "calibrate", "--robot", tmp_path / "short.csv", "--camera", tmp_path / "camera.csv"
    )
    assert code == 2 and "short.csv" in err and "4" in err and "6" in err
    args = ["calibrate", "--robot", tmp_path / "robot.csv", "--camera", tmp_path / "camera.csv"]
    code, _, err = run(capsys, *args, "--export", "pdf=x.pdf")
    assert code == 2 and "--export: expected KIND=FILE" in err
    code, _, err = run(capsys, *args, "--noise", "1,2,3")
    assert code == 2 and "--noise: expected four numbers" in err
    code, _, err = run(capsys, *args, "--method", "magic")
    assert code == 2 and "unknown method 'magic'" in err
    with pytest.raises(SystemExit) as exit_info:  # argparse: bad usage is exit 2
        main(["calibrate", "--setup", "eye-on-hand"])
    assert exit_info.value.code == 2


def planar(tmp_path):
    d = simulate(10, rng=0)
    rng = np.random.default_rng(0)
    angles = rng.uniform(-1.5, 1.5, 10)
    R = matrix_from_rotvec(np.outer(angles, [0, 0, 1.0]))
    t = np.column_stack([rng.uniform(0.3, 0.7, 10), rng.uniform(-0.3, 0.3, 10), np.full(10, 0.4)])
    G = transform_from(R, t)
    io.write_poses(tmp_path / "robot.csv", G)
    io.write_poses(tmp_path / "camera.csv", transform_inverse(d.X) @ transform_inverse(G) @ d.Y)


def test_degenerate_motion_exits_1_when_strict(tmp_path, capsys):
    planar(tmp_path)
    args = ["calibrate", "--robot", tmp_path / "robot.csv", "--camera", tmp_path / "camera.csv"]
    code, out, err = run(capsys, *args)
    assert code == 0 and "not determined" in out and "documented choice" in out
    code, _, err = run(capsys, *args, "--strict")
    assert code == 1 and "translation of X along that axis is unobservable" in err
    with pytest.raises(handeye.DegenerateMotionError):
        main([str(a) for a in ["--debug", *args, "--strict"]])


def test_help_has_examples(capsys):
    for command in ("calibrate", "check", "simulate", "convert", "demo"):
        with pytest.raises(SystemExit) as info:
            main([command, "--help"])
        assert info.value.code == 0
        assert "examples:" in capsys.readouterr().out


def test_an_unforeseen_exception_is_one_line_with_its_own_exit_code(monkeypatch, capsys) -> None:
    """The last-resort boundary: a bug is exit 3 with one line naming the command, not a
    traceback and not exit 1 (which means a degenerate motion)."""
    from handeye.cli import EXIT_CODES, simulate

    def broken(args):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(simulate, "run", broken)
    assert main(["simulate", "-o", "unused"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "internal error in 'handeye simulate': ZeroDivisionError" in err and "--debug" in err
    assert set(EXIT_CODES) == {0, 1, 2, 3, 130}
    with pytest.raises(ZeroDivisionError):
        main(["simulate", "-o", "unused", "--debug"])  # --debug after the command works too


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "-o", "x", "--seed", "-1"],
        ["simulate", "-o", "x", "--noise", "nan,1,1,1"],
        ["simulate", "-o", "x", "--noise", "1e300,1,1,1"],
        ["simulate", "-o", "x", "--poses", "0"],
    ],
)
def test_bad_numbers_are_usage_errors(argv, tmp_path, capsys) -> None:
    argv = [a if a != "x" else str(tmp_path / "out") for a in argv]
    with pytest.raises(SystemExit) as exc:
        code = main(argv)
        raise SystemExit(code)
    assert exc.value.code == 2
    assert not (tmp_path / "out").exists()
    assert "Traceback" not in capsys.readouterr().err
