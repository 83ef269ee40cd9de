r"""One block-sparse nonlinear least-squares engine: Levenberg-Marquardt with a Schur complement.

Model. A problem has global parameter blocks (shared by every measurement) and, optionally, one
local block per pose (an SE(3) pose each, eliminated by the Schur complement). It supplies
whitened residual rows ``r_j`` (m, k) with their Jacobians ``J_g,j`` (m, k, g) with respect to the
global parameters and ``J_l,j`` (m, k, 6) with respect to the local block ``i(j)`` of the row
(many rows may map to one pose: the sums over rows are segment sums), and priors on the local
blocks ``p_i`` (n, q) with Jacobians (n, q, 6) (the robot measurement residuals). The cost is

.. math::
    C = \tfrac12 \sum_j \rho(|r_j|^2) + \tfrac12 \sum_i |p_i|^2,

with a robust loss ``rho`` on each row (:class:`RobustLoss`: none, Huber, Cauchy), minimised by
iteratively reweighted least squares: the weights ``w_j = rho'(|r_j|^2)`` are held during a step.

Parameter blocks and their retractions (the tangent space of the reported covariances):
:class:`SE3Block` ``T <- (exp([a]) R, t + b)`` (rotation perturbed in the parent frame),
:class:`ScalarBlock` ``s <- s + d``, :class:`VectorBlock` ``v <- v + d``; the local poses
``G_i <- (R_G exp([e_i]), t_G + f_i)`` (rotation perturbed in the pose's own frame).

Step. With ``H_gg = sum_j w_j J_g^T J_g``, ``H_gl,i``, ``H_ll,i`` (6 x 6, priors included) and the
gradients ``b_g``, ``b_l,i``, Levenberg-Marquardt damps each diagonal, ``H <- H + lambda (diag H
+ 1e-12)``, and reduces to the globals, ``S = H_gg - sum_i H_gl,i H_ll,i^-1 H_lg,i`` and ``S d_g =
-(b_g - sum_i H_gl,i H_ll,i^-1 b_l,i)``, then back-substitutes ``d_l,i = -H_ll,i^-1 (b_l,i + H_lg,i
d_g)``: O(n) batched 6 x 6 solves. ``S`` is solved in Jacobi-scaled variables by a pseudo-inverse
(:func:`solve_reduced`) in the complement of the ``fixed`` (gauge) directions and of the
directions without information. Damping starts at 1e-6, is divided by 10 after a step that does not
raise the cost (down to 1e-12) and multiplied by 10 after one that does; the loop stops when the
relative decrease of the cost is at most ``tolerance`` or the scaled step is below
``step_tolerance``, or when the damping passes 1e8 (no further decrease).

Covariance. At the optimum the undamped ``S^-1`` (:func:`covariance_of`) is the covariance of the
global parameters with the local ones marginalised (the Cramer-Rao bound evaluated at the estimate).

Leave one out (:func:`leave_one_out`). Each group of rows ``v`` (a pose, an image) adds
``S_v = H_gg,v - sum_{i in v} H_gl,i H_ll,i^-1 H_lg,i`` to ``S`` and ``b_v`` to the reduced
gradient; the fit without it is, to one Gauss-Newton step from the optimum,
``d_v = -(S - S_v)^-1 (rhs - b_v)`` (the one-step jackknife), and
``(k - 1) / k sum_v (d_v - mean d)(d_v - mean d)^T`` (:func:`jackknife_covariance`) is the
jackknife covariance of the global parameters, which holds whether or not the noise model is right.

Noise levels estimated in the loop (variance components): before each step the problem may
re-estimate the levels that whiten its residuals (:meth:`Problem.update_noise`, using
:func:`hat_diagonal`); the engine then re-evaluates, and declares convergence only once the levels
have settled.

How to add a parameter block. A parameter is a block in the problem's ``blocks`` and columns in its
``J_g``; the loop does not change. Example (``tests/test_engine.py``): points ``q_j`` seen in
frame b and ``p_j`` in frame a with an unknown scale, ``p_j = s R q_j + t``. The blocks are
``(SE3Block(), ScalarBlock())``, the state ``State((T_a_b, s))``, the residual
``r_j = p_j - s R q_j - t`` (m, 3) and its Jacobian (m, 3, 7) with columns ``s [R q_j]x`` (the
left rotation), ``-I`` (translation) and ``-R q_j`` (the scale)::

    class Similarity:
        blocks = (SE3Block(), ScalarBlock())
        loss = RobustLoss()

        def evaluate(self, state):
            T, s = state.globals
            return Evaluation(p - s * q @ T[:3, :3].T - T[:3, 3])

        def linearize(self, state, evaluation):
            T, s = state.globals
            Rq = q @ T[:3, :3].T
            eye = np.broadcast_to(np.eye(3), (len(q), 3, 3))
            return Linearization(np.concatenate([s * skew(Rq), -eye, -Rq[:, :, None]], axis=2))

        def update_noise(self, evaluation, linearization, weights):
            return 0.0

    solution = least_squares(Similarity(), State((T0, 1.0)))

To add a block to an existing problem (a time offset, a scale of the camera's translations in the
pose likelihood): append it to the problem's ``blocks`` and its value to the state's ``globals``,
use the value in ``evaluate``, and append its columns to ``J_g`` in ``linearize``; its steps,
damping, stopping rule (its ``step_scale``) and its rows and columns in :func:`covariance_of` come
from the engine.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from handeye.estimation.model import LOSSES, Loss, check_loss
from handeye.geometry import matrix_from_rotvec, transform_from

__all__ = [
    "LOSSES",
    "NULL_RTOL",
    "Block",
    "Convergence",
    "Evaluation",
    "Linearization",
    "Problem",
    "Reduced",
    "RobustLoss",
    "SE3Block",
    "ScalarBlock",
    "Solution",
    "State",
    "VectorBlock",
    "covariance_of",
    "hat_diagonal",
    "jackknife_covariance",
    "least_squares",
    "leave_one_out",
    "normal_equations",
    "retract",
    "solve_reduced",
    "total_cost",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Relative eigenvalue (of the scaled Schur complement) below which a direction is unobservable.
NULL_RTOL = 1e-10
#: Levenberg-Marquardt damping: start, floor, and the ceiling past which the loop stops.
DAMPING_START, DAMPING_FLOOR, DAMPING_CEILING = 1e-6, 1e-12, 1e8
#: Noise levels re-estimated in the loop are adopted when a log level moves by more than
#: NOISE_ADOPT, and convergence waits until they move by less than NOISE_SETTLED.
NOISE_ADOPT, NOISE_SETTLED = 1e-4, 1e-3


@dataclass(frozen=True)
class RobustLoss:
    """A robust loss on a row's squared whitened norm ``s2``: ``kind`` none, huber or cauchy, with
    the threshold ``k^2 = dof * scale^2`` (``scale`` in standard deviations per component).

    Huber: ``rho = s2`` below ``k^2``, ``2 k sqrt(s2) - k^2`` above; Cauchy:
    ``rho = k^2 log(1 + s2/k^2)``.
    """

    kind: Loss = "none"
    scale: float = 3.0
    dof: float = 12.0

    def __post_init__(self) -> None:
        check_loss(self.kind)

    def weights(self, s2: Array) -> Array:
        """IRLS weights ``rho'(s2)`` (m,)."""
        if self.kind == "none":
            return np.ones_like(s2)
        k2 = self.scale**2 * self.dof
        if self.kind == "huber":
            return np.where(s2 <= k2, 1.0, np.sqrt(k2 / np.maximum(s2, 1e-300)))
        return 1.0 / (1.0 + s2 / k2)

    def cost(self, s2: Array) -> float:
        """``sum rho(s2) / 2``."""
        if self.kind == "none":
            return 0.5 * float(np.sum(s2))
        k2 = self.scale**2 * self.dof
        if self.kind == "huber":
            return 0.5 * float(np.sum(np.where(s2 <= k2, s2, 2.0 * np.sqrt(k2 * s2) - k2)))
        return 0.5 * float(np.sum(k2 * np.log1p(s2 / k2)))


