r"""Layer 2: from absolute poses to relative motions.

Both setups reduce to one chain of poses ``C[i]`` with ``T_base_gripper[i] @ X @ C[i] = Y``:

- eye-in-hand: ``X = T_gripper_cam``, ``Y = T_base_target``, ``C[i] = T_cam_target[i]``;
- eye-to-hand: ``X = T_gripper_target``, ``Y = T_base_cam``, ``C[i] = inv(T_cam_target[i])``.

For a pair of poses ``(i, j)`` the motions

.. math:: A_{ij} = T_{base,gripper,i}^{-1}\, T_{base,gripper,j}, \qquad B_{ij} = C_i\, C_j^{-1}

satisfy ``A_ij @ X = X @ B_ij`` (eliminate Y between poses i and j). As dual quaternions
``a_ij = conj(g_i) g_j`` and ``b_ij = c_i conj(c_j)``, so a chunk of motions costs two dual
quaternion products per pair, computed from the n absolute poses once converted.

Selection: :func:`select_motions` keeps a subset (drops near-identity motions and repeated
rotation axes) in one pass, holding only what it keeps.

Pairings: ``"all"`` (every ``i < j``; the default of the closed forms, about 20% more accurate
than consecutive pairs), ``"consecutive"`` (``(i, i+1)``) and ``"reference"`` (``(r, j)`` for one
reference pose r). Motions are produced in chunks of bounded size, so the n(n-1)/2 pairs of a large
data set never exist at once.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any, Literal, get_args

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.geometry import (
    dualquat_conjugate,
    dualquat_from_transform,
    dualquat_left_matrix,
    dualquat_multiply,
    dualquat_scalar,
    quat_angle,
    quat_multiply,
    transform_inverse,
)
from handeye.validation import check_same_length, check_transforms

__all__ = [
    "CHUNK_SIZE",
    "DEFAULT_MIN_AXIS_SEPARATION_DEG",
    "DEFAULT_MIN_ROTATION_DEG",
    "HALF_TURN_W",
    "PAIRINGS",
    "SETUPS",
    "SIGN_POSES",
    "MotionArrays",
    "MotionChunk",
    "Motions",
    "Pairing",
    "PoseMotions",
    "SelectedMotions",
    "SelectionReport",
    "Setup",
    "align_signs",
    "all_pair_indices",
    "camera_chain",
    "checked_motions",
    "checked_poses",
    "pair_count",
    "pair_indices",
    "select_motions",
    "spaced_indices",
    "synchronise_signs",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The setup: camera on the gripper (X = T_gripper_cam) or fixed (X = T_gripper_target).
Setup = Literal["eye-in-hand", "eye-to-hand"]
#: Motions of the AX=XB solvers: all pairs, consecutive poses, or every pose against the first.
Pairing = Literal["all", "consecutive", "reference"]
SETUPS: tuple[Setup, ...] = get_args(Setup)
PAIRINGS: tuple[Pairing, ...] = get_args(Pairing)
#: Motions per chunk: 32768 motions keep every intermediate array of a solver under ~15 MB.
CHUNK_SIZE = 32768
#: Motions whose ``|w|`` (cosine of the half angle) is below this, within 5.7 degrees of a half
#: turn, get their sign from the solution rather than from the dual scalar part alone.
HALF_TURN_W = 0.05
#: Beyond this many poses, :func:`synchronise_signs` takes its two-step paths through this many
#: evenly spaced poses (O(n) time; every pose up to this many).
SIGN_POSES = 200


def camera_chain(T_cam_target: npt.ArrayLike, setup: str) -> Array:
    """The chain ``C[i]`` with ``T_base_gripper[i] @ X @ C[i] = Y`` for the given setup."""
    T = np.asarray(T_cam_target, dtype=np.float64)
    if setup == "eye-in-hand":
        return T
    if setup == "eye-to-hand":
        return transform_inverse(T)
    raise InputError(f"unknown setup {setup!r}; expected one of: {', '.join(SETUPS)}")


def _check_pairing(n: int, pairing: str, reference: int) -> None:
    if pairing not in PAIRINGS:
        raise InputError(f"unknown pairing {pairing!r}; expected one of: {', '.join(PAIRINGS)}")
    if pairing == "reference" and not -n <= reference < n:
        raise InputError(f"reference pose {reference} is out of range for {n} poses")


def pair_count(n: int, pairing: str = "all") -> int:
    """Number of motions that ``pairing`` makes from ``n`` poses."""
    _check_pairing(n, pairing, 0)
    if n < 2:
        return 0
    return n * (n - 1) // 2 if pairing == "all" else n - 1


def pair_indices(
    n: int, pairing: str = "all", reference: int = 0, start: int = 0, stop: int | None = None
) -> tuple[IntArray, IntArray]:
    """Pose indices ``(i, j)`` of the motions ``start:stop`` of a pairing.

    For ``"all"`` the pairs are in row-major upper-triangular order ``(0,1), (0,2), ..., (n-2,n-1)``
    and are computed in closed form from their flat index, so any slice costs only its length.
    """
    _check_pairing(n, pairing, reference)
    total = pair_count(n, pairing)
    stop = total if stop is None else min(stop, total)
    p = np.arange(start, stop, dtype=np.int64)
    if pairing == "consecutive":
        return p, p + 1
    if pairing == "reference":
        r = reference % n
        j = p + (p >= r)
        return np.full_like(p, r), j
    return all_pair_indices(n, p)


def all_pair_indices(n: int, p: IntArray) -> tuple[IntArray, IntArray]:
    """Pose indices ``(i, j)``, ``i < j``, of the flat indices ``p`` of the ``"all"`` pairing
    (row-major upper-triangular order), in closed form: any set of pairs costs only its size."""
    p = np.asarray(p, dtype=np.int64)
    # Row i starts at flat index i*n - i*(i+1)/2; invert the quadratic, then fix rounding.
    pf = p.astype(np.float64)
    i = np.floor((2 * n - 1 - np.sqrt((2 * n - 1) ** 2 - 8 * pf)) / 2).astype(np.int64)
    row_start = i * n - i * (i + 1) // 2
    i = np.where(p < row_start, i - 1, i)
    row_start = i * n - i * (i + 1) // 2
    next_start = (i + 1) * n - (i + 1) * (i + 2) // 2
    i = np.where(p >= next_start, i + 1, i)
    row_start = i * n - i * (i + 1) // 2
    j = p - row_start + i + 1
    return i, j


def synchronise_signs(g: Array, c: Array, chunk_size: int = CHUNK_SIZE) -> Array:
    """Signs (n,) for the chain dual quaternions ``c`` that make every pair's motions agree.

    ``g~_i x~ c~_i = +-y~`` with a sign per pose; choosing the sign of each ``c~_i`` so that it is
    ``+y~`` for all i makes ``a~_ij = x~ b~_ij conj(x~)`` hold with the same sign for every pair,
    near half turns included, with no per-pair decision. The right signs make the dual scalar
    parts agree, ``m_ij = Sc(a~_ij) . Sc(b~_ij) >= 0``, for every pair (eq. 15); flipping pose i
    flips row and column i of ``M = [m_ij]``. So ``M ~ D |M| D`` with ``D = diag(s)``, and the
    two-step product ``M M[:, r]`` (paths through any pose) has the signs ``s_i s_r``. ``M`` is
    formed a block of rows at a time from Gram matrices of the dual quaternions: with
    ``Sc(conj(p~) q~) = (p . q, p . q' + p' . q)`` (real parts p, q). Beyond ``SIGN_POSES``
    poses the paths go through ``SIGN_POSES`` evenly spaced poses K only, ``v = M[:, K] M[K, r]``
    with r the most decisive of K (O(n K) time, the same signs while most paths are right).
    """
    n = len(g)
    # the paths go through at most SIGN_POSES poses (evenly spaced): O(n) for large n
    K = spaced_indices(n, SIGN_POSES)
    gk, ck = (g, c) if n <= SIGN_POSES else (g[K], c[K])
    block = max(1, chunk_size // len(gk))  # rows per block: memory independent of the pair count

    def rows(I: slice | IntArray) -> Array:
        w_a = g[I, :4] @ gk[:, :4].T
        wd_a = g[I, :4] @ gk[:, 4:].T + g[I, 4:] @ gk[:, :4].T
        w_b = c[I, :4] @ ck[:, :4].T
        wd_b = c[I, :4] @ ck[:, 4:].T + c[I, 4:] @ ck[:, :4].T
        return np.asarray(w_a * w_b + wd_a * wd_b)

    def row_blocks() -> Iterator[Array]:
        for k in range(0, n, block):
            yield rows(slice(k, k + block))

    cached = list(row_blocks()) if n <= block else None

    def blocks() -> Iterable[Array]:
        return cached if cached is not None else row_blocks()

    # the reference pose: the one with the most decisive pairs (largest row sum of |M|), among
    # the path poses beyond SIGN_POSES (one pass over the rows then)
    if n <= SIGN_POSES:
        r = int(np.argmax(np.concatenate([np.abs(M).sum(axis=1) for M in blocks()])))
    else:
        r = int(K[np.argmax(np.abs(rows(K)).sum(axis=1))])
    col = rows(slice(r, r + 1))[0]
    v = np.concatenate([M @ col for M in blocks()])
    return np.where(v < 0, -1.0, 1.0)


def spaced_indices(n: int, k: int) -> IntArray:
    """``min(k, n)`` evenly spaced indices of ``range(n)`` (deterministic subsamples)."""
    return np.unique(np.linspace(0, n - 1, min(k, n)).round().astype(np.int64))


@dataclass(frozen=True)
class MotionChunk:
    """A chunk of k motions as dual quaternions: ``a`` (k, 8) of ``A`` (the gripper motion) and
    ``b`` (k, 8) of ``B`` (the camera-side motion), with ``A @ X = X @ B``.

    ``index`` (k,) numbers the motions within their set; ``i``, ``j`` are the pose indices of each
    motion when the motions come from poses (else ``None``). ``aligned`` is True when the signs of
    ``a`` and ``b`` already agree (motions from sign-synchronised poses).
    """

    a: Array
    b: Array
    index: IntArray
    i: IntArray | None = None
    j: IntArray | None = None
    aligned: bool = False

    def take(self, which: slice | IntArray | NDArray[np.bool_]) -> MotionChunk:
        """The motions ``which`` (a slice, indices or a mask) of this chunk."""
        return MotionChunk(
            self.a[which],
            self.b[which],
            self.index[which],
            None if self.i is None else self.i[which],
            None if self.j is None else self.j[which],
            aligned=self.aligned,
        )


class Motions:
    """A set of relative motions ``A[k] @ X = X @ B[k]``, produced in chunks of bounded size."""

    count: int

    def chunks(self, size: int = CHUNK_SIZE) -> Iterator[MotionChunk]:
        """Yield the motions in order, in chunks of at most ``size`` motions."""
        raise NotImplementedError  # pragma: no cover - abstract

    def all(self) -> MotionChunk:
        """Every motion in one chunk (for small sets and tests)."""
        parts = list(self.chunks(max(self.count, 1)))
        if len(parts) == 1:
            return parts[0]
        first = parts[0]

        def cat(field: str) -> NDArray[Any]:
            return np.concatenate([getattr(p, field) for p in parts])

        return MotionChunk(
            cat("a"), cat("b"), cat("index"), cat("i"), cat("j"), aligned=first.aligned
        )


class MotionArrays(Motions):
    """Motions given directly as 4x4 arrays (validated), ``A[k] @ X = X @ B[k]``."""

    def __init__(self, A: npt.ArrayLike, B: npt.ArrayLike) -> None:
        self.A = np.asarray(A, dtype=np.float64)
        self.B = np.asarray(B, dtype=np.float64)
        self.count = len(self.A)

    def chunks(self, size: int = CHUNK_SIZE) -> Iterator[MotionChunk]:
        for start in range(0, self.count, size):
            stop = min(start + size, self.count)
            index = np.arange(start, stop, dtype=np.int64)
            a = dualquat_from_transform(self.A[start:stop])
            b = dualquat_from_transform(self.B[start:stop])
            yield MotionChunk(a, b, index)


class PoseMotions(Motions):
    """Motions between pairs of absolute poses of the chain ``T_base_gripper[i] @ X @ C[i] = Y``
    (validated; see :func:`camera_chain`).

    Attributes
    ----------
    g, c:
        (n, 8) dual quaternions of ``T_base_gripper`` and of ``C``, the signs of ``c`` synchronised
        (:func:`synchronise_signs`), so every motion's ``a~`` and ``b~`` agree in sign.
    """

    def __init__(
        self,
        T_base_gripper: npt.ArrayLike,
        C: npt.ArrayLike,
        pairing: str = "all",
        reference: int = 0,
    ) -> None:
        G, C = np.asarray(T_base_gripper, dtype=np.float64), np.asarray(C, dtype=np.float64)
        both = dualquat_from_transform(np.concatenate([G, C]))
        g, c = both[: len(G)], both[len(G) :]
        _check_pairing(len(g), pairing, reference)
        self._set(g, c * synchronise_signs(g, c)[:, None], pairing, reference)

    def _set(self, g: Array, c: Array, pairing: str, reference: int) -> None:
        self.g, self.c = g, c
        self.pairing = pairing
        self.reference = reference
        self.count = pair_count(len(g), pairing)

    @property
    def n_poses(self) -> int:
        return len(self.g)

    def sign_flips(self, x: Array) -> Array:
        """Signs (n,) that make the chain agree with a solution ``x~``: the real part
        ``y_i = g_i x c_i`` of ``g~_i x~ c~_i = +-y~`` must have one sign for every pose; -1 marks
        the poses on the minority side of the mean direction of the ``y_i``."""
        y = quat_multiply(quat_multiply(self.g[:, :4], x[:4]), self.c[:, :4])
        # the direction of the y_i, each aligned with the first one first
        direction = np.where(y @ y[0] < 0, -1.0, 1.0) @ y
        side = np.where(y @ direction < 0, -1.0, 1.0)
        return side if np.sum(side) >= 0 else -side

    def with_flipped(self, flips: Array) -> PoseMotions:
        """The same motions with the chain signs multiplied by ``flips`` (n,)."""
        other = PoseMotions.__new__(PoseMotions)
        other._set(self.g, self.c * flips[:, None], self.pairing, self.reference)
        return other

    def chunks(self, size: int = CHUNK_SIZE) -> Iterator[MotionChunk]:
        if self.pairing == "all":
            yield from self._all_pairs(size)
            return
        for start in range(0, self.count, size):
            stop = min(start + size, self.count)
            i, j = pair_indices(self.n_poses, self.pairing, self.reference, start, stop)
            yield self.pairs(i, j, np.arange(start, stop, dtype=np.int64))

    def pairs(self, i: IntArray, j: IntArray, index: IntArray) -> MotionChunk:
        """The motions of the pose pairs ``(i, j)``, numbered ``index`` (``CHUNK_SIZE`` products
        at a time, so that the intermediates stay bounded)."""
        a, b = np.empty((len(i), 8)), np.empty((len(i), 8))
        for k in range(0, len(i), CHUNK_SIZE):
            I, J = i[k : k + CHUNK_SIZE], j[k : k + CHUNK_SIZE]
            a[k : k + CHUNK_SIZE] = dualquat_multiply(dualquat_conjugate(self.g[I]), self.g[J])
            b[k : k + CHUNK_SIZE] = dualquat_multiply(self.c[I], dualquat_conjugate(self.c[J]))
        return MotionChunk(a, b, index, i, j, aligned=True)

    def _all_pairs(self, size: int) -> Iterator[MotionChunk]:
        """All pairs, a block of rows i at a time: ``a~_ij = L(conj(g~_i)) g~_j`` and
        ``b~_ij = L(c~_i) conj(c~_j)`` for the whole block are two matrix products."""
        g, c = self.g, self.c
        n = len(g)
        c_conj = dualquat_conjugate(c)
        rows = max(1, size // n)
        cols = np.arange(n)
        for i0 in range(0, n - 1, rows):
            I = np.arange(i0, min(i0 + rows, n - 1))
            La = dualquat_left_matrix(dualquat_conjugate(g[I])).reshape(-1, 8)
            Lb = dualquat_left_matrix(c[I]).reshape(-1, 8)
            upper = cols[None, :] > I[:, None]
            a = (La @ g.T).reshape(len(I), 8, n).transpose(0, 2, 1)[upper]
            b = (Lb @ c_conj.T).reshape(len(I), 8, n).transpose(0, 2, 1)[upper]
            i, j = np.nonzero(upper)
            i = I[i]
            index = i * n - i * (i + 1) // 2 + (j - i - 1)
            yield MotionChunk(a, b, index, i, j, aligned=True)

    def pair_moments(self) -> Array:
        """``sum_{i<j} z_ij z_ij^T`` (12, 12) over all pairs of the vector parts
        ``z_ij = (a_ij, a'_ij, b_ij, b'_ij)`` of both motions, in O(n).

        Both motions are bilinear in the poses, ``a~_ij = L(conj(g~_i)) g~_j`` and
        ``b~_ij = L(c~_i) conj(c~_j)``, so the double sum factors, e.g.
        ``sum_ij a~ a~^T = sum_i L_i (sum_j g~_j g~_j^T) L_i^T``. Over ordered pairs each motion
        appears once as itself and once inverted (``conj``, which negates both vector parts) and
        ``i = j`` gives the identity (zero vector parts), so the vector-part block of the ordered
        sum is twice the sum over ``i < j``.
        """
        g, c = self.g, self.c
        n = len(g)
        vec = [1, 2, 3, 5, 6, 7]  # vector parts of the real and the dual quaternion
        # z_ij = Lam_i w_j: Lam_i = diag(L(conj(g~_i)), L(c~_i)) (vector rows),
        # w_j = (g~_j, conj(c~_j))
        lam = np.zeros((n, 12, 16))
        lam[:, :6, :8] = dualquat_left_matrix(dualquat_conjugate(g))[:, vec]
        lam[:, 6:, 8:] = dualquat_left_matrix(c)[:, vec]
        w = np.concatenate([g, dualquat_conjugate(c)], axis=1)
        lw = (lam.reshape(n * 12, 16) @ (w.T @ w)).reshape(n, 12, 16)
        # sum_i lw_i lam_i^T as one matrix product over the stacked (i, column) index
        flat = lam.transpose(1, 0, 2).reshape(12, n * 16)
        return 0.5 * (lw.transpose(1, 0, 2).reshape(12, n * 16) @ flat.T)

    def partner_chunks(self, partners: IntArray, size: int = CHUNK_SIZE) -> Iterator[MotionChunk]:
        """The motions of every pose i with every partner pose j (row-major: all partners of
        pose 0, then of pose 1, ...; i = j included), a block of poses at a time, as matrix
        products like :meth:`_all_pairs`: n times ``len(partners)`` motions in O(size) memory."""
        g, c = self.g, self.c
        n, k = len(g), len(partners)
        gp, cp = g[partners], dualquat_conjugate(c[partners])
        rows = max(1, size // k)
        for i0 in range(0, n, rows):
            I = np.arange(i0, min(i0 + rows, n))
            La = dualquat_left_matrix(dualquat_conjugate(g[I])).reshape(-1, 8)
            Lb = dualquat_left_matrix(c[I]).reshape(-1, 8)
            a = (La @ gp.T).reshape(len(I), 8, k).transpose(0, 2, 1).reshape(-1, 8)
            b = (Lb @ cp.T).reshape(len(I), 8, k).transpose(0, 2, 1).reshape(-1, 8)
            i, j = np.repeat(I, k), np.tile(partners, len(I))
            yield MotionChunk(a, b, np.arange(len(i), dtype=np.int64), i, j, aligned=True)

    def sampled_pairs(self, count: int) -> MotionChunk:
        """About ``count`` motions of the ``"all"`` pairing, evenly spaced in its order (flat
        indices ``0, s, 2 s, ...`` with ``s = max(1, pairs // count)``): every pair when there
        are at most ``count``, and never more than that sample in memory."""
        step = max(1, pair_count(self.n_poses) // count)
        p = np.arange(0, pair_count(self.n_poses), step, dtype=np.int64)
        i, j = all_pair_indices(self.n_poses, p)
        return self.pairs(i, j, p)

    def small_rotation_pairs(
        self, min_angle: float, chunk_size: int = CHUNK_SIZE
    ) -> tuple[IntArray, IntArray]:
        """Pairs ``i < j`` (all-pairs order) whose gripper or camera motion rotates by at most
        ``min_angle``: ``|g_i . g_j| >= cos(min_angle / 2)`` on the real parts (same for c).

        The candidates are the near neighbours of each real part among the real parts and their
        negatives (a k-d tree, O(n log n) plus the pairs found, ``|q_i -+ q_j|^2 = 2 -+ 2 q_i .
        q_j``), then tested exactly; ``chunk_size`` is kept for the callers' signature."""
        from scipy.spatial import cKDTree

        n = len(self.g)
        cos_half = np.cos(0.5 * min_angle)
        radius = np.sqrt(max(2.0 - 2.0 * cos_half, 0.0)) * (1.0 + 1e-6) + 1e-12
        found: list[IntArray] = []
        for q in (self.g[:, :4], self.c[:, :4]):
            pairs = cKDTree(np.concatenate([q, -q])).query_pairs(radius, output_type="ndarray")
            i, j = np.sort(pairs % n, axis=1).T
            keep = (i < j) & (np.abs(np.sum(q[i] * q[j], axis=1)) >= cos_half)
            found.append(i[keep] * n + j[keep])
        # unique pairs in all-pairs order (i, then j), both sides merged
        key = np.unique(np.concatenate(found).astype(np.int64))
        return key // n, key % n


#: Motions rotating less than this (degrees) on either side are dropped by :func:`select_motions`.
DEFAULT_MIN_ROTATION_DEG = 2.0
#: Motions whose gripper rotation axis is within this angle (degrees) of a kept motion's axis are
#: dropped by :func:`select_motions`.
DEFAULT_MIN_AXIS_SEPARATION_DEG = 1.0


@dataclass(frozen=True)
class SelectionReport:
    """What :func:`select_motions` did: ``total`` motions seen, ``kept``, and the dropped ones by
    reason: ``small_rotation`` (either side rotates less than ``min_rotation_deg``) and
    ``duplicate_axis`` (gripper axis within ``min_axis_separation_deg`` of a kept one)."""

    total: int
    kept: int
    small_rotation: int
    duplicate_axis: int
    min_rotation_deg: float
    min_axis_separation_deg: float


class SelectedMotions(Motions):
    """A subset of a motion set, held in memory (only the motions kept), in the original order of
    selection; each chunk keeps the original motion numbers (``index``), pose indices and signs."""

    def __init__(self, kept: MotionChunk) -> None:
        self.kept = kept
        self.count = len(kept.index)

    def chunks(self, size: int = CHUNK_SIZE) -> Iterator[MotionChunk]:
        for start in range(0, self.count, size):
            yield self.kept.take(slice(start, start + size))


def _near_any(axes: Array, others: Array, cos_sep: float, block: int = 512) -> NDArray[np.bool_]:
    """(k,) True where an axis is within the separation of one of ``others`` (as lines), in blocks
    of both, so that no (k, kept) matrix is formed."""
    near = np.zeros(len(axes), dtype=bool)
    for r in range(0, len(axes), block):
        for s in range(0, len(others), block):
            dots = np.abs(axes[r : r + block] @ others[s : s + block].T)
            near[r : r + block] |= dots.max(axis=1) >= cos_sep
    return near


def select_motions(
    motions: Motions,
    *,
    min_rotation_deg: float = DEFAULT_MIN_ROTATION_DEG,
    min_axis_separation_deg: float = DEFAULT_MIN_AXIS_SEPARATION_DEG,
    chunk_size: int = CHUNK_SIZE,
) -> tuple[SelectedMotions, SelectionReport]:
    """Drop the motions that carry (almost) no rotation axis and those whose axis repeats one kept.

    One pass over the chunks. A motion is dropped when its gripper or camera-side rotation is below
    ``min_rotation_deg`` (a near-identity motion has an axis decided by noise), or when its gripper
    rotation axis (as a line direction, ``n`` and ``-n`` alike) is within
    ``min_axis_separation_deg`` of the axis of a motion already kept (0 disables this test).
    Greedy: chunks in order, within a chunk the larger rotations first, so of a group of motions
    about one axis the one that rotates most is kept. Memory holds the kept motions only; the
    greedy step loops over kept motions, each test vectorised over the chunk, and at most about
    ``2 / sep^2`` axes fit on the sphere at separation ``sep`` (radians).

    Returns
    -------
    (SelectedMotions, SelectionReport)
    """
    if min_rotation_deg < 0 or min_axis_separation_deg < 0:
        raise InputError(
            f"selection thresholds must be >= 0; got min_rotation_deg={min_rotation_deg}, "
            f"min_axis_separation_deg={min_axis_separation_deg}"
        )
    min_angle = np.radians(min_rotation_deg)
    cos_sep = np.cos(np.radians(min_axis_separation_deg))
    kept: list[MotionChunk] = []
    kept_axes = np.zeros((0, 3))
    small = duplicate = 0
    aligned = False
    for chunk in motions.chunks(chunk_size):
        aligned = chunk.aligned
        angle_a = quat_angle(chunk.a[:, :4])
        rotates = (angle_a >= min_angle) & (quat_angle(chunk.b[:, :4]) >= min_angle)
        small += int(np.count_nonzero(~rotates))
        candidates = np.flatnonzero(rotates)
        if min_axis_separation_deg > 0 and len(candidates):
            v = chunk.a[candidates, 1:4]
            axes = v / np.linalg.norm(v, axis=1, keepdims=True)
            fresh = ~_near_any(axes, kept_axes, cos_sep)
            order = np.argsort(-angle_a[candidates[fresh]], kind="stable")
            pool, pool_axes = candidates[fresh][order], axes[fresh][order]
            chosen: list[int] = []
            while len(pool):  # one iteration per kept motion
                chosen.append(int(pool[0]))
                far = np.abs(pool_axes[1:] @ pool_axes[0]) < cos_sep
                pool, pool_axes = pool[1:][far], pool_axes[1:][far]
            duplicate += len(candidates) - len(chosen)
            candidates = np.sort(np.array(chosen, dtype=np.int64))
            v = chunk.a[candidates, 1:4]
            kept_axes = np.concatenate([kept_axes, v / np.linalg.norm(v, axis=1, keepdims=True)])
        kept.append(chunk.take(candidates))
    parts = kept or [MotionChunk(np.zeros((0, 8)), np.zeros((0, 8)), np.zeros(0, np.int64))]

    def cat(field: str) -> NDArray[Any] | None:
        values = [getattr(p, field) for p in parts]
        return None if any(v is None for v in values) else np.concatenate(values)

    a, b, index = cat("a"), cat("b"), cat("index")
    assert a is not None and b is not None and index is not None
    selected = SelectedMotions(MotionChunk(a, b, index, cat("i"), cat("j"), aligned=aligned))
    report = SelectionReport(
        total=motions.count,
        kept=selected.count,
        small_rotation=small,
        duplicate_axis=duplicate,
        min_rotation_deg=float(min_rotation_deg),
        min_axis_separation_deg=float(min_axis_separation_deg),
    )
    return selected, report


def align_signs(a: Array, b: Array) -> Array:
    """Signs (k,) that make each ``sign * b~`` agree with ``a~`` on the dual scalar ``(w, w')``."""
    return np.where(np.sum(dualquat_scalar(a) * dualquat_scalar(b), axis=-1) < 0, -1.0, 1.0)


def checked_motions(A: npt.ArrayLike, B: npt.ArrayLike) -> MotionArrays:
    """Motions ``A[k] @ X = X @ B[k]`` from user arrays, validated (shapes, rigidity, lengths)."""
    A = check_transforms(A, "A")
    B = check_transforms(B, "B")
    check_same_length(A, B, "A", "B")
    if len(A) < 2:
        raise InputError(f"at least 2 motions are needed to determine X; got {len(A)}")
    return MotionArrays(A, B)


def checked_poses(A: npt.ArrayLike, B: npt.ArrayLike) -> tuple[Array, Array]:
    """Poses of ``A[i] @ X = Y @ B[i]`` from user arrays, validated; returned as
    ``(T_base_gripper, C)`` with ``T_base_gripper[i] @ X @ C[i] = Y`` (``C = inv(B)``)."""
    A = check_transforms(A, "A")
    B = check_transforms(B, "B")
    check_same_length(A, B, "A", "B")
    if len(A) < 3:
        raise InputError(f"at least 3 poses are needed to determine X and Y; got {len(A)}")
    return A, transform_inverse(B)
