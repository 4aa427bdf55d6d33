"""``/models``: the current model's heatmaps, for people who would rather look than read;
``/models/heatcloud``: a manipulation scene's learned cost in 3-D (rotate and slice)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.responses import HTMLResponse
from sqlalchemy.orm import Session

from app.api.deps import SessionDep
from app.api.heatmaps import heatmap_out
from app.api.limits import PublicPageLimit
from app.api.models import version_out
from app.models import ModelVersion
from app.schemas.manipulation import HEAT_CLOUD_AXES, HEAT_CLOUD_CELL_M
from app.schemas.models import HeatmapOut
from app.schemas.research import ModelVersionId
from app.services import room_maps
from app.services.learning import current_version
from app.services.manipulation_learning import KEY
from app.services.manipulation_pictures import CLOUD_KIND
from app.services.manipulation_views import viewer_choices
from app.web import templates

router = APIRouter(include_in_schema=False)

#: Rooms whose cost maps the page shows at most (a database may hold 10,000): those drawn
#: first (the learn's ``PLANIT_LEARN_PUBLISH_ROOMS``, labelled rooms first, then any drawn
#: on a request), then others in id order; the rest are a count.
MAX_GALLERY_ROOMS = 24


def gallery_rooms(
    session: Session, version: ModelVersion, total: int
) -> tuple[list[HeatmapOut], int]:
    """The rooms' cost maps the page shows, and how many more of the ``total`` there are."""
    shown = [heatmap_out(p) for p in room_maps.gallery(session, version, MAX_GALLERY_ROOMS)]
    return shown, max(0, total - len(shown))


@router.get("/models", response_class=HTMLResponse, dependencies=[PublicPageLimit])
def models_page(request: Request, session: SessionDep) -> HTMLResponse:
    """The current model's heatmaps, edge curves, some rooms' cost maps and heat clouds."""
    version = current_version(session)
    model = None if version is None else version_out(session, version)
    manipulation = None if model is None else model.parameters.get(KEY)
    rooms, more_rooms = (
        ([], 0)
        if version is None or model is None
        else gallery_rooms(session, version, model.room_cost_maps.count)
    )
    return templates.TemplateResponse(
        request,
        "models.html",
        {
            "model": model,
            "manipulation": manipulation,
            "cloud_kind": CLOUD_KIND,
            "rooms": rooms,
            "more_rooms": more_rooms,
        },
    )


@router.get("/models/heatcloud", response_class=HTMLResponse, dependencies=[PublicPageLimit])
def heat_cloud_page(
    request: Request,
    session: SessionDep,
    scene: Annotated[str | None, Query(max_length=64)] = None,
    version: Annotated[ModelVersionId | None, Query()] = None,
) -> HTMLResponse:
    """The viewer: static HTML and ``static/heatcloud.js``, which reads
    ``GET /api/v1/manipulation/scenes/{id}/heatcloud``."""
    scenes, versions = viewer_choices(session)
    config = {
        "scenes": scenes,
        "versions": [{"id": v, "current": current} for v, current in versions],
        "scene": scene if scene is not None else (scenes[0] if scenes else None),
        "version": version,
        "axes": list(HEAT_CLOUD_AXES),
        "cell_m": HEAT_CLOUD_CELL_M,
    }
    return templates.TemplateResponse(request, "heatcloud.html", {"config": config})
