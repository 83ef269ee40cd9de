r"""Simulated real arms: published kinematics, the systematic errors of a real robot, and the pose
sets a user would take with one.

Kinematics. Three arms from their published Denavit-Hartenberg tables (:data:`ARMS`):

- ``ur5e``: Universal Robots UR5e, standard DH (Universal Robots' "DH parameters for
  calculations of kinematics"), ``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; joint limits
  +-360 degrees (the datasheet's working range);
- ``panda``: Franka Emika Panda, modified (Craig) DH from Franka's documentation,
  ``A_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)``, then the flange ``Tz(0.107)``;
  Franka's joint limits;
- ``iiwa14``: KUKA LBR iiwa 14 R820, standard DH with ``d = 0.36, 0, 0.42, 0, 0.40, 0, 0.126`` m
  (the last one to the flange) and ``alpha = -90, 90, 90, -90, -90, 90, 0`` degrees; KUKA's
  limits (+-170, +-120, +-170, +-120, +-170, +-120, +-175 degrees).

``theta_i = q_i + offset_i``. The flange pose is ``T_base_gripper = A_1 ... A_n F`` (``F`` the
fixed flange transform), vectorised over any leading axes of ``q``.

Error model of a real arm (:class:`ArmErrors`, drawn once per set by :func:`draw_kinematic_error`).
The TRUE kinematics are the nominal table with per-set errors: joint zero offsets
``offset_i += N(0, s_q^2)``, link lengths ``a_i += N(0, s_l^2)``, ``d_i += N(0, s_l^2)`` and
twists ``alpha_i += N(0, s_alpha^2)``. Optional compliance: the flange turns by
``phi = kappa r`` (``r`` its horizontal distance from the base axis) about the horizontal axis
``e_z x e_r`` perpendicular to its reach, through the base axis at the flange's height, so that it
tilts down by ``phi`` and drops by ``kappa r^2`` (a gravity-like sag that grows with the reach).
The robot REPORTS the nominal forward kinematics of its joint READINGS,
``q~ = q + N(0, s_read^2)``: ``T~_base_gripper = FK_nominal(q~)`` while the arm really is at
``FK_true(q)`` (after the sag).

The effective truth. Part of the drawn error is exactly a constant transform in the base frame
(``L``: what acts before joint 1's rotation or commutes with it) and part one in the flange
frame (``R``: what acts after joint n's), ``FK_true(q) = L FK_inner(q) R``
(:meth:`KinematicError.end_parts`, :data:`END_PARAMETERS`). No method can separate them from
``Y`` and ``X``: a calibration on this robot finds, and its user should want, ``X_eff = R X`` and
``Y_eff = L^{-1} Y`` (:attr:`ArmData.effective_X`, :attr:`ArmData.effective_Y`), in both setups.

Pose sets (:func:`simulate_arm`). Views of the target as a user takes them: the camera on a cap
above the target (distance 0.3-0.8 m, line of sight 10-40 degrees from the target's normal,
aimed within a few centimetres of its centre, rolled at random about the line of sight). The
gripper poses they need are found by damped least squares on the NOMINAL model (:func:`inverse`:
a few restarts, within the joint limits); unreachable views are dropped. Eye-in-hand: the camera
on the flange, looking along its z axis, ``X = T_gripper_cam``, the target on the table,
``Y = T_base_target``. Eye-to-hand: the camera on a stand looking at the workspace,
``Y = T_base_cam``, the target on the flange facing out along its z axis, ``X =
T_gripper_target``. The camera's measurement of the true ``T_cam_target`` has PnP-like noise in
the convention of :func:`handeye.sim.trajectories.add_noise`.
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.estimation.kinematics import Chain
from handeye.geometry import (
    matrix_from_rotvec,
    rotvec_from_matrix,
    transform_from,
    transform_inverse,
)
from handeye.geometry.se3 import RandomLike, _rng
from handeye.sim.trajectories import add_noise

if TYPE_CHECKING:
    from handeye.sim.images import ImageNoise
    from handeye.vision.boards import Board
    from handeye.vision.intrinsics import Intrinsics

__all__ = [
    "ARMS",
    "END_PARAMETERS",
    "Arm",
    "ArmData",
    "ArmErrors",
    "KinematicError",
    "RenderedArmSet",
    "board_visible",
    "draw_kinematic_error",
    "get_arm",
    "inverse",
    "render_arm_images",
    "sag",
    "simulate_arm",
    "views",
]

Array = NDArray[np.float64]
Visible = Callable[[Array], NDArray[np.bool_]]


@dataclass(frozen=True, eq=False)
class Arm:
    """A serial arm of revolute joints given by its DH table (module docstring).

    Attributes
    ----------
    name, convention:
        The arm's name; ``"standard"`` or ``"modified"`` DH.
    a, d, alpha, offset:
        (n,) the table: metres, metres, radians, radians (``theta_i = q_i + offset_i``). For the
        modified convention row i holds ``a_{i-1}`` and ``alpha_{i-1}``, as Craig writes them.
    q_min, q_max:
        (n,) joint limits, radians.
    flange:
        (4, 4) fixed transform from the last joint's frame to the flange.
    home:
        (n,) a comfortable configuration, the first seed of the inverse kinematics.
    table, stand:
        Where the user puts things, base frame, metres: the eye-in-hand target's centre on the
        table, and the point of the workspace the eye-to-hand camera looks at.
    """

    name: str
    convention: str
    a: Array
    d: Array
    alpha: Array
    offset: Array
    q_min: Array
    q_max: Array
    flange: Array
    home: Array
    table: Array
    stand: Array

    @property
    def dof(self) -> int:
        return len(self.a)

    def links(self, q: npt.ArrayLike) -> Array:
        """The link transforms ``A_i`` (..., n, 4, 4) at joint angles ``q`` (..., n)."""
        th = np.asarray(q, dtype=np.float64) + self.offset
        ct, st = np.cos(th), np.sin(th)
        ca, sa = (
            np.broadcast_to(np.cos(self.alpha), th.shape),
            np.broadcast_to(np.sin(self.alpha), th.shape),
        )
        a, d = np.broadcast_to(self.a, th.shape), np.broadcast_to(self.d, th.shape)
        A = np.zeros((*th.shape, 4, 4))
        A[..., 3, 3] = 1.0
        if self.convention == "standard":  # Rz(theta) Tz(d) Tx(a) Rx(alpha)
            A[..., 0, :] = np.stack([ct, -st * ca, st * sa, a * ct], -1)
            A[..., 1, :] = np.stack([st, ct * ca, -ct * sa, a * st], -1)
            A[..., 2, :] = np.stack([np.zeros_like(ct), sa, ca, d], -1)
        else:  # Rx(alpha) Tx(a) Rz(theta) Tz(d)
            A[..., 0, :] = np.stack([ct, -st, np.zeros_like(ct), a], -1)
            A[..., 1, :] = np.stack([st * ca, ct * ca, -sa, -d * sa], -1)
            A[..., 2, :] = np.stack([st * sa, ct * sa, ca, d * ca], -1)
        return A

    def chain(self) -> Chain:
        """The arm as a :class:`~handeye.estimation.kinematics.Chain` (joints ``joint_1 ..``):
        ``T_base_gripper(q) = O_0 Rz(q_1) O_1 .. Rz(q_n) O_n``, equal to :meth:`forward`."""
        return Chain.from_dh(
            self.convention, self.a, self.d, self.alpha, self.offset, self.flange, name=self.name
        )

    def joint_frames(self, q: npt.ArrayLike) -> tuple[Array, Array]:
        """Each joint's axis frame (..., n, 4, 4) in the base (its z axis is the joint axis), and
        the flange pose (..., 4, 4)."""
        A = self.links(q)
        T = np.broadcast_to(np.eye(4), (*A.shape[:-3], 4, 4))
        axes = []
        for i in range(self.dof):  # a loop over the joints, not over poses
            after = T @ A[..., i, :, :]
            axes.append(T if self.convention == "standard" else after)
            T = after
        return np.stack(axes, axis=-3), T @ self.flange

    def forward(self, q: npt.ArrayLike) -> Array:
        """Flange poses ``T_base_gripper`` (..., 4, 4) at joint angles ``q`` (..., n)."""
        return self.joint_frames(q)[1]

    def jacobian(self, q: npt.ArrayLike) -> tuple[Array, Array]:
        """The geometric Jacobian (..., 6, n) in the base frame (rows: angular velocity, then the
        flange origin's velocity) and the flange pose (..., 4, 4)."""
        frames, T = self.joint_frames(q)
        z, o = frames[..., :3, 2], frames[..., :3, 3]
        v = np.cross(z, T[..., None, :3, 3] - o)
        return np.concatenate([np.swapaxes(z, -1, -2), np.swapaxes(v, -1, -2)], axis=-2), T

    @functools.cached_property
    def shoulder(self) -> Array:
        """(3,) the origin of the second joint's axis frame: the centre of the reach."""
        return self.joint_frames(np.zeros(self.dof))[0][1, :3, 3]

    @functools.cached_property
    def reach(self) -> float:
        """The largest distance of the flange from :attr:`shoulder` over 20 000 seeded
        configurations within the limits (metres)."""
        q = np.random.default_rng(0).uniform(self.q_min, self.q_max, (20000, self.dof))
        return float(np.max(np.linalg.norm(self.forward(q)[:, :3, 3] - self.shoulder, axis=-1)))

    def within_limits(self, q: npt.ArrayLike) -> NDArray[np.bool_]:
        q = np.asarray(q, dtype=np.float64)
        return np.all((q >= self.q_min) & (q <= self.q_max), axis=-1)


def _deg(*values: float) -> Array:
    return np.radians(np.array(values, dtype=np.float64))


def _tz(d: float) -> Array:
    T = np.eye(4)
    T[2, 3] = d
    return T


def _arms() -> dict[str, Arm]:
    zeros6, zeros7 = np.zeros(6), np.zeros(7)
    ur5e = Arm(
        "ur5e",
        "standard",
        a=np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]),
        d=np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]),
        alpha=_deg(90, 0, 0, 90, -90, 0),
        offset=zeros6,
        q_min=np.full(6, -2 * np.pi),
        q_max=np.full(6, 2 * np.pi),
        flange=np.eye(4),
        home=_deg(0, -90, 90, -90, -90, 0),
        table=np.array([0.45, 0.0, -0.10]),
        stand=np.array([0.40, 0.0, 0.30]),
    )
    panda = Arm(
        "panda",
        "modified",
        a=np.array([0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088]),
        d=np.array([0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0]),
        alpha=_deg(0, -90, 90, 90, -90, 90, 90),
        offset=zeros7,
        q_min=np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]),
        q_max=np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]),
        flange=_tz(0.107),
        home=_deg(0, -17.2, 0, -126, 0, 115, 45),
        table=np.array([0.50, 0.0, 0.0]),
        stand=np.array([0.45, 0.0, 0.45]),
    )
    iiwa14 = Arm(
        "iiwa14",
        "standard",
        a=zeros7,
        d=np.array([0.36, 0.0, 0.42, 0.0, 0.40, 0.0, 0.126]),
        alpha=_deg(-90, 90, 90, -90, -90, 90, 0),
        offset=zeros7,
        q_min=-_deg(170, 120, 170, 120, 170, 120, 175),
        q_max=_deg(170, 120, 170, 120, 170, 120, 175),
        flange=np.eye(4),
        home=_deg(0, 30, 0, -80, 0, 70, 0),
        table=np.array([0.55, 0.0, 0.0]),
        stand=np.array([0.50, 0.0, 0.50]),
    )
    return {arm.name: arm for arm in (ur5e, panda, iiwa14)}


