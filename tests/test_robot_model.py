"""The robot's kinematic chain and its link-error model (handeye.estimation.kinematics,
handeye.robot_model): the chain against the DH tables, the Jacobian against finite differences,
recovery of X when the links are off, the choice by held-out prediction, and bad input."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

import handeye
from handeye.estimation import kinematics
from handeye.estimation.engine import (
    SE3Block,
    State,
    covariance_of,
    least_squares,
    normal_equations,
    retract,
)
from handeye.estimation.kinematics import (
    Chain,
    LinkProblem,
    RobotModelChoice,
    choose_robot_model,
    covariance_parts,
    gauge_projector,
    pose_sensitivity,
)
from handeye.geometry import (
    matrix_from_rotvec,
    rotvec_from_matrix,
    tangent_difference,
    transform_from,
    transform_inverse,
)
from handeye.records import Uncertainty
from handeye.robot_model import link_share
from handeye.sim.arms import ARMS
from handeye.sim.trajectories import add_noise

SETUPS = ("eye-in-hand", "eye-to-hand")


def chain_of(name: str) -> Chain:
    return ARMS[name].chain()


def small_transforms(gen: np.random.Generator, k: int, deg: float, mm: float) -> np.ndarray:
    return np.array(
        [
            transform_from(
                matrix_from_rotvec(np.radians(deg) * gen.standard_normal(3)),
                mm / 1e3 * gen.standard_normal(3),
            )
            for _ in range(k)
        ]
    )


def rig(
    name: str,
    n: int,
    setup: str,
    seed: int,
    *,
    link_deg: float = 0.05,
    link_mm: float = 0.5,
    camera: tuple[float, float] = (0.05, 0.5),
    reading_deg: float = 0.0,
) -> dict:
    """Joint readings of a chain whose inner links are off by ``E`` (random, of the given
    sizes), the camera's poses of the target through the TRUE chain with noise, and X, Y. No
    part of ``E`` is one that X or Y absorb (``E_1`` is exact; ``E_{n-1}`` neither turns about
    nor moves along the last joint's axis, z), so the X the data determine is X itself."""
    chain, gen = chain_of(name), np.random.default_rng(seed)
    arm = ARMS[name]
    q = arm.home + gen.uniform(-0.6, 0.6, (n, chain.dof))
    E = small_transforms(gen, chain.dof - 1, link_deg, link_mm)
    E[0] = np.eye(4)
    w = rotvec_from_matrix(E[-1, :3, :3])
    E[-1] = transform_from(matrix_from_rotvec(w * [1.0, 1.0, 0.0]), E[-1, :3, 3] * [1.0, 1.0, 0.0])
    G = chain.forward(q, E)
    X = transform_from(matrix_from_rotvec(gen.normal(0, 0.3, 3)), gen.normal(0, 0.05, 3))
    centre = G[:, :3, 3].mean(axis=0)
    below = centre + np.array([0.0, 0.0, -0.5])
    Y = transform_from(matrix_from_rotvec(gen.normal(0, 0.3, 3)), below)
    if setup == "eye-in-hand":  # G X C = Y
        C = transform_inverse(X) @ transform_inverse(G) @ Y
    else:  # G X = Y C
        C = transform_inverse(Y) @ G @ X
    C = add_noise(C, np.radians(camera[0]), camera[1] / 1e3, gen)
    readings = q + np.radians(reading_deg) * gen.standard_normal(q.shape)
    G_reported = chain.forward(readings)
    return {"chain": chain, "q": readings, "G": G_reported, "C": C, "X": X, "Y": Y, "E": E}


@pytest.mark.parametrize("name", sorted(ARMS))
def test_chain_is_the_dh_table(name: str) -> None:
    arm = replace(ARMS[name], offset=np.linspace(-0.01, 0.02, ARMS[name].dof))
    chain = Chain.from_dh(arm.convention, arm.a, arm.d, arm.alpha, arm.offset, arm.flange)
    q = np.random.default_rng(0).uniform(-2.0, 2.0, (7, arm.dof))
    np.testing.assert_allclose(chain.forward(q), arm.forward(q), atol=1e-12)


def test_partials_rebuild_the_flange_pose() -> None:
    chain, gen = chain_of("panda"), np.random.default_rng(1)
    q = gen.uniform(-1, 1, (4, chain.dof))
    E = small_transforms(gen, chain.dof - 1, 1.0, 5.0)
    G, after = chain.partials(q, E)
    for i in range(chain.dof - 1):  # G = (O_0 Rot_1 .. O_{i+1}) E_i S_i
        T = np.broadcast_to(chain.links[0], (4, 4, 4))
        for j in range(i + 1):
            R = np.eye(4)
            R[:3, :3] = matrix_from_rotvec(q[0, j] * chain.axes[j])
            T = T @ R @ chain.links[j + 1] @ (E[j] if j < i else np.eye(4))
        np.testing.assert_allclose(T[0] @ E[i] @ after[0, i], G[0], atol=1e-12)


@pytest.mark.parametrize("setup", SETUPS)
def test_link_problem_jacobian_matches_finite_differences(setup: str) -> None:
    d = rig("panda", 8, setup, 2)
    gen = np.random.default_rng(3)
    problem = LinkProblem(d["chain"], d["q"], d["C"], setup, (1e-3, 1e-3), (1e-3, 1e-3, 1e-3))
    E = small_transforms(gen, d["chain"].dof - 1, 0.5, 10.0)
    state = State((d["X"], d["Y"], *E))
    lin = problem.linearize(state, problem.evaluate(state))
    numeric, h = np.zeros_like(lin.Jg), 1e-7
    for k in range(lin.Jg.shape[2]):
        step = np.zeros(lin.Jg.shape[2])
        step[k] = h
        plus = problem.evaluate(retract(problem.blocks, state, step, None)).rows
        minus = problem.evaluate(retract(problem.blocks, state, -step, None)).rows
        numeric[:, :, k] = (plus - minus) / (2 * h)
    assert np.max(np.abs(numeric - lin.Jg)) < 1e-5 * np.max(np.abs(lin.Jg))


@pytest.mark.parametrize("setup", SETUPS)
def test_links_model_recovers_X_that_the_poses_model_misses(setup: str) -> None:
    """A nearly exact camera: the links' error is all that is left. The poses as reported put
    it into X; the link model takes it out."""
    d = rig("ur5e", 30, setup, 4, camera=(0.002, 0.02))
    kw = {"setup": setup, "joints": d["q"], "kinematics": d["chain"]}
    plain = handeye.calibrate(d["G"], d["C"], setup=setup)
    cal = handeye.calibrate(d["G"], d["C"], **kw)
    assert cal.robot_model is not None and cal.robot_model.chosen.startswith("links")
    plain_mm = 1e3 * np.linalg.norm(plain.X[:3, 3] - d["X"][:3, 3])
    links_mm = 1e3 * np.linalg.norm(cal.X[:3, 3] - d["X"][:3, 3])
    assert plain_mm > 0.2 and links_mm < 0.05 and links_mm < plain_mm / 5
    assert cal.residuals.translation_rms_mm < plain.residuals.translation_rms_mm / 5
    # the flange poses of the corrected chain are the true ones
    np.testing.assert_allclose(
        cal.T_base_gripper[:, :3, 3],
        d["chain"].forward(d["q"], None)[:, :3, 3],
        atol=2e-3,
    )


def test_choice_keeps_the_poses_when_the_links_are_right() -> None:
    """White reading noise on an exact chain: no link model predicts better (held-out), so the
    poses are kept in most sets; with the links off by 0.05 deg / 0.5 mm, the link model wins."""
    kept = won = 0
    for seed in range(6):
        for link, counter in ((0.0, "kept"), (0.05, "won")):
            d = rig(
                "iiwa14",
                20,
                SETUPS[seed % 2],
                100 + seed,
                link_deg=link,
                link_mm=10 * link,
                reading_deg=0.01,
            )
            plain = handeye.calibrate(d["G"], d["C"], setup=SETUPS[seed % 2])
            m = plain.noise.model
            choice = choose_robot_model(
                d["chain"],
                d["q"],
                d["C"],
                SETUPS[seed % 2],
                plain.X,
                plain.Y,
                (m.camera_rotation, m.camera_translation),
            )
            if counter == "kept":
                kept += choice.chosen == "poses"
            else:
                won += choice.chosen != "poses"
    assert kept >= 4 and won >= 4, (kept, won)  # 5 and 5 measured


def test_reported_sigma_of_the_link_model_matches_the_spread() -> None:
    """Over 8 sets with links off, the X errors' squared Mahalanobis distances under the
    reported covariance average near 6 (their degrees of freedom)."""
    d2 = []
    for seed in range(8):
        setup = SETUPS[seed % 2]
        d = rig("ur5e", 25, setup, 200 + seed, reading_deg=0.005)
        cal = handeye.calibrate(d["G"], d["C"], setup=setup, joints=d["q"], kinematics=d["chain"])
        e = tangent_difference(d["X"], cal.X)
        d2.append(float(e @ np.linalg.solve(cal.covariance_X, e)))
    assert 3.0 < np.mean(d2) < 12.0, d2


def test_robot_model_options_and_record() -> None:
    d = rig("ur5e", 20, "eye-in-hand", 5)
    kw = {"joints": d["q"], "kinematics": d["chain"]}
    plain = handeye.calibrate(d["G"], d["C"])
    poses = handeye.calibrate(d["G"], d["C"], robot_model="poses", **kw)
    np.testing.assert_array_equal(poses.X, plain.X)  # bit for bit
    assert poses.robot_model is not None and poses.robot_model.chosen == "poses"
    links = handeye.calibrate(d["G"], d["C"], robot_model="links", **kw)
    assert links.robot_model is not None and links.robot_model.chosen.startswith("links")
    out = json.loads(json.dumps(links.to_dict(), allow_nan=False))
    rm = out["robot_model"]
    assert rm["mode"] == "links" and rm["held_out"]["n"] == 20
    assert rm["candidates"][0]["name"] == "poses"
    assert len(rm["link_errors"]) == d["chain"].dof - 1
    assert all(len(e["rotation_deg"]) == 3 for e in rm["link_errors"])
    assert "links" in rm["chosen"] and rm["reason"]


def test_bad_joint_input_says_what_and_where() -> None:
    d = rig("ur5e", 10, "eye-in-hand", 6)
    G, C, q, chain = d["G"], d["C"], d["q"], d["chain"]
    with pytest.raises(handeye.InputError, match="go together"):
        handeye.calibrate(G, C, joints=q)
    with pytest.raises(handeye.InputError, match=r"joints must be \(10, 6\)"):
        handeye.calibrate(G, C, joints=q[:, :5], kinematics=chain)
    bad = q.copy()
    bad[3, 2] = np.nan
    with pytest.raises(handeye.InputError, match="pose 3, joint_3"):
        handeye.calibrate(G, C, joints=bad, kinematics=chain)
    with pytest.raises(handeye.InputError, match=r"pose 0: .* in degrees"):
        handeye.calibrate(G, C, joints=np.degrees(q), kinematics=chain)
    with pytest.raises(handeye.InputError, match="unknown robot_model"):
        handeye.calibrate(G, C, joints=q, kinematics=chain, robot_model="dh")
    with pytest.raises(handeye.InputError, match="method='auto'"):
        handeye.calibrate(G, C, joints=q, kinematics=chain, method="tsai")
    with pytest.raises(handeye.InputError, match="scale='fixed'"):
        handeye.calibrate(G, C, joints=q, kinematics=chain, scale="estimate")
    stamps = {"robot_stamps": np.arange(10.0), "camera_stamps": np.arange(10.0)}
    with pytest.raises(handeye.InputError, match="no time_offset or stamps"):
        handeye.calibrate(G, C, joints=q, kinematics=chain, **stamps)
    with pytest.raises(handeye.InputError, match=r"handeye\.Chain"):
        handeye.calibrate(G, C, joints=q, kinematics="ur5e")  # type: ignore[arg-type]


def test_chain_rejects_malformed_tables() -> None:
    with pytest.raises(handeye.InputError, match="n >= 2"):
        Chain(np.stack([np.eye(4)] * 2), np.array([[0.0, 0.0, 1.0]]))
    with pytest.raises(handeye.InputError, match="non-zero"):
        Chain(np.stack([np.eye(4)] * 3), np.zeros((2, 3)))
    with pytest.raises(handeye.InputError, match="unknown DH convention"):
        Chain.from_dh("craig", [0, 0], [0, 0], [0, 0])


def test_report_shows_the_robot_model() -> None:
    from handeye.report import render_report

    d = rig("ur5e", 15, "eye-in-hand", 8)
    cal = handeye.calibrate(
        d["G"], d["C"], joints=d["q"], kinematics=d["chain"], robot_model="links"
    )
    html = render_report(cal)
    assert "link errors are estimated with X and Y" in html
    assert "Largest link error: between joint_" in html
    assert "robot model (links): links (link errors of about" in str(cal)
    assert cal.uncertainty is not None and cal.uncertainty.kind == "sandwich"
    assert "from the leverage-corrected sandwich over the poses" in html  # the covariance named


@pytest.mark.parametrize("seed", [0, 1])
def test_the_prior_bias_is_the_shrinkage_of_the_arms_link_errors(seed: int) -> None:
    """On exact camera poses of an arm whose links are off by ``e``, a link fit with a prior
    (its levels held) lands at ``B e`` from the truth, ``B`` its ``prior_bias`` (the linear
    model's ``-(S^-1)_xE P_E``): the prior's pull towards the nominal links, which the same arm
    gives every calibration of it; and the noise's part of the covariance is the rest of it
    (``S^-1 F S^-1 + (S^-1 P S^-1)_xx = S^-1``)."""
    d = rig("ur5e", 15, "eye-in-hand", seed, camera=(0.0, 0.0))
    levels, prior = (np.radians(0.05), 0.5e-3), (np.radians(0.05), np.radians(0.05), 0.5e-3)
    problem = LinkProblem(d["chain"], d["q"], d["C"], "eye-in-hand", levels, prior)
    problem.estimate_levels = False
    state = State((d["X"], d["Y"], *(np.eye(4) for _ in range(problem.k))))
    solution = least_squares(problem, state, fixed=problem.gauge())
    noise, B, _ = covariance_parts(problem, solution, problem.gauge())
    moved = tangent_difference(np.stack(solution.state.globals[:2]), np.stack([d["X"], d["Y"]]))
    e = np.concatenate([np.r_[rotvec_from_matrix(E[:3, :3]), E[:3, 3]] for E in d["E"]])
    assert np.linalg.norm(moved) > 1e-5  # the prior does pull
    np.testing.assert_allclose(moved.ravel(), B @ e, atol=2e-3 * np.linalg.norm(moved))
    C = covariance_of(solution.reduced.S, problem.gauge())[:12, :12]
    shrinkage = np.linalg.eigvalsh(C - noise)  # the prior's part, B P_E^-1 B^T: PSD, not zero
    assert shrinkage.min() > -1e-9 * shrinkage.max() and shrinkage.max() > 0.01 * np.trace(C)


def test_the_link_models_bias_record_splits_its_linearised_covariance() -> None:
    """With the link model chosen, the record's noise part and the prior's bias under the
    prior, ``noise + B Sigma_E B^T``, make the fit's linearised covariance (``S^-1``, to the
    first order of the link errors that ``Sigma_E`` is taken at); each
    camera level's perturbation is the covariance's response to that level, ``dC/d log p_c``
    (central differences) times ``sqrt(2 / nu_c)``."""
    d = rig("ur5e", 20, "eye-in-hand", 3)
    cal = handeye.calibrate(d["G"], d["C"], joints=d["q"], kinematics=d["chain"])
    assert cal.robot_model is not None and cal.robot_model.chosen == "links"
    bias = cal.robot_model.bias
    assert bias is not None and cal.uncertainty is not None
    whole = bias.noise + bias.sensitivity @ bias.prior @ bias.sensitivity.T
    C = cal.uncertainty.linearised  # the prior's covariance at the nominal links: to 1e-3
    np.testing.assert_allclose(whole, C, rtol=0, atol=1e-3 * np.abs(C).max())
    candidate = next(c for c in cal.robot_model.candidates if c["name"] == "links")
    noise = candidate["camera_noise"]
    levels = np.array([np.radians(noise["rotation_deg"]), noise["translation_mm"] / 1e3])
    prior = kinematics.prior_from_dict(candidate["prior"])
    state = State((cal.X, cal.Y, *cal.robot_model.errors))

    def covariance(scale: np.ndarray) -> np.ndarray:
        problem = LinkProblem(d["chain"], d["q"], d["C"], "eye-in-hand", levels * scale, prior)
        ev = problem.evaluate(state)
        S = normal_equations(problem.linearize(state, ev), ev, np.ones(len(ev.rows)), 0.0).S
        return covariance_of(S, problem.gauge())[:12, :12]

    problem = LinkProblem(d["chain"], d["q"], d["C"], "eye-in-hand", tuple(levels), prior)
    problem.estimate_levels = False
    at_state = least_squares(problem, state, fixed=problem.gauge(), max_iterations=0)
    _, _, E = covariance_parts(problem, at_state, problem.gauge())
    for c in range(2):
        step = np.ones(2)
        step[c] = np.exp(0.5e-3)  # sigma_c, so p_c = sigma_c^2 moves by a factor exp(1e-3)
        dC = (covariance(step) - covariance(1.0 / step)) / 2e-3  # dC / d log p_c
        r = np.sum(E[c] * dC) / np.sum(dC * dC)  # sqrt(2 / nu_c)
        assert 20.0 < 2.0 / r**2 < 60.0  # 3 n = 60 rows less their leverages
        np.testing.assert_allclose(E[c], r * dC, rtol=1e-3, atol=1e-6 * np.abs(E[c]).max())


def test_compare_takes_the_link_models_own_covariance() -> None:
    """Two calibrations of one rig with the link model: compare uses the link model's own
    covariance of (X, Y) (12 x 12, its correlations: not the pose likelihood's), whose blocks
    are the reported ones, finds no move, and takes out the part the arm's link errors give
    both (said in a note; the same test from the result files, which carry that part); without
    it (a file written before), it says the test is conservative; a camera moved by 6 mm is
    found."""
    from handeye.compare import covariance_dict

    d = rig("ur5e", 40, "eye-in-hand", 9, reading_deg=0.005)
    kw = {"joints": d["q"], "kinematics": d["chain"], "robot_model": "links"}
    a = handeye.calibrate(d["G"][:20], d["C"][:20], **{**kw, "joints": d["q"][:20]})
    b = handeye.calibrate(d["G"][20:], d["C"][20:], **{**kw, "joints": d["q"][20:]})
    same = handeye.compare(a, b)
    assert not same.moved
    assert any("is taken out" in n for n in same.notes)
    files = [json.loads(json.dumps({**c.to_dict(), **covariance_dict(c)})) for c in (a, b)]
    np.testing.assert_allclose(handeye.compare(*files).p_value, same.p_value, rtol=1e-9)
    del files[0]["covariance"]["link_errors"]  # a file written before: the whole intervals
    assert any("conservative" in n for n in handeye.compare(*files).notes)
    # the sandwich over 20 poses is an estimate of n - 1 = 19 degrees of freedom: an F law
    assert a.uncertainty is not None and a.uncertainty.kind == "sandwich"
    assert np.isfinite(same.X.denominator_dof) and np.isfinite(same.total.denominator_dof)
    cov = covariance_dict(a)["covariance"]
    assert cov["correlations"] == "full"
    C = np.array(cov["matrix"], dtype=float)
    np.testing.assert_array_equal(C[:6, :6], a.covariance_X)
    np.testing.assert_array_equal(C[6:, 6:], a.covariance_Y)
    assert np.abs(C[:6, 6:]).max() > 0.1 * np.sqrt(np.diag(C)[:6].max() * np.diag(C)[6:].max())
    assert np.linalg.eigvalsh(C).min() > 0
    moved = transform_from(np.eye(3), np.array([0.006, 0.0, 0.0]))
    C = transform_inverse(moved) @ d["C"][20:]  # the camera 6 mm along x of the gripper
    c = handeye.calibrate(d["G"][20:], C, **{**kw, "joints": d["q"][20:]})
    assert handeye.compare(a, c).moved


@pytest.mark.parametrize("axis", [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.3, -2.0, 0.5]])
def test_rotation_with_z_is_a_rotation_about_the_axis(axis: list[float]) -> None:
    from handeye.geometry import rotation_with_z

    R = rotation_with_z(axis)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
    assert np.isclose(np.linalg.det(R), 1.0)
    np.testing.assert_allclose(R[:, 2], np.array(axis) / np.linalg.norm(axis), atol=1e-15)


