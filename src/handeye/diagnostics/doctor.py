r"""The convention doctor: the mistakes users make most, detected from the data alone.

Every test rests on something the correct data must satisfy whatever X is:

- **quaternion order** (files only): by the screw congruence theorem (eq. 15) each motion rotates
  by the same angle on the robot and the camera side. Quaternions read in the wrong order
  (``xyzw`` as ``wxyz``) scramble the rotations, and the angles stop matching; re-reading the file
  in the other order makes them match again.
- **inverted poses and swapped files**: relative rotation angles do not change when absolute poses
  are inverted (``angle(R_i^T R_j) = angle(R_i R_j^T)``), but a common ``R_X`` exists only for the
  right convention: ``R_A R_X = R_X R_B`` for every motion. The rotation-only least squares
  ``min sum |q_A q_X - q_X q_B|^2`` (a 4x4 eigenproblem) is solved for the data as given, with the
  robot poses inverted, with the camera poses inverted, and with both inverted; a hypothesis that
  fits at least ``RATIO`` times better than the data as given is a finding. Both inverted is the
  same, to the equations, as the robot and camera files swapped: it is reported as
  ``files-swapped``. Camera poses inverted is the same as the other setup (eye-in-hand vs
  eye-to-hand): the message says both.
- **units**: with R_X fixed, the translation equations ``(R_A - I) t_X = s R_X t_B - t_A`` are
  linear in ``t_X`` and a scale ``s`` between the robot's and the camera's translations, which
  must be 1. (``s`` is the ratio of the screw pitches of matched motions, generalised to motions
  without pitch.) A scale far from 1 is a finding, reported as the estimated factor, named when it
  is a common one (1000: millimetres vs metres; 25.4: inches vs millimetres...).

Each finding has a stable ``code`` (``quaternion-order``, ``robot-inverted``, ``camera-inverted``,
``files-swapped``, ``units-mismatch``), the evidence, and the fix.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from handeye.errors import ConventionError
from handeye.estimation.noise import NOISE_POSES
from handeye.estimation.robust import (
    MAX_SCORED_POSES,
    MAX_SCREEN_PAIRS,
    congruence_outliers,
    screening_pairs,
)
from handeye.geometry import (
    quat_conjugate,
    quat_left_matrix,
    quat_multiply,
    quat_right_matrix,
    screw_congruence_dualquat,
    transform_inverse,
)
from handeye.motions import PoseMotions, camera_chain
from handeye.solvers.daniilidis import DEGENERATE_SPREAD, axis_spread

__all__ = [
    "CODES",
    "Diagnosis",
    "Finding",
    "apply_fixes",
    "convention_error",
    "diagnose",
    "fix_text",
]

Array = NDArray[np.float64]

CODES = ("quaternion-order", "robot-inverted", "camera-inverted", "files-swapped", "units-mismatch")
#: An alternative convention must fit this many times better than the data as given ...
RATIO = 5.0
#: ... and the data as given must be off by at least this much (radians, RMS), so that correct
#: data, however noisy, has no finding.
FLOOR = np.radians(0.5)
#: The scale between robot and camera translations is a finding beyond this factor either way.
SCALE_TOLERANCE = 1.25
#: ... when it is a common unit factor (``KNOWN_SCALES``) or beyond this one; between the two
#: it is a warning (no plausible unit mix-up: pose outliers among few poses reach 1.4 to 2.9).
UNNAMED_SCALE = 5.0
#: A scale beyond this factor (but within ``SCALE_TOLERANCE``) is a warning: same units, but a
#: board's square size or a focal length off by a few percent scales every camera translation.
SCALE_WARNING = 1.025
#: How the doctor's warnings about the translation scale begin.
SCALE_WARNING_PREFIX = "the robot's translations are"
#: The scale is significant when this many standard deviations from 1.
SCALE_SIGNIFICANCE = 5.0
#: Relative misfit of the translation equations beyond which a convention is not the whole story.
TRANSLATION_MISFIT = 0.1
#: ... and a warning when the translations that fit no X, as given, exceed this share (noise alone
#: leaves 1% typically, 19% with 5 mm camera noise on 5 poses; a wrong convention 22% to 200%)
TRANSLATION_WARNING = 0.3
#: X (the hand-eye offset) at this many times the size of Y means the roles are swapped.
SIZE_RATIO = 2.0
#: Common factors between length units, for naming an estimated scale.
KNOWN_SCALES = {
    1000.0: "millimetres vs metres",
    100.0: "centimetres vs metres",
    10.0: "millimetres vs centimetres",
    25.4: "millimetres vs inches",
    39.37: "inches vs metres",
    3.281: "feet vs metres",
}
#: At most this many motions are used by each test (a fixed subsample of the pairs).
MAX_MOTIONS = 2000
#: The median angle difference is over every pair up to ``MAX_SCREEN_PAIRS``, else over an
#: evenly spaced sample of this many.
ANGLE_PAIRS = 20_000
#: Reweightings of the robust fits (Cauchy weights at 2.5 robust standard deviations).
IRLS_ROUNDS = 3


@dataclass(frozen=True)
class Finding:
    """One detected mistake: a stable ``code``, a plain-language ``message``, the ``evidence``
    (figures), the ``fix`` to apply, and for ``units-mismatch`` the estimated ``scale``."""

    code: str
    message: str
    evidence: dict[str, Any]
    fix: str
    scale: float | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "code": self.code,
            "message": self.message,
            "evidence": self.evidence,
            "fix": self.fix,
        }
        if self.scale is not None:
            out["scale"] = self.scale
        return out


def fix_text(finding: Finding, *, cli: bool = False) -> str:
    """The fix of ``finding`` in the words of its caller: the API's (``finding.fix``), or the
    command line's (``cli``): a units mix-up of millimetres and metres is fixed there by
    ``--robot-units mm`` or ``--camera-units mm``."""
    scale = finding.scale
    millimetres = scale is not None and np.isclose(max(scale, 1.0 / scale), 1000.0)
    if finding.code == "units-mismatch":
        estimate = "--scale estimate" if cli else "scale='estimate'"
        arbitrary = f"; if the camera's scale is arbitrary (monocular), give {estimate} instead"
        if cli and scale is not None and millimetres:
            which = "robot" if scale > 1.0 else "camera"
            return f"give --{which}-units mm (the {which} translations are in millimetres)"
        return finding.fix + arbitrary
    return finding.fix


def convention_error(
    findings: list[Finding], *, cli: bool = False, closing: str | None = None
) -> ConventionError:
    """The :class:`~handeye.errors.ConventionError` of ``findings``, each with its fix, in the
    words of the caller (:func:`fix_text`): the API says ``fix_conventions=True``, the command
    line ``--fix-conventions``; ``closing`` replaces the last sentence."""
    if closing is None:
        closing = (
            "Give --fix-conventions to apply the fixes."
            if cli
            else "Pass fix_conventions=True to apply the fixes."
        )
    listed = "; ".join(f"[{f.code}] {f.message} (fix: {fix_text(f, cli=cli)})" for f in findings)
    return ConventionError(f"the poses break a convention: {listed}. {closing}", findings)


@dataclass(frozen=True)
class Diagnosis:
    """The findings, the figures the tests computed (also when nothing was found), and warnings:
    doubts that are no convention mistake (a translation scale a few percent from 1)."""

    findings: list[Finding]
    figures: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.findings

    def codes(self) -> list[str]:
        return [f.code for f in self.findings]

    @property
    def angle_congruence_deg(self) -> float | None:
        """Median |rotation angle difference| of matched motions (degrees), when computed."""
        return self.figures.get("angle_congruence_deg")

    @property
    def translation_scale(self) -> tuple[float, float | None] | None:
        """The scale between robot and camera translations and its standard deviation, when
        the units test ran."""
        if "translation_scale" not in self.figures:
            return None
        return self.figures["translation_scale"], self.figures.get("translation_scale_std")

    def to_dict(self) -> dict[str, Any]:
        return {
            "findings": [f.to_dict() for f in self.findings],
            "figures": self.figures,
            "warnings": self.warnings,
        }


def _motions(G: Array, C: Array) -> tuple[Array, Array]:
    """Dual quaternions (k, 8) of an evenly spaced sample of at most about ``MAX_MOTIONS``
    all-pairs motions, signs synchronised (only the sample is formed)."""
    chunk = PoseMotions(G, C).sampled_pairs(MAX_MOTIONS)
    return chunk.a, chunk.b


def _angle_congruence(G: Array, C: Array) -> float:
    """Median |angle difference| (radians) of matched motions (eq. 15), over all pairs (an evenly
    spaced sample of ``ANGLE_PAIRS`` beyond ``MAX_SCREEN_PAIRS``: a median's standard error
    is then below 1% of the spread)."""
    m = PoseMotions(G, C)
    chunk = m.all() if m.count <= MAX_SCREEN_PAIRS else m.sampled_pairs(ANGLE_PAIRS)
    return float(np.median(np.abs(screw_congruence_dualquat(chunk.a, chunk.b).angle_diff)))


def _robust_weights(r: Array) -> Array:
    """Cauchy weights of residual norms ``r`` at 2.5 robust standard deviations (MAD)."""
    scale = 2.5 * 1.4826 * float(np.median(r)) + 1e-300
    return 1.0 / (1.0 + np.minimum(r / scale, 1e150) ** 2)


def _rotation_fit(a: Array, b: Array) -> tuple[Array, float]:
    """``q_X`` of ``min sum w |q_A q_X - q_X q_B|^2`` (robust weights, a few reweightings) and the
    RMS rotation residual (radians) of the better half of the motions, scaled to a full RMS."""
    qa, qb = a[:, :4], b[:, :4]
    M = quat_left_matrix(qa) - quat_right_matrix(qb)
    w = np.ones(len(qa))
    for _ in range(IRLS_ROUNDS):
        q = np.linalg.eigh(np.einsum("k,kji,kjl->il", w, M, M))[1][:, 0]
        predicted = quat_multiply(quat_multiply(q, qb), quat_conjugate(q))
        cos_half = np.abs(np.sum(predicted * qa, axis=1))
        angles = 2.0 * np.arccos(np.clip(cos_half, 0.0, 1.0))
        w = _robust_weights(angles)
    # robust RMS: the median of the squared residuals over that of chi-square(3)
    return q, float(np.sqrt(np.median(angles**2) / 2.366 * 3.0))


@dataclass(frozen=True)
class _ConventionFit:
    """The rotation-only fit and the scale-augmented translation fit of one convention."""

    rotation_rms: float  # radians
    scale: float
    scale_std: float
    translation_residual: float  # robust RMS of the translation equations / RMS of t_A
    axis_spread: float  # radians: below DEGENERATE_SPREAD the axes may be parallel
    X: Array  # (4, 4) with the translation in the robot's units
    Y: Array


def _fit_convention(G: Array, C: Array) -> _ConventionFit:
    """Fit ``R_X`` by rotations alone, then ``(t_X, s)`` by least squares on
    ``(R_A - I) t_X - s R_X t_B = -t_A`` (linear), and Y as the mean of ``G_i X C_i`` (with the
    camera translations scaled by s)."""
    from handeye.geometry import (
        average_transforms,
        matrix_from_quat,
        transform_from,
        transform_from_dualquat,
    )

    a, b = _motions(G, C)
    q, rms = _rotation_fit(a, b)
    spread = axis_spread(a[:, 1:4].T @ a[:, 1:4])
    A, B = transform_from_dualquat(a), transform_from_dualquat(b)
    RX = matrix_from_quat(q)
    M = np.zeros((len(a), 3, 4))
    M[:, :, :3] = A[:, :3, :3] - np.eye(3)
    M[:, :, 3] = -(B[:, :3, 3] @ RX.T)
    rhs = -A[:, :3, 3]
    w = np.ones(len(a))
    for _ in range(IRLS_ROUNDS):  # robust least squares for (t_X, s)
        sw = np.sqrt(w)[:, None, None]
        M2, r2 = (M * sw).reshape(-1, 4), (rhs * sw[:, :, 0]).reshape(-1)
        normal = M2.T @ M2
        if np.linalg.matrix_rank(normal) < 4:
            nowhere = transform_from(RX, np.zeros(3))
            return _ConventionFit(
                rms, float("nan"), float("inf"), float("inf"), spread, nowhere, np.eye(4)
            )
        sol = np.linalg.solve(normal, M2.T @ r2)
        w = _robust_weights(np.linalg.norm(M @ sol - rhs, axis=1))
    res = np.linalg.norm(M @ sol - rhs, axis=1)
    sigma2 = float(np.median(res**2)) / 2.366  # robust per-component variance (chi-square(3))
    scale_sd = float(np.sqrt(max(sigma2 * np.linalg.inv(normal)[3, 3], 0.0)))
    scale, tX = float(sol[3]), sol[:3]
    relative = float(np.sqrt(3.0 * sigma2 / max(float(np.mean(np.sum(rhs**2, axis=1))), 1e-300)))
    X = transform_from(RX, tX)
    Cs = C.copy()
    if np.isfinite(scale):
        Cs[:, :3, 3] *= scale
    return _ConventionFit(rms, scale, scale_sd, relative, spread, X, average_transforms(G @ X @ Cs))


def _size_ratio(fit: _ConventionFit) -> float:
    """``|t_X| / |t_Y|`` of a fit, in the robot's units: small for the right convention (the
    hand-eye offset is shorter than the distance from the base to the fixed object)."""
    return float(np.linalg.norm(fit.X[:3, 3]) / max(np.linalg.norm(fit.Y[:3, 3]), 1e-300))


def _name_scale(s: float) -> tuple[float, str]:
    """The common unit factor nearest to ``s`` (or its inverse) within 3%, and its name."""
    factor = s if s >= 1 else 1.0 / s
    for known, name in KNOWN_SCALES.items():
        if abs(factor / known - 1.0) < 0.03:
            return (known if s >= 1 else 1.0 / known), name
    return s, ""


#: A camera sees its target within this angle of its optical axis (+z) ...
VIEW_CONE = np.radians(50.0)
#: ... and facing it: the target's normal within this angle of the line of sight.
FACING = np.radians(60.0)


def _camera_likeness(T: Array) -> float:
    """Share of poses that look like camera observations ``T_cam_target``: the translation in
    front of the frame within ``VIEW_CONE`` of +z (the target in the field of view) and the
    pose's z axis within ``FACING`` of the line of sight (a board is not seen edge-on). Every
    genuine camera observation has both; robot poses rarely all do."""
    t = T[:, :3, 3]
    u = t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
    in_view = u[:, 2] > np.cos(VIEW_CONE)
    facing = np.abs(np.einsum("ni,ni->n", T[:, :3, 2], u)) > np.cos(FACING)
    return float(np.mean(in_view & facing))


def _swapped_by_view(G: Array, T: Array) -> tuple[Finding | None, dict[str, float]]:
    """Eye-to-hand: ``G X = Y T`` is symmetric under swapping the files (``T Xi = Yi G`` with
    ``Xi = inv(X)``), so the equations cannot tell; the view can."""
    share = {"robot": _camera_likeness(G), "camera": _camera_likeness(T)}
    if share["robot"] >= 0.95 and share["camera"] < 0.9:
        return (
            Finding(
                "files-swapped",
                "the robot and camera files look swapped: every robot pose looks like a camera "
                f"observation (target in view, facing the camera: {100 * share['robot']:.0f}%), "
                f"but only {100 * share['camera']:.0f}% of the camera poses do (eye-to-hand "
                "equations are the same either way, so this is judged from the view)",
                {
                    "robot_camera_likeness": share["robot"],
                    "camera_camera_likeness": share["camera"],
                },
                "swap the robot and camera files",
            ),
            share,
        )
    return None, share


def _reordered_and_inverted(
    G: Array,
    T: Array,
    setup: str,
    as_read: _ConventionFit,
    robot_reordered: Array | None,
    camera_reordered: Array | None,
) -> tuple[list[Finding], tuple[Array, Array], _ConventionFit] | None:
    """A file read in the wrong quaternion order AND inverted. Re-ordering turns the inverse
    rotations ``R^T`` back into ``R_u R R_v`` (fixed ``u``, ``v``), which relate the motions as a
    rotation of X would: the rotation tests pass, only the translations fail. The findings, the
    poses fixed, and their fit, when some order and inversion makes both fit; else None."""
    best: tuple[list[Finding], tuple[Array, Array], _ConventionFit] | None = None
    for side, other in (("robot", robot_reordered), ("camera", camera_reordered)):
        if other is None:
            continue
        Gr, Tr = (other, T) if side == "robot" else (G, other)
        for code, poses in (
            ("robot-inverted", (transform_inverse(Gr), Tr)),
            ("camera-inverted", (Gr, transform_inverse(Tr))),
        ):
            fit = _fit_convention(poses[0], camera_chain(poses[1], setup))
            if (
                fit.rotation_rms > FLOOR
                or fit.translation_residual > TRANSLATION_MISFIT
                or fit.translation_residual * RATIO > as_read.translation_residual
            ):
                continue
            if best is not None and _size_ratio(fit) >= _size_ratio(best[2]):
                continue  # both fit: the one with the small X (the hand-eye offset) is right
            whose = code.split("-")[0]
            evidence = {
                "as_read_translation_misfit": as_read.translation_residual,
                "fixed_translation_misfit": fit.translation_residual,
                "fixed_rms_deg": float(np.degrees(fit.rotation_rms)),
            }
            why = (
                f"as read the rotations fit a hand-eye transform but the translations do not "
                f"({100 * as_read.translation_residual:.0f}% of the motions' translations left "
                f"over); with the {side} file in the other quaternion order and the "
                f"{whose} poses inverted, both fit "
                f"({100 * fit.translation_residual:.1f}% left over)"
            )
            found = [
                Finding(
                    "quaternion-order",
                    f"the {side} file's quaternions look like they are in the other order "
                    f"(xyzw vs wxyz), and the {whose} poses inverted: {why}",
                    evidence,
                    f"read the {side} file with the other quaternion order",
                ),
                Finding(
                    code,
                    f"the {whose} poses look inverted, and the {side} file's quaternions in the "
                    f"other order: {why}",
                    evidence,
                    f"invert the {whose} poses",
                ),
            ]
            best = (found, poses, fit)
    return best


@dataclass(frozen=True)
class _Step:
    """One test of the doctor: the poses after its fix (if any), the fit of their convention,
    and what it found, warned about and measured."""

    G: Array
    T: Array
    fit: _ConventionFit
    findings: tuple[Finding, ...] = ()
    warnings: tuple[str, ...] = ()
    figures: dict[str, Any] = field(default_factory=dict)


def diagnose(
    T_base_gripper: Array,
    T_cam_target: Array,
    *,
    setup: str = "eye-in-hand",
    robot_reordered: Array | None = None,
    camera_reordered: Array | None = None,
) -> Diagnosis:
    """Check robot and camera poses for the usual convention mistakes.

    The tests run in order, each on the poses the previous ones fixed: gross outliers set aside
    (:func:`_without_gross_outliers`), the quaternion order (:func:`_quaternion_order`), inverted
    poses (:func:`_inversions`), the translations (:func:`_translations`), then, unless the
    rotation axes are parallel, the sizes of X and Y and the view (:func:`_sizes_and_view`) and
    the units (:func:`_units`).

    Parameters
    ----------
    T_base_gripper, T_cam_target:
        (n, 4, 4) poses as the user gave them (validated).
    setup:
        The setup the user claims.
    robot_reordered, camera_reordered:
        The same files' poses read with the other quaternion order, when they were read from
        quaternions (see :meth:`handeye.io.PoseSet.with_quaternion_order`); enables the
        ``quaternion-order`` test for that file.

    Returns
    -------
    Diagnosis
    """
    G, T = np.asarray(T_base_gripper, dtype=np.float64), np.asarray(T_cam_target, dtype=np.float64)
    n_given = len(G)
    G, T, robot_reordered, camera_reordered, figures = _without_gross_outliers(
        G, T, setup, robot_reordered, camera_reordered
    )
    steps = [_quaternion_order(G, T, setup, robot_reordered, camera_reordered)]
    steps.append(_inversions(steps[-1], setup))
    if not steps[-1].findings and not steps[-2].findings:
        steps.append(_translations(steps[-1], setup, robot_reordered, camera_reordered))
    last = steps[-1]
    steps.append(_Step(last.G, last.T, last.fit, figures=_spread_figures(last.fit)))
    if last.fit.axis_spread < DEGENERATE_SPREAD:
        return _with_screening(_diagnosis(figures, steps, with_warnings=False), n_given)
    found_before = any(step.findings for step in steps)
    steps.append(_sizes_and_view(steps[-1], setup, found_before))
    steps.append(_units(steps[-1]))
    return _with_screening(_diagnosis(figures, steps), n_given)


def _with_screening(diagnosis: Diagnosis, n: int) -> Diagnosis:
    """The figure ``screening_pairs`` (the pose pairs the congruence screening compared, of all
    pairs, and the poses RANSAC scores hypotheses on) and, when those are samples, a warning
    that says so (big inputs: the screening is O(n), the fits use every pose)."""
    used, total = screening_pairs(n)
    scored = min(n, MAX_SCORED_POSES)
    figure = {"pairs_used": used, "pairs": total, "ransac_scored_poses": scored}
    warnings = list(diagnosis.warnings)
    if used < total or scored < n:
        warnings.append(
            f"{n} poses: the screening (this doctor's tests and the robust start) compared a "
            f"fixed sample of {used} of the {total} pose pairs and scored the RANSAC "
            f"hypotheses on {scored} evenly spaced poses"
            + (f", and estimated the noise levels on {NOISE_POSES}" if n > NOISE_POSES else "")
            + "; the maximum-likelihood fit and its inlier test use every pose"
        )
    return Diagnosis(diagnosis.findings, {**diagnosis.figures, "screening_pairs": figure}, warnings)


def _spread_figures(fit: _ConventionFit) -> dict[str, Any]:
    """The spread of the rotation axes (degrees); parallel axes leave R_X free about the axis,
    so the size and unit tests cannot be read."""
    figures: dict[str, Any] = {"axis_spread_deg": float(np.degrees(fit.axis_spread))}
    if fit.axis_spread < DEGENERATE_SPREAD:
        figures["note"] = "rotation axes (nearly) parallel: units and swapped files not tested"
    return figures


def _diagnosis(
    figures: dict[str, Any], steps: list[_Step], with_warnings: bool = True
) -> Diagnosis:
    """The findings, figures and warnings of the ``steps``, in order."""
    findings = [f for step in steps for f in step.findings]
    for step in steps:
        figures.update(step.figures)
    if not with_warnings:
        return Diagnosis(findings, figures)
    return Diagnosis(findings, figures, [w for step in steps for w in step.warnings])


def _without_gross_outliers(
    G: Array,
    T: Array,
    setup: str,
    robot_reordered: Array | None,
    camera_reordered: Array | None,
) -> tuple[Array, Array, Array | None, Array | None, dict[str, Any]]:
    """Gross outliers set aside first (at most half the poses, at least 3 left): angles of
    matched motions depend neither on units nor on inversions."""
    gross, _ = congruence_outliers(PoseMotions(G, camera_chain(T, setup)), use_pitch=False)
    if not (int(np.sum(~gross)) >= 3 and np.mean(gross) <= 0.5):
        return G, T, robot_reordered, camera_reordered, {}
    keep = ~gross
    return (
        G[keep],
        T[keep],
        None if robot_reordered is None else robot_reordered[keep],
        None if camera_reordered is None else camera_reordered[keep],
        {"gross_outliers": np.flatnonzero(gross).tolist()},
    )


def _quaternion_order(
    G: Array,
    T: Array,
    setup: str,
    robot_reordered: Array | None,
    camera_reordered: Array | None,
) -> _Step:
    """Test 1, the quaternion order: read in the wrong order, a file's rotations become
    ``R_u R^T R_v`` (fixed u, v): relative angles are unchanged, but no R_X fits them together
    with the other file's. The other order is a finding when its rotations fit ``RATIO`` times
    better AND its translations fit too (an inverted file's rotations also fit re-ordered, its
    translations do not)."""
    figures: dict[str, Any] = {
        "angle_congruence_deg": float(np.degrees(_angle_congruence(G, camera_chain(T, setup))))
    }
    findings: list[Finding] = []
    as_read = _fit_convention(G, camera_chain(T, setup))
    for side, other in (("robot", robot_reordered), ("camera", camera_reordered)):
        if other is None:
            continue
        Ga, Ta = (other, T) if side == "robot" else (G, other)
        reordered = _fit_convention(Ga, camera_chain(Ta, setup))
        figures[f"rotation_fit_{side}_reordered_deg"] = float(np.degrees(reordered.rotation_rms))
        if (
            as_read.rotation_rms > FLOOR
            and reordered.rotation_rms * RATIO < as_read.rotation_rms
            and reordered.translation_residual <= TRANSLATION_MISFIT
        ):
            findings.append(
                Finding(
                    "quaternion-order",
                    f"the {side} file's quaternions look like they are in the other order "
                    f"(xyzw vs wxyz): the rotations fit no hand-eye transform as read "
                    f"({np.degrees(as_read.rotation_rms):.2f} deg RMS) and fit one to "
                    f"{np.degrees(reordered.rotation_rms):.3f} deg RMS in the other order",
                    {
                        "as_read_rms_deg": float(np.degrees(as_read.rotation_rms)),
                        "reordered_rms_deg": float(np.degrees(reordered.rotation_rms)),
                    },
                    f"read the {side} file with the other quaternion order",
                )
            )
            G, T, as_read = Ga, Ta, reordered
    return _Step(G, T, as_read, tuple(findings), figures=figures)


def _inversion_finding(chosen: str, setup: str, given: float, fit: _ConventionFit) -> Finding:
    """The finding of inverted robot or camera poses (``chosen``), with its evidence."""
    other_setup = "eye-to-hand" if setup == "eye-in-hand" else "eye-in-hand"
    fix = {
        "robot-inverted": "invert the robot poses (T_base_gripper = inv(given))",
        "camera-inverted": (
            f"invert the camera poses (T_cam_target = inv(given)), or use setup {other_setup}"
        ),
    }[chosen]
    what = {
        "robot-inverted": "the robot poses look inverted (base-in-gripper, not gripper-in-base)",
        "camera-inverted": (
            "the camera poses look inverted (camera-in-target, not target-in-camera), or the "
            f"setup is {other_setup}, not {setup}"
        ),
    }[chosen]
    hint = ""
    if fit.translation_residual > TRANSLATION_MISFIT:
        hint = (
            "; the translations do not fit that way either: if the rotations came from "
            "quaternions, check their order (xyzw vs wxyz) first"
        )
    return Finding(
        chosen,
        f"{what}: the rotations fit no hand-eye transform as given "
        f"({np.degrees(given):.2f} deg RMS) and fit one to "
        f"{np.degrees(fit.rotation_rms):.3f} deg RMS so{hint}",
        {
            "as_given_rms_deg": float(np.degrees(given)),
            "fixed_rms_deg": float(np.degrees(fit.rotation_rms)),
        },
        fix,
    )


def _inversions(step: _Step, setup: str) -> _Step:
    """Test 2, inversions: only the right relative convention has a common R_X. Inverting both
    files is consistent too (X and Y trade places), so is swapping them: the sizes of X and Y
    and the view of the camera tell those apart (:func:`_sizes_and_view`)."""
    G, T = step.G, step.T
    conventions = {
        "as given": (G, T),
        "robot-inverted": (transform_inverse(G), T),
        "camera-inverted": (G, transform_inverse(T)),
    }
    fits = {"as given": step.fit}
    given = step.fit.rotation_rms
    if given > FLOOR:  # the data as given fit no R_X: try the inverted conventions
        for k in ("robot-inverted", "camera-inverted"):
            Gh, Th = conventions[k]
            fits[k] = _fit_convention(Gh, camera_chain(Th, setup))
    figures = {
        "rotation_fit_rms_deg": {k: float(np.degrees(f.rotation_rms)) for k, f in fits.items()}
    }
    one_inverted = (
        min(f.rotation_rms for k, f in fits.items() if k != "as given") if len(fits) > 1 else np.inf
    )
    if not (given > FLOOR and one_inverted * RATIO < given):
        return _Step(G, T, step.fit, figures=figures)
    # both fit the equations; the one with the small X (the hand-eye offset) is right
    chosen = min(("robot-inverted", "camera-inverted"), key=lambda k: _size_ratio(fits[k]))
    finding = _inversion_finding(chosen, setup, given, fits[chosen])
    return _Step(*conventions[chosen], fits[chosen], (finding,), figures=figures)


def _translations(
    step: _Step, setup: str, robot_reordered: Array | None, camera_reordered: Array | None
) -> _Step:
    """Test 3, with no finding so far and axes spread enough: do the translations fit with the
    rotations? If not, a file in the other quaternion order AND inverted
    (:func:`_reordered_and_inverted`), else a warning."""
    fit = step.fit
    if fit.axis_spread < DEGENERATE_SPREAD:
        return step
    figures = {"translation_misfit": fit.translation_residual}
    if fit.translation_residual <= TRANSLATION_MISFIT:
        return _Step(step.G, step.T, fit, figures=figures)
    both = _reordered_and_inverted(step.G, step.T, setup, fit, robot_reordered, camera_reordered)
    if both is not None:
        found, (G, T), fixed_fit = both
        return _Step(G, T, fixed_fit, tuple(found), figures=figures)
    warnings: tuple[str, ...] = ()
    if fit.translation_residual > TRANSLATION_WARNING:
        warnings = (
            f"the rotations fit a hand-eye transform ({np.degrees(fit.rotation_rms):.2f} "
            f"deg RMS) but the translations do not ({100 * fit.translation_residual:.0f}% "
            "of the motions' translations left over): check the translation columns, "
            "that each robot pose is paired with the camera pose of the same instant, "
            "and that the target did not move (a few bad poses do this too: auto sets "
            "them aside)",
        )
    return _Step(step.G, step.T, fit, warnings=warnings, figures=figures)


def _sizes_and_view(step: _Step, setup: str, found_before: bool) -> _Step:
    """Test 4: X larger than Y means the files are swapped (the robot file then shows the
    target in view) or both hold inverted poses; eye-to-hand with nothing found, the view
    alone can tell swapped files (:func:`_swapped_by_view`)."""
    G, T, fit = step.G, step.T, step.fit
    size = _size_ratio(fit)
    view = _camera_likeness(G)
    figures: dict[str, Any] = {"size_ratio_X_to_Y": size, "robot_camera_likeness": view}
    findings: list[Finding] = []
    if size > SIZE_RATIO:
        if view >= 0.95:
            findings.append(
                Finding(
                    "files-swapped",
                    "the robot and camera files look swapped: the fit puts the hand-eye offset at "
                    f"{size:.1f} times the distance to the target, and every 'robot' pose looks "
                    "like a camera observation (target in view, facing the camera)",
                    {"size_ratio": size, "robot_camera_likeness": view},
                    "swap the robot and camera files",
                )
            )
            G, T = T, G
        else:
            for code, what in (("robot-inverted", "robot"), ("camera-inverted", "camera")):
                findings.append(
                    Finding(
                        code,
                        f"both files look inverted: the fit puts the hand-eye offset at {size:.1f} "
                        f"times the distance to the target (X and Y trade places when both are "
                        f"inverted); this is the {what} half",
                        {"size_ratio": size},
                        f"invert the {what} poses",
                    )
                )
            G, T = transform_inverse(G), transform_inverse(T)
        fit = _fit_convention(G, camera_chain(T, setup))
    elif setup == "eye-to-hand" and not found_before:
        swapped, share = _swapped_by_view(G, T)
        figures["camera_likeness"] = share
        if swapped:
            findings.append(swapped)
            G, T = T, G
            fit = _fit_convention(G, camera_chain(T, setup))
    return _Step(G, T, fit, tuple(findings), figures=figures)


def _units(step: _Step) -> _Step:
    """Test 5, the units: the scale between robot and camera translations. A finding when far
    from 1, significant, and a common unit factor (or far beyond); a warning when only
    significant and beyond ``SCALE_WARNING``."""
    scale, scale_sd = step.fit.scale, step.fit.scale_std
    figures = {"translation_scale": scale, "translation_scale_std": scale_sd}
    done = _Step(step.G, step.T, step.fit, figures=figures)
    if not (np.isfinite(scale) and scale > 0):
        return done
    off = max(scale, 1.0 / scale)
    snapped, name = _name_scale(scale)
    if not abs(scale - 1.0) > SCALE_SIGNIFICANCE * scale_sd:
        return done
    if off > SCALE_TOLERANCE and (name or off > UNNAMED_SCALE):
        which = "robot" if scale > 1 else "camera"
        units = f" ({name})" if name else ""
        finding = Finding(
            "units-mismatch",
            f"robot and camera translations are in different units{units}: the {which}'s "
            f"are {off:.4g} times larger than the motions' geometry allows",
            {"scale": scale, "scale_std": scale_sd, "nearest_known": snapped},
            f"give the {which} translations in metres "
            f"(divide them by {max(snapped, 1 / snapped):.4g})"
            + (
                ""
                if name
                else "; if both files are in metres, look for camera poses paired with the "
                "wrong robot poses (most poses outliers also give no common unit factor)"
            ),
            scale=snapped,
        )
        return _Step(step.G, step.T, step.fit, (finding,), figures=figures)
    if off > SCALE_TOLERANCE:
        warning = (
            f"{SCALE_WARNING_PREFIX} {scale:.3f} \u00b1 {scale_sd:.3f} times the "
            "camera's: more than a board size given wrong explains, but no common unit "
            "factor (mm, cm, inches or feet vs m), so no fix is applied; check both files' "
            "units and the board size, and look for poses paired with the wrong instants "
            "(outliers among few poses move this figure)"
        )
    elif off > SCALE_WARNING:
        warning = (
            f"{SCALE_WARNING_PREFIX} {scale:.4f} \u00b1 {scale_sd:.4f} times the "
            f"camera's ({100 * abs(scale - 1):.1f}% apart): a board square or marker size "
            "given wrong, or a camera focal length off, scales every camera translation; "
            "check the board's printed size (robot kinematics off by as much are rarer)"
        )
    else:
        return done
    return _Step(step.G, step.T, step.fit, warnings=(warning,), figures=figures)


def apply_fixes(
    T_base_gripper: Array, T_cam_target: Array, diagnosis: Diagnosis
) -> tuple[Array, Array, list[str]]:
    """The poses with the fixes of the findings applied (all but ``quaternion-order``, which needs
    the files), and a note for each fix applied."""
    G, T = np.array(T_base_gripper, dtype=np.float64), np.array(T_cam_target, dtype=np.float64)
    notes: list[str] = []
    for f in diagnosis.findings:
        if f.code == "robot-inverted":
            G = transform_inverse(G)
        elif f.code == "camera-inverted":
            T = transform_inverse(T)
        elif f.code == "files-swapped":
            G, T = T.copy(), G.copy()
        elif f.code == "units-mismatch" and f.scale:
            if f.scale > 1:
                G[:, :3, 3] /= f.scale
            else:
                T[:, :3, 3] *= f.scale
        else:
            continue
        notes.append(f"applied fix for {f.code}: {f.fix}")
    return G, T, notes
