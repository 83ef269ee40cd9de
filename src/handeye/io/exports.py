"""A calibration for other tools: JSON/YAML results, ROS 2 static transforms, URDF, easy_handeye.

Pure functions that return text; write it with :func:`~handeye.io.files.atomic_write` (or
:func:`write_result`). A result is a dict shaped like the JSON result (docs/formats.md)
(``{"setup": ..., "X": {"parent", "child", "matrix", ...}, "Y": {...}, ...}``). Every number is
written at full precision (``repr``), so reading it back gives the same float.

ROS conventions used here: a tf transform from ``parent`` (``frame_id``) to ``child`` is our
``T_parent_child`` (it maps child coordinates into the parent frame), with quaternions ``xyzw``;
URDF ``rpy`` are fixed-axis roll, pitch, yaw, ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
"""

from __future__ import annotations

import json
import os
import re
import shlex
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.frames import check_frame_name
from handeye.geometry import matrix_from_rotvec, quat_from_matrix
from handeye.io.files import atomic_write
from handeye.io.formats import require_yaml
from handeye.validation import check_transforms

__all__ = [
    "GIMBAL_LOCK_ATOL",
    "easy_handeye_yaml",
    "ros2_launch_snippet",
    "ros2_static_transform_command",
    "rpy_from_matrix",
    "to_json",
    "to_yaml",
    "urdf_joint",
    "write_result",
]

Array = NDArray[np.float64]

#: ``|cos(pitch)|`` below which roll and yaw are taken as one rotation about a single axis
#: (gimbal lock): the roll is set to 0 and the yaw carries both. Doing so moves R by at most
#: ``pi |cos(pitch)|``, so the bound is at rounding level; above it the roll is kept.
GIMBAL_LOCK_ATOL = 1e-15

_RESULT_ORDER = (
    "handeye_version",
    "setup",
    "method",
    "X",
    "Y",
    "residuals",
    "inliers",
    "diagnostics",
    "warnings",
    "intrinsics",
    "reprojection_px",
    "images",
)
_TRANSFORM_ORDER = (
    "parent",
    "child",
    "matrix",
    "translation_m",
    "quaternion_wxyz",
    "std_rotation_deg",
    "std_translation_mm",
)
#: The frames of X and Y in each setup (docs/conventions.md), used when a result does not name them.
_DEFAULT_FRAMES = {
    "eye-in-hand": {"X": ("gripper", "camera"), "Y": ("base", "target")},
    "eye-to-hand": {"X": ("gripper", "target"), "Y": ("base", "camera")},
}


# results as JSON / YAML ---------------------------------------------------------------------


def to_json(result: dict[str, Any]) -> str:
    """The result as JSON: keys in the order of the contract (then any others, as given),
    indent 2, and lists of numbers (such as each matrix row) on one line.

    Raises
    ------
    InputError
        For a value JSON cannot hold (NaN or infinity: use None for "unknown"), naming its key.
    """
    return _json_text(_contract(result)) + "\n"


def to_yaml(result: dict[str, Any]) -> str:
    """The result as YAML, with the keys and values of :func:`to_json` (needs PyYAML)."""
    yaml = require_yaml("writing a result as yaml")
    text: str = yaml.safe_dump(
        _contract(result), sort_keys=False, default_flow_style=None, width=1000
    )
    return text


def result_text(path: str | os.PathLike[str], result: dict[str, Any]) -> str:
    """The result as the text its file name asks for: JSON (``.json``) or YAML (``.yaml``,
    ``.yml``)."""
    suffix = Path(path).suffix.lower()
    if suffix not in (".json", ".yaml", ".yml"):
        raise InputError(
            f"cannot tell the result format from {os.fspath(path)!r}: use .json or .yaml"
        )
    return to_json(result) if suffix == ".json" else to_yaml(result)


def write_result(path: str | os.PathLike[str], result: dict[str, Any]) -> None:
    """Write the result atomically as JSON (``.json``) or YAML (``.yaml``, ``.yml``)."""
    atomic_write(path, result_text(path, result))