class _LevelsHeld(LinkProblem):
    """The pose fit with its camera levels held (the sensitivity is that of a fixed weighting)."""

    def update_noise(self, *args: object) -> float:
        return 0.0


def _left_tangent(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(a, b) with ``A = (exp([a]) R_B, t_B + b)``: the engine's SE(3) step."""
    return np.r_[rotvec_from_matrix(A[:3, :3] @ B[:3, :3].T), A[:3, 3] - B[:3, 3]]


@pytest.mark.parametrize("setup", SETUPS)
def test_pose_sensitivity_matches_refits_under_perturbed_links(setup: str) -> None:
    """``pose_sensitivity`` against central differences of the pose fit (links nominal, camera
    levels held) refitted on a chain whose inner links are off by +-h in each direction."""
    d = rig("ur5e", 15, setup, 4)
    chain, k = d["chain"], d["chain"].dof - 1
    levels = (float(np.radians(0.05)), 5e-4)

    def fit(links: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        problem = _LevelsHeld(Chain(links, chain.axes), d["q"], d["C"], setup, levels, None)
        X, Y = least_squares(problem, State((d["X"], d["Y"]))).state.globals
        return X, Y

    X0, Y0 = fit(chain.links)
    G = pose_sensitivity(chain, d["q"], d["C"], setup, X0, Y0, levels)
    assert G.shape == (12, 6 * k)
    blocks, origin, h = tuple(SE3Block() for _ in range(k)), State(tuple([np.eye(4)] * k)), 1e-6
    numeric = np.zeros_like(G)
    for c in range(6 * k):
        moved = []
        for sign in (1.0, -1.0):
            step = np.zeros(6 * k)
            step[c] = sign * h
            E = np.array(retract(blocks, origin, step, None).globals)
            links = chain.links.copy()
            links[1 : chain.dof] = links[1 : chain.dof] @ E
            moved.append(fit(links))
        (Xp, Yp), (Xm, Ym) = moved
        numeric[:, c] = np.r_[_left_tangent(Xp, Xm), _left_tangent(Yp, Ym)] / (2 * h)
    assert np.max(np.abs(numeric - G)) < 2e-3 * np.max(np.abs(G))


def test_link_share_is_zero_without_link_errors_and_adds_to_the_pose_interval() -> None:
    """The share ``G Sigma_E G^T`` of the poses as reported: zero (the pose covariance
    itself) for a prior of size 0; otherwise what ``calibrate`` adds, under ``auto``, to the
    pose model's covariance when it keeps the poses; positive semi-definite, and off the
    directions X and Y absorb (the gauge)."""
    d = rig("iiwa14", 20, "eye-in-hand", 101, link_deg=0.0, link_mm=0.0, reading_deg=0.01)
    plain = handeye.calibrate(d["G"], d["C"])
    m = plain.noise.model
    levels = (m.camera_rotation, m.camera_translation)
    choice = choose_robot_model(d["chain"], d["q"], d["C"], "eye-in-hand", plain.X, plain.Y, levels)
    zero = RobotModelChoice(
        {**choice.fits, "links": replace(choice.fits["links"], prior=(0.0, 0.0, 0.0))}, "poses", ""
    )
    share, sigma, *_ = link_share(d["chain"], d["q"], d["C"], "eye-in-hand", zero, "poses")
    assert np.all(share == 0.0) and np.all(sigma == 0.0)
    assert plain.uncertainty is not None
    base = plain.uncertainty.reported
    same = plain.uncertainty.with_link_errors(share, "none").reported
    np.testing.assert_array_equal(same[0], base[0])
    share, sigma, *_ = link_share(d["chain"], d["q"], d["C"], "eye-in-hand", choice, "poses")
    assert np.min(np.linalg.eigvalsh(share)) > -1e-12 * np.max(np.abs(share))
    np.testing.assert_allclose(sigma @ gauge_projector(d["chain"]), sigma, atol=1e-18)
    cal = handeye.calibrate(d["G"], d["C"], joints=d["q"], kinematics=d["chain"])
    record = cal.robot_model
    assert record is not None and record.link_share is not None
    assert record.chosen == "poses" and record.link_share_included  # the links are exact
    np.testing.assert_allclose(cal.covariance_X, base[0] + record.link_share[:6, :6])
    assert cal.uncertainty is not None and "link errors" in (cal.uncertainty.note or "")
    out = cal.to_dict()["robot_model"]["link_share"]
    assert out["included"] and len(out["X"]["std_translation_mm"]) == 3


def test_pose_influence_is_the_leave_one_out_step_with_half_the_leverage_correction() -> None:
    """``u_v = S^-1 J_v^T (I - H_v)^-1/2 r_v``: the leverage correction applied once more is the
    exact leave-one-pose-out step of a linear problem (Woodbury), ``(S - J_v^T J_v)^-1 J_v^T
    r_v``; and on white rows ``sum_v u_v u_v^T`` is unbiased for ``S^-1`` where the jackknife
    ``sum_v d_v d_v^T`` is too wide (few rows per parameter, a prior in ``S``)."""
    gen = np.random.default_rng(3)
    n, g = 10, 20
    J = gen.standard_normal((n, 6, g))
    P = np.eye(g) * 0.5
    S = np.einsum("nki,nkj->ij", J, J) + P
    rows = gen.standard_normal((n, 6))
    u = kinematics.pose_influence(J, rows, S)
    C = np.linalg.inv(S)
    for v in (0, 7):
        H = np.eye(6) - J[v] @ C @ J[v].T
        w, V = np.linalg.eigh(H)
        root = V @ np.diag(w**-0.5) @ V.T
        np.testing.assert_allclose(u[v], C @ J[v].T @ root @ rows[v], rtol=1e-9)
        step = np.linalg.solve(S - J[v].T @ J[v], J[v].T @ rows[v])
        np.testing.assert_allclose(C @ J[v].T @ root @ root @ rows[v], step, rtol=1e-8)
    # white rows: theta_hat's spread about its mean given theta is the sandwich C (S - P) C
    trials, hc2, jack = 400, np.zeros((g, g)), np.zeros((g, g))
    for _ in range(trials):
        r = gen.standard_normal((n, 6))  # residuals of white rows at the truth
        theta = C @ np.einsum("nki,nk->i", J, r)
        res = r - np.einsum("nkg,g->nk", J, theta)
        u = kinematics.pose_influence(J, res, S)
        hc2 += u.T @ u / trials
        d = np.array([np.linalg.solve(S - J[v].T @ J[v], J[v].T @ res[v]) for v in range(n)])
        jack += d.T @ d / trials
    sandwich = C @ (S - P) @ C  # the covariance of theta_hat given theta: what both estimate
    ratio_hc2 = np.trace(hc2) / np.trace(sandwich)
    ratio_jack = np.trace(jack) / np.trace(sandwich)
    assert 0.9 < ratio_hc2 < 1.1 < ratio_jack


def test_the_sandwich_interval_is_floored_at_the_linearised_and_follows_the_scatter() -> None:
    """``Uncertainty.over_poses(..., influence=u)``: kind ``sandwich``, the reported covariance
    ``sum_v u_v u_v^T`` floored at the linearised one: the linearised itself for influences
    that scatter less, the sandwich itself for influences that scatter more; and the link model
    reports it, in the JSON too."""
    gen = np.random.default_rng(5)
    C = np.diag(np.r_[np.full(6, 1e-6), np.full(6, 4e-6)])
    steps = 1e-3 * gen.standard_normal((30, 12))
    small = Uncertainty.over_poses(
        np.linalg.inv(C), C, steps, floored="test", influence=np.zeros((30, 12))
    )
    assert small.kind == "sandwich" and small.sandwich_X is not None
    np.testing.assert_allclose(small.reported[0], C[:6, :6], rtol=1e-9)
    u = 1e-2 * gen.standard_normal((30, 12))  # full rank, far above the floor
    big = Uncertainty.over_poses(np.linalg.inv(C), C, steps, floored="test", influence=u)
    np.testing.assert_allclose(big.reported[0], (u.T @ u)[:6, :6], rtol=1e-9)
    jack = Uncertainty.over_poses(np.linalg.inv(C), C, steps, floored="test")
    assert jack.kind == "jackknife" and jack.sandwich_X is None
    d = rig("ur5e", 12, "eye-in-hand", 7)
    cal = handeye.calibrate(
        d["G"], d["C"], joints=d["q"], kinematics=d["chain"], robot_model="links"
    )
    assert cal.uncertainty is not None and cal.uncertainty.kind == "sandwich"
    assert cal.uncertainty.sandwich_X is not None and cal.uncertainty.linearised_X is not None
    floor = cal.covariance_X - cal.uncertainty.linearised_X
    assert np.min(np.linalg.eigvalsh((floor + floor.T) / 2)) > -1e-9 * np.max(np.abs(floor))
    out = cal.to_dict()["uncertainty"]
    assert out["kind"] == "sandwich" and len(out["sandwich"]["X"]["std_translation_mm"]) == 3
