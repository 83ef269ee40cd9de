"""SVG building blocks shared by the charts, the 3-D view and the image overlays: compact
coordinates, "nice" axis ticks and the axis colours."""

from __future__ import annotations

import math
from collections.abc import Iterable

__all__ = ["AXIS_COLOURS", "c", "nice_ticks", "points", "tick_decimals"]

#: x, y, z axes drawn red, green, blue (the robotics convention: RGB = xyz).
AXIS_COLOURS = ("#d62728", "#2ca02c", "#1f6fd1")


def c(value: float) -> str:
    """A coordinate with at most one decimal and no trailing zeros (``12``, ``12.5``)."""
    text = f"{value:.1f}"
    if text.endswith(".0"):
        text = text[:-2]
    return "0" if text == "-0" else text


def points(xy: Iterable[tuple[float, float]]) -> str:
    """``"x,y x,y ..."`` for a ``points`` attribute."""
    return " ".join(f"{c(x)},{c(y)}" for x, y in xy)


def nice_ticks(top: float, count: int = 5) -> list[float]:
    """Ticks from 0 to at least ``top`` (> 0) on a 1-2-5 step, about ``count`` of them."""
    if not math.isfinite(top) or top <= 0:
        top = 1.0
    raw = top / count
    magnitude = 10.0 ** math.floor(math.log10(raw))
    step = next(m * magnitude for m in (1.0, 2.0, 2.5, 5.0, 10.0) if m * magnitude >= raw)
    n = math.ceil(top / step - 1e-9)
    return [k * step for k in range(n + 1)]


def tick_decimals(ticks: list[float]) -> int:
    """The decimals that label every tick of a 1-2-2.5-5 sequence exactly (0.25 needs two)."""
    if len(ticks) < 2:
        return 0
    step = ticks[1] - ticks[0]
    for decimals in range(12):
        if abs(round(step, decimals) - step) <= 1e-9 * step:
            return decimals
    return 12
