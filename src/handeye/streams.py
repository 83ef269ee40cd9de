r"""Continuous streams: a robot stream and a camera stream on two clocks, aligned in time,
reduced to keyframes and calibrated (``calibrate(..., time_offset=...)``).

Pipeline (:func:`calibrate_streams`):

1. **The door.** Each stream checked on its own: stamps finite and strictly increasing,
   transforms rigid (printed rotations repaired, as :meth:`Poses.checked
   <handeye.poses.Poses.checked>`).
2. **The offset** ``dt`` (robot clock minus camera clock; see
   :mod:`handeye.estimation.time_offset` for the sign): given in seconds, or ``"auto"``: the
   cross-correlation of the two angular speeds within the search range, then keyframes at that
   offset calibrated for a start (X, Y), then maximum likelihood over X, Y and ``dt`` on every
   camera sample the robot stream covers (:func:`~handeye.estimation.time_offset.fit_time_offset`),
   with its 1-sigma.
3. **Interpolation.** The robot stream at ``t_i + dt`` for each camera stamp ``t_i``
   (:class:`~handeye.geometry.interpolation.PoseTrajectory`), never across a gap longer than
   ``max_gap`` (default :data:`GAP_PERIODS` median robot periods: up to three lost samples in a
   row are bridged); camera samples outside the robot stream or in a gap are left out and
   counted.
4. **Keyframes** (:func:`handeye.keyframes.select_keyframes`): slow, diverse samples, chosen on
   the camera's poses and speeds (so the same whatever the offset).
5. **Calibration** of the keyframes by the pose pipeline; the result carries a
   :class:`~handeye.records.TimeAlignment` record (``time_offset_s``, ``time_offset_std_s`` and
   ``time_alignment`` in the JSON).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.estimation.time_offset import (
    DEFAULT_SEARCH_S,
    CoarseOffset,
    OffsetFit,
    angular_speed_curve,
    coarse_time_offset,
    fit_time_offset,
)
from handeye.geometry.interpolation import PoseTrajectory
from handeye.keyframes import (
    DEFAULT_KEYFRAMES,
    KeyframeSelection,
    sample_angular_speeds,
    select_keyframes,
)
from handeye.poses import Poses, check_setup
from handeye.records import TimeAlignment
from handeye.result import Calibration
from handeye.validation import REPAIR_ATOL, check_transforms, nearest_rotations

__all__ = [
    "GAP_PERIODS",
    "Stream",
    "StreamOptions",
    "TimeOffset",
    "calibrate_streams",
    "check_time_offset",
]

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]
IntArray = NDArray[np.int64]
TimeOffset = Literal["auto"] | float
#: Default ``max_gap``: this many median periods of the robot stream.
GAP_PERIODS = 4.0
#: The robot stream is smoothed (:class:`~handeye.geometry.interpolation.PoseTrajectory`) with a
#: Gaussian kernel of this many median periods, and at least :data:`SMOOTHING_FLOOR_S` seconds.
SMOOTHING_PERIODS = 1.5
SMOOTHING_FLOOR_S = 0.005


@dataclass(frozen=True)
class StreamOptions:
    """Options of a stream calibration: the offset's search range (seconds either side of 0),
    the longest robot gap to interpolate across (seconds; default :data:`GAP_PERIODS` robot
    periods), the keyframes wanted, and their camera speed limit (deg/s; default the median
    speed)."""

    search_range_s: float = DEFAULT_SEARCH_S
    max_gap_s: float | None = None
    keyframes: int = DEFAULT_KEYFRAMES
    max_speed_deg_s: float | None = None

    def checked(self) -> StreamOptions:
        for name in ("search_range_s", "max_gap_s", "max_speed_deg_s"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise InputError(f"stream option {name} must be a positive number, got {value!r}")
        if int(self.keyframes) != self.keyframes or self.keyframes < 3:
            raise InputError(
                f"stream option keyframes must be an integer >= 3, got {self.keyframes}"
            )
        return self


@dataclass(frozen=True)
class Stream:
    """Stamped poses of one device, checked: ``stamps`` (n,) seconds, strictly increasing,
    ``poses`` (n, 4, 4), the ``name`` that messages use, the repairs made."""

    stamps: Array
    poses: Array
    name: str
    repairs: tuple[str, ...] = ()

    @classmethod
    def checked(cls, stamps: npt.ArrayLike, poses: npt.ArrayLike, name: str) -> Stream:
        """InputError naming ``name`` and the index for a bad shape, a non-finite or
        non-increasing stamp, fewer than 3 samples or a transform that is not rigid."""
        T = check_transforms(poses, name, rotation_atol=REPAIR_ATOL)
        T, repair = nearest_rotations(T, name)
        try:
            s = np.asarray(stamps, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{name} stamps are not numbers: {exc}") from None
        if s.shape != (len(T),):
            raise InputError(f"{name} stamps must have shape ({len(T)},); got {s.shape}")
        if len(s) < 3:
            raise InputError(f"the {name} stream needs at least 3 samples, got {len(s)}")
        bad = np.flatnonzero(~np.isfinite(s))
        if bad.size:
            raise InputError(f"{name} stamps[{bad[0]}] is not finite: {s[bad[0]]}")
        steps = np.diff(s)
        if (steps <= 0).any():
            i = int(np.argmax(steps <= 0))
            raise InputError(
                f"{name} stamps must be strictly increasing: stamps[{i + 1}] = {s[i + 1]:.9g} "
                f"follows stamps[{i}] = {s[i]:.9g}"
            )
        return cls(s, T, name, (repair,) if repair else ())

    def span_text(self, shift: float = 0.0) -> str:
        return f"[{self.stamps[0] + shift:.3f}, {self.stamps[-1] + shift:.3f}] s"


def check_time_offset(value: Any) -> TimeOffset:
    """``"auto"`` or a finite number of seconds (InputError otherwise)."""
    if isinstance(value, str):
        if value == "auto":
            return "auto"
        raise InputError(f"time_offset must be 'auto' or a number of seconds, got {value!r}")
    try:
        seconds = float(value)
    except (TypeError, ValueError):
        raise InputError(
            f"time_offset must be 'auto' or a number of seconds, got {value!r}"
        ) from None
    if not np.isfinite(seconds):
        raise InputError(f"time_offset must be a finite number of seconds, got {value!r}")
    return seconds


@dataclass(frozen=True)
class _Aligned:
    """The camera samples the robot stream covers at offset ``dt``: their mask, the robot
    poses there, and how many fell outside the robot's span or in its gaps."""

    dt: float
    mask: Mask
    G: Array
    outside: int
    in_gaps: int


