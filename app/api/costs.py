"""The learned cost: of a robot's waypoints, and as a cost map of a room."""

from __future__ import annotations

from functools import partial
from typing import Annotated, Any

import anyio
from fastapi import APIRouter, Depends, Query, Request, Response
from sqlalchemy.orm import Session

from app.api.auth import AUTH_RESPONSES, ApiCaller, ReadAccess, read_access
from app.api.deps import SessionDep, cpu_slots
from app.api.environments import EnvironmentId
from app.db import SessionFactory, transaction
from app.schemas.research import (
    DEFAULT_RESOLUTION_M,
    ERROR_RESPONSES,
    CostIn,
    CostMapFormat,
    CostMapIn,
    CostMapOut,
    CostOut,
    EnvironmentRef,
    ModelVersionId,
    Resolution,
)
from app.services.costs import (
    MEDIA_TYPES,
    CostMapJob,
    cached_costmap_bytes,
    costmap_bytes,
    costmap_job,
    score_waypoints,
    spec_key,
)
from app.services.research import ResearchCache, resolve_version, stored_spec, version_params
from planit.affordance.params import AffordanceParams
from planit.world.spec import EnvironmentSpec

# The caller is checked (and rate-limited) before anything else, the database included.
router = APIRouter(
    prefix="/api/v1",
    tags=["costs"],
    responses=AUTH_RESPONSES,
    dependencies=[Depends(read_access)],
)


async def get_cache(request: Request) -> ResearchCache:
    """The app's caches, made on first use (the event loop runs this, so never twice)."""
    cache = getattr(request.app.state, "research_cache", None)
    if not isinstance(cache, ResearchCache):
        cache = ResearchCache()
        request.app.state.research_cache = cache
    return cache


CacheDep = Annotated[ResearchCache, Depends(get_cache)]


def _room_and_model(
    session: Session, cache: ResearchCache, ref: EnvironmentRef
) -> tuple[str, str, EnvironmentSpec, int, AffordanceParams]:
    """(cache key, environment id, spec, model version id, parameters) of a request."""
    if ref.environment is not None:
        spec, room_key = ref.environment, spec_key(ref.environment)
    else:
        assert ref.environment_id is not None  # EnvironmentRef: exactly one
        spec, room_key = stored_spec(session, cache, ref.environment_id), f"id:{ref.environment_id}"
    version = resolve_version(session, ref.model_version)
    return room_key, spec.id, spec, version.id, version_params(cache, version)


@router.post("/cost", responses=ERROR_RESPONSES, summary="Score waypoints with the learned cost")
def post_cost(body: CostIn, session: SessionDep, cache: CacheDep, caller: ReadAccess) -> CostOut:
    """Each waypoint's cost c(t | E) and planning cost, which activity instance makes it
    costly (its responsibilities), and the trajectory's cost under every aggregation.
    The numbers are the `planit` library's (`planit.planning.costmap.waypoint_costs`,
    `planit.evaluation.learned.trajectory_cost`) for the same model and room. Without an
    API key, at most 250,000 waypoint x activity-instance pairs (docs/api.md)."""
    _, environment_id, spec, version_id, params = _room_and_model(session, cache, body)
    return score_waypoints(
        spec,
        environment_id,
        version_id,
        params,
        body.waypoints,
        body.aggregation,
        keyed=caller is not None,
    )


BINARY: dict[str, Any] = {"schema": {"type": "string", "format": "binary"}}
COSTMAP_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {
        "model": CostMapOut,
        "description": "The cost map: JSON (below), a PNG image (+y up), a float32 .npy "
        "(row 0 = lowest y) or a zip holding a ROS map_server map (docs/api.md).",
        "content": {
            MEDIA_TYPES[CostMapFormat.png]: BINARY,
            MEDIA_TYPES[CostMapFormat.npy]: BINARY,
            MEDIA_TYPES[CostMapFormat.ros]: BINARY,
        },
    },
    **ERROR_RESPONSES,
}


