"""The least-squares engine: a new parameter block is a block, the problems' Jacobians, the robust
loss, gauge directions, and the two estimators unchanged by the move onto the engine."""

import importlib.util
import os
import subprocess
import sys

import numpy as np
import pytest

import handeye
from conftest import REPO
from handeye.estimation import engine as E
from handeye.estimation.likelihood import PoseProblem, fit_maximum_likelihood
from handeye.estimation.model import NoiseModel
from handeye.estimation.reprojection import CornerProblem, Corners, refine_reprojection
from handeye.geometry import (
    matrix_from_rotvec,
    rotvec_from_matrix,
    skew,
    transform_from,
    transform_inverse,
)
from handeye.geometry.camera import intrinsic_vector, project
from handeye.sim import Noise, add_noise, simulate
from test_reprojection import BOARD, DIST, SETUPS, K  # the camera and board of those tests


class Similarity:
    """Points ``q`` (m, 3) in frame b and ``p`` (m, 3) in frame a, ``p = s R q + t``: an SE(3)
    block and a scalar block."""

    blocks = (E.SE3Block(), E.ScalarBlock())
    loss = E.RobustLoss()

    def __init__(self, p, q):
        self.p, self.q = p, q

    def evaluate(self, state):
        T, s = state.globals
        return E.Evaluation(self.p - s * self.q @ T[:3, :3].T - T[:3, 3])

    def linearize(self, state, evaluation):
        T, s = state.globals
        Rq = self.q @ T[:3, :3].T
        eye = np.broadcast_to(np.eye(3), (len(Rq), 3, 3))
        return E.Linearization(np.concatenate([s * skew(Rq), -eye, -Rq[:, :, None]], axis=2))

    def update_noise(self, evaluation, linearization, weights):
        return 0.0


def umeyama(p, q, scale=None):
    """Closed-form least squares ``min sum |p - s R q - t|^2`` (Umeyama 1991); ``scale`` given
    holds s there (the rotation does not depend on it)."""
    mp, mq = p.mean(axis=0), q.mean(axis=0)
    pc, qc = p - mp, q - mq
    U, D, Vt = np.linalg.svd(pc.T @ qc / len(p))
    S = np.diag([1.0, 1.0, np.sign(np.linalg.det(U) * np.linalg.det(Vt))])
    R = U @ S @ Vt
    s = np.trace(np.diag(D) @ S) / np.mean(np.sum(qc * qc, axis=1)) if scale is None else scale
    return R, s, mp - s * R @ mq


def similarity_data(rng):
    q = rng.normal(0.0, 1.0, (40, 3))
    R, t, s = matrix_from_rotvec([0.4, -0.3, 1.1]), np.array([0.2, -1.0, 0.5]), 2.5
    p = s * q @ R.T + t + rng.normal(0.0, 0.05, q.shape)
    return p, q, transform_from(matrix_from_rotvec([0.35, -0.2, 1.0]), t + 0.1)


def test_a_scalar_block_is_a_block_checked_against_the_closed_form():
    p, q, T0 = similarity_data(np.random.default_rng(0))
    sol = E.least_squares(Similarity(p, q), E.State((T0, 1.0)), tolerance=1e-14)
    T, s = sol.state.globals
    R, s_ref, t_ref = umeyama(p, q)
    assert sol.report.converged
    np.testing.assert_allclose(T[:3, :3], R, atol=1e-10)
    np.testing.assert_allclose(T[:3, 3], t_ref, atol=1e-10)
    assert s == pytest.approx(s_ref, rel=1e-10)
    assert sol.report.cost == pytest.approx(0.5 * np.sum((p - s_ref * q @ R.T - t_ref) ** 2))
    assert E.covariance_of(sol.reduced.S).shape == (7, 7)


def test_fixed_directions_are_excluded_from_the_step_and_the_covariance():
    p, q, T0 = similarity_data(np.random.default_rng(1))
    fixed = np.zeros((1, 7))
    fixed[0, 6] = 1.0  # hold the scale
    sol = E.least_squares(Similarity(p, q), E.State((T0, 1.7)), fixed=fixed, tolerance=1e-14)
    T, s = sol.state.globals
    R, _, t_ref = umeyama(p, q, scale=1.7)
    assert s == pytest.approx(1.7, abs=1e-14)
    np.testing.assert_allclose(T[:3, :3], R, atol=1e-10)
    np.testing.assert_allclose(T[:3, 3], t_ref, atol=1e-10)
    cov = E.covariance_of(sol.reduced.S, fixed)
    np.testing.assert_allclose(cov @ fixed[0], 0.0, atol=1e-14)
    free = E.covariance_of(sol.reduced.S)
    assert free[6, 6] > 0 and np.all(np.diag(cov)[:6] > 0)
    _, _, null = E.solve_reduced(sol.reduced.S, sol.reduced.rhs, fixed)
    np.testing.assert_allclose(np.abs(null), fixed, atol=1e-12)


