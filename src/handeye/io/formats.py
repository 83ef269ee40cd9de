"""Pose files: read and write ``csv``, ``tum``, ``mat4``, ``json`` and ``yaml`` (docs/formats.md).

Every reader turns a file into a numeric table, one row per pose, with a label per column and the
line (or ``poses[i]`` index) of each row; a :class:`_Layout` says which columns hold the stamp, the
translation and the rotation. One assembly step then checks and converts the table, so every
format gets the same checks and the same messages, each naming the file, the line or pose, and
what is wrong (``robot.csv line 7: column 'qw' is not a number: 'abc'``).

Conversions at this boundary, and only here: millimetres to metres (``units="mm"``), the file's
quaternion order to ``wxyz``, quaternions within :data:`REPAIR_ATOL` of unit norm normalised and
rotation matrices within :data:`REPAIR_ATOL` of orthonormal projected onto the nearest rotation,
with a warning naming the lines when the defect is larger than rounding in the file
(:data:`~handeye.validation.ROTATION_ATOL`).
"""

from __future__ import annotations

import csv
import json
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import ModuleType
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError, MissingDependencyError
from handeye.geometry import (
    matrix_from_quat,
    matrix_from_rotvec,
    quat_from_matrix,
    rotvec_from_matrix,
    transform_from,
)
from handeye.io.files import atomic_write
from handeye.validation import LAST_ROW_ATOL, ROTATION_ATOL, check_transforms

