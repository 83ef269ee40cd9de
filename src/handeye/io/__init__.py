"""Layer 7, file input and output: pose files, pairing robot and camera poses, and exports.

numpy and the standard library only; PyYAML is needed for yaml files alone. Nothing here is
imported by ``import handeye``: use ``from handeye import io`` (or ``handeye.io.read_poses``).

- :mod:`handeye.io.formats`: :class:`PoseSet`, :func:`read_poses`, :func:`write_poses` for the
  ``csv``, ``tum``, ``mat4``, ``json`` and ``yaml`` formats.
- :mod:`handeye.io.matching`: :func:`match_poses` pairs robot and camera poses by order or stamp.
- :mod:`handeye.io.exports`: a calibration as JSON/YAML, a ROS 2 static transform, a URDF joint,
  an easy_handeye file.
- :mod:`handeye.io.files`: :func:`atomic_write`, never a half-written file, and
  :func:`write_files`, a set of files written as one transaction.
- :mod:`handeye.io.joints`: :class:`JointReadings`, :func:`read_joints`, :func:`write_joints`:
  a robot's joint readings per pose (csv, json, yaml), and their pairing with robot poses.
- :mod:`handeye.io.bags`: :func:`read_bag_poses` and :func:`read_bag_joints` from ROS 1 and ROS 2
  bags (needs ``rosbags``; imported on first use).
"""

from handeye.io.exports import (
    easy_handeye_yaml,
    result_text,
    ros2_launch_snippet,
    ros2_static_transform_command,
    ros2_static_transform_script,
    rpy_from_matrix,
    to_json,
    to_yaml,
    urdf_joint,
    write_result,
)
from handeye.io.files import atomic_write, write_files
from handeye.io.formats import (
    DEFAULT_SUFFIX,
    FORMATS,
    SUFFIXES,
    MissingDependencyError,
    PoseSet,
    format_poses,
    pose_format,
    read_poses,
    write_poses,
)
from handeye.io.joints import (
    JointReadings,
    format_joints,
    joints_for_poses,
    nearest_readings,
    read_joints,
    write_joints,
)
from handeye.io.matching import Matched, match_poses

__all__ = [
    "DEFAULT_SUFFIX",
    "FORMATS",
    "SUFFIXES",
    "BagPoses",
    "JointReadings",
    "Matched",
    "MissingDependencyError",
    "PoseSet",
    "atomic_write",
    "easy_handeye_yaml",
    "format_joints",
    "format_poses",
    "joints_for_poses",
    "match_poses",
    "nearest_readings",
    "parse_frame_pair",
    "pose_format",
    "read_bag_joints",
    "read_bag_poses",
    "read_joints",
    "read_poses",
    "result_text",
    "ros2_launch_snippet",
    "ros2_static_transform_command",
    "ros2_static_transform_script",
    "rpy_from_matrix",
    "to_json",
    "to_yaml",
    "urdf_joint",
    "write_files",
    "write_joints",
    "write_poses",
    "write_result",
]


_BAGS = ("BagPoses", "parse_frame_pair", "read_bag_joints", "read_bag_poses")


def __getattr__(name: str) -> object:
    """The bag readers, imported on first use (``rosbags`` is an optional dependency)."""
    if name in _BAGS:
        from handeye.io import bags

        return getattr(bags, name)
    raise AttributeError(f"module 'handeye.io' has no attribute {name!r}")
