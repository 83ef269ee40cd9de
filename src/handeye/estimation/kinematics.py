r"""The robot's kinematics as a model of its systematic error: a serial chain whose links are a
little off, estimated with X and Y from the joint readings and the camera.

Chain (:class:`Chain`). ``n`` revolute joints; joint ``i`` turns by ``q_i`` about the unit axis
``a_i`` of its frame, and fixed transforms ``O_0 ... O_n`` (the links) join them:

.. math::
    T_{base,gripper}(q) = O_0\, \mathrm{Rot}(a_1, q_1)\, O_1\, \mathrm{Rot}(a_2, q_2) \cdots
        \mathrm{Rot}(a_n, q_n)\, O_n .

Denavit-Hartenberg tables (standard and modified) and URDF chains are written this way
(:meth:`Chain.from_dh`, :meth:`Chain.from_urdf`).

Error model. A real arm's links are not those of its table: joint zero offsets, link lengths,
twists and lateral offsets, each a small rigid error of a link. The TRUE chain is the nominal one
with each inner link ``O_i`` (``i = 1 .. n-1``) followed by a small transform ``E_i``; the errors
of ``O_0`` and of the first joint's zero are a constant transform in the base frame (``Y``
absorbs them, eye-in-hand and eye-to-hand alike), those of ``O_n`` and of the last joint's zero
a constant transform in the flange frame (``X`` absorbs them): only the inner ``E_i`` change how
the flange moves with the joints, and only they are estimated (a joint zero offset of joint
``i + 1`` is the rotation of ``E_i`` about ``a_{i+1}``). Directions of the ``E_i`` that the data
cannot tell apart (an offset along a joint axis moved from one link to the next) are held by a
Gaussian prior ``E_i ~ N(0, diag(s_rot^2 I, s_trans^2 I))`` (a calibrated industrial arm: a few
hundredths of a degree, a few tenths of a millimetre), whose size :func:`choose_robot_model`
chooses by held-out prediction.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.geometry import matrix_from_rotvec, transform_from

__all__ = ["Chain"]

Array = NDArray[np.float64]


def _rx(angle: float) -> Array:
    c, s = np.cos(angle), np.sin(angle)
    return transform_from(np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]), np.zeros(3))


def _rz(angle: float) -> Array:
    c, s = np.cos(angle), np.sin(angle)
    return transform_from(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.zeros(3))


def _translation(x: float = 0.0, z: float = 0.0) -> Array:
    return transform_from(np.eye(3), np.array([x, 0.0, z]))


@dataclass(frozen=True, eq=False)
class Chain:
    """A serial chain of revolute joints (module docstring).

    Attributes
    ----------
    links:
        (n + 1, 4, 4) the fixed transforms ``O_0 .. O_n``: base to the first joint's frame, joint
        ``i``'s frame (after its rotation) to joint ``i + 1``'s, the last joint's to the flange.
    axes:
        (n, 3) unit joint axes, each in its joint's frame.
    joint_names:
        The joints, base to flange (``joint_1 ..`` when not named).
    name:
        What the chain is (an arm's name, a URDF's base and tip).
    """

    links: Array
    axes: Array
    joint_names: tuple[str, ...] = ()
    name: str = "chain"
    _unit_axes: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        links = np.asarray(self.links, dtype=np.float64)
        axes = np.asarray(self.axes, dtype=np.float64)
        n = len(axes)
        if n < 2 or axes.shape != (n, 3) or links.shape != (n + 1, 4, 4):
            raise InputError(
                f"a chain needs n >= 2 joint axes (n, 3) and n + 1 links (n + 1, 4, 4); got "
                f"axes {axes.shape} and links {links.shape}"
            )
        norms = np.linalg.norm(axes, axis=1)
        if not (np.all(np.isfinite(links)) and np.all(norms > 0)):
            raise InputError("a chain's links must be finite and its axes non-zero")
        names = tuple(self.joint_names) or tuple(f"joint_{i + 1}" for i in range(n))
        if len(names) != n:
            raise InputError(f"a chain of {n} joints needs {n} joint names; got {len(names)}")
        object.__setattr__(self, "links", links)
        object.__setattr__(self, "axes", axes)
        object.__setattr__(self, "joint_names", names)
        object.__setattr__(self, "_unit_axes", axes / norms[:, None])

    @property
    def dof(self) -> int:
        return len(self.axes)

    @classmethod
    def from_dh(
        cls,
        convention: str,
        a: npt.ArrayLike,
        d: npt.ArrayLike,
        alpha: npt.ArrayLike,
        offset: npt.ArrayLike | None = None,
        flange: npt.ArrayLike | None = None,
        *,
        name: str = "dh",
        joint_names: tuple[str, ...] = (),
    ) -> Chain:
        """A Denavit-Hartenberg table as a chain: ``convention`` ``"standard"`` (``A_i =
        Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``) or ``"modified"`` (Craig: ``A_i =
        Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)``, row ``i`` holding ``a_{i-1}`` and
        ``alpha_{i-1}``), ``theta_i = q_i + offset_i``, then the fixed ``flange``: the flange
        pose is ``A_1 .. A_n flange``. Metres and radians."""
        a, d, alpha = (np.asarray(v, dtype=np.float64) for v in (a, d, alpha))
        n = len(a)
        off = np.zeros(n) if offset is None else np.asarray(offset, dtype=np.float64)
        F = np.eye(4) if flange is None else np.asarray(flange, dtype=np.float64)
        if not (d.shape == alpha.shape == off.shape == (n,)):
            raise InputError("a DH table needs a, d, alpha and offset of one length each")
        if convention == "standard":  # O_0 = I, O_i = Rz(off_i) Tz(d_i) Tx(a_i) Rx(alpha_i)
            link = [_rz(off[i]) @ _translation(a[i], d[i]) @ _rx(alpha[i]) for i in range(n)]
            links = [np.eye(4), *link[:-1], link[-1] @ F]
        elif convention == "modified":  # O_0 = Rx(alpha_0) Tx(a_0), O_i = Rz Tz Rx(alpha_i) Tx(a_i)
            head = [_rx(alpha[i]) @ _translation(a[i]) for i in range(n)]
            tail = [_rz(off[i]) @ _translation(z=d[i]) for i in range(n)]
            links = [head[0], *(tail[i] @ head[i + 1] for i in range(n - 1)), tail[-1] @ F]
        else:
            raise InputError(f"unknown DH convention {convention!r}: use standard or modified")
        return cls(np.array(links), np.tile([0.0, 0.0, 1.0], (n, 1)), joint_names, name)

    @classmethod
    def from_urdf(
        cls,
        origins: npt.ArrayLike,
        axes: npt.ArrayLike,
        tip: npt.ArrayLike,
        *,
        name: str = "urdf",
        joint_names: tuple[str, ...] = (),
    ) -> Chain:
        """A URDF chain as a chain: ``origins`` (n, 4, 4) each moving joint's ``<origin>`` (the
        fixed joints before it folded in), ``axes`` (n, 3) their ``<axis>``, ``tip`` the fixed
        transform from the last joint to the tip link: ``T = prod_i origin_i Rot(axis_i, q_i)
        tip``."""
        origins = np.asarray(origins, dtype=np.float64)
        links = np.concatenate([origins, np.asarray(tip, dtype=np.float64)[None]], axis=0)
        return cls(links, axes, joint_names, name)

    def check_joints(self, joints: npt.ArrayLike, n_poses: int) -> Array:
        """``joints`` as an (n_poses, dof) array of finite angles (InputError naming the pose
        and the joint otherwise)."""
        q = np.asarray(joints, dtype=np.float64)
        if q.shape != (n_poses, self.dof):
            raise InputError(
                f"joints must be ({n_poses}, {self.dof}): one reading of each of the "
                f"{self.dof} joints of {self.name} per robot pose; got shape {q.shape}"
            )
        bad = np.argwhere(~np.isfinite(q))
        if len(bad):
            i, j = bad[0]
            raise InputError(f"joints: pose {i}, {self.joint_names[j]} is {q[i, j]}")
        return q

    def forward(self, q: npt.ArrayLike, errors: Array | None = None) -> Array:
        """Flange poses (..., 4, 4) at joint angles ``q`` (..., n), with the inner link errors
        ``errors`` (n - 1, 4, 4) (``O_i E_i``; None: the nominal chain)."""
        return self.partials(q, errors)[0]

    def partials(self, q: npt.ArrayLike, errors: Array | None = None) -> tuple[Array, Array]:
        """The flange poses ``G`` (..., 4, 4) and, for each inner link, what follows its error
        ``E_i``: ``S_i = Rot(a_{i+1}, q_{i+1}) O_{i+1} E_{i+1} .. O_n`` (..., n - 1, 4, 4), so
        that ``G = (O_0 Rot(a_1, q_1) .. O_i) E_i S_i``."""
        q = np.asarray(q, dtype=np.float64)
        n = self.dof
        rot = np.zeros((*q.shape, 4, 4))
        rot[..., :3, :3] = matrix_from_rotvec(q[..., None] * self._unit_axes)
        rot[..., 3, 3] = 1.0
        links = self.links.copy()
        if errors is not None:
            links[1:n] = links[1:n] @ errors
        after = np.empty((*q.shape[:-1], n - 1, 4, 4))
        S = rot[..., n - 1, :, :] @ links[n]
        for i in range(n - 2, -1, -1):  # a loop over the joints, not over poses
            after[..., i, :, :] = S
            S = rot[..., i, :, :] @ links[i + 1] @ S
        return links[0] @ S, after
