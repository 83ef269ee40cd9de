"""X and Y as numbers: the 4x4 matrix, translation, quaternion, roll-pitch-yaw and 1-sigma
uncertainty of each, from a transform block of the JSON contract (``to_dict()["X"]``)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from handeye.io.exports import rpy_from_matrix
from handeye.report.markup import NOT_DETERMINED, esc, number, numbers
from handeye.result import Calibration

__all__ = ["RPY_CONVENTION", "roles", "transform_card", "undetermined_reason"]

RPY_CONVENTION = "R = Rz(yaw) Ry(pitch) Rx(roll), fixed axes x-y-z (URDF / ROS rpy)"


def roles(setup: str) -> tuple[str, str]:
    """What X and Y are, in words, for ``setup``."""
    if setup == "eye-in-hand":
        return (
            "the camera in the gripper frame (the hand-eye transform)",
            "the target in the robot base frame",
        )
    return (
        "the target in the gripper frame",
        "the camera in the robot base frame (the hand-eye transform)",
    )


def undetermined_reason(cal: Calibration) -> str:
    """Why a standard deviation is null: the unobservable parts, else the method."""
    unobservable = list(cal.observability.unobservable) if cal.observability else []
    if unobservable:
        return (
            "the motions leave the "
            + " and the ".join(unobservable)
            + " undetermined (all rotation axes are parallel)"
        )
    if cal.method != "auto":
        return f"method {cal.method} gives no uncertainty; method auto does"
    return "the fit gave no covariance"


def _matrix_table(matrix: list[list[float]]) -> str:
    rows = []
    for i, row in enumerate(matrix):
        cells = "".join(f"<td>{number(v, 6)}</td>" for v in row)
        rows.append(f'<tr class="{"last" if i == 3 else ""}">{cells}</tr>')
    return f'<table class="matrix" aria-label="4x4 matrix, metres">{"".join(rows)}</table>'


def _std_text(values: list[float] | None, digits: int, reason: str) -> str:
    if values is None:
        return f'<span class="nd">{NOT_DETERMINED}</span> <span class="why">({esc(reason)})</span>'
    return f"[{numbers(values, digits)}]"


def transform_card(label: str, block: dict[str, Any], role: str, reason: str) -> str:
    """One card: ``label`` ("X" or "Y") of a transform ``block`` of the JSON contract."""
    M = np.asarray(block["matrix"], dtype=np.float64)
    t_mm = 1e3 * M[:3, 3]
    rpy = np.degrees(rpy_from_matrix(M[:3, :3]))
    name = f"T_{block['parent']}_{block['child']}"
    rows = [
        ("translation (mm)", f"[{numbers(t_mm, 3)}]"),
        ("quaternion wxyz", f"[{numbers(block['quaternion_wxyz'], 6)}]"),
        ("roll, pitch, yaw (deg)", f"[{numbers(rpy, 4)}]"),
        (
            "1\u03c3 rotation (deg)",
            _std_text(block.get("std_rotation_deg"), 4, reason),
        ),
        (
            "1\u03c3 translation (mm)",
            _std_text(block.get("std_translation_mm"), 3, reason),
        ),
    ]
    body = "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows)
    full = json.dumps(block, indent=1)
    return f"""
<section class="card transform" id="transform-{label}">
  <h3><span class="label">{label}</span> = <code>{esc(name)}</code></h3>
  <p class="sub">{esc(role)}: maps {esc(block["child"])} coordinates into the
    {esc(block["parent"])} frame, <code>p_{esc(block["parent"])} = {label} p_{esc(block["child"])}
    </code></p>
  <div class="transform-body">
    {_matrix_table(block["matrix"])}
    <table class="values">{body}</table>
  </div>
  <p class="note">Matrix in metres. Roll-pitch-yaw: {esc(RPY_CONVENTION)}. 1\u03c3 per axis:
    rotations about, and translations along, the {esc(block["parent"])} frame's x, y, z.</p>
  <details><summary>Full precision (JSON)</summary><pre class="json">{esc(full)}</pre></details>
</section>"""
