"""The diagnostics in plain language, and the verdict of the header.

Every item has a severity (``ok``, ``info``, ``warn``, ``problem``), a one-line title, the detail
(HTML, escaped here) and, when something is to be done, what to do. The items are built from the
result's typed records, the same the JSON result (``to_dict()``) renders, so a report says
exactly what the result file says.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from handeye.diagnostics.doctor import Finding
from handeye.records import CornerRefinement, NoiseLevels, Screening
from handeye.report.markup import esc, number, numbers, significant
from handeye.report.residuals import Band
from handeye.result import Calibration, CalibrationResult, standard_deviations

__all__ = ["GOOD", "USABLE", "Item", "Verdict", "diagnostic_items", "noise_ratios", "verdict"]

#: The hand-eye transform is called good when its worst 1-sigma axis is within these bounds
#: (degrees, millimetres) ...
GOOD = (0.1, 1.0)
#: ... usable within these, imprecise beyond.
USABLE = (0.5, 5.0)
#: More than this share of outliers points at a systematic cause.
OUTLIER_SHARE = 0.25
#: Residuals this many times the ones the given noise predicts (or fewer than 1 / this) are news.
NOISE_RATIO = 2.0
#: The median of |e| over its RMS for a 3-D isotropic Gaussian e: sqrt(median chi2(3) / 3).
CHI3_MEDIAN_OVER_RMS = 0.8881
SEVERITIES = ("ok", "info", "warn", "problem")

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Item:
    """One diagnostic: ``detail`` is HTML (already escaped), ``action`` plain text or None."""

    severity: str
    title: str
    detail: str = ""
    action: str | None = None
    key: str = ""


@dataclass(frozen=True)
class Verdict:
    """The header's plain-language summary: a level (an item severity), two lines, and the
    items that need attention."""

    level: str
    headline: str
    summary: str
    issues: list[Item]


def _hand_eye(cal: Calibration) -> tuple[str, str, Array | None]:
    """The hand-eye transform: X eye-in-hand, Y (base->camera) else; its label, its name
    ``T_parent_child`` and its covariance."""
    if cal.setup == "eye-in-hand":
        parent, child = cal.frames.of_X(cal.setup)
        return "X", f"T_{parent}_{child}", cal.covariance_X
    parent, child = cal.frames.of_Y(cal.setup)
    return "Y", f"T_{parent}_{child}", cal.covariance_Y


def _doctor(cal: Calibration) -> list[Item]:
    doctor = cal.doctor
    if doctor is None:
        return [
            Item(
                "info",
                "The convention doctor did not run",
                f"Method <code>{esc(cal.method)}</code> runs the solver alone.",
                "run handeye check --robot FILE --camera FILE (or method auto) to check the "
                "quaternion order, inverted poses, swapped files and units",
                "doctor",
            )
        ]
    items = [_finding(f, cal.warnings) for f in doctor.findings]
    if items:
        return items
    evidence = []
    if doctor.angle_congruence_deg is not None:
        evidence.append(
            "robot and camera rotate by the same angles in every motion (median difference "
            f"{number(doctor.angle_congruence_deg, 3)} deg)"
        )
    if doctor.translation_scale is not None:
        scale, scale_sd = doctor.translation_scale
        doubt = " but not equal: see the warning" if doctor.warnings else ""
        evidence.append(
            f"their translations are in the same units (scale {number(scale, 4)} \u00b1 "
            f"{number(scale_sd, 4)}, 1 = same units{doubt})"
        )
    return [
        Item(
            "ok",
            "Conventions look right",
            "The convention doctor found no inverted poses, swapped files, mixed units or "
            "quaternion order mistakes" + (": " + "; ".join(evidence) if evidence else "") + ".",
            key="doctor",
        )
    ]


def _finding(f: Finding, warnings: Sequence[str]) -> Item:
    """A convention mistake, fixed automatically (a warning says so) or not."""
    applied = any(w.startswith(f"applied fix for {f.code}") for w in warnings)
    return Item(
        "warn" if applied else "problem",
        f"Convention: {f.code}" + (" (fixed automatically)" if applied else ""),
        esc(f.message),
        (
            f"the fix was applied ({f.fix}); correct the source data so the next run needs no fix"
            if applied
            else f.fix
        ),
        "doctor",
    )


def _why_outlier(i: int, screening: Screening | None) -> str:
    """Why pose ``i`` is an outlier: the pre-filter (with its figures) or the inlier test."""
    if screening is not None and i in screening.congruence_outliers:
        scores = screening.congruence_scores_deg
        typical = float(np.median(scores)) if len(scores) else float("nan")
        return (
            "screw-congruence pre-filter: the robot and camera motions through this pose "
            f"disagree by {number(float(scores[i]), 2)} deg (median over its pairs; typical pose "
            f"{number(typical, 3)} deg), which no X can explain"
        )
    return (
        "model-based test: its residual lies beyond the chi-square(6) 99.9% bound of the noise "
        "model"
    )


def _outlier_table(cal: Calibration, outliers: list[int]) -> str:
    """One row per outlier: its residuals and why it was set aside."""
    rot, trans = cal.residuals.rotation_deg, cal.residuals.translation_mm
    rows = "".join(
        f"<tr><td>{i}</td><td>{number(float(rot[i]), 3)}</td>"
        f"<td>{number(float(trans[i]), 2)}</td><td>{esc(_why_outlier(i, cal.screening))}</td></tr>"
        for i in outliers
    )
    return (
        '<table class="list"><tr><th>pose</th><th>rotation (deg)</th>'
        f"<th>translation (mm)</th><th>why</th></tr>{rows}</table>"
    )


def _outlier_item(cal: Calibration, outliers: list[int]) -> Item:
    """The outliers, why each, and what to do (a systematic cause when they are many)."""
    n = len(cal.inliers)
    action = (
        "check these poses: a wrong board detection (mirrored, partial or blurred), a robot "
        "pose paired with the wrong image (timing), or the robot still moving; re-take or "
        "remove them (the result above already leaves them out)"
    )
    severity, share = "warn", len(outliers) / n
    if share > OUTLIER_SHARE:
        severity = "problem"
        given = cal.noise is not None and cal.noise.source == "given"
        action = (
            f"{100 * share:.0f}% of the poses are outliers: look for a systematic cause (a "
            "time offset between robot and camera, wrong intrinsics, a loose mount"
            + ("; or the given noise levels are too small" if given else "")
            + ") before trusting the result; then "
            + action
        )
    return Item(
        severity,
        f"{len(outliers)} of {n} poses set aside as outliers",
        f"Poses (0-based) left out of the estimate, and why:{_outlier_table(cal, outliers)}",
        action,
        "outliers",
    )


def _outliers(cal: Calibration) -> list[Item]:
    outliers = [int(i) for i in np.flatnonzero(~cal.inliers)]
    if outliers:
        items = [_outlier_item(cal, outliers)]
    else:
        items = [Item("ok", f"No outliers: all {len(cal.inliers)} poses are used", key="outliers")]
    flagged = set(cal.screening.congruence_outliers) if cal.screening is not None else set()
    readmitted = sorted(flagged - set(outliers))
    if readmitted:
        items.append(
            Item(
                "info",
                f"{len(readmitted)} pose(s) flagged by the pre-filter were kept",
                "Poses " + esc(", ".join(map(str, readmitted))) + " looked suspicious to the "
                "screw-congruence pre-filter but pass the model-based test, so they are used.",
                key="outliers",
            )
        )
    return items


def _singular_values_text(cal: Calibration) -> str:
    """The closed form's singular values and their margin, in words ("" without them)."""
    closed = cal.closed_form
    if closed is None or closed.singular_values is None or not len(closed.singular_values):
        return ""
    singular = [float(v) for v in closed.singular_values]
    sv = (
        f"Singular values of the dual-quaternion solver's matrix: [{numbers(singular, 4)}]. "
        "The two smallest carry the solution (they measure noise); a third near zero means "
        "degenerate motion."
    )
    if len(singular) >= 7 and singular[6] > 0:
        sv += f" Margin s6/s7 = {number(singular[5] / singular[6], 1)} (large is good)."
    return sv


