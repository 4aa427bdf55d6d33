"""The learned model's cost of a whole trajectory, three ways (PLANIT_MODEL.md).

- ``product`` (the paper): Ψ(T) = Π_i c(t_i), computed as Σ_i log(c(t_i) + ε);
- ``mean``: the mean of c(t_i);
- ``max``: the largest c(t_i); one bad waypoint makes the trajectory bad.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from planit.affordance.densities import FloatArray
from planit.affordance.features import Instances
from planit.affordance.model import cost_map
from planit.affordance.params import AffordanceParams

Aggregation = Literal["product", "mean", "max"]
AGGREGATIONS: tuple[Aggregation, ...] = ("product", "mean", "max")

#: ε of the product form: far below any cost a person notices (the densities are O(0.1-1)),
#: and it keeps log finite where c is 0 (behind an edge's support).
PRODUCT_EPS = 1e-6


def trajectory_cost(
    waypoints: FloatArray,
    instances: Instances,
    params: AffordanceParams,
    how: Aggregation = "product",
) -> float:
    """The cost of the trajectory ``[x, y, …]`` (T, >=2) in a room with ``instances``."""
    c = cost_map(np.asarray(waypoints, dtype=float)[:, :2], instances, params)
    if how == "product":
        return float(np.log(c + PRODUCT_EPS).sum())
    if how == "mean":
        return float(c.mean())
    return float(c.max())
