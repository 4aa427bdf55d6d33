"""The learned manipulation cost of a held-object path (``POST /api/v1/manipulation/cost``)."""

from __future__ import annotations

import numpy as np
from sqlalchemy.orm import Session

from app.schemas.manipulation import ManipulationCostIn, ManipulationCostOut, WaypointCost
from app.services.manipulation_views import manipulation_params
from app.services.research import resolve_version
from planit.manipulation.model import cost, instances_of, log_terms
from planit.manipulation.params import pair_name


def score_path(session: Session, body: ManipulationCostIn) -> ManipulationCostOut:
    """Each waypoint's c(t | E) under the version's manipulation model, the instance that
    contributes most, and the path's max and mean (the numbers of
    :func:`planit.manipulation.model.cost`)."""
    version = resolve_version(session, body.model_version)
    params = manipulation_params(version)
    positions, axes, _ = body.path.arrays()
    instances = instances_of(body.scene)
    if len(instances) == 0:
        costs = np.zeros(len(positions))
        top: list[tuple[str | None, str | None]] = [(None, None)] * len(positions)
    else:
        costs = cost(positions, axes, instances, params)
        best = np.argmax(log_terms(positions, axes, instances, params), axis=1)  # (N, I) -> (N,)
        top = [(pair_name(int(instances.pair[i])), instances.owner[i]) for i in best]
    return ManipulationCostOut(
        model_version=version.id,
        scene_id=body.scene.id,
        waypoints=[
            WaypointCost(cost=float(c), pair=pair, owner=owner)
            for c, (pair, owner) in zip(costs, top, strict=True)
        ],
        cost_max=float(costs.max()),
        cost_mean=float(costs.mean()),
    )
