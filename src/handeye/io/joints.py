r"""Joint readings: a robot's joint angles at each pose, from files (docs/formats.md).

A joint file holds one reading of every joint per robot pose: ``csv`` with a header (an
optional ``stamp`` column, then one column per joint), or a ``json``/``yaml`` list of
``{"joints": [q_1, ..., q_n]}`` (optionally with ``"stamp"``). The columns of a csv are found by
the chain's joint names when every name is a column (any order, other columns ignored); else
every column but the stamp is a joint, in file order. Angles are radians, or degrees named so
(``units="deg"``), converted here and only here.

Every message names the file and the line (or ``poses[i]`` of a json/yaml list) and what is
wrong, as the pose files of :mod:`handeye.io.formats` do.

Pairing with robot poses (:func:`joints_for_poses`, :func:`nearest_readings`): by stamp when both
sides have stamps, each pose taking the reading of the nearest stamp within a tolerance (by
default half the median spacing of the poses' stamps, as :mod:`handeye.io.matching` pairs poses);
otherwise by order, reading ``i`` with pose ``i``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.io.files import atomic_write
from handeye.io.formats import (
    _STAMP_NAMES,
    PoseSet,
    _content_lines,
    _delimiter,
    _is_comment,
    _is_number,
    _parse,
    _read_text,
    _split,
    strict_json,
    strict_yaml,
)

__all__ = [
    "JOINT_UNITS",
    "MAX_JOINT_RAD",
    "JointReadings",
    "format_joints",
    "joints_for_poses",
    "nearest_readings",
    "read_joints",
    "write_joints",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Joint units a file may be in, and their scale to radians.
JOINT_UNITS = {"rad": 1.0, "deg": np.pi / 180.0}
#: Largest ``|q|`` read as radians: two turns either way. Beyond it the file is in degrees.
MAX_JOINT_RAD = 4.0 * np.pi


@dataclass(frozen=True, eq=False)
class JointReadings:
    """Joint readings, one row per robot pose, with where each came from.

    Attributes
    ----------
    names:
        The joints, in the order of the columns of :attr:`values`.
    values:
        (n, dof) joint angles, radians.
    stamps:
        (n,) seconds, or None.
    source:
        The file (or bag and topic) as given; every message about these readings starts with it.
    lines:
        (n,) 1-based line of each reading in a csv, or None (json/yaml: ``poses[i]``; a bag).
    warnings:
        Anything suspicious met while reading (readings left out of a bag).
    """

    names: tuple[str, ...]
    values: Array
    stamps: Array | None
    source: str
    lines: IntArray | None = None
    warnings: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        for name in ("values", "stamps", "lines"):
            value = getattr(self, name)
            if value is not None:
                value.setflags(write=False)

    def __len__(self) -> int:
        return len(self.values)

    @property
    def dof(self) -> int:
        return len(self.names)

    def location(self, i: int) -> str:
        """Where reading ``i`` is: ``"joints.csv line 7"`` or ``"joints.json poses[3]"``."""
        return f"{self.source} {_where(self.lines, int(i))}"

    def take(self, index: npt.ArrayLike) -> JointReadings:
        """The readings at ``index`` (an integer array), in that order."""
        k = np.asarray(index, dtype=np.int64)
        return JointReadings(
            names=self.names,
            values=self.values[k].copy(),
            stamps=None if self.stamps is None else self.stamps[k].copy(),
            source=self.source,
            lines=None if self.lines is None else self.lines[k].copy(),
            warnings=list(self.warnings),
        )

    def as_poses(self, T_base_gripper: npt.ArrayLike) -> PoseSet:
        """``T_base_gripper`` (n, 4, 4), computed from these readings (the forward kinematics),
        as a :class:`~handeye.io.formats.PoseSet` that carries their stamps, file and lines: the
        robot poses of a user who logs joints only."""
        poses = np.array(T_base_gripper, dtype=np.float64)
        if poses.shape != (len(self), 4, 4):
            raise InputError(
                f"expected ({len(self)}, 4, 4) poses, one per reading; got {poses.shape}"
            )
        return PoseSet(
            poses=poses,
            stamps=None if self.stamps is None else self.stamps.copy(),
            source=self.source,
            lines=None if self.lines is None else self.lines.copy(),
            rotation="matrix",
            quaternion_order=None,
            raw_quaternions=None,
            units="m",
        )


def _where(lines: IntArray | None, i: int) -> str:
    return f"line {lines[i]}" if lines is not None else f"poses[{i}]"


# --------------------------------------------------------------------------------------------
# Reading


def read_joints(
    path: str | os.PathLike[str],
    names: Sequence[str] | None = None,
    units: str = "rad",
    *,
    format: str | None = None,
) -> JointReadings:
    """Read a joint file (module docstring; docs/formats.md).

    Parameters
    ----------
    path:
        The file: ``.csv``, ``.json``, ``.yaml``/``.yml`` (other names: json when the text
        starts with ``[`` or ``{``, else csv).
    names:
        The chain's joint names, base to flange (:attr:`handeye.estimation.kinematics.Chain.
        joint_names`). A csv whose header names them all is read by name (any column order);
        otherwise its joint columns (all but the stamp, in file order) must be as many.
    units:
        ``"rad"`` (default) or ``"deg"``; the readings are returned in radians.
    format:
        ``"csv"``, ``"json"`` or ``"yaml"``, to override the name.

    Raises
    ------
    InputError
        For a missing or empty file, a missing column, a row of the wrong length, a value that
        is not a number or not finite, a repeated stamp, a count of joints unlike the chain's,
        and radians beyond :data:`MAX_JOINT_RAD` (degrees?); the message names the file and the
        line (``poses[i]`` in json/yaml).
    """
    source = os.fspath(path)
    if units not in JOINT_UNITS:
        raise InputError(f"joint units must be 'rad' or 'deg', got {units!r}")
    wanted = None if names is None else tuple(names)
    text = _read_text(Path(path), source)
    fmt = format or _format_of(source, text)
    if fmt == "csv":
        table = _read_csv(text, source, wanted)
    elif fmt in ("json", "yaml"):
        table = _read_document(text, source, fmt, wanted)
    else:
        raise InputError(f"unknown joint file format {fmt!r}; known: csv, json, yaml")
    return _assemble(table, source, units)


@dataclass(frozen=True)
class _Table:
    """A joint file's numbers: the joints (n, dof) with their column labels, the stamps."""

    names: tuple[str, ...]
    values: Array
    stamps: Array | None
    labels: list[str]
    lines: IntArray | None
    stamp_label: str = "'stamp'"


def _format_of(source: str, text: str) -> str:
    suffix = Path(source).suffix.lower()
    known = {".csv": "csv", ".json": "json", ".yaml": "yaml", ".yml": "yaml"}
    if suffix in known:
        return known[suffix]
    return "json" if text.lstrip().startswith(("[", "{")) else "csv"


def _read_csv(text: str, source: str, names: tuple[str, ...] | None) -> _Table:
    rows = [(n, line) for n, line in _content_lines(text) if not _is_comment(line)]
    if not rows or all(_is_number(t) for t in _split([rows[0][1]], _delimiter(rows[0][1]))[0]):
        raise InputError(
            f"{source}: no header row (a joint file needs one: an optional 'stamp' column, then "
            "one column per joint, e.g. stamp,joint_1,...,joint_6)"
        )
    header_line, header = rows[0]
    delimiter = _delimiter(header)
    written = _split([header], delimiter)[0]
    stamp, joints = _csv_columns(written, source, header_line, names)
    body = rows[1:]
    if not body:
        raise InputError(f"{source}: no joint readings (only the header, line {header_line})")
    lines = np.array([n for n, _ in body], dtype=np.int64)
    cells = []
    for number, row in zip(lines, _split([line for _, line in body], delimiter), strict=True):
        if len(row) != len(written):
            raise InputError(
                f"{source} line {number}: expected {len(written)} values (one per header "
                f"column), found {len(row)}"
            )
        cells.append([row[j] for j in [*stamp, *joints]])
    if delimiter == ";":  # decimal commas, as with pose files
        cells = [[cell.replace(",", ".") for cell in row] for row in cells]
    labels = [f"column {written[j]!r}" for j in [*stamp, *joints]]
    values = _parse(cells, labels, lines, source)
    column_names = tuple(written[j] for j in joints)
    return _Table(
        names=names if names is not None else column_names,
        values=values[:, len(stamp) :],
        stamps=values[:, 0].copy() if stamp else None,
        labels=labels[len(stamp) :],
        lines=lines,
        stamp_label=labels[0] if stamp else "",
    )


def _csv_columns(
    written: list[str], source: str, line: int, names: tuple[str, ...] | None
) -> tuple[list[int], list[int]]:
    """Header positions of the stamp (none or one) and of the joints, in the chain's order."""
    where = f"{source} line {line}"
    position: dict[str, int] = {}
    for j, name in enumerate(written):
        if not name:
            raise InputError(f"{where}: column {j + 1} of the header has no name")
        if name in position:
            raise InputError(f"{where}: column {name!r} appears twice")
        position[name] = j
    chain = set(names or ())
    stamps = [j for j, name in enumerate(written) if name.lower() in _STAMP_NAMES]
    stamps = [j for j in stamps if written[j] not in chain]
    if len(stamps) > 1:
        first, second = (written[j] for j in stamps[:2])
        raise InputError(f"{where}: columns {first!r} and {second!r} are both stamps")
    if names is not None and all(name in position for name in names):
        return stamps, [position[name] for name in names]
    others = [j for j in range(len(written)) if j not in stamps]
    if not others:
        raise InputError(f"{where}: no joint columns (found: {', '.join(written)})")
    if names is not None and len(others) != len(names):
        missing = [name for name in names if name not in position]
        raise InputError(
            f"{where}: {len(others)} joint columns ({', '.join(written[j] for j in others)}) but "
            f"the chain has {len(names)} joints, and the header does not name them all (missing "
            f"column(s) {', '.join(repr(m) for m in missing)})"
        )
    return stamps, others


def _read_document(text: str, source: str, fmt: str, names: tuple[str, ...] | None) -> _Table:
    if fmt == "json":
        document = strict_json(text, source, "a joint file")
    else:
        document = strict_yaml(text, source, "a joint file")
    poses = document.get("poses") if isinstance(document, dict) else document
    if not isinstance(poses, list):
        raise InputError(
            f'{source}: expected a list of readings {{"joints": [...]}} or an object with a '
            f"'poses' list, found {type(document).__name__}"
        )
    if not poses:
        raise InputError(f"{source}: no joint readings")
    has_stamp = isinstance(poses[0], dict) and "stamp" in poses[0]
    dof = len(names) if names is not None else None
    rows = []
    for i, pose in enumerate(poses):
        row, dof = _document_row(pose, f"{source} poses[{i}]", has_stamp, dof)
        rows.append(row)
    values = np.array(rows, dtype=np.float64)
    assert dof is not None
    return _Table(
        names=names if names is not None else tuple(f"joint_{k + 1}" for k in range(dof)),
        values=values[:, int(has_stamp) :],
        stamps=values[:, 0].copy() if has_stamp else None,
        labels=[f"'joints'[{k}]" for k in range(dof)],
        lines=None,
    )


def _document_row(
    pose: Any, where: str, has_stamp: bool, dof: int | None
) -> tuple[list[float], int]:
    if not isinstance(pose, dict) or "joints" not in pose:
        found = ", ".join(map(repr, pose)) if isinstance(pose, dict) else type(pose).__name__
        raise InputError(f"{where}: expected an object with 'joints' (found: {found or 'none'})")
    if ("stamp" in pose) != has_stamp:
        raise InputError(f"{where}: stamped or not unlike poses[0]; stamp all readings or none")
    joints = pose["joints"]
    if not isinstance(joints, list) or not joints:
        raise InputError(f"{where}: 'joints' must be a list of numbers, got {joints!r}")
    if dof is not None and len(joints) != dof:
        raise InputError(f"{where}: 'joints' has {len(joints)} values, expected {dof}")
    row = []
    for k, value in enumerate(([pose["stamp"]] if has_stamp else []) + joints):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            label = "'stamp'" if has_stamp and k == 0 else f"'joints'[{k - has_stamp}]"
            raise InputError(f"{where}: {label} is not a number: {value!r}")
        row.append(float(value))
    return row, len(joints)


def _assemble(table: _Table, source: str, units: str) -> JointReadings:
    """Check the numbers (finite, stamps unique, radians plausible) and convert to radians."""
    values, lines = table.values, table.lines
    with np.errstate(invalid="ignore"):
        bad = np.argwhere(~np.isfinite(values))
    if len(bad):
        i, j = (int(k) for k in bad[0])
        raise InputError(
            f"{source} {_where(lines, i)}: {table.labels[j]} is not finite: {float(values[i, j])!r}"
        )
    if table.stamps is not None:
        stamps = table.stamps
        if not np.isfinite(stamps).all():
            i = int(np.argmax(~np.isfinite(stamps)))
            raise InputError(
                f"{source} {_where(lines, i)}: {table.stamp_label} is not finite: "
                f"{float(stamps[i])!r}"
            )
        order = np.argsort(stamps, kind="stable")
        same = np.flatnonzero(stamps[order][1:] == stamps[order][:-1])
        if same.size:
            a, b = sorted((int(order[same[0]]), int(order[same[0] + 1])))
            raise InputError(
                f"{source}: stamp {float(stamps[a])!r} appears twice ({_where(lines, a)} and "
                f"{_where(lines, b)})"
            )
    if units == "rad" and (np.abs(values) > MAX_JOINT_RAD).any():
        i, j = (int(k) for k in np.argwhere(np.abs(values) > MAX_JOINT_RAD)[0])
        raise InputError(
            f"{source} {_where(lines, i)}: {table.labels[j]} is {values[i, j]:g}, beyond "
            f"+-4 pi rad (two turns): degrees? use --joint-units deg (units='deg')"
        )
    return JointReadings(
        names=table.names,
        values=values * JOINT_UNITS[units],
        stamps=table.stamps,
        source=source,
        lines=lines,
    )


# --------------------------------------------------------------------------------------------
# Pairing with robot poses


def nearest_readings(
    joints: JointReadings, stamps: npt.ArrayLike, tolerance: float | None = None
) -> tuple[IntArray, NDArray[np.bool_], float]:
    """For each of ``stamps`` (seconds), the index of the reading of the nearest stamp, whether
    it is within ``tolerance`` (seconds; default half the median spacing of ``stamps``), and
    the tolerance used.

    Raises
    ------
    InputError
        When the readings have no stamps, or no tolerance is given and ``stamps`` has fewer
        than two, or the tolerance is not a positive number.
    """
    s = np.asarray(stamps, dtype=np.float64)
    if joints.stamps is None:
        raise InputError(f"{joints.source} has no stamps: readings pair with poses by order")
    if tolerance is None:
        if len(s) < 2:
            raise InputError(
                f"one robot stamp, so no spacing to derive a tolerance for pairing it with "
                f"{joints.source} from; give a tolerance in seconds"
            )
        tolerance = 0.5 * float(np.median(np.diff(np.sort(s))))
    if not (np.isfinite(tolerance) and tolerance > 0):
        raise InputError(f"tolerance must be a positive number of seconds, got {tolerance!r}")
    order = np.argsort(joints.stamps, kind="stable")
    sorted_stamps = joints.stamps[order]
    right = np.clip(np.searchsorted(sorted_stamps, s), 0, len(order) - 1)
    left = np.clip(right - 1, 0, len(order) - 1)
    closer_left = np.abs(s - sorted_stamps[left]) <= np.abs(sorted_stamps[right] - s)
    index = order[np.where(closer_left, left, right)].astype(np.int64)
    within = np.abs(joints.stamps[index] - s) <= tolerance
    return index, within, float(tolerance)


def joints_for_poses(
    joints: JointReadings, robot: PoseSet, *, tolerance: float | None = None
) -> tuple[JointReadings, str]:
    """The reading of each robot pose, in robot order, and a line saying how they were paired:
    by nearest stamp when both have stamps (every pose needs a reading within ``tolerance``,
    default half the median spacing of the robot's stamps), else by order.

    Raises
    ------
    InputError
        Paired by order with different counts (naming both files and counts); a robot pose
        with no reading within the tolerance (naming its line and the nearest reading's).
    """
    if joints.stamps is None or robot.stamps is None:
        if len(joints) != len(robot):
            raise InputError(
                f"{joints.source} has {len(joints)} joint readings but {robot.source} has "
                f"{len(robot)} poses; without stamps in both files they pair by order, so the "
                "counts must be equal"
            )
        return joints, f"paired {len(robot)} robot poses with {joints.source} by order"
    index, within, tol = nearest_readings(joints, robot.stamps, tolerance)
    if not within.all():
        i = int(np.argmax(~within))
        offset = float(joints.stamps[index[i]] - robot.stamps[i])
        raise InputError(
            f"{robot.location(i)}: no joint reading within {tol:.6g} s of its stamp (nearest: "
            f"{joints.location(int(index[i]))}, {offset:+.6g} s); every robot pose needs its "
            "joints"
        )
    largest = float(np.abs(joints.stamps[index] - robot.stamps).max())
    return joints.take(index), (
        f"paired {len(robot)} robot poses with {joints.source} by nearest stamp (tolerance "
        f"{tol:.6g} s, largest offset {largest:.3g} s)"
    )


# --------------------------------------------------------------------------------------------
# Writing


def format_joints(
    names: Sequence[str], values: npt.ArrayLike, *, stamps: npt.ArrayLike | None = None
) -> str:
    """The text of a joint csv: a header ``[stamp,]`` and the joint ``names``, then one row per
    reading, radians at full precision (``repr``), so :func:`read_joints` gives them back
    exactly."""
    q = np.asarray(values, dtype=np.float64)
    names = list(names)
    if q.ndim != 2 or q.shape[1] != len(names):
        raise InputError(f"joint values must be (n, {len(names)}) for {names}; got {q.shape}")
    if not np.isfinite(q).all():
        raise InputError("joint values must be finite")
    header = ["stamp"] * (stamps is not None) + names
    table = q
    if stamps is not None:
        s = np.asarray(stamps, dtype=np.float64)
        if s.shape != (len(q),):
            raise InputError(f"stamps must have shape ({len(q)},) like the readings; got {s.shape}")
        table = np.column_stack([s, q])
    rows = "".join(",".join(map(repr, row)) + "\n" for row in table.tolist())
    return ",".join(header) + "\n" + rows


def write_joints(
    path: str | os.PathLike[str],
    names: Sequence[str],
    values: npt.ArrayLike,
    *,
    stamps: npt.ArrayLike | None = None,
) -> None:
    """Write a joint csv (:func:`format_joints`) atomically."""
    atomic_write(path, format_joints(names, values, stamps=stamps))