_SE3_SCALE = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])


@dataclass(frozen=True)
class SE3Block:
    """A (4, 4) pose, ``T <- (exp([a]) R, t + b)`` with ``delta = (a, b)``; step scale 1 rad and
    0.1 m (the natural sizes of the "small step" stopping rule)."""

    size: int = 6
    step_scale: Array = field(default_factory=lambda: _SE3_SCALE.copy())

    def retract(self, T: Any, delta: Array) -> Array:
        return transform_from(matrix_from_rotvec(delta[0:3]) @ T[:3, :3], T[:3, 3] + delta[3:6])


@dataclass(frozen=True)
class ScalarBlock:
    """A float, ``s <- s + d``; ``scale`` is its natural size for the stopping rule."""

    scale: float = 1.0
    size: int = 1

    @property
    def step_scale(self) -> Array:
        return np.array([self.scale])

    def retract(self, s: Any, delta: Array) -> float:
        return float(s + delta[0])


@dataclass(frozen=True)
class VectorBlock:
    """A vector (k,), ``v <- v + d``; ``step_scale`` (k,) its natural sizes."""

    step_scale: Array

    @property
    def size(self) -> int:
        return len(self.step_scale)

    def retract(self, v: Any, delta: Array) -> Array:
        return np.asarray(v, dtype=np.float64) + delta


