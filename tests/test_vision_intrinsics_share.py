"""The intrinsics' share of the interval of X and Y from images: the full covariance of the
intrinsics from their own calibration (its diagonal is OpenCV's), the refinement's sensitivity to
held intrinsics against refits with the intrinsics perturbed, no share for given intrinsics, and
the reported covariance grown by exactly the share (projected corners, no rendering)."""

from __future__ import annotations

import numpy as np
import pytest

from handeye.estimation.reprojection import Corners, intrinsics_sensitivity, refine_reprojection
from handeye.geometry import tangent_difference
from handeye.geometry.camera import intrinsic_vector, split_intrinsics
from handeye.vision import calibrate_intrinsics, parse_board
from handeye.vision.models import intrinsics_share
from handeye.vision.pipeline import calibrate_from_images
from test_vision_pipeline import synthetic

cv2 = pytest.importorskip("cv2")
BOARD = parse_board("chessboard:9x6:0.02")


@pytest.fixture(scope="module")
def views():
    """12 views of the board with 0.3 px noise, eye-in-hand: robot poses, detections, corners,
    and the intrinsics calibrated from them."""
    G, dets, *_ = synthetic(BOARD, "eye-in-hand", seed=4, noise_px=0.3)
    corners = Corners.from_views(
        [BOARD.object_points[d.ids] for d in dets], [d.image_points for d in dets]
    )
    return G, dets, corners, calibrate_intrinsics(dets, BOARD, model="plumb_bob")


def test_the_intrinsics_covariance_is_the_calibrations(views) -> None:
    """Its diagonal is OpenCV's ``stdDeviationsIntrinsics`` squared (the same normal equations),
    and it carries the correlations the diagonal lacks; symmetric, positive definite."""
    camera = views[3]
    C = camera.covariance
    assert C is not None and C.shape == (9, 9)
    np.testing.assert_allclose(np.sqrt(np.diag(C)), camera.std, rtol=1e-3)
    np.testing.assert_allclose(C, C.T, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(C) > 0)
    corr = C / np.sqrt(np.outer(np.diag(C), np.diag(C)))
    assert np.max(np.abs(corr - np.eye(9))) > 0.3  # fx with fy, cx with p2...


@pytest.mark.parametrize(
    ("robot", "scale"), [("fixed", False), ((1e-4, 2e-4), False), ("fixed", True)]
)
def test_the_sensitivity_matches_refits_with_perturbed_intrinsics(views, robot, scale) -> None:
    """``G_K`` (the normal equations with the corner rows' derivative in the intrinsics) against
    refits of X, Y with each of fx, cx, k1, p1 perturbed, the weights held (noise given)."""
    G, _, corners, camera = views
    start = refine_reprojection(
        G, corners, camera.K, camera.dist, np.eye(4), np.eye(4), setup="eye-in-hand"
    )
    fit = refine_reprojection(
        G, corners, camera.K, camera.dist, start.X, start.Y, setup="eye-in-hand",
        robot_noise=robot, estimate_scale=scale, pixel_sigma=0.3,
    )  # fmt: skip
    GK = intrinsics_sensitivity(fit)
    assert GK.shape == (12 + int(scale), 9)
    theta = intrinsic_vector(camera.K, camera.dist)
    for j, h in ((0, 0.5), (2, 0.5), (4, 1e-3), (6, 1e-4)):
        moved = theta.copy()
        moved[j] += h
        K, dist = split_intrinsics(moved)
        refit = refine_reprojection(
            G, corners, K, dist, fit.X, fit.Y, setup="eye-in-hand", robot_noise=robot,
            estimate_scale=scale, pixel_sigma=0.3,
        )  # fmt: skip
        numeric = np.concatenate(
            [tangent_difference(refit.X, fit.X), tangent_difference(refit.Y, fit.Y)]
        )
        assert np.linalg.norm(numeric / h - GK[:12, j]) <= 0.02 * np.linalg.norm(numeric / h)
    with pytest.raises(ValueError, match="refines the intrinsics"):
        refined = refine_reprojection(
            G, corners, camera.K, camera.dist, fit.X, fit.Y, setup="eye-in-hand",
            refine_intrinsics=True,
        )  # fmt: skip
        intrinsics_sensitivity(refined)


def test_no_share_for_given_or_refined_intrinsics(views) -> None:
    """Given intrinsics are exact, refined ones are in the fit's covariance: no share."""
    G, _, corners, camera = views
    held = refine_reprojection(G, corners, camera.K, camera.dist, np.eye(4), np.eye(4),
                               setup="eye-in-hand")  # fmt: skip
    record, share = intrinsics_share(held, camera, "given")
    assert share is None and not record.included and "given" in record.reason
    assert record.to_dict() == {"included": False, "reason": record.reason}
    refined = refine_reprojection(G, corners, camera.K, camera.dist, held.X, held.Y,
                                  setup="eye-in-hand", refine_intrinsics=True)  # fmt: skip
    record, share = intrinsics_share(refined, camera, "calibrated")
    assert share is None and not record.included
    record, share = intrinsics_share(held, camera, "calibrated")
    assert share is not None and record.included and record.share is not None
    assert np.all(np.linalg.eigvalsh(record.share) > -1e-18)