__all__ = [
    "FORMATS",
    "QUATERNION_ORDERS",
    "REPAIR_ATOL",
    "UNITS",
    "MissingDependencyError",
    "PoseSet",
    "format_poses",
    "pose_format",
    "read_poses",
    "require_yaml",
    "write_poses",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

FORMATS = ("csv", "tum", "mat4", "json", "yaml")
#: Quaternion orders a caller may name; a csv header may imply another permutation of ``wxyz``.
QUATERNION_ORDERS = ("wxyz", "xyzw")
#: Input units and their scale to metres.
UNITS = {"m": 1.0, "mm": 1e-3}
#: Largest ``| |q| - 1 |`` or ``max |R^T R - I|`` repaired (with a warning); beyond it is an error.
REPAIR_ATOL = 1e-3

#: The one table of pose formats and file names: the suffixes read and written as each format (a
#: ``.txt`` name says no format: it is sniffed when read, and written as ``mat4``, whose
#: :data:`DEFAULT_SUFFIX` it is).
SUFFIXES = {
    "csv": (".csv",),
    "tum": (".tum",),
    "mat4": (".mat4",),
    "json": (".json",),
    "yaml": (".yaml", ".yml"),
}
#: The name a writer that chooses the file name gives each format (``mat4`` files are commonly
#: ``.txt`` in MATLAB toolboxes; the format is then named, not implied).
DEFAULT_SUFFIX = {"csv": ".csv", "tum": ".tum", "mat4": ".txt", "json": ".json", "yaml": ".yaml"}
_FORMAT_OF_SUFFIX = {suffix: fmt for fmt, names in SUFFIXES.items() for suffix in names}
#: A name that says no format when read (sniffed) is written in the format whose default it is.
_WRITTEN_AS = {".txt": "mat4"}
_STAMP_NAMES = ("stamp", "time", "timestamp", "t")
_TRANSLATION = ("x", "y", "z")
_QUATERNION = ("qw", "qx", "qy", "qz")
_ROTVEC = ("rx", "ry", "rz")
_TUM_COLUMNS = ("stamp", "x", "y", "z", "qx", "qy", "qz", "qw")
_MAT4_ENTRIES = tuple(f"entry [{r}, {c}]" for r in range(4) for c in range(4))
_TOKEN_SPLIT = re.compile(r"[\s,;]+")
_YAML_STARTS = ("---", "- ", "poses:")
_LISTED = 10  # locations named in one message before "and N more"
_PLURAL = {"quaternion": "quaternions", "rotvec": "rotation vectors", "matrix": "matrices"}


def require_yaml(purpose: str) -> ModuleType:
    """Import PyYAML, or raise :class:`MissingDependencyError` saying what needed it."""
    try:
        import yaml
    except ImportError as exc:
        raise MissingDependencyError(
            f"{purpose} needs PyYAML, an optional dependency: pip install 'handeye[yaml]'"
        ) from exc
    return yaml


# --------------------------------------------------------------------------------------------
# PoseSet


@dataclass(frozen=True, eq=False)
class PoseSet:
    """Poses read from a file, with where each came from.

    Attributes
    ----------
    poses:
        (n, 4, 4) rigid transforms in metres, as ``T_a_b`` of the file (``T_base_gripper`` for a
        robot file, ``T_cam_target`` for a camera file).
    stamps:
        (n,) seconds, or None when the file has no stamps.
    source:
        The file name as given; every message about these poses starts with it.
    lines:
        (n,) 1-based line number of each pose, or None for json/yaml (then poses are named by
        their index, ``poses[i]``).
    rotation:
        How the file gives rotations: ``"quaternion"``, ``"rotvec"`` or ``"matrix"``.
    quaternion_order:
        The order in which the four numbers of :attr:`raw_quaternions` were read: ``"wxyz"``,
        ``"xyzw"`` (or, for a csv whose columns say so, another permutation such as ``"xwyz"``);
        None without quaternions.
    raw_quaternions:
        (n, 4) the quaternion numbers exactly as in the file, in file order, before
        normalisation; None without quaternions.
    units:
        The file's translation units (``"m"`` or ``"mm"``); :attr:`poses` are in metres.
    warnings:
        Repairs made while reading (normalised quaternions, re-orthonormalised matrices).
    """

    poses: Array
    stamps: Array | None
    source: str
    lines: IntArray | None
    rotation: str
    quaternion_order: str | None
    raw_quaternions: Array | None
    units: str
    warnings: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        for name in ("poses", "stamps", "lines", "raw_quaternions"):
            value = getattr(self, name)
            if value is not None:
                value.setflags(write=False)

    def __len__(self) -> int:
        return len(self.poses)

    def location(self, i: int) -> str:
        """Where pose ``i`` is in the file: ``"robot.csv line 7"`` or ``"poses.json poses[3]"``."""
        return f"{self.source} {_where(self.lines, int(i))}"

    def locations(self, index: npt.ArrayLike) -> str:
        """Several poses in one phrase: ``"robot.csv lines 4, 9"`` (at most ten named)."""
        return f"{self.source} {_where_many(self.lines, np.asarray(index, dtype=np.int64))}"

    def with_quaternion_order(self, order: str) -> PoseSet:
        """The same numbers re-read with the quaternion order ``order`` (``"wxyz"`` or
        ``"xyzw"``): for testing the hypothesis "this file's quaternions are really xyzw".

        Raises
        ------
        InputError
            When the file has no quaternions, or ``order`` is not a known order.
        """
        _check_order(order)
        if self.raw_quaternions is None:
            raise InputError(
                f"{self.source} has no quaternions (its rotations are "
                f"{_PLURAL[self.rotation]}); a quaternion order does not apply"
            )
        q_wxyz = _wxyz_from(self.raw_quaternions, order)
        q_wxyz = q_wxyz / np.linalg.norm(q_wxyz, axis=-1, keepdims=True)  # checked when read
        poses = self.poses.copy()
        poses[:, :3, :3] = matrix_from_quat(q_wxyz)
        note = f"{self.source}: quaternions re-read as {order} (read as {self.quaternion_order})"
        return replace(
            self,
            poses=poses,
            quaternion_order=order,
            raw_quaternions=self.raw_quaternions.copy(),
            stamps=None if self.stamps is None else self.stamps.copy(),
            lines=None if self.lines is None else self.lines.copy(),
            warnings=[*self.warnings, note],
        )


def _where(lines: IntArray | None, i: int) -> str:
    return f"line {lines[i]}" if lines is not None else f"poses[{i}]"


def _where_many(lines: IntArray | None, index: IntArray) -> str:
    shown = index[:_LISTED]
    more = f" and {len(index) - _LISTED} more" if len(index) > _LISTED else ""
    if lines is not None:
        word = "line" if len(index) == 1 else "lines"
        return f"{word} {', '.join(str(n) for n in lines[shown])}{more}"
    return ", ".join(f"poses[{i}]" for i in shown) + more


def _wxyz_from(raw: Array, order: str) -> Array:
    """Quaternions ``wxyz`` from numbers stored in ``order`` (a permutation of ``"wxyz"``)."""
    return raw[..., [order.index(c) for c in "wxyz"]]


def _check_order(order: str) -> None:
    if order not in QUATERNION_ORDERS:
        raise InputError(f"quaternion_order must be 'wxyz' or 'xyzw', got {order!r}")


def _unit_scale(units: str) -> float:
    if units not in UNITS:
        raise InputError(f"units must be 'm' or 'mm', got {units!r}")
    return UNITS[units]


# --------------------------------------------------------------------------------------------
# Reading: file -> (table, layout) -> PoseSet


class _Layout(NamedTuple):
    """Columns of a table: ``[stamp] + 16 matrix entries`` for ``rotation="matrix"``, else
    ``[stamp] + x y z + 4 quaternion numbers (in quaternion_order) or 3 rotation-vector ones``."""

    rotation: str
    has_stamp: bool
    quaternion_order: str | None = None


class _Table(NamedTuple):
    """Numbers (n, k) of a file, a label per column for messages, and each row's line number
    (None for json/yaml, whose rows are named ``poses[i]``)."""

    values: Array
    labels: Sequence[str]
    lines: IntArray | None


def read_poses(
    path: str | os.PathLike[str],
    format: str | None = None,
    *,
    units: str = "m",
    quaternion_order: str | None = None,
    missing: bool = False,
) -> PoseSet:
    """Read a pose file of any format of :data:`FORMATS` (docs/formats.md).

    Parameters
    ----------
    path:
        The file. Its name (as given) starts every message.
    format:
        One of :data:`FORMATS`. By default from the extension (``.csv``, ``.tum``, ``.mat4``,
        ``.json``, ``.yaml``/``.yml``), else from the content: a leading ``[`` or ``{`` is json,
        ``- `` or ``poses:`` yaml, a header naming columns csv, 8 numbers a line tum, 16 mat4.
    units:
        Translation units of the file, ``"m"`` or ``"mm"``; poses are returned in metres.
    quaternion_order:
        ``"wxyz"`` or ``"xyzw"``: read the four quaternion numbers of each pose in this order,
        whatever the file's column names or format say (the positional order is overridden).
    missing:
        Allow missing views (several cameras, :func:`handeye.calibrate_cameras`): a row whose
        pose numbers are all ``nan`` (its stamp, if any, a number) is a pose the camera did not
        see, returned as a pose of NaN; a row partly ``nan`` is still an error.

    Returns
    -------
    PoseSet

    Raises
    ------
    InputError
        For a missing, empty or malformed file; the message names the file, the line (or pose
        index) and what is wrong.
    MissingDependencyError
        For a yaml file without PyYAML installed.
    """
    source = os.fspath(path)
    scale = _unit_scale(units)
    if quaternion_order is not None:
        _check_order(quaternion_order)
    text = _read_text(Path(path), source)
    fmt = format or _format_from_name(source) or _sniff(text, source)
    if fmt not in _READERS:
        raise InputError(f"unknown pose format {fmt!r}; known: {', '.join(FORMATS)}")
    table, layout = _READERS[fmt](text, source)
    if quaternion_order is not None:
        if layout.rotation != "quaternion":
            raise InputError(
                f"{source} has no quaternions (its rotations are "
                f"{_PLURAL[layout.rotation]}); quaternion_order does not apply"
            )
        layout = layout._replace(quaternion_order=quaternion_order)
    with np.errstate(over="ignore", invalid="ignore"):  # huge numbers are refused by name below
        return _assemble(table, layout, source, units, scale, missing)


def _read_text(path: Path, source: str) -> str:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError(f"{source}: no such file") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{source}: not a UTF-8 text file (byte {exc.start})") from None
    except OSError as exc:
        raise InputError(f"{source}: cannot read: {exc.strerror or exc}") from None
    if not text.strip():
        raise InputError(f"{source}: file is empty")
    return text


def _format_from_name(source: str) -> str | None:
    return _FORMAT_OF_SUFFIX.get(Path(source).suffix.lower())


def _sniff(text: str, source: str) -> str:
    """The format of a file whose name does not tell it."""
    if text.lstrip().startswith(("[", "{")):
        return "json"
    lines = _content_lines(text)
    data = [(n, line) for n, line in lines if not _is_comment(line)]
    if data and data[0][1].startswith(_YAML_STARTS):
        return "yaml"
    if _find_header(lines) is not None:
        return "csv"
    if not data:
        raise InputError(f"{source}: no poses (only comments)")
    number, first = data[0]
    count = len(_tokens(first))
    fmt = {8: "tum", 16: "mat4"}.get(count)
    if fmt is None:
        raise InputError(
            f"{source}: cannot tell the format from the content: line {number} has {count} "
            "numbers (tum has 8 a line, mat4 16); give the format explicitly"
        )
    return fmt


def _content_lines(text: str) -> list[tuple[int, str]]:
    """Non-blank lines, stripped, with their 1-based numbers."""
    return [(n, s) for n, line in enumerate(text.splitlines(), 1) if (s := line.strip())]


def _is_comment(line: str) -> bool:
    return line.startswith(("#", "%"))


def _tokens(line: str) -> list[str]:
    return _TOKEN_SPLIT.split(line)


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _data_rows(text: str) -> list[tuple[int, list[str]]]:
    """Tokens of every line that is neither blank nor a comment (tum, mat4)."""
    return [(n, _tokens(line)) for n, line in _content_lines(text) if not _is_comment(line)]


def _fixed_width(
    rows: list[tuple[int, list[str]]], width: int, source: str, hint: str
) -> tuple[list[list[str]], IntArray]:
    for number, tokens in rows:
        if len(tokens) != width:
            raise InputError(
                f"{source} line {number}: expected {width} numbers, found {len(tokens)} ({hint})"
            )
    return [tokens for _, tokens in rows], np.array([n for n, _ in rows], dtype=np.int64)


def _parse(cells: list[list[str]], labels: Sequence[str], lines: IntArray, source: str) -> Array:
    """Cells (n, k) of text to numbers; the first one that is not a number is named."""
    try:
        return np.array(cells, dtype=np.float64).reshape(len(cells), len(labels))
    except ValueError:
        pass
    for row, number in zip(cells, lines, strict=True):
        for label, cell in zip(labels, row, strict=True):
            if not _is_number(cell):
                raise InputError(f"{source} line {number}: {label} is not a number: {cell!r}")
    raise InputError(f"{source}: cannot read the numbers")  # numpy and float() disagree


def _read_tum(text: str, source: str) -> tuple[_Table, _Layout]:
    cells, lines = _fixed_width(_data_rows(text), 8, source, "tum: stamp x y z qx qy qz qw")
    labels = [f"column {name!r}" for name in _TUM_COLUMNS]
    table = _Table(_parse(cells, labels, lines, source), labels, lines)
    return table, _Layout("quaternion", has_stamp=True, quaternion_order="xyzw")


def _read_mat4(text: str, source: str) -> tuple[_Table, _Layout]:
    cells, lines = _fixed_width(_data_rows(text), 16, source, "mat4: a row-major 4x4")
    table = _Table(_parse(cells, _MAT4_ENTRIES, lines, source), _MAT4_ENTRIES, lines)
    return table, _Layout("matrix", has_stamp=False)


# csv ----------------------------------------------------------------------------------------


def _find_header(lines: list[tuple[int, str]]) -> int | None:
    """Index in ``lines`` of the csv header: the first line that is not a comment, or a comment
    before it that names the columns x, y and z (``numpy.savetxt`` writes ``# x,y,z,...``).
    None when the first line that is not a comment holds only numbers."""
    for k, (_, line) in enumerate(lines):
        if not _is_comment(line):
            return None if all(_is_number(t) for t in _tokens(line)) else k
        if set(_TRANSLATION) <= set(_column_names(line[1:])):
            return k
    return None


def _delimiter(header: str) -> str | None:
    """``;`` or ``,`` when the header uses one, else None (whitespace)."""
    return next((d for d in ";," if d in header), None)


def _split(lines: list[str], delimiter: str | None) -> list[list[str]]:
    """Cells of each line: split on ``delimiter`` (csv quoting rules), or on whitespace."""
    if delimiter is None:
        return [line.split() for line in lines]
    return [[cell.strip() for cell in row] for row in csv.reader(lines, delimiter=delimiter)]


def _column_names(header: str) -> list[str]:
    return [cell.lower() for cell in _split([header.strip()], _delimiter(header))[0]]


def _read_csv(text: str, source: str) -> tuple[_Table, _Layout]:
    lines = _content_lines(text)
    k = _find_header(lines)
    if k is None:
        raise InputError(
            f"{source}: no header row (csv needs one naming the columns, e.g. x,y,z,qw,qx,qy,qz)"
        )
    header_line, header = lines[k]
    header = header[1:] if _is_comment(header) else header
    delimiter = _delimiter(header)
    written = _split([header], delimiter)[0]
    columns, layout = _csv_columns([c.lower() for c in written], source, header_line)
    rows = [(n, line) for n, line in lines[k + 1 :] if not _is_comment(line)]
    line_numbers = np.array([n for n, _ in rows], dtype=np.int64)
    cells = []
    for number, row in zip(
        line_numbers, _split([line for _, line in rows], delimiter), strict=True
    ):
        if len(row) != len(written):
            raise InputError(
                f"{source} line {number}: expected {len(written)} values (one per header "
                f"column), found {len(row)}"
            )
        cells.append([row[j] for j in columns])
    if delimiter == ";":  # spreadsheets in many locales write decimal commas with semicolons
        cells = [[cell.replace(",", ".") for cell in row] for row in cells]
    labels = [f"column {written[j]!r}" for j in columns]
    return _Table(_parse(cells, labels, line_numbers, source), labels, line_numbers), layout


def _csv_columns(names: list[str], source: str, line: int) -> tuple[list[int], _Layout]:
    """Header positions of the table columns ``[stamp] x y z rotation``, and their layout.

    Quaternion columns keep their file order, which becomes the layout's quaternion order.
    """
    where = f"{source} line {line}"
    position: dict[str, int] = {}
    for j, name in enumerate(names):
        if name in position and name in (*_STAMP_NAMES, *_TRANSLATION, *_QUATERNION, *_ROTVEC):
            raise InputError(f"{where}: column {name!r} appears twice")
        position.setdefault(name, j)
    stamps = [name for name in _STAMP_NAMES if name in position]
    if len(stamps) > 1:
        raise InputError(f"{where}: columns {stamps[0]!r} and {stamps[1]!r} are both stamps")
    has_q = any(name in position for name in _QUATERNION)
    has_r = any(name in position for name in _ROTVEC)
    if has_q and has_r:
        raise InputError(
            f"{where}: both quaternion (qw, qx, qy, qz) and rotation-vector (rx, ry, rz) "
            "columns; keep one"
        )
    rotation = _ROTVEC if has_r else _QUATERNION
    missing = [name for name in (*_TRANSLATION, *rotation) if name not in position]
    if missing:
        either = "" if has_q or has_r else " (or rx, ry, rz for a rotation vector)"
        raise InputError(
            f"{source}: missing column(s) {', '.join(repr(m) for m in missing)}{either} "
            f"(found: {', '.join(names)})"
        )
    rotation_columns = sorted(position[name] for name in rotation) if has_q else None
    columns = [position[s] for s in stamps] + [position[name] for name in _TRANSLATION]
    if rotation_columns is None:
        return columns + [position[name] for name in _ROTVEC], _Layout("rotvec", bool(stamps))
    order = "".join(names[j][1] for j in rotation_columns)
    return columns + rotation_columns, _Layout("quaternion", bool(stamps), order)


# json / yaml ----------------------------------------------------------------------------------


#: Longest integer literal read from a json file (a longer one is no pose coordinate).
MAX_INTEGER_DIGITS = 50


def strict_json(text: str, source: str, what: str) -> Any:
    """Strict JSON: a duplicate key or an integer of more than ``MAX_INTEGER_DIGITS`` digits is
    an error (InputError naming ``source`` and the line), and so is nesting deeper than Python's
    parser goes (``what`` names the document: "a pose file", "a result")."""
    try:
        return json.loads(
            text, object_pairs_hook=_unique_keys(source), parse_int=_bounded_int(source)
        )
    except json.JSONDecodeError as exc:
        raise InputError(
            f"{source} line {exc.lineno}: not valid JSON: {exc.msg} (column {exc.colno})"
        ) from None
    except RecursionError:
        raise InputError(f"{source}: not {what}: nested too deeply") from None


def _read_json(text: str, source: str) -> tuple[_Table, _Layout]:
    """A pose file in strict JSON (:func:`strict_json`)."""
    return _table_from_document(strict_json(text, source, "a pose file"), source)


def _unique_keys(source: str) -> Callable[[list[tuple[str, Any]]], dict[str, Any]]:
    def build(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, value in pairs:
            if key in out:
                raise InputError(f"{source}: key {key!r} appears twice in one object")
            out[key] = value
        return out

    return build


def _bounded_int(source: str) -> Callable[[str], int]:
    def parse(text: str) -> int:
        if len(text.lstrip("-")) > MAX_INTEGER_DIGITS:
            raise InputError(
                f"{source}: an integer of {len(text.lstrip('-'))} digits is no coordinate "
                f"(at most {MAX_INTEGER_DIGITS})"
            )
        return int(text)

    return parse


def _read_yaml(text: str, source: str) -> tuple[_Table, _Layout]:
    """YAML by the safe loader, with duplicate keys an error."""
    return _table_from_document(strict_yaml(text, source, "a pose file"), source)


def strict_yaml(text: str, source: str, what: str) -> Any:
    """YAML by the safe loader, a key given twice an error; InputError naming ``source`` and the
    line, and for nesting deeper than Python goes (``what`` names the document)."""
    yaml = require_yaml(f"reading {source}")
    try:
        return yaml.load(text, Loader=_strict_yaml_loader(yaml, source))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise InputError(f"{source}{where}: not valid YAML: {problem}") from None
    except RecursionError:
        raise InputError(f"{source}: not {what}: nested too deeply") from None


def _strict_yaml_loader(yaml: Any, source: str) -> Any:
    """The safe loader (libyaml's when PyYAML has it) refusing a key given twice in a mapping."""
    base = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

    class StrictLoader(base):  # type: ignore[misc, valid-type]
        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            seen = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=deep)
                if key in seen:
                    line = key_node.start_mark.line + 1
                    raise InputError(f"{source} line {line}: key {key!r} appears twice")
                seen.add(key)
            return super().construct_mapping(node, deep=deep)

    return StrictLoader


_DOCUMENT_FORMS = {
    "matrix": (("matrix", (4, 4)),),
    "quaternion_wxyz": (("translation", (3,)), ("quaternion_wxyz", (4,))),
    "quaternion_xyzw": (("translation", (3,)), ("quaternion_xyzw", (4,))),
}


def _table_from_document(document: Any, source: str) -> tuple[_Table, _Layout]:
    """A list of poses, or ``{"poses": [...]}``; each pose ``{"matrix": 4x4}`` or
    ``{"translation": [x, y, z], "quaternion_wxyz" | "quaternion_xyzw": [...]}``, with an
    optional ``"stamp"``. All poses must use the same form."""
    poses = document.get("poses") if isinstance(document, dict) else document
    if not isinstance(poses, list):
        raise InputError(
            f"{source}: expected a list of poses or an object with a 'poses' list, "
            f"found {type(document).__name__}"
        )
    if not poses:
        raise InputError(f"{source}: no poses")
    form = _document_form(poses[0], f"{source} poses[0]")
    has_stamp = "stamp" in poses[0]
    rows = [_document_row(p, form, has_stamp, f"{source} poses[{i}]") for i, p in enumerate(poses)]
    labels = ["'stamp'"] if has_stamp else []
    for key, shape in _DOCUMENT_FORMS[form]:
        labels += [f"{key!r}" + "".join(f"[{k}]" for k in i) for i in np.ndindex(*shape)]
    table = _Table(np.array(rows, dtype=np.float64), labels, None)
    if form == "matrix":
        return table, _Layout("matrix", has_stamp)
    return table, _Layout("quaternion", has_stamp, form.removeprefix("quaternion_"))


def _document_form(pose: Any, where: str) -> str:
    if not isinstance(pose, dict):
        raise InputError(f"{where}: expected an object, found {type(pose).__name__}")
    forms = [f for f, fields in _DOCUMENT_FORMS.items() if all(k in pose for k, _ in fields)]
    if len(forms) != 1:
        found = ", ".join(map(repr, pose)) or "none"
        raise InputError(
            f"{where}: expected 'matrix', or 'translation' with one of 'quaternion_wxyz' and "
            f"'quaternion_xyzw' (found keys: {found})"
        )
    return forms[0]


def _document_row(pose: Any, form: str, has_stamp: bool, where: str) -> list[float]:
    own = _document_form(pose, where)
    if own != form:
        raise InputError(
            f"{where}: gives its rotation as {own!r} but poses[0] as {form!r}; "
            "use one form for all poses"
        )
    if ("stamp" in pose) != has_stamp:
        raise InputError(f"{where}: stamped or not unlike poses[0]; stamp all poses or none")
    row = [_document_number(pose["stamp"], where)] if has_stamp else []
    for key, shape in _DOCUMENT_FORMS[form]:
        row += _document_array(pose[key], shape, f"{where}: {key!r}")
    return row


def _document_number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{where}: 'stamp' is not a number: {value!r}")
    return float(value)


def _document_array(value: Any, shape: tuple[int, ...], what: str) -> list[float]:
    """The numbers of a nested list of ``shape``; a boolean or a string is not a number."""
    try:
        array = np.array(value, dtype=object)
    except (TypeError, ValueError):
        array = None
    if array is None or array.shape != shape:
        size = " x ".join(map(str, shape))
        raise InputError(f"{what} must be {size} numbers, got {value!r}")
    for index in np.ndindex(*shape):
        item = array[index]
        if isinstance(item, bool) or not isinstance(item, (int, float)):
            where = "".join(f"[{k}]" for k in index)
            raise InputError(f"{what}{where} is not a number: {item!r}")
    return [float(v) for v in array.ravel()]


_READERS: dict[str, Callable[[str, str], tuple[_Table, _Layout]]] = {
    "csv": _read_csv,
    "tum": _read_tum,
    "mat4": _read_mat4,
    "json": _read_json,
    "yaml": _read_yaml,
}


# assembly -----------------------------------------------------------------------------------


#: The pose numbers a missing row is read as before it becomes NaN: the identity in each form
#: (a quaternion of unit norm in any order).
_PLACEHOLDER = {
    "matrix": np.eye(4).ravel(),
    "rotvec": np.zeros(6),
    "quaternion": np.array([0.0, 0.0, 0.0, 0.5, 0.5, 0.5, 0.5]),
}


def _assemble(
    table: _Table, layout: _Layout, source: str, units: str, scale: float, missing: bool = False
) -> PoseSet:
    """Check the numbers of a table and build the poses (metres, wxyz, unit rotations); with
    ``missing``, rows of all-NaN pose numbers become poses of NaN."""
    values, lines = table.values, table.lines
    if len(values) == 0:
        raise InputError(f"{source}: no poses")
    absent: NDArray[np.bool_] = np.zeros(len(values), dtype=bool)
    if missing:
        absent = np.asarray(np.isnan(values[:, int(layout.has_stamp) :]).all(axis=1))
        if absent.all():
            raise InputError(f"{source}: every pose is missing (nan)")
        values = values.copy()
        values[absent, int(layout.has_stamp) :] = _PLACEHOLDER[layout.rotation]
        table = table._replace(values=values)
    _check_finite(table, source)
    stamps = values[:, 0].copy() if layout.has_stamp else None
    if stamps is not None:
        _check_unique_stamps(stamps, lines, source)
    body = values[:, int(layout.has_stamp) :]
    warnings: list[str] = []
    raw = None
    if layout.rotation == "matrix":
        matrices = body.reshape(-1, 4, 4)
        _check_last_rows(matrices, lines, source)
        R = _nearest_rotations(matrices[:, :3, :3], lines, source, warnings)
        t = matrices[:, :3, 3]
    elif layout.rotation == "rotvec":
        R, t = matrix_from_rotvec(body[:, 3:6]), body[:, :3]
    else:
        raw = body[:, 3:7].copy()
        order = layout.quaternion_order or "wxyz"
        R = matrix_from_quat(_unit_quaternions(_wxyz_from(raw, order), lines, source, warnings))
        t = body[:, :3]
    poses = transform_from(R, t * scale)
    poses[absent] = np.nan
    if raw is not None:
        raw[absent] = np.nan
    return PoseSet(
        poses=poses,
        stamps=stamps,
        source=source,
        lines=None if lines is None else lines.copy(),
        rotation=layout.rotation,
        quaternion_order=layout.quaternion_order if raw is not None else None,
        raw_quaternions=raw,
        units=units,
        warnings=warnings,
    )


def _check_finite(table: _Table, source: str) -> None:
    bad = ~np.isfinite(table.values)
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        raise InputError(
            f"{source} {_where(table.lines, i)}: {table.labels[j]} is not finite: "
            f"{float(table.values[i, j])!r}"
        )


def _duplicate_stamp(stamps: Array) -> tuple[int, int] | None:
    """Indices (first, second) of the earliest-found pair of equal stamps, or None."""
    order = np.argsort(stamps, kind="stable")
    equal = np.flatnonzero(stamps[order][1:] == stamps[order][:-1])
    if equal.size == 0:
        return None
    a, b = sorted((int(order[equal[0]]), int(order[equal[0] + 1])))
    return a, b


def _check_unique_stamps(stamps: Array, lines: IntArray | None, source: str) -> None:
    pair = _duplicate_stamp(stamps)
    if pair is not None:
        a, b = pair
        raise InputError(
            f"{source}: stamp {float(stamps[a])!r} appears twice "
            f"({_where(lines, a)} and {_where(lines, b)})"
        )


def _check_last_rows(matrices: Array, lines: IntArray | None, source: str) -> None:
    error = np.abs(matrices[:, 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=-1)
    if (error > LAST_ROW_ATOL).any():
        i = int(np.argmax(error > LAST_ROW_ATOL))
        row = " ".join(f"{v:g}" for v in matrices[i, 3])
        raise InputError(f"{source} {_where(lines, i)}: last row is [{row}], expected [0 0 0 1]")


def _unit_quaternions(q: Array, lines: IntArray | None, source: str, warnings: list[str]) -> Array:
    """``q / |q|``; an error beyond :data:`REPAIR_ATOL`, a warning beyond rounding."""
    norm = np.linalg.norm(q, axis=-1)
    defect = np.abs(norm - 1.0)
    if (defect > REPAIR_ATOL).any():
        i = int(np.argmax(defect > REPAIR_ATOL))
        raise InputError(
            f"{source} {_where(lines, i)}: quaternion has norm {norm[i]:.6g}, not 1 "
            f"(tolerance {REPAIR_ATOL:g})"
        )
    repaired = np.flatnonzero(defect > ROTATION_ATOL)
    if repaired.size:
        warnings.append(
            f"{source} {_where_many(lines, repaired)}: quaternion norm off 1 by up to "
            f"{defect.max():.1e}; normalised"
        )
    return q / norm[:, None]


def _nearest_rotations(R: Array, lines: IntArray | None, source: str, warnings: list[str]) -> Array:
    """The nearest rotations ``U V^T`` (SVD ``R = U S V^T``); an error for a reflection or beyond
    :data:`REPAIR_ATOL`, a warning beyond rounding."""
    defect = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))
    if (defect > REPAIR_ATOL).any():
        i = int(np.argmax(defect > REPAIR_ATOL))
        raise InputError(
            f"{source} {_where(lines, i)}: rotation part is not orthonormal "
            f"(max |R^T R - I| = {defect[i]:.1e}, tolerance {REPAIR_ATOL:g})"
        )
    det = np.linalg.det(R)
    if (det < 0).any():
        i = int(np.argmax(det < 0))
        raise InputError(
            f"{source} {_where(lines, i)}: rotation part has determinant {det[i]:.3f}: a "
            "reflection, not a rotation (a left-handed frame?)"
        )
    repaired = np.flatnonzero(defect > ROTATION_ATOL)
    if repaired.size:
        warnings.append(
            f"{source} {_where_many(lines, repaired)}: rotation off orthonormal by up to "
            f"{defect.max():.1e} (max |R^T R - I|); replaced by the nearest rotation"
        )
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt


