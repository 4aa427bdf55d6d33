"""Visual primitives placed in the world: what furniture, people and the robot are made of."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

RGBA = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Part:
    """One box, sphere or cylinder.

    ``size`` is the half extents (box), ``(radius,)`` (sphere) or ``(radius, length)``.
    """

    kind: Literal["box", "sphere", "cylinder"]
    size: tuple[float, ...]
    rgba: RGBA
    position: Vec3
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Rotation about +z by ``yaw`` as (x, y, z, w)."""
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def quaternion_from_matrix(m: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a 3x3 rotation matrix."""
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 0.5 / math.sqrt(trace + 1.0)
        return ((m[2, 1] - m[1, 2]) * s, (m[0, 2] - m[2, 0]) * s, (m[1, 0] - m[0, 1]) * s, 0.25 / s)
    i = int(np.argmax(np.diag(m)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
    q = [0.0, 0.0, 0.0, 0.0]
    q[i] = 0.25 * s
    q[j] = (m[j, i] + m[i, j]) / s
    q[k] = (m[k, i] + m[i, k]) / s
    q[3] = (m[k, j] - m[j, k]) / s
    return (q[0], q[1], q[2], q[3])


def segment(a: np.ndarray, b: np.ndarray, radius: float, rgba: RGBA) -> Part:
    """A cylinder from point ``a`` to point ``b`` (a limb)."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / max(length, 1e-9)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    centre = (a + b) / 2
    return Part(
        "cylinder",
        (radius, length),
        rgba,
        (float(centre[0]), float(centre[1]), float(centre[2])),
        quaternion_from_matrix(np.column_stack([x, y, z])),
    )


def place(local: Part, x: float, y: float, yaw: float, z: float = 0.0) -> Part:
    """``local`` (in a frame at the origin facing +x) moved to (x, y, z) and turned by ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    px, py, pz = local.position
    position = (x + c * px - s * py, y + s * px + c * py, z + pz)
    q = _multiply(yaw_quaternion(yaw), local.orientation)
    return Part(local.kind, local.size, local.rgba, position, q)


def _multiply(
    a: tuple[float, float, float, float], b: tuple[float, float, float, float]
) -> tuple[float, float, float, float]:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def box(cx: float, cy: float, cz: float, sx: float, sy: float, sz: float, rgba: RGBA) -> Part:
    """An axis-aligned box (in its local frame) centred at (cx, cy, cz) with full sizes."""
    return Part("box", (sx / 2, sy / 2, sz / 2), rgba, (cx, cy, cz))
