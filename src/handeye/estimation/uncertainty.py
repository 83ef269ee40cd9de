r"""Uncertainty that holds when the noise model does not: the jackknife over views, and the
model-adequacy test that decides which covariance a result reports.

The linearised covariance ``S^-1`` (the inverse of the information at the optimum) is right when
the noise model is: white errors at the levels the fit used. Real robots break it (joint offsets,
link lengths, compliance, a wrong focal length: errors that are systematic and correlated). The
jackknife over views (poses or images) ``C_J = (k - 1) / k sum_v (d_v - mean d)(d_v - mean d)^T``
(:func:`~handeye.estimation.engine.jackknife_covariance`, with the one-step leave-one-out changes
``d_v``) estimates the covariance from the spread of the data itself, whatever the errors.

Adequacy (White's information-matrix test in its trace form): with the model right,
``T = tr(S C_J) / p`` over the ``p`` determined directions has expectation 1; systematic error
shows as ``T > 1``. Under the model ``T`` is a little above 1 at few views (the jackknife's
upward bias) and its spread shrinks with the number of views ``k``; the bound
:func:`adequacy_bound`, ``1 + 0.6 / sqrt(k - 1) + 2 / (k - 1) + 45 / (k - 1)^2``, covers the 99th
percentile of ``T`` measured on white-noise simulations (3.4 at 6 poses, 1.8 at 10, 1.28 at 20,
1.14 at 40: benchmarks/uncertainty.py), so that a correct model is called inadequate in about 1%
of sets.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from handeye.estimation.engine import NULL_RTOL, jackknife_covariance

__all__ = ["adequacy_bound", "adequacy_statistic", "floored_jackknife", "jackknife_covariance"]

Array = NDArray[np.float64]

#: The bound on T at k views, 1 + a / sqrt(k - 1) + b / (k - 1) + c / (k - 1)^2
#: (benchmarks/uncertainty.py).
ADEQUACY_TERMS = (0.6, 2.0, 45.0)


def adequacy_statistic(S: Array, C_J: Array, n_fixed: int = 0) -> tuple[float, int]:
    """``T = tr(S C_J) / p`` and ``p``: the directions where ``S`` carries information (relative
    eigenvalue above ``NULL_RTOL`` in Jacobi-scaled variables), less ``n_fixed`` held fixed."""
    d = np.sqrt(np.clip(np.diag(S), 1e-300, None))
    evals = np.linalg.eigvalsh(S / np.outer(d, d))
    p = int(np.sum(evals > NULL_RTOL * max(evals[-1], 1e-300))) - n_fixed
    return float(np.trace(S @ C_J)) / max(p, 1), p


def adequacy_bound(k: int) -> float:
    """The largest ``T`` a correct model shows at ``k`` views (the 99th percentile; module
    docstring)."""
    a, b, c = ADEQUACY_TERMS
    m = max(k - 1, 1)
    return 1.0 + a / m**0.5 + b / m + c / m**2


def floored_jackknife(C_L: Array, C_J: Array) -> Array:
    r"""The jackknife covariance ``C_J`` floored at the linearised one ``C_L``: in the basis
    where ``C_L`` is the identity, ``C_J``'s eigenvalues below 1 raised to 1,
    ``C = L max(I, L^-1 C_J L^-T) L^T`` (``C_L = L L^T``). The jackknife of few images is
    noisy and, in some directions, below what the pixel noise alone allows; floored, it widens
    the intervals where the images scatter more than the model predicts and nowhere narrows
    them. Both are first scaled by ``C_L``'s standard deviations, so that parameters of other
    units (radians, metres, pixels) do not pass for a null direction of ``C_L``."""
    d = np.sqrt(np.clip(np.diag(C_L), 0.0, None))
    d = np.where(d > 0, d, 1.0)
    s_L = (C_L + C_L.T) / 2 / np.outer(d, d)
    s_J = (C_J + C_J.T) / 2 / np.outer(d, d)
    w, V = np.linalg.eigh(s_L)
    keep = w > NULL_RTOL * max(float(w[-1]), 1e-300)
    L = V[:, keep] * np.sqrt(w[keep])  # s_L = L L^T on its support
    Linv = (V[:, keep] / np.sqrt(w[keep])).T
    m, U = np.linalg.eigh(Linv @ s_J @ Linv.T)
    B = L @ U
    return np.asarray((B * np.maximum(m, 1.0)) @ B.T * np.outer(d, d), dtype=np.float64)
