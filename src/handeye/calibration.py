"""Layer 6: ``handeye.calibrate``, the pipeline from poses to a :class:`Calibration`.

Setups (DESIGN.md):

- eye-in-hand: ``T_base_gripper[i] @ X @ T_cam_target[i] = Y`` with ``X = T_gripper_cam``,
  ``Y = T_base_target``;
- eye-to-hand: ``T_base_gripper[i] @ X = Y @ T_cam_target[i]`` with ``X = T_gripper_target``,
  ``Y = T_base_cam``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye import solvers
from handeye.diagnostics import pose_residuals
from handeye.diagnostics.doctor import apply_fixes, diagnose
from handeye.errors import ConventionError, InputError
from handeye.estimation.likelihood import fit_maximum_likelihood
from handeye.estimation.model import LOSSES, NoiseModel
from handeye.estimation.noise import NoiseEstimate, chain_mahalanobis, estimate_noise
from handeye.estimation.robust import INLIER_SHARE, congruence_outliers, ransac
from handeye.geometry import average_transforms
from handeye.motions import SETUPS, PoseMotions, camera_chain
from handeye.result import Calibration, Frames
from handeye.solvers.daniilidis import degeneracy_error, solve_motions
from handeye.validation import check_same_length, check_transforms

__all__ = ["calibrate", "calibrate_auto", "estimate_Y"]

Array = NDArray[np.float64]


def estimate_Y(T_base_gripper: Array, X: Array, C: Array) -> Array:
    """Y from X: the SE(3) mean of ``T_base_gripper[i] @ X @ C[i]`` over the poses."""
    return average_transforms(T_base_gripper @ X @ C)


def calibrate(
    T_base_gripper: npt.ArrayLike,
    T_cam_target: npt.ArrayLike,
    *,
    setup: str = "eye-in-hand",
    method: str = "auto",
    pairing: str = "all",
    frames: Frames | None = None,
    noise: NoiseModel | None = None,
    loss: str = "none",
    strict: bool = False,
    fix_conventions: bool = False,
    seed: int = 0,
) -> Calibration:
    """Calibrate X and Y from robot poses and camera poses.

    Parameters
    ----------
    T_base_gripper:
        (n, 4, 4) gripper poses in the robot base frame, metres.
    T_cam_target:
        (n, 4, 4) target poses in the camera frame (e.g. from PnP), metres.
    setup:
        ``"eye-in-hand"`` (camera on the gripper) or ``"eye-to-hand"`` (camera fixed).
    method:
        ``"auto"`` (default: the robust maximum-likelihood pipeline, :func:`calibrate_auto`) or a
        registered closed-form name (:func:`handeye.solvers.names`); a closed-form name runs that
        solver alone, with no refinement, so it can be compared with peers.
    pairing:
        Motions for the AX=XB solvers: ``"all"`` pairs (default), ``"consecutive"`` or
        ``"reference"`` (every pose against the first).
    frames:
        Frame names for the result and the exports.
    noise:
        ``auto`` only: the noise levels of the robot and the camera; estimated from the data
        when not given (the result says which).
    loss:
        ``auto`` only: robust loss of the final refinement, ``"none"`` (Gaussian, the most
        accurate once outliers are removed), ``"huber"`` or ``"cauchy"`` (heavy tails).
    strict:
        ``auto`` only: raise :class:`~handeye.errors.DegenerateMotionError` when the motions do not
        determine X, instead of returning the observable part with the rest fixed by a documented
        choice (the closed-form methods always raise).
    fix_conventions:
        ``auto`` only: when the convention doctor (:func:`handeye.diagnose`) finds inverted poses,
        swapped files or mixed units, apply its fixes and record them in the result, instead of
        raising :class:`~handeye.errors.ConventionError`.
    seed:
        ``auto`` only: seed of the random minimal sets (results are repeatable).

    Returns
    -------
    Calibration

    Raises
    ------
    InputError
        Malformed poses, mismatched lengths, unknown setup, method, pairing or loss.
    ConventionError
        ``auto``: the doctor found a convention mistake (its message says the fix), unless
        ``fix_conventions``.
    DegenerateMotionError
        The motions cannot determine X (closed forms, or ``strict``).
    """
    if setup not in SETUPS:
        raise InputError(f"unknown setup {setup!r}; expected one of: {', '.join(SETUPS)}")
    if loss not in LOSSES:
        raise InputError(f"unknown robust loss {loss!r}; expected one of: {', '.join(LOSSES)}")
    solver = None if method == "auto" else solvers.get(method)
    G = check_transforms(T_base_gripper, "T_base_gripper")
    T_ct = check_transforms(T_cam_target, "T_cam_target")
    check_same_length(G, T_ct, "T_base_gripper", "T_cam_target")
    if len(G) < 3:
        raise InputError(f"at least 3 poses are needed (2 motions); got {len(G)}")
    frames = frames or Frames()
    if solver is None:
        diagnosis = diagnose(G, T_ct, setup=setup)
        notes: list[str] = []
        if diagnosis.findings:
            if not fix_conventions:
                raise ConventionError(
                    "the poses break a convention: "
                    + "; ".join(
                        f"[{f.code}] {f.message} (fix: {f.fix})" for f in diagnosis.findings
                    )
                    + ". Pass fix_conventions=True (--fix-conventions) to apply the fixes.",
                    diagnosis.findings,
                )
            G, T_ct, notes = apply_fixes(G, T_ct, diagnosis)
        result = calibrate_auto(
            G,
            T_ct,
            setup=setup,
            frames=frames,
            noise=noise.checked() if noise else None,
            loss=loss,
            strict=strict,
            seed=seed,
        )
        result.diagnostics["doctor"] = diagnosis.to_dict()
        result.warnings.extend(notes + diagnosis.warnings)
        return result
    return _calibrate_closed_form(G, T_ct, solver, setup=setup, pairing=pairing, frames=frames)


def _calibrate_closed_form(
    G: Array, T_ct: Array, solver: solvers.Solver, *, setup: str, pairing: str, frames: Frames
) -> Calibration:
    C = camera_chain(T_ct, setup)
    diagnostics: dict[str, Any] = {"n_poses": len(G), "solver": solver.name}
    if solver.solve_motions is not None:
        result = solver.solve_motions(PoseMotions(G, C, pairing=pairing))
        X = result.X
        Y = estimate_Y(G, X, C)
        diagnostics["pairing"] = pairing
    else:
        assert solver.solve_poses is not None
        result = solver.solve_poses(G, C)
        X = result.X
        assert result.Y is not None
        Y = result.Y
    diagnostics.update(
        motions_used=result.motions_used,
        motions_excluded=result.motions_excluded,
        singular_values=result.singular_values,
        **result.info,
    )
    return Calibration(
        X=X,
        Y=Y,
        setup=setup,
        method=solver.name,
        frames=frames,
        residuals=pose_residuals(G, T_ct, X, Y, setup),
        inliers=np.ones(len(G), dtype=bool),
        diagnostics=diagnostics,
        T_base_gripper=G,
        T_cam_target=T_ct,
    )


#: With the noise estimated from fewer poses than this, the covariance is said to be optimistic
#: (95% intervals: about 90% coverage at 5 poses, 93% at 10; docs/benchmarks.md).
FEW_POSES = 10
FEW_POSES_WARNING = "the noise levels are estimated from only"
#: Rounds of (inlier test, noise estimate, fit) until the inliers no longer change.
MAX_INLIER_ROUNDS = 3


def inlier_bound(n_poses: int, *, estimated: bool) -> float:
    """The bound on a pose's squared Mahalanobis distance ``d^2`` (6 residuals) in the inlier test.

    With the noise levels given, ``d^2`` is chi-square(6): the bound is its 99.9% quantile
    (22.46). With the levels estimated from the same ``n`` poses (REML, ``nu = 6n - 12 - 3``
    degrees of freedom left), ``d^2 / 6`` is an F(6, nu) variate, whose tail is wider at small n:
    the bound is ``6 F_0.999(6, nu)`` (42.6 at 5 poses, 27.6 at 10, 23.2 at 50).
    """
    from scipy.special import fdtri, gammaincinv

    if not estimated:
        return 2.0 * float(gammaincinv(3.0, INLIER_SHARE))
    nu = max(6 * n_poses - 15, 1)
    return 6.0 * float(fdtri(6.0, nu, INLIER_SHARE))


def _gauge_fixed(X: Array, deficiency: int, axis: Array) -> Array:
    """The documented choice for the undetermined part of X: its translation along the common
    rotation axis is set to zero (the camera origin in the plane through the gripper origin
    perpendicular to the axis). The rotation about the axis (one screw axis) is left as the
    closed form returned it and reported as undetermined."""
    X = X.copy()
    X[:3, 3] -= (X[:3, 3] @ axis) * axis
    return X


def calibrate_auto(
    G: Array,
    T_ct: Array,
    *,
    setup: str,
    frames: Frames,
    noise: NoiseModel | None,
    loss: str,
    strict: bool,
    seed: int,
) -> Calibration:
    """The ``auto`` pipeline on validated poses.

    1. Screw-congruence pre-filter (eq. 15): poses whose motions cannot be right, whatever X is.
    2. RANSAC over minimal sets of three poses (dual-quaternion solver), least median of squares.
    3. The dual-quaternion solver on the inliers (degeneracy checked: raise if ``strict``, else fix
       the undetermined part by :func:`_gauge_fixed` and hold it fixed below).
    4. Noise levels: given, or estimated by REML (:func:`~handeye.estimation.noise.estimate_noise`).
    5. Maximum likelihood on the absolute poses of every pose the pre-filter kept, with a Cauchy
       loss, from the closed-form start.
    6. The model-based inlier test (each pose's Mahalanobis distance within
       :func:`inlier_bound`) on every pose; noise re-estimated on the inliers; maximum likelihood
       on the inliers with ``loss``; repeated until the inliers no longer change. The covariance
       is that of the last fit.
    """
    n = len(G)
    C = camera_chain(T_ct, setup)
    warnings: list[str] = []
    motions = PoseMotions(G, C)
    flagged, scores = congruence_outliers(motions)
    start = ransac(G, T_ct, motions, setup=setup, candidates=~flagged, rng=seed)
    inliers = start.inliers & ~flagged
    if inliers.sum() < 3:
        inliers = start.inliers if start.inliers.sum() >= 3 else np.ones(n, dtype=bool)
    closed = solve_motions(PoseMotions(G[inliers], C[inliers]), strict=False)
    deficiency, axis = closed.rank_deficiency, closed.axis
    fixed: Array | None = None
    unobservable: list[str] = []
    X0 = closed.X
    if deficiency:
        error = degeneracy_error(deficiency, axis)
        if strict:
            raise error
        unobservable = error.unobservable
        warnings.append(f"{error} X is returned with that part fixed by a documented choice.")
        X0 = _gauge_fixed(X0, deficiency, axis)
    Y0 = estimate_Y(G[inliers], X0, C[inliers])

    if deficiency:  # hold the documented choice: X's offset along (and rotation about) the axis
        fixed = np.zeros((deficiency, 12))
        fixed[0, 3:6] = axis
        if deficiency > 1:
            fixed[1, 0:3] = axis
    estimate: NoiseEstimate | None = None

    def noise_at(X: Array, Y: Array, mask: NDArray[np.bool_]) -> NoiseModel:
        nonlocal estimate
        if noise is not None:
            return noise
        estimate = estimate_noise(
            G[mask], T_ct[mask], X, Y, setup=setup, start=estimate, fixed=fixed
        )
        return estimate.model

    model = noise_at(X0, Y0, inliers)
    # a robust fit on every pose the pre-filter kept: RANSAC only gave the start
    kept = ~flagged if np.sum(~flagged) >= 3 else np.ones(n, dtype=bool)
    fit = fit_maximum_likelihood(
        G[kept], T_ct[kept], X0, Y0, setup=setup, noise=model, loss="cauchy", fixed=fixed
    )
    previous: NDArray[np.bool_] | None = None
    fell_back = False
    for _ in range(MAX_INLIER_ROUNDS):
        bound = inlier_bound(int(kept.sum()), estimated=noise is None)
        tested = chain_mahalanobis(G, T_ct, fit.X, fit.Y, setup=setup, noise=model) <= bound
        if tested.sum() < 3:
            tested, fell_back = np.ones(n, dtype=bool), True
        if previous is not None and np.array_equal(tested, previous):
            break
        previous = tested
        model = noise_at(fit.X, fit.Y, tested)
        fit = fit_maximum_likelihood(
            G[tested],
            T_ct[tested],
            fit.X,
            fit.Y,
            setup=setup,
            noise=model,
            loss=loss,
            fixed=fixed,
        )
    assert previous is not None
    inliers = previous
    if fell_back:
        warnings.append("the inlier test kept fewer than 3 poses; all poses were used")
    if noise is None and inliers.sum() < FEW_POSES:
        warnings.append(
            f"{FEW_POSES_WARNING} {int(inliers.sum())} poses, so the reported uncertainty is "
            "optimistic (in simulation the 95% intervals held the truth "
            "in about 90% of trials at 5 poses, 93% at 10, 95% from 20): give the noise levels "
            "(noise=, --noise) if they are known, or add poses"
        )
    covariance = fit.covariance.copy()
    if deficiency:  # the parts fixed by choice are not determined: no standard deviation
        undetermined = [3, 4, 5, 9, 10, 11] + ([0, 1, 2, 6, 7, 8] if deficiency > 1 else [])
        covariance[undetermined, :] = np.nan
        covariance[:, undetermined] = np.nan
    diagnostics: dict[str, Any] = {
        "n_poses": n,
        "n_inliers": int(inliers.sum()),
        "outliers": np.flatnonzero(~inliers).tolist(),
        "congruence_outliers": np.flatnonzero(flagged).tolist(),
        "congruence_scores_deg": np.degrees(scores).tolist(),
        "ransac_hypotheses": start.hypotheses,
        "closed_form": {
            "solver": "daniilidis",
            "singular_values": closed.singular_values,
            "rank_deficiency": deficiency,
            "rotation_axis": axis if deficiency else None,
        },
        "unobservable": unobservable,
        "noise": {"source": "given" if noise is not None else "estimated", **model.to_dict()},
        "maximum_likelihood": {
            "iterations": fit.iterations,
            "converged": fit.converged,
            "message": fit.message,
            "cost": fit.cost,
            "loss": loss,
        },
    }
    if noise is None:
        diagnostics["noise"]["note"] = (
            "robot and camera translation noise are not separable from poses alone; their "
            "combined level is estimated and shown split equally"
        )
    if not fit.converged:
        warnings.append(f"maximum likelihood did not converge: {fit.message}")
    return Calibration(
        X=fit.X,
        Y=fit.Y,
        setup=setup,
        method="auto",
        frames=frames,
        residuals=pose_residuals(G, T_ct, fit.X, fit.Y, setup, inliers),
        inliers=inliers,
        diagnostics=diagnostics,
        warnings=warnings,
        covariance_X=covariance[0:6, 0:6],
        covariance_Y=covariance[6:12, 6:12],
        T_base_gripper=G,
        T_cam_target=T_ct,
    )