class Block(Protocol):
    """A global parameter block: its dimension, step scale and retraction."""

    @property
    def size(self) -> int: ...

    @property
    def step_scale(self) -> Array: ...

    def retract(self, value: Any, delta: Array) -> Any: ...


@dataclass(frozen=True)
class State:
    """The values of the global blocks, in block order, and the local poses (n, 4, 4) (empty
    without local blocks)."""

    globals: tuple[Any, ...]
    local: Array = field(default_factory=lambda: np.zeros((0, 4, 4)))


@dataclass(frozen=True)
class Evaluation:
    """Whitened residual rows (m, k) under the robust loss, priors on the local blocks (n, q) or
    None, and whatever the problem keeps for its Jacobians (``extra``)."""

    rows: Array
    prior: Array | None = None
    extra: Any = None


@dataclass(frozen=True)
class Linearization:
    """Jacobians of the rows, global (m, k, g) and local (m, k, 6) or None, the local block of each
    row (m,) (None: row i belongs to pose i) and the number of local blocks ``n_local``, and of the
    priors (n, q, 6) or None."""

    Jg: Array
    Jl: Array | None = None
    index: IntArray | None = None
    n_local: int = 0
    Jp: Array | None = None


class Problem(Protocol):
    """What a problem gives the engine (see the module docstring for an example)."""

    @property
    def blocks(self) -> tuple[Block, ...]: ...

    @property
    def loss(self) -> RobustLoss: ...

    def evaluate(self, state: State) -> Evaluation: ...

    def linearize(self, state: State, evaluation: Evaluation) -> Linearization: ...

    def update_noise(
        self, evaluation: Evaluation, linearization: Linearization, weights: Array
    ) -> float:
        """Re-estimate the noise levels that whiten the residuals, adopt them when a log level
        moves by more than ``NOISE_ADOPT``, and return the largest move (0 without estimation)."""
        ...


@dataclass(frozen=True)
class Reduced:
    """Reduced normal equations ``S d_g = -rhs`` and the blocks for back-substitution:
    ``Hll_inv`` (n, 6, 6), ``Hgl`` (n, g, 6), ``bl`` (n, 6) (empty without local blocks)."""

    S: Array
    rhs: Array
    Hll_inv: Array
    Hgl: Array
    bl: Array

    def back_substitute(self, dg: Array) -> Array:
        """The local steps ``d_l,i = -H_ll,i^-1 (b_l,i + H_lg,i d_g)`` (n, 6)."""
        coupled = self.bl + np.einsum("nji,j->ni", self.Hgl, dg)
        return -np.einsum("nij,nj->ni", self.Hll_inv, coupled)


