r"""Two calibrations of the same rig: how far X and Y moved, and whether that exceeds what their
uncertainties explain (:func:`compare`).

The difference. In the tangent space of the reported covariances (``X <- (exp([a]) R_X, t_X +
b)``, rotations about the parent frame's axes), the change from OLD to NEW is the 12-vector

.. math::
    d = \big(\log(R_{X,new} R_{X,old}^T),\; t_{X,new} - t_{X,old},\;
             \log(R_{Y,new} R_{Y,old}^T),\; t_{Y,new} - t_{Y,old}\big).

The test. Two independent calibrations of an unchanged rig give ``d ~ N(0, C_old + C_new)`` to
first order, so with known covariances ``T = d^T (C_old + C_new)^+ d`` follows a chi-square law
with ``k`` degrees of freedom, ``k`` the rank of ``C_old + C_new`` on the components both
calibrations determine (a part the motions leave undetermined, NaN in a covariance, is left
out). Each of X and Y is also tested alone, by the likelihood ratio of "only this transform
changed" (a camera knocked, a target or base moved: what a recalibration looks for): with ``E``
selecting its 6 components, ``T_X = g^T (E^T C^+ E)^+ g``, ``g = E^T C^+ d`` (chi-square, 6
degrees of freedom), which reads the other transform's difference through the correlations of
X and Y: more powerful than the marginal ``d_X^T C_XX^-1 d_X`` for a camera that moved alone.
Each is reported as the normal deviate ``z`` of the same two-sided p-value ("the camera moved
by 1.2 mm, 4.1 sigma"). The rig "moved" when Bonferroni's ``p = min(1, 2 min(p_X, p_Y)) <
alpha`` (default 5%): for one transform moved it detects more than the joint test of the 12
components, whose p-value is reported beside it (docs/benchmarks.md, "Compare"; the exact level
of the smaller p-value for the two correlated tests, which lies between it and Bonferroni's,
was measured there and raised the false alarms beyond their band for a point of detection).
When one moved, the other is then tested with the first one's change left free, on its own 6
components, ``d_Y^T C_YY^-1 d_Y`` (a step down: a knocked camera does not make the target look
moved).

Estimated covariances. A covariance computed with noise levels estimated from the same poses
(REML, ``noise.source == "estimated"``), or a jackknife over ``n`` views, is itself uncertain,
which widens the law of ``T`` (a Hotelling-type statistic). Write the estimate as
``C_hat = C + Delta`` (independent of ``d``: in the linear model the residuals that estimate
the noise are independent of the estimates of X and Y) and whiten by ``C``: ``T = u^T (I +
D)^-1 u`` with ``u ~ N(0, I_k)`` and ``D = C^-1/2 Delta C^-1/2``. Its law is taken as
``lambda k F(k, m)`` by Kenward and Roger's match (1997, section 3) of the first two moments of
``T``, expanded to second order in ``D`` with their corrections, which make it exact for
Hotelling's T^2 (a Wishart covariance) and for one estimated scale (``T / k ~ F(k, nu)``). For
X or Y alone ``D = B^T Delta B``, ``B = C^+ E (E^T C^+ E)^{-1/2}`` its statistic's whitening
(``T = |B^T d|^2``, ``B^T C B = I_6``): to first order the relative error of the estimated
``(E^T C^+ E)^-1``, as in Kenward and Roger's test of a linear hypothesis. It needs two numbers,

.. math::
    a = E[(\mathrm{tr}\, D)^2], \qquad b = E[\mathrm{tr}(D^2)],

from which ``E[T] / k = 1 / (1 - b / k)``, a variance, ``m = 4 + (k + 2) / (k rho - 1)`` with
``rho = Var[T / k] / (2 E[T / k]^2)`` and ``lambda = E[T / k] (m - 2) / m``; no uncertainty
(``a = b = 0``) gives ``m = inf``, the chi-square law. ``a`` and ``b`` come from
each side's own record, derived rather than fitted:

- noise levels estimated: ``Delta = sum_k (p_hat_k - p_k) dC/dp_k`` over the three variance
  components REML estimates (robot rotation, camera rotation, translation:
  :mod:`handeye.estimation.noise`), with ``dC/dp_k = C G_k C``, ``G_k = sum_i J_i^T
  Sigma_i^-1 D_ik Sigma_i^-1 J_i`` (``Sigma_i = sum_k p_k D_ik`` the pose's chain covariance)
  and ``Cov(p_hat)`` the inverse of the REML information ``1/2 tr(P D_k P D_l)`` (``P`` the
  residual projector): the side's ``perturbations`` ``E_j = sum_k dC/dp_k W^1/2_kj``,
  ``Delta = sum_j xi_j E_j``, ``xi ~ N(0, I)``;
- a jackknife over ``n`` views (or the link model's sandwich over ``n`` poses): a Wishart law
  with ``nu = n - 1`` degrees of freedom,
  ``E[(tr D)^2] = 2 tr(Q^2) / nu``, ``E[tr D^2] = (tr(Q)^2 + tr(Q^2)) / nu`` with ``Q = C^-1/2
  C_side C^-1/2``;
- noise levels given: none.

With estimated noise levels the weights of the fit are themselves estimates, which makes X and Y
vary more than ``C`` says and ``C(p_hat)`` a biased estimate of ``C``; Kenward and Roger's
adjusted covariance corrects both to second order, ``C_A = C + 2 Lambda``, ``Lambda = C
(sum_kl W_kl (Q_kl - G_k C G_l)) C`` with ``Q_kl = sum_i J_i^T S_k S_l Sigma_i^-1 J_i``
(``S_k = Sigma_i^-1 D_ik``; zero for a single scale), and the test uses ``C_A`` for that side.

Beyond the expansion (``b >= k``, or its variance's denominators not positive: a jackknife over
fewer views than the components, as with 8 images for 12), there is no law for the joint
statistic: its p-value is then Bonferroni's of X's and Y's, the decision's, and said so in
``notes``; when X or Y alone is beyond it too, compare raises InputError.

The covariances. From a :class:`~handeye.result.Calibration` of ``auto`` (from poses, with
the robot's link model, or from images): its own 12 x 12 covariance of (X, Y) of the kind it
reports, with every share it carries (``uncertainty.joint``: the linearised covariance, the
jackknife or the sandwich with their correlations between X and Y, and the link errors' or the
intrinsics' share), whose blocks are the reported ``covariance_X`` and ``covariance_Y``. A
calibration without that record (one camera of several) gets the inverse information at the
estimate (:func:`handeye.estimation.likelihood.information`, the true poses marginalised), its
blocks taken to the reported ones by a congruence ``C' = A C A^T`` (``A = blockdiag(A_X,
A_Y)``, ``A_b = R_b^{1/2} L_b^{-1/2}``). From a result file: its ``covariance`` (12 x 12,
written by ``handeye calibrate``), else the per-axis 1-sigma ``std_rotation_deg`` and
``std_translation_mm`` alone (no correlations: the test is then approximate, and said so in
``notes``).

Two calibrations of one arm with its chain (joint readings, ``robot_model="auto"`` or
``"links"``: both record a :class:`~handeye.records.LinkBias`, in a file the ``covariance``'s
``link_errors``). Their (X, Y) move with the arm's true link errors ``e``, the same in both, by
``B_a e`` and ``B_b e`` (for the link model the prior's shrinkage ``-(S^-1)_xE P_E``, for the
poses as reported the fit's sensitivity ``G``), so the covariance of the difference is

.. math::
    C_d = N_a + N_b + (B_a - B_b) \Sigma_E (B_a - B_b)^T,

``N`` each one's noise part (for the link model ``S^-1 F S^-1``, the linearised covariance
without the prior's part, with its camera levels' perturbations in the law; not its floored
sandwich, whose floor keeps the sandwich's upward scatter over 20 poses and 42 parameters and
drops the rest) and ``Sigma_E`` the mean of their priors' covariances.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.geometry import tangent_difference
from handeye.records import LinkBias
from handeye.result import Calibration

__all__ = [
    "COVARIANCE_PARAMETERS",
    "Change",
    "Comparison",
    "compare",
    "covariance_12",
    "covariance_dict",
]

Array = NDArray[np.float64]

#: The order of the 12 parameters of a ``covariance`` matrix (radians, metres).
COVARIANCE_PARAMETERS = (
    "X.rx", "X.ry", "X.rz", "X.tx", "X.ty", "X.tz",
    "Y.rx", "Y.ry", "Y.rz", "Y.tx", "Y.ty", "Y.tz",
)  # fmt: skip


@dataclass(frozen=True)
class _Side:
    """What :func:`compare` needs of one calibration."""

    name: str
    setup: str
    X: Array
    Y: Array
    frames: tuple[tuple[str, str], tuple[str, str]]
    covariance: Array  # (12, 12), NaN rows/columns for undetermined components
    full: bool  # correlations known
    # the covariance's own uncertainty (module docstring): Delta = sum_j xi_j E_j, and the
    # Wishart degrees of freedom of a jackknife (inf: none)
    perturbations: Array = field(default_factory=lambda: np.zeros((0, 12, 12)))
    dof: float = float("inf")
    links: bool = False  # X and Y of the robot's link model
    bias: LinkBias | None = None  # what another calibration of the same arm shares


@dataclass(frozen=True)
class Change:
    """The change of one transform (or of both, ``which="X and Y"``): its rotation (degrees) and
    translation (millimetres, the vector and its norm), the chi-square ``statistic`` over its
    ``dof`` determined components, the ``p_value`` and the equivalent normal deviate
    ``sigma`` (two-sided). With estimated covariances the law of the statistic is ``scale *
    dof * F(dof, denominator_dof)`` (module docstring); ``denominator_dof`` is ``inf`` (the
    chi-square law, ``scale`` 1) when both covariances are known."""

    which: str
    rotation_deg: float
    translation_mm: float
    translation_mm_xyz: tuple[float, float, float]
    statistic: float
    dof: int
    p_value: float
    sigma: float
    denominator_dof: float = float("inf")
    scale: float = 1.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "rotation_deg": self.rotation_deg,
            "translation_mm": self.translation_mm,
            "translation_mm_xyz": list(self.translation_mm_xyz),
            "statistic": self.statistic,
            "dof": self.dof,
            "p_value": self.p_value,
            "sigma": self.sigma,
            "law": {
                "denominator_dof": None
                if not np.isfinite(self.denominator_dof)
                else float(self.denominator_dof),
                "scale": self.scale if np.isfinite(self.scale) else None,
            },
        }


@dataclass(frozen=True)
class Comparison:
    """The result of :func:`compare`: the joint test over X and Y (``total``), each transform's
    own (``X``, ``Y``: "only it changed"), the level ``alpha``, whether the rig ``moved`` (the
    decision's ``p_value < alpha``: Bonferroni's of X's and Y's, module docstring), which
    transform holds the camera, and ``notes`` (approximations made)."""

    setup: str
    total: Change
    X: Change
    Y: Change
    alpha: float
    camera: str
    notes: tuple[str, ...] = field(default_factory=tuple)
    p_value: float = float("nan")  # the decision's: min(1, 2 min(p_X, p_Y)), module docstring

    @property
    def moved(self) -> bool:
        return bool(self.p_value < self.alpha)

    def summary(self) -> str:
        """One line: what moved, by how much, how many sigma, the verdict."""
        other = "Y" if self.camera == "X" else "X"
        parts = []
        for key, what in ((self.camera, "camera"), (other, "target")):
            c: Change = getattr(self, key)
            parts.append(
                f"the {what} ({key}) moved by {c.translation_mm:.2f} mm and "
                f"{c.rotation_deg:.3f} deg, {c.sigma:.1f} sigma (p = {c.p_value:.2g})"
            )
        t = self.total
        law = f", F law with {t.denominator_dof:.0f}" if np.isfinite(t.denominator_dof) else ""
        joint = f"jointly chi2 = {t.statistic:.1f}, {t.dof} dof{law}, p = {t.p_value:.2g}"
        figures = f"p = {self.p_value:.2g}, the smaller p doubled; {joint}"
        verdict = (
            f"MOVED: the difference exceeds the uncertainties ({figures}; {self.alpha:g} asked)"
            if self.moved
            else f"same rig: the difference is within the uncertainties ({figures})"
        )
        return "; ".join(parts) + ". " + verdict

    def to_dict(self) -> dict[str, Any]:
        return {
            "setup": self.setup,
            "moved": self.moved,
            "p_value": self.p_value,
            "sigma": _sigma(self.p_value),
            "alpha": self.alpha,
            "camera": self.camera,
            "total": self.total.to_dict(),
            "X": self.X.to_dict(),
            "Y": self.Y.to_dict(),
            "notes": list(self.notes),
        }


# --------------------------------------------------------------------------------------------
# the covariances


def _sqrt_psd(C: Array, inverse: bool = False) -> Array:
    """Symmetric square root of a PSD matrix (or the pseudo-inverse of it)."""
    w, V = np.linalg.eigh(0.5 * (C + C.T))
    keep = w > 1e-12 * max(float(w[-1]), 1e-300)
    r = np.where(keep, np.sqrt(np.where(keep, w, 1.0)), 0.0)
    if inverse:
        r = np.where(keep, 1.0 / np.where(keep, r, 1.0), 0.0)
    return np.asarray((V * r) @ V.T, dtype=np.float64)


def _pose_level(calibration: Any) -> Calibration | None:
    """The :class:`Calibration` of a result: itself, or an image calibration's pose-level part."""
    if isinstance(calibration, Calibration):
        return calibration
    inner = getattr(calibration, "calibration", None)
    return inner if isinstance(inner, Calibration) else None