def _aligned(robot: PoseTrajectory, camera: Stream, dt: float, max_gap: float) -> _Aligned:
    t = camera.stamps + dt
    inside = robot.valid(t)
    mask = robot.valid(t, max_gap)
    return _Aligned(dt, mask, robot.at(t[mask]), int((~inside).sum()), int((inside & ~mask).sum()))


def _longest_gap(robot: Stream) -> str:
    steps = np.diff(robot.stamps)
    i = int(np.argmax(steps))
    return f"the longest gap of the robot stream is {steps[i]:.3g} s, at {robot.stamps[i]:.3f} s"


def _check_aligned(aligned: _Aligned, robot: Stream, camera: Stream, max_gap: float) -> None:
    if aligned.mask.sum() >= 3:
        return
    raise InputError(
        f"only {int(aligned.mask.sum())} of {len(camera.stamps)} camera samples fall inside the "
        f"robot stream at the time offset {aligned.dt:+.6g} s (robot {robot.span_text()}, "
        f"camera {camera.span_text(aligned.dt)} on the robot clock; {aligned.outside} outside "
        f"its span, {aligned.in_gaps} in gaps longer than max_gap {max_gap:.3g} s; "
        f"{_longest_gap(robot)}): do the streams overlap in time, on the same clock?"
    )