def _observability(cal: Calibration) -> list[Item]:
    sv = _singular_values_text(cal)
    obs = cal.observability
    if obs is None or not obs.unobservable:
        return [
            Item("ok", "The motions determine X and Y completely", esc(sv), key="observability")
        ]
    unobservable = list(obs.unobservable)
    where = (
        f" (direction [{numbers(obs.axis.tolist(), 3)}] in the gripper frame)"
        if obs.axis is not None
        else ""
    )
    if obs.rank_deficiency > 1:
        action = (
            "add motions that rotate about other axes, at other positions (move more than one "
            "joint); until then X's rotation about that line and its offset along it are a "
            "documented choice, not a measurement"
        )
    else:
        action = (
            "add motions that rotate the gripper about a different axis (tilt the tool by 20 "
            "degrees or more about an axis perpendicular to it); until then X's offset along the "
            "axis is set to zero by choice, not measured"
        )
    return [
        Item(
            "problem",
            "Part of X is not determined: " + ", ".join(unobservable),
            f"All rotation axes of the motions are parallel{esc(where)}, so the "
            + esc(" and the ".join(unobservable))
            + " cannot be seen in the data; their uncertainty is shown as not determined. "
            + esc(sv),
            action,
            "observability",
        )
    ]


def _noise_table(noise: NoiseLevels) -> str:
    """The levels, 1-sigma per axis, in degrees and millimetres."""
    m = noise.model
    return (
        '<table class="list"><tr><th></th><th>rotation (deg)</th><th>translation (mm)</th></tr>'
        f"<tr><th>robot</th><td>{significant(float(np.degrees(m.robot_rotation)))}</td>"
        f"<td>{significant(1e3 * m.robot_translation)}</td></tr>"
        f"<tr><th>camera</th><td>{significant(float(np.degrees(m.camera_rotation)))}</td>"
        f"<td>{significant(1e3 * m.camera_translation)}</td></tr></table>"
    )


