"""Validation at the public door: check once, then trust the arrays inside.

A transform is accepted when it has shape (4, 4), every entry is finite, its translation is at
most ``MAX_TRANSLATION`` metres along each axis (no robot or camera pose is further away: a
larger value is a corrupted or misread entry, and would overflow the solvers), the last row is
``0 0 0 1`` (to ``LAST_ROW_ATOL``), the rotation block is orthonormal (``max |R^T R - I| <=
ROTATION_ATOL``) and its determinant is positive (a determinant of -1 is a reflection, often a
left-handed frame or a transposed matrix). Every message names the array, the pose index and the
offending value.

Printed rotations (:func:`repaired_transforms`, the policy of :func:`handeye.calibrate` and of
the pose files): a rotation block off orthonormal by at most ``REPAIR_ATOL`` (1e-3, which
matrices printed with 4 or more decimals always meet) is replaced by the nearest rotation
``U V^T`` (SVD ``R = U S V^T``), with a warning when beyond ``ROTATION_ATOL`` (arithmetic
rounding); beyond ``REPAIR_ATOL`` it is an error.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from handeye.errors import InputError

__all__ = [
    "LAST_ROW_ATOL",
    "MAX_TRANSLATION",
    "REPAIR_ATOL",
    "ROTATION_ATOL",
    "check_same_length",
    "check_transforms",
    "nearest_rotations",
    "repaired_transforms",
]

#: Largest accepted ``max |R^T R - I|`` as given: rotations printed with 7 or more significant
#: digits pass unchanged.
ROTATION_ATOL = 1e-6
#: Largest ``max |R^T R - I|`` that :func:`repaired_transforms` replaces by the nearest rotation
#: (with a warning beyond ``ROTATION_ATOL``); a 6-decimal matrix is off by at most about 3e-6.
REPAIR_ATOL = 1e-3
#: Largest accepted translation entry, metres (1000 km: no robot or camera pose is further).
MAX_TRANSLATION = 1e6
#: Largest accepted deviation of the last row from ``0 0 0 1``.
LAST_ROW_ATOL = 1e-9

_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])
_EYE3 = np.eye(3)
_CHUNK = 32768


def check_transforms(
    T: npt.ArrayLike, name: str = "T", rotation_atol: float = ROTATION_ATOL
) -> NDArray[np.float64]:
    """Return ``T`` as a float64 array of shape (n, 4, 4) after checking every pose.

    Raises
    ------
    InputError
        On a wrong shape, a non-finite entry, a bad last row, a non-orthonormal rotation or a
        reflection; the message names ``name[i]`` and the value.
    """
    try:
        arr = np.asarray(T, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} is not a numeric array of 4x4 transforms: {exc}") from None
    if arr.ndim != 3 or arr.shape[1:] != (4, 4):
        raise InputError(f"{name} must have shape (n, 4, 4); got {arr.shape}")
    for start in range(0, len(arr), _CHUNK):  # cache-sized chunks; indices stay global
        _check_chunk(arr[start : start + _CHUNK], name, rotation_atol, start)
    return arr


def _check_chunk(arr: NDArray[np.float64], name: str, rotation_atol: float, offset: int) -> None:
    if not np.isfinite(arr).all():
        i, r, c = (int(k) for k in np.argwhere(~np.isfinite(arr))[0])
        raise InputError(
            f"{name}[{i + offset}] has a non-finite entry ({arr[i, r, c]} at row {r}, column {c})"
        )

    size = np.abs(arr[:, :3, 3]).max(axis=-1, initial=0.0)
    if size.max(initial=0.0) > MAX_TRANSLATION:
        i = int(np.argmax(size > MAX_TRANSLATION))
        t = ", ".join(f"{v:.6g}" for v in arr[i, :3, 3])
        raise InputError(
            f"{name}[{i + offset}]: translation [{t}] is beyond {MAX_TRANSLATION:g} m: no robot "
            "or camera pose is that far (a corrupted entry, or the wrong units?)"
        )

    last_row_err = np.abs(arr[:, 3, :] - _LAST_ROW)
    if last_row_err.max(initial=0.0) > LAST_ROW_ATOL:
        i = int(np.argmax(last_row_err.max(axis=-1) > LAST_ROW_ATOL))
        row = " ".join(f"{v:g}" for v in arr[i, 3])
        raise InputError(f"{name}[{i + offset}]: last row is [{row}], expected [0 0 0 1]")

    R = arr[:, :3, :3]
    ortho_err = np.abs(np.einsum("kji,kjl->kil", R, R) - _EYE3)
    if ortho_err.max(initial=0.0) > rotation_atol:
        per_pose = ortho_err.max(axis=(-2, -1))
        i = int(np.argmax(per_pose > rotation_atol))
        raise InputError(
            f"{name}[{i + offset}]: rotation part is not orthonormal "
            f"(max |R^T R - I| = {per_pose[i]:.2e}, tolerance {rotation_atol:.0e})"
        )
    det = _determinants(R)
    if (det <= 0).any():
        i = int(np.argmax(det <= 0))
        raise InputError(
            f"{name}[{i + offset}]: rotation part has determinant {det[i]:.3f}: a reflection, "
            "not a rotation (a left-handed frame, or a transposed matrix)"
        )


def repaired_transforms(
    T: npt.ArrayLike, name: str = "T"
) -> tuple[NDArray[np.float64], str | None]:
    """``T`` (n, 4, 4) checked as by :func:`check_transforms` with the rotation tolerance
    :data:`REPAIR_ATOL`, each rotation block off orthonormal by more than :data:`ROTATION_ATOL`
    replaced by the nearest rotation ``U V^T`` (SVD ``R = U S V^T``), and the warning that says
    so (None when nothing was replaced).

    Examples
    --------
    >>> T = np.eye(4)[None].copy()
    >>> T[0, 0, 1] = 2e-4  # a rotation printed with too few digits
    >>> T, warning = repaired_transforms(T)
    >>> print(warning)
    T[0]: rotation off orthonormal by up to 2.0e-04 (max |R^T R - I|, as printed
    matrices are); replaced by the nearest rotation
    >>> float(np.abs(T[0, :3, :3].T @ T[0, :3, :3] - np.eye(3)).max()) < 1e-15
    True
    """
    return nearest_rotations(check_transforms(T, name, rotation_atol=REPAIR_ATOL), name)


def nearest_rotations(
    arr: NDArray[np.float64], name: str = "T"
) -> tuple[NDArray[np.float64], str | None]:
    """Transforms ``arr`` (n, 4, 4), checked with the tolerance :data:`REPAIR_ATOL`, with each
    rotation block off orthonormal by more than :data:`ROTATION_ATOL` replaced by the nearest
    rotation ``U V^T`` (SVD ``R = U S V^T``; a copy when any is), and the warning that says so
    (None when none is)."""
    R = arr[:, :3, :3]
    defect = np.abs(np.einsum("kji,kjl->kil", R, R) - _EYE3).max(axis=(-2, -1), initial=0.0)
    off = np.flatnonzero(defect > ROTATION_ATOL)
    if off.size == 0:
        return arr, None
    arr = arr.copy()
    U, _, Vt = np.linalg.svd(R[off])
    arr[off, :3, :3] = U @ Vt
    shown = ", ".join(f"{name}[{i}]" for i in off[:3]) + (
        f" and {off.size - 3} more" if off.size > 3 else ""
    )
    warning = (
        f"{shown}: rotation off orthonormal by up to {defect.max():.1e} (max |R^T R - I|, "
        f"as printed matrices are); replaced by the nearest rotation"
    )
    return arr, warning


def _determinants(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Determinants of (k, 3, 3) matrices: LAPACK for a few, the triple product ``c0 . (c1 x c2)``
    of the columns for many (4x faster)."""
    if len(R) < 512:
        return np.linalg.det(R)
    c0, c1, c2 = R[:, :, 0], R[:, :, 1], R[:, :, 2]
    return np.einsum("ki,ki->k", c0, np.cross(c1, c2))


def check_same_length(
    a: NDArray[np.float64], b: NDArray[np.float64], name_a: str, name_b: str
) -> None:
    """Raise ``InputError`` unless ``a`` and ``b`` have the same number of poses."""
    if len(a) != len(b):
        raise InputError(
            f"{name_a} has {len(a)} poses but {name_b} has {len(b)}; they must pair up"
        )
