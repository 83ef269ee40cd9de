r"""Several cameras on one robot: :func:`calibrate_cameras` and its :class:`MultiCameraCalibration`.

A stereo head or a wrist camera plus a second one on the gripper (eye-in-hand, one board: an X
per camera, ONE ``Y = T_base_target``), or several fixed cameras watching one target on the
gripper (eye-to-hand: ONE ``X = T_gripper_target``, a ``Y = T_base_cam`` per camera); with
``shared_target=False`` every camera has its own X and Y. All cameras share the robot poses, and
the robot's error at a pose is common to every camera that saw it: the joint maximum likelihood
(:mod:`handeye.estimation.cameras`) models that with one latent true gripper pose per robot pose.

Pipeline. Each camera is first calibrated alone by ``auto`` (:func:`handeye.calibrate`: the
doctor, the robust start, its inliers, its noise levels); the joint fit starts there, keeps for
each camera the poses its own fit kept, and estimates the noise levels (robot shared, one pair per
camera) by variance components unless given.

Camera to camera. ``T_cam0_cam[c] = X_0^-1 X_c`` (eye-in-hand) or ``Y_0^-1 Y_c`` (eye-to-hand),
with its (6, 6) covariance to first order from the joint one: for ``Z = A^-1 B`` with ``A <-
(exp([alpha]) R_A, t_A + beta)`` and ``B <- (exp([gamma]) R_B, t_B + delta)``, ``Z <- (exp([rho])
R_Z, t_Z + tau)`` with

.. math::
    \rho = R_A^T(\gamma - \alpha), \qquad
    \tau = R_A^T(\delta - \beta) + R_A^T [t_B - t_A]_\times \alpha,

the tangent convention of :attr:`handeye.Calibration.covariance_X` (rotation in the parent frame,
here camera 0's).

Missing views: a camera pose of all NaN is a pose that camera did not see; it is left out for that
camera only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.calibration import calibrate
from handeye.diagnostics.quality import pose_residuals
from handeye.errors import ConventionError, DegenerateMotionError, InputError
from handeye.estimation.cameras import Observations, RigFit, Shared, fit_camera_rig
from handeye.estimation.model import NoiseModel, check_loss
from handeye.geometry import skew, transform_inverse
from handeye.poses import check_setup
from handeye.records import NoiseLevels, Refinement, jsonable
from handeye.result import Calibration, Frames, _transform_dict
from handeye.validation import REPAIR_ATOL, check_transforms, nearest_rotations

__all__ = ["MultiCameraCalibration", "calibrate_cameras", "relative_covariance"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class MultiCameraCalibration:
    """The result of :func:`calibrate_cameras`, built once.

    Attributes
    ----------
    setup, names, shared_target:
        As requested; ``names[c]`` is camera c's frame name.
    cameras:
        One :class:`~handeye.Calibration` per camera with the joint X, Y and their covariances,
        the residuals of that camera's poses at the joint estimate, the joint noise levels and
        fit; its doctor, screening and closed form are those of its own ``auto`` start.
    T_cam0_cam, covariance_cam0_cam:
        (k, 4, 4) camera c's pose in camera 0 and its (k, 6, 6) covariance (module docstring;
        zero for camera 0).
    seen:
        (k, n) which robot poses each camera saw (a pose of NaN: not seen).
    used:
        (k, n) the poses each camera contributed to the joint fit (seen and kept by its start).
    alone:
        Each camera calibrated alone (the start), for comparison.
    fit:
        The joint fit (covariance of every block, noise levels, convergence).
    """

    setup: str
    names: tuple[str, ...]
    shared_target: bool
    cameras: tuple[Calibration, ...]
    T_cam0_cam: Array
    covariance_cam0_cam: Array
    seen: NDArray[np.bool_]
    used: NDArray[np.bool_]
    alone: tuple[Calibration, ...] = field(repr=False)
    fit: RigFit = field(repr=False)

    @property
    def X(self) -> Array:
        """Camera 0's X (as a one-camera result)."""
        return self.cameras[0].X

    @property
    def Y(self) -> Array:
        """Camera 0's Y (as a one-camera result)."""
        return self.cameras[0].Y

    @property
    def calibration(self) -> Calibration:
        """Camera 0's calibration: what the report and the exports show as the main result."""
        return self.cameras[0]

    @property
    def final_fit(self) -> Refinement | None:
        """The joint fit (as camera 0's; :class:`~handeye.result.CalibrationResult`)."""
        return self.cameras[0].refinement

    @property
    def corner_refinement(self) -> None:
        """None: the joint fit is on poses (:class:`~handeye.result.CalibrationResult`)."""
        return None

    def to_dict(self) -> dict[str, Any]:
        """Camera 0's JSON result (old readers see one camera) plus ``cameras``: per camera its
        ``name``, ``X``, ``Y``, ``T_cam0_cam`` (the shape of ``X``), ``n_poses`` used,
        ``residuals`` (RMS) and ``noise``."""
        out = self.cameras[0].to_dict()
        entries = []
        for c, cal in enumerate(self.cameras):
            one = cal.to_dict()
            entries.append(
                {
                    "name": self.names[c],
                    "X": one["X"],
                    "Y": one["Y"],
                    "T_cam0_cam": _transform_dict(
                        self.T_cam0_cam[c],
                        self.names[0],
                        self.names[c],
                        self.covariance_cam0_cam[c],
                    ),
                    "n_poses": int(self.used[c].sum()),
                    "residuals": {
                        "rotation_rms_deg": cal.residuals.rotation_rms_deg,
                        "translation_rms_mm": cal.residuals.translation_rms_mm,
                    },
                    "noise": one["diagnostics"].get("noise"),
                }
            )
        out["cameras"] = jsonable(entries)
        return out

    def __str__(self) -> str:
        """Camera 0's summary, then a line per camera: poses used, ``T_cam0_cam`` and its
        1-sigma."""
        lines = [
            str(self.cameras[0]),
            f"  {len(self.names)} cameras (joint; T_{self.names[0]}_cam, 1 sigma):",
        ]
        for c, name in enumerate(self.names):
            t = 1e3 * self.T_cam0_cam[c][:3, 3]
            sd = np.sqrt(np.clip(np.diag(self.covariance_cam0_cam[c]), 0.0, None))
            lines.append(
                f"    {name}: {int(self.used[c].sum())} poses, t = [{t[0]:.2f}, {t[1]:.2f}, "
                f"{t[2]:.2f}] mm, 1 sigma [{', '.join(f'{v:.2f}' for v in 1e3 * sd[3:])}] mm, "
                f"[{', '.join(f'{v:.3f}' for v in np.degrees(sd[:3]))}] deg"
            )
        return "\n".join(lines)


