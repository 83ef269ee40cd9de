"""The law of ``handeye.compare``'s statistic when the covariances are estimated: the moments of
the perturbed quadratic form, Kenward and Roger's F match, checked against exact laws and Monte
Carlo; the REML information of the noise levels; the image results' covariance."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from scipy import stats

import handeye
from handeye.cli import main
from handeye.compare import (
    _change,
    _law,
    _Side,
    covariance_dict,
    noise_information,
)
from handeye.estimation.likelihood import chain_residual_model
from handeye.sim import Noise, simulate

EYE = np.eye(4)


def side(C, perturbations=None, dof=float("inf")) -> _Side:
    E = np.zeros((0, 12, 12)) if perturbations is None else np.asarray(perturbations)
    return _Side("S", "eye-in-hand", EYE, EYE, (("g", "c"), ("b", "t")), C, True, E, dof)


def random_covariance(rng, k=12):
    M = rng.normal(size=(k, k))
    return M @ M.T / k + 0.1 * np.eye(k)


def test_no_uncertainty_is_the_chi_square_law():
    m, lam = _law(12, 0.0, 0.0)
    assert np.isinf(m) and lam == 1.0


def test_the_wishart_moments_give_hotellings_law():
    """One side a Wishart estimate with nu dof, the other known and zero: T is Hotelling's
    T^2, exactly nu k / (nu - k + 1) F(k, nu - k + 1); the moment match is close to it."""
    rng = np.random.default_rng(0)
    C = random_covariance(rng)
    for nu in (40.0, 200.0):
        k = 12
        exact = nu * k / (nu - k + 1) * stats.f.isf(0.05, k, nu - k + 1)
        d = np.linalg.cholesky(C) @ np.full(k, np.sqrt(exact / k))  # T = exact for C
        c = _change("X and Y", d, (side(C, dof=nu), side(np.zeros((12, 12)))), slice(0, 12))
        assert c.statistic == pytest.approx(exact, rel=1e-9)
        assert c.p_value == pytest.approx(0.05, abs=0.004 if nu == 40 else 0.001), nu
        assert np.isfinite(c.denominator_dof) and c.scale > 1.0


def test_one_estimated_scale_gives_the_f_law():
    """C estimated as C chi2_nu / nu (one scale, ``Delta = xi sqrt(2 / nu) C``): T / k is
    exactly F(k, nu)."""
    rng = np.random.default_rng(2)
    C = random_covariance(rng)
    for nu in (30.0, 300.0):
        k = 12
        exact = k * stats.f.isf(0.05, k, nu)
        d = np.linalg.cholesky(C) @ np.full(k, np.sqrt(exact / k))
        E = np.sqrt(2.0 / nu) * C[None]
        c = _change("X and Y", d, (side(C, E), side(np.zeros((12, 12)))), slice(0, 12))
        assert c.p_value == pytest.approx(0.05, abs=0.004 if nu == 30 else 0.001), nu


def test_perturbed_covariances_hold_the_level_by_monte_carlo():
    """d ~ N(0, C), the covariances estimated as C_s + sum_j xi_j E_j: the rate of p < 5% is
    5% (the chi-square law alone gives more)."""
    rng = np.random.default_rng(1)
    Ca, Cb = random_covariance(rng), random_covariance(rng)
    La, Lb = np.linalg.cholesky(Ca), np.linalg.cholesky(Cb)

    def within(L):  # a perturbation pattern L R L^T, 0 <= R <= I: C_hat stays positive
        R = random_covariance(rng)
        return L @ (R / np.linalg.eigvalsh(R)[-1]) @ L.T

    Ea = 0.15 * np.array([Ca, within(La), within(La)])
    Eb = 0.15 * np.array([Cb, within(Lb)])
    trials = 3000
    u = rng.normal(size=(trials, 12))
    d = u @ np.linalg.cholesky(Ca + Cb).T
    p_law, p_chi2 = np.empty(trials), np.empty(trials)
    for i in range(trials):
        xa, xb = rng.normal(size=3), rng.normal(size=2)
        Ha, Hb = Ca + np.tensordot(xa, Ea, 1), Cb + np.tensordot(xb, Eb, 1)
        c = _change("X and Y", d[i], (side(Ha, Ea), side(Hb, Eb)), slice(0, 12))
        p_law[i], p_chi2[i] = c.p_value, stats.chi2.sf(c.statistic, 12)
    se = np.sqrt(0.05 * 0.95 / trials)
    assert abs(np.mean(p_law < 0.05) - 0.05) < 2.5 * se, np.mean(p_law < 0.05)
    assert np.mean(p_chi2 < 0.05) > 0.06  # what the correction is for (6.9% here)


def test_a_jackknife_over_fewer_views_than_components_falls_back_to_bonferroni(calibrations):
    est, _, new = calibrations
    a, b = est.to_dict(), new.to_dict()
    a.update(covariance_dict(est))
    b.update(covariance_dict(new))
    for r in (a, b):
        r["covariance"].update(perturbations=[], dof=7)  # a jackknife over 8 views
    moved = copy.deepcopy(b)
    moved["X"]["matrix"][0][3] += 0.02
    c = handeye.compare(a, moved)
    assert np.isnan(c.total.denominator_dof) and any("Bonferroni" in n for n in c.notes)
    assert c.total.p_value == pytest.approx(min(1.0, 2 * min(c.X.p_value, c.Y.p_value)))
    assert c.moved and np.isfinite(c.X.denominator_dof)
    json.dumps(c.to_dict(), allow_nan=False)  # no NaN in the JSON
    for r in (a, moved):
        r["covariance"]["dof"] = 2
    with pytest.raises(handeye.InputError, match="too uncertain for a test"):
        handeye.compare(a, moved)


@pytest.fixture(scope="module")
def calibrations():
    d = simulate(40, rng=5)
    est = handeye.calibrate(d.T_base_gripper[:20], d.T_cam_target[:20])
    given = handeye.calibrate(d.T_base_gripper[:20], d.T_cam_target[:20], noise=d.noise.model())
    new = handeye.calibrate(d.T_base_gripper[20:], d.T_cam_target[20:])
    return est, given, new


def test_the_reml_information_of_the_noise_levels(calibrations):
    """sum_k p_k G_k = F, sum_l p_l Q_kl = G_k, and sum_kl p_k p_l I_kl = (N - r) / 2 (P Sigma is
    a projector of rank N - r, N = 6n residuals, r = 12 fitted parameters)."""
    cal = calibrations[0]
    G, C = cal.T_base_gripper, cal.T_cam_target
    p, Gk, Q, info = noise_information(G, C, cal.X, cal.Y, setup=cal.setup, noise=cal.noise.model)
    _, A, _, J = chain_residual_model(G, C, cal.X, cal.Y, cal.setup)
    Sigma = p[0] * A @ np.swapaxes(A, -1, -2)
    Sigma[:, :3, :3] += p[1] * np.eye(3)
    Sigma[:, 3:, 3:] += p[2] * np.eye(3)
    F = np.einsum("nji,njk,nkl->il", J, np.linalg.inv(Sigma), J)
    tol = {"rtol": 1e-6, "atol": 1e-9 * np.abs(F).max()}
    np.testing.assert_allclose(np.einsum("k,kij->ij", p, Gk), F, **tol)
    np.testing.assert_allclose(np.einsum("l,klij->kij", p, Q), Gk, **tol)  # sum_l p_l S_l = I
    assert p @ info @ p == pytest.approx((6 * len(G) - 12) / 2.0, rel=1e-6)
    assert np.all(np.linalg.eigvalsh(info) > 0)


def test_estimated_noise_levels_widen_the_law_and_given_ones_do_not(calibrations):
    est, given, new = calibrations
    assert est.noise.source == "estimated" and given.noise.source == "given"
    c_est, c_given = handeye.compare(est, new), handeye.compare(given, given)
    assert 20 < c_est.total.denominator_dof < 2000 and c_est.total.scale > 1.0
    assert np.isinf(c_given.total.denominator_dof) and c_given.total.scale == 1.0
    # the same test from result files with their covariance
    a, b = est.to_dict(), new.to_dict()
    a.update(covariance_dict(est))
    b.update(covariance_dict(new))
    assert len(a["covariance"]["perturbations"]) == 3 and a["covariance"]["dof"] is None
    adjustment = np.array(a["covariance"]["adjustment"], dtype=float)
    C = np.array(a["covariance"]["matrix"], dtype=float)
    H = np.linalg.inv(np.linalg.cholesky(C))
    relative = np.abs(np.linalg.eigvalsh(H @ adjustment @ H.T))
    assert 1e-4 < relative.max() < 0.5  # a second-order correction: present, and small
    from_files = handeye.compare(json.loads(json.dumps(a)), json.loads(json.dumps(b)))
    assert from_files.total.p_value == pytest.approx(c_est.total.p_value, rel=1e-6)
    assert from_files.total.denominator_dof == pytest.approx(c_est.total.denominator_dof)
    assert "law" in from_files.to_dict()["total"]


def test_a_jackknife_covariance_counts_its_views():
    d = simulate(20, noise=Noise(0.02, 0.2, 0.1, 1.0), rng=11)
    small = Noise(0.002, 0.02, 0.01, 0.1).model()
    cal = handeye.calibrate(d.T_base_gripper, d.T_cam_target, noise=small)
    assert cal.uncertainty.kind == "jackknife"  # noise given 10 times too small
    cov = covariance_dict(cal)["covariance"]
    assert cov["dof"] == cal.uncertainty.n - 1 and cov["perturbations"] == []
    c = handeye.compare(cal, cal)
    assert np.isfinite(c.total.denominator_dof)
    bad = {**cal.to_dict(), "covariance": {**cov, "dof": -1}}
    with pytest.raises(handeye.InputError, match=r"covariance\.dof must be a positive number"):
        handeye.compare(bad, cal)


def test_image_results_write_their_covariance_and_compare_uses_it(rendered_set, tmp_path, capsys):
    pytest.importorskip("cv2")
    out = tmp_path / "r.json"
    argv = ["calibrate", "--robot", rendered_set.robot_path, "--images", rendered_set.folder,
            "--board", rendered_set.board, "--cache-dir", rendered_set.folder.parent / "cache",
            "-o", out]  # fmt: skip
    assert main([str(a) for a in argv]) == 0
    result = json.loads(out.read_text())
    cov = result["covariance"]
    assert cov["correlations"] == "full" and len(cov["matrix"]) == 12
    C = np.array(cov["matrix"], dtype=float)
    np.testing.assert_allclose(
        np.sqrt(np.diag(C)[3:6]) * 1e3, result["X"]["std_translation_mm"], rtol=1e-6
    )
    moved = copy.deepcopy(result)
    moved["X"]["matrix"][0][3] += 0.01
    c = handeye.compare(result, moved)
    assert c.moved and not any("approximate" in n for n in c.notes)
    if cov["kind"] == "jackknife":  # 8 images: 7 dof for 12 components
        assert cov["dof"] == 7 and any("Bonferroni" in n for n in c.notes)
        assert c.total.p_value == pytest.approx(min(1.0, 2 * min(c.X.p_value, c.Y.p_value)))
    capsys.readouterr()
    assert main(["compare", str(out), str(out)]) == 0


def test_the_noise_levels_weigh_the_linearised_part_not_a_share(calibrations):
    """A result carrying a share of held link errors (the poses as reported chosen): the
    perturbations and Kenward and Roger's adjustment are those of its linearised covariance
    alone, the share added once (a share inflated by them made the test's covariance
    indefinite)."""
    from dataclasses import replace

    from handeye.compare import _noise_terms, _side

    est = calibrations[0]
    assert est.uncertainty is not None and est.uncertainty.kind == "linearised"
    lin = est.uncertainty.linearised
    share = 30.0 * np.diag(np.diag(lin))  # large beside the linearised covariance
    u = est.uncertainty.with_link_errors(share, "held link errors")
    held = replace(est, uncertainty=u, covariance_X=u.reported[0], covariance_Y=u.reported[1])
    E0, adj0 = _noise_terms(est, lin)
    E, adj = _noise_terms(held, lin + share)
    np.testing.assert_allclose(E, E0)
    np.testing.assert_allclose(adj, adj0)
    side = _side(held, "OLD")
    np.testing.assert_allclose(side.covariance, lin + share + adj0)
    assert np.linalg.eigvalsh(side.covariance).min() > 0