@pytest.mark.parametrize("kind", ["huber", "cauchy"])
def test_robust_weights_are_the_derivative_of_the_loss(kind):
    loss = E.RobustLoss(kind, 2.0, 3.0)
    s2 = np.array([0.1, 5.0, 11.9, 12.1, 40.0, 500.0])
    h = 1e-6
    rho_prime = np.array(
        [(loss.cost(np.array([v + h])) - loss.cost(np.array([v - h]))) / h for v in s2]
    )
    np.testing.assert_allclose(loss.weights(s2), rho_prime, rtol=1e-6)
    assert loss.weights(s2)[0] == pytest.approx(1.0, abs=0.01 if kind == "cauchy" else 0.0)
    assert loss.weights(s2)[-1] < 0.2
    np.testing.assert_array_equal(E.RobustLoss().weights(s2), 1.0)
    with pytest.raises(handeye.InputError, match="unknown robust loss 'tukey'"):
        E.RobustLoss("tukey")


def check_jacobians(problem, state, h=1e-6):
    """Central differences of the rows and priors through the engine's retractions against the
    problem's Jacobians, every global coordinate and every local one (all poses at once: a row
    depends on its own pose only)."""
    ev = problem.evaluate(state)
    lin = problem.linearize(state, ev)
    g = lin.Jg.shape[2]

    def moved(dg, dl):
        plus = problem.evaluate(E.retract(problem.blocks, state, dg, dl))
        minus = problem.evaluate(E.retract(problem.blocks, state, -dg, -dl))
        return plus, minus

    n = len(state.local)
    for k in range(g):
        dg = np.zeros(g)
        dg[k] = h
        plus, minus = moved(dg, np.zeros((n, 6)))
        fd = (plus.rows - minus.rows) / (2 * h)
        np.testing.assert_allclose(fd, lin.Jg[:, :, k], atol=1e-6 * np.abs(lin.Jg).max())
    for k in range(6 if lin.Jl is not None else 0):
        dl = np.zeros((n, 6))
        dl[:, k] = h
        plus, minus = moved(np.zeros(g), dl)
        fd = (plus.rows - minus.rows) / (2 * h)
        np.testing.assert_allclose(fd, lin.Jl[:, :, k], atol=1e-6 * np.abs(lin.Jl).max())
        if lin.Jp is not None:
            fd = (plus.prior - minus.prior) / (2 * h)
            np.testing.assert_allclose(fd, lin.Jp[:, :, k], atol=1e-6 * np.abs(lin.Jp).max())


def moved_state(d, blocks, extra=()):
    """The truth moved off by a fixed global and local step (non-zero residuals everywhere)."""
    n = len(d.T_base_gripper)
    g = sum(b.size for b in blocks)
    start = E.State((d.X, d.Y, *extra), d.T_base_gripper.copy())
    dg = np.full(g, 2e-3)
    dg[12:] *= 100.0  # intrinsics: pixels and distortion
    return E.retract(blocks, start, dg, np.full((n, 6), 1e-3))


@pytest.mark.parametrize("setup", SETUPS)
def test_pose_problem_jacobians_match_finite_differences(setup):
    d = simulate(6, setup=setup, rng=3)
    noise = NoiseModel.from_degrees_mm(0.05, 0.5, 0.1, 1.0)
    problem = PoseProblem(d.T_base_gripper, d.T_cam_target, setup, noise, E.RobustLoss())
    check_jacobians(problem, moved_state(d, problem.blocks))


@pytest.mark.parametrize("setup", SETUPS)
def test_corner_problem_jacobians_match_finite_differences(setup):
    d = simulate(4, setup=setup, rng=5)
    corners = views(d, np.random.default_rng(5), 0.2)
    theta = intrinsic_vector(K, DIST)
    sigma = np.array([0.3, 1e-3, 2e-3])
    problem = CornerProblem(
        d.T_base_gripper, corners, setup, theta, True, True, E.RobustLoss(), sigma, (False, False)
    )
    check_jacobians(problem, moved_state(d, problem.blocks, (theta,)))