#: The published arms by name: ``ur5e``, ``panda``, ``iiwa14``.
ARMS: dict[str, Arm] = _arms()


def get_arm(arm: Arm | str) -> Arm:
    """The arm of :data:`ARMS` named ``arm`` (an :class:`Arm` is returned as it is)."""
    if isinstance(arm, Arm):
        return arm
    if arm not in ARMS:
        raise InputError(f"unknown arm {arm!r}; expected one of: {', '.join(ARMS)}")
    return ARMS[arm]


# --------------------------------------------------------------------------------------------
# the error model


@dataclass(frozen=True)
class ArmErrors:
    """Error levels of a real arm, 1-sigma (module docstring).

    Attributes
    ----------
    joint_offset_deg:
        Joint zero offsets, drawn once per set.
    link_mm:
        Errors of the link lengths ``a`` and ``d``, drawn once per set.
    twist_deg:
        Errors of the twists ``alpha``, drawn once per set.
    reading_deg:
        Joint reading noise, drawn per pose and joint.
    compliance_deg_per_m:
        ``kappa``: the sag's tilt per metre of horizontal reach (0: a rigid arm).
    """

    joint_offset_deg: float = 0.0
    link_mm: float = 0.0
    twist_deg: float = 0.0
    reading_deg: float = 0.0
    compliance_deg_per_m: float = 0.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (np.isfinite(value) and value >= 0):
                raise InputError(f"ArmErrors.{name} must be finite and >= 0; got {value}")

    @classmethod
    def none(cls) -> ArmErrors:
        return cls()

    @classmethod
    def realistic(cls) -> ArmErrors:
        """A calibrated industrial arm: joint offsets 0.03 deg, links 0.5 mm, twists 0.01 deg,
        readings 0.01 deg, rigid."""
        return cls(0.03, 0.5, 0.01, 0.01, 0.0)


