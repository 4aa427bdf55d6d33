"""``/admin/scenes``: the manipulation scenes, and one scene's objects, people, held-object
paths and learned cost.

Every route needs a logged-in admin (``AdminDep``); nothing here changes state. The
heat cloud is :func:`planit.manipulation.heatcloud.cloud_image` under the current model,
drawn on request (about 0.1 s); the 3-D viewer at ``/models/heatcloud`` turns and slices
the same cost.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.responses import HTMLResponse, Response

from app.api import admin_auth
from app.api.admin_auth import AdminDep
from app.api.deps import SessionDep
from app.api.environments import EnvironmentId
from app.api.manipulation import HeatCloudAxis
from app.schemas.manipulation import HEAT_CLOUD_AXES
from app.services import admin_scenes
from app.web import templates

router = APIRouter(prefix="/admin/scenes", include_in_schema=False)

SCENES_PER_PAGE = 50
MAX_PAGE = 100_000
PageQuery = Annotated[int, Query(ge=1, le=MAX_PAGE)]


@router.get("", response_class=HTMLResponse)
def scenes_page(
    request: Request, admin: AdminDep, session: SessionDep, page: PageQuery = 1
) -> HTMLResponse:
    """The manipulation scenes in id order, ``SCENES_PER_PAGE`` a page, with their counts."""
    listing = admin_scenes.list_scenes(session, page=page, per_page=SCENES_PER_PAGE)
    return templates.TemplateResponse(
        request,
        "admin/scenes.html",
        {
            "admin": admin,
            "csrf_token": admin_auth.csrf_token(request),
            "nav": "scenes",
            "listing": listing,
        },
    )


@router.get("/{scene_id}", response_class=HTMLResponse)
def scene_page(
    request: Request,
    scene_id: EnvironmentId,
    admin: AdminDep,
    session: SessionDep,
    axis: HeatCloudAxis = "x",
) -> HTMLResponse:
    """One scene: what is on and around its surface, its paths, its heat cloud with the
    carried object's axis ``axis``; 404."""
    detail = admin_scenes.scene_detail(session, scene_id)
    return templates.TemplateResponse(
        request,
        "admin/scene.html",
        {
            "admin": admin,
            "csrf_token": admin_auth.csrf_token(request),
            "nav": "scenes",
            "d": detail,
            "axes": list(HEAT_CLOUD_AXES),
            "axis": axis,
        },
    )


@router.get("/{scene_id}/cloud.png", response_class=Response)
def scene_cloud(
    scene_id: EnvironmentId, admin: AdminDep, session: SessionDep, axis: HeatCloudAxis = "x"
) -> Response:
    """The current model's cost in the scene, held axis ``axis``, as a point cloud (PNG);
    404 for no scene and for no manipulation model."""
    return Response(
        admin_scenes.cloud_png(session, scene_id, axis),
        media_type="image/png",
        headers={"Cache-Control": "private, no-cache"},
    )