def _congruent(L: Array, cx: Array, cy: Array) -> Array:
    """``A L A^T`` with ``A = blockdiag(R_X^1/2 L_X^-1/2, R_Y^1/2 L_Y^-1/2)``: the joint ``L``
    taken to the reported blocks ``cx``, ``cy`` (NaN where undetermined)."""
    reported = np.zeros((12, 12))
    reported[:6, :6], reported[6:, 6:] = cx, cy
    bad = np.isnan(np.diag(reported))
    A = np.zeros((12, 12))
    for b in (slice(0, 6), slice(6, 12)):
        R_b = np.where(np.isnan(reported[b, b]), 0.0, reported[b, b])
        A[b, b] = _sqrt_psd(R_b) @ _sqrt_psd(L[b, b], inverse=True)
    return np.asarray(A @ L @ A.T + _nan_rows(bad), dtype=np.float64)


def covariance_12(calibration: Any) -> tuple[Array, bool]:
    """The 12 x 12 covariance of (X, Y) of a calibration (module docstring) and whether its
    correlations between X and Y are known (False: block-diagonal from ``covariance_X`` and
    ``covariance_Y``). NaN marks the undetermined components. For a calibration from images the
    correlations are those of the refinement on the corners (its joint covariance).

    Raises
    ------
    InputError
        When the calibration has no uncertainty (a closed-form method).
    """
    from handeye.estimation.engine import covariance_of
    from handeye.estimation.likelihood import information

    cx, cy = calibration.covariance_X, calibration.covariance_Y
    if cx is None or cy is None:
        raise InputError(
            f"a calibration of method {calibration.method!r} has no uncertainty; compare needs "
            "the covariance of X and Y: calibrate with method 'auto'"
        )
    reported = np.zeros((12, 12))
    reported[:6, :6], reported[6:, 6:] = cx, cy
    bad = np.isnan(np.diag(reported))
    cal = _pose_level(calibration)
    joint = cal.uncertainty.joint if cal is not None and cal.uncertainty is not None else None
    if joint is not None:  # the result's own (12, 12), of the kind it reports
        return np.where(bad[:, None] | bad[None, :], np.nan, joint), True
    if cal is None or cal.T_base_gripper is None or cal.T_cam_target is None or cal.noise is None:
        return np.where(np.isnan(reported), 0.0, reported) + _nan_rows(bad), False
    keep = cal.inliers
    G, C = cal.T_base_gripper[keep], cal.T_cam_target[keep]
    L = covariance_of(information(G, C, cal.X, cal.Y, setup=cal.setup, noise=cal.noise.model))
    return _congruent(L, cx, cy), True