def _keyframes(
    aligned: _Aligned, camera: Stream, speeds: Array, options: StreamOptions
) -> tuple[IntArray, KeyframeSelection]:
    """Keyframe indices into the camera stream, and the selection."""
    index = np.flatnonzero(aligned.mask)
    max_speed = None if options.max_speed_deg_s is None else np.radians(options.max_speed_deg_s)
    # chosen on the camera's own poses: the same keyframes whatever the offset (only the mask of
    # aligned samples depends on it)
    selection = select_keyframes(
        camera.poses[index], speeds[index], count=int(options.keyframes), max_speed=max_speed
    )
    return index[selection.index], selection


def _gauge(calibration: Calibration) -> Array | None:
    """The gauge of a degenerate motion, as the ``auto`` pipeline holds it."""
    obs = calibration.observability
    if obs is None or not obs.rank_deficiency or obs.axis is None:
        return None
    fixed = np.zeros((obs.rank_deficiency, 12))
    fixed[0, 3:6] = obs.axis
    if obs.rank_deficiency > 1:
        fixed[1, 0:3] = obs.axis
    return fixed


def _refined(
    robot: PoseTrajectory,
    camera: Stream,
    coarse: CoarseOffset,
    start: Calibration,
    setup: str,
    max_gap: float,
    noise: Any,
) -> OffsetFit:
    """Maximum likelihood over X, Y and ``dt`` on every camera sample that stays inside the
    robot stream within two speed steps of the coarse offset."""
    margin = 2.0 * coarse.step_s
    t = camera.stamps + coarse.offset_s
    usable = robot.valid(t - margin, max_gap) & robot.valid(t + margin, max_gap)
    usable &= robot.valid(t, max_gap)
    if usable.sum() < 3:
        raise InputError(
            f"fewer than 3 camera samples stay inside the robot stream near the offset "
            f"{coarse.offset_s:+.4f} s: the streams hardly overlap in time"
        )
    return fit_time_offset(
        robot,
        camera.stamps[usable],
        camera.poses[usable],
        start.X,
        start.Y,
        coarse.offset_s,
        setup=setup,
        noise=noise,
        fixed=_gauge(start),
    )


def calibrate_streams(
    robot: Stream,
    camera: Stream,
    *,
    setup: str,
    time_offset: TimeOffset,
    calibrate_poses: Callable[..., Calibration],
    options: StreamOptions | None = None,
    **calibration_options: Any,
) -> Calibration:
    """Calibrate from a robot stream and a camera stream (module docstring).

    ``calibrate_poses`` is the pose pipeline (:func:`handeye.calibration.calibrate_poses`),
    called on the keyframes with ``calibration_options`` (method, frames, noise, loss, ...).

    Raises
    ------
    InputError
        The streams do not overlap in time (at the offset given, or within the search range);
        their motion is too weak to tell the offset; fewer than 3 camera samples are left once
        those outside the robot stream or in its gaps longer than ``max_gap`` are left out
        (the message names the longest gap and where it is).
    """
    setup = check_setup(setup)
    offset = check_time_offset(time_offset)
    opts = (options or StreamOptions()).checked()
    period = float(np.median(np.diff(robot.stamps)))
    smoothing = max(SMOOTHING_PERIODS * period, SMOOTHING_FLOOR_S)
    trajectory = PoseTrajectory(robot.stamps, robot.poses, smoothing=smoothing)
    max_gap = opts.max_gap_s or GAP_PERIODS * period
    speeds = sample_angular_speeds(camera.stamps, camera.poses)
    repairs = (*robot.repairs, *camera.repairs)

    def run(dt: float) -> tuple[Calibration, _Aligned, IntArray, KeyframeSelection]:
        aligned = _aligned(trajectory, camera, dt, max_gap)
        _check_aligned(aligned, robot, camera, max_gap)
        index, selection = _keyframes(aligned, camera, speeds, opts)
        G = trajectory.at(camera.stamps[index] + dt)
        poses = Poses(G, camera.poses[index], setup, repairs)
        return calibrate_poses(poses, **calibration_options), aligned, index, selection

    coarse: CoarseOffset | None = None
    fit: OffsetFit | None = None
    used = 0
    if offset == "auto":
        camera_trajectory = PoseTrajectory(camera.stamps, camera.poses)
        coarse = coarse_time_offset(
            trajectory, camera_trajectory, search_s=opts.search_range_s, robot_max_gap=max_gap
        )
        start, *_ = run(coarse.offset_s)
        fit = _refined(
            trajectory, camera, coarse, start, setup, max_gap, calibration_options.get("noise")
        )
        used = int(fit.inliers.sum())
        dt = fit.time_offset_s
    else:
        dt = float(offset)
    calibration, aligned, index, selection = run(dt)
    record = _record(
        robot, camera, trajectory, coarse, fit, aligned, index, selection, used, max_gap
    )
    record = replace(
        record,
        samples={**record.samples, "max_gap_s": max_gap},
        search_range_s=None if coarse is None else opts.search_range_s,
    )
    warnings = _stream_warnings(fit, aligned, camera)
    return replace(calibration.with_warnings(*warnings), time_alignment=record)