#: Per DH convention, the parameters of the first and the last row whose errors are END parts
#: (:meth:`KinematicError.end_parts`): those that act before joint 1's rotation or commute with
#: it (a turn about and a shift along its axis), and those after joint n's rotation. Standard,
#: ``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``: row 1's ``offset`` and ``d`` (``a_1`` and
#: ``alpha_1`` come after ``Rz(q_1)`` and do not commute with it), all of row n. Modified, ``A_i =
#: Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)``: all of row 1 (its ``a`` and ``alpha`` are
#: before ``Rz(q_1)``), row n's ``offset`` and ``d`` (its ``a`` and ``alpha`` are before
#: ``Rz(q_n)``). Other conventions (a URDF chain) carry no DH errors.
END_PARAMETERS: dict[str, dict[str, tuple[str, ...]]] = {
    "standard": {"first": ("offset", "d"), "last": ("offset", "a", "d", "alpha")},
    "modified": {"first": ("offset", "a", "d", "alpha"), "last": ("offset", "d")},
}


@dataclass(frozen=True, eq=False)
class KinematicError:
    """The errors drawn for one set: (n,) joint offsets, a, d and alpha errors (radians, metres),
    and the sag ``kappa`` (radians per metre)."""

    offset_rad: Array
    a_m: Array
    d_m: Array
    alpha_rad: Array
    compliance_rad_per_m: float = 0.0

    def apply(self, arm: Arm) -> Arm:
        """The true arm: ``arm``'s table plus these errors."""
        return replace(
            arm,
            offset=arm.offset + self.offset_rad,
            a=arm.a + self.a_m,
            d=arm.d + self.d_m,
            alpha=arm.alpha + self.alpha_rad,
        )

    def inner(self, arm: Arm) -> Arm:
        """The true arm with the END parts of these errors removed (:meth:`end_parts`): the
        nominal values in the rows and columns of :data:`END_PARAMETERS`, the errors elsewhere."""
        true = self.apply(arm)
        ends = END_PARAMETERS.get(arm.convention, {})
        values = {}
        for name in ("offset", "a", "d", "alpha"):
            v = getattr(true, name).copy()
            for row in (0, arm.dof - 1):
                if name in ends.get("first" if row == 0 else "last", ()):
                    v[row] = getattr(arm, name)[row]
            values[name] = v
        return replace(true, **values)

    def end_parts(self, arm: Arm) -> tuple[Array, Array]:
        r"""``(L, R)`` (4, 4): the parts of these errors that are a constant transform in the base
        frame (``L``) and in the flange frame (``R``), so that, exactly and at every ``q``,

        .. math::
            FK_{true}(q) = L \, FK_{inner}(q) \, R

        (``FK_inner`` the forward model of :meth:`inner`; the sag, if any, acts after this and
        is not part of it). On the chains (:meth:`Arm.chain`) ``O_0 Rz(q_1) O_1 .. Rz(q_n) O_n``
        of the true (``t``) and inner (``i``) arms: ``P = O_1^t (O_1^i)^{-1}`` turns about and
        moves along joint 1's axis only, so commutes with ``Rz(q_1)``, and ``L = O_0^t P
        (O_0^i)^{-1}``; ``R = (O_n^i)^{-1} O_n^t``. No method can tell ``L`` and ``R`` from ``Y``
        and ``X`` (eye-in-hand ``FK_inner (R X) C = L^{-1} Y``, eye-to-hand ``FK_inner (R X) =
        (L^{-1} Y) C``): :attr:`ArmData.effective_X` and :attr:`ArmData.effective_Y`.
        """
        t, i = self.apply(arm).chain().links, self.inner(arm).chain().links
        P = t[1] @ transform_inverse(i[1])
        return t[0] @ P @ transform_inverse(i[0]), transform_inverse(i[-1]) @ t[-1]

    def to_dict(self) -> dict[str, object]:
        return {
            "joint_offset_deg": np.degrees(self.offset_rad).tolist(),
            "a_mm": (1e3 * self.a_m).tolist(),
            "d_mm": (1e3 * self.d_m).tolist(),
            "alpha_deg": np.degrees(self.alpha_rad).tolist(),
            "compliance_deg_per_m": float(np.degrees(self.compliance_rad_per_m)),
        }