def _link_model(cal: Calibration) -> bool:
    """Whether X and Y are those of the robot's link model (:mod:`handeye.robot_model`): its
    covariance is its own fit's, not the pose likelihood's, whose correlations and noise levels
    do not apply."""
    return cal.robot_model is not None and cal.robot_model.chosen == "links"


def _nan_rows(bad: NDArray[np.bool_]) -> Array:
    """Zeros, with NaN on the rows and columns of the undetermined components."""
    out = np.zeros((12, 12))
    out[bad, :] = np.nan
    out[:, bad] = np.nan
    return out


class NoiseSensitivity(NamedTuple):
    """What :func:`noise_information` returns: the variance components ``p`` (3,), ``G``
    (3, 12, 12), ``Q`` (3, 3, 12, 12) and the REML ``information`` (3, 3) of ``p``."""

    p: Array
    G: Array
    Q: Array
    information: Array


def noise_information(
    T_base_gripper: Array, T_cam_target: Array, X: Array, Y: Array, *, setup: str, noise: Any
) -> NoiseSensitivity:
    r"""What the covariance of (X, Y) owes to the estimated noise levels (module docstring).

    For the variance components ``p = (sigma_robot,rot^2, sigma_camera,rot^2, sigma_trans^2)`` of
    the chain model (:mod:`handeye.estimation.noise`), with ``Sigma_i = sum_k p_k D_ik``:

    .. math::
        F = \sum_i J_i^T \Sigma_i^{-1} J_i, \quad
        G_k = \sum_i J_i^T \Sigma_i^{-1} D_{ik} \Sigma_i^{-1} J_i, \quad
        I_{kl} = \tfrac12 \mathrm{tr}(P D_k P D_l),

    ``P = Sigma^-1 - Sigma^-1 J F^+ J^T Sigma^-1`` the REML residual projector (summed pose by
    pose: ``tr(P D_k P D_l) = sum_i tr(S_k S_l) - 2 tr(F^+ sum_i J_i^T S_k S_l Sigma_i^-1 J_i)
    + tr(F^+ G_k F^+ G_l)`` with ``S_k = Sigma_i^-1 D_ik``).

    Returns ``p`` (3,), ``G`` (3, 12, 12) (``dC/dp_k = C G_k C`` for ``C = F^-1``), ``Q_kl =
    sum_i J_i^T S_k S_l Sigma_i^-1 J_i`` (3, 3, 12, 12) and the REML information ``I`` (3, 3) of
    ``p`` (the inverse of the estimates' covariance ``W``).
    """
    from handeye.estimation.engine import covariance_of
    from handeye.estimation.likelihood import chain_residual_model

    _, A, _, J = chain_residual_model(T_base_gripper, T_cam_target, X, Y, setup)
    s = noise.as_array()
    p = np.array([s[0] ** 2, s[2] ** 2, s[1] ** 2 + s[3] ** 2])
    D = np.zeros((3, len(A), 6, 6))
    D[0] = A @ np.swapaxes(A, -1, -2)
    D[1, :, 0:3, 0:3] = np.eye(3)
    D[2, :, 3:6, 3:6] = np.eye(3)
    Sigma_inv = np.linalg.inv(np.einsum("k,knij->nij", p, D))
    S = Sigma_inv[None] @ D  # (3, n, 6, 6): Sigma^-1 D_k
    SiJ = Sigma_inv @ J  # (n, 6, 12)
    F_inv = covariance_of(np.einsum("nji,njk->ik", J, SiJ))
    G = np.einsum("nji,knjl,nlm->kim", J, S, SiJ, optimize=True)  # J^T S_k Sigma^-1 J
    SS = np.einsum("knij,lnjm->klnim", S, S)  # S_k S_l
    Q = np.einsum("nja,klnjm,nmb->klab", J, SS, SiJ, optimize=True)  # J^T S_k S_l Sigma^-1 J
    first = np.einsum("klnii->kl", SS)
    middle = np.einsum("ab,klba->kl", F_inv, Q)
    last = np.einsum("ab,kbc,cd,lda->kl", F_inv, G, F_inv, G, optimize=True)
    info = 0.5 * (first - 2.0 * middle + last)
    return NoiseSensitivity(p, G, Q, 0.5 * (info + info.T))