def _stream_warnings(fit: OffsetFit | None, aligned: _Aligned, camera: Stream) -> list[str]:
    warnings = []
    left = aligned.outside + aligned.in_gaps
    if left:
        warnings.append(
            f"{left} of {len(camera.stamps)} camera samples were left out: {aligned.outside} "
            f"outside the robot stream, {aligned.in_gaps} in its gaps"
        )
    if fit is not None and not fit.converged:
        warnings.append(f"the time offset fit did not converge: {fit.message}")
    if fit is not None and fit.std_s is None:
        warnings.append("the data does not determine the time offset's uncertainty")
    return warnings


def _record(
    robot: Stream,
    camera: Stream,
    trajectory: PoseTrajectory,
    coarse: CoarseOffset | None,
    fit: OffsetFit | None,
    aligned: _Aligned,
    index: IntArray,
    selection: KeyframeSelection,
    used: int,
    max_gap: float,
) -> TimeAlignment:
    if coarse is None:  # the speed curves for the report, as the coarse estimate draws them
        step = max(float(np.median(trajectory.intervals)), float(np.median(np.diff(camera.stamps))))
        rc = angular_speed_curve(trajectory, step, step / 4.0, max_gap)
        cc = angular_speed_curve(PoseTrajectory(camera.stamps, camera.poses), step, step / 4.0)
        lags = correlations = np.zeros(0)
    else:
        rc, cc, lags, correlations = coarse.robot, coarse.camera, coarse.lags, coarse.correlations
    samples: dict[str, int | float] = {
        "robot": len(robot.stamps),
        "camera": len(camera.stamps),
        "aligned": int(aligned.mask.sum()),
        "outside_robot_stream": aligned.outside,
        "in_robot_gaps": aligned.in_gaps,
    }
    if fit is not None:
        samples["used_for_offset"] = used
    return TimeAlignment(
        mode="auto" if fit is not None else "given",
        time_offset_s=float(aligned.dt),
        time_offset_std_s=None if fit is None else fit.std_s,
        samples=samples,
        keyframes=selection.to_dict(),
        keyframe_stamps=camera.stamps[index],
        coarse_offset_s=None if coarse is None else coarse.offset_s,
        correlation=None if coarse is None else coarse.correlation,
        timeline={
            "robot_times": rc.times,
            "robot_speed": rc.speed,
            "camera_times": cc.times,
            "camera_speed": cc.speed,
            "lags": lags,
            "correlations": correlations,
        },
    )
