r"""A robot arm read from its URDF (the optional extra ``urdf``: yourdfpy), for reachability.

:func:`load_urdf` takes the serial chain from a base link to a tip link (revolute and continuous
joints, fixed ones folded into their neighbours) and returns it as an
:class:`~handeye.sim.arms.Arm` whose forward model is the URDF's: joint ``i`` moves its child
frame by ``T_i(q_i) = O_i Rot(a_i, q_i)`` (``O_i`` the joint's ``<origin>``, ``a_i`` its unit
``<axis>`` in the joint frame), so

.. math::
    T_{base,tip}(q) = \prod_i F_i\, O_i\, \mathrm{Rot}(a_i, q_i) \cdot F_{tip},

``F_i`` the fixed joints between two moving ones. The inverse kinematics is
:func:`~handeye.sim.arms.inverse` (damped least squares within the joint limits) on that model:
:func:`reachable` is the feasibility filter of :func:`handeye.plan` (``handeye plan --urdf``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.estimation.kinematics import Chain
from handeye.geometry import matrix_from_rotvec, rotation_with_z
from handeye.sim.arms import Arm, inverse

__all__ = ["UrdfArm", "load_urdf", "reachable"]

Array = NDArray[np.float64]

#: The joint types a chain may hold: moving (revolute, continuous) and fixed.
MOVING = ("revolute", "continuous")


@dataclass(frozen=True, eq=False)
class UrdfArm(Arm):
    """A serial chain of revolute joints from a URDF (module docstring): the DH fields of
    :class:`~handeye.sim.arms.Arm` are zeros (``a`` gives the number of joints), ``flange`` is
    the fixed transform from the last joint to the tip link.

    Attributes
    ----------
    origins:
        (n, 4, 4) ``F_i O_i``: from the previous joint's moving frame to joint i's frame.
    axes:
        (n, 3) unit joint axes in their joint frames.
    joint_names:
        The moving joints, base to tip.
    """

    origins: Array = None  # type: ignore[assignment]
    axes: Array = None  # type: ignore[assignment]
    joint_names: tuple[str, ...] = ()

    def chain(self) -> Chain:
        """The arm as a :class:`~handeye.estimation.kinematics.Chain`, its joints named as in
        the URDF: ``T_base_tip(q) = prod_i (F_i O_i) Rot(a_i, q_i) F_tip``."""
        return Chain.from_urdf(
            self.origins, self.axes, self.flange, name=self.name, joint_names=self.joint_names
        )

    def links(self, q: npt.ArrayLike) -> Array:
        """``O_i Rot(a_i, q_i)`` (..., n, 4, 4) at joint angles ``q`` (..., n)."""
        q = np.asarray(q, dtype=np.float64)
        T = np.broadcast_to(self.origins, (*q.shape, 4, 4)).copy()
        R = matrix_from_rotvec(q[..., None] * self.axes)
        T[..., :3, :3] = self.origins[..., :3, :3] @ R
        return T

    def joint_frames(self, q: npt.ArrayLike) -> tuple[Array, Array]:
        """Each joint's axis frame (..., n, 4, 4) in the base (its z axis the joint axis, its
        origin on it), and the tip pose (..., 4, 4)."""
        A = self.links(q)
        T = np.broadcast_to(np.eye(4), (*A.shape[:-3], 4, 4))
        frames = []
        for i in range(self.dof):  # a loop over the joints, not over poses
            at = T @ self.origins[i]
            frame = at.copy()
            frame[..., :3, :3] = at[..., :3, :3] @ rotation_with_z(self.axes[i])
            frames.append(frame)
            T = T @ A[..., i, :, :]
        return np.stack(frames, axis=-3), T @ self.flange


def _load(path: str | Path) -> Any:
    try:
        import yourdfpy
    except ImportError:
        raise InputError(
            "reading a URDF needs the optional extra 'urdf' (yourdfpy): pip install 'handeye[urdf]'"
        ) from None
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        return yourdfpy.URDF.load(
            str(path),
            build_scene_graph=False,
            load_meshes=False,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
        )
    except Exception as error:  # lxml and yourdfpy raise many kinds
        raise InputError(f"{path}: not a readable URDF ({error})") from None


def _chain(robot: Any, base: str, tip: str, where: str) -> list[Any]:
    """The joints from ``base`` down to ``tip``, in order."""
    links = {link.name for link in robot.robot.links}
    for name, what in ((base, "base"), (tip, "tip")):
        if name not in links:
            raise InputError(
                f"{where}: no link {name!r} (the {what}); links: {', '.join(sorted(links))}"
            )
    parent_joint = {j.child: j for j in robot.robot.joints}
    chain, link = [], tip
    while link != base:
        if link not in parent_joint:
            raise InputError(f"{where}: link {tip!r} is not below {base!r}")
        joint = parent_joint[link]
        chain.append(joint)
        link = joint.parent
    return chain[::-1]


def load_urdf(path: str | Path, tip: str, base: str | None = None) -> UrdfArm:
    """The chain from ``base`` (default the URDF's root link) to ``tip`` as an arm
    (module docstring).

    Raises
    ------
    InputError
        Without the ``urdf`` extra, for a missing or unreadable file, unknown links, a tip not
        below the base, a joint that is neither revolute, continuous nor fixed, or a chain
        without moving joints.
    """
    robot = _load(path)
    if base is None:
        roots = sorted({k.name for k in robot.robot.links} - {j.child for j in robot.robot.joints})
        if len(roots) != 1:
            raise InputError(f"{path}: no single root link ({roots}); give the base link")
        base = roots[0]
    origins, axes, lower, upper, names = [], [], [], [], []
    fixed = np.eye(4)
    for joint in _chain(robot, base, tip, str(path)):
        O = np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=np.float64)
        if joint.type == "fixed":
            fixed = fixed @ O
            continue
        if joint.type not in MOVING:
            raise InputError(
                f"{path}: joint {joint.name!r} is {joint.type}: the chain may hold only "
                "revolute, continuous and fixed joints"
            )
        axis = np.array([1.0, 0.0, 0.0]) if joint.axis is None else np.asarray(joint.axis, float)
        limit = joint.limit
        lo = -np.pi if limit is None or limit.lower is None else float(limit.lower)
        hi = np.pi if limit is None or limit.upper is None else float(limit.upper)
        if joint.type == "continuous":
            lo, hi = -np.pi, np.pi
        origins.append(fixed @ O)
        axes.append(axis / np.linalg.norm(axis))
        lower.append(lo)
        upper.append(hi)
        names.append(joint.name)
        fixed = np.eye(4)
    if not names:
        raise InputError(f"{path}: no revolute joint between {base!r} and {tip!r}")
    n = len(names)
    q_min, q_max = np.array(lower), np.array(upper)
    zeros = np.zeros(n)
    return UrdfArm(
        name=f"{Path(path).name}:{base}->{tip}",
        convention="urdf",
        a=zeros,
        d=zeros,
        alpha=zeros,
        offset=zeros,
        q_min=q_min,
        q_max=q_max,
        flange=fixed,
        home=np.clip(zeros, q_min, q_max),
        table=np.zeros(3),
        stand=np.zeros(3),
        origins=np.array(origins),
        axes=np.array(axes),
        joint_names=tuple(names),
    )


def reachable(arm: Arm, *, rng: int = 0, restarts: int = 4) -> Callable[[Array], NDArray[np.bool_]]:
    """The feasibility filter of :func:`handeye.plan`: ``feasible(T_base_gripper (m, 4, 4)) ->
    (m,) bool``, True where the arm's inverse kinematics reaches the pose within its joint
    limits (:func:`~handeye.sim.arms.inverse`)."""
    gen = np.random.default_rng(rng)

    def feasible(T_base_gripper: Array) -> NDArray[np.bool_]:
        return inverse(arm, T_base_gripper, rng=gen, restarts=restarts)[1]

    return feasible
