"""What the PR2 base may not touch, and the two tests against it.

* A **clearance field**: the distance from every floor cell (2 cm) to the
  nearest wall, obstacle or person, from ``cv2.distanceTransform``. The planner
  asks it whether the footprint's inscribed disk fits (one array look-up per
  state, fast enough for OMPL's Python callback).
* The **exact footprint test**: the oriented square (PR2 base plus margin) at a
  waypoint's heading against every obstacle rectangle, person disk and wall.
  Every stored waypoint passes it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from planit.planning.robot import FOOTPRINT_SIDE_M
from planit.world import geometry
from planit.world.geometry import BoolArray, FloatArray
from planit.world.spec import EnvironmentSpec

#: Cell size of the clearance field, metres.
GRID_RESOLUTION_M = 0.02


@dataclass(frozen=True)
class CollisionWorld:
    """A room's obstacles in arrays, with its clearance field."""

    polygon: FloatArray  # (V, 2)
    rects: FloatArray  # (M, 4, 2) obstacle footprints
    disks: FloatArray  # (K, 3) x, y, radius: people, and obstacles dropped by the sampler
    origin: FloatArray = field(repr=False)  # (2,) metres at grid cell (0, 0)
    clearance: FloatArray = field(repr=False)  # (H, W) metres to the nearest obstacle

    @classmethod
    def from_spec(
        cls, spec: EnvironmentSpec, extra_disks: FloatArray | None = None
    ) -> CollisionWorld:
        rects = [o.corners() for o in spec.objects if o.obstacle]
        disks = [(h.pose.x, h.pose.y, h.radius) for h in spec.humans]
        rect_array = np.stack(rects) if rects else np.zeros((0, 4, 2))
        disk_array = np.array(disks, dtype=float).reshape(-1, 3)
        if extra_disks is not None and len(extra_disks):
            disk_array = np.concatenate([disk_array, np.asarray(extra_disks, dtype=float)])
        return cls.build(spec.room.polygon, rect_array, disk_array)

    @classmethod
    def build(cls, polygon: FloatArray, rects: FloatArray, disks: FloatArray) -> CollisionWorld:
        origin = polygon.min(axis=0) - 2 * GRID_RESOLUTION_M
        extent = polygon.max(axis=0) + 2 * GRID_RESOLUTION_M - origin
        w, h = (np.ceil(extent / GRID_RESOLUTION_M).astype(int) + 1).tolist()

        def cells(points: FloatArray) -> np.ndarray:
            index: np.ndarray = np.round((points - origin) / GRID_RESOLUTION_M).astype(np.int32)
            return index

        free = np.zeros((h, w), dtype=np.uint8)
        cv2.fillPoly(free, [cells(polygon)], 1)
        for rect in rects:
            cv2.fillPoly(free, [cells(rect)], 0)
        for x, y, r in disks:
            centre = cells(np.array([x, y]))
            cv2.circle(free, (int(centre[0]), int(centre[1])), round(r / GRID_RESOLUTION_M), 0, -1)
        distance = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        clearance = distance.astype(np.float64) * GRID_RESOLUTION_M
        return cls(polygon, rects, disks, origin, clearance)

    def with_disks(self, extra: FloatArray) -> CollisionWorld:
        """The same room with more disk obstacles (x, y, r) (K, 3)."""
        extra = np.asarray(extra, dtype=float).reshape(-1, 3)
        return self.build(self.polygon, self.rects, np.concatenate([self.disks, extra]))

    # -- the planner's test -------------------------------------------------------

    def clearance_at(self, points: FloatArray) -> FloatArray:
        """Clearance (metres) at each of ``points`` (N, 2); 0 outside the field."""
        ij = np.round((np.asarray(points, dtype=float) - self.origin) / GRID_RESOLUTION_M)
        ij = ij.astype(np.int64)
        h, w = self.clearance.shape
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        out = np.zeros(len(ij))
        out[inside] = self.clearance[ij[inside, 1], ij[inside, 0]]
        return out

    def point_checker(self, radius: float) -> PointChecker:
        """A fast scalar ``(x, y) -> bool`` for OMPL's Python validity callback."""
        return PointChecker(self.clearance >= radius, self.origin)

    def components(self, radius: float) -> np.ndarray:
        """Connected regions of the floor where a disk of ``radius`` fits: (H, W) int labels,
        0 where it does not fit. Two points with different labels cannot be joined."""
        _, labels = cv2.connectedComponents(
            (self.clearance >= radius).astype(np.uint8), connectivity=8
        )
        result: np.ndarray = labels
        return result

    def component_of(self, labels: np.ndarray, points: FloatArray) -> np.ndarray:
        """The label of each of ``points`` (N, 2) in ``labels`` -> (N,); 0 outside."""
        ij = np.round((np.asarray(points, dtype=float) - self.origin) / GRID_RESOLUTION_M)
        ij = ij.astype(np.int64)
        h, w = labels.shape
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        out = np.zeros(len(ij), dtype=np.int64)
        out[inside] = labels[ij[inside, 1], ij[inside, 0]]
        return out

    def segment_free(self, a: FloatArray, b: FloatArray, radius: float) -> bool:
        """Whether a disk of ``radius`` can slide from ``a`` to ``b``."""
        n = max(2, math.ceil(float(np.linalg.norm(b - a)) / GRID_RESOLUTION_M) + 1)
        points = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        return bool((self.clearance_at(points) >= radius).all())

    # -- the exact test -----------------------------------------------------------

    def footprint_collisions(self, poses: FloatArray, side: float = FOOTPRINT_SIDE_M) -> BoolArray:
        """Which poses put the robot's square in collision.

        poses : (N, >=3) x, y, theta -> (N,) bool
        """
        poses = np.asarray(poses, dtype=float)
        squares = geometry.rect_corners(poses[:, :2], poses[:, 2], side, side)  # (N, 4, 2)
        hit = np.zeros(len(poses), dtype=bool)
        if len(self.rects):
            hit |= geometry.rects_overlap(squares, self.rects).any(axis=1)
        if len(self.disks):
            hit |= _squares_hit_disks(poses, side, self.disks)
        corners_inside = geometry.points_in_polygon(squares.reshape(-1, 2), self.polygon)
        hit |= ~corners_inside.reshape(-1, 4).all(axis=1)
        edge_a, edge_b = geometry.polygon_edges(self.polygon)
        sq_a = squares.reshape(-1, 2)
        sq_b = np.roll(squares, -1, axis=1).reshape(-1, 2)
        crossing = geometry.segments_cross(sq_a, sq_b, edge_a, edge_b).any(axis=1)
        hit |= crossing.reshape(-1, 4).any(axis=1)
        return hit


@dataclass(frozen=True)
class PointChecker:
    """``free[row, col]`` as a plain Python callable, for per-state callbacks."""

    free: np.ndarray
    origin: FloatArray

    def __call__(self, x: float, y: float) -> bool:
        col = round((x - self.origin[0]) / GRID_RESOLUTION_M)
        row = round((y - self.origin[1]) / GRID_RESOLUTION_M)
        h, w = self.free.shape
        return 0 <= row < h and 0 <= col < w and bool(self.free[row, col])


def _squares_hit_disks(poses: FloatArray, side: float, disks: FloatArray) -> BoolArray:
    """(N, 3) poses, (K, 3) disks -> (N,) whether any disk touches the square."""
    delta = disks[None, :, :2] - poses[:, None, :2]  # (N, K, 2)
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    local_x = delta[..., 0] * c + delta[..., 1] * s
    local_y = -delta[..., 0] * s + delta[..., 1] * c
    half = side / 2
    gap = np.hypot(np.maximum(np.abs(local_x) - half, 0), np.maximum(np.abs(local_y) - half, 0))
    result: BoolArray = np.asarray((gap < disks[None, :, 2]).any(axis=1))
    return result
