"""The least-squares engine against the well-kept libraries, on the same problems, in one process.

Problems (synthetic, eye-in-hand, ``handeye.sim.simulate`` with its default noise):

- pose likelihood at 20, 100 and 1000 poses: ``fit_maximum_likelihood`` (X, Y and the true
  gripper poses: 12 + 6 n parameters), started 0.6 deg / 1 cm off;
- corners at the size of the kuka_2 set, 28 views x 408 corners (a 24 x 17 board), 0.3 px noise:
  ``refine_reprojection`` with the robot fixed (12 parameters) and with the robot a measurement of
  given noise levels (12 + 6 n parameters; the levels given so that every solver minimises the
  same function).

Solvers on each problem, from the same start:

- ours: the public function (the engine, :mod:`handeye.estimation.engine`);
- scipy: ``scipy.optimize.least_squares(method="trf", x_scale="jac")`` with the analytic Jacobian
  as a ``scipy.sparse`` matrix (so ``tr_solver="lsmr"``), the parameters the retractions' tangent
  coordinates at the start, the Jacobian re-linearised at each call (the engine's Jacobian times
  the exact derivative of the retraction, ``J_l(a)`` for a left, ``J_r(e)`` for a right one);
- ceres: ``pyceres`` when installed (an optional extra, never required), one residual block per
  pose or view in Python (the same residual and Jacobian code), ``SPARSE_SCHUR`` when there are
  local blocks, ``DENSE_QR`` otherwise.

The table gives the median wall time of a few runs, the ratio to ours, the final cost (half the sum
of squared whitened residuals) and the largest difference of X and Y from ours (rotation in rad,
translation in m).

Run: ``PYTHONPATH=src python benchmarks/engine.py`` (``--quick`` for a smoke run).
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
import scipy.optimize
import scipy.sparse

from handeye.estimation import engine as E
from handeye.estimation.likelihood import PoseProblem, fit_maximum_likelihood
from handeye.estimation.reprojection import CornerProblem, Corners, refine_reprojection
from handeye.geometry import rotation_distance, skew, translation_distance
from handeye.geometry.camera import intrinsic_vector, project
from handeye.sim import simulate

K = np.array([[1200.0, 0, 640], [0, 1200.0, 512], [0, 0, 1]])
DIST = np.array([0.05, -0.1, 0.001, 0.0005, 0.02])
ROBOT_NOISE = (np.radians(0.02), 2e-4)
PIXEL_SIGMA = 0.3


def left_jacobian(phi: np.ndarray) -> np.ndarray:
    """``J_l(phi)`` (..., 3, 3): ``exp(phi + d) = exp(J_l(phi) d) exp(phi)`` to first order."""
    theta = np.linalg.norm(phi, axis=-1)[..., None, None]
    small = theta < 1e-6
    t = np.where(small, 1.0, theta)
    a = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(t)) / t**2)
    b = np.where(small, 1.0 / 6.0 - theta**2 / 120.0, (t - np.sin(t)) / t**3)
    P = skew(phi)
    return np.eye(3) + a * P + b * (P @ P)


class Flat:
    """An engine problem as a function of one flat vector: the tangent coordinates at the start,
    globals then (when ``local``) 6 per pose."""

    def __init__(self, problem: Any, start: E.State, local: bool) -> None:
        self.problem, self.start, self.local = problem, start, local
        self.g = sum(b.size for b in problem.blocks)
        self.n = len(start.local) if local else 0
        edges = np.cumsum([0] + [b.size for b in problem.blocks])
        self.se3 = [
            int(o) for o, b in zip(edges, problem.blocks, strict=False) if isinstance(b, E.SE3Block)
        ]

    def state(self, x: np.ndarray) -> E.State:
        dl = x[self.g :].reshape(-1, 6) if self.local else None
        return E.retract(self.problem.blocks, self.start, x[: self.g], dl)

    def fun(self, x: np.ndarray) -> np.ndarray:
        ev = self.problem.evaluate(self.state(x))
        prior = ev.prior.ravel() if ev.prior is not None else np.zeros(0)
        return np.concatenate([ev.rows.ravel(), prior])

    def linearize(self, x: np.ndarray) -> E.Linearization:
        """The Jacobians with respect to ``x`` (the chain rule through the retractions)."""
        st = self.state(x)
        lin = self.problem.linearize(st, self.problem.evaluate(st))
        Jg = lin.Jg.copy()
        for o in self.se3:
            Jg[:, :, o : o + 3] = Jg[:, :, o : o + 3] @ left_jacobian(x[o : o + 3])
        if lin.Jl is None:
            return E.Linearization(Jg)
        Jr = np.swapaxes(left_jacobian(x[self.g :].reshape(-1, 6)[:, 0:3]), 1, 2)  # J_r = J_l^T
        index = lin.index if lin.index is not None else np.arange(self.n)
        Jl, Jp = lin.Jl.copy(), None
        Jl[:, :, 0:3] = Jl[:, :, 0:3] @ Jr[index]
        if lin.Jp is not None:
            Jp = lin.Jp.copy()
            Jp[:, :, 0:3] = Jp[:, :, 0:3] @ Jr
        return E.Linearization(Jg, Jl, lin.index, lin.n_local, Jp)

    def single_pose_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For one pose: the global and the local columns of the Jacobian, (rows, g), (rows, 6)."""
        lin = self.linearize(x)
        m, k, g = lin.Jg.shape
        if lin.Jl is None:
            return lin.Jg.reshape(m * k, g), np.zeros((m * k, 0))
        Jp = lin.Jp.reshape(-1, 6) if lin.Jp is not None else np.zeros((0, 6))
        Jg = np.concatenate([lin.Jg.reshape(m * k, g), np.zeros((len(Jp), g))])
        return Jg, np.concatenate([lin.Jl.reshape(m * k, 6), Jp])

    def sparse_jacobian(self, x: np.ndarray) -> scipy.sparse.csr_matrix:
        """The Jacobian as a sparse matrix: rows (corner or pose rows, then priors), columns
        (globals, then 6 per pose)."""
        lin = self.linearize(x)
        m, k, g = lin.Jg.shape
        rows = np.arange(m * k)[:, None]
        parts = [
            (lin.Jg.reshape(m * k, g), np.repeat(rows, g, 1), np.tile(np.arange(g), (m * k, 1)))
        ]
        if lin.Jl is not None:
            index = lin.index if lin.index is not None else np.arange(self.n)
            cols = self.g + 6 * np.repeat(index, k)[:, None] + np.arange(6)
            parts.append((lin.Jl.reshape(m * k, 6), np.repeat(rows, 6, 1), cols))
        n_prior = 0
        if lin.Jp is not None:
            n, q, _ = lin.Jp.shape
            n_prior = n * q
            prior_rows = m * k + np.arange(n_prior)[:, None]
            cols = self.g + 6 * np.repeat(np.arange(n), q)[:, None] + np.arange(6)
            parts.append((lin.Jp.reshape(n_prior, 6), np.repeat(prior_rows, 6, 1), cols))
        data, r, c = (np.concatenate([p[j].ravel() for p in parts]) for j in range(3))
        return scipy.sparse.csr_matrix((data, (r, c)), shape=(m * k + n_prior, self.g + 6 * self.n))