# --------------------------------------------------------------------------------------------
# Writing


def pose_format(path: str | os.PathLike[str], format: str | None = None) -> str:
    """The format a pose file of this name is written in: ``format``, else its extension's; an
    :class:`InputError` if neither says one (check output names before any work is done)."""
    source = os.fspath(path)
    fmt = format or _format_from_name(source) or _WRITTEN_AS.get(Path(source).suffix.lower())
    if fmt is None:
        raise InputError(
            f"cannot tell a pose format from the name {source!r}: name a format "
            f"({', '.join(FORMATS)}) or use its extension"
        )
    return fmt


def write_poses(
    path: str | os.PathLike[str],
    poses: npt.ArrayLike,
    *,
    stamps: npt.ArrayLike | None = None,
    format: str | None = None,
    units: str = "m",
    quaternion_order: str | None = None,
    rotation: str | None = None,
) -> None:
    """Write poses to ``path`` atomically, in the format its extension names (or ``format``).

    Parameters are those of :func:`format_poses`. A ``.txt`` name is written as ``mat4`` (its
    :data:`DEFAULT_SUFFIX`); give ``format`` for another (a TUM ``.txt``).
    """
    fmt = pose_format(path, format)
    text = format_poses(
        poses,
        fmt,
        stamps=stamps,
        units=units,
        quaternion_order=quaternion_order,
        rotation=rotation,
    )
    atomic_write(path, text)