def _contract(result: dict[str, Any]) -> dict[str, Any]:
    """Plain Python values (no numpy), keys in the contract's order."""
    if not isinstance(result, dict):
        raise InputError(
            f"a result must be a dict (the JSON contract); got {type(result).__name__}"
        )
    plain: dict[str, Any] = _plain(result, "result")
    ordered = _in_order(plain, _RESULT_ORDER)
    for key in ("X", "Y"):
        if isinstance(ordered.get(key), dict):
            ordered[key] = _in_order(ordered[key], _TRANSFORM_ORDER)
    return ordered


def _in_order(d: dict[str, Any], order: tuple[str, ...]) -> dict[str, Any]:
    return {k: d[k] for k in order if k in d} | {k: v for k, v in d.items() if k not in order}


def _plain(value: Any, where: str) -> Any:
    if isinstance(value, np.ndarray | np.generic):
        return _plain(value.tolist(), where)
    if isinstance(value, dict):
        return {str(k): _plain(v, f"{where}[{k!r}]") for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, float) and not np.isfinite(value):
        raise InputError(f"{where} is {value}: JSON has no NaN or infinity (None means unknown)")
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise InputError(f"{where}: a {type(value).__name__} cannot be written as JSON")


def _json_text(value: Any, depth: int = 0) -> str:
    """JSON with indent 2, except that a list holding no list or dict stays on one line."""
    pad, close = "  " * (depth + 1), "  " * depth
    if isinstance(value, dict) and value:
        items = [f"{pad}{json.dumps(k)}: {_json_text(v, depth + 1)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + close + "}"
    if isinstance(value, list) and any(isinstance(v, dict | list) for v in value):
        items = [pad + _json_text(v, depth + 1) for v in value]
        return "[\n" + ",\n".join(items) + "\n" + close + "]"
    return json.dumps(value)


# ROS 2 and URDF -----------------------------------------------------------------------------


def _rigid(T: npt.ArrayLike) -> tuple[Array, Array]:
    """Translation (3,) and rotation (3, 3) of one checked 4x4 rigid transform."""
    arr = np.asarray(T, dtype=np.float64)
    if arr.shape != (4, 4):
        raise InputError(f"T must be one 4x4 transform; got shape {arr.shape}")
    arr = check_transforms(arr[None], "T")[0]
    return arr[:3, 3], arr[:3, :3]


def _numbers(values: Array) -> list[str]:
    return [repr(v) for v in np.asarray(values, dtype=np.float64).tolist()]


def _checked_frames(parent: object, child: object) -> tuple[str, str]:
    """The two frame names of an export, checked (:func:`handeye.frames.check_frame_name`)."""
    return check_frame_name(parent, "parent frame"), check_frame_name(child, "child frame")


def _static_transform_arguments(T: npt.ArrayLike, parent: str, child: str) -> list[str]:
    parent, child = _checked_frames(parent, child)
    t, R = _rigid(T)
    w, x, y, z = quat_from_matrix(R)
    names = ("--x", "--y", "--z", "--qx", "--qy", "--qz", "--qw")
    arguments = [
        a for pair in zip(names, _numbers(np.r_[t, x, y, z, w]), strict=True) for a in pair
    ]
    return [*arguments, "--frame-id", parent, "--child-frame-id", child]


def ros2_static_transform_command(T: npt.ArrayLike, parent: str, child: str) -> str:
    """A shell command publishing ``T = T_parent_child`` on ``/tf_static`` (ROS 2, named
    arguments, quaternion ``xyzw``).

    >>> import numpy as np
    >>> command = ros2_static_transform_command(np.eye(4), "tool0", "camera")
    >>> command.endswith("--qw 1.0 --frame-id tool0 --child-frame-id camera")
    True
    """
    arguments = _static_transform_arguments(T, parent, child)
    return "ros2 run tf2_ros static_transform_publisher " + shlex.join(arguments)


