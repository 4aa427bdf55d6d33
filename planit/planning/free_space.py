"""Where the PR2 base may stand, on the cost grid's cells: the free space the planners search.

A cell is free when the footprint square (side ``FOOTPRINT_SIDE_M`` plus
``margin``) fits at its centre at one of ``HEADINGS_RAD``: at once where the
clearance reaches the circumscribed radius, by the exact square test
(:meth:`CollisionWorld.footprint_collisions`) in the band between inscribed and
circumscribed radius, never below the inscribed radius. That is the free
space "eroded by the footprint" of a holonomic base, which may turn its body
to fit (:func:`planit.planning.paths.assign_headings` chooses the headings).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planit.planning.collision import CollisionWorld
from planit.planning.costmap import grid_centres
from planit.planning.robot import FOOTPRINT_SIDE_M
from planit.world.geometry import BoolArray, FloatArray

#: Headings tried per cell (a square repeats every 90°).
HEADINGS_RAD = tuple(math.radians(d) for d in range(0, 90, 15))


@dataclass(frozen=True)
class FreeSpace:
    """(H, W) free cells of a grid (origin: lower-left corner of cell [0, 0])."""

    origin: FloatArray  # (2,)
    resolution: float
    free: BoolArray  # (H, W)

    @classmethod
    def of(
        cls,
        world: CollisionWorld,
        origin: FloatArray,
        resolution: float,
        shape: tuple[int, int],
        *,
        margin: float = 0.0,
    ) -> FreeSpace:
        side = FOOTPRINT_SIDE_M + margin
        centres = grid_centres(origin, resolution, shape).reshape(-1, 2)
        clearance = world.clearance_at(centres)
        free = clearance >= side / 2
        band = np.flatnonzero(free & (clearance < side / math.sqrt(2)))
        fits = np.zeros(len(band), dtype=bool)
        for heading in HEADINGS_RAD:
            todo = ~fits
            if not todo.any():
                break
            poses = np.column_stack([centres[band[todo]], np.full(int(todo.sum()), heading)])
            fits[np.flatnonzero(todo)] = ~world.footprint_collisions(poses, side)
        free[band] = fits
        return cls(origin, resolution, free.reshape(shape))

    def cell(self, point: FloatArray) -> tuple[int, int]:
        """(row, col) of the cell holding ``point`` (x, y), clamped to the grid."""
        h, w = self.free.shape
        col = math.floor((float(point[0]) - self.origin[0]) / self.resolution)
        row = math.floor((float(point[1]) - self.origin[1]) / self.resolution)
        return min(max(row, 0), h - 1), min(max(col, 0), w - 1)

    def with_cells_free(self, *points: FloatArray) -> FreeSpace:
        """The same space with the cells of ``points`` free (endpoints checked exactly)."""
        free = self.free.copy()
        for p in points:
            free[self.cell(p)] = True
        return FreeSpace(self.origin, self.resolution, free)

    def contains(self, points: FloatArray) -> BoolArray:
        """Whether each of (N, 2) points lies in a free cell -> (N,)."""
        h, w = self.free.shape
        col = np.floor((points[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((points[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        out = np.zeros(len(points), dtype=bool)
        out[inside] = self.free[row[inside], col[inside]]
        return out

    def segment_free(self, a: FloatArray, b: FloatArray) -> bool:
        """Whether every point of the segment a-b (checked each half cell) is in a free cell."""
        n = max(2, math.ceil(float(np.linalg.norm(b - a)) / (self.resolution / 2)) + 1)
        points = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        return bool(self.contains(points).all())

    def checker(self) -> PointInFree:
        """A scalar ``(x, y) -> bool`` for OMPL's Python validity callback."""
        return PointInFree(
            self.free.tolist(), float(self.origin[0]), float(self.origin[1]), self.resolution
        )


@dataclass(frozen=True)
class PointInFree:
    """:meth:`FreeSpace.contains` for one point, in plain Python (no numpy per call)."""

    rows: list[list[bool]]
    x0: float
    y0: float
    resolution: float

    def __call__(self, x: float, y: float) -> bool:
        col = math.floor((x - self.x0) / self.resolution)
        row = math.floor((y - self.y0) / self.resolution)
        return 0 <= row < len(self.rows) and 0 <= col < len(self.rows[0]) and self.rows[row][col]