def _noise(result: CalibrationResult, band: Band | None) -> list[Item]:
    cal = result.calibration
    noise = cal.noise
    if noise is None:
        return [
            Item(
                "info",
                "No noise model",
                f"Method <code>{esc(cal.method)}</code> uses no noise levels: there is no "
                "expected band in the charts and no uncertainty.",
                "use method auto for noise levels, uncertainty and outlier tests",
                "noise",
            )
        ]
    if result.corner_refinement is not None:
        return [_corner_model(result.corner_refinement)]
    origin = "estimated from the data" if noise.source == "estimated" else "given"
    detail = f"Noise levels ({origin}; 1\u03c3 per axis):{_noise_table(noise)}"
    if noise.note:
        detail += f'<p class="note">Note: {esc(noise.note)}.</p>'
    severity, action = "info", None
    title = f"Noise levels {origin}"
    if band is not None and noise.source != "estimated":
        ratios = noise_ratios(cal, band)
        detail += (
            f"<p>The residuals are {number(ratios[0], 2)} (rotation) and "
            f"{number(ratios[1], 2)} (translation) times what these levels predict (medians "
            "over all poses, so neither outliers nor the inlier test, which uses these levels, "
            "bias the comparison).</p>"
        )
        if max(ratios) > NOISE_RATIO:
            severity = "warn"
            title += ", but the residuals are larger than they predict"
            action = (
                "the noise is underestimated or the data has a systematic error (a time offset "
                "between robot and camera, wrong intrinsics, a flexible mount): find it, or give "
                "realistic levels (the uncertainty of X and Y is too optimistic otherwise)"
            )
        elif max(ratios) < 1.0 / NOISE_RATIO:
            title += ", and larger than the residuals suggest"
            action = "the uncertainty of X and Y is pessimistic; give smaller levels if known"
    return [Item(severity, title, detail, action, "noise")]