def _noise_terms(calibration: Any, C: Array) -> tuple[Array, Array]:
    """The perturbations ``E_j`` (m, 12, 12) of the reported covariance ``C`` owed to noise levels
    estimated from the poses, and Kenward and Roger's adjustment ``2 Lambda`` (12, 12) of ``C``
    (module docstring), both of its linearised part (the inverse information, which the noise
    levels weigh; not a share it carries, such as the link errors'); none ((0, 12, 12), zeros)
    when the levels were given, the result reports a jackknife, or it is not a pose calibration
    with its poses."""
    none = np.zeros((0, 12, 12)), np.zeros((12, 12))
    cal = calibration if isinstance(calibration, Calibration) else None
    if cal is None or cal.noise is None or cal.noise.source != "estimated" or _link_model(cal):
        return none
    if cal.uncertainty is not None and cal.uncertainty.kind != "linearised":
        return none
    if cal.T_base_gripper is None or cal.T_cam_target is None:
        return none
    keep = cal.inliers
    G_poses, C_poses = cal.T_base_gripper[keep], cal.T_cam_target[keep]
    ns = noise_information(G_poses, C_poses, cal.X, cal.Y, setup=cal.setup, noise=cal.noise.model)
    w, V = np.linalg.eigh(ns.information)
    ok = w > 1e-12 * max(float(w[-1]), 1e-300)
    W_half = V[:, ok] / np.sqrt(w[ok])  # W = Cov(p_hat) = W_half W_half^T
    if cal.uncertainty is not None and cal.uncertainty.linearised is not None:
        C = cal.uncertainty.linearised
    C0 = np.where(np.isnan(C), 0.0, C)
    dC = np.einsum("ij,kjl,lm->kim", C0, ns.G, C0)  # dC/dp_k = C G_k C
    E = np.einsum("kim,kj->jim", dC, W_half)
    W = W_half @ W_half.T
    inner = np.einsum("kl,klab->ab", W, ns.Q) - np.einsum(
        "kl,kab,bc,lcd->ad", W, ns.G, C0, ns.G, optimize=True
    )
    Lam = C0 @ (0.5 * (inner + inner.T)) @ C0
    bad = np.isnan(np.diag(C))
    adjustment = np.where(bad[:, None] | bad[None, :], 0.0, 2.0 * Lam)
    return np.asarray(E, dtype=np.float64), np.asarray(adjustment, dtype=np.float64)


