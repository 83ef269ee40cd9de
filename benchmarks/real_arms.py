"""Simulated real arms: handeye against OpenCV on pose sets with systematic robot error.

The pose sets come from ``handeye.sim.arms.simulate_arm``: the published kinematics of a UR5e, a
Franka Panda and a KUKA LBR iiwa 14 R820; the TRUE arm is the nominal DH table with per-set joint
zero offsets, link-length and twist errors, the robot REPORTS the nominal kinematics of its joint
readings (true joints plus reading noise), and the camera measures the true target pose with
PnP-like noise. The views are those a user takes (0.3-0.8 m from the target, 10-40 degrees off
its normal, any roll), reached by inverse kinematics within the joint limits; eye-in-hand and
eye-to-hand. Error levels (``--levels``, :data:`LEVELS`); the default ``realistic``: joint
offsets 0.03 deg, links 0.5 mm, twists 0.01 deg, readings 0.01 deg, camera 0.05 deg / 0.5 mm.

Per configuration (arm x setup x number of poses) over ``--sets`` seeded sets, on the same data:

- handeye: each variant of :data:`VARIANTS` (named keyword sets passed to ``handeye.calibrate``;
  ``auto`` = the defaults; more with ``--variant NAME=JSON``, e.g. ``--variant
  'scale={"scale": "auto"}'``);
- OpenCV: the five ``cv2.calibrateHandEye`` methods and the two
  ``cv2.calibrateRobotWorldHandEye`` methods, called as ``benchmarks/rendered_sets.py`` calls
  them (eye-to-hand: X with the camera poses inverted, docs/opencv.md); eye-to-hand also the five
  ``calibrateHandEye`` methods by OpenCV's own recipe (the robot poses inverted; the result is
  ``Y = T_base_cam``, and X is then the SE(3) average of ``inv(T_base_gripper) Y T_cam_target``),
  named ``NAME (base2gripper)``.

Reported: the median X rotation error (deg) and translation error (mm) of every method, and the
floor (``auto`` on the reported robot poses and the exact camera poses: what the robot's
systematic error alone leaves); the best
OpenCV method (lowest median, chosen separately for rotation and translation) and handeye's
ratios to it (targets: translation <= 0.8, rotation <= 1.0); the COVERAGE of handeye's reported
uncertainty of X: the share of sets whose truth is inside the 95% interval per tangent axis of
``result.covariance_X`` (``X <- (exp([a]) R, t + b)``, so the error is ``a = log(R_true
R_est^T)``, ``b = t_true - t_est``), the least and largest share over the three rotation and the
three translation axes, and inside the 95% ellipsoid of all six (chi-square(6)); target 90-97%.
``uncertainty.kind`` of ``result.to_dict()`` is shown when the result has it.

Every table twice (``--truth``, default both): against the PHYSICAL truth ``X`` and against the
EFFECTIVE truth ``X_eff = R X`` (``ArmData.effective_X``, with images
``RenderedArmSet.effective_X``), where ``R`` is the part of the arm's kinematic error that is a
constant transform in the flange frame: no method can tell it from X (``FK_true = L FK_inner
R``, so eye-in-hand ``FK_inner (R X) C = L^-1 Y``), and X_eff is the X to use with this robot.

``--images``: rendered image sets instead (a 9x6 chessboard of 25 mm squares through
``handeye.sim.images``'s camera and degradations; views that show the whole board), ours
``handeye.vision.calibrate_from_images`` (:data:`IMAGE_VARIANTS`: the defaults, and with the
joint readings and the arm's chain, ``robot_model="auto"``; more with ``--variant``) against
OpenCV's pipeline (``calibrateCamera`` on the same detections, ``solvePnP``, the methods
above), by the functions of ``benchmarks/rendered_sets.py``; 12 images a set and fewer sets
(default 30). Each variant is also scored with its interval less the share of the intrinsics
calibrated from the same images (``NAME (intrinsics' share left out)``: the same X, the
interval before that share was added), and each joints variant less the link errors' share
(``NAME (share left out)``).

Run: ``python benchmarks/real_arms.py [--sets 200] [--arms ...] [--setups ...] [--poses 10 20 40]
[--levels realistic] [--variant NAME=JSON] [--truth physical effective] [--processes 1]
[--images] [--smoke]``. Tables (markdown) go to stdout, progress to stderr. ``--smoke`` is the
test suite's run (two sets of the first arm, both setups, one pose count; the figures mean
nothing). With ``--images`` the level's camera noise is not used: the camera's error is that of
the images.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one thread per worker: the pool gives the parallelism

import argparse  # noqa: E402
import inspect  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from dataclasses import asdict, dataclass  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

import handeye  # noqa: E402
from handeye.geometry import (  # noqa: E402
    average_transforms,
    rotvec_from_matrix,
    tangent_difference,
    transform_from,
    transform_inverse,
)
from handeye.sim.arms import ARMS, ArmErrors, simulate_arm  # noqa: E402

SETUPS = ("eye-in-hand", "eye-to-hand")
POSES = (10, 20, 40)
HAND_EYE = ("TSAI", "PARK", "HORAUD", "ANDREFF", "DANIILIDIS")
#: chi-square(6) 95% quantile and the two-sided normal 95% quantile
CHI2_6_95 = 12.5916
Z_95 = 1.959964
#: ratio targets: handeye's median X error over the best OpenCV method's
TARGET_TRANSLATION, TARGET_ROTATION = 0.8, 1.0
COVERAGE = (0.90, 0.97)


@dataclass(frozen=True)
class Level:
    """Error levels of a set: the arm's (``ArmErrors``) and the camera's, 1-sigma."""

    arm: ArmErrors
    camera_rotation_deg: float
    camera_translation_mm: float

    def describe(self) -> str:
        a = self.arm
        text = (
            f"joint offsets {a.joint_offset_deg} deg, links {a.link_mm} mm, twists "
            f"{a.twist_deg} deg, readings {a.reading_deg} deg, camera "
            f"{self.camera_rotation_deg} deg / {self.camera_translation_mm} mm"
        )
        return text + (f", sag {a.compliance_deg_per_m} deg/m" if a.compliance_deg_per_m else "")


LEVELS: dict[str, Level] = {
    "realistic": Level(ArmErrors(0.03, 0.5, 0.01, 0.01), 0.05, 0.5),
    "low": Level(ArmErrors(0.01, 0.1, 0.005, 0.005), 0.02, 0.2),
    "high": Level(ArmErrors(0.05, 1.0, 0.02, 0.02), 0.1, 1.0),
    "compliant": Level(ArmErrors(0.03, 0.5, 0.01, 0.01, 0.02), 0.05, 0.5),
    "readings-only": Level(ArmErrors(0.0, 0.0, 0.0, 0.01), 0.05, 0.5),
}

#: handeye's variants: a name and the keywords passed to ``handeye.calibrate``.
VARIANTS: dict[str, dict[str, Any]] = {"auto": {}}
#: ``--images``: the variants of ``handeye.vision.calibrate_from_images`` (keywords).
#: A variant that sets ``robot_model`` is given the set's joint readings and the arm's chain
#: (``joints=``, ``kinematics=``: the robot's link model, :mod:`handeye.robot_model`).
IMAGE_VARIANTS: dict[str, dict[str, Any]] = {
    "images, defaults": {},
    "images, joints": {"robot_model": "auto"},
}
IMAGE_BOARD = "chessboard:9x6:0.025"


def allowed_keywords(images: bool) -> list[str]:
    """The keywords a variant may set: ``handeye.calibrate``'s (and, for ``--images``, those of
    ``calibrate_from_images``, which passes the others on to ``calibrate``)."""
    fns: list[Any] = [handeye.calibrate]
    if images:
        from handeye.vision import calibrate_from_images

        fns.insert(0, calibrate_from_images)
    out: list[str] = []
    for fn in fns:
        for p, v in inspect.signature(fn).parameters.items():
            if v.kind == v.KEYWORD_ONLY and p not in ("setup", "progress") and p not in out:
                out.append(p)
    return out


def check_variant(name: str, options: dict[str, Any], images: bool = False) -> None:
    """Exit with a clear message when ``options`` has a keyword the calibration lacks."""
    allowed = allowed_keywords(images)
    target = "calibrate_from_images" if images else "handeye.calibrate"
    for key in options:
        if key not in allowed:
            sys.exit(
                f"variant {name!r}: {target} has no keyword {key!r}; it takes: "
                + ", ".join(allowed)
            )


def parse_variant(text: str, images: bool = False) -> tuple[str, dict[str, Any]]:
    name, sep, spec = text.partition("=")
    if not sep or not name:
        sys.exit(f'--variant {text!r}: expected NAME=JSON, e.g. \'scale={{"scale": "auto"}}\'')
    try:
        options = json.loads(spec)
    except json.JSONDecodeError as exc:
        sys.exit(f"--variant {name}: not JSON ({exc}): {spec!r}")
    if not isinstance(options, dict):
        sys.exit(f"--variant {name}: expected a JSON object of keywords, got {spec!r}")
    check_variant(name, options, images)
    return name, options


# --------------------------------------------------------------------------------------------
# one set


def x_errors(X: np.ndarray, X_true: np.ndarray) -> tuple[float, float]:
    """Rotation (deg) and translation (mm) error of X, NaN for a non-finite X."""
    if not np.all(np.isfinite(X)):
        return (np.nan, np.nan)
    a = rotvec_from_matrix(X_true[:3, :3] @ X[:3, :3].T)
    return float(np.degrees(np.linalg.norm(a))), 1e3 * float(
        np.linalg.norm(X[:3, 3] - X_true[:3, 3])
    )


def tangent_error(X: np.ndarray, X_true: np.ndarray) -> np.ndarray:
    """(6,) the truth in the tangent of ``covariance_X`` at the estimate: ``X_true = (exp([a])
    R, t + b)``, so ``a = log(R_true R^T)``, ``b = t_true - t``."""
    return tangent_difference(X_true, X)


def uncertainty(result: Any, X_true: np.ndarray) -> dict[str, Any]:
    """Per-axis inside-the-95%-interval flags, the ellipsoid's flag, and ``uncertainty.kind``."""
    cov = result.covariance_X
    kind = result.to_dict().get("uncertainty", {})
    kind = kind.get("kind") if isinstance(kind, dict) else None
    if cov is None or not np.all(np.isfinite(cov)):
        return {"inside": None, "ellipsoid": None, "kind": kind}
    e = tangent_error(result.X, X_true)
    sigma = np.sqrt(np.diag(cov))
    chi2 = float(e @ np.linalg.pinv(cov) @ e)
    return {"inside": np.abs(e) <= Z_95 * sigma, "ellipsoid": chi2 <= CHI2_6_95, "kind": kind}