#: Cost maps computed at once per process (app.api.deps.CPU_SLOTS).
CostMapSlotsDep = Annotated[anyio.CapacityLimiter, Depends(cpu_slots("costmap_slots"))]


def _costmap_job(
    factory: SessionFactory,
    cache: ResearchCache,
    ref: EnvironmentRef,
    resolution: float,
    fmt: CostMapFormat,
    keyed: bool,
) -> CostMapJob:
    with transaction(factory) as session:
        room_key, environment_id, spec, version_id, params = _room_and_model(session, cache, ref)
    return costmap_job(
        room_key, spec, environment_id, version_id, params, resolution, fmt, keyed=keyed
    )


async def _costmap_response(
    request: Request,
    cache: ResearchCache,
    slots: anyio.CapacityLimiter,
    caller: ApiCaller | None,
    ref: EnvironmentRef,
    resolution: float,
    fmt: CostMapFormat,
) -> Response:
    """Look the room and model up in a short transaction (one of ``app.state.db_slots``),
    then compute, if the cache does not have it, in a worker thread without a session."""
    factory: SessionFactory = request.app.state.session_factory
    db_slots: anyio.CapacityLimiter = request.app.state.db_slots
    async with db_slots:
        job = await anyio.to_thread.run_sync(
            partial(_costmap_job, factory, cache, ref, resolution, fmt, caller is not None)
        )
    data = cached_costmap_bytes(cache, job)
    if data is None:
        async with slots:
            data = await anyio.to_thread.run_sync(partial(costmap_bytes, cache, job))
    headers = {"X-Model-Version": str(job.version_id)}
    if fmt is not CostMapFormat.json:
        suffix = {"png": "png", "npy": "npy", "ros": "zip"}[fmt.value]
        name = f"{job.environment_id}-v{job.version_id}-costmap.{suffix}"
        headers["Content-Disposition"] = f'attachment; filename="{name}"'
    return Response(data, media_type=MEDIA_TYPES[fmt], headers=headers)


@router.get(
    "/environments/{environment_id}/costmap",
    response_class=Response,
    responses=COSTMAP_RESPONSES,
    summary="A stored room's cost map",
)
async def get_costmap(
    environment_id: EnvironmentId,
    request: Request,
    cache: CacheDep,
    slots: CostMapSlotsDep,
    caller: ReadAccess,
    resolution: Annotated[Resolution, Query()] = DEFAULT_RESOLUTION_M,
    format: Annotated[CostMapFormat, Query(description="json, png, npy or ros.")] = (
        CostMapFormat.json
    ),
    model_version: Annotated[ModelVersionId | None, Query(description="Default: current.")] = None,
) -> Response:
    """The learned cost c(t | E) on a grid over the room's bounding box. Row 0 is the
    lowest y (the ROS convention); `origin` is the lower-left corner of cell [0][0].
    The resolution is rounded to whole millimetres. Without an API key a map may have up
    to 250 000 cells, with one up to 1 000 000 (more is a 422: use a coarser resolution).
    The same (room, model version, resolution) is computed once and then served from memory."""
    ref = EnvironmentRef(environment_id=environment_id, model_version=model_version)
    return await _costmap_response(request, cache, slots, caller, ref, resolution, format)


@router.post(
    "/costmap",
    response_class=Response,
    responses=COSTMAP_RESPONSES,
    summary="The cost map of a room given inline (or by id)",
)
async def post_costmap(
    body: CostMapIn,
    request: Request,
    cache: CacheDep,
    slots: CostMapSlotsDep,
    caller: ReadAccess,
) -> Response:
    """As `GET /api/v1/environments/{id}/costmap`, for a room of your own (`environment`)
    or a stored one (`environment_id`)."""
    return await _costmap_response(
        request, cache, slots, caller, body, body.resolution, body.format
    )
