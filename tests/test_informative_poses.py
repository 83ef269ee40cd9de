"""A few informative poses among many uninformative ones (issue 10, item 11): a gantry-like scan
where 11 of 15 poses share one orientation and 4 are tilted. Only the tilted poses carry
rotation; the robust start must keep them."""

import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import handeye
from handeye.estimation.robust import _hypotheses, ransac
from handeye.geometry import transform_from, transform_inverse
from handeye.motions import PoseMotions, camera_chain

FLAT, TILTED = 11, 4


def gantry(setup: str, seed: int, noise=(0.0, 0.5, 0.1, 1.0)):
    """(T_base_gripper, T_cam_target, X): 11 poses looking straight down at varied positions,
    4 tilted by 15-30 degrees; noise (robot deg, robot mm, camera deg, camera mm), 1 sigma per
    axis (the gantry reports its commanded orientation: no robot rotation noise by default)."""
    rng = np.random.default_rng(seed)
    X = transform_from(Rotation.from_rotvec([0.1, -0.2, 0.3]).as_matrix(), [0.05, 0.1, 0.08])
    Y = transform_from(Rotation.from_rotvec([0.0, 0.0, 0.4]).as_matrix(), [0.6, 0.1, 0.0])
    down = Rotation.from_rotvec([np.pi, 0.0, 0.0])
    axes = rng.normal(size=(TILTED, 3))
    tilts = (
        np.radians(rng.uniform(15, 30, TILTED))[:, None]
        * axes
        / np.linalg.norm(axes, axis=1, keepdims=True)
    )
    R = np.concatenate(
        [
            np.repeat(down.as_matrix()[None], FLAT, 0),
            (down * Rotation.from_rotvec(tilts)).as_matrix(),
        ]
    )
    t = np.array([0.5, 0.1, 0.4]) + rng.uniform(-0.12, 0.12, (FLAT + TILTED, 3))
    G = transform_from(R, t)
    if setup == "eye-in-hand":
        T = transform_inverse(X)[None] @ transform_inverse(G) @ Y[None]
    else:
        T = transform_inverse(Y)[None] @ G @ X[None]

    def perturb(M, deg, mm):
        out = M.copy()
        dR = Rotation.from_rotvec(rng.normal(scale=np.radians(deg) + 1e-300, size=(len(M), 3)))
        out[:, :3, :3] = M[:, :3, :3] @ dR.as_matrix()
        out[:, :3, 3] += rng.normal(scale=mm / 1e3, size=(len(M), 3))
        return out

    return perturb(G, *noise[:2]), perturb(T, *noise[2:]), X


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
def test_minimal_sets_of_untilted_poses_give_no_hypothesis(setup):
    # three poses of one orientation make pure translations: X is free about the missing axes,
    # and such a hypothesis fits all 11 untilted poses as well as the right one; the rank test
    # at the noise level let about one in five of them through
    for seed in range(3):
        G, T, _ = gantry(setup, seed)
        m = PoseMotions(G, camera_chain(T, setup))
        triples = np.array(list(itertools.combinations(range(FLAT + TILTED), 3)))
        _, _, ok = _hypotheses(m, triples)
        flat = (triples < FLAT).all(axis=1)
        assert not ok[flat].any()
        two_tilted = (triples >= FLAT).sum(axis=1) >= 2
        assert ok[two_tilted].mean() > 0.8  # the sets that determine X still give hypotheses


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
def test_ransac_keeps_the_tilted_poses(setup):
    for seed in range(10):
        G, T, _ = gantry(setup, seed)
        m = PoseMotions(G, camera_chain(T, setup))
        start = ransac(G, T, m, setup=setup, rng=seed)
        # the start keeps the rotation evidence (a noisy minimal set may lose one tilted view
        # to the scale the untilted poses set; the model-based inlier test of auto re-admits it)
        assert start.inliers[FLAT:].sum() >= TILTED - 1


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
def test_auto_calibrates_a_gantry_scan_like_daniilidis(setup):
    for seed in range(4):
        G, T, X = gantry(setup, seed)
        result = handeye.calibrate(G, T, setup=setup)
        assert result.inliers.all()
        closed = handeye.calibrate(G, T, setup=setup, method="daniilidis")
        error = np.linalg.norm(result.X[:3, 3] - X[:3, 3])
        assert error < max(2.0 * np.linalg.norm(closed.X[:3, 3] - X[:3, 3]), 0.01)


def test_ransac_still_rejects_a_gross_outlier_of_a_gantry_scan():
    G, T, _ = gantry("eye-in-hand", 0)
    T[3, :3, 3] += [0.2, -0.1, 0.15]  # one untilted camera pose 27 cm off
    start = ransac(G, T, PoseMotions(G, T), setup="eye-in-hand", rng=0)
    assert not start.inliers[3] and start.inliers[FLAT:].all()


@pytest.mark.parametrize("setup", ["eye-in-hand", "eye-to-hand"])
@pytest.mark.parametrize("noise", [(0.0, 0.5, 0.01, 0.5), (0.0, 0.2, 0.02, 1.0)])
def test_a_precise_camera_keeps_the_tilted_views(setup, noise):
    """The issue's failure: with a precise camera the untilted poses' motions agree to a few
    thousandths of a degree, and measured on that scale the tilted views' pitch differences
    (which only motions that rotate have) looked like outliers: the pre-filter set them aside
    and auto stopped with "only 0 of 55 motions rotate". Each test of the pre-filter is now on
    the scale of the poses that can take it."""
    for seed in range(5):
        G, T, X = gantry(setup, seed, noise)
        cal = handeye.calibrate(G, T, setup=setup)
        assert cal.inliers[FLAT:].all(), (seed, np.flatnonzero(~cal.inliers))
        R = cal.X[:3, :3].T @ X[:3, :3]
        assert np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))) < 0.5