def opencv_all(G: np.ndarray, C: np.ndarray, setup: str) -> dict[str, np.ndarray]:
    """X of every OpenCV method (:func:`rendered_sets.opencv_X`), and eye-to-hand also by
    OpenCV's own recipe (the robot poses inverted, X averaged from the Y it returns)."""
    import cv2

    from rendered_sets import opencv_X  # the same folder: run as a script

    nan = np.full((4, 4), np.nan)
    try:
        out = opencv_X(G, C, setup)
    except cv2.error:
        out = {name: nan for name in (*HAND_EYE, "SHAH", "LI")}
    if setup == "eye-to-hand":
        Gi = transform_inverse(G)
        for name in HAND_EYE:
            try:
                R, t = cv2.calibrateHandEye(
                    Gi[:, :3, :3], Gi[:, :3, 3:], C[:, :3, :3], C[:, :3, 3:],
                    method=getattr(cv2, f"CALIB_HAND_EYE_{name}"),
                )  # fmt: skip
                Y = transform_from(R, t.ravel())  # T_base_cam
                out[f"{name} (base2gripper)"] = average_transforms(Gi @ Y @ C)
            except cv2.error:
                out[f"{name} (base2gripper)"] = nan
    return out


def simulate_set(arm: str, setup: str, n: int, level_name: str, seed: int, *salt: int) -> Any:
    """The seeded pose set ``seed`` of a configuration at the error level ``level_name`` (the
    generator seeded by the configuration, the seed and ``salt``)."""
    level = LEVELS[level_name]
    key = [list(ARMS).index(arm), SETUPS.index(setup), n, list(LEVELS).index(level_name), seed]
    return simulate_arm(
        arm,
        n,
        setup=setup,
        errors=level.arm,
        camera_rotation_deg=level.camera_rotation_deg,
        camera_translation_mm=level.camera_translation_mm,
        rng=np.random.default_rng([*key, *salt]),
    )


