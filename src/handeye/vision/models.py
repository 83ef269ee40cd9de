r"""The corner model of a calibration from images, chosen per data set by held-out prediction,
and the tests of whether it fits.

**Candidates** (:func:`candidates`): the robot held exact or its poses noisy measurements with
levels estimated jointly (``robot_noise``), the board scale held at 1 or estimated (``scale``: a
printed board or a square size a few percent off, equivalently the camera's translations), and
the intrinsics held or refined (when calibrated from these images). They are ordered by their
freedom (the robot's 6 per image, then the intrinsics, then the scale).

**Choice** (:func:`choose_model`): each candidate is fitted on all images (warm-started from a
fitted neighbour, iterations capped), and each image is predicted through the chain with its
MEASURED robot pose by the fit without it, to one Gauss-Newton step
(:func:`~handeye.estimation.reprojection.leave_one_image_out`). The held-out sum of squares of
image v is ``e_v``; a candidate with more freedom replaces the current choice only when it
predicts better by more than the standard error of the difference (the one-standard-error rule),
``sum_v (e_v' - e_v) < -sqrt(n var_v(e_v' - e_v))``: held-out prediction never favours freedom
for its own sake, as the in-sample fit does. The intrinsics and the scale are chosen first with
the robot held exact; the robot's noise estimated is then tried with the chosen intrinsics and
scale (one fit of the costly model rather than four). A choice that does not fit the corners
(their scatter through the chain beyond :data:`ADEQUACY_RATIO_BOUND` times the PnP sigma plus
the robot's noise in pixels) gives way to the simplest candidate that fits them and predicts
the held-out images as well (not worse by more than the standard error of the difference): an
image's held-out error carries its own robot pose's error whatever the model, so on a real arm
the held-out figures hardly tell the robot held exact from the robot estimated, while only the
latter explains the corners.

**Adequacy** (:func:`corner_adequacy`, :class:`~handeye.vision.result.CornerAdequacy`): the
chain's corner errors against the model's prediction, with the images' own PnP poses as the
measure of the pixel noise; and (:func:`image_uncertainty`) the jackknife over images against the
linearised covariance (:func:`~handeye.estimation.uncertainty.adequacy_statistic`). The result
carries the linearised covariance while the latter is within :func:`image_adequacy_bound`, else
the jackknife over images floored at the linearised covariance (:func:`floored_jackknife`).
The jackknife holds the choice too: an image without which the rule chooses another candidate
(the rule on the other images' held-out errors) moves X and Y to that candidate's fit, so a
choice that one image tips shows in the reported 1-sigma (:func:`choose_model`).

**The intrinsics' share** (:func:`intrinsics_share`): a chosen model that HOLDS intrinsics
calibrated from the same images adds their uncertainty, ``C += G_K C_K G_K^T``, to whichever
covariance the result reports (linearised or jackknife: the jackknife over images holds the
intrinsics at the calibration of all images, so it does not contain their variation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from handeye.estimation.engine import State, jackknife_covariance
from handeye.estimation.model import Loss
from handeye.estimation.reprojection import (
    Corners,
    HeldOutImages,
    ReprojectionFit,
    intrinsics_sensitivity,
    leave_one_image_out,
    pose_reprojection,
    refine_reprojection,
)
from handeye.estimation.uncertainty import adequacy_statistic, floored_jackknife
from handeye.geometry.se3 import tangent_difference
from handeye.records import Uncertainty
from handeye.vision.intrinsics import Intrinsics
from handeye.vision.result import CornerAdequacy, IntrinsicsShare, ModelChoice

__all__ = [
    "ADEQUACY_RATIO_BOUND",
    "CV_ITERATIONS",
    "CV_MAX_CORNERS",
    "FAILED_RATIO",
    "IMAGE_ADEQUACY_TERMS",
    "MIN_CV_IMAGES",
    "Candidate",
    "candidates",
    "choose_model",
    "corner_adequacy",
    "floored_jackknife",
    "image_adequacy_bound",
    "image_uncertainty",
    "intrinsics_share",
    "pnp_sigma_px",
    "with_intrinsics_share",
]

Array = NDArray[np.float64]

#: Fewest images for the choice by cross-validation (fewer: the simplest candidate).
MIN_CV_IMAGES = 6
#: Iterations of a candidate's fit during the choice (the chosen one is then fitted to the end).
CV_ITERATIONS = 12
#: The choice runs on at most about this many corners (every k-th corner of each image): the
#: models differ by what the images share, which a subset of each image's corners shows as well.
CV_MAX_CORNERS = 3000
#: The corner model fits while the chain's corner sigma is at most this many times the predicted.
ADEQUACY_RATIO_BOUND = 1.5
#: A chain corner sigma beyond this many times the predicted (and an RMS beyond FAILED_PX) is a
#: failed fit: no robot or camera error explains it.
FAILED_RATIO = 50.0
FAILED_PX = 5.0
CV_METHOD = "leave one image out, one Gauss-Newton step from the fit on all images"


@dataclass(frozen=True)
class Candidate:
    """A corner model: the robot ``"fixed"`` or ``"estimated"``, the intrinsics refined or
    held, the board scale estimated or held at 1."""

    robot: str
    refine_intrinsics: bool
    scale: bool

    @property
    def label(self) -> str:
        """``robot fixed, intrinsics refined`` and, with the scale, ``, scale estimated``."""
        base = f"robot {self.robot}, intrinsics {'refined' if self.refine_intrinsics else 'held'}"
        return base + (", scale estimated" if self.scale else "")

    def freedom(self, n_images: int, n_intrinsics: int) -> int:
        """Free parameters beyond X and Y."""
        return (
            6 * n_images * (self.robot != "fixed")
            + n_intrinsics * self.refine_intrinsics
            + int(self.scale)
        )


def candidates(
    robot_noise: tuple[float, float] | str,
    refine_intrinsics: bool | None,
    scale: str,
    source: str,
) -> list[Candidate]:
    """The candidate models of the options: each option ``"auto"`` (or ``refine_intrinsics``
    None with intrinsics calibrated from these images) contributes both of its values."""
    robots = ("fixed", "estimated") if robot_noise == "auto" else (robot_noise,)
    if refine_intrinsics is None:
        refines = (False, True) if source == "calibrated" else (False,)
    else:
        refines = (bool(refine_intrinsics),)
    scales = {"auto": (False, True), "estimate": (True,), "fixed": (False,)}[scale]
    return [
        Candidate(r if isinstance(r, str) else "given", f, s)
        for r in robots
        for f in refines
        for s in scales
    ]


def _fit(
    c: Candidate,
    robot_noise: tuple[float, float] | str,
    data: tuple[Array, Corners, Array, Array, Array, Array, str, Loss, str],
    warm: ReprojectionFit | None,
    max_iterations: int,
) -> ReprojectionFit:
    G, corners, K, dist, X0, Y0, setup, loss, model = data
    return refine_reprojection(
        G,
        corners,
        K,
        dist,
        X0,
        Y0,
        setup=setup,
        robot_noise=robot_noise if c.robot == "given" else c.robot,
        refine_intrinsics=c.refine_intrinsics,
        estimate_scale=c.scale,
        loss=loss,
        max_iterations=max_iterations,
        warm=warm,
        model=model,
    )


def _neighbour(c: Candidate, fits: dict[Candidate, ReprojectionFit]) -> ReprojectionFit | None:
    """The fitted candidate that differs least from ``c`` (the warm start)."""
    if not fits:
        return None

    def distance(other: Candidate) -> int:
        return (
            2 * (other.robot != c.robot)
            + (other.refine_intrinsics != c.refine_intrinsics)
            + (other.scale != c.scale)
        )

    return fits[min(fits, key=distance)]


def choose_model(
    cands: list[Candidate],
    robot_noise: tuple[float, float] | str,
    data: tuple[Array, Corners, Array, Array, Array, Array, str, Loss, str],
    pnp_sigma_px: float | None = None,
) -> tuple[ReprojectionFit, HeldOutImages, Candidate, ModelChoice | None]:
    """The candidate of the one-standard-error rule on held-out images (module docstring): its
    fit (to convergence), its held-out images, the candidate, and the record of the choice (None
    with one candidate or fewer than :data:`MIN_CV_IMAGES` images: the simplest candidate).
    ``data``: the robot poses, the corners, ``K``, ``dist``, the start X and Y, the setup, the
    loss and the camera model (``"equidistant"``: the intrinsic block has 4 + 4 parameters).
    With the pixel sigma of the images' own PnP poses ``pnp_sigma_px``, a chosen model that does
    not fit the corners gives way to one that does and predicts as well
    (:func:`_prefer_fitting`)."""
    n, n_intrinsics = len(data[0]), 4 + len(data[3])
    cands = sorted(cands, key=lambda c: c.freedom(n, n_intrinsics))
    if len(cands) == 1 or n < MIN_CV_IMAGES:
        fit = _fit(cands[0], robot_noise, data, None, 50)
        return fit, leave_one_image_out(fit), cands[0], None
    corners = data[1]
    step = max(1, math.ceil(len(corners) / CV_MAX_CORNERS))
    sub = (*data[:1], _every(corners, step), *data[2:])
    fits: dict[Candidate, ReprojectionFit] = {}
    held: dict[Candidate, HeldOutImages] = {}

    def evaluate(group: list[Candidate]) -> None:
        for c in group:
            fits[c] = _fit(c, robot_noise, sub, _neighbour(c, fits), CV_ITERATIONS)
            held[c] = leave_one_image_out(fits[c])

    robots = list(dict.fromkeys(c.robot for c in cands))  # in order of freedom
    first = [c for c in cands if c.robot == robots[0]]
    evaluate(first)
    chosen, why = _one_standard_error(first, held)
    for robot in robots[1:]:  # the other robot model with the chosen intrinsics and scale
        other = Candidate(robot, chosen.refine_intrinsics, chosen.scale)
        if other in cands:
            evaluate([other])
            chosen, why = _one_standard_error([chosen, other], held, why)
    fitting = {}
    if pnp_sigma_px is not None:
        fitting = {c: _fits_the_corners(f, pnp_sigma_px) for c, f in fits.items()}
    chosen, why = _prefer_fitting(chosen, why, list(fits), held, fitting)
    method = CV_METHOD
    if step > 1:
        method += f", on every {step}th corner of each image ({len(sub[1])} of {len(corners)})"
    fit = _fit(chosen, robot_noise, data, fits[chosen], 50)  # on every corner, to the end
    full = leave_one_image_out(fit)
    rechosen = _rechosen(first, robots, held, chosen, fitting)
    record = _record(list(fits), held, chosen, why, method, rechosen)
    return fit, _with_choice(full, fits, held, chosen, rechosen), chosen, record


def _fits_the_corners(fit: ReprojectionFit, pnp_sigma_px: float) -> bool:
    """Whether the chain's corner RMS of a fit is within :data:`ADEQUACY_RATIO_BOUND` times the
    sigma its model predicts: the images' own PnP sigma plus the robot's estimated noise in
    pixels (the test of :func:`corner_adequacy`, on the corners of the choice)."""
    predicted = math.sqrt(pnp_sigma_px**2 + _robot_pixel_variance(fit))
    return fit.chain_rms_px <= ADEQUACY_RATIO_BOUND * predicted


def _prefer_fitting(
    chosen: Candidate,
    why: str,
    cands: list[Candidate],
    held: dict[Candidate, HeldOutImages],
    fitting: dict[Candidate, bool],
    keep: NDArray[np.bool_] | None = None,
) -> tuple[Candidate, str]:
    """A chosen model that does not fit the corners (``fitting``) gives way to the simplest
    one that does and predicts the held-out images as well: not worse than the chosen one by
    more than the standard error of the difference. The held-out error of an image carries its
    robot pose's own error whatever the model, so on a real arm the robot estimated predicts
    hardly better than the robot held exact while only it explains the corners (and a model
    that fits is what the reported uncertainty needs); a model that predicts clearly worse is
    never taken."""
    if fitting.get(chosen, True):
        return chosen, why
    for c in cands:  # in order of freedom
        if c == chosen or not fitting.get(c, False):
            continue
        total, se = _held_out_difference(held[c], held[chosen], keep)
        if total <= se:
            return c, (
                f"{chosen.label} does not fit the corners (their scatter through the chain is "
                f"beyond {ADEQUACY_RATIO_BOUND} times what its model predicts), {c.label} fits "
                "them and predicts the held-out images as well (within one standard error)"
            )
    return chosen, why


def _rechosen(
    first: list[Candidate],
    robots: list[str],
    held: dict[Candidate, HeldOutImages],
    chosen: Candidate,
    fitting: dict[Candidate, bool],
) -> dict[int, Candidate]:
    """The images without which the same rule chooses another candidate, and that candidate:
    the rule of :func:`choose_model` on the held-out errors of the other images (each image's
    held-out error is that of the fit without it, so the choice without image v is the rule on
    the sums without ``e_v``); a second-stage candidate that the full choice did not fit is not
    tried (the first stage's choice stands)."""
    out: dict[int, Candidate] = {}
    for v in range(len(held[chosen].squared_px)):
        keep = np.arange(len(held[chosen].squared_px)) != v
        c, _ = _one_standard_error(first, held, keep=keep)
        for robot in robots[1:]:
            other = Candidate(robot, c.refine_intrinsics, c.scale)
            if other in held:
                c, _ = _one_standard_error([c, other], held, keep=keep)
        c, _ = _prefer_fitting(c, "", list(held), held, fitting, keep)
        if c != chosen:
            out[v] = c
    return out


def _with_choice(
    full: HeldOutImages,
    fits: dict[Candidate, ReprojectionFit],
    held: dict[Candidate, HeldOutImages],
    chosen: Candidate,
    rechosen: dict[int, Candidate],
) -> HeldOutImages:
    r"""The held-out changes of X and Y with the choice made again without each image: for an
    image without which another candidate ``c`` is chosen, the change is that candidate's X, Y
    against the chosen one's (both fitted in the choice) plus its own step without the image,
    ``d_v = (X_c \ominus X_chosen, Y_c \ominus Y_chosen) + d_{c,v}`` (the tangent convention of
    the steps); the other images keep the chosen fit's steps. The jackknife of these changes
    holds the spread of the whole procedure, the choice included, which the jackknife of one
    model does not."""
    if not rechosen:
        return full
    steps = full.steps.copy()
    base = fits[chosen]
    for v, c in rechosen.items():
        other = fits[c]
        between = tangent_difference(np.stack([other.X, other.Y]), np.stack([base.X, base.Y]))
        steps[v, :12] = between.ravel() + held[c].steps[v, :12]
    return HeldOutImages(steps, full.squared_px, full.counts)


def _every(corners: Corners, step: int) -> Corners:
    """Every ``step``-th corner of each image (all of them at 1)."""
    if step == 1:
        return corners
    first = np.r_[0, np.flatnonzero(np.diff(corners.image)) + 1]
    rank = np.arange(len(corners)) - np.repeat(first, np.diff(np.r_[first, len(corners)]))
    keep = rank % step == 0
    return Corners(corners.image[keep], corners.object_points[keep], corners.image_points[keep])


def _held_out_difference(
    a: HeldOutImages, b: HeldOutImages, keep: NDArray[np.bool_] | None = None
) -> tuple[float, float]:
    """``sum_v (e_v(a) - e_v(b))`` over the images ``keep`` (all by default) and its standard
    error ``sqrt(n var_v(e_v(a) - e_v(b)))`` (pixels^2)."""
    d = a.squared_px - b.squared_px
    if keep is not None:
        d = d[keep]
    return float(np.sum(d)), math.sqrt(len(d) * float(np.var(d, ddof=1)))


def _one_standard_error(
    cands: list[Candidate],
    held: dict[Candidate, HeldOutImages],
    why: str = "",
    *,
    keep: NDArray[np.bool_] | None = None,
) -> tuple[Candidate, str]:
    """The first (simplest) candidate unless one with more freedom predicts the held-out images
    better by more than the standard error of the difference (in order of freedom), and why;
    on the images ``keep`` (all by default)."""
    chosen = cands[0]
    why = why or (
        "the simplest candidate: no candidate with more freedom predicts the held-out images "
        "better by more than one standard error of the difference"
    )
    for c in cands[1:]:
        total, se = _held_out_difference(held[c], held[chosen], keep)
        if total < -se:
            why = (
                f"predicts the held-out images better than {chosen.label} by "
                f"{-total / max(se, 1e-300):.1f} standard errors of the difference "
                "(a model with more freedom must beat a simpler one by more than one)"
            )
            chosen = c
    return chosen, why


def _record(
    cands: list[Candidate],
    held: dict[Candidate, HeldOutImages],
    chosen: Candidate,
    why: str,
    method: str,
    rechosen: dict[int, Candidate],
) -> ModelChoice:
    """The record of the choice: held-out RMS, difference from the chosen and its standard
    error (pixels of RMS: the sum-of-squares figures divided by ``2 m RMS``), and the images
    without which another candidate is chosen."""
    ref = held[chosen]
    m = int(np.sum(ref.counts))
    diff, se = {}, {}
    for c in cands:
        diff[c.label] = held[c].rms_px - ref.rms_px
        se[c.label] = _held_out_difference(held[c], ref)[1] / (2 * m * ref.rms_px)
    return ModelChoice(
        held_out_rms_px={c.label: held[c].rms_px for c in cands},
        difference_px=diff,
        standard_error_px=se,
        chosen=chosen.label,
        why=why,
        method=method,
        rechosen={v: c.label for v, c in rechosen.items()},
    )


def _robot_pixel_variance(fit: ReprojectionFit) -> float:
    """The robot's noise levels propagated to the pixels: the mean over the corners'
    coordinates of ``J_l diag(s_r^2 I, s_t^2 I) J_l^T`` (0 with the robot held exact)."""
    problem, sol = fit.problem, fit.solution
    if fit.robot_model == "fixed" or problem is None or sol is None:
        return 0.0
    state = State(sol.state.globals, problem.Gt)
    lin = problem.linearize(state, problem.evaluate(state))
    assert lin.Jl is not None
    v = np.array([fit.robot_rotation_sigma**2] * 3 + [fit.robot_translation_sigma**2] * 3)
    J = lin.Jl * problem.sigma[0]
    return float(np.mean(np.sum(J * J * v, axis=2)))


def corner_adequacy(
    fit: ReprojectionFit, T_cam_target: Array, corners: Corners, K: Array, dist: Array
) -> CornerAdequacy:
    """:class:`~handeye.vision.result.CornerAdequacy` of a fit, with the images' own poses
    ``T_cam_target`` (n, 4, 4) under the intrinsics ``K``, ``dist`` of the fit's camera model
    (the corners unscaled)."""
    m = len(corners)
    sol = fit.solution
    p = _determined(sol.reduced.S) if sol is not None else 12
    pnp_sigma, sse_pnp, dof_pnp = _pnp_scatter(T_cam_target, corners, K, dist, fit.model)
    dof_chain = max(2 * m - p, 1)
    sse_chain = m * fit.chain_rms_px**2
    return CornerAdequacy(
        pnp_rms_px=math.sqrt(sse_pnp / m),
        chain_rms_px=fit.chain_rms_px,
        pnp_sigma_px=pnp_sigma,
        chain_sigma_px=math.sqrt(sse_chain / dof_chain),
        predicted_sigma_px=math.sqrt(pnp_sigma**2 + _robot_pixel_variance(fit)),
        dof_pnp=dof_pnp,
        dof_chain=dof_chain,
        bound=ADEQUACY_RATIO_BOUND,
    )


def pnp_sigma_px(
    T_cam_target: Array, corners: Corners, K: Array, dist: Array, model: str = "plumb_bob"
) -> float:
    """The pixel sigma of the corners under the images' own poses ``T_cam_target`` (n, 4, 4):
    ``sqrt(SSE / (2m - 6n))``, the measure of the pixel noise a corner model is held to."""
    return _pnp_scatter(T_cam_target, corners, K, dist, model)[0]


def _pnp_scatter(
    T_cam_target: Array, corners: Corners, K: Array, dist: Array, model: str
) -> tuple[float, float, int]:
    """The PnP pixel sigma, its sum of squares and its degrees of freedom."""
    e = pose_reprojection(T_cam_target, corners, K, dist, model)
    sse = float(np.sum(e * e))
    dof = max(2 * len(corners) - 6 * len(T_cam_target), 1)
    return math.sqrt(sse / dof), sse, dof


def _determined(S: Array) -> int:
    """The number of directions where ``S`` carries information."""
    return adequacy_statistic(S, np.zeros_like(S))[1]


#: The bound on the jackknife-over-images statistic at k images,
#: ``1 + a / sqrt(k - 1) + b / (k - 1) + c / (k - 1)^2`` (benchmarks/image_adequacy.py).
IMAGE_ADEQUACY_TERMS = (0.6, 2.0, 180.0)


def image_adequacy_bound(k: int) -> float:
    """The bound on the jackknife-over-images statistic at ``k`` images: the largest a correct
    corner model shows (the 99th percentile over sets of projected corners with white noise and
    white robot noise, benchmarks/image_adequacy.py: 5.2 at 8 images, 2.9 at 12, 1.55 at 24,
    1.44 at 28). The poses' bound (:func:`~handeye.estimation.uncertainty.adequacy_bound`) is
    too tight for images at few views: the statistic of a correct model passed it in 84% of
    the sets of 8 images."""
    a, b, c = IMAGE_ADEQUACY_TERMS
    m = max(k - 1, 1)
    return 1.0 + a / m**0.5 + b / m + c / m**2


def image_uncertainty(
    fit: ReprojectionFit, held: HeldOutImages, adequacy: CornerAdequacy, rechosen: int = 0
) -> tuple[Uncertainty, Array]:
    """The uncertainty record over the images (the jackknife of the one-step leave-one-image-out
    changes against the linearised covariance) and the covariance of the global parameters the
    result reports: the linearised one while the model is adequate, else the jackknife. With
    ``rechosen`` images whose absence changes the corner model, ``held`` carries the changes
    with the choice made again (:func:`choose_model`), and the note says so."""
    k = len(held.steps)
    C_J = jackknife_covariance(held.steps)
    assert fit.solution is not None
    statistic, _ = adequacy_statistic(fit.solution.reduced.S, C_J)
    bound = image_adequacy_bound(k)
    adequate = statistic <= bound
    note = None
    if not adequate:
        note = (
            f"the images scatter {statistic:.1f} times more than the corner model predicts "
            f"(bound {bound:.2f} at {k} images): the reported 1-sigma is the jackknife over the "
            "images"
        )
        if rechosen:
            note += (
                f", with the corner model chosen again without each (another model without "
                f"{rechosen} of them)"
            )
    elif not adequacy.adequate:
        note = (
            f"the corners through the chain are {adequacy.ratio:.1f} times the predicted "
            "sigma, but the images do not scatter more than the model predicts"
        )
    C_F = floored_jackknife(fit.covariance, C_J)
    record = Uncertainty(
        kind="linearised" if adequate else "jackknife",
        over="images",
        n=k,
        statistic=statistic,
        bound=bound,
        linearised=fit.covariance[:12, :12],
        jackknife=C_F[:12, :12],
        note=note,
    )
    return record, fit.covariance if adequate else C_F


def intrinsics_share(
    fit: ReprojectionFit, camera: Intrinsics, source: str
) -> tuple[IntrinsicsShare, Array | None]:
    r"""The intrinsics' share of the covariance of the fit's global parameters (g, g), and its
    record, for a fit that holds the intrinsics ``camera``: ``G_K C_K G_K^T``, ``G_K`` the fit's
    sensitivity to them (:func:`~handeye.estimation.reprojection.intrinsics_sensitivity`) and
    ``C_K`` their full covariance from their own calibration (``camera.covariance``).

    Intrinsics GIVEN by the user (``source="given"``: a file, factory values) are taken as
    exact: no share. Refined intrinsics have their uncertainty in the fit's own covariance: no
    share. To first order the share adds to the fit's covariance with no cross term: X, Y,
    the true gripper poses and the board scale move the corners only as a change of each
    view's camera pose does (a board scale ``s`` is the view's translation over ``s``: the
    projection sees only directions), and the intrinsic calibration fits each view's pose, so
    its estimate ``theta = B u`` of the corners ``u`` has ``B J_c = 0`` for those columns
    ``J_c``: ``cov(dx, dtheta) = sigma^2 A B^T = 0`` (equal corner weights, as without a
    robust loss)."""
    if source == "given":
        return IntrinsicsShare(False, "the intrinsics are given: taken as exact"), None
    if fit.problem is None or fit.problem.refine_intrinsics:
        reason = "the intrinsics are refined: their uncertainty is in the fit's covariance"
        return IntrinsicsShare(False, reason), None
    if camera.covariance is None or len(camera.covariance) != len(fit.problem.theta):
        reason = "the intrinsics' calibration has no covariance: taken as exact"
        return IntrinsicsShare(False, reason), None
    G = intrinsics_sensitivity(fit)
    share = G @ camera.covariance @ G.T
    reason = (
        "the corner model holds the intrinsics calibrated from the same images: their "
        "covariance (their calibration's) through the refinement's sensitivity is added"
    )
    return IntrinsicsShare(True, reason, share[:12, :12]), share


def with_intrinsics_share(uncertainty: Uncertainty, share: Array) -> Uncertainty:
    """The uncertainty record with the intrinsics' share (12, 12 or more) added to both of its
    covariances of X and Y (the reported one is either), and a note."""
    note = (
        "the covariance includes the share of the intrinsics calibrated from the same images "
        "(G_K C_K G_K^T, intrinsics.share)"
    )
    u = uncertainty

    def plus(value: Array | None) -> Array | None:
        return None if value is None else value + share[:12, :12]

    return replace(
        u,
        linearised=plus(u.linearised),
        jackknife=plus(u.jackknife),
        note=f"{u.note}; {note}" if u.note else note,
    )
