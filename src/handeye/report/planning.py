"""The report's hint on the next pose: which direction of X is known worst and which pose would
improve it most (:func:`handeye.planning.next_pose_hint`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from handeye.errors import HandEyeError
from handeye.report.markup import esc
from handeye.result import CalibrationResult

__all__ = ["axis_words", "planning_hint"]


def axis_words(axis: NDArray[np.float64]) -> str:
    """``"y"`` (or ``"-y"``) for a unit vector within 25 degrees of a frame axis, else the
    vector rounded."""
    k = int(np.argmax(np.abs(axis)))
    if abs(axis[k]) >= np.cos(np.radians(25.0)):
        return ("-" if axis[k] < 0 else "") + "xyz"[k]
    return "[" + ", ".join(f"{v:.2f}" for v in axis) + "]"


def planning_hint(result: CalibrationResult) -> list[tuple[str, str]]:
    """The title and detail (HTML) of the report's item on the next pose: "the weakest
    direction of X is rotation about y (0.12 deg); a pose tilted 25 deg about x from pose 7
    would reduce it by 48%"; none without a covariance (a closed form), for image calibrations
    (whose 1-sigma are the corners') or when no candidate fits."""
    from handeye.planning import next_pose_hint

    cal = result.calibration
    if cal.method != "auto" or result.corner_refinement is not None:
        return []
    try:
        hint = next_pose_hint(cal)
    except (HandEyeError, np.linalg.LinAlgError):
        return []
    if hint is None or hint.reduction <= 0.05:
        return []
    unit = "deg" if hint.kind == "rotation" else "mm"
    about = "about" if hint.kind == "rotation" else "along"
    words = (
        f"the weakest direction of X is {hint.kind} {about} {axis_words(hint.axis)} "
        f"(1\u03c3 {hint.sigma_before:.3g} {unit}); a pose tilted {hint.tilt_deg:.0f} deg about "
        f"{axis_words(hint.tilt_axis)} from pose {hint.from_pose} would reduce it by "
        f"{100 * hint.reduction:.0f}% (to {hint.sigma_after:.3g} {unit})"
    )
    t = 1e3 * hint.T_base_gripper[:3, 3]
    detail = esc(
        f"{words[0].upper()}{words[1:]}. Axes in the gripper frame; the pose's flange position "
        f"in the base frame: [{t[0]:.0f}, {t[1]:.0f}, {t[2]:.0f}] mm. For a whole set of next "
        "poses: handeye plan --robot ... --camera ... --poses N -o next_poses.csv."
    )
    return [(f"Next pose: {words}", detail)]