def draw_kinematic_error(
    arm: Arm | str, errors: ArmErrors, rng: RandomLike = None
) -> KinematicError:
    """One set's kinematic errors at the levels ``errors``."""
    n, gen = get_arm(arm).dof, _rng(rng)
    return KinematicError(
        offset_rad=np.radians(errors.joint_offset_deg) * gen.standard_normal(n),
        a_m=errors.link_mm / 1e3 * gen.standard_normal(n),
        d_m=errors.link_mm / 1e3 * gen.standard_normal(n),
        alpha_rad=np.radians(errors.twist_deg) * gen.standard_normal(n),
        compliance_rad_per_m=float(np.radians(errors.compliance_deg_per_m)),
    )


def sag(T: Array, kappa_rad_per_m: float) -> Array:
    """Flange poses (..., 4, 4) after the compliance sag of the module docstring."""
    if kappa_rad_per_m == 0:
        return np.array(T, dtype=np.float64)
    p = T[..., :3, 3]
    r = np.linalg.norm(p[..., :2], axis=-1)
    e = p[..., :2] / np.maximum(r, 1e-12)[..., None]
    u = np.stack([-e[..., 1], e[..., 0], np.zeros_like(r)], -1)  # e_z x e_r
    D = matrix_from_rotvec((kappa_rad_per_m * r)[..., None] * u)
    pivot = np.zeros_like(p)
    pivot[..., 2] = p[..., 2]
    return transform_from(D @ T[..., :3, :3], pivot + np.einsum("...ij,...j->...i", D, p - pivot))