def relative_covariance(A: Array, B: Array, cov_AA: Array, cov_AB: Array, cov_BB: Array) -> Array:
    """The (6, 6) covariance of ``Z = A^-1 B`` from the joint covariance of A and B (module
    docstring: ``(rho, tau) = J_A (alpha, beta) + J_B (gamma, delta)``)."""
    RAt = A[:3, :3].T
    JA, JB = np.zeros((6, 6)), np.zeros((6, 6))
    JA[0:3, 0:3] = -RAt
    JA[3:6, 0:3] = RAt @ skew(B[:3, 3] - A[:3, 3])
    JA[3:6, 3:6] = -RAt
    JB[0:3, 0:3] = RAt
    JB[3:6, 3:6] = RAt
    cov = JA @ cov_AA @ JA.T + JB @ cov_BB @ JB.T + JA @ cov_AB @ JB.T + JB @ cov_AB.T @ JA.T
    return np.asarray(0.5 * (cov + cov.T), dtype=np.float64)


def _camera_poses(T: npt.ArrayLike, n: int, c: int, name: str) -> tuple[Array, NDArray[np.bool_]]:
    """Camera c's poses (n, 4, 4) with the seen ones checked, and which were seen (a pose of
    all NaN is a missing view; InputError naming the camera and the pose otherwise)."""
    arr = np.array(T, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[1:] != (4, 4):
        raise InputError(f"camera {c} ({name}): expected poses of shape (n, 4, 4), got {arr.shape}")
    if len(arr) != n:
        raise InputError(
            f"camera {c} ({name}): {len(arr)} poses, the robot has {n} (one camera pose per robot "
            "pose; a pose the camera did not see is a pose of NaN)"
        )
    nan = np.isnan(arr).reshape(n, 16)
    partly = np.flatnonzero(nan.any(axis=1) & ~nan.all(axis=1))
    if len(partly):
        raise InputError(
            f"camera {c} ({name}) pose {int(partly[0])}: partly NaN (a missing view is all NaN)"
        )
    seen = np.asarray(~nan.all(axis=1), dtype=bool)
    if seen.sum() < 3:
        raise InputError(f"camera {c} ({name}): saw {int(seen.sum())} poses; at least 3 needed")
    label = f"camera {c} ({name}) T_cam_target"
    check_transforms(arr[seen], label, rotation_atol=REPAIR_ATOL)
    arr[seen] = nearest_rotations(arr[seen], label)[0]  # printed rotations, as calibrate does
    return arr, seen


def _shared(setup: str, shared_target: bool) -> Shared:
    if not shared_target:
        return None
    return "Y" if setup == "eye-in-hand" else "X"


def _alone(
    G: Array, C: Array, seen: NDArray[np.bool_], setup: str, frames: Frames, noise: Any, opts: Any
) -> tuple[Calibration, NDArray[np.bool_]]:
    """One camera calibrated alone on its seen poses, and the robot poses it keeps (n,); an
    input or degenerate-motion error names the camera."""
    try:
        cal = calibrate(G[seen], C[seen], setup=setup, frames=frames, noise=noise, **opts)
    except ConventionError:  # the doctor's findings, raised as they are (they name the fix)
        raise
    except InputError as exc:
        raise InputError(f"camera {frames.camera}: {exc}") from exc
    except DegenerateMotionError as exc:
        raise DegenerateMotionError(
            f"camera {frames.camera}: {exc}", unobservable=exc.unobservable, axis=exc.axis
        ) from exc
    obs = cal.observability
    if obs is not None and obs.rank_deficiency > 0:
        raise DegenerateMotionError(
            f"camera {frames.camera}: its motions do not determine "
            f"{', '.join(obs.unobservable)}; the joint calibration needs every camera's "
            "transforms determined (add poses that rotate about another axis)",
            unobservable=list(obs.unobservable),
        )
    used = np.zeros(len(G), dtype=bool)
    used[np.flatnonzero(seen)[cal.inliers]] = True
    return cal, used


def _noise_start(alone: Sequence[Calibration], noise: Sequence[NoiseModel] | None) -> Array:
    """(k, 4) levels per camera: given, or each camera's own ``auto`` estimate."""
    if noise is not None:
        return np.stack([m.checked().as_array() for m in noise])
    levels = [cal.noise.model.as_array() for cal in alone if cal.noise is not None]
    if len(levels) != len(alone):
        raise InputError("every camera's start must estimate its noise levels (method 'auto')")
    return np.stack(levels)


def calibrate_cameras(
    T_base_gripper: npt.ArrayLike,
    T_cam_targets: Sequence[npt.ArrayLike],
    *,
    setup: str = "eye-in-hand",
    names: Sequence[str] | None = None,
    shared_target: bool = True,
    noise: NoiseModel | Sequence[NoiseModel] | None = None,
    frames: Frames | None = None,
    loss: str = "none",
    seed: int = 0,
) -> MultiCameraCalibration:
    """Calibrate several cameras on one robot jointly (module docstring).

    Parameters
    ----------
    T_base_gripper:
        (n, 4, 4) robot poses, metres.
    T_cam_targets:
        One (n, 4, 4) array per camera (at least 2): camera c's target pose at robot pose i, or
        all NaN where camera c did not see the target.
    setup:
        ``"eye-in-hand"`` (an X per camera, one Y: the board) or ``"eye-to-hand"`` (one X: the
        target on the gripper, a Y per camera).
    names:
        Camera frame names (default ``camera0``, ``camera1``, ...).
    shared_target:
        False: every camera sees its own target (an X and a Y per camera).
    noise:
        Noise levels (one model for all cameras, or one per camera; the robot's levels are taken
        from camera 0's); estimated jointly when not given.
    frames:
        Names of base, gripper and target (the camera names come from ``names``).
    loss, seed:
        As :func:`handeye.calibrate` (the loss also on the joint fit's camera rows).

    Returns
    -------
    MultiCameraCalibration
    """
    checked_setup = check_setup(setup)
    checked_loss = check_loss(loss)
    G = check_transforms(T_base_gripper, "T_base_gripper", rotation_atol=REPAIR_ATOL)
    G = nearest_rotations(G, "T_base_gripper")[0]
    k = len(T_cam_targets)
    if k < 2:
        raise InputError(f"calibrate_cameras needs at least 2 cameras, got {k} (one: calibrate)")
    names = tuple(names) if names is not None else tuple(f"camera{c}" for c in range(k))
    if len(names) != k or len(set(names)) != k:
        raise InputError(f"names: {k} distinct camera names expected, got {list(names)}")
    models = [noise] * k if isinstance(noise, NoiseModel) else noise
    if models is not None and len(models) != k:
        raise InputError(f"noise: one model or one per camera ({k}), got {len(models)}")
    base = frames or Frames()
    cams = [_camera_poses(T, len(G), c, names[c]) for c, T in enumerate(T_cam_targets)]
    opts = {"loss": checked_loss, "seed": seed}
    started = [
        _alone(
            G, C, seen, checked_setup, replace(base, camera=names[c]), models and models[c], opts
        )
        for c, (C, seen) in enumerate(cams)
    ]
    alone = tuple(cal for cal, _ in started)
    used = np.stack([u for _, u in started])
    levels = _noise_start(alone, models)
    cam_idx, pose_idx = np.nonzero(used)
    obs = Observations(
        cam_idx.astype(np.int64),
        pose_idx.astype(np.int64),
        np.stack([cams[c][0][i] for c, i in zip(cam_idx, pose_idx, strict=True)]),
    )
    fit = fit_camera_rig(
        G,
        obs,
        np.stack([cal.X for cal in alone]),
        np.stack([cal.Y for cal in alone]),
        setup=checked_setup,
        shared=_shared(checked_setup, shared_target),
        robot_noise=np.sqrt(np.mean(levels[:, :2] ** 2, axis=0))
        if models is None
        else levels[0, :2],
        camera_noise=levels[:, 2:],
        estimate_noise=models is None,
        loss=checked_loss,
    )
    cameras = tuple(
        _joint_camera(alone[c], fit, c, G, cams[c][0], used[c], given=models is not None)
        for c in range(k)
    )
    T_rel, cov_rel = _camera_to_camera(fit, checked_setup)
    return MultiCameraCalibration(
        checked_setup,
        names,
        shared_target,
        cameras,
        T_rel,
        cov_rel,
        np.stack([seen for _, seen in cams]),
        used,
        alone,
        fit,
    )


def _joint_camera(
    start: Calibration,
    fit: RigFit,
    c: int,
    G: Array,
    C: Array,
    used: NDArray[np.bool_],
    *,
    given: bool,
) -> Calibration:
    """Camera c's calibration at the joint estimate (its own start's records kept)."""
    bx, by = int(fit.x_block[c]), int(fit.y_block[c])
    X, Y = fit.X[c], fit.Y[c]
    level = NoiseModel.from_array(np.concatenate([fit.robot_noise, fit.camera_noise[c]]))
    report = fit.report
    loss = start.refinement.loss if start.refinement is not None else "none"
    return replace(
        start,
        X=X,
        Y=Y,
        covariance_X=fit.block_covariance(bx, bx),
        covariance_Y=fit.block_covariance(by, by),
        residuals=pose_residuals(G[used], C[used], X, Y, start.setup),
        inliers=np.ones(int(used.sum()), dtype=bool),
        T_base_gripper=G[used],
        T_cam_target=C[used],
        noise=NoiseLevels("given" if given else "estimated", level),
        refinement=Refinement(
            report.iterations, report.converged, report.message, report.cost, loss
        ),
        uncertainty=None,
    )


def _camera_to_camera(fit: RigFit, setup: str) -> tuple[Array, Array]:
    """``T_cam0_cam`` (k, 4, 4) and their covariances (k, 6, 6) (module docstring)."""
    T = fit.X if setup == "eye-in-hand" else fit.Y
    blocks = fit.x_block if setup == "eye-in-hand" else fit.y_block
    a = int(blocks[0])
    rel, cov = [], []
    for c in range(len(T)):
        b = int(blocks[c])
        rel.append(transform_inverse(T[0]) @ T[c])
        if b == a:
            cov.append(np.zeros((6, 6)))
            continue
        cov.append(
            relative_covariance(
                T[0],
                T[c],
                fit.block_covariance(a, a),
                fit.block_covariance(a, b),
                fit.block_covariance(b, b),
            )
        )
    return np.stack(rel), np.stack(cov)