def test_leverages_sum_to_the_number_of_parameters():
    d = simulate(5, rng=6)
    corners = views(d, np.random.default_rng(6), 0.2)
    theta = intrinsic_vector(K, DIST)
    sigma = np.array([0.3, 1e-3, 2e-3])
    problem = CornerProblem(
        d.T_base_gripper, corners, "eye-in-hand", theta, True, True, E.RobustLoss(), sigma,
        (False, False),
    )  # fmt: skip
    state = moved_state(d, problem.blocks, (theta,))
    ev = problem.evaluate(state)
    lin = problem.linearize(state, ev)
    w = np.linspace(0.5, 1.0, len(ev.rows))
    hc, hr = E.hat_diagonal(lin, w, E.normal_equations(lin, ev, w, 0.0))
    assert np.sum(hc) + np.sum(hr) == pytest.approx(12 + len(theta) + 6 * 5, rel=1e-8)
    assert np.all((hc > 0) & (hc < 1)) and np.all((hr > 0) & (hr < 1))


def views(d, rng, pixel_sigma):
    """The board's corners seen from the true camera poses, with pixel noise."""
    points = []
    for P in d.true_T_cam_target:
        uv = project(BOARD @ P[:3, :3].T + P[:3, 3], K, DIST)
        points.append(uv + rng.normal(0.0, pixel_sigma, uv.shape))
    return Corners.from_views([BOARD] * len(points), points)


def planar_case():
    """Motion about parallel vertical axes, with X's offset along the axis held (the gauge of
    :func:`handeye.calibrate`)."""
    rng = np.random.default_rng(0)
    d = simulate(12, rng=0)
    base_R = matrix_from_rotvec([0.3, -0.2, 0.0])
    R = matrix_from_rotvec(np.outer(rng.uniform(-1.5, 1.5, 12), [0, 0, 1.0])) @ base_R
    t = np.column_stack([rng.uniform(0.3, 0.7, 12), rng.uniform(-0.3, 0.3, 12), np.full(12, 0.4)])
    G = transform_from(R, t)
    C = transform_inverse(d.X) @ transform_inverse(G) @ d.Y
    G, C = add_noise(G, 1e-4, 1e-4, rng), add_noise(C, 1e-3, 1e-3, rng)
    fixed = np.zeros((1, 12))
    fixed[0, 3:6] = base_R.T @ [0, 0, 1.0]
    noise = NoiseModel(1e-4, 1e-4, 1e-3, 1e-3)
    return fit_maximum_likelihood(G, C, d.X, d.Y, setup="eye-in-hand", noise=noise, fixed=fixed)


def pose_case(setup, loss):
    d = simulate(15, setup=setup, rng=7)
    C = d.T_cam_target.copy()
    C[3, :3, 3] += 0.03
    s = handeye.calibrate(d.T_base_gripper, C, setup=setup, method="daniilidis")
    model = d.noise.model()
    return fit_maximum_likelihood(
        d.T_base_gripper, C, s.X, s.Y, setup=setup, noise=model, loss=loss
    )


def corner_case(setup, robot, intrinsics, pixel_sigma, loss):
    d = simulate(12, setup=setup, rng=2, noise=Noise(0.02, 0.2, 0.0, 0.0))
    rng = np.random.default_rng(2)
    corners = views(d, rng, 0.3)
    C = add_noise(d.T_cam_target, 1e-3, 1e-3, rng)
    s = handeye.calibrate(d.T_base_gripper, C, setup=setup)
    dist = DIST * 0.95 if intrinsics else DIST
    return refine_reprojection(
        d.T_base_gripper, corners, K, dist, s.X, s.Y, setup=setup, robot_noise=robot,
        refine_intrinsics=intrinsics, pixel_sigma=pixel_sigma, loss=loss,
    )  # fmt: skip