@dataclass
class Case:
    """A problem: its name, our solver (returning X, Y and the state), and its engine problem."""

    name: str
    ours: Callable[[], E.State]
    flat: Flat
    views: list[Flat]  # one problem per pose or view (for ceres)


def perturbed_start(d: Any, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    blocks = (E.SE3Block(), E.SE3Block())
    step = np.concatenate([rng.normal(0, 0.006, 3), rng.normal(0, 0.01, 3)] * 2)
    X0, Y0 = E.retract(blocks, E.State((d.X, d.Y)), step, None).globals
    return X0, Y0


def pose_case(n: int) -> Case:
    d = simulate(n, rng=n)
    X0, Y0 = perturbed_start(d, np.random.default_rng(n))
    noise, G, C = d.noise.model(), d.T_base_gripper, d.T_cam_target

    def ours() -> E.State:
        fit = fit_maximum_likelihood(G, C, X0, Y0, setup="eye-in-hand", noise=noise)
        return E.State((fit.X, fit.Y), fit.G)

    def flat(sl: slice) -> Flat:
        problem = PoseProblem(G[sl], C[sl], "eye-in-hand", noise, E.RobustLoss())
        return Flat(problem, E.State((X0, Y0), G[sl].copy()), True)

    views = [flat(slice(i, i + 1)) for i in range(n)]
    return Case(f"pose likelihood, {n} poses", ours, flat(slice(None)), views)


def board(cols: int, rows: int, square: float) -> np.ndarray:
    return np.array(
        [
            [(c - cols / 2) * square, (r - rows / 2) * square, 0.0]
            for r in range(rows)
            for c in range(cols)
        ]
    )


def corner_case(n: int, cols: int, rows: int, robot: str) -> Case:
    d = simulate(n, rng=1)
    rng = np.random.default_rng(1)
    B = board(cols, rows, 0.012)
    uv = [project(B @ P[:3, :3].T + P[:3, 3], K, DIST) for P in d.true_T_cam_target]
    corners = Corners.from_views([B] * n, [u + rng.normal(0, PIXEL_SIGMA, u.shape) for u in uv])
    X0, Y0 = perturbed_start(d, rng)
    G, adjust = d.T_base_gripper, robot != "fixed"
    noise = ROBOT_NOISE if adjust else "fixed"

    def ours() -> E.State:
        fit = refine_reprojection(
            G,
            corners,
            K,
            DIST,
            X0,
            Y0,
            setup="eye-in-hand",
            pixel_sigma=PIXEL_SIGMA,
            robot_noise=noise,
        )
        return E.State((fit.X, fit.Y), fit.G)

    def flat(views: list[int]) -> Flat:
        mask = np.isin(corners.image, views)
        remap = np.searchsorted(views, corners.image[mask])
        sub = Corners(remap, corners.object_points[mask], corners.image_points[mask])
        sigma = np.array([PIXEL_SIGMA, *ROBOT_NOISE])
        problem = CornerProblem(
            G[views],
            sub,
            "eye-in-hand",
            intrinsic_vector(K, DIST),
            False,
            adjust,
            E.RobustLoss(),
            sigma,
            (False, False),
        )
        return Flat(problem, E.State((X0, Y0), G[views].copy()), adjust)

    name = f"corners, {n} views x {cols * rows}, robot {robot}"
    return Case(name, ours, flat(list(range(n))), [flat([i]) for i in range(n)])


def run_scipy(case: Case) -> E.State:
    """scipy's trf with the sparse analytic Jacobian; its inner solver (lsmr) at tight tolerances
    (at the default ones it stops on the evaluation limit on the robot-estimated corners)."""
    f = case.flat
    out = scipy.optimize.least_squares(
        f.fun,
        np.zeros(f.g + 6 * f.n),
        jac=f.sparse_jacobian,
        method="trf",
        x_scale="jac",
        ftol=1e-12,
        xtol=1e-12,
        gtol=1e-12,
        tr_options={"atol": 1e-14, "btol": 1e-14},
    )
    return f.state(out.x)


def run_ceres(case: Case) -> E.State:
    import pyceres  # optional: only when installed

    f = case.flat

    class ViewCost(pyceres.CostFunction):  # type: ignore[misc]
        def __init__(self, view: Flat) -> None:
            pyceres.CostFunction.__init__(self)
            self.view = view
            self.set_num_residuals(len(view.fun(np.zeros(view.g + 6 * view.n))))
            self.set_parameter_block_sizes([view.g] + ([6] if view.local else []))

        def Evaluate(self, parameters: Any, residuals: Any, jacobians: Any) -> bool:
            x = np.concatenate([np.asarray(p) for p in parameters])
            residuals[:] = self.view.fun(x)
            if jacobians is not None:
                parts = self.view.single_pose_jacobian(x)
                for j, part in enumerate(parts[: len(parameters)]):
                    if jacobians[j] is not None:
                        jacobians[j][:] = part.ravel()
            return True

    xg = np.zeros(f.g)
    xl = [np.zeros(6) for _ in range(f.n)]
    problem = pyceres.Problem()
    costs = [ViewCost(v) for v in case.views]
    for i, cost in enumerate(costs):
        problem.add_residual_block(cost, None, [xg] + ([xl[i]] if f.local else []))
    options = pyceres.SolverOptions()
    options.linear_solver_type = (
        pyceres.LinearSolverType.SPARSE_SCHUR if f.local else pyceres.LinearSolverType.DENSE_QR
    )
    options.function_tolerance = options.gradient_tolerance = options.parameter_tolerance = 1e-12
    options.max_num_iterations = 100
    options.num_threads = 1
    summary = pyceres.SolverSummary()
    pyceres.solve(options, problem, summary)
    return f.state(np.concatenate([xg, *xl]) if f.local else xg)


def median_time(fn: Callable[[], E.State], runs: int) -> tuple[E.State, float]:
    times, out = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    assert out is not None
    return out, statistics.median(times)


def cost_at(case: Case, state: E.State) -> float:
    return E.total_cost(E.RobustLoss(), case.flat.problem.evaluate(state))


def difference(a: E.State, b: E.State) -> tuple[float, float]:
    rot = max(
        float(rotation_distance(p, q)) for p, q in zip(a.globals[:2], b.globals[:2], strict=True)
    )
    trans = max(
        float(translation_distance(p, q)) for p, q in zip(a.globals[:2], b.globals[:2], strict=True)
    )
    return rot, trans


def table(cases: list[Case], solvers: dict[str, Callable[[Case], E.State]], runs: int) -> None:
    print("| problem | solver | time (s) | / ours | final cost | max diff rot, trans (rad, m) |")
    print("|---|---|---|---|---|---|")
    for case in cases:
        ours, t_ours = median_time(case.ours, runs)
        print(f"| {case.name} | ours | {t_ours:.3f} | 1 | {cost_at(case, ours):.10g} | |")
        for label, solve in solvers.items():
            state, t = median_time(partial(solve, case), runs)
            rot, trans = difference(state, ours)
            cost = cost_at(case, state)
            print(f"| {case.name} | {label} | {t:.3f} | {t / t_ours:.1f} | {cost:.10g} | ", end="")
            print(f"{rot:.1e}, {trans:.1e} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="small problems, one run (smoke)")
    args = parser.parse_args()
    if args.quick:
        cases = [pose_case(20), corner_case(4, 6, 5, "fixed"), corner_case(4, 6, 5, "estimated")]
    else:
        cases = [pose_case(n) for n in (20, 100, 1000)]
        cases += [corner_case(28, 24, 17, robot) for robot in ("fixed", "estimated")]
    solvers: dict[str, Callable[[Case], E.State]] = {"scipy trf": run_scipy}
    if importlib.util.find_spec("pyceres") is not None:
        solvers["ceres (pyceres)"] = run_ceres
    else:
        print("pyceres is not installed: ceres is not measured")
    table(cases, solvers, 1 if args.quick else 3)


if __name__ == "__main__":
    main()