def _corner_model(refinement: CornerRefinement) -> Item:
    """The noise model of a refinement on board corners (``calibrate_from_images``)."""
    rot, trans = refinement.robot_rotation_sigma, refinement.robot_translation_sigma
    if refinement.robot_model == "fixed" or rot is None or trans is None:
        robot_text = "the robot poses held as measured"
    else:
        robot_text = (
            "the robot poses as measurements with "
            f"{significant(math.degrees(rot))} deg and "
            f"{significant(1e3 * trans)} mm 1\u03c3 per axis"
        )
    intrinsics = "refined with X and Y" if refinement.refine_intrinsics else "held"
    return Item(
        "info",
        "Refined on the board corners",
        f"X and Y minimise the corners' reprojection error through the robot chain "
        f"({significant(refinement.pixel_sigma)} px 1\u03c3 per coordinate), with "
        f"{robot_text} and the intrinsics {intrinsics}. The model is in pixels, so the residual "
        "charts carry no pose-level band; the images section shows the corner error per image.",
        None,
        "noise",
    )


def noise_ratios(cal: Calibration, band: Band) -> tuple[float, float]:
    """Rotation and translation residuals over the ones the noise model predicts, robustly:
    ``median(r_i / rms_i) / CHI3_MEDIAN_OVER_RMS`` over every pose (1 when the levels fit)."""
    pairs = (
        (cal.residuals.rotation_deg, band.expected_rotation_deg),
        (cal.residuals.translation_mm, band.expected_translation_mm),
    )
    rot, trans = (float(np.median(r / e) / CHI3_MEDIAN_OVER_RMS) for r, e in pairs)
    return rot, trans


def _fit(result: CalibrationResult) -> list[Item]:
    ml = result.final_fit
    method = result.calibration.method
    if ml is None:
        return [
            Item(
                "info",
                f"Closed-form solution only (method {method})",
                "No refinement, outlier test or uncertainty: this result is for comparing solvers.",
                "use method auto for the statistically optimal estimate and its uncertainty",
                "fit",
            )
        ]
    detail = (
        f"{int(ml.iterations)} iteration(s), loss <code>{esc(ml.loss)}</code>, final cost "
        f"{number(ml.cost, 3)}: {esc(ml.message)}."
    )
    if ml.converged:
        return [Item("ok", "Maximum likelihood converged", detail, key="fit")]
    return [
        Item(
            "problem",
            "Maximum likelihood did not converge",
            detail,
            "check the outliers and conventions above; try a robust loss (loss='cauchy')",
            "fit",
        )
    ]


#: The covariances over the views (``uncertainty.kind``), in words.
_SPREAD = {
    "jackknife": "the jackknife",
    "sandwich": "the leverage-corrected sandwich",
    "bootstrap": "the bootstrap",
}


def _precision(cal: Calibration) -> tuple[str, str]:
    """How well the hand-eye transform is known: a level (``ok`` within :data:`GOOD`, ``info``
    within :data:`USABLE` or without uncertainty from the method, ``warn`` beyond, ``problem``
    when not determined) and the words for it."""
    label, transform, covariance = _hand_eye(cal)
    name = f"{label} ({transform})"
    rot, trans = standard_deviations(covariance)
    if rot is None or trans is None:
        if cal.method != "auto":
            return "info", f"no uncertainty from method {cal.method}"
        return "problem", f"{name} is not fully determined"
    worst = (max(rot), max(trans))
    words = (
        f"{name} known to {number(worst[0], 3)} deg / {number(worst[1], 2)} mm "
        "(1\u03c3, worst axis)"
    )
    if worst[0] <= GOOD[0] and worst[1] <= GOOD[1]:
        return "ok", words
    if worst[0] <= USABLE[0] and worst[1] <= USABLE[1]:
        return "info", words
    return "warn", words