def _jackknife_dof(calibration: Any) -> float:
    """``n - 1`` for a covariance that is a sum over ``n`` views (a jackknife, or the link
    model's sandwich of their influences: the same Wishart form), else ``inf``."""
    cal = _pose_level(calibration)
    u = cal.uncertainty if cal is not None else None
    if u is not None and u.kind in ("jackknife", "sandwich") and u.n > 1:
        return float(u.n - 1)
    return float("inf")


def _listed(M: Array) -> list[list[float | None]]:
    return [[None if np.isnan(v) else float(v) for v in row] for row in M]


def covariance_dict(calibration: Any) -> dict[str, Any]:
    """The ``covariance`` key of a result file (written by ``handeye calibrate``): the 12 x 12
    covariance of (X, Y) of :func:`covariance_12` in radians and metres, the parameters' order,
    whether the correlations between X and Y are known, and the covariance's own uncertainty
    (module docstring): ``perturbations`` (the ``E_j``, owed to estimated noise levels), the
    ``adjustment`` ``2 Lambda`` the test adds to ``matrix``, and ``dof`` (of a jackknife; null
    otherwise). ``{}`` when there is no uncertainty (a closed
    form) or the value is not a calibration."""
    if _pose_level(calibration) is None or calibration.covariance_X is None:
        return {}
    C, full = covariance_12(calibration)
    u = _pose_level(calibration).uncertainty  # type: ignore[union-attr]
    dof = _jackknife_dof(calibration)
    E, adjustment = _noise_terms(calibration, C)
    record = _pose_level(calibration).robot_model  # type: ignore[union-attr]
    bias = record.bias if record is not None else None
    shared = (
        {}
        if bias is None
        else {
            "link_errors": {
                "chain": bias.chain,
                "noise": _listed(bias.noise),
                "sensitivity": _listed(bias.sensitivity),
                "prior": _listed(bias.prior),
                "perturbations": [_listed(M) for M in bias.perturbations],
            }
        }
    )
    return {
        "covariance": {
            "parameters": list(COVARIANCE_PARAMETERS),
            "units": "rad, m",
            "kind": u.kind if u is not None else None,
            "correlations": "full" if full else "within X and within Y",
            "matrix": _listed(C),
            "perturbations": [_listed(M) for M in E],
            "adjustment": _listed(adjustment),
            "dof": None if np.isinf(dof) else dof,
            **shared,
        }
    }


# --------------------------------------------------------------------------------------------
# the two sides


def _side(value: Any, name: str) -> _Side:
    cal = _pose_level(value)
    if cal is not None:  # a Calibration, or an image calibration (its own covariance)
        C, full = covariance_12(value)
        frames = (cal.frames.of_X(cal.setup), cal.frames.of_Y(cal.setup))
        (E, adjustment), dof = _noise_terms(value, C), _jackknife_dof(value)
        links = _link_model(cal)
        bias = cal.robot_model.bias if cal.robot_model is not None else None
        if bias is not None:
            bias = replace(bias, noise=bias.noise + adjustment)
        return _Side(
            name, cal.setup, value.X, value.Y, frames, C + adjustment, full, E, dof, links, bias
        )
    if isinstance(value, Mapping):
        return _side_from_dict(value, name)
    raise InputError(
        f"{name}: expected a Calibration or a result (dict); got {type(value).__name__}"
    )


def _matrix(value: Any, shape: tuple[int, int], where: str) -> Array:
    try:
        arr = np.array(
            [[np.nan if v is None else float(v) for v in row] for row in value], dtype=np.float64
        )
    except (TypeError, ValueError):
        raise InputError(f"{where}: expected a {shape[0]}x{shape[1]} list of numbers") from None
    if arr.shape != shape:
        raise InputError(f"{where}: expected a {shape[0]}x{shape[1]} matrix; got {arr.shape}")
    return arr


