r"""The robot's error model from its joint readings, chosen per data set by held-out prediction.

A robot reports the nominal forward kinematics of its joint readings; a real arm's links are a
little off (joint zero offsets, link lengths, twists), so its poses carry an error that is
systematic: the same at the same joints, correlated over the workspace, not the white pose noise
``auto`` assumes. Given the joint readings and the chain (:class:`~handeye.estimation.kinematics.
Chain`), :func:`with_robot_model` fits the candidates of
:func:`~handeye.estimation.kinematics.choose_robot_model` on ``auto``'s inliers, from its X and Y:
the poses as reported (the links held nominal), and the inner link errors estimated under a
Gaussian prior whose size is estimated too (empirical Bayes); each pose's camera measurement is
predicted by the fit without it (one Gauss-Newton step) and the link model is chosen only when
it predicts better by more than one standard error of the difference. The result carries the
choice, the held-out figures of both and the link errors (``robot_model`` in the JSON); with
the link model chosen, X, Y, their covariance (marginal over the link errors, floored by the
poses' scatter: the leverage-corrected sandwich) and the residuals are those of its fit, and
the flange poses those of the corrected chain. The part of the arm's error that is the same at
every pose in the flange frame (or the base frame) stays in X (Y): no data can tell it from
them.

With the poses as reported chosen (under ``"auto"``), the link errors the prior's estimated
sizes allow are a bias of the pose fit that its covariance does not hold: their share
``G Sigma_E G^T`` (:func:`link_share`) is added to it. From images, the refinement on the corners
holds the link errors where the pose level left them, and :func:`with_corner_link_share` adds
their share through its own sensitivity.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.diagnostics import pose_residuals
from handeye.errors import InputError
from handeye.estimation.engine import (
    Evaluation,
    SE3Block,
    State,
    covariance_of,
    normal_equations,
    retract,
)
from handeye.estimation.kinematics import (
    Chain,
    LinkFit,
    LinkProblem,
    RobotModelChoice,
    choose_robot_model,
    pose_influence,
    pose_sensitivity,
    prior_covariance,
    prior_dict,
)
from handeye.estimation.reprojection import CornerProblem, ReprojectionFit, row_response
from handeye.estimation.uncertainty import floored_jackknife
from handeye.geometry import rotation_distance, rotvec_from_matrix, translation_distance
from handeye.records import LinkBias, Refinement, RobotModel, Uncertainty
from handeye.result import Calibration

__all__ = [
    "CONSISTENCY_DEG",
    "CONSISTENCY_MM",
    "ROBOT_MODELS",
    "check_forward_kinematics",
    "check_kinematics",
    "check_robot_model",
    "corner_sensitivity",
    "link_estimate_covariance",
    "link_share",
    "with_corner_link_share",
    "with_robot_model",
]

Array = NDArray[np.float64]

#: The ``robot_model`` options: chosen by held-out prediction, the poses as reported, or a link
#: model (the best predicting prior).
ROBOT_MODELS = ("auto", "poses", "links")

#: How far the chain's forward kinematics of the joint readings may be from the reported robot
#: pose (a file's rounding; beyond it the chain, its tip or the joints' order or units are wrong).
CONSISTENCY_DEG, CONSISTENCY_MM = 0.1, 1.0


#: Why the link model's 1-sigma are the poses' scatter (the leverage-corrected sandwich,
#: :func:`~handeye.estimation.kinematics.pose_influence`) floored at the linearised covariance
#: (benchmarks.md, "The robot's link model", "Ten poses"): its prior describes a real arm's
#: errors only roughly and the linearised covariance alone holds the effective truth too
#: rarely; the jackknife in place of the sandwich is too wide at 10 poses.
FLOORED = (
    "the link model's prior describes the arm's errors only roughly, and the poses' scatter "
    "shows what it misses"
)


def check_robot_model(mode: str) -> str:
    """``mode`` when it is one of :data:`ROBOT_MODELS` (InputError naming them otherwise)."""
    if mode not in ROBOT_MODELS:
        raise InputError(f"unknown robot_model {mode!r}: use one of {', '.join(ROBOT_MODELS)}")
    return mode


def check_kinematics(
    joints: npt.ArrayLike | None, kinematics: Chain | None, T_base_gripper: Array
) -> Array | None:
    """The joint readings (n, dof) checked against the chain and the robot poses, or None
    without joints: InputError for joints without a chain (or the reverse), a wrong shape, a
    non-finite reading, or a pose where the chain's forward kinematics of the readings is more
    than :data:`CONSISTENCY_DEG` / :data:`CONSISTENCY_MM` from the reported pose."""
    if joints is None and kinematics is None:
        return None
    if joints is None or kinematics is None:
        raise InputError(
            "joints= and kinematics= go together: the joint readings of each robot pose and the "
            "robot's chain (handeye.Chain, e.g. from a URDF)"
        )
    if not isinstance(kinematics, Chain):
        raise InputError(f"kinematics must be a handeye.Chain; got {type(kinematics).__name__}")
    q = kinematics.check_joints(joints, len(T_base_gripper))
    check_forward_kinematics(kinematics, q, T_base_gripper)
    return q


def check_forward_kinematics(
    chain: Chain,
    joints: Array,
    T_base_gripper: Array,
    where: Callable[[int], str] = "pose {}".format,
    hint: str = "the wrong base or tip link, the joints in another order, or in degrees?",
) -> None:
    """InputError naming the first pose (``where(i)``) at which the chain's forward kinematics
    of the readings is more than :data:`CONSISTENCY_DEG` / :data:`CONSISTENCY_MM` from the
    reported robot pose, with the likely causes (``hint``)."""
    G = chain.forward(joints)
    deg = np.degrees(rotation_distance(G[:, :3, :3], T_base_gripper[:, :3, :3]))
    mm = 1e3 * translation_distance(G, T_base_gripper)
    bad = np.flatnonzero((deg > CONSISTENCY_DEG) | (mm > CONSISTENCY_MM))
    if len(bad):
        i = int(bad[0])
        raise InputError(
            f"{where(i)}: the forward kinematics of {chain.name} at its joint readings is "
            f"{mm[i]:.3g} mm / {deg[i]:.3g} deg from the robot pose ({len(bad)} of {len(G)} "
            f"poses beyond {CONSISTENCY_MM:g} mm / {CONSISTENCY_DEG:g} deg): {hint}"
        )


def _link_errors(chain: Chain, fit: LinkFit) -> tuple[dict[str, Any], ...]:
    """Each inner link's error of ``fit``: which joints it joins, its rotation vector (deg) and
    translation (mm)."""
    if fit.errors is None:
        return ()
    names = chain.joint_names
    return tuple(
        {
            "after": names[j],
            "before": names[j + 1],
            "rotation_deg": np.degrees(rotvec_from_matrix(E[:3, :3])).tolist(),
            "translation_mm": (1e3 * E[:3, 3]).tolist(),
        }
        for j, E in enumerate(fit.errors)
    )


def _chosen(choice: RobotModelChoice, mode: str) -> tuple[str, str]:
    """The name and the reason: the choice under ``auto``, else the model asked for."""
    if mode == "auto":
        return choice.chosen, choice.reason
    return mode, f"robot_model={mode!r}, as asked"


#: The note of a result whose interval has the link errors' share added.
SHARE_NOTE = (
    "the reported 1-sigma include the share of the robot's link errors, held at {held} in the "
    "fit ({source})"
)


def link_estimate_covariance(
    chain: Chain, joints: Array, T_cam_target: Array, setup: str, fit: LinkFit
) -> Array:
    r"""The covariance (6 (dof - 1), 6 (dof - 1)) of the link errors' estimate of a link fit
    with a prior, X and Y marginalised: the block of the link errors in the poses' scatter
    floored at the linearised covariance, the kind of interval the link model reports for X
    and Y (:data:`FLOORED`, :meth:`~handeye.records.Uncertainty.over_poses`).

    With ``theta = (X, Y, E)``, ``S`` the fit's reduced normal equations (the prior's rows in
    it, the gauge held) and ``C_L = S^{-1}``, each pose's leverage-corrected influence
    ``u_v = S^{-1} J_v^T (I - H_v)^{-1/2} r_v`` (:func:`~handeye.estimation.kinematics.
    pose_influence`) gives the sandwich ``C_S = sum_v u_v u_v^T``, and ``C = L max(I, L^{-1}
    C_S L^{-T}) L^T`` (``C_L = L L^T``); the link errors' block of ``C``. The linearised block
    alone (the posterior's) holds only what the whitened camera model and the prior predict:
    where the camera poses scatter more than their levels say (PnP poses of rendered images
    are not white in rotation and translation apart), the link errors' estimate does too, and
    so does every fit that holds the link errors at it."""
    if fit.prior is None or fit.errors is None:
        raise ValueError("a fit with the links held nominal has no link errors' covariance")
    problem = LinkProblem(chain, joints, T_cam_target, setup, fit.levels, fit.prior)
    state = State((fit.X, fit.Y, *np.array(fit.errors, dtype=np.float64)))
    ev = problem.evaluate(state)
    lin = problem.linearize(state, ev)
    S = normal_equations(lin, ev, np.ones(len(ev.rows)), 0.0).S
    fixed = problem.gauge()
    n = len(joints)
    u = pose_influence(lin.Jg[:n], ev.rows[:n], S, fixed)
    C = floored_jackknife(covariance_of(S, fixed), u.T @ u)
    return np.asarray(C[12:, 12:], dtype=np.float64)


def link_share(
    chain: Chain,
    joints: Array,
    T_cam_target: Array,
    setup: str,
    choice: RobotModelChoice,
    chosen: str,
) -> tuple[Array, Array, str, Array]:
    r"""The link errors' share of the covariance of the chosen fit's (X, Y) (12, 12), the
    covariance ``Sigma_E`` of the link errors it holds fixed, where that comes from, and the
    fit's sensitivity ``G`` (12, 6 (dof - 1)).

    A fit that holds the link errors at ``E_0`` has ``x(E) ~ x(E_0) + G (E - E_0)``, ``G`` its
    sensitivity (:func:`~handeye.estimation.kinematics.pose_sensitivity`): errors of covariance
    ``Sigma_E`` add ``G Sigma_E G^T``. For the poses as reported (``E_0 = I``), ``Sigma_E`` is
    the link model's prior at its estimated (empirical-Bayes) sizes, off the directions X and Y
    absorb (:func:`~handeye.estimation.kinematics.prior_covariance`); for the link model, the
    covariance of its estimate, the poses' scatter floored at the linearised one
    (:func:`link_estimate_covariance`, the kind the link model reports for X and Y): the share
    is then what marginalising them adds to its covariance of that kind, to first order."""
    fit, links = choice.fits[chosen], choice.fits["links"]
    if chosen == "poses":
        assert links.prior is not None
        sigma, source = prior_covariance(chain, links.prior), "the link model's prior"
    else:
        sigma = link_estimate_covariance(chain, joints, T_cam_target, setup, fit)
        source = "the link model's estimate"
    G = pose_sensitivity(chain, joints, T_cam_target, setup, fit.X, fit.Y, fit.levels, fit.errors)
    return G @ sigma @ G.T, sigma, source, G


def _link_bias(chain: Chain, fit: LinkFit) -> LinkBias:
    """The part of a link fit's interval that another calibration of the arm shares
    (:class:`~handeye.records.LinkBias`): its prior's shrinkage, with the noise's part of its
    linearised covariance and the camera levels' perturbations. Not its floored sandwich: at
    20 poses and 42 parameters the sandwich scatters widely, and the floor keeps its upward
    scatter and drops the rest, which made the test of two such calibrations conservative
    (benchmarks.md, "Compare"). (For the poses as reported: their sensitivity ``G``, the
    prior's covariance and their covariance without the share.)"""
    assert fit.prior is not None and fit.prior_bias is not None
    assert fit.noise_covariance is not None and fit.level_perturbations is not None
    prior = prior_covariance(chain, fit.prior)
    return LinkBias(
        chain.name, fit.prior_bias, prior, fit.noise_covariance, fit.level_perturbations
    )


def _record(chain: Chain, choice: RobotModelChoice, mode: str, chosen: str, why: str) -> RobotModel:
    candidates = []
    for name, fit in choice.fits.items():
        total, se = choice.difference(name)
        candidates.append(
            {
                "name": name,
                "prior": None if fit.prior is None else prior_dict(fit.prior),
                "held_out_sum": float(np.sum(fit.held_out)),
                "difference": total,
                "standard_error": se,
                "camera_noise": {
                    "rotation_deg": float(np.degrees(fit.levels[0])),
                    "translation_mm": 1e3 * fit.levels[1],
                },
            }
        )
    return RobotModel(
        chain=chain.name,
        joint_names=chain.joint_names,
        mode=mode,
        chosen=chosen,
        reason=why,
        n=len(choice.fits["poses"].held_out),
        candidates=tuple(candidates),
        link_errors=_link_errors(chain, choice.fits[chosen]),
        errors=choice.fits[chosen].errors,
    )


def with_robot_model(
    calibration: Calibration, joints: Array, chain: Chain, mode: str = "auto"
) -> Calibration:
    """``calibration`` (an ``auto`` result) with the robot's error model chosen from the joint
    readings (module docstring): the record alone when the poses as reported are chosen, else
    X, Y, covariance, uncertainty, residuals and flange poses of the chosen link model."""
    cal = calibration
    if cal.observability is not None and cal.observability.rank_deficiency:
        return cal.with_warnings(
            "the robot's link model needs motions that determine X; the poses as reported are used"
        )
    assert cal.T_cam_target is not None and cal.noise is not None
    inl = cal.inliers
    m = cal.noise.model
    choice = choose_robot_model(
        chain,
        joints[inl],
        cal.T_cam_target[inl],
        cal.setup,
        cal.X,
        cal.Y,
        (m.camera_rotation, m.camera_translation),
    )
    chosen, why = _chosen(choice, mode)
    share, sigma, source, G = link_share(
        chain, joints[inl], cal.T_cam_target[inl], cal.setup, choice, chosen
    )
    record = replace(
        _record(chain, choice, mode, chosen, why),
        errors_covariance=sigma,
        link_share=share,
        link_share_source=source,
        link_share_included=mode != "poses",
    )
    if chosen == "poses":
        if mode == "poses" or cal.uncertainty is None:  # as asked: auto's result, bit for bit
            return replace(cal, robot_model=record)
        assert cal.uncertainty.joint is not None
        bias = LinkBias(chain.name, G, sigma, cal.uncertainty.joint)
        record = replace(record, bias=bias)
        held = SHARE_NOTE.format(held="the nominal links", source=source)
        uncertainty = cal.uncertainty.with_link_errors(share, held)
        cov_X, cov_Y = uncertainty.reported
        return replace(
            cal, covariance_X=cov_X, covariance_Y=cov_Y, uncertainty=uncertainty, robot_model=record
        )
    fit = choice.fits[chosen]
    uncertainty = Uncertainty.over_poses(
        fit.information, fit.covariance, fit.leave_one_out, floored=FLOORED, influence=fit.influence
    )
    record = replace(record, bias=_link_bias(chain, fit))
    G = chain.forward(joints, fit.errors)
    loss = cal.refinement.loss if cal.refinement is not None else "none"
    message = "converged" if fit.converged else "the link model's fit did not converge"
    return replace(
        cal,
        X=fit.X,
        Y=fit.Y,
        covariance_X=uncertainty.reported[0],
        covariance_Y=uncertainty.reported[1],
        residuals=pose_residuals(G, cal.T_cam_target, fit.X, fit.Y, cal.setup, inl),
        T_base_gripper=G,
        refinement=Refinement(fit.iterations, fit.converged, message, fit.cost, loss),
        uncertainty=uncertainty,
        robot_model=record,
    )


# --------------------------------------------------------------------------------------------
# images: the link errors' share of the interval of the refinement on the corners

#: The step of the link errors (rad, m) of the central differences of the corner rows.
CORNER_STEP = 1e-6


def _corner_rows(problem: CornerProblem, state: State, G: Array) -> Evaluation:
    """The corner problem's rows at ``state`` with the robot poses ``G``: the robot measurements
    (the priors of the true gripper poses) when the robot is adjusted, else the poses the
    corners are projected through."""
    if problem.adjust_robot:
        moved = copy.copy(problem)
        moved.Gt = G
        return moved.evaluate(state)
    return problem.evaluate(State(state.globals, G))


def corner_sensitivity(
    fit: ReprojectionFit, chain: Chain, joints: Array, errors: Array | None
) -> Array:
    r"""How the refinement on the corners' ``(X, Y)`` moves with the link errors of the robot
    poses it took, ``chain.forward(joints, errors)`` (None: the nominal links): (12,
    6 (dof - 1)) ``dx / dE = -S^{-1} J^T W dr / dE``, ``S`` the refinement's reduced normal
    equations at its optimum (the intrinsics, board scale and true gripper poses it estimates
    eliminated or solved with X and Y), ``J^T W`` its Jacobian and weights there, and ``dr / dE``
    the rows' derivative by central differences in each link error direction (step
    :data:`CORNER_STEP`; a loop over the link parameters, each one evaluation of the corners)."""
    problem, sol = fit.problem, fit.solution
    if problem is None or sol is None:
        raise ValueError("the refinement's problem and solution are needed")
    k = chain.dof - 1
    E0 = np.broadcast_to(np.eye(4), (k, 4, 4)) if errors is None else errors
    blocks, origin = tuple(SE3Block() for _ in range(k)), State(tuple(E0))
    lin = problem.linearize(sol.state, sol.evaluation)
    out = np.zeros((len(sol.reduced.S), 6 * k))
    for c in range(6 * k):
        rows = []
        for sign in (1.0, -1.0):
            delta = np.zeros(6 * k)
            delta[c] = sign * CORNER_STEP
            E = np.array(retract(blocks, origin, delta, None).globals)
            rows.append(_corner_rows(problem, sol.state, chain.forward(joints, E)))
        plus, minus = rows
        prior = None
        if plus.prior is not None and minus.prior is not None:
            prior = (plus.prior - minus.prior) / (2 * CORNER_STEP)
        diff = Evaluation((plus.rows - minus.rows) / (2 * CORNER_STEP), prior)
        out[:, c] = row_response(fit, lin, diff)
    return out[:12]


def with_corner_link_share(
    record: RobotModel,
    fit: ReprojectionFit,
    uncertainty: Uncertainty,
    chain: Chain,
    joints: Array,
) -> tuple[RobotModel, Uncertainty, Array]:
    """The refinement on the corners' interval with the share of the link errors it held
    fixed (at the pose-level link estimate, or at the nominal links with the poses as reported
    chosen): ``G_img Sigma_E G_img^T`` (:func:`corner_sensitivity`, ``Sigma_E`` the record's
    ``errors_covariance``), added to ``uncertainty``; the record with that share, and the share
    (12, 12). ``joints``: the readings of the images refined on, in their order."""
    assert record.errors_covariance is not None
    G = corner_sensitivity(fit, chain, joints, record.errors)
    share = G @ record.errors_covariance @ G.T
    source = f"{record.link_share_source}, through the refinement on the corners"
    held = "their pose-level estimate" if record.errors is not None else "the nominal links"
    note = SHARE_NOTE.format(held=held, source=source)
    moved = replace(
        record, link_share=share, link_share_source=source, link_share_included=True, bias=None
    )
    return moved, uncertainty.with_link_errors(share, note), share
