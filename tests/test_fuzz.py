"""Property-based fuzz test of ``handeye calibrate`` and ``handeye check`` (issue 10, item 3).

Random and mangled pose files (csv, tum, json: numbers replaced by huge, tiny, NaN or infinite
ones, lines dropped, duplicated or truncated, headers changed, garbage) and random option values,
run in-process through :func:`handeye.cli.main`. Whatever the input: the exit code is one of the
documented 0, 1, 2 (3 is an internal error, a bug: the test fails and hypothesis prints the
case), stderr holds no traceback, and a command that fails writes nothing.

``FUZZ_EXAMPLES`` (environment) sets the number of cases; the suite runs ``SUITE_EXAMPLES``.
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from handeye.cli import main
from handeye.io import format_poses
from handeye.sim import Noise, simulate

#: Cases run in the suite (about 10 s on 2 shared cores).
SUITE_EXAMPLES = 300
EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", SUITE_EXAMPLES))

DOCUMENTED_EXIT_CODES = {0, 1, 2}
FORMATS = ["csv", "tum", "json"]
NUMBERS = ["1e300", "-1e300", "1e-300", "nan", "NaN", "inf", "-inf", "1e6", "0", "-0", "1e999"]


@st.composite
def numbers_text(draw: st.DrawFn) -> str:
    """A number as a file could hold it, hostile or not."""
    return draw(
        st.one_of(
            st.sampled_from(NUMBERS),
            st.floats(allow_nan=True, allow_infinity=True).map(repr),
            st.integers(-(10**30), 10**30).map(str),
            st.text("0123456789.eE+-", min_size=1, max_size=8),
        )
    )


@st.composite
def pose_file(draw: st.DrawFn, poses: np.ndarray, fmt: str) -> str:
    """The poses in ``fmt``, then a few manglings."""
    stamps = np.arange(len(poses), dtype=float) if fmt == "tum" else None
    text = format_poses(poses, format=fmt, stamps=stamps)
    lines = text.splitlines()
    for _ in range(draw(st.sampled_from([0, 0, 0, 1, 1, 2, 3]))):
        if not lines:
            break
        k = draw(st.integers(0, len(lines) - 1))
        kind = draw(st.sampled_from(["number", "drop", "dup", "truncate", "header", "garbage"]))
        if kind == "number":
            tokens = lines[k].replace(",", " , ").split(" ")
            numeric = [i for i, t in enumerate(tokens) if any(c.isdigit() for c in t)]
            if numeric:
                i = draw(st.sampled_from(numeric))
                tokens[i] = draw(numbers_text())
                lines[k] = " ".join(tokens).replace(" , ", ",")
        elif kind == "drop":
            del lines[k]
        elif kind == "dup":
            lines.insert(k, lines[k])
        elif kind == "truncate":
            lines[k] = lines[k][: draw(st.integers(0, max(len(lines[k]) - 1, 0)))]
        elif kind == "header":
            lines[k] = draw(st.sampled_from(["x,y,z,qx,qy,qz,qw", "a,b,c", "# tum", "{", "[]"]))
        else:
            lines[k] = draw(st.text(max_size=20))
    return "\n".join(lines) + draw(st.sampled_from(["\n", ""]))


@st.composite
def options(draw: st.DrawFn) -> list[str]:
    """Random values of the options of the pose pipeline, valid or not."""
    argv: list[str] = []
    choices = {  # valid values first: drawn more often
        "--method": ["auto", "auto", "tsai", "daniilidis", "park", "shah", "li", "nonsense"],
        "--setup": ["eye-in-hand", "eye-to-hand", "eye-on-head"],
        "--units": ["m", "m", "mm", "km"],
        "--loss": ["none", "huber", "cauchy", "l1"],
        "--pairing": ["all", "consecutive", "reference", "some"],
    }
    for option, values in choices.items():
        if draw(st.integers(0, 3)) == 0:
            argv += [option, draw(st.sampled_from(values))]
    if draw(st.integers(0, 3)) == 0:
        argv += ["--seed", str(draw(st.integers(-5, 2**64)))]
    if draw(st.integers(0, 3)) == 0:
        levels = draw(
            st.one_of(
                st.lists(numbers_text(), min_size=0, max_size=5),
                st.lists(st.floats(0.0, 10.0).map(repr), min_size=4, max_size=4),
            )
        )
        argv += ["--noise", ",".join(levels) or ","]
    if draw(st.booleans()):
        argv += [draw(st.sampled_from(["--strict", "--fix-conventions", "--force", "--json"]))]
    return argv


def _data() -> dict[tuple[str, str], tuple[np.ndarray, np.ndarray]]:
    """Base pose sets: simulated (2, 3 and 8 poses), pure translations, one pose repeated,
    shuffled pairs."""
    data = {}
    for setup in ("eye-in-hand", "eye-to-hand"):
        for n in (2, 3, 8):
            d = simulate(n, setup=setup, rng=n, noise=Noise.typical())
            data[(f"sim{n}", setup)] = (d.T_base_gripper, d.T_cam_target)
        G, C = data[("sim8", setup)]
        still = np.broadcast_to(np.eye(3), (8, 3, 3))
        data[("translations", setup)] = (
            np.concatenate([np.concatenate([still, G[:, :3, 3:]], 2), G[:, 3:]], 1),
            np.concatenate([np.concatenate([still, C[:, :3, 3:]], 2), C[:, 3:]], 1),
        )
        data[("repeated", setup)] = (np.repeat(G[:1], 8, 0), np.repeat(C[:1], 8, 0))
        data[("shuffled", setup)] = (G, C[::-1])
    return data


DATA = _data()


@st.composite
def cases(draw: st.DrawFn) -> tuple[str, str, str, str, str, list[str]]:
    kind, setup = draw(st.sampled_from(sorted(DATA)))
    G, C = DATA[(kind, setup)]
    fmt_r, fmt_c = draw(st.sampled_from(FORMATS)), draw(st.sampled_from(FORMATS))
    robot = draw(pose_file(G, fmt_r))
    camera = draw(pose_file(C, fmt_c))
    command = draw(st.sampled_from(["calibrate", "check"]))
    argv = draw(options())
    if command == "check":  # check has --setup and --json only of these
        argv = [a for a in argv if a in ("--json",)] + (
            ["--setup", setup] if draw(st.booleans()) else []
        )
    return command, fmt_r, robot, fmt_c, camera, argv


def run_case(command: str, fmt_r: str, robot: str, fmt_c: str, camera: str, argv: list[str]):
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / f"robot.{fmt_r}").write_text(robot)
        (folder / f"camera.{fmt_c}").write_text(camera)
        full = [command, "--robot", str(folder / f"robot.{fmt_r}")]
        full += ["--camera", str(folder / f"camera.{fmt_c}"), *argv]
        if command == "calibrate":
            full += ["-o", str(folder / "out" / "result.json")]
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(full)
            except SystemExit as exc:  # argparse: bad usage
                code = exc.code if isinstance(exc.code, int) else 2
        written = (folder / "out" / "result.json").exists()
        return code, err.getvalue(), written, full


@settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    derandomize=EXAMPLES == SUITE_EXAMPLES,
)
@given(cases())
def test_fuzzed_files_and_options_end_in_a_documented_exit_code(case):
    code, err, written, argv = run_case(*case)
    assert code in DOCUMENTED_EXIT_CODES, f"exit {code} for {argv}: {err}"
    assert "Traceback" not in err, err
    if code != 0:
        assert not written, f"exit {code} but the result was written: {argv}"