# --------------------------------------------------------------------------------------------
# inverse kinematics


def inverse(
    arm: Arm | str,
    T_base_gripper: npt.ArrayLike,
    *,
    rng: RandomLike = None,
    restarts: int = 4,
    iterations: int = 60,
    damping: float = 0.02,
    tol: float = 1e-9,
) -> tuple[Array, NDArray[np.bool_]]:
    r"""Joint angles (m, n) that put the flange at ``T_base_gripper`` (m, 4, 4) on the nominal
    model, and (m,) whether each was reached (within ``tol``: radians and metres).

    Damped least squares, ``dq = J^T (J J^T + lambda^2 I)^{-1} e`` with the error
    ``e = (log(R* R^T), p* - p)`` in the base frame (each step's error clamped to 0.2 rad and
    0.1 m), the joints clipped into their limits after each step; from the arm's home
    configuration, then from up to ``restarts - 1`` random ones within the limits for the poses
    not yet reached.
    """
    arm = get_arm(arm)
    goal = np.asarray(T_base_gripper, dtype=np.float64)
    m, gen = len(goal), _rng(rng)
    span = np.minimum(arm.q_max - arm.q_min, 2 * np.pi)
    mid = 0.5 * (arm.q_min + arm.q_max)
    q = np.broadcast_to(arm.home, (m, arm.dof)).copy()
    ok = np.zeros(m, dtype=bool)
    for k in range(restarts):
        todo = np.flatnonzero(~ok)
        if not len(todo):
            break
        start = arm.home if k == 0 else mid + gen.uniform(-0.45, 0.45, (len(todo), arm.dof)) * span
        q_k, ok_k = _damped_least_squares(
            arm, goal[todo], np.broadcast_to(start, (len(todo), arm.dof)), iterations, damping, tol
        )
        q[todo], ok[todo] = q_k, ok_k
    return q, ok


def _damped_least_squares(
    arm: Arm, goal: Array, q0: Array, iterations: int, damping: float, tol: float
) -> tuple[Array, NDArray[np.bool_]]:
    """The iterations of :func:`inverse` from ``q0``; a pose leaves the batch once reached."""
    q = np.array(q0, dtype=np.float64)
    active = np.arange(len(q))
    lam2 = damping**2 * np.eye(6)
    for _ in range(iterations):
        J, T = arm.jacobian(q[active])
        e = _pose_error(goal[active], T)
        done = np.max(np.abs(e), axis=-1) < tol
        active, J, e = active[~done], J[~done], e[~done]
        if not len(active):
            break
        for part, cap in ((slice(0, 3), 0.2), (slice(3, 6), 0.1)):
            size = np.linalg.norm(e[:, part], axis=-1, keepdims=True)
            e[:, part] *= np.minimum(1.0, cap / np.maximum(size, 1e-300))
        Jt = np.swapaxes(J, -1, -2)
        step = (Jt @ np.linalg.solve(J @ Jt + lam2, e[..., None]))[..., 0]
        q[active] = np.clip(q[active] + step, arm.q_min, arm.q_max)
    err = np.max(np.abs(_pose_error(goal, arm.forward(q))), axis=-1)
    return q, err < tol


def _pose_error(goal: Array, T: Array) -> Array:
    """(m, 6) ``(log(R_goal R^T), p_goal - p)``."""
    dr = rotvec_from_matrix(goal[:, :3, :3] @ np.swapaxes(T[:, :3, :3], -1, -2))
    return np.concatenate([dr, goal[:, :3, 3] - T[:, :3, 3]], axis=-1)


# --------------------------------------------------------------------------------------------
# pose sets


