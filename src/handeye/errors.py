"""The exception family of handeye.

Every error the library raises on purpose is a :class:`HandEyeError`, so a caller (and the
command line) can catch the known ones at one boundary:

- :class:`InputError`: the data cannot be used as given (shapes, NaN, matrices that are not
  rotations, mismatched lengths, unknown names). The message names the offending index and value.
- :class:`MissingDependencyError`: an :class:`InputError` (and an ``ImportError``): the request
  needs an optional dependency that is not installed; the message says what to install.
- :class:`ConventionError`: an :class:`InputError` found by the convention doctor (inverted poses,
  mixed units, swapped files, quaternion order); it carries the findings and their fixes.
- :class:`DegenerateMotionError`: the data is well formed but the motions cannot determine the
  unknown transform. The message says which part is unobservable and which motion to add.
- :class:`CalibrationFailedError`: a fit was computed, but its residuals are beyond anything
  noise explains (poses paired with the wrong instants, a robot file without translations, most
  poses outliers). The message gives the reason and the figures; ``force=True`` (``--force``)
  returns the result with a warning instead.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "CalibrationFailedError",
    "ConventionError",
    "DegenerateMotionError",
    "HandEyeError",
    "InputError",
    "MissingDependencyError",
]


class HandEyeError(Exception):
    """Base class of every error raised by handeye."""


class InputError(HandEyeError, ValueError):
    """The input is malformed: wrong shape, non-finite, not a rigid transform, unknown option."""


class DegenerateMotionError(HandEyeError):
    """The motions do not determine the unknown transform (for example, parallel rotation axes).

    Attributes
    ----------
    unobservable:
        Short machine-readable names of the undetermined parts, e.g.
        ``["translation along the rotation axis"]``.
    axis:
        Unit direction (3,) of the common rotation axis in the gripper frame, when there is one.
    """

    def __init__(
        self,
        message: str,
        *,
        unobservable: list[str] | None = None,
        axis: tuple[float, float, float] | None = None,
    ) -> None:
        super().__init__(message)
        self.unobservable = list(unobservable or [])
        self.axis = axis


class CalibrationFailedError(HandEyeError):
    """The fit's residuals are beyond any plausible noise: the result would look like success.

    Attributes
    ----------
    reasons:
        One sentence per failed test, with its figures.
    figures:
        The figures judged (residual RMS in degrees and millimetres, inlier share, ...).
    """

    def __init__(
        self, message: str, *, reasons: list[str], figures: dict[str, float] | None = None
    ) -> None:
        super().__init__(message)
        self.reasons = list(reasons)
        self.figures = dict(figures or {})


class ConventionError(InputError):
    """The poses break a convention (the doctor's findings, each with its fix).

    Attributes
    ----------
    findings:
        The :class:`~handeye.diagnostics.doctor.Finding` objects.
    """

    def __init__(self, message: str, findings: list[Any]) -> None:
        super().__init__(message)
        self.findings = list(findings)


class MissingDependencyError(InputError, ImportError):
    """An optional dependency (OpenCV, rosbags, PyYAML) needed for the request is not installed."""
