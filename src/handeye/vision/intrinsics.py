r"""Camera intrinsics: the pinhole model with OpenCV's distortion or the equidistant fisheye,
their files, their calibration.

A point ``p_cam`` projects to pixels by OpenCV's model: ``(x, y) = (X/Z, Y/Z)``, distorted by
``dist`` (``k1 k2 p1 p2 k3`` for ``"plumb_bob"``, plus ``k4 k5 k6`` for ``"rational"``, plus
``s1..s4`` for ``"thin_prism"``, plus ``tau_x tau_y`` for ``"tilted"``), then
``u ~ K (x_d, y_d, 1)``. The ``"equidistant"`` model is ``cv2.fisheye``'s: the angle ``theta``
from the optical axis, ``theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)``
with ``dist = (k1, k2, k3, k4)``, is the distance of ``(x_d, y_d)`` from the axis
(:mod:`handeye.geometry.camera`; lenses beyond 180 degrees included).
Pixel coordinates follow OpenCV: integer values at pixel centres.

Files (read by :func:`read_intrinsics`, written by :func:`write_intrinsics`):

- ``"opencv"``: ``cv2.FileStorage`` YAML or XML with ``camera_matrix`` (or ``K``),
  ``distortion_coefficients`` (or ``D``), ``image_width``, ``image_height``, and optionally
  ``distortion_model`` and ``avg_reprojection_error`` (the names of OpenCV's calibration sample).
  ``distortion_model: equidistant`` (or ``fisheye``) with 4 coefficients is the fisheye model; 4
  coefficients without it are ``k1 k2 p1 p2`` of ``plumb_bob``.
- ``"ros"``: ROS ``camera_info`` YAML as written by ``camera_calibration``: ``camera_matrix:
  {rows, cols, data}``, ``distortion_model: plumb_bob`` (or ``rational_polynomial``, or
  ``equidistant`` with the 4 coefficients of ``D``),
  ``distortion_coefficients``, ``image_width``, ``image_height``, plus the identity
  ``rectification_matrix`` and ``projection_matrix = [K | 0]`` of a monocular camera. The
  reader also takes a dumped ``CameraInfo`` message (``K``/``k``, ``D``/``d``, ``width``,
  ``height``).
- ``"json"``: the JSON contract's ``{"K": [[3x3]], "dist": [...], "image_size": [w, h]}`` plus
  ``"model"`` and ``"rms"``; a calibration result with an ``"intrinsics"`` key is read too.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.estimation.engine import (
    Evaluation,
    Linearization,
    RobustLoss,
    State,
    VectorBlock,
    covariance_of,
    least_squares,
    normal_equations,
)
from handeye.geometry import skew
from handeye.geometry.camera import intrinsic_vector, project_with_jacobians, split_intrinsics
from handeye.vision.boards import AutoChessboard, Board, parse_board, require_opencv
from handeye.vision.detection import Detection
from handeye.vision.ippe import ippe_on_rays, solve_ippe

__all__ = [
    "MODELS",
    "Intrinsics",
    "calibrate_intrinsics",
    "compare_models",
    "intrinsics_format",
    "read_intrinsics",
    "write_intrinsics",
]

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Distortion models and their number of coefficients (OpenCV's order).
MODELS: dict[str, int] = {
    "plumb_bob": 5,
    "rational": 8,
    "thin_prism": 12,
    "tilted": 14,
    "equidistant": 4,
}
_MODEL_BY_LENGTH = {n: m for m, n in MODELS.items() if m != "equidistant"}
_ROS_NAMES = {
    "plumb_bob": "plumb_bob",
    "rational": "rational_polynomial",
    "equidistant": "equidistant",
}
_FROM_ROS = {
    "plumb_bob": "plumb_bob",
    "rational_polynomial": "rational",
    "equidistant": "equidistant",
    "fisheye": "equidistant",
}
_FISHEYE_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4")
_PARAM_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6",
                "s1", "s2", "s3", "s4", "tau_x", "tau_y")  # fmt: skip
#: ``model="auto"`` picks ``"rational"`` only when its held-out RMS is lower by this fraction.
RATIONAL_GAIN = 0.01
#: ... and ``"equidistant"`` only when its held-out RMS is lower than the pinhole's by this
#: fraction.
FISHEYE_GAIN = 0.01


@dataclass(frozen=True, eq=False)
class Intrinsics:
    """A calibrated camera: ``K`` (3, 3), ``dist`` (n,), ``image_size`` ``(width, height)``.

    Attributes
    ----------
    K:
        Camera matrix ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` in pixels.
    dist:
        Distortion coefficients in OpenCV's order, ``MODELS[model]`` of them.
    image_size:
        ``(width, height)`` in pixels of the images the model belongs to.
    model:
        A key of :data:`MODELS`.
    rms:
        Reprojection RMS (pixels, per corner) of the calibration; None when not calibrated here.
    per_image_rms:
        Reprojection RMS per detection given to :func:`calibrate_intrinsics` (NaN for those not
        used); None when not calibrated here.
    std:
        Standard deviations of ``fx, fy, cx, cy`` and the coefficients (same order), from the
        calibration's Jacobian; None when not calibrated here.
    covariance:
        The full covariance (4 + n, 4 + n) of ``(fx, fy, cx, cy, *dist)``, with their
        correlations: ``sigma^2 S^-1`` of the calibration's own normal equations, the views'
        poses marginalised (:func:`_intrinsics_covariance`); None when not calibrated here
        (given intrinsics are taken as exact).
    """

    K: Array
    dist: Array
    image_size: tuple[int, int]
    model: str = "plumb_bob"
    rms: float | None = None
    per_image_rms: Array | None = None
    std: Array | None = None
    covariance: Array | None = None

    def __post_init__(self) -> None:
        K, dist, size = _checked(self.K, self.dist, self.image_size, self.model, "intrinsics")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", dist)
        object.__setattr__(self, "image_size", size)

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    def std_by_name(self) -> dict[str, float]:
        """``{"fx": .., "fy": .., "cx": .., "cy": .., "k1": .., ...}``; empty when unknown."""
        if self.std is None:
            return {}
        names = _FISHEYE_NAMES if self.model == "equidistant" else _PARAM_NAMES
        return {n: float(s) for n, s in zip(names[: len(self.std)], self.std, strict=True)}

    def to_dict(self) -> dict[str, Any]:
        """The JSON contract's ``intrinsics`` object (with ``model``, and ``rms`` if known)."""
        d: dict[str, Any] = {
            "K": self.K.tolist(),
            "dist": self.dist.tolist(),
            "image_size": list(self.image_size),
            "model": self.model,
        }
        if self.rms is not None:
            d["rms"] = self.rms
        return d


def _checked(
    K: npt.ArrayLike, dist: npt.ArrayLike, size: Any, model: str, source: str
) -> tuple[Array, Array, tuple[int, int]]:
    """Validated copies; InputError messages start with ``source`` and name the field."""
    if model not in MODELS:
        raise InputError(
            f"{source}: unknown distortion model {model!r}; expected one of {', '.join(MODELS)}"
        )
    try:
        K = np.array(K, dtype=np.float64)
        dist = np.array(dist, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{source}: K and dist must be numeric arrays: {exc}") from None
    if K.shape != (3, 3):
        raise InputError(f"{source}: field 'K' must be 3x3, got shape {K.shape}")
    if not np.isfinite(K).all():
        raise InputError(f"{source}: field 'K' has a non-finite entry: {K.tolist()}")
    if K[0, 0] <= 0 or K[1, 1] <= 0 or K[1, 0] != 0 or K[2].tolist() != [0.0, 0.0, 1.0]:
        raise InputError(
            f"{source}: field 'K' is not a camera matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]] "
            f"with fx, fy > 0: {K.tolist()}"
        )
    if len(dist) != MODELS[model]:
        raise InputError(
            f"{source}: field 'dist' of model {model!r} needs {MODELS[model]} coefficients, "
            f"got {len(dist)}"
        )
    if not np.isfinite(dist).all():
        raise InputError(f"{source}: field 'dist' has a non-finite entry: {dist.tolist()}")
    try:
        w, h = (int(v) for v in size)
        ok = [w, h] == [float(v) for v in size]
    except (TypeError, ValueError):
        ok = False
    if not ok or w <= 0 or h <= 0:
        raise InputError(
            f"{source}: field 'image_size' must be two positive integers (width, height), "
            f"got {size!r}"
        )
    return K, dist, (w, h)


def _model_of(n: int, source: str, field: str) -> str:
    """Model name for ``n`` coefficients (4 is ``plumb_bob`` without k3)."""
    if n == 4:
        return "plumb_bob"
    if n not in _MODEL_BY_LENGTH:
        raise InputError(
            f"{source}: field {field!r} has {n} coefficients; expected 4, 5, 8, 12 or 14"
        )
    return _MODEL_BY_LENGTH[n]


# ---------------------------------------------------------------------------------------------
# files


def read_intrinsics(path: str | os.PathLike[str]) -> Intrinsics:
    """Intrinsics from a ``.json`` file, or an OpenCV / ROS ``.yaml``, ``.yml`` or ``.xml`` file
    (told apart by their fields; see the module docstring).

    Raises
    ------
    InputError
        Naming the file and the missing or malformed field.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such intrinsics file")
    if path.suffix.lower() == ".json":
        return _read_json(path)
    if path.suffix.lower() in (".yaml", ".yml", ".xml"):
        return _read_filestorage(path)
    raise InputError(f"{path}: unknown intrinsics format (expected .json, .yaml, .yml or .xml)")


def _read_json(path: Path) -> Intrinsics:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{path}: not readable as JSON: {exc}") from None
    if isinstance(data, dict) and isinstance(data.get("intrinsics"), dict):
        data = data["intrinsics"]
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a JSON object with K, dist and image_size")
    for key in ("K", "dist", "image_size"):
        if key not in data:
            raise InputError(f"{path}: field {key!r} missing (needs K, dist and image_size)")
    dist = np.asarray(data["dist"], dtype=object).reshape(-1)
    model = data.get("model") or _model_of(len(dist), str(path), "dist")
    model = _FROM_ROS.get(str(model), str(model))
    rms = data.get("rms")
    return _build(path, data["K"], data["dist"], data["image_size"], str(model), rms)


def _build(path: Path, K: Any, dist: Any, size: Any, model: str, rms: Any) -> Intrinsics:
    try:
        coeffs = np.asarray(dist, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{path}: field 'dist' is not a list of numbers: {dist!r}") from None
    if len(coeffs) == 4 and model == "plumb_bob":  # k1 k2 p1 p2: plumb_bob with k3 = 0
        coeffs = np.append(coeffs, 0.0)
    Kc, coeffs, wh = _checked(K, coeffs, size, model, str(path))
    if rms is not None and not isinstance(rms, (int, float)):
        raise InputError(f"{path}: field 'rms' is not a number: {rms!r}")
    return Intrinsics(Kc, coeffs, wh, model, None if rms is None else float(rms))


def _read_filestorage(path: Path) -> Intrinsics:
    cv2 = require_opencv()
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:
        message = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        raise InputError(f"{path}: not readable as YAML/XML: {message}") from None
    try:
        if not fs.isOpened():
            raise InputError(f"{path}: not readable as YAML/XML")
        K_node, K_name = _first(fs, ("camera_matrix", "K", "k", "cameraMatrix"))
        D_node, D_name = _first(fs, ("distortion_coefficients", "D", "d", "distCoeffs"))
        if K_node is None:
            raise InputError(f"{path}: field 'camera_matrix' missing (or K)")
        if D_node is None:
            raise InputError(f"{path}: field 'distortion_coefficients' missing (or D)")
        K = _numbers(K_node, path, K_name)
        dist = _numbers(D_node, path, D_name).ravel()
        w_node, _ = _first(fs, ("image_width", "width"))
        h_node, _ = _first(fs, ("image_height", "height"))
        if w_node is None or h_node is None:
            raise InputError(f"{path}: field 'image_width' or 'image_height' missing")
        size = (w_node.real(), h_node.real())
        model_node, _ = _first(fs, ("distortion_model",))
        model = _model_of(len(dist), str(path), D_name)
        if model_node is not None:
            name = model_node.string()
            named = _FROM_ROS.get(name, name)
            if named not in MODELS:
                raise InputError(
                    f"{path}: field 'distortion_model' {name!r} unknown; expected plumb_bob, "
                    f"rational_polynomial, fisheye or one of {', '.join(MODELS)}"
                )
            model = named
        rms_node, _ = _first(fs, ("avg_reprojection_error", "rms"))
        rms = rms_node.real() if rms_node is not None else None
    finally:
        fs.release()
    return _build(path, K.reshape(3, 3) if K.size == 9 else K, dist, size, model, rms)


def _first(fs: Any, names: Sequence[str]) -> tuple[Any, str]:
    for name in names:
        node = fs.getNode(name)
        if not node.empty():
            return node, name
    return None, names[0]


def _numbers(node: Any, path: Path, name: str) -> Array:
    """A matrix node (``!!opencv-matrix``, ``{rows, cols, data}``) or a sequence, as floats."""
    if node.isMap():
        data = node.getNode("data")
        if data.empty() or not data.isSeq():
            raise InputError(f"{path}: field {name!r} has no 'data' sequence")
        values = np.array([data.at(i).real() for i in range(data.size())])
        rows, cols = node.getNode("rows"), node.getNode("cols")
        if not rows.empty() and not cols.empty():
            r, c = int(rows.real()), int(cols.real())
            if r * c != values.size:
                raise InputError(
                    f"{path}: field {name!r} says {r}x{c} but has {values.size} numbers"
                )
            return values.reshape(r, c)
        return values
    if node.isSeq():
        return np.array([node.at(i).real() for i in range(node.size())])
    raise InputError(f"{path}: field {name!r} is not a matrix or a list of numbers")


def write_intrinsics(
    intrinsics: Intrinsics, path: str | os.PathLike[str], format: str | None = None
) -> Path:
    """Write ``intrinsics`` atomically (never a half-written file); returns the path.

    ``format`` is ``"opencv"``, ``"ros"`` or ``"json"``; None infers it from the suffix
    (``.json``: json, ``.yaml``/``.yml``/``.xml``: opencv). OpenCV writes YAML or XML by the
    suffix; ``"ros"`` needs ``.yaml``/``.yml`` and a ``plumb_bob``, ``rational`` or
    ``equidistant`` model.
    """
    from handeye.io.files import atomic_write

    path = Path(path)
    text = intrinsics_text(intrinsics, path, format)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, text)
    return path


def intrinsics_text(
    intrinsics: Intrinsics, path: str | os.PathLike[str], format: str | None = None
) -> str:
    """The text :func:`write_intrinsics` writes to ``path`` (in ``format``, or its suffix's)."""
    path = Path(path)
    fmt = intrinsics_format(path, format)
    if fmt == "json":
        return json.dumps(intrinsics.to_dict(), indent=2) + "\n"
    if fmt == "opencv":
        return _opencv_text(intrinsics, ".xml" if path.suffix.lower() == ".xml" else ".yaml")
    return _ros_text(intrinsics, path)


def intrinsics_format(path: str | os.PathLike[str], format: str | None = None) -> str:
    """The format intrinsics are written in under this name (``"json"``, ``"opencv"`` or
    ``"ros"``); an :class:`InputError` if the name and ``format`` do not make one."""
    path = Path(path)
    suffix = path.suffix.lower()
    fmt = format or {".json": "json", ".yaml": "opencv", ".yml": "opencv", ".xml": "opencv"}.get(
        suffix, ""
    )
    if (
        fmt == "json"
        or (fmt == "opencv" and suffix in (".yaml", ".yml", ".xml"))
        or (fmt == "ros" and suffix in (".yaml", ".yml"))
    ):
        return fmt
    raise InputError(
        f"{path}: cannot write intrinsics as {format or 'format of suffix ' + repr(suffix)}; "
        "use .json (json), .yaml/.yml/.xml (opencv) or .yaml/.yml with format='ros'"
    )


def _opencv_text(intr: Intrinsics, suffix: str) -> str:
    cv2 = require_opencv()
    fs = cv2.FileStorage(suffix, cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    fs.write("image_width", intr.image_size[0])
    fs.write("image_height", intr.image_size[1])
    fs.write("camera_matrix", intr.K)
    fs.write("distortion_coefficients", intr.dist.reshape(1, -1))
    fs.write("distortion_model", intr.model)
    if intr.rms is not None:
        fs.write("avg_reprojection_error", intr.rms)
    return str(fs.releaseAndGetString())


def _ros_text(intr: Intrinsics, path: Path) -> str:
    if intr.model not in _ROS_NAMES:
        raise InputError(
            f"{path}: ROS camera_info has no {intr.model!r} model (only plumb_bob, "
            "rational_polynomial and equidistant); write it as opencv or json"
        )

    def seq(values: npt.ArrayLike) -> str:
        return "[" + ", ".join(repr(float(v)) for v in np.ravel(values)) + "]"

    P = np.hstack([intr.K, np.zeros((3, 1))])
    return (
        f"image_width: {intr.image_size[0]}\n"
        f"image_height: {intr.image_size[1]}\n"
        f"camera_name: {re.sub(r'[^A-Za-z0-9_.-]', '_', path.stem)}\n"
        f"camera_matrix:\n  rows: 3\n  cols: 3\n  data: {seq(intr.K)}\n"
        f"distortion_model: {_ROS_NAMES[intr.model]}\n"
        f"distortion_coefficients:\n  rows: 1\n  cols: {len(intr.dist)}\n"
        f"  data: {seq(intr.dist)}\n"
        f"rectification_matrix:\n  rows: 3\n  cols: 3\n  data: {seq(np.eye(3))}\n"
        f"projection_matrix:\n  rows: 3\n  cols: 4\n  data: {seq(P)}\n"
    )


# ---------------------------------------------------------------------------------------------
# calibration


def _views(
    detections: Sequence[Detection], board: Board | str
) -> tuple[Board, list[int], list[Array], list[Array], tuple[int, int]]:
    """Checked inputs of a calibration: board, used indices, object and image points, size."""
    board = parse_board(board)
    if isinstance(board, AutoChessboard):
        spec = next((d.board for d in detections), "?")
        raise InputError(
            f"board {board.spec} has no corner counts; pass the resolved board of the "
            f"detections ({spec})"
        )
    used = [i for i, d in enumerate(detections) if d.found]
    for i in used:
        if detections[i].board != board.spec:
            raise InputError(
                f"{detections[i].name}: detected with board {detections[i].board}, not {board.spec}"
            )
    if len(used) < 3:
        raise InputError(
            f"intrinsic calibration needs at least 3 views of the board, got {len(used)} "
            f"(of {len(detections)} images)"
        )
    size = detections[used[0]].image_size
    assert size is not None  # found detections have a size
    for i in used:
        if detections[i].image_size != size:
            raise InputError(
                f"{detections[i].name}: image size {detections[i].image_size} differs from "
                f"{size} of {detections[used[0]].name}; calibrate each camera resolution alone"
            )
    obj = board.object_points
    object_points = [obj[detections[i].ids] for i in used]
    image_points = [detections[i].image_points for i in used]
    return board, used, object_points, image_points, size


#: A calibration's ``(rms, K, dist, std, per_view_rms)``.
_Calibrated = tuple[float, Array, Array, Array, Array]


def _calibrate(
    object_points: Sequence[Array], image_points: Sequence[Array], size: tuple[int, int], model: str
) -> _Calibrated:
    """OpenCV's calibration (the fisheye's: :func:`_calibrate_fisheye`):
    ``(rms, K, dist, std, per_view_rms)``."""
    if model == "equidistant":
        return _calibrate_fisheye(object_points, image_points, size)
    cv2 = require_opencv()
    flags = cv2.CALIB_RATIONAL_MODEL if model == "rational" else 0
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    rms, K, dist, _, _, std, _, per_view = cv2.calibrateCameraExtended(
        [np.asarray(p, dtype=np.float64) for p in object_points],
        [np.asarray(p, dtype=np.float64) for p in image_points],
        size,
        None,
        None,
        flags=flags,
        criteria=criteria,
    )
    n = MODELS[model]
    return float(rms), K, dist.ravel()[:n], std.ravel()[: 4 + n], per_view.ravel()


class _Bundle:
    r"""A camera of distortion ``model`` and the views' poses on the corners (an engine
    problem): global ``(fx, fy, cx, cy, *dist)``, one local pose ``T_cam_target`` per view
    (``T <- (R exp([e]), t + f)``), rows ``u_k - pi(R o_k + t)`` in pixels."""

    loss = RobustLoss()

    def __init__(self, view: IntArray, obj: Array, img: Array, model: str = "equidistant") -> None:
        self.view, self.obj, self.img, self.model = view, obj, img, model
        self.blocks = (VectorBlock(np.array([1.0] * 4 + [1e-3] * MODELS[model])),)

    def _project(self, state: State) -> tuple[Array, Array, Array, Array]:
        K, dist = split_intrinsics(state.globals[0])
        T = state.local[self.view]
        Ro = np.einsum("mij,mj->mi", T[:, :3, :3], self.obj)
        uv, Jp, Ji = project_with_jacobians(Ro + T[:, :3, 3], K, dist, self.model)
        return uv, Jp, Ji, T

    def evaluate(self, state: State) -> Evaluation:
        return Evaluation(self.img - self._project(state)[0])

    def linearize(self, state: State, evaluation: Evaluation) -> Linearization:
        _, Jp, Ji, T = self._project(state)
        dpose = np.concatenate(
            [-T[:, :3, :3] @ skew(self.obj), np.broadcast_to(np.eye(3), (len(T), 3, 3))], axis=2
        )
        return Linearization(-Ji, -(Jp @ dpose), self.view, int(self.view.max()) + 1)

    def update_noise(
        self, evaluation: Evaluation, linearization: Linearization, weights: Array
    ) -> float:
        return 0.0


def _calibrate_fisheye(
    object_points: Sequence[Array], image_points: Sequence[Array], size: tuple[int, int]
) -> tuple[float, Array, Array, Array, Array]:
    r"""The equidistant camera by maximum likelihood on the corners (Levenberg-Marquardt over the
    8 intrinsics and every view's pose, :class:`_Bundle`), from the start
    ``f = max(w, h) / pi``, the principal point at the centre, ``k = 0`` (``cv2.fisheye``'s)
    and each view's IPPE pose on its rays under it (:func:`~handeye.vision.ippe.ippe_on_rays`,
    unrefined; it takes corners beyond 90 degrees, where ``cv2.fisheye.calibrate`` stops). The
    1-sigma are those of the Gauss-Newton covariance ``sigma^2 S^-1`` (the poses marginalised)
    with ``sigma^2 = SSE / (2 m - 8 - 6 n)``. Returns ``(rms, K, dist, std, per_view_rms)``."""
    w, h = size
    f0 = max(w, h) / math.pi
    theta = np.array([f0, f0, (w - 1) / 2.0, (h - 1) / 2.0, 0.0, 0.0, 0.0, 0.0])
    K0, D0 = split_intrinsics(theta)
    poses = np.stack(
        [min(ippe_on_rays(o, u, K0, D0), key=lambda c: c.rms_px).T_cam_target
         for o, u in zip(object_points, image_points, strict=True)]
    )  # fmt: skip
    counts = [len(o) for o in object_points]
    view, obj, img = _stacked(object_points, image_points)
    problem = _Bundle(view, obj, img)
    sol = least_squares(problem, State((theta,), poses), max_iterations=200, tolerance=1e-14)
    K, dist = split_intrinsics(sol.state.globals[0])
    err = problem.evaluate(sol.state).rows
    sq = np.bincount(view, weights=np.sum(err * err, axis=1))
    m, n = len(obj), len(counts)
    sigma2 = float(np.sum(sq)) / max(2 * m - 8 - 6 * n, 1)
    std = np.sqrt(np.maximum(np.diag(covariance_of(sol.reduced.S)) * sigma2, 0.0))
    rms = math.sqrt(float(np.sum(sq)) / m)
    return rms, K, dist, std, np.sqrt(sq / np.asarray(counts))


def _stacked(
    object_points: Sequence[Array], image_points: Sequence[Array]
) -> tuple[IntArray, Array, Array]:
    """The views' corners stacked: the view of each corner, object and image points."""
    counts = [len(o) for o in object_points]
    view = np.repeat(np.arange(len(counts)), counts).astype(np.int64)
    obj = np.concatenate([np.asarray(o, dtype=np.float64).reshape(-1, 3) for o in object_points])
    img = np.concatenate([np.asarray(u, dtype=np.float64).reshape(-1, 2) for u in image_points])
    return view, obj, img


def _intrinsics_covariance(
    object_points: Sequence[Array],
    image_points: Sequence[Array],
    K: Array,
    dist: Array,
    model: str,
) -> Array:
    r"""The full covariance of ``theta = (fx, fy, cx, cy, *dist)`` of a calibration at its
    optimum ``K``, ``dist``: ``sigma^2 S^{-1}``, ``S = H_tt - sum_v H_tv H_vv^{-1} H_vt`` the
    normal equations of the corners over ``theta`` and every view's pose (:class:`_Bundle`)
    with the poses eliminated, and ``sigma^2 = SSE / (2 m - p - 6 n)``. The poses are each
    view's own PnP optimum under ``K``, ``dist`` (at the joint optimum each view's pose is its
    PnP optimum: :func:`~handeye.vision.ippe.solve_ippe`). Its diagonal is OpenCV's
    ``stdDeviationsIntrinsics`` squared (test: ``tests/test_vision_intrinsics_share.py``); the
    correlations (``fx`` with ``fy``, the principal point with the distortion) are what the
    diagonal lacks."""
    poses = np.stack(
        [min(solve_ippe(o, u, K, dist, model), key=lambda c: c.rms_px).T_cam_target
         for o, u in zip(object_points, image_points, strict=True)]
    )  # fmt: skip
    view, obj, img = _stacked(object_points, image_points)
    problem = _Bundle(view, obj, img, model)
    state = State((intrinsic_vector(K, dist),), poses)
    ev = problem.evaluate(state)
    reduced = normal_equations(problem.linearize(state, ev), ev, np.ones(len(obj)), 0.0)
    p, n = len(reduced.S), len(poses)
    sigma2 = float(np.sum(ev.rows * ev.rows)) / max(2 * len(obj) - p - 6 * n, 1)
    return covariance_of(reduced.S) * sigma2


def compare_models(
    detections: Sequence[Detection],
    board: Board | str,
    models: Sequence[str] = ("plumb_bob", "rational", "equidistant"),
    folds: int = 5,
) -> dict[str, float]:
    """Held-out reprojection RMS (pixels) of each distortion model, by k-fold cross-validation.

    The found views are dealt into ``folds`` folds (view ``i`` in fold ``i % folds``); each fold
    is predicted by the intrinsics calibrated on the others: its pose alone is fitted
    (IPPE and Levenberg-Marquardt, :func:`~handeye.vision.ippe.solve_ippe`), so the error
    measures how well the model generalises to views it was not fitted to. Needs at least
    ``folds + 2`` views. A model whose calibration fails on a fold (OpenCV's pinhole calibration
    on the views of a lens beyond 180 degrees) scores infinity.
    """
    _, _, obj, img, size = _views(detections, board)
    if len(obj) < folds + 2:
        raise InputError(
            f"cross-validation over {folds} folds needs {folds + 2} views, got {len(obj)}"
        )
    result = {}
    for model in models:
        if model not in MODELS:
            raise InputError(
                f"unknown distortion model {model!r}; expected one of {', '.join(MODELS)}"
            )
        squared, count = 0.0, 0
        for k in range(folds):
            test = [i for i in range(len(obj)) if i % folds == k]
            train = [i for i in range(len(obj)) if i % folds != k]
            try:
                _, K, dist, _, _ = _calibrate(
                    [obj[i] for i in train], [img[i] for i in train], size, model
                )
            except (InputError, require_opencv().error, np.linalg.LinAlgError):
                squared, count = math.inf, 1
                break
            for i in test:
                rms = min(c.rms_px for c in solve_ippe(obj[i], img[i], K, dist, model))
                squared += rms**2 * len(obj[i])
                count += len(obj[i])
        result[model] = math.sqrt(squared / count)
    return result


#: ``model="auto"`` tries the equidistant model when a corner is this far (degrees) from the
#: optical axis under a pinhole calibration of all views (or when that calibration fails).
WIDE_DEG = 45.0


def _wide(image_points: Sequence[Array], pinhole: _Calibrated | None) -> bool:
    """Whether the views reach :data:`WIDE_DEG` from the optical axis: the largest angle of the
    corners' rays under OpenCV's pinhole calibration of all views (plumb_bob; None when it
    failed). Within it a pinhole with polynomial distortion describes any lens a robot carries
    (and the fisheye's five held-out calibrations are not paid for); beyond it, or when that
    calibration failed, the equidistant model is a candidate of the held-out choice."""
    if pinhole is None:
        return True
    cv2 = require_opencv()
    uv = np.concatenate([np.asarray(p, dtype=np.float64).reshape(-1, 1, 2) for p in image_points])
    xy = cv2.undistortPoints(uv, pinhole[1], pinhole[2]).reshape(-1, 2)
    angle = np.degrees(np.arctan(np.hypot(xy[:, 0], xy[:, 1])))
    return not bool(np.all(angle < WIDE_DEG))


def _choose_model(held_out: dict[str, float]) -> str:
    """The model of :func:`calibrate_intrinsics`'s ``"auto"`` from the held-out RMS: plumb_bob
    unless equidistant (4 coefficients, no more freedom) is lower by ``FISHEYE_GAIN``; then
    rational (8 coefficients) only when lower than that choice by ``RATIONAL_GAIN``."""
    simple = "plumb_bob"
    if held_out.get("equidistant", math.inf) < (1.0 - FISHEYE_GAIN) * held_out["plumb_bob"]:
        simple = "equidistant"
    if held_out["rational"] < (1.0 - RATIONAL_GAIN) * held_out[simple]:
        return "rational"
    return simple


def calibrate_intrinsics(
    detections: Sequence[Detection], board: Board | str, *, model: str = "auto"
) -> Intrinsics:
    """Intrinsics from the found detections by ``cv2.calibrateCamera`` (Zhang's method and
    Levenberg-Marquardt over all views), or for ``"equidistant"`` by maximum likelihood over
    the intrinsics and the views' poses (:func:`_calibrate_fisheye`).

    Parameters
    ----------
    detections:
        Detections of one camera at one resolution (those not found are skipped); at least 3
        views.
    board:
        The board the detections were made with (resolved, not ``chessboard:auto``).
    model:
        ``"plumb_bob"`` (5 coefficients), ``"rational"`` (8), ``"equidistant"`` (the fisheye's
        4), or ``"auto"``, by the held-out RMS (:func:`compare_models`, 5 folds): plumb_bob,
        or ``"equidistant"`` when its held-out RMS is lower by more than ``FISHEYE_GAIN`` (1%;
        a wide lens picks it by evidence, a normal lens keeps the pinhole; tried only when the
        corners reach :data:`WIDE_DEG` from the axis, :func:`_wide`); then ``"rational"``
        only when its held-out RMS is lower than that choice's by more than ``RATIONAL_GAIN``
        (1%): its extra coefficients otherwise fit noise and extrapolate badly towards the
        image corners. With fewer than 7 views, ``"auto"`` is plumb_bob.

    Returns
    -------
    Intrinsics
        With ``rms``, ``per_image_rms`` (aligned with ``detections``, NaN where not used),
        ``std`` and the full ``covariance`` (:func:`_intrinsics_covariance`).
    """
    board, used, obj, img, size = _views(detections, board)
    pinhole: _Calibrated | None = None  # the pinhole fit of all views, when auto made it
    if model == "auto":
        model = "plumb_bob"
        if len(used) >= 7:
            try:
                pinhole = _calibrate(obj, img, size, "plumb_bob")
            except (InputError, require_opencv().error, np.linalg.LinAlgError):
                pinhole = None
            models: tuple[str, ...] = ("plumb_bob", "rational")
            if _wide(img, pinhole):
                models = (*models, "equidistant")
            held_out = compare_models(detections, board, models)
            logger.info("held-out RMS by model: %s", held_out)
            model = _choose_model(held_out)
    elif model not in ("plumb_bob", "rational", "equidistant"):
        raise InputError(
            f"model must be 'auto', 'plumb_bob', 'rational' or 'equidistant', got {model!r}"
        )
    calibrated = pinhole if model == "plumb_bob" else None  # else the chosen model's own
    rms, K, dist, std, per_view = calibrated or _calibrate(obj, img, size, model)
    per_image = np.full(len(detections), np.nan)
    per_image[used] = per_view
    covariance = _intrinsics_covariance(obj, img, K, dist, model)
    return Intrinsics(K, dist, size, model, rms, per_image, std, covariance)
