"""``/admin/environments``: the rooms, and one room's drawing, activities, paths, cost map.

Every route needs a logged-in admin (``AdminDep``); nothing here changes state.
The drawing is :func:`planit.world.draw.draw_environment` (as ``planit envs
draw --trajectories`` writes it), served from a route of its own; the cost map
is the file the learner published for the current model version.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.responses import HTMLResponse, Response

from app.api import admin_auth
from app.api.admin_auth import AdminDep
from app.api.deps import SessionDep
from app.api.environments import EnvironmentId
from app.services import admin_envs
from app.web import templates

router = APIRouter(prefix="/admin/environments", include_in_schema=False)

ENVS_PER_PAGE = 50
MAX_PAGE = 100_000
PageQuery = Annotated[int, Query(ge=1, le=MAX_PAGE)]


@router.get("", response_class=HTMLResponse)
def environments_page(
    request: Request, admin: AdminDep, session: SessionDep, page: PageQuery = 1
) -> HTMLResponse:
    """The rooms in id order, ``ENVS_PER_PAGE`` a page, with their counts."""
    listing = admin_envs.list_environments(session, page=page, per_page=ENVS_PER_PAGE)
    return templates.TemplateResponse(
        request,
        "admin/environments.html",
        {
            "admin": admin,
            "csrf_token": admin_auth.csrf_token(request),
            "nav": "environments",
            "listing": listing,
        },
    )


@router.get("/{env_id}", response_class=HTMLResponse)
def environment_page(
    request: Request, env_id: EnvironmentId, admin: AdminDep, session: SessionDep
) -> HTMLResponse:
    """One room: its drawing with its trajectories, activities, trajectories, cost map; 404."""
    detail = admin_envs.environment_detail(session, env_id)
    return templates.TemplateResponse(
        request,
        "admin/environment.html",
        {
            "admin": admin,
            "csrf_token": admin_auth.csrf_token(request),
            "nav": "environments",
            "d": detail,
        },
    )


@router.get("/{env_id}/drawing.png", response_class=Response)
def environment_drawing(env_id: EnvironmentId, admin: AdminDep, session: SessionDep) -> Response:
    """The room from above with every trajectory drawn over it (PNG); 404 for no room."""
    return Response(
        admin_envs.drawing_png(session, env_id),
        media_type="image/png",
        headers={"Cache-Control": "private, no-cache"},
    )