def format_poses(
    poses: npt.ArrayLike,
    format: str,
    *,
    stamps: npt.ArrayLike | None = None,
    units: str = "m",
    quaternion_order: str | None = None,
    rotation: str | None = None,
) -> str:
    """The text of a pose file; every number at full precision (``repr``), so
    :func:`read_poses` gives back the same poses to 1e-12 and the same stamps exactly.

    Parameters
    ----------
    poses:
        (n, 4, 4) rigid transforms in metres.
    format:
        One of :data:`FORMATS`.
    stamps:
        (n,) seconds. Required by tum; mat4 has no place for them.
    units:
        Translation units written, ``"m"`` or ``"mm"``.
    quaternion_order:
        ``"wxyz"`` (default) or ``"xyzw"``: the column order of csv, or the key of json/yaml
        (``quaternion_wxyz``/``quaternion_xyzw``). tum is ``xyzw`` by definition.
    rotation:
        ``"quaternion"`` (default for csv, json, yaml), ``"rotvec"`` (csv: ``rx, ry, rz``) or
        ``"matrix"`` (json, yaml; the only form of mat4).

    Raises
    ------
    InputError
        For poses that are not rigid transforms, stamps of the wrong length, not finite or not
        unique, and options the format cannot honour.
    """
    T = check_transforms(poses, "poses")
    scale = _unit_scale(units)
    if format not in _WRITERS:
        raise InputError(f"unknown pose format {format!r}; known: {', '.join(FORMATS)}")
    writer, rotations = _WRITERS[format]
    rotation = rotation or rotations[0]
    if rotation not in rotations:
        raise InputError(f"{format} cannot store rotations as {rotation!r}, only {rotations}")
    fixed = _FIXED_ORDER.get(format)
    if quaternion_order is not None:
        _check_order(quaternion_order)
        if rotation != "quaternion":
            raise InputError(
                f"quaternion_order does not apply: {format} writes {_PLURAL[rotation]}"
            )
        if fixed not in (None, quaternion_order):
            raise InputError(f"{format} stores quaternions as {fixed} by definition")
    order = quaternion_order or fixed or "wxyz"
    t = T[:, :3, 3] / scale
    return writer(T[:, :3, :3], t, _check_stamps(stamps, len(T), format), rotation, order)