@dataclass(frozen=True, eq=False)
class ArmData:
    """A simulated pose set of a real arm: what the user gets and the truth behind it.

    ``true_T_base_gripper[i] @ X @ true_T_cam_target[i] = Y`` (eye-in-hand) or
    ``true_T_base_gripper[i] @ X = Y @ true_T_cam_target[i]`` (eye-to-hand) holds exactly.

    Attributes
    ----------
    arm, setup:
        The arm's name and the setup.
    X, Y:
        (4, 4) the true hand-eye and robot-world transforms.
    T_base_gripper:
        (n, 4, 4) the REPORTED flange poses: the nominal kinematics of the joint readings.
    T_cam_target:
        (n, 4, 4) the camera's measurements (the true poses with PnP-like noise).
    true_T_base_gripper, true_T_cam_target:
        (n, 4, 4) the true poses.
    joints, joint_readings:
        (n, dof) the true joint angles and their readings, radians.
    errors, kinematic_error:
        The error levels and this set's drawn kinematic errors.
    camera_rotation_deg, camera_translation_mm:
        The camera noise, 1-sigma per axis.
    base_part, flange_part:
        (4, 4) ``L`` and ``R`` of :meth:`KinematicError.end_parts`: the arm's error that is
        constant in the base and in the flange frame, ``FK_true = L FK_inner R``.

    The EFFECTIVE truth (:attr:`effective_X`, :attr:`effective_Y`) is what a calibration on
    this robot's reported poses can find, and what its user wants: ``L`` and ``R`` enter the
    closure as ``FK_inner (R X) C = L^{-1} Y`` (eye-in-hand; eye-to-hand ``FK_inner (R X) =
    (L^{-1} Y) C``), indistinguishable from ``X`` and ``Y``.
    """

    arm: str
    setup: str
    X: Array
    Y: Array
    T_base_gripper: Array
    T_cam_target: Array
    true_T_base_gripper: Array
    true_T_cam_target: Array
    joints: Array
    joint_readings: Array
    errors: ArmErrors
    kinematic_error: KinematicError
    camera_rotation_deg: float
    camera_translation_mm: float
    base_part: Array = field(default_factory=lambda: np.eye(4))
    flange_part: Array = field(default_factory=lambda: np.eye(4))

    @property
    def effective_X(self) -> Array:
        """(4, 4) ``X_eff = R X``: the hand-eye transform with the flange part of the arm's error
        absorbed (both setups)."""
        return self.flange_part @ self.X

    @property
    def effective_Y(self) -> Array:
        """(4, 4) ``Y_eff = L^{-1} Y``: the robot-world transform with the base part of the arm's
        error absorbed (both setups)."""
        return transform_inverse(self.base_part) @ self.Y

    def truth(self) -> dict[str, object]:
        """The truth and the settings, for a ``truth.json``."""
        return {
            "arm": self.arm,
            "setup": self.setup,
            "X": self.X.tolist(),
            "Y": self.Y.tolist(),
            "X_effective": self.effective_X.tolist(),
            "Y_effective": self.effective_Y.tolist(),
            "errors": asdict(self.errors),
            "kinematic_error": self.kinematic_error.to_dict(),
            "camera_noise": {
                "rotation_deg": self.camera_rotation_deg,
                "translation_mm": self.camera_translation_mm,
            },
            "joints_rad": self.joints.tolist(),
            "joint_readings_rad": self.joint_readings.tolist(),
            "true_T_base_gripper": self.true_T_base_gripper.tolist(),
            "true_T_cam_target": self.true_T_cam_target.tolist(),
        }


def _look_at(eye: Array, target: Array, down: Array) -> Array:
    """Rotations (..., 3, 3) of OpenCV cameras at ``eye`` (z forward, x right, y down) with +z
    towards ``target`` and y as close as can be to ``down``."""
    z = target - eye
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    x = np.cross(down, z)
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    return np.stack([x, np.cross(z, x), z], axis=-1)


def views(
    n: int,
    rng: RandomLike = None,
    *,
    distance_m: tuple[float, float] = (0.3, 0.8),
    tilt_deg: tuple[float, float] = (10.0, 40.0),
    aim_m: float = 0.03,
) -> Array:
    """``T_target_cam`` (n, 4, 4): cameras on a cap above the target (its +z side), at
    ``distance_m``, the line of sight ``tilt_deg`` from the target's normal, aimed at a point
    N(0, ``aim_m``^2) from its centre in its plane, rolled uniformly about the line of sight."""
    gen = _rng(rng)
    tilt = np.radians(gen.uniform(*tilt_deg, n))
    azimuth = gen.uniform(-np.pi, np.pi, n)
    eye = gen.uniform(*distance_m, n)[:, None] * np.stack(
        [np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)], -1
    )
    aim = gen.normal(0.0, aim_m, (n, 3)) * [1.0, 1.0, 0.0]
    R = _look_at(eye, aim, np.array([0.0, -1.0, 0.0]))
    roll = matrix_from_rotvec(np.outer(gen.uniform(-np.pi, np.pi, n), [0.0, 0.0, 1.0]))
    return transform_from(R @ roll, eye)


def _mount(gen: np.random.Generator, setup: str) -> Array:
    """X: eye-in-hand, a camera 3-8 cm beside the flange axis and 2-6 cm out, looking along the
    flange's z within 10 degrees; eye-to-hand, the target 1-4 cm out along z, within 3 cm of the
    axis, facing out within 5 degrees; both turned at random about z."""
    spin = matrix_from_rotvec([0.0, 0.0, gen.uniform(-np.pi, np.pi)])
    if setup == "eye-in-hand":
        tilt, r, out = 10.0, gen.uniform(0.03, 0.08), gen.uniform(0.02, 0.06)
    else:
        tilt, r, out = 5.0, gen.uniform(0.0, 0.03), gen.uniform(0.01, 0.04)
    lean = matrix_from_rotvec(np.radians(tilt) * gen.uniform(-1, 1, 3) * [1.0, 1.0, 0.0])
    beta = gen.uniform(-np.pi, np.pi)
    return transform_from(spin @ lean, [r * np.cos(beta), r * np.sin(beta), out])


