"""The learned manipulation cost of a held-object path (docs/manipulation.md)."""

from __future__ import annotations

from fastapi import APIRouter, Depends

from app.api.auth import AUTH_RESPONSES, ReadAccess, read_access
from app.api.deps import SessionDep
from app.schemas.manipulation import ManipulationCostIn, ManipulationCostOut
from app.schemas.research import ERROR_RESPONSES
from app.services.manipulation_costs import score_path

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