@dataclass(frozen=True)
class Convergence:
    """The convergence report: iterations taken, whether a stopping rule was met, which, and the
    final cost."""

    iterations: int
    converged: bool
    message: str
    cost: float


@dataclass(frozen=True)
class Solution:
    """The optimum: state, residuals, robust weights (m,), the undamped reduced normal equations
    there, and the convergence report."""

    state: State
    evaluation: Evaluation
    weights: Array
    reduced: Reduced
    report: Convergence


def _segment_sum(values: Array, index: IntArray | None, n: int) -> Array:
    """Sums of ``values`` (m, ...) over the rows of each local block (n, ...): contiguous runs
    of the sorted rows added by ``np.add.reduceat``."""
    if index is None:
        return values
    order = None if np.all(index[1:] >= index[:-1]) else np.argsort(index, kind="stable")
    idx = index if order is None else index[order]
    vals = values if order is None else values[order]
    present, starts = np.unique(idx, return_index=True)
    out = np.zeros((n, *values.shape[1:]))
    out[present] = np.add.reduceat(vals, starts, axis=0)
    return out


def _damp(H: Array, damping: float) -> Array:
    """``H + lambda (diag H + 1e-12)`` on the last two axes (a matrix or a stack of them)."""
    diag = np.einsum("...ii->...i", H)
    return H + damping * ((diag + 1e-12)[..., :, None] * np.eye(H.shape[-1]))


def normal_equations(lin: Linearization, ev: Evaluation, weights: Array, damping: float) -> Reduced:
    """The damped normal equations with the local blocks eliminated (module docstring)."""
    g = lin.Jg.shape[2]
    wJg = lin.Jg * weights[:, None, None]
    Hgg = wJg.reshape(-1, g).T @ lin.Jg.reshape(-1, g)
    bg = wJg.reshape(-1, g).T @ ev.rows.reshape(-1)
    if lin.Jl is None:
        S = _damp(Hgg, damping) if damping > 0 else Hgg
        return Reduced(S, bg, np.zeros((0, 6, 6)), np.zeros((0, g, 6)), np.zeros((0, 6)))
    n = len(lin.Jl) if lin.index is None else lin.n_local
    wJl = lin.Jl * weights[:, None, None]
    Hgl = _segment_sum(np.swapaxes(wJg, 1, 2) @ lin.Jl, lin.index, n)
    Hll = _segment_sum(np.swapaxes(wJl, 1, 2) @ lin.Jl, lin.index, n)
    bl = _segment_sum(np.einsum("mki,mk->mi", wJl, ev.rows), lin.index, n)
    if lin.Jp is not None and ev.prior is not None:
        Hll = Hll + np.swapaxes(lin.Jp, 1, 2) @ lin.Jp
        bl = bl + np.einsum("nki,nk->ni", lin.Jp, ev.prior)
    if damping > 0:
        Hgg, Hll = _damp(Hgg, damping), _damp(Hll, damping)
    Hll_inv = np.asarray(np.linalg.inv(Hll), dtype=np.float64)
    HglHinv = (Hgl @ Hll_inv).transpose(1, 0, 2).reshape(g, -1)
    S = Hgg - HglHinv @ Hgl.transpose(0, 2, 1).reshape(-1, g)
    return Reduced(S, bg - HglHinv @ bl.reshape(-1), Hll_inv, Hgl, bl)


def _scaled_eigen(S: Array, fixed: Array | None) -> tuple[Array, Array, NDArray[np.bool_], Array]:
    """Eigen-decomposition of ``P (D S D) P`` with the Jacobi scaling ``D = diag(S)^-1/2`` (every
    parameter on the same footing, whatever its unit) and ``P`` the projector onto the complement
    of the ``fixed`` parameter directions; which eigenpairs carry information (relative eigenvalue
    above ``NULL_RTOL``); and the scaling."""
    d = np.diag(S)
    scale = np.where(d > 0, 1.0 / np.sqrt(np.where(d > 0, d, 1.0)), 1.0)
    Ss = S * np.outer(scale, scale)
    if fixed is not None and len(fixed):
        # d . dtheta = 0 with dtheta = scale * dz: the forbidden direction of z is d * scale
        basis = np.linalg.qr((np.asarray(fixed) * scale).T)[0]
        P = np.eye(len(S)) - basis @ basis.T
        Ss = P @ Ss @ P
    evals, evecs = np.linalg.eigh(Ss)
    keep = evals > NULL_RTOL * max(evals[-1], 1e-300)
    return evals, evecs, keep, scale


