r"""Robot and camera poses from ROS 1 and ROS 2 bags, through ``rosbags`` (no ROS install).

Reads ROS 1 ``.bag`` files and ROS 2 bags (a directory with ``metadata.yaml``, sqlite3 or mcap
storage, or a single ``.db3``/``.mcap`` file) with :class:`rosbags.highlevel.AnyReader`.

**tf.** Every topic of type ``tf2_msgs/msg/TFMessage`` (ROS 1 also ``tf/tfMessage``) feeds one
tf forest; topics whose name ends in ``tf_static`` hold static transforms, constant in time (the
last one published wins). A ``TransformStamped`` with ``header.frame_id = a`` and
``child_frame_id = b`` is the pose of b in a, ``T_a_b`` (``p_a = T_a_b @ p_b``). Frame ids are
compared without a leading ``/`` (ROS 1 style), as tf2 does. The pose of frame ``g`` in frame
``b`` at time t goes up from b to the common ancestor ``c`` and down to g,

.. math:: T_{b,g}(t) = T_{c,b}(t)^{-1}\, T_{c,g}(t),

each dynamic edge of the path interpolated at t by
:func:`~handeye.geometry.interpolate_transforms` (slerp and linear translation, as tf2) and then
chained. ROS quaternions ``xyzw`` become ``wxyz`` here, and are normalised explicitly.

**Camera.** Either tf between two frames (``camera:target``: ``T_cam_target`` sampled at the
stamps of the sparsest dynamic edge of that path, usually the one detector edge) or a
``geometry_msgs/msg/PoseStamped`` or ``TransformStamped`` topic, the pose of the target (the
``child_frame_id``; a ``PoseStamped`` names none) in ``header.frame_id``.

**Joints.** :func:`read_bag_joints` reads a ``sensor_msgs/msg/JointState`` topic (ROS 1 also
``sensor_msgs/JointState``): each message's ``position`` by its ``name``, reordered to the
chain's joints (a message that lacks one of them is left out), at its header stamp. The readings
are paired with the robot poses by :func:`handeye.io.joints.nearest_readings`.

**Streams.** :func:`read_bag_streams` reads the two streams at their own stamps, unpaired,
for a calibration that estimates or applies the time offset between them (:mod:`handeye.streams`).

**Time.** Header stamps are used, not recording times. Robot poses are sampled at the camera
stamps. A camera sample is dropped, with its reason in :attr:`BagPoses.dropped`, when it lies
outside the time range of a dynamic edge of either path (no extrapolation) or inside a gap of an
edge longer than ``max_gap``: the two samples around it are more than ``max_gap`` apart, so
the interpolation spans the gap. That interval, rather than the distance to the nearest sample,
governs the error of linear interpolation, at most ``h^2/8 max|f''|`` over an interval ``h``.
The default ``max_gap`` is 3 times the median period of each edge: one or two lost messages are
bridged, a stalled publisher is not.
"""

from __future__ import annotations

import difflib
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from handeye.errors import InputError, MissingDependencyError
from handeye.frames import check_frame_name
from handeye.geometry import (
    interpolate_transforms,
    matrix_from_quat,
    transform_from,
    transform_inverse,
)
from handeye.io.joints import JointReadings

__all__ = [
    "CAMERA_TYPES",
    "JOINT_TYPES",
    "TF_TYPES",
    "BagPoses",
    "BagStreams",
    "parse_frame_pair",
    "read_bag_joints",
    "read_bag_poses",
    "read_bag_streams",
]

Array = NDArray[np.float64]

#: Message types read as tf.
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
#: Message types accepted as a camera topic.
CAMERA_TYPES = ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/TransformStamped")
#: Message types accepted as a joints topic.
JOINT_TYPES = ("sensor_msgs/msg/JointState",)
#: Default ``max_gap``, in median periods of each tf edge.
GAP_PERIODS = 3.0
#: Quaternions whose norm differs from 1 by more than this are reported when normalised.
QUAT_NORM_ATOL = 1e-3
_LIST_MAX = 25  # frames or topics named in an error message