def ros2_static_transform_script(T: npt.ArrayLike, parent: str, child: str) -> str:
    """A POSIX shell script running :func:`ros2_static_transform_command` (``#!/bin/sh``;
    write it executable, as ``--export ros2-command=FILE`` does).

    >>> import numpy as np
    >>> print(ros2_static_transform_script(np.eye(4), "tool0", "camera").splitlines()[0])
    #!/bin/sh
    """
    return (
        "#!/bin/sh\n"
        "# Publish a hand-eye calibration on /tf_static (ROS 2; written by handeye).\n"
        f"exec {ros2_static_transform_command(T, parent, child)}\n"
    )


def ros2_launch_snippet(T: npt.ArrayLike, parent: str, child: str) -> str:
    """A ROS 2 Python launch file publishing ``T = T_parent_child`` with a
    ``static_transform_publisher`` node (the arguments of
    :func:`ros2_static_transform_command`)."""
    arguments = _static_transform_arguments(T, parent, child)
    pairs = [", ".join(repr(a) for a in arguments[k : k + 2]) for k in range(0, len(arguments), 2)]
    listed = "".join(f"                {pair},\n" for pair in pairs)
    node = "static_tf_" + re.sub(r"[^A-Za-z0-9]+", "_", f"{parent}_to_{child}").strip("_")
    # the frame names appear only as string literals made by repr(), never in a comment or the
    # docstring, so that no name can end a literal and become code
    return (
        '"""Publish a hand-eye calibration as a static transform (written by handeye)."""\n\n'
        "from launch import LaunchDescription\n"
        "from launch_ros.actions import Node\n\n"
        f"PARENT_FRAME = {parent!r}\n"
        f"CHILD_FRAME = {child!r}\n\n\n"
        "def generate_launch_description():\n"
        "    return LaunchDescription([\n"
        "        Node(\n"
        '            package="tf2_ros",\n'
        '            executable="static_transform_publisher",\n'
        f"            name={node!r},\n"
        "            arguments=[\n"
        f"{listed}"
        "            ],\n"
        "        ),\n"
        "    ])\n"
    )