def _transform(d: Mapping[str, Any], key: str, name: str) -> tuple[Array, tuple[str, str]]:
    from handeye.validation import check_transforms

    part = d.get(key)
    if not isinstance(part, Mapping) or "matrix" not in part:
        raise InputError(f"{name}: not a handeye result (no '{key}.matrix')")
    T = _matrix(part["matrix"], (4, 4), f"{name}: {key}.matrix")
    check_transforms(T[None], f"{name}: {key}.matrix")
    return T, (str(part.get("parent", "?")), str(part.get("child", "?")))


def _diagonal(part: Mapping[str, Any], key: str, name: str) -> Array:
    rot, trans = part.get("std_rotation_deg"), part.get("std_translation_mm")
    if rot is None or trans is None:
        raise InputError(
            f"{name}: {key} has no uncertainty (std_rotation_deg/std_translation_mm are null: "
            "a closed-form method); compare needs the uncertainty of X and Y: calibrate with "
            "method 'auto'"
        )
    values: list[float] = []
    for v, unit in ((rot, np.pi / 180.0), (trans, 1e-3)):
        if not isinstance(v, list) or len(v) != 3:
            raise InputError(f"{name}: {key} 1-sigma must be lists of 3 numbers")
        values.extend(np.nan if x is None else float(x) * unit for x in v)
    return np.diag(np.square(np.array(values)))


def _bias_from_dict(part: Any, name: str) -> LinkBias | None:
    """The ``covariance.link_errors`` of a result file (:func:`covariance_dict`), or None."""
    if part is None:
        return None
    where = f"{name}: covariance.link_errors"
    if not isinstance(part, Mapping) or not {"chain", "noise", "sensitivity", "prior"} <= set(part):
        raise InputError(f"{where}: expected 'chain', 'noise', 'sensitivity' and 'prior'")
    sensitivity = part["sensitivity"]
    m = len(sensitivity[0]) if isinstance(sensitivity, list) and sensitivity else 0
    if not isinstance(sensitivity, list) or m == 0:
        raise InputError(f"{where}.sensitivity: expected a 12xm list of numbers")
    E = [
        _matrix(M, (12, 12), f"{where}.perturbations[{j}]")
        for j, M in enumerate(part.get("perturbations") or [])
    ]
    return LinkBias(
        str(part["chain"]),
        _matrix(sensitivity, (12, m), f"{where}.sensitivity"),
        _matrix(part["prior"], (m, m), f"{where}.prior"),
        _matrix(part["noise"], (12, 12), f"{where}.noise"),
        np.array(E).reshape(-1, 12, 12),
    )


def _side_from_dict(d: Mapping[str, Any], name: str) -> _Side:
    setup = d.get("setup")
    if setup not in ("eye-in-hand", "eye-to-hand"):
        raise InputError(f"{name}: not a handeye result (setup is {setup!r})")
    X, fx = _transform(d, "X", name)
    Y, fy = _transform(d, "Y", name)
    record = d.get("robot_model")
    links = isinstance(record, Mapping) and record.get("chosen") == "links"
    cov = d.get("covariance")
    if isinstance(cov, Mapping) and "matrix" in cov:
        C = _matrix(cov["matrix"], (12, 12), f"{name}: covariance.matrix")
        full = cov.get("correlations", "full") == "full"
        E = np.array(
            [
                _matrix(M, (12, 12), f"{name}: covariance.perturbations[{j}]")
                for j, M in enumerate(cov.get("perturbations") or [])
            ]
        ).reshape(-1, 12, 12)
        dof = cov.get("dof")
        if dof is not None and not (isinstance(dof, (int, float)) and dof > 0):
            raise InputError(f"{name}: covariance.dof must be a positive number; got {dof!r}")
        E = np.where(np.isnan(E), 0.0, E)
        adjustment = np.zeros((12, 12))
        if cov.get("adjustment") is not None:
            adjustment = _matrix(cov["adjustment"], (12, 12), f"{name}: covariance.adjustment")
            adjustment = np.where(np.isnan(adjustment), 0.0, adjustment)
        C = C + adjustment
        dof = float("inf") if dof is None else dof
        bias = _bias_from_dict(cov.get("link_errors"), name)
        if bias is not None:
            bias = replace(bias, noise=bias.noise + adjustment)
        return _Side(name, str(setup), X, Y, (fx, fy), C, full, E, dof, links, bias)
    else:
        C = np.zeros((12, 12))
        C[:6, :6] = _diagonal(d["X"], "X", name)
        C[6:, 6:] = _diagonal(d["Y"], "Y", name)
        bad = np.isnan(np.diag(C))
        C = np.where(np.isnan(C), 0.0, C) + _nan_rows(bad)
        full = False
    return _Side(name, str(setup), X, Y, (fx, fy), C, full, links=links)


# --------------------------------------------------------------------------------------------
# the test


def _moments(B: Array, sides: tuple[_Side, ...], sub: Any) -> tuple[float, float]:
    """``a = E[(tr D)^2]`` and ``b = E[tr D^2]`` of the whitened error ``D`` of the summed
    covariance (module docstring), ``B`` the whitening (``B^T C B = I``) and ``sub`` the
    restriction of a (12, 12) matrix to the tested components."""
    a = b = 0.0
    for side in sides:
        for E in side.perturbations:
            P = B.T @ sub(E) @ B
            a += float(np.trace(P)) ** 2
            b += float(np.sum(P * P))
        if np.isfinite(side.dof):
            Q = B.T @ sub(np.where(np.isnan(side.covariance), 0.0, side.covariance)) @ B
            q2 = float(np.sum(Q * Q))
            a += 2.0 * q2 / side.dof
            b += (float(np.trace(Q)) ** 2 + q2) / side.dof
    return a, b


