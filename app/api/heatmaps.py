"""The learned model's pictures: per-activity heatmaps, edge curves, room cost maps.

``GET /media/heatmaps/v<id>/cost_map-<room>.png`` sits in front of the ``/media``
files: a room's cost map a learn did not draw is drawn on its first request and
stored with its model version (app.services.room_maps); a drawn one is the file.
"""

from __future__ import annotations

from functools import partial
from typing import Annotated

import anyio
from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import FileResponse

from app.api.auth import AUTH_RESPONSES, ReadAccess, read_access
from app.api.deps import SessionDep, cpu_slots
from app.api.environments import MAX_CURSOR, EnvironmentId
from app.api.limits import client_address, limit
from app.api.params import RowIdPath
from app.db import SessionFactory
from app.schemas.models import HeatmapOut
from app.schemas.research import ERROR_RESPONSES, HeatmapsOut, ModelVersionId, PictureKind
from app.services import room_maps
from app.services.research import decode_picture_cursor, encode_picture_cursor, resolve_version
from app.settings import Settings

# The caller is checked (and rate-limited) before anything else, the database included.
router = APIRouter(
    prefix="/api/v1/heatmaps",
    tags=["models"],
    responses=AUTH_RESPONSES,
    dependencies=[Depends(read_access)],
)
#: As open as the rest of ``/media``: the pages show these pictures.
media_router = APIRouter(include_in_schema=False)


def heatmap_out(picture: room_maps.Picture) -> HeatmapOut:
    kind, key, path = picture
    return HeatmapOut(kind=kind, key=key, url=f"/media/{path}")


#: Most pictures one ``GET /api/v1/heatmaps`` lists (the default too): a model's own
#: pictures are a few dozen, so only the rooms' cost maps ever need a second page.
MAX_LISTED_PICTURES = 500


@router.get("", responses=ERROR_RESPONSES, summary="The model's heatmap images")
def list_heatmaps(
    session: SessionDep,
    _caller: ReadAccess,
    model_version: Annotated[ModelVersionId | None, Query(description="Default: current.")] = None,
    kind: Annotated[PictureKind | None, Query(description="Only pictures of this kind.")] = None,
    limit: Annotated[
        int, Query(ge=1, le=MAX_LISTED_PICTURES, description="Pictures per page.")
    ] = MAX_LISTED_PICTURES,
    cursor: Annotated[
        str | None, Query(max_length=MAX_CURSOR, description="`next` of the previous page.")
    ] = None,
) -> HeatmapsOut:
    """The model version's images (kind, key, URL under `/media`), by kind and key, `limit`
    at a time: one heatmap per activity type, the edge curves, the manipulation clouds,
    and a cost map of every room. A learn draws the cost maps of
    `PLANIT_LEARN_PUBLISH_ROOMS` rooms; any other room's is drawn on the first request
    for its URL, then kept. Pass the page's `next` as `cursor` for the next page."""
    version = resolve_version(session, model_version)
    after = None if cursor is None else decode_picture_cursor(cursor)
    page, more = room_maps.picture_page(session, version, limit=limit, kind=kind, after=after)
    return HeatmapsOut(
        model_version=version.id,
        items=[heatmap_out(p) for p in page],
        next=encode_picture_cursor(page[-1][0], page[-1][1]) if more else None,
    )


#: Room maps one client address may have drawn per minute (per process; nothing counted
#: under PLANIT_RATE_LIMITS=off). Serving a map already drawn is not counted: this only
#: stops one caller from making the server draw a picture of every room under every version.
ROOM_MAPS_DRAWN_PER_MINUTE = 60

#: Room maps drawn at once per process (app.api.deps.CPU_SLOTS).
DrawSlotsDep = Annotated[anyio.CapacityLimiter, Depends(cpu_slots("room_map_slots"))]


@media_router.get(f"/media/{room_maps.HEATMAP_DIR}/v{{version_id}}/cost_map-{{environment_id}}.png")
async def room_cost_map(
    request: Request, version_id: RowIdPath, environment_id: EnvironmentId, slots: DrawSlotsDep
) -> FileResponse:
    """The room's cost map under the model version: the stored file, drawn first if no
    one drew it yet (404 for a version never published or an unknown room)."""
    settings: Settings = request.app.state.settings
    factory: SessionFactory = request.app.state.session_factory
    drawn = settings.media_root / room_maps.artefact_path(
        version_id, room_maps.COST_MAP_KIND, environment_id
    )
    if drawn.is_file():  # the common case: no database, no slot
        return FileResponse(drawn, media_type="image/png")
    limit(
        request,
        f"room-map:{client_address(request)}",
        ROOM_MAPS_DRAWN_PER_MINUTE,
        "room cost maps drawn for one address",
    )
    async with slots:
        path = await anyio.to_thread.run_sync(
            partial(room_maps.ensure_cost_map, factory, settings, version_id, environment_id)
        )
    return FileResponse(settings.media_root / path, media_type="image/png")