def _check_stamps(stamps: npt.ArrayLike | None, n: int, format: str) -> Array | None:
    if stamps is None:
        if format == "tum":
            raise InputError(
                "the tum format needs stamps (its first column) and these poses have none: "
                "write csv, mat4, json or yaml, or give stamps (handeye convert --add-stamps)"
            )
        return None
    if format == "mat4":
        raise InputError(
            "mat4 has no place for stamps; write csv, tum, json or yaml, or leave them out "
            "(handeye convert --drop-stamps)"
        )
    s = np.asarray(stamps, dtype=np.float64)
    if s.shape != (n,):
        raise InputError(f"stamps must have shape ({n},) like the poses; got {s.shape}")
    if not np.isfinite(s).all():
        i = int(np.argmax(~np.isfinite(s)))
        raise InputError(f"stamps[{i}] is not finite: {float(s[i])!r}")
    pair = _duplicate_stamp(s)
    if pair is not None:
        raise InputError(
            f"stamps[{pair[0]}] and stamps[{pair[1]}] are equal ({float(s[pair[0]])!r})"
        )
    return s


def _rows(table: Array, delimiter: str) -> str:
    return "".join(delimiter.join(map(repr, row)) + "\n" for row in table.tolist())


def _with_stamps(stamps: Array | None, table: Array) -> Array:
    return table if stamps is None else np.column_stack([stamps, table])


