r"""Which poses to record next: an optimal design on the Fisher information of the model that
``auto`` fits (:func:`plan`).

The information. Under the absolute-pose likelihood of :mod:`handeye.estimation.likelihood`,
pose i adds to the information about ``theta = (X, Y)`` (12 tangent parameters) the matrix

.. math::
    \mathcal{I}_i = J_i^T \Sigma_i^{-1} J_i, \qquad
    \Sigma_i = \sigma_{r,rot}^2 A_{rot,i} A_{rot,i}^T + \sigma_{r,trans}^2 A_{trans,i}
    A_{trans,i}^T + \mathrm{diag}(\sigma_{c,rot}^2 I_3, \sigma_{c,trans}^2 I_3),

``J_i`` (6 x 12) the Jacobian of the camera-side residual with respect to theta and ``A_i`` how
the robot's pose noise enters it (:func:`~handeye.estimation.likelihood.chain_residual_model`):
the true gripper pose marginalised, so that ``sum_i I_i`` is the Schur complement ``S`` of the
maximum-likelihood fit (:func:`~handeye.estimation.likelihood.information`) and ``S^-1`` its
covariance. A pose's information has rank 6 at most: ``I_i = F_i F_i^T``, ``F_i = J_i^T
L_i^{-T}`` with ``Sigma_i = L_i L_i^T``.

The design. Candidate poses are the views a user can take: the camera on a cap above the
target (its +z side) at ``distance_m``, the line of sight ``tilt_deg`` from the target's
normal, aimed near its centre, rolled within ``roll_deg`` about the line of sight; the gripper
pose follows from the current X and Y (eye-in-hand ``G = Y V X^-1``, eye-to-hand ``G = Y V^-1
X^-1``, ``V = T_target_cam``); candidates outside the workspace box (gripper positions), beyond
the rotation limit (from the mean recorded orientation) or rejected by a ``feasible`` filter
(e.g. the arm's inverse kinematics) are dropped. The poses are chosen GREEDILY, one at a time,
each the candidate that most improves the criterion given the information so far ``M``:

- ``"D"`` (D-optimal, the default on the poses): the largest gain of ``log det``, ``log
  det(I_6 + F^T M^-1 F)`` (the matrix determinant lemma): the volume of the joint confidence
  region of X and Y;
- ``"DX"`` (D-optimal on X alone, Ds-optimal): the smallest ``log det`` of the covariance of
  X after the pose (Y marginalised; Woodbury update of ``M^-1``);
- ``"AX"`` (A-optimal on X, the default on the link model): the smallest trace of the
  covariance of X after the pose, its rotation scaled by ``lever_m`` as for ``"worst"``: the
  mean squared error of X;
- ``"worst"``: the smallest largest eigenvalue of the covariance of X after the pose (Woodbury
  update), its rotation scaled by ``lever_m`` (a rotation error seen as the displacement it
  causes at the camera-target distance), so the worst direction of X, in metres.

Optionally (``exchange``) Fedorov's exchange follows: each chosen pose in turn is replaced by
the candidate best given the others while that improves the criterion. Optimal designs sit on
the boundary of the design space, so a fraction ``edges`` of the candidates may be drawn on the
constraints' edges (the largest tilt, the nearest or farthest distance, the roll limit).

The link model (``kinematics=``, ``joints=``, ``inverse=``; :func:`design_model`). A real
arm's errors are mostly its links' (joint offsets, link lengths, twists): a bias for a rig that
white pose noise does not describe. With the chain and the recorded poses' joint readings the
model is that of :class:`~handeye.estimation.kinematics.LinkProblem`, ``theta = (X, Y, E)``
with ``E`` the inner link errors, reduced to the complement of its gauge (the directions X and
Y absorb), whose rows are the camera residuals at the chain's flange pose ``G(q_i; E)``,
whitened by the camera-side levels, and the prior's rows on ``E``:
:func:`~handeye.estimation.kinematics.link_information` gives ``F_i`` (the problem's own
Jacobian) and the prior's information ``P``, so that ``M = P + sum_i F_i F_i^T`` is the link
fit's reduced system and ``[M^-1]_{(X,Y)}`` its covariance, the link errors marginalised. The
prior's sizes are those the calibration's link model estimated (its ``robot_model`` record),
else :data:`~handeye.estimation.kinematics.PRIOR_START`; the camera-side levels are the pose
model's noise carried to the camera residual (:func:`_camera_levels`). Each candidate's joints
come from the ``inverse`` kinematics (which also filters the poses it reaches), and the
criteria act on the marginal of X and Y: ``"D"`` is then the ``log det`` of their marginal
covariance (Woodbury update of ``M^-1``), the others as above.

The best any design can do (:func:`relaxation_bound`): the continuous relaxation of A-optimal
design, weights ``0 <= w_i <= 1`` summing to N on the candidates, is a convex problem whose
minimum is below the trace of every N-pose design's covariance; Frank-Wolfe's gap certifies a
lower bound (docs/benchmarks.md compares it with random designs).

Greedy selection is not the exact optimum of the subset problem (NP-hard), but ``log det`` is
submodular, so the greedy design is within ``1 - 1/e`` of the optimal gain; docs/benchmarks.md
measures it against random poses. Before the first pose the information is singular: a weak
prior (1-sigma ``prior_rotation_deg``, ``prior_translation_m``) makes the criterion defined; it
is never part of a predicted sigma. The predicted 1-sigma of X after each added pose is from
``M^-1`` (NaN while a component is undetermined).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.estimation.kinematics import (
    PRIOR_START,
    Chain,
    Prior,
    link_information,
    prior_dict,
    prior_from_dict,
)
from handeye.estimation.model import NoiseModel
from handeye.geometry import matrix_from_rotvec, rotvec_from_matrix, transform_from
from handeye.geometry.se3 import RandomLike, _rng, transform_inverse
from handeye.result import Calibration

__all__ = [
    "CRITERIA",
    "DEFAULT_CRITERION",
    "DesignModel",
    "Hint",
    "Plan",
    "ViewConstraints",
    "design_model",
    "next_pose_hint",
    "plan",
    "pose_information",
    "relaxation_bound",
    "weakest_direction",
]

Array = NDArray[np.float64]
Criterion = Literal["D", "DX", "AX", "worst"]
CRITERIA: tuple[str, ...] = ("D", "DX", "AX", "worst")
Feasible = Callable[[Array], NDArray[np.bool_]]
Inverse = Callable[[Array], tuple[Array, NDArray[np.bool_]]]

#: The default criterion per model, chosen by the measured (Monte Carlo) error of X of the
#: designs, paired rig by rig (docs/benchmarks.md, "Planning"): on the poses A-optimal and
#: D-optimal are equal within 1-2.4 standard errors, so D stays; on the link model A-optimal's
#: designs are 0.95 (rotation) and 0.91 (translation) of D-optimal's, 2.2 and 4.6 standard
#: errors, over 100 rigs.
DEFAULT_CRITERION: dict[str, Criterion] = {"poses": "D", "links": "AX"}

#: The search's defaults: Fedorov's exchange after the greedy choice, and the fraction of the
#: candidates drawn on the constraints' edges (docs/benchmarks.md, "Plan, compare, batch").
PLAN_EXCHANGE = False
PLAN_EDGES = 0.0

#: The noise assumed for a first plan, without recorded poses: robot 0.02 deg / 0.2 mm, camera
#: 0.05 deg / 0.5 mm (PnP on a board), 1-sigma per axis.
DEFAULT_NOISE = NoiseModel.from_degrees_mm(0.02, 0.2, 0.05, 0.5)


@dataclass(frozen=True)
class ViewConstraints:
    """What a candidate pose must satisfy (module docstring).

    Attributes
    ----------
    distance_m:
        Camera-target distance range.
    tilt_deg:
        Range of the angle between the line of sight and the target's normal.
    roll_deg:
        Largest roll about the line of sight (180: any).
    aim_m:
        1-sigma of the aim point's offset from the target's centre, in its plane.
    workspace_min, workspace_max:
        (3,) the box of gripper positions (base frame, metres); None: around the recorded
        poses (their bounding box grown by ``margin_m``), or no box without recorded poses.
    margin_m:
        How far the default box reaches beyond the recorded poses.
    max_rotation_deg:
        Largest angle of a candidate's gripper orientation from the mean recorded one (None:
        no limit).
    """

    distance_m: tuple[float, float] = (0.3, 0.8)
    tilt_deg: tuple[float, float] = (0.0, 40.0)
    roll_deg: float = 180.0
    aim_m: float = 0.02
    workspace_min: tuple[float, float, float] | None = None
    workspace_max: tuple[float, float, float] | None = None
    margin_m: float = 0.1
    max_rotation_deg: float | None = None

    def __post_init__(self) -> None:
        lo, hi = self.distance_m
        if not (0 < lo <= hi):
            raise InputError(f"distance_m must be 0 < min <= max; got {self.distance_m}")
        a, b = self.tilt_deg
        if not (0 <= a <= b < 90):
            raise InputError(f"tilt_deg must be 0 <= min <= max < 90; got {self.tilt_deg}")
        if not (0 <= self.roll_deg <= 180):
            raise InputError(f"roll_deg must be within 0-180; got {self.roll_deg}")
        if (self.workspace_min is None) != (self.workspace_max is None):
            raise InputError("give both workspace_min and workspace_max, or neither")
        if (
            self.workspace_min is not None
            and self.workspace_max is not None
            and np.any(np.asarray(self.workspace_min) > np.asarray(self.workspace_max))
        ):
            raise InputError(
                f"workspace_min {self.workspace_min} exceeds workspace_max "
                f"{self.workspace_max} on some axis"
            )


@dataclass(frozen=True, eq=False)
class Plan:
    """The result of :func:`plan`.

    Attributes
    ----------
    setup, criterion:
        As asked.
    T_base_gripper:
        (N, 4, 4) the proposed robot poses, in the order chosen.
    T_cam_target:
        (N, 4, 4) what the camera should then see (through the current X and Y).
    sigma_rotation_deg, sigma_translation_mm:
        (N + 1, 3) the predicted 1-sigma of X per axis: row 0 with the recorded poses alone
        (NaN if undetermined), row k after the first k proposed poses.
    sigma_Y_rotation_deg, sigma_Y_translation_mm:
        The same for Y.
    target, poses_needed:
        The asked largest 1-sigma of X ``(rotation_deg, translation_mm)`` and the number of
        proposed poses that reach it (greedy, up to ``max_poses``; None: not reached), or None.
    n_recorded, n_candidates, n_feasible:
        Recorded poses used, candidates drawn, candidates within the constraints.
    X, Y, noise:
        The transforms and noise levels the information was evaluated at.
    seconds:
        The planner's time (the ``feasible`` filter or the ``inverse`` included).
    model:
        The model designed on: ``"poses"`` or ``"links"`` (:class:`DesignModel`).
    joints, joint_names:
        (N, dof) the proposed poses' joint angles when an ``inverse`` gave them (else None),
        and the chain's joint names (with ``kinematics``).
    link_prior, camera_levels:
        The link model's prior sizes (rad, rad, m) and camera levels (rad, m), or None.
    """

    setup: str
    criterion: str
    T_base_gripper: Array
    T_cam_target: Array
    sigma_rotation_deg: Array
    sigma_translation_mm: Array
    sigma_Y_rotation_deg: Array
    sigma_Y_translation_mm: Array
    X: Array
    Y: Array
    noise: NoiseModel
    n_recorded: int
    n_candidates: int
    n_feasible: int
    seconds: float
    target: tuple[float, float] | None = None
    poses_needed: int | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)
    model: str = "poses"
    joints: Array | None = None
    joint_names: tuple[str, ...] = ()
    link_prior: Prior | None = None
    camera_levels: tuple[float, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        def rows(a: Array) -> list[list[float | None]]:
            return [[None if np.isnan(v) else float(v) for v in r] for r in a]

        return {
            "setup": self.setup,
            "criterion": self.criterion,
            "n_recorded": self.n_recorded,
            "n_planned": len(self.T_base_gripper),
            "n_candidates": self.n_candidates,
            "n_feasible": self.n_feasible,
            "seconds": self.seconds,
            "predicted_X": {
                "std_rotation_deg": rows(self.sigma_rotation_deg),
                "std_translation_mm": rows(self.sigma_translation_mm),
            },
            "predicted_Y": {
                "std_rotation_deg": rows(self.sigma_Y_rotation_deg),
                "std_translation_mm": rows(self.sigma_Y_translation_mm),
            },
            "target": None if self.target is None else list(self.target),
            "poses_needed": self.poses_needed,
            "notes": list(self.notes),
            "model": self.model,
            "joints": None if self.joints is None else self.joints.tolist(),
            "joint_names": list(self.joint_names),
            "link_prior": None if self.link_prior is None else prior_dict(self.link_prior),
        }

    def __str__(self) -> str:
        lines = [
            f"handeye plan ({self.setup}, criterion {self.criterion}, greedy"
            f"{', the link model' if self.model == 'links' else ''}): "
            f"{len(self.T_base_gripper)} poses from {self.n_feasible} feasible of "
            f"{self.n_candidates} candidates, {self.n_recorded} recorded, {self.seconds:.2f} s",
            "  poses   largest 1-sigma of X: rotation deg   translation mm",
        ]
        for k, (r, t) in enumerate(
            zip(self.sigma_rotation_deg, self.sigma_translation_mm, strict=True)
        ):
            label = "recorded" if k == 0 else f"+{k}"
            rot = "undetermined" if np.isnan(r).any() else f"{np.max(r):.4f}"
            tr = "undetermined" if np.isnan(t).any() else f"{np.max(t):.3f}"
            lines.append(f"  {label:>8}   {rot:>30}   {tr:>14}")
        if self.target is not None:
            need = (
                f"{self.poses_needed} poses"
                if self.poses_needed is not None
                else "not reached within the limit"
            )
            lines.append(f"  to reach {self.target[0]:g} deg / {self.target[1]:g} mm: {need}")
        lines.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# the information of a pose


def pose_information(
    T_base_gripper: Array, T_cam_target: Array, X: Array, Y: Array, setup: str, noise: NoiseModel
) -> Array:
    """The factors ``F_i`` (n, 12, 6) of each pose's information ``I_i = F_i F_i^T`` about
    (X, Y) (module docstring); ``sum_i F_i F_i^T`` is
    :func:`~handeye.estimation.likelihood.information` at the same poses."""
    from handeye.estimation.likelihood import chain_residual_model

    _, A_rot, A_trans, J = chain_residual_model(T_base_gripper, T_cam_target, X, Y, setup)
    s = noise.as_array()
    cam = np.diag(np.r_[np.full(3, s[2] ** 2), np.full(3, s[3] ** 2)])
    Sigma = (
        s[0] ** 2 * A_rot @ np.swapaxes(A_rot, 1, 2)
        + s[1] ** 2 * A_trans @ np.swapaxes(A_trans, 1, 2)
        + cam
    )
    L = np.linalg.cholesky(Sigma)
    return np.asarray(np.swapaxes(np.linalg.solve(L, J), 1, 2), dtype=np.float64)


def _sigmas(M: Array) -> Array:
    """(12,) the 1-sigma of each parameter under information ``M``; NaN where ``M`` leaves it
    undetermined (a null direction touches it)."""
    from handeye.estimation.engine import covariance_of, solve_reduced

    _, _, null = solve_reduced(M, np.zeros(len(M)))
    sd = np.sqrt(np.clip(np.diag(covariance_of(M)), 0.0, None))
    if len(null):
        touched = np.any(np.abs(null) > 1e-6, axis=0)
        sd = np.where(touched, np.nan, sd)
    return np.asarray(sd, dtype=np.float64)


# --------------------------------------------------------------------------------------------
# the model a design is on: the poses as reported, or the robot's link model


@dataclass(frozen=True, eq=False)
class DesignModel:
    """The model whose information a design is chosen on (:func:`design_model`).

    Attributes
    ----------
    model:
        ``"poses"``: the pose likelihood, ``theta = (X, Y)`` (12 parameters); ``"links"``: the
        link model of :class:`~handeye.estimation.kinematics.LinkProblem`, ``theta = (X, Y,
        E)`` in the complement of its gauge: the first 12 coordinates X and Y, the others the
        free directions of the link errors ``E`` (``basis`` (6 (n - 1), g), orthonormal).
    setup, X, Y, noise:
        Where the information is evaluated (``noise``: the pose model's levels).
    M0:
        (p, p) the information of the recorded poses (with the link prior's for the link model).
    recorded:
        (n, 4, 4) the recorded gripper poses used, or None.
    chain, errors, levels, prior:
        The link model's chain, link errors ``E`` (None: nominal), camera levels (rad, m: the
        joint readings' noise carried through the chain is in them) and prior sizes.
    notes:
        Where the link model's sizes came from.
    """

    model: str
    setup: str
    X: Array
    Y: Array
    noise: NoiseModel
    M0: Array
    recorded: Array | None = None
    chain: Chain | None = None
    errors: Array | None = None
    levels: tuple[float, float] | None = None
    prior: Prior | None = None
    basis: Array | None = None
    notes: tuple[str, ...] = ()

    @property
    def size(self) -> int:
        """The number of parameters ``p`` (12 for the pose model)."""
        return len(self.M0)

    def factors(
        self, T_base_gripper: Array, T_cam_target: Array, joints: Array | None = None
    ) -> Array:
        """(m, p, 6) the factors ``F_i`` of the information ``F_i F_i^T`` of poses (the link
        model needs their joints (m, dof))."""
        if self.chain is None:
            return pose_information(
                T_base_gripper, T_cam_target, self.X, self.Y, self.setup, self.noise
            )
        if joints is None:
            raise InputError("the link model needs the joints of every pose (an inverse=)")
        assert self.levels is not None and self.prior is not None and self.basis is not None
        F, _, _ = link_information(
            self.chain, joints, T_cam_target, self.setup, self.X, self.Y, self.errors,
            self.levels, self.prior,
        )  # fmt: skip
        return _reduced(F, self.basis)

    def sigmas(self, M: Array) -> Array:
        """(12,) the 1-sigma of X and Y (rad, m) under the information ``M`` (E marginalised;
        NaN where undetermined)."""
        return _sigmas(M)[:12]


def _reduced(F: Array, basis: Array) -> Array:
    """The factors (m, 12 + 6 (n - 1), 6) in the gauge's complement: (m, 12 + g, 6)."""
    return np.concatenate([F[:, :12], np.einsum("pg,mpk->mgk", basis, F[:, 12:])], axis=1)


def _link_sizes(
    calibration: Calibration, G: Array, C: Array, noise: NoiseModel
) -> tuple[tuple[float, float], Prior, Array | None, str]:
    """The link model's camera levels, prior sizes and link errors. The levels: the pose
    model's noise carried to the camera side (:func:`_camera_levels`; the link fit's own levels
    at a few poses can collapse, its link errors absorbing the residuals: 1e-12 m was seen at 5
    poses). The prior sizes and link errors: those the calibration's link model estimated (its
    ``robot_model`` record: the ``links`` candidate), else
    :data:`~handeye.estimation.kinematics.PRIOR_START` and nominal links."""
    levels = _camera_levels(G, C, calibration.X, calibration.Y, calibration.setup, noise)
    record = calibration.robot_model
    links = None if record is None else next(
        (c for c in record.candidates if c["name"] == "links"), None
    )  # fmt: skip
    if record is not None and links is not None and links["prior"] is not None:
        prior = prior_from_dict(links["prior"])
        return levels, prior, record.errors, "the link prior's sizes as the calibration estimated"
    return (
        levels,
        PRIOR_START,
        None,
        "the recorded poses were calibrated without joints: the link prior's default sizes "
        "(0.03 deg offsets, 0.01 deg tilts, 0.3 mm)",
    )


def _camera_levels(
    G: Array | None, C: Array | None, X: Array, Y: Array, setup: str, noise: NoiseModel
) -> tuple[float, float]:
    """The pose model's noise as white camera-side levels (rad, m): the RMS per axis of the
    rotation and translation blocks of ``Sigma_i`` (module docstring) over the poses ``G``, ``C``
    (without poses, the robot's and the camera's levels added in quadrature)."""
    s = noise.as_array()
    if G is None or C is None or not len(G):
        return float(np.hypot(s[0], s[2])), float(np.hypot(s[1], s[3]))
    from handeye.estimation.likelihood import chain_residual_model

    _, A_rot, A_trans, _ = chain_residual_model(G, C, X, Y, setup)
    Sigma = s[0] ** 2 * A_rot @ np.swapaxes(A_rot, 1, 2) + s[1] ** 2 * A_trans @ np.swapaxes(
        A_trans, 1, 2
    )
    d = np.mean(np.diagonal(Sigma, axis1=1, axis2=2), axis=0)
    return float(np.sqrt(np.mean(d[:3]) + s[2] ** 2)), float(np.sqrt(np.mean(d[3:]) + s[3] ** 2))


def design_model(
    T_base_gripper: npt.ArrayLike | None = None,
    T_cam_target: npt.ArrayLike | None = None,
    *,
    setup: str = "eye-in-hand",
    calibration: Calibration | None = None,
    X: npt.ArrayLike | None = None,
    Y: npt.ArrayLike | None = None,
    noise: NoiseModel | None = None,
    kinematics: Chain | None = None,
    joints: npt.ArrayLike | None = None,
    link_prior: Prior | None = None,
) -> DesignModel:
    """The model :func:`plan` designs on (its parameters as :func:`plan`'s): the pose model, or
    with ``kinematics`` the link model, its information of the recorded poses evaluated at the
    calibration's X, Y and link errors, with the prior sizes the calibration's link model
    estimated (``joints``: the recorded poses' readings; poses are calibrated with them,
    ``robot_model="auto"``), or ``link_prior`` (rad, rad, m) when given, and the camera-side
    levels of the pose model's noise (:func:`_link_sizes`)."""
    if kinematics is None:
        if joints is not None:
            raise InputError("joints= goes with kinematics= (the robot's chain, handeye.Chain)")
        X_, Y_, model, M0, recorded, setup_ = _start(
            T_base_gripper, T_cam_target, calibration, setup, X, Y, noise
        )
        return DesignModel("poses", setup_, X_, Y_, model, M0, recorded)
    if not isinstance(kinematics, Chain):
        raise InputError(f"kinematics must be a handeye.Chain; got {type(kinematics).__name__}")
    recorded_given = calibration is not None or T_base_gripper is not None
    if recorded_given and joints is None:
        raise InputError("the link model needs joints= (n, dof): the recorded poses' readings")
    if calibration is None and T_base_gripper is not None:
        from handeye.calibration import calibrate

        if T_cam_target is None:
            raise InputError("give both T_base_gripper and T_cam_target (or neither)")
        calibration = calibrate(
            T_base_gripper, T_cam_target, setup=setup, joints=joints, kinematics=kinematics
        )
    X_, Y_, model, _, recorded, setup_ = _start(None, None, calibration, setup, X, Y, noise)
    q0, C0 = np.zeros((0, kinematics.dof)), np.zeros((0, 4, 4))
    levels, prior, E = _camera_levels(None, None, X_, Y_, setup_, model), PRIOR_START, None
    note = "a first plan: the link prior's default sizes and the noise on the camera side"
    if calibration is not None:
        assert calibration.T_cam_target is not None and calibration.T_base_gripper is not None
        keep = calibration.inliers
        assert joints is not None
        q0 = kinematics.check_joints(joints, len(keep))[keep]
        C0 = calibration.T_cam_target[keep]
        levels, prior, E, note = _link_sizes(
            calibration, calibration.T_base_gripper[keep], C0, model
        )
    if link_prior is not None:
        prior, note = link_prior, "the link prior's sizes as given"
    F0, P, gauge = link_information(kinematics, q0, C0, setup_, X_, Y_, E, levels, prior)
    from scipy.linalg import null_space

    basis = null_space(gauge[:, 12:])
    N = np.zeros((len(P), 12 + basis.shape[1]))
    N[:12, :12] = np.eye(12)
    N[12:, 12:] = basis
    F = _reduced(F0, basis)
    M0 = np.einsum("mpk,mqk->pq", F, F) + N.T @ P @ N
    return DesignModel(
        "links", setup_, X_, Y_, model, M0, recorded, kinematics, E, levels, prior, basis, (note,)
    )


# --------------------------------------------------------------------------------------------
# candidates


def _views(n: int, gen: np.random.Generator, c: ViewConstraints, edges: float = 0.0) -> Array:
    """``T_target_cam`` (n, 4, 4) of candidate views (module docstring); uniform on the cap,
    except a fraction ``edges`` on the constraints' edges (the largest tilt, the nearest or
    farthest distance, a roll at its limit when it has one): optimal designs sit there."""
    ca, cb = np.cos(np.radians(c.tilt_deg))
    tilt = np.arccos(gen.uniform(cb, ca, n))
    azimuth = gen.uniform(-np.pi, np.pi, n)
    distance = gen.uniform(*c.distance_m, n)
    aim = gen.normal(0.0, c.aim_m, (n, 3)) * [1.0, 1.0, 0.0]
    roll_angle = gen.uniform(-1.0, 1.0, n) * np.radians(c.roll_deg)
    if edges > 0.0:
        edge = gen.random(n) < edges
        tilt = np.where(edge, np.radians(c.tilt_deg[1]), tilt)
        distance = np.where(edge, np.where(gen.random(n) < 0.5, *c.distance_m), distance)
        if c.roll_deg < 180.0:
            side = np.where(gen.random(n) < 0.5, -1.0, 1.0) * np.radians(c.roll_deg)
            roll_angle = np.where(edge, side, roll_angle)
    eye = distance[:, None] * np.stack(
        [np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)], -1
    )
    z = aim - eye
    z /= np.linalg.norm(z, axis=-1, keepdims=True)
    x = np.cross([0.0, -1.0, 0.0], z)
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    R = np.stack([x, np.cross(z, x), z], axis=-1)
    roll = matrix_from_rotvec(np.outer(roll_angle, [0.0, 0.0, 1.0]))
    return transform_from(R @ roll, eye)


def _candidates(
    n: int,
    gen: np.random.Generator,
    c: ViewConstraints,
    X: Array,
    Y: Array,
    setup: str,
    recorded: Array | None,
    feasible: Feasible | None,
    edges: float = 0.0,
) -> tuple[Array, Array]:
    """Candidate gripper poses within the constraints and the camera poses they give."""
    V = _views(n, gen, c, edges)
    C = transform_inverse(V)
    G = (Y @ V if setup == "eye-in-hand" else Y @ C) @ transform_inverse(X)
    keep = np.ones(n, dtype=bool)
    lo, hi = c.workspace_min, c.workspace_max
    if lo is None and recorded is not None and len(recorded):
        p = recorded[:, :3, 3]
        lo, hi = p.min(axis=0) - c.margin_m, p.max(axis=0) + c.margin_m
    if lo is not None and hi is not None:
        p = G[:, :3, 3]
        keep &= np.all((p >= np.asarray(lo)) & (p <= np.asarray(hi)), axis=1)
    if c.max_rotation_deg is not None and recorded is not None and len(recorded):
        from handeye.geometry import average_transforms

        mean = average_transforms(recorded)[:3, :3]
        angle = np.linalg.norm(rotvec_from_matrix(mean.T @ G[:, :3, :3]), axis=-1)
        keep &= angle <= np.radians(c.max_rotation_deg)
    if feasible is not None and keep.any():
        idx = np.flatnonzero(keep)
        ok = np.asarray(feasible(G[idx]), dtype=bool)
        if ok.shape != idx.shape:
            raise InputError(
                f"feasible(...) must return one bool per pose: got shape {ok.shape} for "
                f"{len(idx)} poses"
            )
        keep[idx] = ok
    return G[keep], C[keep]


# --------------------------------------------------------------------------------------------
# the greedy design


def _prior(rotation_deg: float, translation_m: float) -> Array:
    return np.diag(
        np.tile(np.r_[np.full(3, np.radians(rotation_deg) ** -2), np.full(3, translation_m**-2)], 2)
    )


def _scores(M: Array, F: Array, criterion: Criterion, lever_m: float) -> Array:
    """The criterion of adding each candidate (larger is better)."""
    Minv = np.linalg.inv(M)
    K = np.eye(6) + np.swapaxes(F, 1, 2) @ Minv @ F  # (m, 6, 6)
    if criterion == "D" and len(M) == 12:
        return np.asarray(np.linalg.slogdet(K)[1], dtype=np.float64)
    MF = (Minv @ F)[:, :12]  # (m, 12, 6): X and Y, the link errors marginalised
    C = Minv[:12, :12] - MF @ np.linalg.solve(K, np.swapaxes(MF, 1, 2))
    if criterion == "D":
        return -np.asarray(np.linalg.slogdet(C)[1], dtype=np.float64)
    if criterion == "DX":
        return -np.asarray(np.linalg.slogdet(C[:, :6, :6])[1], dtype=np.float64)
    w = np.r_[np.full(3, lever_m), np.ones(3)]
    CX = C[:, :6, :6] * np.outer(w, w)
    if criterion == "AX":
        return -np.asarray(np.trace(CX, axis1=1, axis2=2), dtype=np.float64)
    return -np.asarray(np.linalg.eigvalsh(CX)[:, -1], dtype=np.float64)


def _greedy(
    M0: Array,
    F: Array,
    k: int,
    criterion: Criterion,
    lever_m: float,
    prior: Array,
    chosen: list[int] | None = None,
) -> list[int]:
    """Indices of ``k`` candidates chosen one at a time (each the best given those before),
    continuing from ``chosen``."""
    chosen = [] if chosen is None else list(chosen)
    M = M0 + sum((F[j] @ F[j].T for j in chosen), np.zeros_like(M0))
    free = np.ones(len(F), dtype=bool)
    free[chosen] = False
    while len(chosen) < min(k, len(F)):
        idx = np.flatnonzero(free)
        best = idx[int(np.argmax(_scores(M + prior, F[idx], criterion, lever_m)))]
        M = M + F[best] @ F[best].T
        free[best] = False
        chosen.append(int(best))
    return chosen


def _exchange(
    M0: Array,
    F: Array,
    chosen: list[int],
    criterion: Criterion,
    lever_m: float,
    prior: Array,
    passes: int = 3,
) -> list[int]:
    """Fedorov's exchange after the greedy design: each chosen pose in turn is replaced by the
    candidate that is best given all the others, while that improves the criterion (a pass
    changes nothing: stop). The criterion never gets worse; the order stays the greedy one."""
    chosen = list(chosen)
    M = M0 + sum((F[j] @ F[j].T for j in chosen), np.zeros_like(M0))
    for _ in range(passes):
        changed = False
        for pos in range(len(chosen)):
            j = chosen[pos]
            M_rest = M - F[j] @ F[j].T
            taken = np.zeros(len(F), dtype=bool)
            taken[chosen] = True
            taken[j] = False
            idx = np.flatnonzero(~taken)
            scores = _scores(M_rest + prior, F[idx], criterion, lever_m)
            best = int(idx[int(np.argmax(scores))])
            current = float(scores[int(np.flatnonzero(idx == j)[0])])
            if best != j and float(np.max(scores)) > current + 1e-12 * max(abs(current), 1.0):
                chosen[pos] = best
                M = M_rest + F[best] @ F[best].T
                changed = True
        if not changed:
            break
    return chosen


def _infos(M0: Array, F: Array, chosen: list[int]) -> list[Array]:
    """The information after each of the chosen poses, in order."""
    out, M = [], M0.copy()
    for j in chosen:
        M = M + F[j] @ F[j].T
        out.append(M.copy())
    return out


def _start(
    T_base_gripper: npt.ArrayLike | None,
    T_cam_target: npt.ArrayLike | None,
    calibration: Calibration | None,
    setup: str,
    X: npt.ArrayLike | None,
    Y: npt.ArrayLike | None,
    noise: NoiseModel | None,
) -> tuple[Array, Array, NoiseModel, Array, Array | None, str]:
    """X, Y, the noise, the information of the recorded poses, the recorded gripper poses and
    the setup: from a calibration, from poses (calibrated with ``auto``), or nominal."""
    from handeye.calibration import calibrate
    from handeye.estimation.likelihood import information

    if calibration is None and T_base_gripper is not None:
        if T_cam_target is None:
            raise InputError("give both T_base_gripper and T_cam_target (or neither)")
        calibration = calibrate(T_base_gripper, T_cam_target, setup=setup)
    if calibration is not None:
        G, C = calibration.T_base_gripper, calibration.T_cam_target
        if G is None or C is None or calibration.noise is None:
            raise InputError("plan needs a calibration of method 'auto' (with its poses)")
        model = calibration.noise.model if noise is None else noise
        keep = calibration.inliers
        M0 = information(
            G[keep], C[keep], calibration.X, calibration.Y, setup=calibration.setup, noise=model
        )
        return calibration.X, calibration.Y, model, M0, G[keep], calibration.setup
    if setup not in ("eye-in-hand", "eye-to-hand"):
        raise InputError(f"unknown setup {setup!r}; expected one of: eye-in-hand, eye-to-hand")
    from handeye.validation import check_transforms

    Xn, Yn = nominal_geometry(setup)
    X_ = Xn if X is None else np.asarray(X, dtype=np.float64)
    Y_ = Yn if Y is None else np.asarray(Y, dtype=np.float64)
    check_transforms(X_[None], "X")
    check_transforms(Y_[None], "Y")
    return X_, Y_, DEFAULT_NOISE if noise is None else noise, np.zeros((12, 12)), None, setup


def nominal_geometry(setup: str) -> tuple[Array, Array]:
    """The nominal X and Y of a first plan: eye-in-hand, the camera 5 cm out along the flange's
    z and looking along it, the target 0.5 m in front of the base on the table (its +z up);
    eye-to-hand, the target 2 cm out on the flange facing out, the camera 1 m above the point
    0.5 m in front of the base, looking down."""
    if setup == "eye-in-hand":
        return transform_from(np.eye(3), [0.0, 0.0, 0.05]), transform_from(
            np.eye(3), [0.5, 0.0, 0.0]
        )
    down = matrix_from_rotvec([np.pi, 0.0, 0.0])
    return transform_from(np.eye(3), [0.0, 0.0, 0.02]), transform_from(down, [0.5, 0.0, 1.0])


class _Solved:
    """An ``inverse`` as the ``feasible`` filter of :func:`_candidates` (called once, on the
    candidates within the other constraints), keeping the joints of those it reached."""

    def __init__(self, inverse: Inverse, dof: int | None) -> None:
        self.inverse, self.dof = inverse, dof
        self.joints: Array | None = None

    def __call__(self, G: Array) -> NDArray[np.bool_]:
        q, ok = self.inverse(G)
        q, ok = np.asarray(q, dtype=np.float64), np.asarray(ok, dtype=bool)
        if ok.shape != (len(G),) or q.ndim != 2 or len(q) != len(G):
            raise InputError(
                f"inverse(...) must return joints (m, dof) and one bool per pose: got shapes "
                f"{q.shape} and {ok.shape} for {len(G)} poses"
            )
        if self.dof is not None and q.shape[1] != self.dof:
            raise InputError(
                f"inverse(...) gave {q.shape[1]} joints per pose; the chain has {self.dof}"
            )
        self.joints = q[ok]
        return ok


def plan(
    T_base_gripper: npt.ArrayLike | None = None,
    T_cam_target: npt.ArrayLike | None = None,
    *,
    n_poses: int = 10,
    setup: str = "eye-in-hand",
    calibration: Calibration | None = None,
    X: npt.ArrayLike | None = None,
    Y: npt.ArrayLike | None = None,
    noise: NoiseModel | None = None,
    criterion: Criterion | None = None,
    constraints: ViewConstraints | None = None,
    feasible: Feasible | None = None,
    kinematics: Chain | None = None,
    joints: npt.ArrayLike | None = None,
    inverse: Inverse | None = None,
    link_prior: Prior | None = None,
    target: tuple[float, float] | None = None,
    max_poses: int = 60,
    candidates: int = 2000,
    lever_m: float | None = None,
    prior_rotation_deg: float = 30.0,
    prior_translation_m: float = 0.5,
    exchange: bool = PLAN_EXCHANGE,
    edges: float = PLAN_EDGES,
    rng: RandomLike = 0,
) -> Plan:
    """Propose the next ``n_poses`` robot poses that most reduce the uncertainty of X and Y
    (module docstring).

    Parameters
    ----------
    T_base_gripper, T_cam_target:
        (n, 4, 4) the poses recorded so far (calibrated with ``auto`` first), or None.
    calibration:
        Instead of poses: a calibration of ``auto`` (its X, Y, noise and poses are used).
    setup, X, Y, noise:
        Without recorded poses: the setup and the nominal X and Y (default
        :func:`nominal_geometry`) and noise (default :data:`DEFAULT_NOISE`).
    criterion:
        ``"D"`` (D-optimal on X and Y), ``"DX"`` (on X alone), ``"AX"`` (A-optimal on X) or
        ``"worst"`` (the worst direction of X); default :data:`DEFAULT_CRITERION` of the model
        (``"D"`` on the poses, ``"AX"`` on the link model).
    constraints:
        The view, workspace and rotation constraints (:class:`ViewConstraints`).
    feasible:
        Optional filter ``feasible(T_base_gripper (m, 4, 4)) -> (m,) bool`` (e.g. the arm's
        reachability).
    kinematics, joints:
        The robot's chain and the recorded poses' joint readings (n, dof): design on the link
        model (:func:`design_model`; needs ``inverse``).
    inverse:
        Instead of ``feasible``: the inverse kinematics ``inverse(T_base_gripper (m, 4, 4)) ->
        (joints (m, dof), reached (m,) bool)`` (e.g. ``handeye.sim.arms.inverse`` of an arm);
        the poses it reaches are the candidates, and the plan carries their joints.
    link_prior:
        The link model's prior sizes (rad, rad, m) instead of the calibration's estimate.
    target:
        ``(rotation_deg, translation_mm)``: also find how many proposed poses bring the largest
        1-sigma of X within it (greedy, up to ``max_poses``).
    candidates:
        Candidate views drawn.
    lever_m:
        The rotation's lever for ``"worst"`` (default the middle of the distance range).
    prior_rotation_deg, prior_translation_m:
        The weak prior that makes the criterion defined before X and Y are determined.
    exchange:
        Fedorov's exchange after the greedy choice (module docstring).
    edges:
        The fraction of candidates drawn on the constraints' edges (module docstring).
    rng:
        Seed or generator of the candidates.

    Returns
    -------
    Plan

    Examples
    --------
    >>> p = plan(n_poses=6, rng=0)
    >>> p.T_base_gripper.shape, bool(np.isfinite(p.sigma_rotation_deg[-1]).all())
    ((6, 4, 4), True)
    """
    start = time.perf_counter()
    if n_poses < 1:
        raise InputError(f"n_poses must be at least 1; got {n_poses}")
    criterion = criterion or DEFAULT_CRITERION["poses" if kinematics is None else "links"]
    if criterion not in CRITERIA:
        raise InputError(f"unknown criterion {criterion!r}; expected one of: {', '.join(CRITERIA)}")
    if target is not None and not (target[0] > 0 and target[1] > 0):
        raise InputError(f"target sigma must be > 0 deg and > 0 mm; got {target}")
    if not 0.0 <= edges <= 1.0:
        raise InputError(f"edges must be a fraction within 0-1; got {edges}")
    if inverse is not None and feasible is not None:
        raise InputError(
            "give feasible= or inverse= (which filters the poses it reaches), not both"
        )
    if kinematics is not None and inverse is None:
        raise InputError("the link model needs each candidate's joints: give inverse=")
    c = ViewConstraints() if constraints is None else constraints
    design = design_model(
        T_base_gripper, T_cam_target, setup=setup, calibration=calibration, X=X, Y=Y,
        noise=noise, kinematics=kinematics, joints=joints, link_prior=link_prior,
    )  # fmt: skip
    solved = (
        None
        if inverse is None
        else _Solved(inverse, None if kinematics is None else kinematics.dof)
    )
    G, C = _candidates(
        candidates, _rng(rng), c, design.X, design.Y, design.setup, design.recorded,
        feasible if solved is None else solved, edges,
    )  # fmt: skip
    if len(G) < n_poses:
        raise InputError(
            f"only {len(G)} of {candidates} candidate poses satisfy the constraints (view, "
            f"workspace, rotation, feasibility); {n_poses} asked: widen the constraints"
        )
    q = None if solved is None else solved.joints
    F = design.factors(G, C, q)
    lever = float(np.mean(c.distance_m)) if lever_m is None else lever_m
    prior = np.zeros((design.size, design.size))
    prior[:12, :12] = _prior(prior_rotation_deg, prior_translation_m)
    k = max(n_poses, max_poses if target is not None else 0)
    chosen = _greedy(design.M0, F, n_poses, criterion, lever, prior)
    if exchange:
        chosen = _exchange(design.M0, F, chosen, criterion, lever, prior)
    chosen = _greedy(design.M0, F, k, criterion, lever, prior, chosen)  # on to the target
    sd = np.array([design.sigmas(M) for M in [design.M0, *_infos(design.M0, F, chosen)]])
    rot, trans = np.degrees(sd[:, 0:3]), 1e3 * sd[:, 3:6]
    m = n_poses + 1
    return Plan(
        setup=design.setup,
        criterion=criterion,
        T_base_gripper=G[chosen[:n_poses]],
        T_cam_target=C[chosen[:n_poses]],
        sigma_rotation_deg=rot[:m],
        sigma_translation_mm=trans[:m],
        sigma_Y_rotation_deg=np.degrees(sd[:m, 6:9]),
        sigma_Y_translation_mm=1e3 * sd[:m, 9:12],
        X=design.X,
        Y=design.Y,
        noise=design.noise,
        n_recorded=0 if design.recorded is None else len(design.recorded),
        n_candidates=candidates,
        n_feasible=len(G),
        seconds=time.perf_counter() - start,
        target=target,
        poses_needed=_needed(rot, trans, target),
        notes=design.notes,
        model=design.model,
        joints=None if q is None else q[chosen[:n_poses]],
        joint_names=() if kinematics is None else kinematics.joint_names,
        link_prior=design.prior,
        camera_levels=design.levels,
    )


def _needed(rot: Array, trans: Array, target: tuple[float, float] | None) -> int | None:
    """The number of proposed poses after which the largest 1-sigma of X is within ``target``
    (rows: after 0, 1, ... poses), or None."""
    if target is None:
        return None
    ok = np.flatnonzero(
        (np.nanmax(np.where(np.isnan(rot), np.inf, rot), axis=1) <= target[0])
        & (np.nanmax(np.where(np.isnan(trans), np.inf, trans), axis=1) <= target[1])
    )
    return int(ok[0]) if len(ok) else None


def relaxation_bound(
    M0: Array,
    F: Array,
    n: int,
    part: slice,
    *,
    iterations: int = 300,
    tolerance: float = 1e-3,
) -> tuple[float, float, Array]:
    r"""A lower bound on the trace of a block of the covariance, ``tr [M(D)^-1]_{part}``, over
    EVERY design ``D`` of ``n`` poses from the candidates ``F`` (m, p, 6) added to ``M0``: the
    continuous relaxation of A-optimal design,

    .. math::
        \min_w f(w) = \mathrm{tr}\, E^T \Big(M_0 + \sum_i w_i F_i F_i^T\Big)^{-1} E, \qquad
        0 \le w_i \le 1, \quad \sum_i w_i = n,

    ``E`` the columns of ``part``. ``f`` is convex (the trace of the inverse is convex on the
    positive definite matrices, and ``M`` affine in ``w``), and every design of ``n`` distinct
    candidates is a vertex of the polytope, so ``min f`` is below the trace of each. Solved by
    Frank-Wolfe: the linear minimiser over the polytope puts weight 1 on the ``n`` candidates of
    the most negative gradient ``g_i = -|F_i^T M^{-1} E|^2``, the step along it by line search.
    By convexity ``f(w^*) >= f(w) + g^T (s - w)`` at every iterate (the Frank-Wolfe gap): the
    largest of these is a CERTIFIED lower bound whatever the convergence; the iterations stop
    when the gap is below ``tolerance`` of ``f``.

    Returns
    -------
    bound : the certified lower bound.
    value : ``f`` at the last weights (the relaxation's value, above the bound).
    w : (m,) the last weights.
    """
    from scipy.optimize import minimize_scalar

    m, p, _ = F.shape
    if not 0 < n <= m:
        raise InputError(f"n must be within 1-{m} (the candidates); got {n}")
    A = np.swapaxes(F, 0, 1).reshape(p, 6 * m)
    E = np.eye(p)[:, part]

    def info(w: Array) -> Array:
        return np.asarray(M0 + (A * np.repeat(w, 6)) @ A.T, dtype=np.float64)

    def value(M: Array) -> float:
        return float(np.trace(E.T @ np.linalg.solve(M, E)))

    w = np.full(m, n / m)
    M = info(w)
    bound = -np.inf
    f = value(M)
    for _ in range(iterations):
        B = np.linalg.solve(M, E)
        g = -np.sum((A.T @ B).reshape(m, 6, -1) ** 2, axis=(1, 2))
        s_ = np.zeros(m)
        s_[np.argsort(g)[:n]] = 1.0
        bound = max(bound, f + float(g @ (s_ - w)))
        if f - bound <= tolerance * f:
            break
        D = info(s_) - M
        step = minimize_scalar(
            lambda a, M=M, D=D: value(M + a * D), bounds=(0.0, 1.0), method="bounded",
            options={"xatol": 1e-6},
        )  # fmt: skip
        a = float(step.x)
        w, M = w + a * (s_ - w), M + a * D
        f = value(M)
    return float(bound), f, w


def weakest_direction(calibration: Calibration) -> tuple[str, float, Array] | None:
    """The weakest direction of X: ``("rotation", sigma_deg, axis)`` or ``("translation",
    sigma_mm, axis)`` with ``axis`` (3,) the unit direction (X's parent frame, the gripper),
    from the largest eigenvalue of X's covariance (rotation scaled by 0.5 m, a rotation error
    as the displacement it causes half a metre away); None without a covariance."""
    cov = calibration.covariance_X
    if cov is None or np.isnan(cov).any():
        return None
    lever = 0.5
    w = np.r_[np.full(3, lever), np.ones(3)]
    _, vecs = np.linalg.eigh(cov * np.outer(w, w))
    v = vecs[:, -1]
    rot, trans = np.linalg.norm(v[:3]), np.linalg.norm(v[3:])
    if rot >= trans:
        axis = v[:3] / rot
        sigma = float(np.degrees(np.sqrt(axis @ cov[:3, :3] @ axis)))
        return "rotation", sigma, axis
    axis = v[3:] / trans
    return "translation", float(1e3 * np.sqrt(axis @ cov[3:, 3:] @ axis)), axis


@dataclass(frozen=True)
class Hint:
    """The pose that best reduces the weakest direction of X (:func:`next_pose_hint`): the
    direction (``kind`` "rotation" or "translation", unit ``axis`` in the gripper frame, its
    1-sigma before and after, degrees or millimetres), the proposed gripper pose, the recorded
    pose nearest to it in orientation (``from_pose``) and the rotation between them (``tilt_deg``
    about ``tilt_axis``, in that pose's gripper frame)."""

    kind: str
    axis: Array
    sigma_before: float
    sigma_after: float
    T_base_gripper: Array
    from_pose: int
    tilt_deg: float
    tilt_axis: Array

    @property
    def reduction(self) -> float:
        """The fraction by which the pose reduces the weakest direction's 1-sigma."""
        return 1.0 - self.sigma_after / self.sigma_before


def next_pose_hint(
    calibration: Calibration, *, candidates: int = 500, rng: RandomLike = 0
) -> Hint | None:
    """The candidate view (as :func:`plan` draws them, default constraints) that most reduces
    the 1-sigma of X along its weakest direction (:func:`weakest_direction`); None when X has no
    covariance or no candidate fits."""
    weakest = weakest_direction(calibration)
    if weakest is None or calibration.T_base_gripper is None:
        return None
    kind, _, axis = weakest
    X, Y, model, M0, recorded, setup = _start(None, None, calibration, "", None, None, None)
    G, C = _candidates(candidates, _rng(rng), ViewConstraints(), X, Y, setup, recorded, None)
    if not len(G) or recorded is None:
        return None
    F = pose_information(G, C, X, Y, setup, model)
    Minv = np.linalg.pinv(M0)
    MF = Minv @ F
    K = np.eye(6) + np.swapaxes(F, 1, 2) @ MF
    Cn = Minv - MF @ np.linalg.solve(K, np.swapaxes(MF, 1, 2))
    part = slice(0, 3) if kind == "rotation" else slice(3, 6)
    var = np.einsum("i,mij,j->m", axis, Cn[:, part, part], axis)
    best = int(np.argmin(var))
    unit = np.degrees if kind == "rotation" else (lambda v: 1e3 * v)
    after = float(unit(np.sqrt(max(var[best], 0.0))))
    before = float(unit(np.sqrt(axis @ Minv[part, part] @ axis)))
    rel = np.swapaxes(recorded[:, :3, :3], 1, 2) @ G[best, :3, :3]  # R_near^T R_new
    rv = rotvec_from_matrix(rel)
    near = int(np.argmin(np.linalg.norm(rv, axis=1)))
    angle = float(np.linalg.norm(rv[near]))
    tilt_axis = rv[near] / angle if angle > 0 else np.array([0.0, 0.0, 1.0])
    return Hint(kind, axis, before, after, G[best], near, float(np.degrees(angle)), tilt_axis)