# Recorded with the two Levenberg-Marquardt loops before the engine (commit 2b367fb): iterations
# (None: set by round-off, see below), rotation vector and translation of X and of Y, the standard
# deviations of the 12 pose parameters, then the cost (poses) or the three noise levels (corners).
RECORDED = {
    ("pose", "eye-in-hand", "none"): (
        4,
        [
            1.551307444241409,
            -0.09400379739831359,
            -2.0977363749752187,
            -0.00276387498304,
            0.055708313627873984,
            -0.047098002991414506,
            -0.0004494469827890141,
            -0.00011149790853801315,
            1.8672397640579022,
            0.5881123501578193,
            -0.11779616050648797,
            0.07796389526234537,
            0.0008620260415562262,
            0.0006003163819765439,
            0.0005938649462583254,
            0.000520616969716479,
            0.00042259225820211714,
            0.0004220521467294593,
            0.0005963171077278187,
            0.0005873379872069225,
            0.0008850011970191438,
            0.0003487301190041552,
            0.00034285886082653,
            0.0005249603243669552,
        ],
        [1210.1566163992236],
    ),
    ("pose", "eye-to-hand", "huber"): (
        4,
        [
            1.5512590400676267,
            -0.09449848164119413,
            -2.0961363893171616,
            0.001100221971073204,
            0.05336099969594354,
            -0.04940344173482818,
            1.8687271791654527,
            2.5243884400047785,
            -0.00028740908659062684,
            0.5867545330654286,
            -0.11860104638693844,
            0.9830549856873545,
            0.0008552607659142715,
            0.0006852064042341642,
            0.0006471114017295834,
            0.0005022083947066803,
            0.00040071512784187256,
            0.00037700615710417986,
            0.0005908621984884966,
            0.0006086001643923217,
            0.0009316045426090782,
            0.0004297058044559338,
            0.00043322017356704756,
            0.000553782996530322,
        ],
        [516.0168006366719],
    ),
    ("pose", "eye-in-hand", "cauchy"): (
        4,
        [
            1.5504186356062295,
            -0.09358740284672504,
            -2.0970511821609072,
            0.0005080824249363413,
            0.053484403103242074,
            -0.049141061608682375,
            0.00014520323328021917,
            0.00021289572754842935,
            1.8666187763953477,
            0.5866176227337715,
            -0.1181158101500787,
            0.08368550997777974,
            0.0009513476748239444,
            0.0006187815573850993,
            0.0006359721189659477,
            0.0005746111432442433,
            0.0004376851511652629,
            0.00044627513119510425,
            0.0006360318876853387,
            0.000623581996080849,
            0.000964176768056619,
            0.00037255765604584415,
            0.0003645848895182842,
            0.0005734759334952693,
        ],
        [203.87857570204895],
    ),
    ("planar",): (
        3,
        [
            -0.5516689434044117,
            -1.9858608584083144,
            -1.4431615161446902,
            0.009405170452086786,
            -0.009622554546021211,
            0.0495544571009055,
            -0.0002548616018432135,
            0.00010899191266958418,
            0.27258527753334033,
            0.7740844166781602,
            0.18954840893153413,
            0.0008987306689501962,
            0.00045232184191619344,
            0.0005687102308331421,
            0.0014893505451232766,
            0.0003931785275680641,
            0.0003668377039045303,
            0.00013454799459652075,
            0.00034548093006355396,
            0.00034703053034219395,
            0.0016123312620250122,
            0.00038600325096598535,
            0.0005698579216832552,
            0.0002999921714260721,
        ],
        [29.035041760788577],
    ),
    ("corners", "eye-in-hand", "fixed", False, None, "cauchy"): (
        5,
        [
            1.0756632787474483,
            -0.30760089663406076,
            0.7300049710252653,
            0.01642910997789646,
            -0.04489300493293222,
            -0.035665277820128835,
            6.249245364259296e-05,
            0.0002468799682976643,
            -1.4158285145171885,
            0.6628200549802407,
            0.037344069798487305,
            0.0448507751392111,
            0.0001288190571591274,
            0.00013114852328062365,
            0.0001458333445392462,
            6.821001745585649e-05,
            3.914605401526683e-05,
            6.044276585045716e-05,
            0.00022999577204533972,
            0.0003304509900308096,
            0.00016842770310629505,
            1.3882998559131819e-05,
            1.3772742846184165e-05,
            1.958722612225751e-05,
        ],
        [0.4826391384348441, 0.0001, 0.0001],
    ),
    ("corners", "eye-to-hand", "fixed", True, 0.3, "none"): (
        6,
        [
            1.0775993323299424,
            -0.30507045178120346,
            0.7260383072322896,
            0.01610597123917642,
            -0.04465707418073526,
            -0.035297179730204596,
            -2.384384155848146,
            2.041300602758248,
            0.005842425740082526,
            0.6625810815838759,
            0.037366650536786186,
            0.9459250709111432,
            0.00018347679172221152,
            0.00012910381569064953,
            0.00016163147592269104,
            8.983505220694138e-06,
            1.0567727147160415e-05,
            1.1220030438405026e-05,
            0.0007488038751906252,
            0.0007522358278541255,
            0.00010040403749229011,
            4.618421904531474e-05,
            4.735505286171994e-05,
            0.00016963711269503,
        ],
        [0.3, 0.0001, 0.0001],
    ),
    ("corners", "eye-in-hand", (3e-4, 2e-4), True, None, "none"): (
        4,
        [
            1.0760489934127042,
            -0.3049677449983687,
            0.7290098981457532,
            0.016139007295577996,
            -0.04481854650152628,
            -0.0354359262501366,
            6.330976006108998e-05,
            9.982259586105397e-05,
            -1.413768461305366,
            0.6629659815635139,
            0.03735367555358301,
            0.04480818899767751,
            0.001006969847723146,
            0.000596294570844623,
            0.0010225171805337526,
            0.00015489585027672744,
            0.00033025429932736095,
            0.000204479654013435,
            0.00023813381932956697,
            0.0002818810780509233,
            0.00042748812922591,
            9.102647575703496e-05,
            9.269432415055238e-05,
            0.00014698240653407781,
        ],
        [0.3029200483545749, 0.0003, 0.0002],
    ),
    ("corners", "eye-in-hand", "estimated", False, None, "none"): (
        None,
        [
            1.0763469777163586,
            -0.30584267625784917,
            0.7283033071550604,
            0.016120100269672137,
            -0.044885867902394606,
            -0.03549631341977022,
            7.575915832445784e-05,
            -1.2357447968937644e-05,
            -1.413669863851895,
            0.662989696707393,
            0.03733027595081604,
            0.044823212659921695,
            0.00026752176698743483,
            0.0003678655198127287,
            0.00029286549848976683,
            0.0001308706596152384,
            0.00011119363986033823,
            0.00013690546948639403,
            0.0002379162356946151,
            0.00028135359746988073,
            0.00041166549612409723,
            8.034709728297903e-05,
            8.179809796193242e-05,
            0.00013128149004050537,
        ],
        [0.30240985123125075, 0.0003261488639795509, 0.00016036524758241942],
    ),
}


