"""Planar geometry on numpy arrays: oriented rectangles, polygons, distances.

Conventions: metres; angles in radians counter-clockwise from +x; an oriented
rectangle is (centre ``(2,)``, angle, width along its local x, depth along local y).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Tolerance for "on the boundary" tests, metres.
BOUNDARY_TOLERANCE_M = 1e-6


def rotation(theta: float) -> FloatArray:
    """The 2x2 matrix rotating by ``theta``."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def footprint_angle(facing: float) -> float:
    """Rotation of an object's footprint rectangle from the direction its front faces.

    An object's width runs along its front edge and its depth from front to
    back, so the rectangle's local x axis is the facing direction turned -90°.
    """
    return facing - np.pi / 2


def rect_corners(
    centers: FloatArray,
    thetas: FloatArray | float,
    width: FloatArray | float,
    depth: FloatArray | float,
) -> FloatArray:
    """Corners of oriented rectangles, counter-clockwise.

    Parameters
    ----------
    centers : (N, 2)
    thetas : (N,)
    width, depth : scalars or (N,)

    Returns
    -------
    (N, 4, 2)
    """
    centers = np.atleast_2d(np.asarray(centers, dtype=float))
    thetas = np.atleast_1d(np.asarray(thetas, dtype=float))
    half_w = np.broadcast_to(np.asarray(width, dtype=float) / 2, thetas.shape)
    half_d = np.broadcast_to(np.asarray(depth, dtype=float) / 2, thetas.shape)
    signs = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    local = signs[None, :, :] * np.stack([half_w, half_d], axis=-1)[:, None, :]
    c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]
    x = local[..., 0] * c - local[..., 1] * s
    y = local[..., 0] * s + local[..., 1] * c
    corners: np.ndarray = np.stack([x, y], axis=-1) + centers[:, None, :]
    return corners


def _rect_axes(corners: FloatArray) -> FloatArray:
    """Unit edge normals of rectangles: (N, 4, 2) corners -> (N, 2, 2) axes."""
    edges = np.stack([corners[:, 1] - corners[:, 0], corners[:, 3] - corners[:, 0]], axis=1)
    axes: FloatArray = edges / np.linalg.norm(edges, axis=-1, keepdims=True)
    return axes


def rects_overlap(a: FloatArray, b: FloatArray, *, margin: float = 0.0) -> BoolArray:
    """Whether each rectangle of ``a`` overlaps each of ``b`` (separating axis test).

    Rectangles that only touch, or whose gap is below ``margin``, count as
    overlapping only if the gap is negative after subtracting ``margin``.

    Parameters
    ----------
    a : (N, 4, 2) corners
    b : (M, 4, 2) corners

    Returns
    -------
    (N, M) bool
    """
    axes = np.concatenate(
        [
            np.broadcast_to(_rect_axes(a)[:, None], (len(a), len(b), 2, 2)),
            np.broadcast_to(_rect_axes(b)[None, :], (len(a), len(b), 2, 2)),
        ],
        axis=2,
    )  # (N, M, 4, 2)
    proj_a = np.einsum("nkd,nmad->nmak", a, axes)  # (N, M, 4 axes, 4 corners)
    proj_b = np.einsum("mkd,nmad->nmak", b, axes)
    gap = np.maximum(proj_b.min(-1) - proj_a.max(-1), proj_a.min(-1) - proj_b.max(-1))  # (N, M, 4)
    result: BoolArray = (gap < margin - BOUNDARY_TOLERANCE_M).all(axis=-1)
    return result


def points_to_rect_distance(
    points: FloatArray, center: FloatArray, theta: float, width: float, depth: float
) -> FloatArray:
    """Distance from each point to an oriented rectangle (0 inside).

    points : (N, 2) -> (N,)
    """
    local = (np.asarray(points, dtype=float) - center) @ rotation(theta)
    outside = np.maximum(np.abs(local) - np.array([width / 2, depth / 2]), 0.0)
    result: FloatArray = np.linalg.norm(outside, axis=-1)
    return result