def _law(k: int, a: float, b: float) -> tuple[float, float]:
    """``(m, lambda)`` of ``T ~ lambda k F(k, m)`` from ``a = E[(tr D)^2]`` and ``b = E[tr D^2]``
    (module docstring): Kenward and Roger's moment match, exact for Hotelling's T^2 and for a
    scalar variance's F; ``m = inf`` (the chi-square law) when there is no uncertainty."""
    if b <= 1e-12 * k:
        return float("inf"), 1.0
    B = (a + 6.0 * b) / (2.0 * k)
    g = ((k + 1.0) * a - (k + 4.0) * b) / ((k + 2.0) * b)
    den = 3.0 * k + 2.0 * (1.0 - g)
    c1, c2, c3 = g / den, (k - g) / den, (k + 2.0 - g) / den
    if b >= k or c2 * B >= 1.0 or c3 * B >= 1.0:  # beyond the expansion: no law (NaN)
        return float("nan"), float("nan")
    mean = 1.0 / (1.0 - b / k)
    var = 2.0 / k * (1.0 + c1 * B) / ((1.0 - c2 * B) ** 2 * (1.0 - c3 * B))
    rho = var / (2.0 * mean**2)
    if k * rho - 1.0 <= 1e-12:
        return float("inf"), mean
    m = 4.0 + (k + 2.0) / (k * rho - 1.0)
    return m, mean * (m - 2.0) / m


def _sigma(p: float) -> float:
    """The two-sided normal deviate of a p-value."""
    from scipy import stats

    return float(stats.norm.isf(p / 2.0)) if p > 0 else float("inf")


def _whitening(C: Array, tested: NDArray[np.bool_]) -> Array:
    """``B`` (k, r) with ``B^T C B = I_r`` and ``T = |B^T d|^2`` the likelihood-ratio statistic
    of "only the ``tested`` components changed" (module docstring): ``B = C^+ E (E^T C^+
    E)^{-1/2}`` (on its range), ``E`` selecting them; all tested gives ``T = d^T C^+ d``."""
    s = np.sqrt(np.maximum(np.diag(C), 1e-300))
    w, V = np.linalg.eigh(C / np.outer(s, s))
    keep = w > 1e-9 * max(float(w[-1]), 1e-300)
    if tested.all():
        return V[:, keep] / np.sqrt(w[keep]) / s[:, None]
    inverse = (V[:, keep] / w[keep]) @ V[:, keep].T  # of the normalised C
    wm, Vm = np.linalg.eigh(inverse[np.ix_(tested, tested)])
    kept = wm > 1e-9 * max(float(wm[-1]), 1e-300)
    return inverse[:, tested] @ (Vm[:, kept] / np.sqrt(wm[kept])) / s[:, None]


def _terms(a: _Side, b: _Side) -> tuple[_Side, ...]:
    r"""The terms of the covariance of the difference of two calibrations: each one's own; or,
    when both carry the bias of one arm's link errors (:class:`~handeye.records.LinkBias`, the
    same chain), each one's noise part and the term of their biases, ``(B_a - B_b) Sigma
    (B_a - B_b)^T`` (``Sigma`` the mean of their priors): the arm's errors are the same in both,
    so the part of each interval they account for cancels where the two sensitivities agree."""
    ba, bb = a.bias, b.bias
    if ba is None or bb is None or ba.chain != bb.chain:
        return a, b
    if ba.sensitivity.shape != bb.sensitivity.shape:  # not the same chain after all
        return a, b
    D = ba.sensitivity - bb.sensitivity
    bad = np.isnan(np.diag(a.covariance)) | np.isnan(np.diag(b.covariance))
    common = D @ (0.5 * (ba.prior + bb.prior)) @ D.T + _nan_rows(bad)
    arm = _Side("the arm's link errors", a.setup, a.X, a.Y, a.frames, common, True)

    def noise(side: _Side, bias: LinkBias) -> _Side:  # a link model's: linearised, not a sum
        dof = float("inf") if side.links else side.dof
        E = np.concatenate([side.perturbations, bias.perturbations])
        return replace(side, covariance=bias.noise, perturbations=E, dof=dof)

    return noise(a, ba), noise(b, bb), arm


def _change(
    which: str, d: Array, sides: tuple[_Side, ...], index: slice, others_free: bool = False
) -> Change:
    """The test of the ``index`` components: "only they changed", or with ``others_free`` (the
    other transform moved) on their own block alone, ``d_X^T C_XX^-1 d_X``; ``sides`` the terms
    of the covariance of the difference (:func:`_terms`)."""
    from scipy import stats

    C = np.sum([side.covariance for side in sides], axis=0)
    tested = np.zeros(12, dtype=bool)
    tested[index] = True
    ok = ~np.isnan(np.diag(C)) & (tested if others_free else True)
    m, lam = float("inf"), 1.0
    if (ok & tested).any():
        B = _whitening(C[np.ix_(ok, ok)], tested[ok])
        z = B.T @ d[ok]
        statistic, dof = float(np.sum(z**2)), B.shape[1]
        m, lam = _law(dof, *_moments(B, sides, lambda M: M[np.ix_(ok, ok)]))
    else:
        statistic, dof = 0.0, 0
    if not dof:
        p = 1.0
    elif np.isnan(m):
        p = float("nan")
    elif np.isinf(m):
        p = float(stats.chi2.sf(statistic / lam, dof))
    else:
        p = float(stats.f.sf(statistic / (lam * dof), dof, m))
    full = d[index]
    rot = [full[i : i + 3] for i in range(0, len(full), 6)]
    trans = [full[i + 3 : i + 6] for i in range(0, len(full), 6)]
    t = trans[0] if len(trans) == 1 else np.zeros(3)
    return Change(
        which=which,
        rotation_deg=float(np.degrees(max(np.linalg.norm(r) for r in rot))),
        translation_mm=float(1e3 * max(np.linalg.norm(v) for v in trans)),
        translation_mm_xyz=(float(1e3 * t[0]), float(1e3 * t[1]), float(1e3 * t[2])),
        statistic=statistic,
        dof=dof,
        p_value=p,
        sigma=_sigma(p),
        denominator_dof=m,
        scale=lam,
    )