def run_set(task: tuple[str, str, int, str, int, dict[str, dict[str, Any]]]) -> dict[str, Any]:
    """One seeded set of a configuration: every method's X errors, handeye's coverage flags."""
    arm, setup, n, level_name, seed, variants = task
    d = simulate_set(arm, setup, n, level_name, seed)
    estimates: dict[str, np.ndarray | None] = {}
    cover: dict[str, dict[str, Any]] = {}
    cover_eff: dict[str, dict[str, Any]] = {}
    for name, options in variants.items():
        try:
            cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target, setup=setup, **options)
        except handeye.HandEyeError:
            estimates[name], cover[name], cover_eff[name] = None, {"failed": True}, {"failed": True}
            continue
        estimates[name] = cal.X
        cover[name] = uncertainty(cal, d.X)
        cover_eff[name] = uncertainty(cal, d.effective_X)
    for name, X in opencv_all(d.T_base_gripper, d.T_cam_target, setup).items():
        estimates[f"OpenCV {name}"] = X
    estimates[FLOOR] = floor_X(d, setup)
    return scored(estimates, d.X, d.effective_X, cover, cover_eff)


def scored(
    estimates: dict[str, np.ndarray | None],
    X: np.ndarray,
    X_eff: np.ndarray,
    cover: dict[str, dict[str, Any]],
    cover_eff: dict[str, dict[str, Any]],
) -> dict[str, Any]:
    """Every method's X errors against the physical truth ``X`` (``errors``) and the effective
    truth ``X_eff = R X`` (``errors_eff``, ``ArmData.effective_X``), failures (NaN) kept."""
    nan = (np.nan, np.nan)
    return {
        "errors": {k: nan if v is None else x_errors(v, X) for k, v in estimates.items()},
        "errors_eff": {k: nan if v is None else x_errors(v, X_eff) for k, v in estimates.items()},
        "cover": cover,
        "cover_eff": cover_eff,
    }