def test_the_covariance_grows_by_exactly_the_share(views) -> None:
    """The same images and the same intrinsics, held in both runs: calibrated from the images
    (the share added) and given (taken as exact): the covariances of X and Y differ by the
    share, which the JSON records; the given run records none."""
    G, dets, _, _ = views
    options = {"refine_intrinsics": False, "robot_noise": "fixed", "scale": "fixed"}
    calibrated = calibrate_from_images(G, dets, BOARD, **options)
    camera = calibrated.camera.initial
    given = calibrate_from_images(G, dets, BOARD, intrinsics=camera, **options)
    record = calibrated.intrinsics_share
    assert record is not None and record.included and record.share is not None
    assert given.intrinsics_share is not None and not given.intrinsics_share.included
    np.testing.assert_allclose(given.X, calibrated.X, atol=1e-12)
    assert calibrated.covariance_X is not None and given.covariance_X is not None
    np.testing.assert_allclose(
        calibrated.covariance_X - given.covariance_X, record.share[0:6, 0:6], rtol=1e-9,
        atol=1e-12 * np.max(np.abs(record.share)),
    )  # fmt: skip
    np.testing.assert_allclose(
        calibrated.covariance_Y - given.covariance_Y, record.share[6:12, 6:12], rtol=1e-9,
        atol=1e-12 * np.max(np.abs(record.share)),
    )  # fmt: skip
    assert np.trace(record.share[0:3, 0:3]) > 0.0
    d = calibrated.to_dict()
    assert d["intrinsics"]["share"]["included"] is True
    assert len(d["intrinsics"]["share"]["X"]["std_rotation_deg"]) == 3
    assert "intrinsics" in d["uncertainty"]["note"]
    assert given.to_dict()["intrinsics"]["share"] == {
        "included": False,
        "reason": given.intrinsics_share.reason,
    }


def _dense(Jg: np.ndarray, Jl: np.ndarray | None, index: np.ndarray, n: int) -> np.ndarray:
    """The (2m, g + 6n) Jacobian of a linearisation with local pose blocks."""
    m, _, g = Jg.shape
    out = np.zeros((2 * m, g + 6 * n))
    out[:, :g] = Jg.reshape(2 * m, g)
    if Jl is not None:
        for k in range(2):
            rows = 2 * np.arange(m) + k
            for c in range(6):
                out[rows, g + 6 * index + c] = Jl[:, k, c]
    return out


def test_the_share_has_no_cross_term(views) -> None:
    """The held fit's X, Y and the calibrated intrinsics, as linear functions of the corners
    (``dx = A du``, ``dtheta = B du``), are uncorrelated: ``A B^T = 0`` (X, Y and the board
    scale move the corners as the views' poses do, which the calibration fits), so the share
    adds with no cross term, with the scale estimated too."""
    from handeye.estimation.engine import State
    from handeye.vision.intrinsics import _Bundle, _stacked
    from handeye.vision.ippe import solve_ippe

    G, dets, corners, camera = views
    start = refine_reprojection(G, corners, camera.K, camera.dist, np.eye(4), np.eye(4),
                                setup="eye-in-hand")  # fmt: skip
    fit = refine_reprojection(G, corners, camera.K, camera.dist, start.X, start.Y,
                              setup="eye-in-hand", estimate_scale=True)  # fmt: skip
    assert fit.problem is not None and fit.solution is not None
    J = fit.solution.reduced  # robot fixed: S = J^T J, dx = -S^-1 J^T du / sigma
    Jf = fit.problem.linearize(fit.solution.state, fit.solution.evaluation).Jg
    A = -np.linalg.solve(J.S, Jf.reshape(-1, Jf.shape[2]).T)[:12]
    obj = [BOARD.object_points[d.ids] for d in dets]
    img = [d.image_points for d in dets]
    poses = np.stack(
        [min(solve_ippe(o, u, camera.K, camera.dist), key=lambda c: c.rms_px).T_cam_target
         for o, u in zip(obj, img, strict=True)]
    )  # fmt: skip
    view, o, u = _stacked(obj, img)
    bundle = _Bundle(view, o, u, "plumb_bob")
    state = State((intrinsic_vector(camera.K, camera.dist),), poses)
    lin = bundle.linearize(state, bundle.evaluate(state))
    Jb = _dense(lin.Jg, lin.Jl, view, len(poses))

    def correlation(B: np.ndarray) -> float:
        """The largest correlation of a component of X, Y, s with one of theta."""
        scale = np.sqrt(np.outer(np.sum(A * A, axis=1), np.sum(B * B, axis=1)))
        return float(np.max(np.abs(A @ B.T) / scale))

    B = -np.linalg.lstsq(Jb, np.eye(len(Jb)), rcond=None)[0][:9]
    # zero but for the linearisation points (the chain's poses against the views' own PnP)
    assert correlation(B) < 1e-2
    # the control: intrinsics fitted with the views' poses held would correlate
    B_held = -np.linalg.lstsq(Jb[:, :9], np.eye(len(Jb)), rcond=None)[0]
    assert correlation(B_held) > 0.1
