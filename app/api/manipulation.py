"""The manipulation routes: the learned cost of a held-object path, and a stored scene's heat
cloud (docs/manipulation.md)."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Depends, Query

from app.api.auth import AUTH_RESPONSES, ReadAccess, read_access
from app.api.deps import SessionDep
from app.api.environments import EnvironmentId
from app.schemas.manipulation import (
    HEAT_CLOUD_CELL_M,
    HEAT_CLOUD_MAX_CELL_M,
    HEAT_CLOUD_MIN_CELL_M,
    MAX_HEAT_CLOUD_CELLS,
    HeatCloudOut,
    ManipulationCostIn,
    ManipulationCostOut,
)
from app.schemas.research import ERROR_RESPONSES, ModelVersionId
from app.services.manipulation_costs import score_path
from app.services.manipulation_views import heat_cloud

#: The names of app.schemas.manipulation.HEAT_CLOUD_AXES.
HeatCloudAxis = Literal["x", "-x", "y", "-y", "z", "-z"]

# The caller is checked (and rate-limited) before anything else, as for the navigation cost.
router = APIRouter(
    prefix="/api/v1/manipulation",
    tags=["manipulation"],
    responses=AUTH_RESPONSES,
    dependencies=[Depends(read_access)],
)


@router.post(
    "/cost", responses=ERROR_RESPONSES, summary="Score a held-object path with the learned cost"
)
def post_manipulation_cost(
    body: ManipulationCostIn, session: SessionDep, _caller: ReadAccess
) -> ManipulationCostOut:
    """Each waypoint's cost c(t | E) of carrying the held object there with that axis, the
    attribute pair and target that contribute most, and the path's max and mean, under the
    manipulation model of a version (the current one by default)."""
    return score_path(session, body)


@router.get(
    "/scenes/{scene_id}/heatcloud",
    responses=ERROR_RESPONSES,
    summary="A stored scene's learned cost over its 3-D workspace (the heat cloud)",
)
def get_heat_cloud(
    scene_id: EnvironmentId,
    session: SessionDep,
    _caller: ReadAccess,
    axis: Annotated[
        HeatCloudAxis, Query(description="The held object's fixed axis: x, -x, y, -y, z or -z.")
    ] = "x",
    cell_m: Annotated[
        float,
        Query(
            ge=HEAT_CLOUD_MIN_CELL_M,
            le=HEAT_CLOUD_MAX_CELL_M,
            description="Cell side, m; the grid may have at most "
            f"{MAX_HEAT_CLOUD_CELLS} cells (more is a 422).",
        ),
    ] = HEAT_CLOUD_CELL_M,
    model_version: Annotated[ModelVersionId | None, Query(description="Default: current.")] = None,
) -> HeatCloudOut:
    """c(t | E) of carrying the scene's held object with a fixed axis at every cell centre of
    its workspace grid (`planit.manipulation.heatcloud.cost_grid`), the reachable cells marked,
    under a version's manipulation model: what the viewer at `/models/heatcloud` draws.
    404 for an unknown scene (or a navigation room), an unknown version, or a version
    without a manipulation model."""
    return heat_cloud(session, scene_id, model_version, axis, cell_m)