def _check_same_rig(a: _Side, b: _Side) -> None:
    if a.setup != b.setup:
        raise InputError(
            f"{a.name} is {a.setup} and {b.name} is {b.setup}: not calibrations of the same rig"
        )
    if a.frames != b.frames:
        raise InputError(
            f"{a.name} and {b.name} name different frames (X {a.frames[0]} vs {b.frames[0]}, "
            f"Y {a.frames[1]} vs {b.frames[1]}): not calibrations of the same rig"
        )


def compare(
    old: Calibration | Mapping[str, Any],
    new: Calibration | Mapping[str, Any],
    *,
    alpha: float = 0.05,
) -> Comparison:
    r"""Whether a rig changed between two calibrations of it (module docstring).

    Parameters
    ----------
    old, new:
        :class:`~handeye.result.Calibration` objects (of ``auto``: they carry their
        uncertainty), or results read back from JSON/YAML (dicts of the JSON contract).
    alpha:
        The level of the test: the rig is said to have moved when ``p < alpha``.

    Returns
    -------
    Comparison
        ``moved``, the joint test and each transform's change (rotation in degrees,
        translation in millimetres, chi-square, p-value, sigma).

    Raises
    ------
    InputError
        For values that are not results, results without uncertainty, different setups or
        frame names.

    Examples
    --------
    >>> import handeye
    >>> from handeye.sim import simulate
    >>> d = simulate(24, rng=0)
    >>> old = handeye.calibrate(d.T_base_gripper[:12], d.T_cam_target[:12])
    >>> new = handeye.calibrate(d.T_base_gripper[12:], d.T_cam_target[12:])
    >>> handeye.compare(old, new).moved
    False
    """
    if not (0.0 < alpha < 1.0):
        raise InputError(f"alpha must be between 0 and 1; got {alpha}")
    a, b = _side(old, "OLD"), _side(new, "NEW")
    _check_same_rig(a, b)
    d = tangent_difference(np.stack([b.X, b.Y]), np.stack([a.X, a.Y])).ravel()
    sides = _terms(a, b)
    C = np.sum([side.covariance for side in sides], axis=0)
    notes = []
    for side in (a, b):
        if not side.full:
            notes.append(
                f"{side.name}: no correlations between X and Y (or between the axes) known; "
                "the test is approximate"
            )
    if len(sides) > 2:
        notes.append(
            "both are calibrated with the arm's chain: the part of their intervals owed to its "
            "link errors, the same in both, is taken out of the covariance of the difference "
            "where their sensitivities to them agree"
        )
    elif a.links and b.links:
        notes.append(
            "both are the robot's link model, without the part of their intervals that the arm's "
            "link errors account for (results written before it was recorded): the test is "
            "conservative (1% false alarms at the 5% level: docs/benchmarks.md, 'Compare')"
        )
    undetermined = [COVARIANCE_PARAMETERS[i] for i in np.flatnonzero(np.isnan(np.diag(C)))]
    if undetermined:
        notes.append(f"left out (not determined by the motions): {', '.join(undetermined)}")
    total = _change("X and Y", d, sides, slice(0, 12))
    X, Y = _change("X", d, sides, slice(0, 6)), _change("Y", d, sides, slice(6, 12))
    if np.isnan(X.p_value) or np.isnan(Y.p_value):
        raise InputError(
            "the covariances are too uncertain for a test (a jackknife over too few views): "
            "calibrate on more poses or images"
        )
    p = min(1.0, 2.0 * min(X.p_value, Y.p_value))
    if np.isnan(total.p_value):
        total = replace(total, p_value=p, sigma=_sigma(p))
        notes.append(
            "the covariances are too uncertain (a jackknife over few views) for the joint law "
            "of 12 components: the joint p-value is Bonferroni's of X's and Y's"
        )
    if p < alpha and X.p_value <= Y.p_value:  # X moved: Y tested with X's change free
        Y = _change("Y", d, sides, slice(6, 12), others_free=True)
        notes.append("Y tested on its own components, X's change left free")
    elif p < alpha:
        X = _change("X", d, sides, slice(0, 6), others_free=True)
        notes.append("X tested on its own components, Y's change left free")
    return Comparison(
        setup=a.setup,
        total=total,
        X=X,
        Y=Y,
        alpha=float(alpha),
        camera="X" if a.setup == "eye-in-hand" else "Y",
        notes=tuple(notes),
        p_value=p,
    )