def solve_reduced(S: Array, rhs: Array, fixed: Array | None = None) -> tuple[Array, Array, Array]:
    """Solve ``S d = -rhs`` in the complement of the fixed directions and of the directions with no
    information (a pseudo-inverse in scaled variables).

    Returns the step, the eigenvalues of the scaled S (ascending) and the null directions (in the
    unscaled parameters, unit rows; the fixed ones included)."""
    evals, evecs, keep, scale = _scaled_eigen(S, fixed)
    inv = np.where(keep, 1.0 / np.where(keep, evals, 1.0), 0.0)
    step = -scale * (evecs @ (inv * (evecs.T @ (scale * rhs))))
    null = (evecs[:, ~keep] * scale[:, None]).T
    null = null / np.linalg.norm(null, axis=1, keepdims=True) if len(null) else null
    return step, evals, null


def covariance_of(S: Array, fixed: Array | None = None) -> Array:
    """``S^-1`` in the informative, free directions (a pseudo-inverse elsewhere)."""
    evals, evecs, keep, scale = _scaled_eigen(S, fixed)
    inv = np.where(keep, 1.0 / np.where(keep, evals, 1.0), 0.0)
    return (evecs * inv) @ evecs.T * np.outer(scale, scale)


def hat_diagonal(lin: Linearization, weights: Array, reduced: Reduced) -> tuple[Array, Array]:
    """Diagonal of the hat matrix (the leverages) on the rows (m, k) and on the priors (n, q):
    ``diag(K J_l^T) + diag(M S^-1 M^T)`` with ``K = J_l H_ll^-1`` and ``M = J_g - K H_gl^T``, the
    Jacobians weighted by ``sqrt(w)``; ``reduced`` must be undamped."""
    S_inv = covariance_of(reduced.S)
    sw = np.sqrt(weights)[:, None, None]
    Jg = lin.Jg * sw
    q = lin.Jp.shape[1] if lin.Jp is not None else 0
    if lin.Jl is None:
        return np.einsum("mij,jk,mik->mi", Jg, S_inv, Jg), np.zeros((len(reduced.bl), q))
    Jl = lin.Jl * sw
    Hll_inv, Hgl = reduced.Hll_inv, reduced.Hgl
    if lin.index is not None:
        Hll_inv, Hgl = Hll_inv[lin.index], Hgl[lin.index]
    Kc = Jl @ Hll_inv
    Mc = Jg - Kc @ np.swapaxes(Hgl, 1, 2)
    hc = np.einsum("mij,mij->mi", Kc, Jl) + np.einsum("mij,jk,mik->mi", Mc, S_inv, Mc)
    if lin.Jp is None:
        return hc, np.zeros((len(reduced.bl), 0))
    Kr = lin.Jp @ reduced.Hll_inv
    Mr = -Kr @ np.swapaxes(reduced.Hgl, 1, 2)
    hr = np.einsum("nij,nij->ni", Kr, lin.Jp) + np.einsum("nij,jk,nik->ni", Mr, S_inv, Mr)
    return hc, hr


def retract(blocks: tuple[Block, ...], state: State, dg: Array, dl: Array | None) -> State:
    """Move the state by the global step ``dg`` (block order) and the local steps ``dl`` (n, 6):
    ``G_i <- (R_G exp([e_i]), t_G + f_i)``."""
    edges = np.cumsum([0] + [b.size for b in blocks])
    values = tuple(
        b.retract(v, dg[lo:hi])
        for b, v, lo, hi in zip(blocks, state.globals, edges[:-1], edges[1:], strict=True)
    )
    local = state.local
    if dl is not None:
        local = transform_from(
            local[:, :3, :3] @ matrix_from_rotvec(dl[:, 0:3]), local[:, :3, 3] + dl[:, 3:6]
        )
    return State(values, local)