#: The floor: ``auto`` on the reported robot poses and the EXACT camera poses.
FLOOR = "floor (auto, camera exact)"


def floor_X(d: Any, setup: str) -> np.ndarray:
    """X from the reported robot poses and the true camera poses: the error the robot's
    systematic error alone leaves, whatever the camera; its part that is the same at every pose
    (in the flange frame) is absorbed by X and no method on these poses can remove it."""
    return handeye.calibrate(d.T_base_gripper, d.true_T_cam_target, setup=setup, force=True).X


#: The suffix of a joints variant scored with its interval less the link errors' share (the
#: same X): what the interval was before the share was added.
SHARE_LEFT_OUT = " (share left out)"


#: The suffix of an image variant scored with its interval less the share of the intrinsics
#: calibrated from the same images (``intrinsics.share``; the same X): the interval before.
INTRINSICS_LEFT_OUT = " (intrinsics' share left out)"


class _Bare:
    """A result's X with its covariance less the link errors' share (``robot_model.link_share``)
    when ``links`` and the share is in it, less the intrinsics' share (``intrinsics_share``)
    when ``intrinsics`` and it is in it."""

    def __init__(self, result: Any, links: bool = True, intrinsics: bool = False) -> None:
        self.X, self._result = result.X, result
        record = result.robot_model
        cov = result.covariance_X
        if links and cov is not None and record is not None and record.link_share_included:
            cov = cov - record.link_share[:6, :6]
        share = getattr(result, "intrinsics_share", None)
        if intrinsics and cov is not None and share is not None and share.included:
            cov = cov - share.share[:6, :6]
        self.covariance_X = cov

    def to_dict(self) -> dict[str, Any]:
        return {"uncertainty": self._result.to_dict().get("uncertainty", {})}


def without_link_share(result: Any) -> Any:
    return _Bare(result)


def without_intrinsics_share(result: Any) -> Any:
    return _Bare(result, links=False, intrinsics=True)