def _quaternions(R: Array, order: str) -> Array:
    return quat_from_matrix(R)[:, ["wxyz".index(c) for c in order]]


def _write_csv(R: Array, t: Array, stamps: Array | None, rotation: str, order: str) -> str:
    if rotation == "rotvec":
        names, angles = list(_ROTVEC), rotvec_from_matrix(R)
    else:
        names, angles = [f"q{c}" for c in order], _quaternions(R, order)
    header = ["stamp"] * (stamps is not None) + [*_TRANSLATION, *names]
    return ",".join(header) + "\n" + _rows(_with_stamps(stamps, np.hstack([t, angles])), ",")


def _write_tum(R: Array, t: Array, stamps: Array | None, rotation: str, order: str) -> str:
    table = _with_stamps(stamps, np.hstack([t, _quaternions(R, "xyzw")]))
    return "# timestamp tx ty tz qx qy qz qw\n" + _rows(table, " ")


def _write_mat4(R: Array, t: Array, stamps: Array | None, rotation: str, order: str) -> str:
    return _rows(transform_from(R, t).reshape(-1, 16), " ")


def _pose_documents(
    R: Array, t: Array, stamps: Array | None, rotation: str, order: str
) -> list[dict[str, Any]]:
    columns: dict[str, list[Any]] = {}
    if stamps is not None:
        columns["stamp"] = stamps.tolist()
    if rotation == "matrix":
        columns["matrix"] = transform_from(R, t).tolist()
    else:
        columns["translation"] = t.tolist()
        columns[f"quaternion_{order}"] = _quaternions(R, order).tolist()
    return [
        dict(zip(columns, values, strict=True)) for values in zip(*columns.values(), strict=True)
    ]


def _write_json(R: Array, t: Array, stamps: Array | None, rotation: str, order: str) -> str:
    documents = _pose_documents(R, t, stamps, rotation, order)
    return "[\n" + ",\n".join("  " + json.dumps(d) for d in documents) + "\n]\n"


def _write_yaml(R: Array, t: Array, stamps: Array | None, rotation: str, order: str) -> str:
    yaml = require_yaml("writing yaml")
    documents = _pose_documents(R, t, stamps, rotation, order)
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)  # libyaml when built with it: 4x faster
    text: str = yaml.dump(
        documents, Dumper=dumper, sort_keys=False, default_flow_style=None, width=1000
    )
    return text


_Writer = Callable[[Array, Array, Array | None, str, str], str]
#: format: (writer, the rotation forms it stores, default first)
_WRITERS: dict[str, tuple[_Writer, tuple[str, ...]]] = {
    "csv": (_write_csv, ("quaternion", "rotvec")),
    "tum": (_write_tum, ("quaternion",)),
    "mat4": (_write_mat4, ("matrix",)),
    "json": (_write_json, ("quaternion", "matrix")),
    "yaml": (_write_yaml, ("quaternion", "matrix")),
}
_FIXED_ORDER = {"tum": "xyzw"}