def rpy_from_matrix(R: npt.ArrayLike) -> Array:
    """URDF roll, pitch, yaw (..., 3) of rotations (..., 3, 3): ``R = Rz(yaw) Ry(pitch) Rx(roll)``
    (fixed axes x, y, z; scipy's ``as_euler("xyz")``), pitch in ``[-pi/2, pi/2]``.

    Roll comes from the last row, ``atan2(R21, R22)``, and the yaw from what remains,
    ``Rz(yaw) = R Rx(roll)^T Ry(pitch)^T``, so the angles rebuild R to rounding even near
    gimbal lock (``|cos(pitch)| < GIMBAL_LOCK_ATOL``), where the roll is set to 0.
    """
    R = np.asarray(R, dtype=np.float64)
    pitch = np.arctan2(-R[..., 2, 0], np.hypot(R[..., 0, 0], R[..., 1, 0]))
    locked = np.hypot(R[..., 2, 1], R[..., 2, 2]) < GIMBAL_LOCK_ATOL
    roll = np.where(locked, 0.0, np.arctan2(R[..., 2, 1], R[..., 2, 2]))
    zero = np.zeros_like(roll)
    Rx_T = matrix_from_rotvec(np.stack([-roll, zero, zero], axis=-1))
    Ry_T = matrix_from_rotvec(np.stack([zero, -pitch, zero], axis=-1))
    Rz = R @ Rx_T @ Ry_T
    yaw = np.arctan2(Rz[..., 1, 0], Rz[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def urdf_joint(T: npt.ArrayLike, parent: str, child: str, name: str | None = None) -> str:
    """A fixed URDF joint placing link ``child`` at ``T = T_parent_child``; the name defaults to
    ``"<parent>_to_<child>"``."""
    parent, child = _checked_frames(parent, child)
    t, R = _rigid(T)
    name = check_frame_name(name or f"{parent}_to_{child}", "joint name")
    xyz, rpy = " ".join(_numbers(t)), " ".join(_numbers(rpy_from_matrix(R)))
    return (
        f'<joint name={quoteattr(name)} type="fixed">\n'
        f"  <parent link={quoteattr(parent)}/>\n"
        f"  <child link={quoteattr(child)}/>\n"
        f'  <origin xyz="{xyz}" rpy="{rpy}"/>\n'
        "</joint>\n"
    )


# easy_handeye -------------------------------------------------------------------------------


def easy_handeye_yaml(result: dict[str, Any], *, namespace: str | None = None) -> str:
    """The calibration as the YAML file easy_handeye saves and ``publish.launch`` loads.

    easy_handeye (IFL-CAMP/easy_handeye, ``easy_handeye/src/easy_handeye/handeye_calibration.py``,
    ``HandeyeCalibration.to_dict``/``to_yaml``; the same layout in easy_handeye2's
    ``handeye_calibration.py``) writes ``yaml.dump(..., default_flow_style=False)`` of
    ``{"parameters": vars(HandeyeCalibrationParameters), "transformation": {x, y, z, qx, qy, qz,
    qw}}``; its ``from_dict`` rebuilds the parameters with ``HandeyeCalibrationParameters(**d)``,
    so exactly these nine keys are written. The transformation goes from ``robot_effector_frame``
    (eye on hand) or ``robot_base_frame`` (eye on base) to ``tracking_base_frame``: our X
    (``T_gripper_cam``) for eye-in-hand, our Y (``T_base_cam``) for eye-to-hand. Frame names are
    the results' ``parent``/``child``; ``move_group`` and ``move_group_namespace`` get
    easy_handeye's defaults, and ``freehand_robot_movement`` is false.

    Parameters
    ----------
    result:
        A result dict (JSON contract) with ``setup`` and the ``matrix`` of X (eye-in-hand) or
        Y (eye-to-hand).
    namespace:
        easy_handeye's calibration namespace (it names the file); default
        ``/handeye_eye_on_hand/`` or ``/handeye_eye_on_base/``.
    """
    yaml = require_yaml("writing an easy_handeye file")
    setup = result.get("setup")
    if setup not in _DEFAULT_FRAMES:
        raise InputError(f"result['setup'] must be 'eye-in-hand' or 'eye-to-hand', got {setup!r}")
    eye_on_hand = setup == "eye-in-hand"
    published = "X" if eye_on_hand else "Y"
    t, R = _rigid(_matrix_of(result, published))
    w, qx, qy, qz = quat_from_matrix(R).tolist()
    (effector, x_child), (base, y_child) = (_checked_frames(*_frames_of(result, k)) for k in "XY")
    tracking_base, marker = (x_child, y_child) if eye_on_hand else (y_child, x_child)
    suffix = "eye_on_hand" if eye_on_hand else "eye_on_base"
    document = {
        "parameters": {
            "eye_on_hand": eye_on_hand,
            "freehand_robot_movement": False,
            "move_group": "manipulator",
            "move_group_namespace": "/",
            "namespace": namespace or f"/handeye_{suffix}/",
            "robot_base_frame": base,
            "robot_effector_frame": effector,
            "tracking_base_frame": tracking_base,
            "tracking_marker_frame": marker,
        },
        "transformation": dict(zip(("x", "y", "z"), t.tolist(), strict=True))
        | {"qx": qx, "qy": qy, "qz": qz, "qw": w},
    }
    text: str = yaml.safe_dump(document, default_flow_style=False)
    return text


def _matrix_of(result: dict[str, Any], key: str) -> Any:
    transform = result.get(key)
    if not isinstance(transform, dict) or "matrix" not in transform:
        raise InputError(f"result[{key!r}]['matrix'] is missing")
    return transform["matrix"]


def _frames_of(result: dict[str, Any], key: str) -> tuple[str, str]:
    """``(parent, child)`` of result[key], defaulting to the setup's frame names."""
    parent, child = _DEFAULT_FRAMES[result["setup"]][key]
    transform = result.get(key) or {}
    return transform.get("parent", parent), transform.get("child", child)