def run_case(key):
    if key[0] == "pose":
        return pose_case(*key[1:])
    return planar_case() if key[0] == "planar" else corner_case(*key[1:])


@pytest.mark.parametrize("key", list(RECORDED), ids=lambda k: " ".join(map(str, k)))
def test_the_estimators_on_the_engine_give_the_recorded_results(key):
    # The iterations of variance-component fits are not compared: once the poses are at the
    # optimum, the loop runs on (relative cost decreases of 1e-15, accepted or rejected by
    # round-off) until the noise levels settle, so the count moves with the last bit (28 before,
    # 25 after for the case here); the estimates agree to 1e-11.
    iterations, pose, extra = RECORDED[key]
    fit = run_case(key)
    got = np.concatenate(
        [
            rotvec_from_matrix(fit.X[:3, :3]),
            fit.X[:3, 3],
            rotvec_from_matrix(fit.Y[:3, :3]),
            fit.Y[:3, 3],
        ]
    )
    np.testing.assert_allclose(got, pose[:12], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(np.sqrt(np.diag(fit.covariance)[:12]), pose[12:], rtol=1e-7)
    if key[0] == "corners":
        levels = [fit.pixel_sigma, fit.robot_rotation_sigma, fit.robot_translation_sigma]
        np.testing.assert_allclose(levels, extra, rtol=1e-8)
    else:
        assert fit.cost == pytest.approx(extra[0], rel=1e-10)
    assert fit.converged
    if iterations is not None:
        assert fit.iterations == iterations


def test_the_benchmark_runs():
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    done = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / "engine.py"), "--quick"],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "| problem | solver |" in done.stdout and "| ours |" in done.stdout
    assert "scipy trf" in done.stdout and "robot estimated" in done.stdout
    if importlib.util.find_spec("pyceres") is not None:  # the optional comparison, when installed
        assert "ceres (pyceres)" in done.stdout