def _precision_items(result: CalibrationResult) -> list[Item]:
    cal = result.calibration
    level, words = _precision(cal)
    if level == "problem" or cal.method != "auto":
        return []  # said by the observability and fit items
    fit = (
        "the refinement on the board corners"
        if result.corner_refinement is not None
        else "the maximum-likelihood fit at the noise levels below"
    )
    u = cal.uncertainty
    source = f"the covariance of {fit}"
    if u is not None and u.kind in _SPREAD:
        misfit = "" if u.adequate else " (the noise model does not fit)"
        source = f"{_SPREAD[u.kind]} over the {u.over}{misfit}"
    detail = (
        f"1\u03c3 per axis from {source}. Good within {GOOD[0]} deg / "
        f"{GOOD[1]} mm, usable within {USABLE[0]} deg / {USABLE[1]} mm."
    )
    if level == "warn":
        return [
            Item(
                "warn",
                "The hand-eye transform is imprecise",
                f"{esc(words)}. {detail}",
                "add poses with larger rotations between them (30 degrees or more) about "
                "varied axes, and keep the target well inside the image",
                "precision",
            )
        ]
    return [Item(level, f"Precision: {words}", detail, key="precision")]


def _adequacy(cal: Calibration) -> list[Item]:
    """The model-adequacy test (``uncertainty.adequacy``): does the spread of the leave-one-out
    estimates match the noise model's covariance?"""
    u = cal.uncertainty
    if u is None:
        return []
    figure = (
        f"The leave-one-out estimates over the {u.n} {u.over} scatter {number(u.statistic, 3)} "
        f"times as much as the noise model predicts (tr(S C<sub>jack</sub>)/p; a correct model "
        f"stays within {number(u.bound, 3)} at {u.n} {u.over})."
    )
    if u.adequate:
        return [Item("ok", "The noise model fits the data", figure, key="adequacy")]
    spread = _SPREAD.get(u.kind, "the jackknife")
    return [
        Item(
            "warn",
            f"The noise model does not fit: the 1\u03c3 are {spread}'s",
            f"{figure} Errors that are not white (robot kinematics, compliance, a focal length or "
            "board size off) make the linearised covariance optimistic; the reported 1\u03c3 "
            f"is {spread} over the views instead.",
            "look for a systematic error: a wrong board size or focal length (try --scale auto), "
            "a robot that needs its kinematics calibrated, a camera that moved on its mount",
            "adequacy",
        )
    ]


def _scale(cal: Calibration) -> list[Item]:
    """The camera translation scale, when estimated."""
    sc = cal.scale
    if sc is None or sc.source != "estimated":
        return []
    std = f" \u00b1 {number(sc.std, 3)}" if sc.std is not None else ""
    return [
        Item(
            "info",
            f"Camera translation scale estimated: {number(sc.value, 5)}{std} m per camera unit",
            esc(sc.reason or ""),
            key="scale",
        )
    ]


def _robot_model(cal: Calibration) -> list[Item]:
    """The robot's error model chosen from the joint readings: the candidates' held-out
    figures, the choice, and the largest link errors of the link model."""
    rm = cal.robot_model
    if rm is None:
        return []
    rows = "".join(
        f"<tr><td>{esc(c['name'])}</td><td>{number(c['held_out_sum'], 1)}</td>"
        f"<td>{number(c['difference'], 1)} \u00b1 {number(c['standard_error'], 1)}</td>"
        f"<td>{number(c['camera_noise']['rotation_deg'], 3)} / "
        f"{number(c['camera_noise']['translation_mm'], 3)}</td></tr>"
        for c in rm.candidates
    )
    detail = (
        f"<p>{esc(rm.summary())}</p><table><tr><th>candidate</th><th>held-out sum of squares "
        f"over {rm.n} poses</th><th>difference to the poses as reported</th><th>camera noise "
        f"fitted (deg / mm)</th></tr>{rows}</table>"
    )
    if rm.link_errors:
        worst = max(rm.link_errors, key=lambda e: float(np.linalg.norm(e["translation_mm"])))
        detail += (
            f"<p>Largest link error: between {esc(worst['after'])} and {esc(worst['before'])}, "
            f"{numbers(worst['translation_mm'], 3)} mm, {numbers(worst['rotation_deg'], 3)} deg. "
            "X is relative to the corrected chain; the part of the arm's error that is the same "
            "at every pose in the flange frame stays in X.</p>"
        )
    title = (
        "Robot model: the chain's link errors are estimated with X and Y"
        if rm.chosen == "links"
        else "Robot model: the poses as reported"
    )
    return [Item("info", title, detail, key="robot-model")]