def total_cost(loss: RobustLoss, ev: Evaluation) -> float:
    """``sum rho(|r_j|^2) / 2 + sum |p_i|^2 / 2``."""
    prior = 0.5 * float(np.sum(ev.prior * ev.prior)) if ev.prior is not None else 0.0
    return loss.cost(np.sum(ev.rows * ev.rows, axis=1)) + prior


def _row_weights(loss: RobustLoss, ev: Evaluation) -> Array:
    return loss.weights(np.sum(ev.rows * ev.rows, axis=1))


@dataclass
class _Iterate:
    """The loop's current point: state, residuals, weights, cost and damping."""

    state: State
    ev: Evaluation
    weights: Array
    cost: float
    damping: float = DAMPING_START


def _refresh_noise(problem: Problem, it: _Iterate) -> tuple[Linearization, float]:
    """Linearise at the current point, letting the problem re-estimate its noise levels first
    (and re-evaluating when it adopts new ones). Returns the linearisation and the change."""
    lin = problem.linearize(it.state, it.ev)
    change = problem.update_noise(it.ev, lin, it.weights)
    if change > NOISE_ADOPT:
        it.ev = problem.evaluate(it.state)
        it.weights = _row_weights(problem.loss, it.ev)
        it.cost = total_cost(problem.loss, it.ev)
        lin = problem.linearize(it.state, it.ev)
    return lin, change


def _step(
    problem: Problem, it: _Iterate, lin: Linearization, fixed: Array | None
) -> tuple[Array, State]:
    """The damped Gauss-Newton step from the current point: (global step, trial state)."""
    reduced = normal_equations(lin, it.ev, it.weights, it.damping)
    dg, _, _ = solve_reduced(reduced.S, reduced.rhs, fixed)
    dl = reduced.back_substitute(dg) if lin.Jl is not None else None
    return dg, retract(problem.blocks, it.state, dg, dl)


def least_squares(
    problem: Problem,
    start: State,
    *,
    fixed: Array | None = None,
    max_iterations: int = 50,
    tolerance: float = 1e-9,
    step_tolerance: float = 1e-8,
) -> Solution:
    """Minimise the problem's cost from ``start`` by Levenberg-Marquardt (module docstring).

    Parameters
    ----------
    problem:
        The residuals, Jacobians, blocks and robust loss (:class:`Problem`).
    start:
        The starting state.
    fixed:
        (k, g) global parameter directions held at their start (a gauge), excluded from the steps
        and from the covariance.
    max_iterations, tolerance, step_tolerance:
        Stop after so many iterations, when the relative decrease of the cost is at most
        ``tolerance``, or when the largest global step in natural units is below
        ``step_tolerance``.
    """
    step_scale = np.concatenate([b.step_scale for b in problem.blocks])
    ev = problem.evaluate(start)
    it = _Iterate(start, ev, _row_weights(problem.loss, ev), total_cost(problem.loss, ev))
    converged, message, iterations = False, "maximum number of iterations reached", 0
    for iterations in range(1, max_iterations + 1):  # noqa: B007 - reported after the loop
        lin, change = _refresh_noise(problem, it)
        dg, trial = _step(problem, it, lin, fixed)
        ev_trial = problem.evaluate(trial)
        cost_trial = total_cost(problem.loss, ev_trial)
        if cost_trial <= it.cost:
            relative = (it.cost - cost_trial) / max(it.cost, 1e-300)
            it.state, it.ev, it.cost = trial, ev_trial, cost_trial
            it.weights = _row_weights(problem.loss, ev_trial)
            it.damping = max(it.damping / 10.0, DAMPING_FLOOR)
            small = np.max(np.abs(dg / step_scale)) < step_tolerance
            if (relative <= tolerance or small) and change < NOISE_SETTLED:
                converged, message = True, f"converged: relative cost decrease {relative:.1e}"
                break
        else:
            it.damping *= 10.0
            if it.damping > DAMPING_CEILING and change < NOISE_SETTLED:
                converged, message = True, "converged: no further decrease of the cost"
                break
    lin = problem.linearize(it.state, it.ev)
    reduced = normal_equations(lin, it.ev, it.weights, 0.0)
    report = Convergence(iterations, converged, message, it.cost)
    return Solution(it.state, it.ev, it.weights, reduced, report)


