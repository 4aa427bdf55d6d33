"""From labelled segments to training waypoints (PLANIT_MODEL.md, "Training data")."""

from __future__ import annotations

import numpy as np

from planit.affordance.densities import FloatArray

#: Default k: waypoints taken from each bad segment.
WAYPOINTS_PER_SEGMENT = 10


def segment_waypoints(
    waypoints: FloatArray, start_s: float, end_s: float, k: int = WAYPOINTS_PER_SEGMENT
) -> FloatArray:
    """Positions (n, 2), n <= k, of the waypoints ``[x, y, theta, t]`` timed in [start_s, end_s).

    When more than ``k`` fall in the segment, ``k`` evenly spaced ones (the
    first and the last included).
    """
    w = np.asarray(waypoints, dtype=float)
    inside = w[(w[:, 3] >= start_s) & (w[:, 3] < end_s), :2]
    if len(inside) > k:
        inside = inside[np.linspace(0, len(inside) - 1, k).round().astype(int)]
    return np.asarray(inside, dtype=float)
