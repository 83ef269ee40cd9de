"""The registry of closed-form solvers: name -> :class:`Solver`.

Two kinds of solver:

- ``"AX=XB"``: from relative motions, ``A[k] @ X = X @ B[k]`` (a :class:`~handeye.motions.Motions`
  set, built from the poses with the pairing the caller chose). Y is then estimated from X.
- ``"AX=YB"``: from absolute poses, ``T_base_gripper[i] @ X = Y @ inv(C[i])`` with the chain
  ``C`` of :func:`~handeye.motions.camera_chain`; X and Y together.

An unknown name is an :class:`~handeye.errors.InputError` that lists the registered ones (never a
silent default, unlike OpenCV's switch).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.motions import Motions

__all__ = ["AUTO", "Method", "Solver", "SolverKind", "SolverResult", "get", "names", "register"]

Array = NDArray[np.float64]

#: The kind of a closed form: from relative motions or from absolute poses.
SolverKind = Literal["AX=XB", "AX=YB"]
#: A calibration method: :data:`AUTO` or a registered closed-form name (:func:`names`; the
#: registry is open, so the names are not a closed Literal).
Method = str
#: The robust maximum-likelihood pipeline (:func:`handeye.calibration.calibrate_auto`).
AUTO: Method = "auto"


@dataclass(frozen=True)
class SolverResult:
    """What a solver returns: X, Y when it estimates it, and what it saw.

    ``motions_used`` / ``motions_excluded`` count motions (AX=XB) or poses (AX=YB);
    ``singular_values`` are those of the solver's linear system when it has one; ``info`` holds
    solver-specific figures (JSON-serialisable).
    """

    X: Array
    Y: Array | None = None
    motions_used: int = 0
    motions_excluded: int = 0
    singular_values: Array | None = None
    info: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Solver:
    """A registered closed-form method.

    Attributes
    ----------
    name:
        Registry name (``"tsai"``, ...).
    kind:
        ``"AX=XB"`` or ``"AX=YB"``.
    citation:
        The reference the implementation follows.
    solve_motions:
        For AX=XB: validated :class:`~handeye.motions.Motions` -> :class:`SolverResult`.
    solve_poses:
        For AX=YB: validated ``(T_base_gripper, C)`` (n, 4, 4) each -> :class:`SolverResult`.
    """

    name: str
    kind: SolverKind
    citation: str
    solve_motions: Callable[[Motions], SolverResult] | None = None
    solve_poses: Callable[[Array, Array], SolverResult] | None = None


_REGISTRY: dict[str, Solver] = {}


def register(solver: Solver) -> Solver:
    """Add a solver to the registry (a name can be registered once)."""
    if solver.kind not in ("AX=XB", "AX=YB"):
        raise ValueError(f"solver kind must be 'AX=XB' or 'AX=YB', not {solver.kind!r}")
    if (solver.kind == "AX=XB") != (solver.solve_motions is not None):
        raise ValueError(f"solver {solver.name!r}: AX=XB solvers need solve_motions, only them")
    if solver.name in _REGISTRY:
        raise ValueError(f"solver {solver.name!r} is already registered")
    _REGISTRY[solver.name] = solver
    return solver


def names() -> list[str]:
    """Registered method names, in registration order."""
    return list(_REGISTRY)


def get(name: str) -> Solver:
    """The solver registered as ``name``; an InputError listing the valid names otherwise."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise InputError(
            f"unknown method {name!r}; expected 'auto' or one of: {', '.join(_REGISTRY)}"
        ) from None