def _fixed(arm: Arm, gen: np.random.Generator, setup: str) -> Array:
    """Y: eye-in-hand, the target on the table (its +z up) within 5 cm of ``arm.table``, turned at
    random; eye-to-hand, the camera on a stand 0.55 m from ``arm.stand`` (up to 30 degrees to the
    side, 10-35 degrees above it), looking at it."""
    if setup == "eye-in-hand":
        p = arm.table + gen.uniform(-0.05, 0.05, 3) * [1.0, 1.0, 0.2]
        return transform_from(matrix_from_rotvec([0.0, 0.0, gen.uniform(-np.pi, np.pi)]), p)
    az, el = np.radians(gen.uniform(-30, 30)), np.radians(gen.uniform(10, 35))
    eye = arm.stand + 0.55 * np.array(
        [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]
    )
    return transform_from(_look_at(eye, arm.stand, np.array([0.0, 0.0, -1.0])), eye)


def _reachable(
    arm: Arm,
    n: int,
    setup: str,
    X: Array,
    Y: Array,
    gen: np.random.Generator,
    visible: Visible | None,
) -> Array:
    """Joint angles (n, dof) of ``n`` reachable views (nominal model), drawn in rounds."""
    found: list[Array] = []
    tried = 0
    for _ in range(20):
        V = views(2 * n, gen)  # T_target_cam
        if visible is not None:
            V = V[visible(transform_inverse(V))]
        G = Y @ V if setup == "eye-in-hand" else Y @ transform_inverse(V)
        G = G @ transform_inverse(X)
        G = G[np.linalg.norm(G[:, :3, 3] - arm.shoulder, axis=-1) < arm.reach]
        tried += 2 * n
        if len(G):
            q, ok = inverse(arm, G, rng=gen)
            found.extend(q[ok])
        if len(found) >= n:
            return np.array(found[:n])
    raise InputError(
        f"{arm.name} {setup}: only {len(found)} of {tried} views reachable (and in view); "
        f"asked for {n}"
    )


def simulate_arm(
    arm: Arm | str,
    n: int = 20,
    *,
    setup: str = "eye-in-hand",
    errors: ArmErrors | None = None,
    camera_rotation_deg: float = 0.05,
    camera_translation_mm: float = 0.5,
    rng: RandomLike = None,
    visible: Visible | None = None,
) -> ArmData:
    """A seeded pose set of ``n`` views taken with a real arm (module docstring).

    Parameters
    ----------
    arm:
        A name of :data:`ARMS` (``ur5e``, ``panda``, ``iiwa14``) or an :class:`Arm`.
    n:
        Number of poses (at least 2).
    setup:
        ``"eye-in-hand"`` or ``"eye-to-hand"``.
    errors:
        The arm's error levels (default :meth:`ArmErrors.realistic`; :meth:`ArmErrors.none` for an
        exact arm).
    camera_rotation_deg, camera_translation_mm:
        The camera's noise, 1-sigma per axis (PnP on a board: 0.02-0.1 deg, 0.2-1 mm).
    rng:
        Seed or generator.
    visible:
        Optional filter of the views, ``visible(T_cam_target (m, 4, 4)) -> (m,) bool`` (e.g.
        :func:`board_visible`), applied to the intended views before the inverse kinematics.

    Examples
    --------
    >>> data = simulate_arm("ur5e", 10, rng=0)
    >>> data.T_base_gripper.shape, data.joints.shape
    ((10, 4, 4), (10, 6))
    """
    arm = get_arm(arm)
    if setup not in ("eye-in-hand", "eye-to-hand"):
        raise InputError(f"unknown setup {setup!r}; expected one of: eye-in-hand, eye-to-hand")
    if n < 2:
        raise InputError(f"simulate_arm needs at least 2 poses; got {n}")
    if not (camera_rotation_deg >= 0 and camera_translation_mm >= 0):
        raise InputError(
            f"camera noise must be >= 0; got {camera_rotation_deg} deg, {camera_translation_mm} mm"
        )
    errors = ArmErrors.realistic() if errors is None else errors
    gen = _rng(rng)
    X, Y = _mount(gen, setup), _fixed(arm, gen, setup)
    kin = draw_kinematic_error(arm, errors, gen)
    q = _reachable(arm, n, setup, X, Y, gen, visible)
    G = sag(kin.apply(arm).forward(q), kin.compliance_rad_per_m)
    readings = q + np.radians(errors.reading_deg) * gen.standard_normal(q.shape)
    if setup == "eye-in-hand":  # G X C = Y
        C = transform_inverse(X) @ transform_inverse(G) @ Y
    else:  # G X = Y C
        C = transform_inverse(Y) @ G @ X
    C_meas = add_noise(C, np.radians(camera_rotation_deg), camera_translation_mm / 1e3, gen)
    L, R = kin.end_parts(arm)
    return ArmData(
        arm=arm.name,
        setup=setup,
        X=X,
        Y=Y,
        T_base_gripper=arm.forward(readings),
        T_cam_target=C_meas,
        true_T_base_gripper=G,
        true_T_cam_target=C,
        joints=q,
        joint_readings=readings,
        errors=errors,
        kinematic_error=kin,
        camera_rotation_deg=float(camera_rotation_deg),
        camera_translation_mm=float(camera_translation_mm),
        base_part=L,
        flange_part=R,
    )