def _corner_adequacy(result: CalibrationResult) -> list[Item]:
    """From images: the corners through the chain against the model's prediction from their
    PnP fit, and the corner model chosen by held-out images."""
    a, choice = getattr(result, "adequacy", None), getattr(result, "model_choice", None)
    if a is None:
        return []
    detail = (
        f"Through the robot chain the corners scatter {number(a.chain_sigma_px, 3)} px "
        f"(1\u03c3, {a.dof_chain} degrees of freedom); the model predicts "
        f"{number(a.predicted_sigma_px, 3)} px from the images' own PnP fit "
        f"({number(a.pnp_sigma_px, 3)} px, {a.dof_pnp} degrees of freedom): ratio "
        f"{number(a.ratio, 3)}, bound {number(a.bound, 3)}."
    )
    if choice is not None:
        rows = "".join(
            f"<tr><td>{esc(k)}</td><td>{number(v, 3)}</td></tr>"
            for k, v in choice.held_out_rms_px.items()
        )
        detail += (
            f"<p>Corner model: {esc(choice.chosen)} ({esc(choice.why)}).</p>"
            f"<table><tr><th>candidate</th><th>held-out RMS (px)</th></tr>{rows}</table>"
        )
    if a.adequate:
        return [Item("ok", "The corner model fits the corners", detail, key="corner-adequacy")]
    return [
        Item(
            "warn",
            "The corner model does not fit the corners",
            detail,
            "the robot or the camera has an error the model lacks (robot kinematics, a board "
            "size or focal length off): the 1\u03c3 are the jackknife's when the images scatter "
            "more than the model predicts",
            "corner-adequacy",
        )
    ]


def diagnostic_items(result: CalibrationResult, band: Band | None) -> list[Item]:
    """The diagnostics of a result, in reading order."""
    from handeye.report.planning import planning_hint

    cal = result.calibration
    return [
        *_precision_items(result),
        *_adequacy(cal),
        *_corner_adequacy(result),
        *_scale(cal),
        *_robot_model(cal),
        *(Item("info", title, detail, key="next-pose") for title, detail in planning_hint(result)),
        *_doctor(cal),
        *_outliers(cal),
        *_observability(cal),
        *_noise(result, band),
        *_fit(result),
    ]


def verdict(cal: Calibration, items: list[Item]) -> Verdict:
    """The header's summary of the diagnostic ``items``: problems and warnings first (they are
    the ``issues``), then the residuals and the precision of the hand-eye transform."""
    res = cal.residuals
    residuals = (
        f"residuals {number(res.rotation_rms_deg, 3)} deg / "
        f"{number(res.translation_rms_mm, 2)} mm RMS over {int(np.sum(cal.inliers))} poses"
    )
    precision_level, precision = _precision(cal)
    issues = [i for i in items if i.severity in ("warn", "problem")]
    levels = [i.severity for i in issues] + (["warn"] if cal.warnings else [])
    level = max(levels, key=SEVERITIES.index, default="ok")
    if level == "problem":
        first = next(i for i in issues if i.severity == "problem")
        more = len(issues) - 1
        headline = f"Check before use: {first.title}" + (
            f" (and {more} more item{'s' if more > 1 else ''} below)" if more else ""
        )
    elif level == "warn":
        headline = "Usable, with warnings" + (f": {issues[0].title}" if issues else "")
    elif cal.method != "auto":
        headline, level = f"Closed-form calibration (method {cal.method})", "info"
    elif precision_level == "ok":
        headline = "Good calibration"
    else:
        headline, level = "Usable calibration", "info"
    return Verdict(level, headline, f"{residuals}; {precision}", issues)