@dataclass(frozen=True)
class BagPoses:
    """Time-aligned robot and camera poses read from a bag.

    Attributes
    ----------
    T_base_gripper : ndarray, shape (n, 4, 4)
        Pose of the gripper frame in the base frame at each stamp, ``p_base = T @ p_gripper``.
    T_cam_target : ndarray, shape (n, 4, 4)
        Pose of the target in the camera frame at each stamp.
    stamps : ndarray, shape (n,)
        Header stamps of the camera samples, Unix seconds, increasing.
    robot_frames : tuple of str
        ``(base, gripper)`` as named in the bag, without a leading ``/``.
    camera_frames : tuple
        ``(camera, target)`` as found: the tf frames, or the topic's ``header.frame_id`` and
        ``child_frame_id`` (``None`` for a ``PoseStamped``, which names no child).
    dropped : list of (float, str)
        Camera samples not used: stamp (Unix seconds) and reason.
    warnings : list of str
        Anything suspicious met while reading (several parents of a frame, repeated stamps,
        non-unit quaternions, several frame ids on the camera topic, dropped samples).
    source : str
        The bag path.
    """

    T_base_gripper: Array
    T_cam_target: Array
    stamps: Array
    robot_frames: tuple[str, str]
    camera_frames: tuple[str, str | None]
    dropped: list[tuple[float, str]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    source: str = ""

    def __len__(self) -> int:
        return len(self.stamps)


def parse_frame_pair(text: str, option: str = "frames") -> tuple[str, str]:
    """Split ``"PARENT:CHILD"`` (the command line's ``base_link:tool0``) into two frame names.

    Raises
    ------
    InputError
        Unless the text is two valid frame names (:func:`handeye.frames.check_frame_name`)
        joined by one ``:``.
    """
    parts = text.split(":")
    if len(parts) != 2 or not all(p.strip() for p in parts):
        raise InputError(f"{option}: expected two frame names as PARENT:CHILD, got {text!r}")
    parent, child = (check_frame_name(p.strip(), option) for p in parts)
    return parent, child


def read_bag_poses(
    path: str | Path,
    *,
    robot_frames: tuple[str, str],
    camera_frames: tuple[str, str] | None = None,
    camera_topic: str | None = None,
    max_gap: float | None = None,
) -> BagPoses:
    """Read ``T_base_gripper`` from tf and ``T_cam_target`` from tf or a pose topic, aligned at
    the camera stamps.

    Parameters
    ----------
    path : str or Path
        A ROS 1 ``.bag`` file, a ROS 2 bag directory, or a ROS 2 ``.db3``/``.mcap`` file.
    robot_frames : (str, str)
        ``(base, gripper)``, e.g. ``("base_link", "tool0")``; any two frames joined in the tf
        tree, through intermediate frames.
    camera_frames : (str, str), optional
        ``(camera, target)`` tf frames giving ``T_cam_target``.
    camera_topic : str, optional
        A ``PoseStamped`` or ``TransformStamped`` topic giving ``T_cam_target``. Exactly one of
        ``camera_frames`` and ``camera_topic``.
    max_gap : float, optional
        Largest interval (seconds) between tf samples to interpolate across; default 3 times
        the median period of each tf edge.

    Returns
    -------
    BagPoses
        ``T_base_gripper[i] @ X @ T_cam_target[i] = Y`` holds for eye-in-hand data.

    Raises
    ------
    InputError
        With a one-line message: no such file, not a bag, a frame or topic not in the bag
        (naming those that are, and close matches), no tf path between the frames, a topic of
        an unsupported type, no overlap in time, or no sample left.
    """
    base, gripper = _check_pair(robot_frames, "robot_frames")
    if (camera_frames is None) == (camera_topic is None):
        raise InputError("give exactly one of camera_frames and camera_topic")
    if camera_frames is not None:
        camera_frames = _check_pair(camera_frames, "camera_frames")
    if max_gap is not None and not (np.isfinite(max_gap) and max_gap > 0):
        raise InputError(f"max_gap must be a positive number of seconds, got {max_gap!r}")
    path = Path(path)
    warnings: list[str] = []
    tree, camera, camera_topic_name = _load(path, camera_topic, warnings)
    robot_path = tree.path(base, gripper, path)
    drops: list[_Drop] = []

    if camera_frames is not None:
        cam, target = camera_frames
        camera_path = tree.path(cam, target, path)
        dynamic = [e for e, _ in camera_path if not e.static]
        if not dynamic:
            raise InputError(
                f"camera frames {cam}:{target} are joined only by static transforms in {path}: "
                "there are no camera samples"
            )
        stamps_ns = min(dynamic, key=lambda e: len(e.stamps_ns)).stamps_ns
        T_cam_target, keep = _sample(camera_path, stamps_ns, tree.origin_ns, max_gap, drops)
        found_camera: tuple[str, str | None] = (cam, target)
    else:
        assert camera is not None and camera_topic_name is not None
        stamps_ns, T_cam_target, found_camera = _camera_topic_poses(
            camera, camera_topic_name, path, warnings
        )
        keep = np.ones(len(stamps_ns), dtype=bool)

    robot_dynamic = [e for e, _ in robot_path if not e.static]
    if robot_dynamic:
        _check_overlap(robot_dynamic, stamps_ns[keep], base, gripper, camera_topic_name)
    else:
        warnings.append(
            f"robot frames {base}:{gripper} are joined only by static transforms: "
            "T_base_gripper is constant"
        )
    T_base_gripper = np.full((len(stamps_ns), 4, 4), np.nan)
    T_base_gripper[keep], robot_keep = _sample(
        robot_path, stamps_ns[keep], tree.origin_ns, max_gap, drops
    )
    keep[keep] = robot_keep

    dropped = sorted((s * 1e-9, reason) for s, _, reason in drops)
    if not keep.any():
        raise InputError(
            f"no usable samples in {path}: all {len(keep)} camera samples were dropped "
            f"({_drop_summary(drops, max_gap)})"
        )
    if drops:
        warnings.append(
            f"dropped {len(drops)} of {len(keep)} camera samples ({_drop_summary(drops, max_gap)})"
        )
    return BagPoses(
        T_base_gripper=T_base_gripper[keep],
        T_cam_target=T_cam_target[keep],
        stamps=_seconds(stamps_ns[keep]),
        robot_frames=(base, gripper),
        camera_frames=found_camera,
        dropped=dropped,
        warnings=warnings,
        source=str(path),
    )


@dataclass(frozen=True)
class BagStreams:
    """The robot stream and the camera stream of a bag, each at its own stamps (for
    ``calibrate(..., time_offset=...)``, :mod:`handeye.streams`).

    Attributes
    ----------
    robot_stamps : ndarray, shape (n,)
        Seconds from ``origin_ns``: the stamps of the densest dynamic tf edge between the robot
        frames (the other edges of that path interpolated there), increasing.
    T_base_gripper : ndarray, shape (n, 4, 4)
    camera_stamps : ndarray, shape (m,)
        Seconds from ``origin_ns``: the camera topic's header stamps, or those of the sparsest
        dynamic tf edge between the camera frames.
    T_cam_target : ndarray, shape (m, 4, 4)
    origin_ns : int
        Unix nanoseconds of stamp 0 (the first dynamic tf stamp).
    robot_frames, camera_frames, warnings, source
        As :class:`BagPoses`.
    """

    robot_stamps: Array
    T_base_gripper: Array
    camera_stamps: Array
    T_cam_target: Array
    origin_ns: int
    robot_frames: tuple[str, str]
    camera_frames: tuple[str, str | None]
    warnings: list[str] = field(default_factory=list)
    source: str = ""


def read_bag_streams(
    path: str | Path,
    *,
    robot_frames: tuple[str, str],
    camera_frames: tuple[str, str] | None = None,
    camera_topic: str | None = None,
) -> BagStreams:
    """Read the robot stream (tf between ``robot_frames``) and the camera stream (tf between
    ``camera_frames``, or ``camera_topic``) of a bag, each at its own stamps, without pairing
    them: the time offset and the interpolation are :mod:`handeye.streams`'s.

    Raises
    ------
    InputError
        As :func:`read_bag_poses`; also when the robot frames are joined by static transforms
        only (no robot stream) or a stream has fewer than 3 samples.
    """
    base, gripper = _check_pair(robot_frames, "robot_frames")
    if (camera_frames is None) == (camera_topic is None):
        raise InputError("give exactly one of camera_frames and camera_topic")
    path = Path(path)
    warnings: list[str] = []
    tree, camera, camera_topic_name = _load(path, camera_topic, warnings)
    drops: list[_Drop] = []
    robot_path = tree.path(base, gripper, path)
    G_ns, G = _stream(robot_path, tree, max, f"robot frames {base}:{gripper}", path, drops)
    if camera_frames is not None:
        cam, target = _check_pair(camera_frames, "camera_frames")
        camera_path = tree.path(cam, target, path)
        C_ns, C = _stream(camera_path, tree, min, f"camera frames {cam}:{target}", path, drops)
        found: tuple[str, str | None] = (cam, target)
    else:
        assert camera is not None and camera_topic_name is not None
        C_ns, C, found = _camera_topic_poses(camera, camera_topic_name, path, warnings)
        last = np.append(C_ns[1:] != C_ns[:-1], True)
        C_ns, C = C_ns[last], C[last]
    if drops:
        warnings.append(f"left out {len(drops)} samples ({_drop_summary(drops, None)})")
    for name, n in (("robot", len(G_ns)), ("camera", len(C_ns))):
        if n < 3:
            raise InputError(f"the {name} stream of {path} has {n} samples; at least 3 needed")
    return BagStreams(
        robot_stamps=_seconds(G_ns, tree.origin_ns),
        T_base_gripper=G,
        camera_stamps=_seconds(C_ns, tree.origin_ns),
        T_cam_target=C,
        origin_ns=tree.origin_ns,
        robot_frames=(base, gripper),
        camera_frames=found,
        warnings=warnings,
        source=str(path),
    )


def read_bag_joints(
    path: str | Path, topic: str, names: Sequence[str] | None = None
) -> JointReadings:
    """The joint readings of a ``sensor_msgs/msg/JointState`` topic, at their header stamps
    (Unix seconds), sorted by stamp (of repeated stamps the last message is kept).

    Parameters
    ----------
    path : str or Path
        The bag (as :func:`read_bag_poses`).
    topic : str
        The JointState topic, e.g. ``/joint_states``.
    names : sequence of str, optional
        The chain's joints, base to flange: each message's ``position`` is taken by ``name`` in
        this order, and messages that lack one of them (a gripper's own joint states on the
        same topic) are left out, with a warning. Default: the names of the first message.

    Raises
    ------
    InputError
        No such bag, topic or type; no message; no message with every joint of ``names``
        (naming those missing and those the topic has); a message whose ``name`` and
        ``position`` differ in length.
    """
    path = Path(path)
    stamps: list[int] = []
    rows: list[Array] = []
    left_out: Counter[tuple[str, ...]] = Counter()
    with _Reader(path) as reader:
        name = _find_topic(topic, reader.topics, path, JOINT_TYPES, "joint readings")
        connections = [c for c in reader.connections if c.topic == name]
        for k, msg in enumerate(_messages(reader, connections, path)):
            found = tuple(str(n) for n in msg.name)
            position = np.asarray(msg.position, dtype=np.float64)
            if len(position) != len(found):
                raise InputError(
                    f"{path} {name} message {k}: {len(found)} names but {len(position)} positions"
                )
            names = found if names is None else tuple(names)
            where = {n: j for j, n in enumerate(found)}
            if not all(n in where for n in names):
                left_out[found] += 1
                continue
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            rows.append(position[[where[n] for n in names]])
    if not rows:
        if not left_out:
            raise InputError(f"topic {name!r} in {path} has no messages")
        found = left_out.most_common(1)[0][0]
        missing = [n for n in names or () if n not in found]
        raise InputError(
            f"topic {name!r} in {path}: no message names every joint of the chain; missing "
            f"{', '.join(map(repr, missing))} (the messages name {', '.join(found) or 'none'})"
        )
    assert names is not None
    warnings = []
    if left_out:
        warnings.append(
            f"{path} {name}: left out {sum(left_out.values())} messages without every joint of "
            f"the chain (they name {', '.join(left_out.most_common(1)[0][0]) or 'none'})"
        )
    ns = np.array(stamps, dtype=np.int64)
    order = np.argsort(ns, kind="stable")
    ns, values = ns[order], np.array(rows)[order]
    last = np.append(ns[1:] != ns[:-1], True)
    if not last.all():
        warnings.append(
            f"{path} {name}: repeated stamps, kept the last reading of each ({int(np.sum(~last))})"
        )
    return JointReadings(
        names=tuple(names),
        values=values[last],
        stamps=_seconds(ns[last]),
        source=f"{path} {name}",
        warnings=warnings,
    )


def _messages(reader: Any, connections: list[Any], path: Path) -> Iterator[Any]:
    """The deserialised messages of ``connections``, reading errors as :class:`InputError`."""
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error

    if not connections:  # rosbags reads every connection when given none
        return
    try:
        for connection, _, raw in reader.messages(connections=connections):
            yield reader.deserialize(raw, connection.msgtype)
    except (AnyReaderError, Reader1Error, Reader2Error, OSError) as exc:
        raise InputError(f"error reading {path}: {_one_line(exc)}") from None


def _stream(
    steps: list[tuple[_Edge, bool]],
    tree: _TfTree,
    pick: Any,
    what: str,
    path: Path,
    drops: list[_Drop],
) -> tuple[NDArray[np.int64], Array]:
    """A tf path sampled at the stamps of its densest (``pick=max``) or sparsest (``min``)
    dynamic edge within the time all its dynamic edges share, the others interpolated."""
    dynamic = [e for e, _ in steps if not e.static]
    if not dynamic:
        raise InputError(f"{what} are joined only by static transforms in {path}: no stream")
    stamps_ns = pick(dynamic, key=lambda e: len(e.stamps_ns)).stamps_ns
    lo = max(int(e.stamps_ns[0]) for e in dynamic)
    hi = min(int(e.stamps_ns[-1]) for e in dynamic)
    stamps_ns = stamps_ns[(stamps_ns >= lo) & (stamps_ns <= hi)]
    T, keep = _sample(steps, stamps_ns, tree.origin_ns, None, drops)
    return stamps_ns[keep], T[keep]


# -- reading ---------------------------------------------------------------------------------


def _load(
    path: Path, camera_topic: str | None, warnings: list[str]
) -> tuple[_TfTree, _Samples | None, str | None]:
    """The tf forest of the bag, the camera topic's samples and its name as found."""
    with _Reader(path) as reader:
        topics = reader.topics
        tf_topics = [name for name, info in topics.items() if info.msgtype in TF_TYPES]
        camera_topic_name = None
        if camera_topic is not None:
            camera_topic_name = _find_topic(camera_topic, topics, path)
        groups, camera = _read_messages(reader, path, tf_topics, camera_topic_name)
    tree = _TfTree(groups, warnings)
    if not tree.edges:
        raise InputError(
            f"{path} has no tf messages (no topic of type {TF_TYPES[0]}); topics: "
            f"{_topic_list(topics)}"
        )
    return tree, camera, camera_topic_name


def _seconds(stamps_ns: NDArray[np.int64], origin_ns: int = 0) -> Array:
    """Seconds from integer nanoseconds; relative to a nearby origin they keep full precision
    (float64 Unix seconds resolve only ~0.2 microseconds)."""
    return np.asarray((stamps_ns - origin_ns) * 1e-9, dtype=np.float64)


def _frame(name: str) -> str:
    """A frame id as tf2 compares it: without one leading ``/``."""
    return name[1:] if name.startswith("/") else name


def _check_pair(frames: Sequence[str], name: str) -> tuple[str, str]:
    if isinstance(frames, str) or len(frames) != 2 or not all(isinstance(f, str) for f in frames):
        raise InputError(f"{name} must be a pair of frame names, got {frames!r}")
    a, b = _frame(frames[0].strip()), _frame(frames[1].strip())
    if not a or not b or a == b:
        raise InputError(f"{name} must be two different, non-empty frame names, got {frames!r}")
    return check_frame_name(a, name), check_frame_name(b, name)


class _Samples:
    """Stamps (ns) and ``x y z qx qy qz qw`` rows gathered while reading, in arrival order."""

    def __init__(self) -> None:
        self.stamps: list[int] = []
        self.values: list[float] = []
        self.frames: list[tuple[str, str | None]] = []

    def add(self, stamp: Any, t: Any, q: Any) -> None:
        self.stamps.append(stamp.sec * 1_000_000_000 + stamp.nanosec)
        self.values.extend((t.x, t.y, t.z, q.x, q.y, q.z, q.w))

    def arrays(self) -> tuple[NDArray[np.int64], Array]:
        return np.array(self.stamps, dtype=np.int64), np.array(self.values).reshape(-1, 7)


class _Reader:
    """``AnyReader`` opened with errors turned into :class:`InputError` (a context manager)."""

    def __init__(self, path: Path) -> None:
        try:
            from rosbags.highlevel import AnyReader
            from rosbags.typesys import Stores, get_typestore
        except ImportError as exc:  # pragma: no cover - the extra is installed in CI
            raise MissingDependencyError(
                "reading ROS bags needs the rosbags package: pip install 'handeye[ros]'"
            ) from exc
        if not path.exists():
            raise InputError(f"bag not found: {path}")
        try:
            # Bags without embedded message definitions (ROS 2 Humble sqlite3) need a typestore;
            # tf and geometry_msgs are the same in every ROS 2 distribution.
            self.reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            self.reader.open()
        except Exception as exc:  # rosbags raises many kinds on a file that is not a bag
            raise InputError(
                f"{path} is not a readable ROS bag ({_one_line(exc)}); a ROS 1 bag is a .bag "
                "file, a ROS 2 bag a directory with metadata.yaml or a .db3/.mcap file"
            ) from None

    def __enter__(self) -> Any:
        return self.reader

    def __exit__(self, *exc: object) -> None:
        self.reader.close()


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 200 else text[:197] + "..."


def _find_topic(
    topic: str,
    topics: dict[str, Any],
    path: Path,
    types: tuple[str, ...] = CAMERA_TYPES,
    what: str = "camera poses",
) -> str:
    name = topic if topic in topics else "/" + topic.lstrip("/")
    if name not in topics:
        hint = difflib.get_close_matches(topic, list(topics), n=1)
        raise InputError(
            f"topic {topic!r} is not in {path}; topics: {_topic_list(topics)}"
            + (f"; did you mean {hint[0]!r}?" if hint else "")
        )
    msgtype = topics[name].msgtype
    if msgtype not in types:
        raise InputError(
            f"topic {name!r} has type {msgtype}, which does not carry {what}; "
            f"expected {' or '.join(types)}"
        )
    return name


def _topic_list(topics: dict[str, Any]) -> str:
    items = [f"{name} ({info.msgtype}, {info.msgcount} msgs)" for name, info in topics.items()]
    return _shorten(items) if items else "none"


def _shorten(items: Sequence[str]) -> str:
    more = len(items) - _LIST_MAX
    return ", ".join(items[:_LIST_MAX]) + (f", ... ({more} more)" if more > 0 else "")


def _read_messages(
    reader: Any, path: Path, tf_topics: list[str], camera_topic: str | None
) -> tuple[dict[tuple[str, str, bool], _Samples], _Samples | None]:
    """One pass over the tf topics and the camera topic."""
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error

    wanted = {*tf_topics, camera_topic}
    connections = [c for c in reader.connections if c.topic in wanted]
    groups: dict[tuple[str, str, bool], _Samples] = {}
    camera = _Samples() if camera_topic is not None else None
    if not connections:  # rosbags reads every connection when given none
        return groups, camera
    try:
        for connection, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            if connection.topic == camera_topic:
                assert camera is not None
                if connection.msgtype.endswith("PoseStamped"):
                    camera.add(msg.header.stamp, msg.pose.position, msg.pose.orientation)
                    camera.frames.append((_frame(msg.header.frame_id), None))
                else:
                    tr = msg.transform
                    camera.add(msg.header.stamp, tr.translation, tr.rotation)
                    camera.frames.append((_frame(msg.header.frame_id), _frame(msg.child_frame_id)))
                continue
            static = connection.topic.endswith("tf_static")
            for tf in msg.transforms:
                key = (_frame(tf.header.frame_id), _frame(tf.child_frame_id), static)
                if key not in groups:
                    groups[key] = _Samples()
                groups[key].add(tf.header.stamp, tf.transform.translation, tf.transform.rotation)
    except (AnyReaderError, Reader1Error, Reader2Error, OSError) as exc:
        raise InputError(f"error reading {path}: {_one_line(exc)}") from None
    return groups, camera


def _transforms(values: Array, what: str, warnings: list[str]) -> tuple[Array, NDArray[np.bool_]]:
    """Transforms from ``x y z qx qy qz qw`` rows (the ROS order, named here only), and the rows
    that hold a finite translation and a non-zero quaternion."""
    q_wxyz = values[:, [6, 3, 4, 5]]
    norm = np.linalg.norm(q_wxyz, axis=-1)
    ok = np.isfinite(values).all(axis=-1) & (norm > 1e-6)
    if not ok.all():
        warnings.append(f"{what}: ignored non-finite or zero poses ({int(np.sum(~ok))})")
    off = np.abs(norm[ok] - 1.0)
    if off.size and off.max() > QUAT_NORM_ATOL:
        warnings.append(
            f"{what}: normalised quaternions with |norm - 1| > {QUAT_NORM_ATOL:g} "
            f"({int(np.sum(off > QUAT_NORM_ATOL))}, up to {off.max():.2g})"
        )
    q = np.divide(q_wxyz, norm[:, None], out=np.zeros_like(q_wxyz), where=ok[:, None])
    return transform_from(matrix_from_quat(q), values[:, :3]), ok


# -- the tf forest ---------------------------------------------------------------------------


@dataclass
class _Edge:
    """The tf samples of one ``parent -> child`` edge, sorted by stamp, repeated stamps removed."""

    parent: str
    child: str
    static: bool
    stamps_ns: NDArray[np.int64]
    T: Array  # T_parent_child, (k, 4, 4); one sample for a static edge
    times: Array = field(init=False)  # seconds relative to the forest's origin
    default_gap: float = field(init=False)

    @property
    def name(self) -> str:
        return f"{self.parent}->{self.child}"


class _TfTree:
    """Edges keyed by child frame (a frame has one parent in tf), and paths between frames."""

    def __init__(self, groups: dict[tuple[str, str, bool], _Samples], warnings: list[str]) -> None:
        by_child: dict[str, list[tuple[int, str, bool]]] = {}
        for (parent, child, static), samples in groups.items():
            by_child.setdefault(child, []).append((len(samples.stamps), parent, static))
        self.edges: dict[str, _Edge] = {}
        for child, candidates in by_child.items():
            count, parent, static = max(candidates)
            if len(candidates) > 1:
                others = ", ".join(
                    f"{p!r}{' (static)' if st else ''} ({n})"
                    for n, p, st in sorted(candidates, reverse=True)[1:]
                )
                warnings.append(
                    f"tf frame {child!r} has several parents; using {parent!r}"
                    f"{' (static)' if static else ''} ({count} transforms), ignoring {others}"
                )
            edge = self._edge(parent, child, static, groups[parent, child, static], warnings)
            if edge is not None:
                self.edges[child] = edge
        dynamic = [e.stamps_ns[0] for e in self.edges.values() if not e.static]
        self.origin_ns = int(min(dynamic)) if dynamic else 0
        for e in self.edges.values():
            e.times = _seconds(e.stamps_ns, self.origin_ns)
            period = np.median(np.diff(e.times)) if len(e.times) > 1 else 0.0
            e.default_gap = GAP_PERIODS * float(period)
        self.frames = sorted({*self.edges, *(e.parent for e in self.edges.values())})

    @staticmethod
    def _edge(
        parent: str, child: str, static: bool, samples: _Samples, warnings: list[str]
    ) -> _Edge | None:
        what = f"tf {parent}->{child}"
        stamps, values = samples.arrays()
        T, ok = _transforms(values, what, warnings)
        stamps, T = stamps[ok], T[ok]
        if len(stamps) == 0:
            return None
        if static:  # the last one published wins, as in tf2
            if not np.allclose(T, T[-1], rtol=0.0, atol=1e-9):
                warnings.append(
                    f"{what}: static transform published with different values; using the last"
                )
            return _Edge(parent, child, True, stamps[-1:], T[-1:])
        order = np.argsort(stamps, kind="stable")
        stamps, T = stamps[order], T[order]
        last = np.append(stamps[1:] != stamps[:-1], True)  # keep the last of repeated stamps
        if not last.all():
            warnings.append(
                f"{what}: repeated stamps, kept the last transform of each ({int(np.sum(~last))})"
            )
        return _Edge(parent, child, False, stamps[last], T[last])

    def _ancestors(self, frame: str) -> list[str]:
        chain = [frame]
        while chain[-1] in self.edges:
            parent = self.edges[chain[-1]].parent
            if parent in chain:
                raise InputError(f"the tf frames {' -> '.join([*chain, parent])} form a cycle")
            chain.append(parent)
        return chain

    def path(self, a: str, b: str, source: Path) -> list[tuple[_Edge, bool]]:
        """Steps ``(edge, forward)`` with ``T_a_b`` the product of ``T_parent_child`` (forward)
        or its inverse: up from a to the common ancestor, then down to b."""
        for frame in (a, b):
            if frame not in self.frames:
                hint = difflib.get_close_matches(frame, self.frames, n=1)
                raise InputError(
                    f"frame {frame!r} is not in the tf tree of {source}; frames: "
                    f"{_shorten(self.frames)}" + (f"; did you mean {hint[0]!r}?" if hint else "")
                )
        up, down = self._ancestors(a), self._ancestors(b)
        common = next((f for f in up if f in down), None)
        if common is None:
            raise InputError(
                f"no tf path between {a!r} and {b!r} in {source}: they are in separate tf trees "
                f"(rooted at {up[-1]!r} and {down[-1]!r})"
            )
        steps = [(self.edges[f], False) for f in up[: up.index(common)]]
        steps += [(self.edges[f], True) for f in reversed(down[: down.index(common)])]
        return steps


# -- sampling --------------------------------------------------------------------------------

_Drop = tuple[int, str, str]  # stamp (ns), kind ("range" or "gap"), reason


def _bracket_gap(s: Array, t: Array) -> Array:
    """Length of the sample interval around each ``t`` (0 where ``t`` is a sample)."""
    n = len(s)
    if n < 2:
        return np.zeros_like(t)
    k = np.clip(np.searchsorted(s, t, side="left"), 1, n - 1)
    gap = s[k] - s[k - 1]
    return np.where((s[k] == t) | (s[k - 1] == t), 0.0, gap)


def _sample(
    path: list[tuple[_Edge, bool]],
    stamps_ns: NDArray[np.int64],
    origin_ns: int,
    max_gap: float | None,
    drops: list[_Drop],
) -> tuple[Array, NDArray[np.bool_]]:
    """Chain a path at the stamps: each dynamic edge interpolated, then composed. Returns the
    transforms and the mask of stamps kept; appends the others to ``drops``."""
    t = _seconds(stamps_ns, origin_ns)
    T = np.broadcast_to(np.eye(4), (len(t), 4, 4))
    keep = np.ones(len(t), dtype=bool)
    for edge, forward in path:
        if edge.static:
            E = edge.T[0]
        else:
            E, valid = interpolate_transforms(edge.times, edge.T, t)
            limit = edge.default_gap if max_gap is None else max_gap
            gap = _bracket_gap(edge.times, t)
            in_gap = valid & (gap > limit)
            lo, hi = edge.stamps_ns[0] * 1e-9, edge.stamps_ns[-1] * 1e-9
            for i in np.flatnonzero(keep & ~valid):
                reason = f"outside the time range of tf {edge.name} [{lo:.3f}, {hi:.3f}] s"
                drops.append((int(stamps_ns[i]), "range", reason))
            for i in np.flatnonzero(keep & in_gap):
                reason = f"in a {gap[i]:.3f} s gap of tf {edge.name} (max_gap {limit:.3g} s)"
                drops.append((int(stamps_ns[i]), "gap", reason))
            keep &= valid & ~in_gap
        T = T @ (E if forward else transform_inverse(E))
    return np.where(keep[:, None, None], T, np.nan), keep


def _camera_topic_poses(
    camera: _Samples, topic: str, path: Path, warnings: list[str]
) -> tuple[NDArray[np.int64], Array, tuple[str, str | None]]:
    if not camera.stamps:
        raise InputError(f"topic {topic!r} in {path} has no messages")
    stamps, values = camera.arrays()
    T, ok = _transforms(values, f"topic {topic}", warnings)
    order = np.argsort(stamps, kind="stable")
    order = order[ok[order]]
    if len(order) == 0:
        raise InputError(f"topic {topic!r} in {path} has no finite poses")
    frames = Counter(camera.frames)
    found = frames.most_common(1)[0][0]
    if len(frames) > 1:
        named = ", ".join(f"{p}:{c} ({n})" for (p, c), n in frames.most_common())
        warnings.append(f"topic {topic} names several frames: {named}; reporting {found}")
    return stamps[order], T[order], found


def _check_overlap(
    edges: list[_Edge], stamps_ns: NDArray[np.int64], base: str, gripper: str, topic: str | None
) -> None:
    lo = max(int(e.stamps_ns[0]) for e in edges)
    hi = min(int(e.stamps_ns[-1]) for e in edges)
    if lo > hi:
        spans = ", ".join(
            f"{e.name} [{e.stamps_ns[0] * 1e-9:.3f}, {e.stamps_ns[-1] * 1e-9:.3f}] s" for e in edges
        )
        raise InputError(f"the tf edges from {base!r} to {gripper!r} share no time: {spans}")
    if len(stamps_ns) and not np.any((stamps_ns >= lo) & (stamps_ns <= hi)):
        hint = ""
        if topic is not None and np.all(stamps_ns == 0):
            hint = f" (the header stamps of {topic} are zero: its publisher does not set them)"
        raise InputError(
            f"no overlap in time: the camera samples span [{stamps_ns[0] * 1e-9:.3f}, "
            f"{stamps_ns[-1] * 1e-9:.3f}] s, the robot tf {base}->{gripper} spans "
            f"[{lo * 1e-9:.3f}, {hi * 1e-9:.3f}] s{hint}"
        )


def _drop_summary(drops: list[_Drop], max_gap: float | None) -> str:
    kinds = Counter(kind for _, kind, _ in drops)
    gap = f"max_gap {max_gap:g} s" if max_gap is not None else "max_gap 3 tf periods"
    parts = []
    if kinds["range"]:
        parts.append(f"{kinds['range']} outside the time range of tf")
    if kinds["gap"]:
        parts.append(f"{kinds['gap']} in tf gaps longer than {gap}")
    return ", ".join(parts)
