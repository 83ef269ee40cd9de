r"""Two calibrations of the same rig: how far X and Y moved, and whether that exceeds what their
uncertainties explain (:func:`compare`).

The difference. In the tangent space of the reported covariances (``X <- (exp([a]) R_X, t_X +
b)``, rotations about the parent frame's axes), the change from OLD to NEW is the 12-vector

.. math::
    d = \big(\log(R_{X,new} R_{X,old}^T),\; t_{X,new} - t_{X,old},\;
             \log(R_{Y,new} R_{Y,old}^T),\; t_{Y,new} - t_{Y,old}\big).

The test. Two independent calibrations of an unchanged rig give ``d ~ N(0, C_old + C_new)`` to
first order, so ``chi2 = d^T (C_old + C_new)^+ d`` follows a chi-square law with ``k`` degrees of
freedom, ``k`` the rank of ``C_old + C_new`` on the components both calibrations determine (a
part the motions leave undetermined, NaN in a covariance, is left out). The p-value is
``P(chi2_k > chi2)``; the rig "moved" when ``p < alpha`` (default 5%). Each of X and Y is also
tested alone (its 6 components), and reported as the equivalent normal deviate ``z`` with the
same two-sided p-value ("the camera moved by 1.2 mm, 4.1 sigma").

The covariances. From a :class:`~handeye.result.Calibration` of ``auto``: the full 12 x 12
covariance of (X, Y), the inverse information at the estimate
(:func:`handeye.estimation.likelihood.information`, the true poses marginalised), its X and Y
blocks taken to the reported ones by a congruence ``C' = A C A^T`` (``A = blockdiag(A_X,
A_Y)``, ``A_b = R_b^{1/2} L_b^{-1/2}`` with ``R_b`` reported and ``L_b`` linearised: the
jackknife's blocks when that is what the result reports, the linearised correlations between
X and Y). From a result file: its ``covariance`` (12 x 12, written by ``handeye calibrate``),
else the per-axis 1-sigma ``std_rotation_deg`` and ``std_translation_mm`` alone (no
correlations: the test is then approximate, and said so in ``notes``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.geometry import rotvec_from_matrix
from handeye.result import Calibration

__all__ = [
    "COVARIANCE_PARAMETERS",
    "Change",
    "Comparison",
    "compare",
    "covariance_12",
    "covariance_dict",
]

Array = NDArray[np.float64]

#: The order of the 12 parameters of a ``covariance`` matrix (radians, metres).
COVARIANCE_PARAMETERS = (
    "X.rx", "X.ry", "X.rz", "X.tx", "X.ty", "X.tz",
    "Y.rx", "Y.ry", "Y.rz", "Y.tx", "Y.ty", "Y.tz",
)  # fmt: skip


@dataclass(frozen=True)
class _Side:
    """What :func:`compare` needs of one calibration."""

    name: str
    setup: str
    X: Array
    Y: Array
    frames: tuple[tuple[str, str], tuple[str, str]]
    covariance: Array  # (12, 12), NaN rows/columns for undetermined components
    full: bool  # correlations known


@dataclass(frozen=True)
class Change:
    """The change of one transform (or of both, ``which="X and Y"``): its rotation (degrees) and
    translation (millimetres, the vector and its norm), the chi-square ``statistic`` over its
    ``dof`` determined components, the ``p_value`` and the equivalent normal deviate
    ``sigma`` (two-sided)."""

    which: str
    rotation_deg: float
    translation_mm: float
    translation_mm_xyz: tuple[float, float, float]
    statistic: float
    dof: int
    p_value: float
    sigma: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "rotation_deg": self.rotation_deg,
            "translation_mm": self.translation_mm,
            "translation_mm_xyz": list(self.translation_mm_xyz),
            "statistic": self.statistic,
            "dof": self.dof,
            "p_value": self.p_value,
            "sigma": self.sigma,
        }


@dataclass(frozen=True)
class Comparison:
    """The result of :func:`compare`: the joint test over X and Y (``total``), each transform's
    own (``X``, ``Y``), the level ``alpha``, whether the rig ``moved`` (``total.p_value <
    alpha``), which transform holds the camera, and ``notes`` (approximations made)."""

    setup: str
    total: Change
    X: Change
    Y: Change
    alpha: float
    camera: str
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def moved(self) -> bool:
        return bool(self.total.p_value < self.alpha)

    def summary(self) -> str:
        """One line: what moved, by how much, how many sigma, the verdict."""
        other = "Y" if self.camera == "X" else "X"
        parts = []
        for key, what in ((self.camera, "camera"), (other, "target")):
            c: Change = getattr(self, key)
            parts.append(
                f"the {what} ({key}) moved by {c.translation_mm:.2f} mm and "
                f"{c.rotation_deg:.3f} deg, {c.sigma:.1f} sigma (p = {c.p_value:.2g})"
            )
        verdict = (
            f"MOVED: the difference exceeds the uncertainties (chi2 = {self.total.statistic:.1f}, "
            f"{self.total.dof} dof, p = {self.total.p_value:.2g} < {self.alpha:g})"
            if self.moved
            else (
                f"same rig: the difference is within the uncertainties (chi2 = "
                f"{self.total.statistic:.1f}, {self.total.dof} dof, p = {self.total.p_value:.2g})"
            )
        )
        return "; ".join(parts) + ". " + verdict

    def to_dict(self) -> dict[str, Any]:
        return {
            "setup": self.setup,
            "moved": self.moved,
            "alpha": self.alpha,
            "camera": self.camera,
            "total": self.total.to_dict(),
            "X": self.X.to_dict(),
            "Y": self.Y.to_dict(),
            "notes": list(self.notes),
        }


# --------------------------------------------------------------------------------------------
# the covariances


def _sqrt_psd(C: Array, inverse: bool = False) -> Array:
    """Symmetric square root of a PSD matrix (or the pseudo-inverse of it)."""
    w, V = np.linalg.eigh(0.5 * (C + C.T))
    keep = w > 1e-12 * max(float(w[-1]), 1e-300)
    r = np.where(keep, np.sqrt(np.where(keep, w, 1.0)), 0.0)
    if inverse:
        r = np.where(keep, 1.0 / np.where(keep, r, 1.0), 0.0)
    return np.asarray((V * r) @ V.T, dtype=np.float64)


def covariance_12(calibration: Calibration) -> tuple[Array, bool]:
    """The 12 x 12 covariance of (X, Y) of a calibration (module docstring) and whether its
    correlations between X and Y are known (False: block-diagonal from ``covariance_X`` and
    ``covariance_Y``). NaN marks the undetermined components.

    Raises
    ------
    InputError
        When the calibration has no uncertainty (a closed-form method).
    """
    from handeye.estimation.engine import covariance_of
    from handeye.estimation.likelihood import information

    cx, cy = calibration.covariance_X, calibration.covariance_Y
    if cx is None or cy is None:
        raise InputError(
            f"a calibration of method {calibration.method!r} has no uncertainty; compare needs "
            "the covariance of X and Y: calibrate with method 'auto'"
        )
    reported = np.zeros((12, 12))
    reported[:6, :6], reported[6:, 6:] = cx, cy
    bad = np.isnan(np.diag(reported))
    G, C, noise = calibration.T_base_gripper, calibration.T_cam_target, calibration.noise
    if G is None or C is None or noise is None:
        return np.where(np.isnan(reported), 0.0, reported) + _nan_rows(bad), False
    keep = calibration.inliers
    S = information(
        G[keep], C[keep], calibration.X, calibration.Y, setup=calibration.setup, noise=noise.model
    )
    L = covariance_of(S)
    A = np.zeros((12, 12))
    for b in (slice(0, 6), slice(6, 12)):
        R_b = np.where(np.isnan(reported[b, b]), 0.0, reported[b, b])
        A[b, b] = _sqrt_psd(R_b) @ _sqrt_psd(L[b, b], inverse=True)
    return A @ L @ A.T + _nan_rows(bad), True


def _nan_rows(bad: NDArray[np.bool_]) -> Array:
    """Zeros, with NaN on the rows and columns of the undetermined components."""
    out = np.zeros((12, 12))
    out[bad, :] = np.nan
    out[:, bad] = np.nan
    return out


def covariance_dict(calibration: Any) -> dict[str, Any]:
    """The ``covariance`` key of a result file (written by ``handeye calibrate``): the 12 x 12
    covariance of (X, Y) of :func:`covariance_12` in radians and metres, the parameters' order,
    and whether the correlations between X and Y are known; ``{}`` when there is no
    uncertainty (a closed form) or the result is not a pose calibration."""
    if not isinstance(calibration, Calibration) or calibration.covariance_X is None:
        return {}
    C, full = covariance_12(calibration)
    kind = calibration.uncertainty.kind if calibration.uncertainty is not None else None
    return {
        "covariance": {
            "parameters": list(COVARIANCE_PARAMETERS),
            "units": "rad, m",
            "kind": kind,
            "correlations": "full" if full else "within X and within Y",
            "matrix": [[None if np.isnan(v) else float(v) for v in row] for row in C],
        }
    }


# --------------------------------------------------------------------------------------------
# the two sides


def _side(value: Calibration | Mapping[str, Any], name: str) -> _Side:
    if isinstance(value, Calibration):
        C, full = covariance_12(value)
        frames = (value.frames.of_X(value.setup), value.frames.of_Y(value.setup))
        return _Side(name, value.setup, value.X, value.Y, frames, C, full)
    if hasattr(value, "calibration") and isinstance(value.calibration, Calibration):
        return _side(value.calibration, name)  # an image calibration: its pose-level part
    if isinstance(value, Mapping):
        return _side_from_dict(value, name)
    raise InputError(
        f"{name}: expected a Calibration or a result (dict); got {type(value).__name__}"
    )


def _matrix(value: Any, shape: tuple[int, int], where: str) -> Array:
    try:
        arr = np.array(
            [[np.nan if v is None else float(v) for v in row] for row in value], dtype=np.float64
        )
    except (TypeError, ValueError):
        raise InputError(f"{where}: expected a {shape[0]}x{shape[1]} list of numbers") from None
    if arr.shape != shape:
        raise InputError(f"{where}: expected a {shape[0]}x{shape[1]} matrix; got {arr.shape}")
    return arr


def _transform(d: Mapping[str, Any], key: str, name: str) -> tuple[Array, tuple[str, str]]:
    from handeye.validation import check_transforms

    part = d.get(key)
    if not isinstance(part, Mapping) or "matrix" not in part:
        raise InputError(f"{name}: not a handeye result (no '{key}.matrix')")
    T = _matrix(part["matrix"], (4, 4), f"{name}: {key}.matrix")
    check_transforms(T[None], f"{name}: {key}.matrix")
    return T, (str(part.get("parent", "?")), str(part.get("child", "?")))


def _diagonal(part: Mapping[str, Any], key: str, name: str) -> Array:
    rot, trans = part.get("std_rotation_deg"), part.get("std_translation_mm")
    if rot is None or trans is None:
        raise InputError(
            f"{name}: {key} has no uncertainty (std_rotation_deg/std_translation_mm are null: "
            "a closed-form method); compare needs the uncertainty of X and Y: calibrate with "
            "method 'auto'"
        )
    values: list[float] = []
    for v, unit in ((rot, np.pi / 180.0), (trans, 1e-3)):
        if not isinstance(v, list) or len(v) != 3:
            raise InputError(f"{name}: {key} 1-sigma must be lists of 3 numbers")
        values.extend(np.nan if x is None else float(x) * unit for x in v)
    return np.diag(np.square(np.array(values)))


def _side_from_dict(d: Mapping[str, Any], name: str) -> _Side:
    setup = d.get("setup")
    if setup not in ("eye-in-hand", "eye-to-hand"):
        raise InputError(f"{name}: not a handeye result (setup is {setup!r})")
    X, fx = _transform(d, "X", name)
    Y, fy = _transform(d, "Y", name)
    cov = d.get("covariance")
    if isinstance(cov, Mapping) and "matrix" in cov:
        C = _matrix(cov["matrix"], (12, 12), f"{name}: covariance.matrix")
        full = cov.get("correlations", "full") == "full"
    else:
        C = np.zeros((12, 12))
        C[:6, :6] = _diagonal(d["X"], "X", name)
        C[6:, 6:] = _diagonal(d["Y"], "Y", name)
        bad = np.isnan(np.diag(C))
        C = np.where(np.isnan(C), 0.0, C) + _nan_rows(bad)
        full = False
    return _Side(name, str(setup), X, Y, (fx, fy), C, full)


# --------------------------------------------------------------------------------------------
# the test


def _change(which: str, d: Array, C: Array, index: slice) -> Change:
    from scipy import stats

    dd, CC = d[index], C[index, index]
    ok = ~np.isnan(np.diag(CC))
    dd, CC = dd[ok], CC[np.ix_(ok, ok)]
    if len(dd):
        s = np.sqrt(np.maximum(np.diag(CC), 1e-300))
        w, V = np.linalg.eigh(CC / np.outer(s, s))
        keep = w > 1e-9 * max(float(w[-1]), 1e-300)
        z = V[:, keep].T @ (dd / s)
        statistic, dof = float(np.sum(z**2 / w[keep])), int(keep.sum())
    else:
        statistic, dof = 0.0, 0
    p = float(stats.chi2.sf(statistic, dof)) if dof else 1.0
    full = d[index]
    rot = [full[i : i + 3] for i in range(0, len(full), 6)]
    trans = [full[i + 3 : i + 6] for i in range(0, len(full), 6)]
    t = trans[0] if len(trans) == 1 else np.zeros(3)
    return Change(
        which=which,
        rotation_deg=float(np.degrees(max(np.linalg.norm(r) for r in rot))),
        translation_mm=float(1e3 * max(np.linalg.norm(v) for v in trans)),
        translation_mm_xyz=(float(1e3 * t[0]), float(1e3 * t[1]), float(1e3 * t[2])),
        statistic=statistic,
        dof=dof,
        p_value=p,
        sigma=float(stats.norm.isf(p / 2.0)) if p > 0 else float("inf"),
    )


def _check_same_rig(a: _Side, b: _Side) -> None:
    if a.setup != b.setup:
        raise InputError(
            f"{a.name} is {a.setup} and {b.name} is {b.setup}: not calibrations of the same rig"
        )
    if a.frames != b.frames:
        raise InputError(
            f"{a.name} and {b.name} name different frames (X {a.frames[0]} vs {b.frames[0]}, "
            f"Y {a.frames[1]} vs {b.frames[1]}): not calibrations of the same rig"
        )


def compare(
    old: Calibration | Mapping[str, Any],
    new: Calibration | Mapping[str, Any],
    *,
    alpha: float = 0.05,
) -> Comparison:
    r"""Whether a rig changed between two calibrations of it (module docstring).

    Parameters
    ----------
    old, new:
        :class:`~handeye.result.Calibration` objects (of ``auto``: they carry their
        uncertainty), or results read back from JSON/YAML (dicts of the JSON contract).
    alpha:
        The level of the test: the rig is said to have moved when ``p < alpha``.

    Returns
    -------
    Comparison
        ``moved``, the joint test and each transform's change (rotation in degrees,
        translation in millimetres, chi-square, p-value, sigma).

    Raises
    ------
    InputError
        For values that are not results, results without uncertainty, different setups or
        frame names.

    Examples
    --------
    >>> import handeye
    >>> from handeye.sim import simulate
    >>> d = simulate(24, rng=0)
    >>> old = handeye.calibrate(d.T_base_gripper[:12], d.T_cam_target[:12])
    >>> new = handeye.calibrate(d.T_base_gripper[12:], d.T_cam_target[12:])
    >>> handeye.compare(old, new).moved
    False
    """
    if not (0.0 < alpha < 1.0):
        raise InputError(f"alpha must be between 0 and 1; got {alpha}")
    a, b = _side(old, "OLD"), _side(new, "NEW")
    _check_same_rig(a, b)
    d = np.concatenate(
        [
            rotvec_from_matrix(b.X[:3, :3] @ a.X[:3, :3].T),
            b.X[:3, 3] - a.X[:3, 3],
            rotvec_from_matrix(b.Y[:3, :3] @ a.Y[:3, :3].T),
            b.Y[:3, 3] - a.Y[:3, 3],
        ]
    )
    C = a.covariance + b.covariance
    notes = []
    for side in (a, b):
        if not side.full:
            notes.append(
                f"{side.name}: no correlations between X and Y (or between the axes) known; "
                "the test is approximate"
            )
    undetermined = [COVARIANCE_PARAMETERS[i] for i in np.flatnonzero(np.isnan(np.diag(C)))]
    if undetermined:
        notes.append(f"left out (not determined by the motions): {', '.join(undetermined)}")
    return Comparison(
        setup=a.setup,
        total=_change("X and Y", d, C, slice(0, 12)),
        X=_change("X", d, C, slice(0, 6)),
        Y=_change("Y", d, C, slice(6, 12)),
        alpha=float(alpha),
        camera="X" if a.setup == "eye-in-hand" else "Y",
        notes=tuple(notes),
    )
