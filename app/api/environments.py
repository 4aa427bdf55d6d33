"""The rooms: a paginated list, and one room with its spec."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Path, Query

from app.api.auth import AUTH_RESPONSES, ReadAccess, read_access
from app.api.deps import SessionDep
from app.models import Environment, EnvironmentCategory
from app.schemas.research import (
    ERROR_RESPONSES,
    EnvironmentOut,
    EnvironmentPageOut,
    EnvironmentSummaryOut,
)
from app.services.research import count_trajectories, environment_page, get_environment
from planit.world.spec import EnvironmentSpec

# The caller is checked (and rate-limited) before anything else, the database included.
router = APIRouter(
    prefix="/api/v1/environments",
    tags=["environments"],
    responses=AUTH_RESPONSES,
    dependencies=[Depends(read_access)],
)

MAX_PAGE = 100
#: Longest cursor accepted (ours are ~100 characters).
MAX_CURSOR = 512
EnvironmentId = Annotated[
    str,
    Path(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$", description="Id."),
]


def summary(env: Environment) -> EnvironmentSummaryOut:
    return EnvironmentSummaryOut(
        id=env.id, category=env.category.value, name=env.name, description=env.description
    )


@router.get("", responses=ERROR_RESPONSES, summary="List the rooms")
def list_environments(
    session: SessionDep,
    _caller: ReadAccess,
    limit: Annotated[int, Query(ge=1, le=MAX_PAGE, description="Rooms per page.")] = 50,
    cursor: Annotated[
        str | None, Query(max_length=MAX_CURSOR, description="`next` of the previous page.")
    ] = None,
    category: Annotated[EnvironmentCategory | None, Query(description="Only this kind.")] = None,
) -> EnvironmentPageOut:
    """The stored rooms in id order, `limit` at a time. Pass the page's `next` as `cursor`
    for the next page (it is opaque; `null` on the last page)."""
    rows, next_cursor = environment_page(session, limit=limit, cursor=cursor, category=category)
    return EnvironmentPageOut(items=[summary(e) for e in rows], next=next_cursor)


@router.get("/{environment_id}", responses=ERROR_RESPONSES, summary="One room, with its spec")
def get_environment_detail(
    environment_id: EnvironmentId, session: SessionDep, _caller: ReadAccess
) -> EnvironmentOut:
    """A room: its spec (the environment document, docs/environments.md) and how many
    trajectories it has."""
    env = get_environment(session, environment_id)
    return EnvironmentOut(
        **summary(env).model_dump(),
        n_trajectories=count_trajectories(session, env.id),
        spec=EnvironmentSpec.model_validate(env.spec),
    )