def render_set(task: tuple[str, str, int, str, int, dict[str, dict[str, Any]]]) -> dict[str, Any]:
    """One rendered image set: ours and every OpenCV method on the same detections."""
    from handeye.sim.arms import board_visible, render_arm_images
    from handeye.vision import (
        calibrate_from_images,
        calibrate_intrinsics,
        detect_board,
        parse_board,
    )
    from real_data import opencv_poses

    arm, setup, n, level_name, seed, variants = task
    level = LEVELS[level_name]
    key = [list(ARMS).index(arm), SETUPS.index(setup), n, list(LEVELS).index(level_name), seed, 1]
    gen = np.random.default_rng(key)
    d = simulate_arm(
        arm, n, setup=setup, errors=level.arm, rng=gen, visible=board_visible(IMAGE_BOARD)
    )
    with tempfile.TemporaryDirectory(prefix="handeye-arms-") as tmp:
        rs = render_arm_images(tmp, d, IMAGE_BOARD, rng=gen)
        dets = detect_board(tmp, IMAGE_BOARD, workers=1)
    found = [det for det in dets if det.found]
    G = d.T_base_gripper[[det.found for det in dets]]
    estimates: dict[str, np.ndarray | None] = {}
    intr = calibrate_intrinsics(found, IMAGE_BOARD)
    C = opencv_poses(found, parse_board(IMAGE_BOARD), intr.K, intr.dist)
    for name, X in opencv_all(G, C, setup).items():
        estimates[f"OpenCV {name}"] = X
    cover: dict[str, dict[str, Any]] = {}
    cover_eff: dict[str, dict[str, Any]] = {}
    diagnosis: dict[str, dict[str, Any]] = {}
    chain = ARMS[arm].chain()
    for name, options in variants.items():
        robot = {"joints": d.joint_readings, "kinematics": chain}
        if "robot_model" not in options:
            robot = {}
        try:
            ours = calibrate_from_images(
                d.T_base_gripper, dets, IMAGE_BOARD, setup=setup, **options, **robot
            )
        except handeye.HandEyeError:
            estimates[name], cover[name], cover_eff[name] = None, {"failed": True}, {"failed": True}
            continue
        estimates[name] = ours.X
        cover[name] = uncertainty(ours, rs.X)
        cover_eff[name] = uncertainty(ours, rs.effective_X)
        diagnosis[name] = diagnosed(ours, rs.effective_X)
        if robot:  # the same result, its interval without the link errors' share
            bare = without_link_share(ours)
            estimates[name + SHARE_LEFT_OUT] = ours.X
            cover[name + SHARE_LEFT_OUT] = uncertainty(bare, rs.X)
            cover_eff[name + SHARE_LEFT_OUT] = uncertainty(bare, rs.effective_X)
        bare = without_intrinsics_share(ours)  # the same result, less the intrinsics' share
        estimates[name + INTRINSICS_LEFT_OUT] = ours.X
        cover[name + INTRINSICS_LEFT_OUT] = uncertainty(bare, rs.X)
        cover_eff[name + INTRINSICS_LEFT_OUT] = uncertainty(bare, rs.effective_X)
    scores = scored(estimates, rs.X, rs.effective_X, cover, cover_eff)
    return {**scores, "found": len(found), "diagnosis": diagnosis}


def diagnosed(result: Any, X_eff: np.ndarray) -> dict[str, Any]:
    """What ``--diagnose`` needs of one image result: the error of X against ``X_eff`` in the
    tangent of its covariance, the covariance, the link errors' share in it (None without),
    the kind of interval and the corner model chosen."""
    record = result.robot_model
    link = None
    if record is not None and record.link_share_included and record.link_share is not None:
        link = record.link_share[:6, :6]
    choice = result.model_choice
    return {
        "e": tangent_error(result.X, X_eff),
        "cov": result.covariance_X,
        "link": link,
        "kind": result.calibration.uncertainty.kind if result.calibration.uncertainty else None,
        "corner": choice.chosen if choice is not None else "-",
    }


def diagnosis_table(cells: list[tuple[tuple[str, str, int], list[dict[str, Any]]]]) -> None:
    """``--diagnose``: per configuration and image variant, where the error of X against
    ``X_eff`` falls outside its interval. With ``z = C^{-1/2} e`` (``C`` the reported
    covariance), ``E[z_i^2] = 1`` in every direction when the interval is right: the mean
    ``e_i^2 / C_ii`` per axis, the rotation's and the translation's marginal chi-square (3
    each), ``|z|^2`` per dimension in the directions where the link errors' share is over 30%
    of the variance (``C^{-1/2} L C^{-1/2}``'s eigenvalues) and in the others, and the mean
    whitened error ``sqrt(n) mean(e_i / sigma_i)`` (a bias shows as |t| well above 2); the
    ellipsoid's coverage per kind of interval."""
    print(
        "| arm | setup | variant | sets | 6-dof 95% (%) | mean e^2/sigma^2, rotation x y z | "
        "translation x y z | rotation chi2 (3) | translation chi2 (3) | per dof, link-dominated "
        "(n dims) | per dof, others | bias t, rotation | translation | 6-dof 95% by kind (%) |"
    )
    print("|---|---|---|---:|---:|---|---|---:|---:|---|---:|---|---|---|")
    for (arm, setup, _), results in cells:
        names = list(dict.fromkeys(k for r in results for k in r.get("diagnosis", {})))
        for name in names:
            rows = [r["diagnosis"][name] for r in results if name in r.get("diagnosis", {})]
            rows = [d for d in rows if d["cov"] is not None and np.all(np.isfinite(d["cov"]))]
            if rows:
                print(_diagnosis_row(arm, setup, name, rows))


