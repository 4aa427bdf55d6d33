"""The learned model's cost of a whole trajectory, four ways (PLANIT_MODEL.md, "Trajectory cost").

- ``product`` (the paper's form, read so that it is cumulative): each waypoint
  t is fine with probability 1 - q(t), where q(t) = c_act / (c_act + c_bg) is
  the posterior that a bad label at t comes from an activity rather than from
  the room's uniform background; the trajectory is fine only if every waypoint
  is, so its cost is -Σ_i log(1 - q(t_i)) = Σ_i log(1 + c_act(t_i) / c_bg),
  the log of a product of per-waypoint factors that are ≥ 1 and equal 1 far
  from every activity. Empty stretches add nothing; every annoying waypoint adds.
- ``mean``: the mean of c(t_i).
- ``max``: the largest c(t_i); one bad waypoint makes the trajectory bad.
- ``logsum``: the literal Σ_i log(c(t_i) + ε), kept to show why it fails: far
  from every activity c ≪ 1, each such waypoint adds a large negative term,
  and longer paths rank as better (docs/evaluation.md).

For ``product``, c_act(t) = Σ_i η_i Ψ_i(t) over the room's instances and
c_bg = η₀ / area, both in the fitted mixture's own units; for a model fitted by
the exposure-normalised EM (:mod:`planit.affordance.exposure`) both are rates per
labelled waypoint, and c_bg = η₀. A model fitted without
the background component has no η₀; it then gets :data:`REFERENCE_BACKGROUND_SHARE`,
the share the background starts EM with (``EMConfig.background_start``).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from planit.affordance.densities import FloatArray
from planit.affordance.features import Instances
from planit.affordance.model import cost_map
from planit.affordance.params import AffordanceParams

Aggregation = Literal["product", "mean", "max", "logsum"]
AGGREGATIONS: tuple[Aggregation, ...] = ("product", "mean", "max", "logsum")

#: ε of the literal ``logsum`` form: far below any cost a person notices (the densities
#: are O(0.1-1)), and it keeps log finite where c is 0 (behind an edge's support).
PRODUCT_EPS = 1e-6
#: η₀ assumed for a model fitted without a background component (``product`` only), against
#: its η, which sums to 1 (a constant for every trajectory: it changes no ranking within a
#: room, only how fast the product grows).
REFERENCE_BACKGROUND_SHARE = 0.1


def activity_to_background(
    c: FloatArray, instances: Instances, params: AffordanceParams, area: float
) -> FloatArray:
    """c_act / c_bg at waypoints whose mixture cost is ``c`` (T,) (the module docstring)."""
    if area <= 0:
        raise ValueError(f"a room's area must be positive, got {area} m²")
    eta0 = float(params.eta0[0]) if params.background else REFERENCE_BACKGROUND_SHARE
    eta_room = float(params.eta[instances.type_index].sum())
    per = 1.0 if params.exposure_normalised else area  # η₀ per labelled waypoint, or per m²
    return np.asarray(c * eta_room * per / eta0, dtype=float)


def trajectory_cost(
    waypoints: FloatArray,
    instances: Instances,
    params: AffordanceParams,
    how: Aggregation = "product",
    *,
    area: float | None = None,
) -> float:
    """The cost of the trajectory ``[x, y, …]`` (T, >=2) in a room with ``instances``.

    ``area`` (m², the room's floor) is needed by ``product`` only.
    """
    c = cost_map(np.asarray(waypoints, dtype=float)[:, :2], instances, params)
    return aggregate(c, instances, params, how, area=area)


def aggregate(
    c: FloatArray,
    instances: Instances,
    params: AffordanceParams,
    how: Aggregation = "product",
    *,
    area: float | None = None,
) -> float:
    """A trajectory's cost from its waypoints' mixture costs ``c`` (T,) (the module docstring)."""
    if how == "product":
        if area is None:
            raise ValueError("the product aggregation needs the room's area")
        return float(np.log1p(activity_to_background(c, instances, params, area)).sum())
    if how == "logsum":
        return float(np.log(c + PRODUCT_EPS).sum())
    if how == "mean":
        return float(c.mean())
    return float(c.max())