#: Most (point, edge) pairs :func:`points_in_polygon` holds at once: its temporaries are a
#: few (chunk, V) arrays, so about 8 MB each, however many points and vertices it is given.
POLYGON_CHUNK_PAIRS = 1 << 20


def points_in_polygon(points: FloatArray, polygon: FloatArray) -> BoolArray:
    """Even-odd rule: which points lie strictly inside ``polygon``.

    points : (N, 2); polygon : (V, 2), either orientation -> (N,). Computed
    :data:`POLYGON_CHUNK_PAIRS` point-edge pairs at a time, so memory stays bounded.
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    poly = np.asarray(polygon, dtype=float)
    x0, y0 = poly[:, 0][None, :], poly[:, 1][None, :]
    x1, y1 = np.roll(poly[:, 0], -1)[None, :], np.roll(poly[:, 1], -1)[None, :]
    result: BoolArray = np.zeros(len(pts), dtype=bool)
    step = max(1, POLYGON_CHUNK_PAIRS // max(1, len(poly)))
    for start in range(0, len(pts), step):
        x, y = pts[start : start + step, 0:1], pts[start : start + step, 1:2]
        straddles = (y0 > y) != (y1 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
        crossings = straddles & (x < x_cross)
        result[start : start + step] = (crossings.sum(axis=1) % 2) == 1
    return result


def points_to_segments_distance(points: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """Distance from each point to each segment ``a[j]``-``b[j]``.

    points : (N, 2); a, b : (M, 2) -> (N, M)
    """
    ab = b - a  # (M, 2)
    ap = points[:, None, :] - a[None, :, :]  # (N, M, 2)
    denom = np.maximum((ab * ab).sum(-1), 1e-12)
    t = np.clip((ap * ab[None]).sum(-1) / denom[None], 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    result: FloatArray = np.linalg.norm(points[:, None, :] - nearest, axis=-1)
    return result


def polygon_edges(polygon: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Start and end points of each edge, (V, 2) each."""
    poly = np.asarray(polygon, dtype=float)
    return poly, np.roll(poly, -1, axis=0)


def polygon_area(polygon: FloatArray) -> float:
    """Signed area (positive when counter-clockwise)."""
    x, y = np.asarray(polygon, dtype=float).T
    return float(0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def segments_cross(p0: FloatArray, p1: FloatArray, q0: FloatArray, q1: FloatArray) -> BoolArray:
    """Whether segments ``p0[i]-p1[i]`` properly cross ``q0[j]-q1[j]``.

    p0, p1 : (N, 2); q0, q1 : (M, 2) -> (N, M)
    """

    def orient(a: FloatArray, b: FloatArray, c: FloatArray) -> FloatArray:
        result: FloatArray = (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (
            b[..., 1] - a[..., 1]
        ) * (c[..., 0] - a[..., 0])
        return result

    a0, a1 = p0[:, None, :], p1[:, None, :]
    b0, b1 = q0[None, :, :], q1[None, :, :]
    d1 = orient(b0, b1, a0)
    d2 = orient(b0, b1, a1)
    d3 = orient(a0, a1, b0)
    d4 = orient(a0, a1, b1)
    result: BoolArray = (d1 * d2 < 0) & (d3 * d4 < 0)
    return result


def polygon_is_simple(polygon: FloatArray) -> bool:
    """No two non-adjacent edges cross."""
    a, b = polygon_edges(polygon)
    n = len(a)
    cross = segments_cross(a, b, a, b)
    for i in range(n):
        for j in (i - 1, i, (i + 1) % n):
            cross[i, j % n] = False
    return not bool(cross.any())


def wrap_angle(theta: FloatArray | float) -> FloatArray:
    """Angles wrapped to (-pi, pi]."""
    result: FloatArray = np.pi - np.mod(np.pi - np.asarray(theta, dtype=float), 2 * np.pi)
    return result