# --------------------------------------------------------------------------------------------
# rendered images


def board_visible(
    board: Board | str, intrinsics: Intrinsics | None = None, margin_px: float = 10.0
) -> Visible:
    """A ``visible`` filter for :func:`simulate_arm`: whether the whole ``board`` (a SPEC or a
    board), at the simulator's target frame ``T_cam_target``, is in the image of ``intrinsics``
    (default :data:`handeye.sim.images.CAMERA`) ``margin_px`` from its edges (needs OpenCV)."""
    from handeye.sim.images import CAMERA, _in_view, board_frame
    from handeye.vision.boards import parse_board

    spec = parse_board(board)
    camera = CAMERA if intrinsics is None else intrinsics
    S = board_frame(spec)

    def visible(T_cam_target: Array) -> NDArray[np.bool_]:
        return np.asarray(_in_view(spec, camera, T_cam_target @ S, margin_px), dtype=bool)

    return visible


@dataclass(frozen=True, eq=False)
class RenderedArmSet:
    """Images of a board rendered along a simulated arm's pose set.

    ``X`` and ``Y`` are the truth of the BOARD frame (:func:`handeye.sim.images.board_frame`):
    eye-in-hand ``Y = data.Y S``, eye-to-hand ``X = data.X S``; ``T_cam_board = true_T_cam_target
    S``. ``robot_path`` holds the reported ``T_base_gripper`` (csv), one per image, in order.
    :attr:`effective_X` and :attr:`effective_Y` are the effective truth of the board frame
    (:class:`ArmData`): ``R X`` and ``L^{-1} Y``.
    """

    data: ArmData
    folder: Path
    image_paths: list[Path]
    robot_path: Path
    board: str
    X: Array
    Y: Array
    T_cam_board: Array
    intrinsics: Intrinsics = field(repr=False)

    @property
    def effective_X(self) -> Array:
        """(4, 4) ``R X`` of the board frame."""
        return self.data.flange_part @ self.X

    @property
    def effective_Y(self) -> Array:
        """(4, 4) ``L^{-1} Y`` of the board frame."""
        return transform_inverse(self.data.base_part) @ self.Y


def render_arm_images(
    folder: str | os.PathLike[str],
    data: ArmData,
    board: Board | str = "chessboard:9x6:0.025",
    *,
    intrinsics: Intrinsics | None = None,
    image_noise: ImageNoise | None = None,
    rng: RandomLike = None,
    supersample: int = 3,
) -> RenderedArmSet:
    """Render ``board`` at ``data``'s true camera poses into ``folder`` (``image_NNN.png``,
    ``robot.csv`` with the reported robot poses, ``truth.json``), through
    :func:`handeye.sim.images.render_camera_view` (the camera, default
    :data:`~handeye.sim.images.CAMERA`, and the degradations, default
    :class:`~handeye.sim.images.ImageNoise`, of that module). Draw ``data`` with
    ``visible=board_visible(board, intrinsics)`` so that every view shows the whole board."""
    from handeye import io
    from handeye.sim.images import CAMERA, ImageNoise, board_frame, write_views
    from handeye.vision.boards import parse_board

    spec = parse_board(board)
    camera = CAMERA if intrinsics is None else intrinsics
    gen = _rng(rng)
    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    S = board_frame(spec)
    T = data.true_T_cam_target @ S
    paths = write_views(root, spec, camera, T, image_noise or ImageNoise(), gen, supersample)
    robot_path = root / "robot.csv"
    io.write_poses(robot_path, data.T_base_gripper, format="csv")
    X, Y = (data.X, data.Y @ S) if data.setup == "eye-in-hand" else (data.X @ S, data.Y)
    truth = {**data.truth(), "board": spec.spec, "X_board": X.tolist(), "Y_board": Y.tolist()}
    truth["X_board_effective"] = (data.flange_part @ X).tolist()
    truth["Y_board_effective"] = (transform_inverse(data.base_part) @ Y).tolist()
    io.atomic_write(root / "truth.json", json.dumps(truth, indent=1) + "\n")
    return RenderedArmSet(data, root, paths, robot_path, spec.spec, X, Y, T, camera)