def _group_contributions(
    lin: Linearization, solution: Solution, groups: IntArray, k: int
) -> tuple[Array, Array]:
    """Each group's share of the reduced normal equations: ``S_v`` (k, g, g) and ``b_v`` (k, g)."""
    ev, w = solution.evaluation, solution.weights
    wJg = lin.Jg * w[:, None, None]
    S_v = _segment_sum(np.swapaxes(wJg, 1, 2) @ lin.Jg, groups, k)
    b_v = _segment_sum(np.einsum("mki,mk->mi", wJg, ev.rows), groups, k)
    if lin.Jl is None:
        return S_v, b_v
    red = solution.reduced
    rows = np.arange(len(ev.rows)) if lin.index is None else lin.index
    local_group = np.full(len(red.bl), -1, dtype=np.int64)
    local_group[rows] = groups
    if np.any(local_group[rows] != groups):
        raise ValueError("a local block's rows must all belong to one group")
    HglHinv = red.Hgl @ red.Hll_inv  # (n, g, 6)
    present = local_group >= 0
    S_loc = HglHinv @ np.swapaxes(red.Hgl, 1, 2)
    b_loc = np.einsum("ngi,ni->ng", HglHinv, red.bl)
    np.subtract.at(S_v, local_group[present], S_loc[present])
    np.subtract.at(b_v, local_group[present], b_loc[present])
    return S_v, b_v


def leave_one_out(
    problem: Problem,
    solution: Solution,
    *,
    fixed: Array | None = None,
    groups: IntArray | None = None,
) -> Array:
    """One-step leave-one-group-out estimates (module docstring): the steps ``d_v`` (k, g) of the
    global parameters (in their tangent space, block order) when group ``v`` is left out.

    ``groups`` (m,) numbers the group of each residual row 0..k-1 (default: the row's local block,
    or one group per row without local blocks); the rows of one local block must share a group.
    The steps stay in the complement of the ``fixed`` directions and of those without information.
    """
    lin = problem.linearize(solution.state, solution.evaluation)
    m = len(solution.evaluation.rows)
    if groups is None:
        groups = np.arange(m, dtype=np.int64) if lin.index is None else lin.index
    groups = np.asarray(groups, dtype=np.int64)
    k = int(groups.max()) + 1 if len(groups) else 0
    S_v, b_v = _group_contributions(lin, solution, groups, k)
    S, rhs = solution.reduced.S, solution.reduced.rhs
    _, evecs, keep, scale = _scaled_eigen(S, fixed)
    U = evecs[:, keep] * scale[:, None]  # theta = U z spans the free, informative directions
    A = U.T @ S @ U - U.T @ S_v @ U  # (k, p, p): S without group v, in z
    r = (U.T @ rhs)[None, :] - b_v @ U  # (k, p)
    try:
        z = np.linalg.solve(A, -r[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:  # a group whose absence leaves a direction undetermined
        z = np.einsum("kij,kj->ki", np.linalg.pinv(A), -r)
    return np.asarray(z @ U.T, dtype=np.float64)


def jackknife_covariance(steps: Array) -> Array:
    """The jackknife covariance ``(k - 1) / k sum_v (d_v - mean d)(d_v - mean d)^T`` of the
    leave-one-out steps (k, g) of :func:`leave_one_out`."""
    k = len(steps)
    centred = steps - steps.mean(axis=0)
    return np.asarray((k - 1) / k * centred.T @ centred, dtype=np.float64)
