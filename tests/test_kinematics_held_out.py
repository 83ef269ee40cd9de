"""The held-out figures of the robot model's choice (handeye.estimation.kinematics): the
engine's one-step leave-one-pose-out against exact refits without each pose (a brute-force fit
by scipy, a refit from the nominal links, the whole fit with its levels and prior re-estimated),
and the metric that whitens them."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares as scipy_least_squares

import handeye
from handeye.estimation.engine import SE3Block, State, least_squares, retract
from handeye.estimation.kinematics import (
    LinkProblem,
    choose_robot_model,
    fit_links,
    refit_held_out,
)
from test_robot_model import rig


def _setting(setup: str, seed: int, n: int = 8) -> tuple[dict, tuple[float, float], object]:
    d = rig("ur5e", n, setup, seed, reading_deg=0.01)
    plain = handeye.calibrate(d["G"], d["C"], setup=setup)
    m = plain.noise.model
    return d, (m.camera_rotation, m.camera_translation), plain


def _predicted(d: dict, v: int, setup: str, state: State, metric, prior) -> np.ndarray:
    one = slice(v, v + 1)
    return (
        LinkProblem(d["chain"], d["q"][one], d["C"][one], setup, metric, prior)
        .evaluate(state)
        .rows[0]
    )


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
def test_exact_refit_of_the_poses_model_is_a_brute_force_refit(setup: str) -> None:
    """The links held nominal, the levels held: ``refit_held_out`` is, pose by pose, the fit of
    the other poses by scipy (numerical Jacobian, from ``auto``'s X and Y) predicting the pose
    left out; and the engine's one-step figure is that refit's held-out error to 1%."""
    d, levels, plain = _setting(setup, 11)
    fit = fit_links(d["chain"], d["q"], d["C"], setup, plain.X, plain.Y, levels, None, levels)
    exact = refit_held_out(d["chain"], d["q"], d["C"], setup, fit, levels, hyperparameters=False)
    blocks, origin = (SE3Block(), SE3Block()), State((plain.X, plain.Y))
    n = len(d["q"])
    for v in (0, n // 2, n - 1):
        keep = np.arange(n) != v
        problem = LinkProblem(d["chain"], d["q"][keep], d["C"][keep], setup, fit.levels, None)

        def rows(delta: np.ndarray, problem: LinkProblem = problem) -> np.ndarray:
            return problem.evaluate(retract(blocks, origin, delta, None)).rows.ravel()

        best = scipy_least_squares(rows, np.zeros(12), xtol=1e-15, ftol=1e-15, gtol=1e-15)
        state = retract(blocks, origin, best.x, None)
        brute = _predicted(d, v, setup, state, levels, None)
        np.testing.assert_allclose(exact[v], brute, rtol=1e-5, atol=1e-5 * np.abs(brute).max())
    np.testing.assert_allclose(fit.held_out, np.sum(exact**2, axis=1), rtol=1e-2)


def test_exact_refit_of_the_link_model_from_the_nominal_links() -> None:
    """The link model, its levels and prior held: the warm refit of ``refit_held_out`` is the
    engine's fit of the other poses from the nominal links and ``auto``'s X and Y, and the
    one-step figures are its held-out errors to 1%; with the levels and the prior's sizes
    re-estimated, it is :func:`fit_links` from scratch on the other poses (to the prior's
    tolerance)."""
    setup = "eye-in-hand"
    d, levels, plain = _setting(setup, 12)
    chain = d["chain"]
    fit = fit_links(chain, d["q"], d["C"], setup, plain.X, plain.Y, levels, "estimated", levels)
    held = refit_held_out(chain, d["q"], d["C"], setup, fit, levels, hyperparameters=False)
    np.testing.assert_allclose(fit.held_out, np.sum(held**2, axis=1), rtol=1e-2)
    hyper = refit_held_out(chain, d["q"], d["C"], setup, fit, levels)
    n = len(d["q"])
    for v in (1, n - 2):
        keep = np.arange(n) != v
        problem = LinkProblem(
            chain, d["q"][keep], d["C"][keep], setup, fit.levels, fit.prior, estimate_levels=False
        )
        start = State((plain.X, plain.Y, *(np.eye(4) for _ in range(problem.k))))
        sol = least_squares(problem, start, fixed=problem.gauge())
        scratch = _predicted(d, v, setup, sol.state, levels, fit.prior)
        np.testing.assert_allclose(held[v], scratch, rtol=1e-4, atol=1e-4 * np.abs(scratch).max())
        refit = fit_links(
            chain, d["q"][keep], d["C"][keep], setup, plain.X, plain.Y, levels, "estimated", levels
        )
        state = State((refit.X, refit.Y, *refit.errors))
        whole = _predicted(d, v, setup, state, levels, refit.prior)
        assert abs(hyper[v] @ hyper[v] / (whole @ whole) - 1) < 0.05


def test_the_choice_whitens_by_the_poses_fit_levels() -> None:
    """The choice's metric is the poses-as-reported fit's camera levels; its figures in another
    metric are those of fits made with that metric."""
    setup = "eye-to-hand"
    d, levels, plain = _setting(setup, 13)
    chain = d["chain"]
    choice = choose_robot_model(chain, d["q"], d["C"], setup, plain.X, plain.Y, levels)
    assert choice.metric == choice.fits["poses"].levels
    poses = fit_links(chain, d["q"], d["C"], setup, plain.X, plain.Y, levels, None, levels)
    np.testing.assert_allclose(choice.held_out("poses", levels), poses.held_out, rtol=1e-9)
    total, se = choice.difference("links")
    d_links = choice.fits["links"].held_out - choice.fits["poses"].held_out
    assert total == pytest.approx(np.sum(d_links)) and se > 0
    assert (choice.chosen == "links") == (total < -se)
