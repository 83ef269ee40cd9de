"""Layer 3: closed-form hand-eye solvers as pure functions, and a registry name -> solver.

Each solver takes stacked arrays and returns X (AX = XB: ``A[i] @ X = X @ B[i]``) or X and Y
(AX = YB: ``A[i] @ X = Y @ B[i]``). ``names()`` lists the registered methods and ``get(name)``
returns a :class:`~handeye.solvers.registry.Solver` for :func:`handeye.calibrate`.

- AX = XB: :func:`daniilidis` (the paper's dual-quaternion method), :func:`tsai`, :func:`park`,
  :func:`horaud`, :func:`andreff`, :func:`chou`.
- AX = YB: :func:`shah`, :func:`li`, :func:`dornaika`.

Shared steps: :mod:`~handeye.solvers.moments` (what the solvers read from the motions, O(n) for
all pairs of poses), :mod:`~handeye.solvers.separable` (rotation first, then translation),
:mod:`~handeye.solvers.translation` and :mod:`~handeye.solvers.rotation`.
"""

from handeye.solvers.registry import Solver, SolverResult, get, names, register

# Importing a solver registers it: this order is that of names() and docs/contracts.md.
# isort: off
from handeye.solvers.daniilidis import (
    DaniilidisSolution,
    daniilidis,
    daniilidis_matrix,
    daniilidis_solve,
)
from handeye.solvers.tsai import tsai
from handeye.solvers.park import park
from handeye.solvers.horaud import horaud
from handeye.solvers.andreff import andreff
from handeye.solvers.chou import chou
from handeye.solvers.shah import shah
from handeye.solvers.li import li
from handeye.solvers.dornaika import dornaika

# isort: on

__all__ = [
    "DaniilidisSolution",
    "Solver",
    "SolverResult",
    "andreff",
    "chou",
    "daniilidis",
    "daniilidis_matrix",
    "daniilidis_solve",
    "dornaika",
    "get",
    "horaud",
    "li",
    "names",
    "park",
    "register",
    "shah",
    "tsai",
]