def _mean(values: list[float]) -> str:
    finite = [v for v in values if np.isfinite(v)]
    return f"{np.mean(finite):.2f}" if finite else "-"


def _diagnosis_row(arm: str, setup: str, name: str, rows: list[dict[str, Any]]) -> str:
    z2, rot, trans, inside, link_dof, other_dof, t, dims = [], [], [], [], [], [], [], []
    by_kind: dict[str, list[bool]] = {}
    for d in rows:
        e, C = d["e"], d["cov"]
        w, V = np.linalg.eigh((C + C.T) / 2)
        W = (V / np.sqrt(np.clip(w, 1e-300, None))) @ V.T
        z = W @ e
        L = d["link"] if d["link"] is not None else np.zeros((6, 6))
        lw, LV = np.linalg.eigh(W @ L @ W.T)
        top = LV[:, lw > 0.3]
        on = float(np.sum((top.T @ z) ** 2))
        link_dof.append(on / top.shape[1] if top.shape[1] else np.nan)
        other_dof.append((float(z @ z) - on) / (6 - top.shape[1]) if top.shape[1] < 6 else np.nan)
        dims.append(top.shape[1])
        z2.append(e**2 / np.diag(C))
        t.append(e / np.sqrt(np.diag(C)))
        rot.append(e[:3] @ np.linalg.solve(C[:3, :3], e[:3]))
        trans.append(e[3:] @ np.linalg.solve(C[3:, 3:], e[3:]))
        ok = bool(e @ np.linalg.pinv(C) @ e <= CHI2_6_95)
        inside.append(ok)
        by_kind.setdefault(str(d["kind"]), []).append(ok)
    m = np.mean(z2, axis=0)
    bias = np.mean(t, axis=0) * np.sqrt(len(t))
    kinds = ", ".join(f"{k} {100 * np.mean(v):.0f} ({len(v)})" for k, v in sorted(by_kind.items()))
    return (
        f"| {arm} | {setup} | {name} | {len(rows)} | {100 * np.mean(inside):.1f} | "
        + " ".join(f"{v:.2f}" for v in m[:3]) + " | " + " ".join(f"{v:.2f}" for v in m[3:])
        + f" | {np.mean(rot):.2f} | {np.mean(trans):.2f} | {_mean(link_dof)} "
        f"({np.mean(dims):.1f}) | {_mean(other_dof)} | "
        + " ".join(f"{v:+.1f}" for v in bias[:3]) + " | " + " ".join(f"{v:+.1f}" for v in bias[3:])
        + f" | {kinds} |"
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# tables


#: The truths scored against: the key suffix of the results and the name in the tables.
TRUTHS = {"physical": "", "effective": "_eff"}


def medians(results: list[dict[str, Any]], truth: str = "physical") -> dict[str, np.ndarray]:
    """Per method, the (rotation deg, translation mm) medians over the sets (NaN sets left out),
    against the ``physical`` or the ``effective`` truth."""
    key = "errors" + TRUTHS[truth]
    names = list(results[0][key])
    return {k: np.nanmedian(np.array([r[key][k] for r in results]), axis=0) for k in names}


def coverage(results: list[dict[str, Any]], name: str, truth: str = "physical") -> dict[str, Any]:
    """Shares inside the 95% intervals per axis and the ellipsoid, over the sets that have a
    covariance; failures and kinds."""
    flags = [r["cover" + TRUTHS[truth]][name] for r in results]
    failed = sum(1 for f in flags if f.get("failed"))
    usable = [f for f in flags if f.get("inside") is not None]
    kinds = sorted({str(f["kind"]) for f in flags if f.get("kind") is not None})
    if not usable:
        return {"failed": failed, "n": 0, "kinds": kinds}
    inside = np.mean([f["inside"] for f in usable], axis=0)
    return {
        "failed": failed,
        "n": len(usable),
        "rot": (inside[:3].min(), inside[:3].max()),
        "trans": (inside[3:].min(), inside[3:].max()),
        "ellipsoid": float(np.mean([f["ellipsoid"] for f in usable])),
        "kinds": kinds,
    }


def best(med: dict[str, np.ndarray], axis: int) -> str:
    cv = {k: v for k, v in med.items() if k.startswith("OpenCV") and np.isfinite(v[axis])}
    return min(cv, key=lambda k: cv[k][axis])


def pct(lo_hi: tuple[float, float] | float) -> str:
    if isinstance(lo_hi, tuple):
        return f"{100 * lo_hi[0]:.1f}-{100 * lo_hi[1]:.1f}"
    return f"{100 * lo_hi:.1f}"


def in_band(x: float) -> bool:
    return COVERAGE[0] <= x <= COVERAGE[1]


def summary_table(
    cells: list[tuple[tuple[str, str, int], list[dict[str, Any]]]],
    ours: list[str],
    truth: str = "physical",
) -> dict[str, int]:
    """The main table: per configuration and variant, the medians, the ratios to the best
    OpenCV method, the targets and the coverage; returns the counts of targets met."""
    print(
        "| arm | setup | poses | variant | rotation (deg) | best OpenCV rotation | ratio | "
        "translation (mm) | best OpenCV translation | ratio | targets (t <= 0.8, r <= 1.0) | "
        "95% per axis, rotation (%) | translation (%) | 6-dof 95% ellipsoid (%) | failed | kind |"
    )
    print("|---|---|---:|---|---:|---|---:|---:|---|---:|---|---:|---:|---:|---:|---|")
    met = {"translation": 0, "rotation": 0, "both": 0, "ellipsoid": 0, "axes": 0, "rows": 0}
    for (arm, setup, n), results in cells:
        med = medians(results, truth)
        br, bt = best(med, 0), best(med, 1)
        for name in ours:
            rr, rt = med[name][0] / med[br][0], med[name][1] / med[bt][1]
            cov = coverage(results, name, truth)
            ok_t, ok_r = rt <= TARGET_TRANSLATION, rr <= TARGET_ROTATION
            met["rows"] += 1
            met["translation"] += ok_t
            met["rotation"] += ok_r
            met["both"] += ok_t and ok_r
            cells_cov = "- | - | -"
            if cov["n"]:
                cells_cov = f"{pct(cov['rot'])} | {pct(cov['trans'])} | {pct(cov['ellipsoid'])}"
                met["ellipsoid"] += in_band(cov["ellipsoid"])
                met["axes"] += all(in_band(x) for x in (*cov["rot"], *cov["trans"]))
            verdict = f"t {'met' if ok_t else 'missed'}, r {'met' if ok_r else 'missed'}"
            print(
                f"| {arm} | {setup} | {n} | {name} | {med[name][0]:.4f} | {med[br][0]:.4f} "
                f"({br[7:]}) | {rr:.2f} | {med[name][1]:.3f} | {med[bt][1]:.3f} ({bt[7:]}) | "
                f"{rt:.2f} | {verdict} | {cells_cov} | {cov['failed']} | "
                f"{', '.join(cov['kinds']) or '-'} |"
            )
    return met


def methods_table(
    cells: list[tuple[tuple[str, str, int], list[dict[str, Any]]]], truth: str = "physical"
) -> None:
    """Every method's medians, rotation (deg) / translation (mm), per configuration."""
    configs = [c for c, _ in cells]
    meds = [medians(r, truth) for _, r in cells]
    names = list(dict.fromkeys(k for m in meds for k in m))
    print("| method | " + " | ".join(f"{a} {s} {n}" for a, s, n in configs) + " |")
    print("|---|" + "---:|" * len(configs))
    for name in names:
        row = [
            f"{m[name][0]:.4f} / {m[name][1]:.3f}" if name in m and np.all(np.isfinite(m[name]))
            else "-"
            for m in meds
        ]  # fmt: skip
        print(f"| {name} | " + " | ".join(row) + " |")


#: What each truth is, for the tables' headings.
TRUTH_TEXT = {
    "physical": "against the physical truth X",
    "effective": "against the effective truth X_eff = R X (the flange part R of the arm's error "
    "absorbed: ArmData.effective_X)",
}


def print_tables(
    cells: list[tuple[tuple[str, str, int], list[dict[str, Any]]]],
    ours: list[str],
    truth: str,
    sets: int,
) -> None:
    """The summary table, its count of targets met, and every method's medians, against one
    truth."""
    print(f"#### X error {TRUTH_TEXT[truth]}\n")
    print(f"Median over {sets} sets per configuration.\n")
    met = summary_table(cells, ours, truth)
    print(
        f"\nTargets over {met['rows']} rows ({truth} truth): translation <= "
        f"{TARGET_TRANSLATION}x best OpenCV in {met['translation']}, rotation <= "
        f"{TARGET_ROTATION}x in {met['rotation']}, both in {met['both']}; 6-dof ellipsoid "
        f"coverage in 90-97% in {met['ellipsoid']}, every axis in 90-97% in {met['axes']}.\n"
    )
    print(f"All methods, median rotation (deg) / translation (mm), {truth} truth:\n")
    methods_table(cells, truth)
    print()


def run_cells(args: argparse.Namespace, level: str, variants: dict[str, dict[str, Any]]) -> list:
    from accuracy import run_trials  # the same folder: run as a script

    cells = []
    for arm in args.arms:
        for setup in args.setups:
            for n in args.poses:
                tasks = [(arm, setup, n, level, s, variants) for s in range(args.sets)]
                fn: Any = render_set if args.images else run_set
                label = f"{level} {arm} {setup} {n} poses"
                cells.append(((arm, setup, n), run_trials(fn, tasks, args.processes, label)))
    return cells


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--sets", type=int, default=None, help="sets per configuration (200; 30 with --images)"
    )
    parser.add_argument("--arms", nargs="+", choices=list(ARMS), default=list(ARMS))
    parser.add_argument("--setups", nargs="+", choices=SETUPS, default=list(SETUPS))
    parser.add_argument(
        "--poses",
        nargs="+",
        type=int,
        default=None,
        help="poses per set (10 20 40; 12 with --images)",
    )
    parser.add_argument("--levels", nargs="+", choices=list(LEVELS), default=["realistic"])
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="NAME=JSON",
        help="a handeye variant: keywords of handeye.calibrate as a JSON object",
    )
    parser.add_argument(
        "--truth",
        nargs="+",
        choices=list(TRUTHS),
        default=list(TRUTHS),
        help="score against the physical X, the effective X_eff = R X, or both (default)",
    )
    parser.add_argument("--processes", type=int, default=1)
    parser.add_argument("--images", action="store_true", help="rendered image sets (slow)")
    parser.add_argument("--smoke", action="store_true", help="a tiny run for the test suite")
    parser.add_argument(
        "--diagnose",
        action="store_true",
        help="with --images: where the error of X falls outside its interval (diagnosis_table)",
    )
    args = parser.parse_args()
    variants = dict(IMAGE_VARIANTS if args.images else VARIANTS)
    for text in args.variant:
        name, options = parse_variant(text, args.images)
        variants[name] = options
    for name, options in variants.items():
        check_variant(name, options, args.images)
    if args.smoke:
        args.sets, args.arms, args.setups = 2, args.arms[:1], args.setups
        args.poses = [8 if args.images else 10]
    args.sets = args.sets or (30 if args.images else 200)
    args.poses = args.poses or ([12] if args.images else list(POSES))
    if min(args.poses) < 3 or args.sets < 1:
        sys.exit("--poses must be at least 3 and --sets at least 1")
    import cv2

    ours = list(variants)
    if args.images:  # each joints variant also with its interval less the link errors' share
        ours += [n + SHARE_LEFT_OUT for n, o in variants.items() if "robot_model" in o]
        ours += [n + INTRINSICS_LEFT_OUT for n in variants]  # and less the intrinsics' share
    print(
        f"{args.sets} seeded sets per configuration; OpenCV {cv2.__version__}; handeye "
        f"{handeye.__version__}; variants: "
        + json.dumps(variants)
        + (f"; rendered images of {IMAGE_BOARD}" if args.images else "")
        + ("; SMOKE run" if args.smoke else "")
    )
    started = time.perf_counter()
    for level in args.levels:
        cells = run_cells(args, level, variants)
        print(f"\n### Level `{level}`: {LEVELS[level].describe()}\n")
        for truth in args.truth:
            print_tables(cells, ours, truth, args.sets)
        if args.images and args.diagnose:
            print("#### Where the error of X against X_eff leaves its interval\n")
            diagnosis_table(cells)
            print()
    print(
        f"\n({time.perf_counter() - started:.0f} s; levels: "
        + json.dumps({k: asdict(LEVELS[k]) for k in args.levels})
        + ")"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
