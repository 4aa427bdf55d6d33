"""What planning with the learned cost can refuse."""

from __future__ import annotations

from typing import Literal

from planit.world.geometry import FloatArray


class EndpointNotFree(ValueError):
    """The start or the goal is where the PR2 footprint does not fit."""

    def __init__(self, which: Literal["start", "goal"], point: FloatArray, why: str) -> None:
        self.which = which
        self.point = (float(point[0]), float(point[1]))
        x, y = self.point
        super().__init__(f"{which} ({x:.3f}, {y:.3f}) is not on the free floor: {why}")


class NoPathFound(ValueError):
    """Start and goal are free but no collision-free path joins them (in the time given)."""
