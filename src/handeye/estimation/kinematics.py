r"""The robot's kinematics as a model of its systematic error: a serial chain whose links are a
little off, estimated with X and Y from the joint readings and the camera.

Chain (:class:`Chain`). ``n`` revolute joints; joint ``i`` turns by ``q_i`` about the unit axis
``a_i`` of its frame, and fixed transforms ``O_0 ... O_n`` (the links) join them:

.. math::
    T_{base,gripper}(q) = O_0\, \mathrm{Rot}(a_1, q_1)\, O_1\, \mathrm{Rot}(a_2, q_2) \cdots
        \mathrm{Rot}(a_n, q_n)\, O_n .

Denavit-Hartenberg tables (standard and modified) and URDF chains are written this way
(:meth:`Chain.from_dh`, :meth:`Chain.from_urdf`).

Error model. A real arm's links are not those of its table: joint zero offsets, link lengths,
twists and lateral offsets, each a small rigid error of a link. The TRUE chain is the nominal one
with each inner link ``O_i`` (``i = 1 .. n-1``) followed by a small transform ``E_i``; the errors
of ``O_0`` and of the first joint's zero are a constant transform in the base frame (``Y``
absorbs them, eye-in-hand and eye-to-hand alike), those of ``O_n`` and of the last joint's zero
a constant transform in the flange frame (``X`` absorbs them): only the inner ``E_i`` change how
the flange moves with the joints, and only they are estimated (a joint zero offset of joint
``i + 1`` is the rotation of ``E_i`` about ``a_{i+1}``). Directions of the ``E_i`` that the data
cannot tell apart (an offset along a joint axis moved from one link to the next) are held by a
Gaussian prior: the rotation of ``E_i`` about the next joint's axis (its zero offset) with
1-sigma ``s_off``, about the two axes across it (a tilt of the axis) ``s_tilt`` each, its
translation ``s_trans`` per axis (a calibrated industrial arm: a few hundredths of a degree, a
few tenths of a millimetre), whose three sizes are estimated from the data
(:func:`estimate_prior`, empirical Bayes); :func:`choose_robot_model` chooses between this model
and the poses as reported by held-out prediction.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import cast

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.estimation.engine import (
    NOISE_ADOPT,
    Block,
    Evaluation,
    Linearization,
    RobustLoss,
    SE3Block,
    Solution,
    State,
    covariance_of,
    hat_diagonal,
    least_squares,
    leave_one_out,
    normal_equations,
)
from handeye.estimation.likelihood import chain_residual_model, inverse_left_jacobian
from handeye.geometry import (
    matrix_from_rotvec,
    rotation_with_z,
    rotvec_from_matrix,
    skew,
    transform_from,
    transform_inverse,
)

__all__ = [
    "PRIOR_RANGE",
    "PRIOR_ROUNDS",
    "PRIOR_START",
    "PRIOR_TOLERANCE",
    "Chain",
    "LinkFit",
    "LinkProblem",
    "Prior",
    "RobotModelChoice",
    "choose_robot_model",
    "covariance_parts",
    "estimate_prior",
    "fit_links",
    "link_information",
    "pose_influence",
    "prior_dict",
    "prior_from_dict",
    "refit_held_out",
]

Array = NDArray[np.float64]


def _rx(angle: float) -> Array:
    c, s = np.cos(angle), np.sin(angle)
    return transform_from(np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]), np.zeros(3))


def _rz(angle: float) -> Array:
    c, s = np.cos(angle), np.sin(angle)
    return transform_from(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.zeros(3))


def _translation(x: float = 0.0, z: float = 0.0) -> Array:
    return transform_from(np.eye(3), np.array([x, 0.0, z]))


@dataclass(frozen=True, eq=False)
class Chain:
    """A serial chain of revolute joints (module docstring).

    Attributes
    ----------
    links:
        (n + 1, 4, 4) the fixed transforms ``O_0 .. O_n``: base to the first joint's frame, joint
        ``i``'s frame (after its rotation) to joint ``i + 1``'s, the last joint's to the flange.
    axes:
        (n, 3) the joint axes, each in its joint's frame (made unit).
    joint_names:
        The joints, base to flange (``joint_1 ..`` when not named).
    name:
        What the chain is (an arm's name, a URDF's base and tip).
    """

    links: Array
    axes: Array
    joint_names: tuple[str, ...] = ()
    name: str = "chain"

    def __post_init__(self) -> None:
        links = np.asarray(self.links, dtype=np.float64)
        axes = np.asarray(self.axes, dtype=np.float64)
        n = len(axes)
        if n < 2 or axes.shape != (n, 3) or links.shape != (n + 1, 4, 4):
            raise InputError(
                f"a chain needs n >= 2 joint axes (n, 3) and n + 1 links (n + 1, 4, 4); got "
                f"axes {axes.shape} and links {links.shape}"
            )
        norms = np.linalg.norm(axes, axis=1)
        if not (np.all(np.isfinite(links)) and np.all(norms > 0)):
            raise InputError("a chain's links must be finite and its axes non-zero")
        names = tuple(self.joint_names) or tuple(f"joint_{i + 1}" for i in range(n))
        if len(names) != n:
            raise InputError(f"a chain of {n} joints needs {n} joint names; got {len(names)}")
        object.__setattr__(self, "links", links)
        object.__setattr__(self, "axes", axes / norms[:, None])
        object.__setattr__(self, "joint_names", names)

    @property
    def dof(self) -> int:
        return len(self.axes)

    @classmethod
    def from_dh(
        cls,
        convention: str,
        a: npt.ArrayLike,
        d: npt.ArrayLike,
        alpha: npt.ArrayLike,
        offset: npt.ArrayLike | None = None,
        flange: npt.ArrayLike | None = None,
        *,
        name: str = "dh",
        joint_names: tuple[str, ...] = (),
    ) -> Chain:
        """A Denavit-Hartenberg table as a chain: ``convention`` ``"standard"`` (``A_i =
        Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``) or ``"modified"`` (Craig: ``A_i =
        Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)``, row ``i`` holding ``a_{i-1}`` and
        ``alpha_{i-1}``), ``theta_i = q_i + offset_i``, then the fixed ``flange``: the flange
        pose is ``A_1 .. A_n flange``. Metres and radians."""
        a, d, alpha = (np.asarray(v, dtype=np.float64) for v in (a, d, alpha))
        n = len(a)
        off = np.zeros(n) if offset is None else np.asarray(offset, dtype=np.float64)
        F = np.eye(4) if flange is None else np.asarray(flange, dtype=np.float64)
        if not (d.shape == alpha.shape == off.shape == (n,)):
            raise InputError("a DH table needs a, d, alpha and offset of one length each")
        if convention == "standard":  # O_0 = I, O_i = Rz(off_i) Tz(d_i) Tx(a_i) Rx(alpha_i)
            link = [_rz(off[i]) @ _translation(a[i], d[i]) @ _rx(alpha[i]) for i in range(n)]
            links = [np.eye(4), *link[:-1], link[-1] @ F]
        elif convention == "modified":  # O_0 = Rx(alpha_0) Tx(a_0), O_i = Rz Tz Rx(alpha_i) Tx(a_i)
            head = [_rx(alpha[i]) @ _translation(a[i]) for i in range(n)]
            tail = [_rz(off[i]) @ _translation(z=d[i]) for i in range(n)]
            links = [head[0], *(tail[i] @ head[i + 1] for i in range(n - 1)), tail[-1] @ F]
        else:
            raise InputError(f"unknown DH convention {convention!r}: use standard or modified")
        return cls(np.array(links), np.tile([0.0, 0.0, 1.0], (n, 1)), joint_names, name)

    @classmethod
    def from_urdf(
        cls,
        origins: npt.ArrayLike,
        axes: npt.ArrayLike,
        tip: npt.ArrayLike,
        *,
        name: str = "urdf",
        joint_names: tuple[str, ...] = (),
    ) -> Chain:
        """A URDF chain as a chain: ``origins`` (n, 4, 4) each moving joint's ``<origin>`` (the
        fixed joints before it folded in), ``axes`` (n, 3) their ``<axis>``, ``tip`` the fixed
        transform from the last joint to the tip link: ``T = prod_i origin_i Rot(axis_i, q_i)
        tip``."""
        origins = np.asarray(origins, dtype=np.float64)
        links = np.concatenate([origins, np.asarray(tip, dtype=np.float64)[None]], axis=0)
        return cls(links, np.asarray(axes, dtype=np.float64), joint_names, name)

    def check_joints(self, joints: npt.ArrayLike, n_poses: int) -> Array:
        """``joints`` as an (n_poses, dof) array of finite angles (InputError naming the pose
        and the joint otherwise)."""
        q = np.asarray(joints, dtype=np.float64)
        if q.shape != (n_poses, self.dof):
            raise InputError(
                f"joints must be ({n_poses}, {self.dof}): one reading of each of the "
                f"{self.dof} joints of {self.name} per robot pose; got shape {q.shape}"
            )
        bad = np.argwhere(~np.isfinite(q))
        if len(bad):
            i, j = bad[0]
            raise InputError(f"joints: pose {i}, {self.joint_names[j]} is {q[i, j]}")
        return q

    def forward(self, q: npt.ArrayLike, errors: Array | None = None) -> Array:
        """Flange poses (..., 4, 4) at joint angles ``q`` (..., n), with the inner link errors
        ``errors`` (n - 1, 4, 4) (``O_i E_i``; None: the nominal chain)."""
        return self.partials(q, errors)[0]

    def partials(self, q: npt.ArrayLike, errors: Array | None = None) -> tuple[Array, Array]:
        """The flange poses ``G`` (..., 4, 4) and, for each inner link, what follows its error
        ``E_i``: ``S_i = Rot(a_{i+1}, q_{i+1}) O_{i+1} E_{i+1} .. O_n`` (..., n - 1, 4, 4), so
        that ``G = (O_0 Rot(a_1, q_1) .. O_i) E_i S_i``."""
        q = np.asarray(q, dtype=np.float64)
        n = self.dof
        rot = np.zeros((*q.shape, 4, 4))
        rot[..., :3, :3] = matrix_from_rotvec(q[..., None] * self.axes)
        rot[..., 3, 3] = 1.0
        links = self.links.copy()
        if errors is not None:
            links[1:n] = links[1:n] @ errors
        after = np.empty((*q.shape[:-1], n - 1, 4, 4))
        S = rot[..., n - 1, :, :] @ links[n]
        for i in range(n - 2, -1, -1):  # a loop over the joints, not over poses
            after[..., i, :, :] = S
            S = rot[..., i, :, :] @ links[i + 1] @ S
        return links[0] @ S, after


# --------------------------------------------------------------------------------------------
# the fit: X, Y and the inner link errors from the joint readings and the camera


#: Where the prior's sizes of the link errors start (joint offset rad, tilt rad per axis,
#: translation m per axis: a calibrated industrial arm, 0.03 deg, 0.01 deg, 0.3 mm), and the
#: range their estimates are held in.
Prior = tuple[float, float, float]
PRIOR_START: Prior = (float(np.radians(0.03)), float(np.radians(0.01)), 3e-4)
PRIOR_RANGE: tuple[Prior, Prior] = (
    (float(np.radians(1e-3)), float(np.radians(1e-3)), 1e-6),
    (float(np.radians(1.0)), float(np.radians(1.0)), 1e-2),
)


def prior_dict(prior: Prior) -> dict[str, float]:
    """A prior's sizes in the JSON's units: ``offset_deg``, ``tilt_deg``, ``translation_mm``."""
    return {
        "offset_deg": float(np.degrees(prior[0])),
        "tilt_deg": float(np.degrees(prior[1])),
        "translation_mm": 1e3 * prior[2],
    }


def prior_from_dict(d: Mapping[str, float]) -> Prior:
    """The inverse of :func:`prior_dict` (radians, radians, metres)."""
    offset, tilt = float(np.radians(d["offset_deg"])), float(np.radians(d["tilt_deg"]))
    return offset, tilt, d["translation_mm"] / 1e3


#: The outer loop of the prior's estimate: at most so many rounds, until it moves by less than
#: the tolerance (relative).
PRIOR_ROUNDS, PRIOR_TOLERANCE = 10, 0.02


@dataclass(frozen=True)
class LinkFit:
    """One fit of :class:`LinkProblem`: X, Y, the link errors ``E`` (n - 1, 4, 4) (None for
    the nominal chain), the camera noise levels it estimated (rad, m), the prior (None: links
    held nominal), the covariance of
    ``(X, Y)`` (12, 12) with the link errors marginalised, the one-step leave-one-pose-out
    steps of ``(X, Y)`` (n, 12), the held-out squared errors ``held_out`` (n,) in the common
    metric of the choice, and each pose's leverage-corrected ``influence`` on ``(X, Y)`` (n, 12;
    :func:`pose_influence`); ``held_out_rows`` (n, 6) the held-out residuals themselves
    (rotation, translation; whitened by the metric).

    With a prior, its two parts of ``covariance`` (of the linearised problem ``theta_hat =
    S^-1 J^T (J theta + n)``, ``S = F + P``: the camera's and the prior's information): the
    estimate is ``theta - S^-1 P theta + S^-1 J^T n``, so ``noise_covariance`` (12, 12) is
    ``(S^-1 F S^-1)`` of (X, Y), this data set's noise alone, and ``prior_bias`` (12, 6 (n - 1))
    is ``-(S^-1)_xE P_E``, how the prior's shrinkage moves (X, Y) with the arm's true link
    errors ``e``: a bias of covariance ``B P_E^-1 B^T`` under the prior, the rest of
    ``covariance``, and common to two fits of one arm; ``level_perturbations`` (2, 12, 12)
    what the estimated camera levels add to the uncertainty of ``noise_covariance``
    (:func:`covariance_parts`)."""

    X: Array
    Y: Array
    errors: Array | None
    levels: tuple[float, float]
    prior: Prior | None
    covariance: Array
    information: Array
    leave_one_out: Array
    held_out: Array
    iterations: int
    converged: bool
    cost: float
    influence: Array | None = None
    held_out_rows: Array | None = None
    noise_covariance: Array | None = None
    prior_bias: Array | None = None
    level_perturbations: Array | None = None


def _basis(axis: Array) -> Array:
    """(3, 3) an orthonormal basis whose first row is the unit ``axis``."""
    return rotation_with_z(axis).T[[2, 0, 1]]


def _adjoint(T: Array) -> Array:
    """``Ad_T`` (..., 6, 6) on twists ``(omega, v)``: ``(R omega, R v + t x R omega)``."""
    R, t = T[..., :3, :3], T[..., :3, 3]
    Ad = np.zeros((*T.shape[:-2], 6, 6))
    Ad[..., :3, :3] = R
    Ad[..., 3:, 3:] = R
    Ad[..., 3:, :3] = skew(t) @ R
    return Ad


class LinkProblem:
    r"""X, Y and the inner link errors ``E_i`` as an engine problem (module docstring).

    Global blocks: X, Y and, with a ``prior``, the ``n - 1`` errors ``E_i`` (SE(3) blocks,
    ``E <- (exp([a]) R_E, t_E + b)``); no local blocks. Rows: per pose, the camera residual at the
    fitted chain's flange pose ``G_i = T(q_i; E)`` (the convention of
    :func:`~handeye.estimation.likelihood.chain_residual_model`), whitened by the camera's noise
    levels (rotation, translation; estimated in the loop: the joint readings' noise, carried
    through the chain, is in them); per link, the prior row ``(B log R_E / (s_off, s_tilt,
    s_tilt), t_E / s_trans)``, ``B`` (3, 3) the basis whose first row is the next joint's axis.

    Jacobian of a camera row in ``E_i``: the step ``(a, b)`` moves ``E_i`` by the twist
    ``(a, b + t_E x a)`` in its parent frame, that is the flange by the body twist
    ``xi = Ad_{(E_i S_i)^-1} (a, b + t_E x a)`` (``S_i`` what follows ``E_i``,
    :meth:`Chain.partials`), which enters the camera residual as a robot pose error ``(e, f) =
    (xi_omega, R_G xi_v)``.
    """

    def __init__(
        self,
        chain: Chain,
        joints: Array,
        T_cam_target: Array,
        setup: str,
        levels: tuple[float, float],
        prior: Prior | None,
        *,
        estimate_levels: bool = True,
    ) -> None:
        self.chain, self.q, self.Ct, self.setup = chain, joints, T_cam_target, setup
        self.levels = np.array(levels, dtype=np.float64)
        self.estimate_levels = estimate_levels
        self.prior = prior
        self.k = 0 if prior is None else chain.dof - 1
        self.bases = np.array([_basis(a) for a in chain.axes[1:]])
        self.blocks: tuple[Block, ...] = tuple(SE3Block() for _ in range(2 + self.k))
        self.loss = RobustLoss()

    def gauge(self) -> Array:
        """(4, g) the directions of the link errors that X and Y absorb exactly, held at zero: a
        rotation about and a translation along the first joint's axis carried to ``E_1``
        (``O_0 Rot(a_1, q_1) Delta O_1 E_1 = O_0 Delta Rot(a_1, q_1) O_1 E_1``: Y's), and about and
        along the last joint's axis at ``E_{n-1}``, which directly precedes it (X's)."""
        g = 12 + 6 * self.k
        fixed = np.zeros((4, g))
        first = _adjoint(transform_inverse(self.chain.links[1]))
        a1, an = self.chain.axes[0], self.chain.axes[-1]
        fixed[0, 12:18] = first @ np.r_[a1, 0.0, 0.0, 0.0]
        fixed[1, 12:18] = first @ np.r_[0.0, 0.0, 0.0, a1]
        fixed[2, g - 6 : g - 3] = an
        fixed[3, g - 3 :] = an
        return fixed

    def _prior_rot(self) -> Array:
        assert self.prior is not None
        return np.array([self.prior[0], self.prior[1], self.prior[1]])

    def link_errors(self, state: State) -> Array | None:
        return np.array(state.globals[2:]) if self.k else None

    def _scale(self) -> Array:
        return np.repeat(self.levels, 3)

    def evaluate(self, state: State) -> Evaluation:
        X, Y = state.globals[:2]
        E = self.link_errors(state)
        G, after = self.chain.partials(self.q, E)
        eps, A_rot, A_trans, J = chain_residual_model(G, self.Ct, X, Y, self.setup)
        rows = eps / self._scale()
        if E is not None:
            assert self.prior is not None
            phi = np.einsum("kij,kj->ki", self.bases, rotvec_from_matrix(E[:, :3, :3]))
            prior = np.concatenate([phi / self._prior_rot(), E[:, :3, 3] / self.prior[2]], axis=1)
            rows = np.concatenate([rows, prior])
        return Evaluation(rows, extra=(G, after, np.concatenate([A_rot, A_trans], axis=2), J))

    def linearize(self, state: State, evaluation: Evaluation) -> Linearization:
        G, after, A, J = evaluation.extra
        n, k, w = len(G), self.k, self._scale()[:, None]
        Jg = np.zeros((n + k, 6, 12 + 6 * k))
        Jg[:n, :, :12] = J / w
        E = self.link_errors(state)
        if E is None:
            return Linearization(Jg)
        assert self.prior is not None
        to_robot = np.zeros((n, 6, 6))  # body twist -> (e, f)
        to_robot[:, :3, :3] = np.eye(3)
        to_robot[:, 3:, 3:] = G[:, :3, :3]
        phi = rotvec_from_matrix(E[:, :3, :3])
        for j in range(k):  # a loop over the links, not over poses
            step = np.eye(6)
            step[3:, :3] = skew(E[j, :3, 3])
            body = _adjoint(transform_inverse(E[j] @ after[:, j]))
            cols = slice(12 + 6 * j, 18 + 6 * j)
            Jg[:n, :, cols] = -(A @ to_robot @ body @ step) / w
            rot, trans = 12 + 6 * j, 15 + 6 * j
            Jinv = inverse_left_jacobian(phi[j : j + 1])[0]
            Jg[n + j, :3, rot:trans] = (self.bases[j] @ Jinv) / self._prior_rot()[:, None]
            Jg[n + j, 3:, trans : trans + 3] = np.eye(3) / self.prior[2]
        return Linearization(Jg)

    def update_noise(
        self, evaluation: Evaluation, linearization: Linearization, weights: Array
    ) -> float:
        """The camera's rotation and translation levels from the camera rows, each sum of
        squares over its degrees of freedom (rows less their leverages); held (0) without
        ``estimate_levels``."""
        if not self.estimate_levels:
            return 0.0
        n = len(self.q)
        reduced = normal_equations(linearization, evaluation, weights, 0.0)
        h, _ = hat_diagonal(linearization, weights, reduced)
        r = evaluation.rows[:n] * self._scale()
        new = np.array(
            [
                np.sqrt(np.sum(r[:, c] ** 2) / max(3 * n - float(np.sum(h[:n, c])), 1.0))
                for c in (slice(0, 3), slice(3, 6))
            ]
        )
        new = np.maximum(new, 1e-12)
        change = float(np.max(np.abs(np.log(new / self.levels))))
        if change > NOISE_ADOPT:
            self.levels = new
        return change


def estimate_prior(problem: LinkProblem, solution: Solution) -> Prior:
    r"""The prior's sizes from the fit (empirical Bayes, the evidence's fixed point): for each
    group of the links' prior rows (the offsets, the tilts, the translations), ``s^2 = |e|^2 /
    gamma`` with ``e`` the group's link errors and ``gamma = m - sum h`` the number of them the
    camera determines (``m`` rows, ``h`` their leverages: 1 where the prior alone holds a
    direction), held in :data:`PRIOR_RANGE`."""
    n = len(problem.q)
    ev = solution.evaluation
    lin = problem.linearize(solution.state, ev)
    h, _ = hat_diagonal(lin, solution.weights, normal_equations(lin, ev, solution.weights, 0.0))
    scale = np.r_[problem._prior_rot(), np.repeat(problem.prior[2] if problem.prior else 1, 3)]
    rows, lev = ev.rows[n:] * scale, h[n:]
    size = [
        np.sqrt(np.sum(rows[:, c] ** 2) / max(rows[:, c].size - float(np.sum(lev[:, c])), 0.5))
        for c in (slice(0, 1), slice(1, 3), slice(3, 6))
    ]
    low, high = PRIOR_RANGE
    return cast(
        Prior, tuple(float(np.clip(v, lo, hi)) for v, lo, hi in zip(size, low, high, strict=True))
    )


def _settle(
    problem: LinkProblem,
    state: State,
    fixed: Array | None,
    estimate: bool,
    max_iterations: int,
) -> Solution:
    """The fit of ``problem`` from ``state`` and, with ``estimate``, the prior's sizes by
    :func:`estimate_prior` and the fit in turn until they move by less than
    :data:`PRIOR_TOLERANCE` (at most :data:`PRIOR_ROUNDS` rounds); ``problem.prior`` ends at the
    last sizes."""
    sol = least_squares(problem, state, fixed=fixed, max_iterations=max_iterations)
    for _ in range(PRIOR_ROUNDS if estimate else 0):
        new = estimate_prior(problem, sol)
        assert problem.prior is not None
        moved = float(np.max(np.abs(np.log(np.divide(new, problem.prior)))))
        problem.prior = new
        sol = least_squares(problem, sol.state, fixed=fixed, max_iterations=max_iterations)
        if moved < PRIOR_TOLERANCE:
            break
    return sol


def fit_links(
    chain: Chain,
    joints: Array,
    T_cam_target: Array,
    setup: str,
    X0: Array,
    Y0: Array,
    levels: tuple[float, float],
    prior: Prior | str | None,
    metric: tuple[float, float],
    *,
    max_iterations: int = 50,
) -> LinkFit:
    """The fit of :class:`LinkProblem` from ``X0``, ``Y0`` and nominal links, and its one-step
    leave-one-pose-out figures (:func:`~handeye.estimation.engine.leave_one_out`; the prior rows
    are never left out): the held-out camera residual of pose ``v`` is ``eps_v + J_v d_v``, its
    squared norm whitened by ``metric`` (rotation rad, translation m: one metric for every
    candidate of a choice). ``prior``: None (the links held nominal), a size, or
    ``"estimated"``: from :data:`PRIOR_START`, the fit and :func:`estimate_prior` in turn until
    the size settles (:data:`PRIOR_ROUNDS`, :data:`PRIOR_TOLERANCE`)."""
    size = PRIOR_START if prior == "estimated" else prior
    assert not isinstance(size, str)
    problem = LinkProblem(chain, joints, T_cam_target, setup, levels, size)
    state = State((X0, Y0, *(np.eye(4) for _ in range(problem.k))))
    fixed = problem.gauge() if problem.k else None
    sol = _settle(problem, state, fixed, prior == "estimated", max_iterations)
    n = len(joints)
    groups = np.r_[np.arange(n), np.full(problem.k, n)].astype(np.int64)
    steps = leave_one_out(problem, sol, fixed=fixed, groups=groups)[:n]
    lin = problem.linearize(sol.state, sol.evaluation)
    influence = pose_influence(lin.Jg[:n], sol.evaluation.rows[:n], sol.reduced.S, fixed)
    held = sol.evaluation.rows[:n] + np.einsum("nkg,ng->nk", lin.Jg[:n], steps)
    held *= problem._scale() / np.repeat(np.asarray(metric, dtype=np.float64), 3)
    noise = bias = perturbations = None
    if problem.k:
        noise, bias, perturbations = covariance_parts(problem, sol, fixed)
    cov = covariance_of(sol.reduced.S, fixed)[:12, :12]
    E = problem.link_errors(sol.state)
    return LinkFit(
        X=sol.state.globals[0],
        Y=sol.state.globals[1],
        errors=E,
        levels=(float(problem.levels[0]), float(problem.levels[1])),
        prior=problem.prior,
        covariance=cov,
        information=np.asarray(np.linalg.pinv(cov, hermitian=True), dtype=np.float64),
        leave_one_out=steps[:, :12],
        held_out=np.sum(held * held, axis=1),
        iterations=sol.report.iterations,
        converged=sol.report.converged,
        cost=sol.report.cost,
        influence=influence[:, :12],
        held_out_rows=held,
        noise_covariance=noise,
        prior_bias=bias,
        level_perturbations=perturbations,
    )


def covariance_parts(
    problem: LinkProblem, solution: Solution, fixed: Array | None
) -> tuple[Array, Array, Array]:
    r"""The parts of a link fit's covariance ``C = S^-1`` of (X, Y) (:class:`LinkFit`), from
    one linearisation at its optimum: the noise's ``S^-1 F S^-1`` (12, 12) and the prior's bias
    ``-(S^-1)_xE P_E`` (12, 6 (dof - 1)), ``P`` the prior's information (its rows) and
    ``F = S - P`` the camera's; and what the estimated camera levels add to the uncertainty of
    ``C`` (2, 12, 12), the perturbations ``E_c`` of Kenward and Roger's law in
    :mod:`handeye.compare`. Each level ``p_c = sigma_c^2`` (rotation, translation) is a sum of
    squares over ``nu_c = 3 n - sum h`` degrees of freedom (:meth:`LinkProblem.update_noise`),
    so ``Var(p_hat_c / p_c) = 2 / nu_c``; the information of the camera's rows ``F_c`` scales as
    ``1 / p_c``, so ``dC = C F_c C (p_hat_c / p_c - 1)`` and ``E_c = C F_c C sqrt(2 / nu_c)``."""
    n, w = len(problem.q), solution.weights
    lin = problem.linearize(solution.state, solution.evaluation)
    S = solution.reduced.S
    rows = lin.Jg[n:].reshape(-1, lin.Jg.shape[2])
    P = rows.T @ (rows * np.repeat(w[n:], 6)[:, None])
    C = covariance_of(S, fixed)
    h, _ = hat_diagonal(lin, w, solution.reduced)
    levels = np.zeros((2, 12, 12))
    for j, c in enumerate((slice(0, 3), slice(3, 6))):
        J = lin.Jg[:n, c] * np.sqrt(w[:n])[:, None, None]
        nu = max(3 * n - float(np.sum(h[:n, c])), 1.0)
        levels[j] = (C @ np.einsum("nki,nkj->ij", J, J) @ C)[:12, :12] * np.sqrt(2.0 / nu)
    return (C @ (S - P) @ C)[:12, :12], -C[:12, 12:] @ P[12:, 12:], levels


def refit_held_out(
    chain: Chain,
    joints: Array,
    T_cam_target: Array,
    setup: str,
    fit: LinkFit,
    metric: tuple[float, float],
    *,
    hyperparameters: bool = True,
    max_iterations: int = 50,
) -> Array:
    r"""The EXACT leave-one-pose-out held-out residuals (n, 6) of a :func:`fit_links` fit: for
    each pose ``v``, the fit again without it, and pose ``v``'s camera residual at the refit's
    flange pose ``T(q_v; E_{-v})``, whitened by ``metric`` (rotation, translation; their
    squared norms are the refit's ``fit.held_out``). With ``hyperparameters`` the refit is
    :func:`fit_links`' whole fit on the other poses (from ``fit``'s X, Y and levels, the nominal
    links and, with a prior, :data:`PRIOR_START`): the camera levels and the prior's sizes
    re-estimated without pose ``v``. Without, they are held at ``fit``'s and the refit starts
    at ``fit``'s state: its held-out error is what the one-step ``fit.held_out`` approximates
    (``e_v = |(I - H_v)^{-1} r_v|^2`` on a linear problem, exactly)."""
    n = len(joints)
    out = np.empty((n, 6))
    links = () if fit.errors is None else tuple(fit.errors)
    if hyperparameters:
        links = tuple(np.eye(4) for _ in links)
    start = State((fit.X, fit.Y, *links))
    estimate = hyperparameters and fit.prior is not None
    for v in range(n):  # one refit per pose: the exact leave-one-out has no batched form
        keep = np.arange(n) != v
        problem = LinkProblem(
            chain, joints[keep], T_cam_target[keep], setup, fit.levels,
            PRIOR_START if estimate else fit.prior, estimate_levels=hyperparameters,
        )  # fmt: skip
        fixed = problem.gauge() if problem.k else None
        state = _settle(problem, start, fixed, estimate, max_iterations).state
        one = slice(v, v + 1)
        at = LinkProblem(chain, joints[one], T_cam_target[one], setup, metric, fit.prior)
        out[v] = at.evaluate(state).rows[0]
    return out


def pose_influence(J: Array, rows: Array, S: Array, fixed: Array | None = None) -> Array:
    r"""Each pose's leverage-corrected influence on the fit (n, g): ``u_v = S^{-1} J_v^T
    (I - H_v)^{-1/2} r_v`` with ``J_v`` (6, g), ``r_v`` (6,) pose ``v``'s whitened camera rows
    and their Jacobian, ``S`` the reduced normal equations (the prior's rows in it, the gauge
    ``fixed`` held) and ``H_v = J_v S^{-1} J_v^T`` the pose's block of the hat matrix. The
    one-step leave-one-out step is ``d_v = S^{-1} J_v^T (I - H_v)^{-1} r_v`` (Woodbury): its
    jackknife ``sum_v d_v d_v^T`` is the sandwich with each pose's residual inflated by
    ``(I - H_v)^{-1}``, twice the ``(I - H_v)^{-1/2}`` that makes ``E[r_v r_v^T] = I - H_v``
    whole (white rows), so it is biased upward by the leverages, which are large at few poses
    (``12 + 6 (dof - 1)`` parameters against ``6 n`` rows). ``sum_v u_v u_v^T`` is the
    sandwich that is unbiased under the model (MacKinnon and White's HC2, by blocks)."""
    C = covariance_of(S, fixed)
    H = np.eye(J.shape[1]) - J @ C @ np.swapaxes(J, 1, 2)
    w, V = np.linalg.eigh((H + np.swapaxes(H, 1, 2)) / 2)
    root = np.einsum("nij,nj,nkj->nik", V, 1.0 / np.sqrt(np.clip(w, 1e-6, None)), V)
    g = np.einsum("nki,nkl,nl->ni", J, root, rows)
    return np.asarray(g @ C, dtype=np.float64)


def link_information(
    chain: Chain,
    joints: Array,
    T_cam_target: Array,
    setup: str,
    X: Array,
    Y: Array,
    errors: Array | None,
    levels: tuple[float, float],
    prior: Prior,
) -> tuple[Array, Array, Array]:
    r"""The information of :class:`LinkProblem` about ``theta = (X, Y, E_1 .. E_{n-1})`` (12 +
    6 (n - 1) tangent parameters), per pose and from the prior, at ``X``, ``Y`` and the link
    errors ``errors`` (None: nominal), from the problem's own whitened rows: pose ``i``'s camera
    rows ``J_i`` (6 x p) give ``I_i = F_i F_i^T`` with ``F_i = J_i^T``, the prior's rows ``J_p``
    give ``P = J_p^T J_p``, so that the fit's reduced system at these poses is ``S = sum_i I_i +
    P`` and its covariance (the gauge held, :meth:`LinkProblem.gauge`) that of
    :func:`fit_links` at the same levels.

    Returns
    -------
    F : (n, p, 6) the factors of each pose.
    P : (p, p) the prior's information.
    gauge : (4, p) the directions held at zero.
    """
    problem = LinkProblem(chain, joints, T_cam_target, setup, levels, prior)
    E = np.broadcast_to(np.eye(4), (problem.k, 4, 4)) if errors is None else errors
    state = State((X, Y, *E))
    Jg = problem.linearize(state, problem.evaluate(state)).Jg
    n = len(joints)
    Jp = Jg[n:].reshape(-1, Jg.shape[2])
    return np.swapaxes(Jg[:n], 1, 2), Jp.T @ Jp, problem.gauge()


@dataclass(frozen=True)
class RobotModelChoice:
    """What :func:`choose_robot_model` did: every candidate's fit by name (``"poses"``: the
    links held nominal; ``"links"``: the inner link errors estimated), the chosen name and
    why, and the ``metric`` (rotation rad, translation m) that whitens the held-out errors."""

    fits: dict[str, LinkFit]
    chosen: str
    reason: str
    metric: tuple[float, float] | None = None

    def held_out(self, name: str, metric: tuple[float, float] | None = None) -> Array:
        """The held-out squared errors (n,) of candidate ``name``, whitened by ``metric``
        (None: the choice's own)."""
        fit = self.fits[name]
        if metric is None or self.metric is None or fit.held_out_rows is None:
            return fit.held_out
        return _in_metric(fit, self.metric, metric).held_out

    def difference(
        self, name: str, reference: str = "poses", metric: tuple[float, float] | None = None
    ) -> tuple[float, float]:
        """``sum_v (e_v(name) - e_v(reference))`` over the poses and its standard error
        ``sqrt(n var_v)`` (squared whitened residuals; in ``metric``, None: the choice's)."""
        d = self.held_out(name, metric) - self.held_out(reference, metric)
        return float(np.sum(d)), float(np.sqrt(len(d) * np.var(d, ddof=1)))


def _in_metric(fit: LinkFit, old: tuple[float, float], new: tuple[float, float]) -> LinkFit:
    """``fit`` with its held-out errors whitened by ``new`` in place of ``old``."""
    assert fit.held_out_rows is not None
    rows = fit.held_out_rows * np.repeat(np.divide(old, new), 3)
    return replace(fit, held_out_rows=rows, held_out=np.sum(rows * rows, axis=1))


def choose_robot_model(
    chain: Chain,
    joints: Array,
    T_cam_target: Array,
    setup: str,
    X0: Array,
    Y0: Array,
    levels: tuple[float, float],
) -> RobotModelChoice:
    r"""The robot's error model chosen by held-out prediction of the camera poses: the links held
    nominal (``"poses"``) or their errors estimated under a prior of estimated size
    (``"links"``); the link model, which has more freedom, is chosen only when it predicts the
    left-out poses better by more than the standard error of the difference (the
    one-standard-error rule: held-out prediction never favours freedom for its own sake, as the
    in-sample fit does). ``levels`` (the camera's, rad and m) start the fits.

    The held-out errors of both are whitened by one metric, the camera rows' residual levels of
    the poses-as-reported fit (rotation, translation: each sum of squares over its degrees of
    freedom, :meth:`LinkProblem.update_noise`). A held-out residual carries the camera's noise
    AND the robot's (its readings and links, through the chain): the reference fit's levels
    are the scale of that whole residual, per part, so that each part of a held-out error
    counts by its own expected size. ``auto``'s camera levels are only the camera's part of a
    split of that noise between the robot and the camera, which a few poses may not separate
    (one part near zero): whitened by them, that part alone would decide the choice."""
    poses = fit_links(chain, joints, T_cam_target, setup, X0, Y0, levels, None, levels)
    metric = poses.levels
    poses = _in_metric(poses, levels, metric)
    links = fit_links(
        chain, joints, T_cam_target, setup, poses.X, poses.Y, poses.levels, "estimated", metric
    )
    choice = RobotModelChoice({"poses": poses, "links": links}, "poses", "", metric)
    total, se = choice.difference("links")
    if total < -se:
        reason = (
            f"the link model predicts the held-out poses better than the poses as reported by "
            f"{-total / max(se, 1e-300):.1f} standard errors of the difference (a model with more "
            "freedom must beat a simpler one by more than one)"
        )
        return replace(choice, chosen="links", reason=reason)
    reason = (
        "the link model does not predict the held-out poses better than the poses as reported "
        f"by more than one standard error of the difference ({-total:.3g} against {se:.3g})"
    )
    return replace(choice, reason=reason)


# --------------------------------------------------------------------------------------------
# the link errors' share of an interval: how X and Y move with link errors a fit holds fixed

__all__ += [
    "gauge_projector",
    "link_covariance",
    "link_jacobians",
    "pose_sensitivity",
    "prior_covariance",
]


def _error_state(chain: Chain, X: Array, Y: Array, errors: Array | None) -> State:
    E = np.broadcast_to(np.eye(4), (chain.dof - 1, 4, 4)) if errors is None else errors
    return State((X, Y, *np.array(E, dtype=np.float64)))


def link_jacobians(
    chain: Chain,
    joints: Array,
    T_cam_target: Array,
    setup: str,
    X: Array,
    Y: Array,
    levels: tuple[float, float],
    errors: Array | None = None,
) -> tuple[Array, Array]:
    """The whitened camera rows of :class:`LinkProblem` (6 n of them) differentiated in
    ``(X, Y)`` (6 n, 12) and in the inner link errors ``E`` (6 n, 6 (dof - 1)), at ``errors``
    (None: the nominal links): :meth:`LinkProblem.linearize`'s columns, the prior rows left
    out."""
    problem = LinkProblem(chain, joints, T_cam_target, setup, levels, PRIOR_START)
    state = _error_state(chain, X, Y, errors)
    J = problem.linearize(state, problem.evaluate(state)).Jg[: len(joints)]
    J = J.reshape(6 * len(joints), -1)
    return J[:, :12], J[:, 12:]


def pose_sensitivity(
    chain: Chain,
    joints: Array,
    T_cam_target: Array,
    setup: str,
    X: Array,
    Y: Array,
    levels: tuple[float, float],
    errors: Array | None = None,
) -> Array:
    r"""How the pose fit's ``(X, Y)`` (the links held at ``errors``, None: nominal) moves with the
    link errors: ``dx / dE = -(J_x^T J_x)^{-1} J_x^T J_E`` (12, 6 (dof - 1)), from the fit's
    normal equations ``J_x^T r(x(E), E) = 0`` (whitened rows, :func:`link_jacobians`). Link
    errors of covariance ``Sigma_E`` left out of the fit add ``G Sigma_E G^T`` to its
    covariance of ``(X, Y)``."""
    Jx, JE = link_jacobians(chain, joints, T_cam_target, setup, X, Y, levels, errors)
    return -covariance_of(Jx.T @ Jx) @ (Jx.T @ JE)


def gauge_projector(chain: Chain) -> Array:
    """(6 (dof - 1), 6 (dof - 1)) the orthogonal projector off the link errors' directions that X
    and Y absorb exactly (:meth:`LinkProblem.gauge`): they move X and Y but not the data, so
    the truth that no data separate from X and Y (the effective X) moves with them."""
    empty = np.zeros((0, chain.dof)), np.zeros((0, 4, 4))
    V = LinkProblem(chain, *empty, "eye-in-hand", (1.0, 1.0), PRIOR_START).gauge()[:, 12:].T
    Q = np.linalg.qr(V)[0]
    return np.asarray(np.eye(len(V)) - Q @ Q.T, dtype=np.float64)


def prior_covariance(chain: Chain, prior: Prior) -> Array:
    r"""The covariance ``Sigma_E`` (6 (dof - 1), 6 (dof - 1)) of the inner link errors under the
    prior of :class:`LinkProblem` (its sizes: joint offset, tilt, translation), at the nominal
    links: per link ``B^T diag(s_off^2, s_tilt^2, s_tilt^2) B`` for the rotation (``B`` the basis
    whose first row is the next joint's axis) and ``s_trans^2 I`` for the translation, off the
    gauge (:func:`gauge_projector`)."""
    k = chain.dof - 1
    sigma = np.zeros((6 * k, 6 * k))
    rot = np.diag(np.array([prior[0], prior[1], prior[1]]) ** 2)
    for j, axis in enumerate(chain.axes[1:]):  # a loop over the links, not over poses
        B = _basis(axis)
        sigma[6 * j : 6 * j + 3, 6 * j : 6 * j + 3] = B.T @ rot @ B
        sigma[6 * j + 3 : 6 * j + 6, 6 * j + 3 : 6 * j + 6] = prior[2] ** 2 * np.eye(3)
    P = gauge_projector(chain)
    return np.asarray(P @ sigma @ P, dtype=np.float64)


def link_covariance(
    chain: Chain, joints: Array, T_cam_target: Array, setup: str, fit: LinkFit
) -> Array:
    """The covariance (6 (dof - 1), 6 (dof - 1)) of the link errors of a :func:`fit_links` fit
    with a prior (X and Y marginalised, the gauge held): its reduced normal equations at its
    optimum, rebuilt from its state, levels and prior."""
    if fit.prior is None or fit.errors is None:
        raise ValueError("a fit with the links held nominal has no link errors' covariance")
    problem = LinkProblem(chain, joints, T_cam_target, setup, fit.levels, fit.prior)
    state = _error_state(chain, fit.X, fit.Y, fit.errors)
    ev = problem.evaluate(state)
    lin = problem.linearize(state, ev)
    S = normal_equations(lin, ev, np.ones(len(ev.rows)), 0.0).S
    return np.asarray(covariance_of(S, problem.gauge())[12:, 12:], dtype=np.float64)
