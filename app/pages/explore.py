"""``/explore``: a room's learned cost map, hover read-outs, and plans between two clicks.

The page is static HTML plus ``static/explore.js``, which reads the public JSON
API. It sets an explorer grant cookie (:mod:`app.services.page_grants`) so that
its visitors can plan without an API key of their own (none under
``PLANIT_API_READS_OPEN=false``: there the page works with a key pasted into it).
"""

from __future__ import annotations

import time

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from app.api.deps import SettingsDep
from app.services.page_grants import GRANT_COOKIE, GRANT_TTL_S, issue_grant
from app.web import templates

router = APIRouter(include_in_schema=False)

#: Cost-map resolution the page asks for, metres per cell.
EXPLORER_RESOLUTION_M = 0.05
#: Rooms listed in the picker at most.
EXPLORER_MAX_ROOMS = 500
#: The planner's weight the page starts with.
EXPLORER_DEFAULT_WEIGHT = 5.0


@router.get("/explore", response_class=HTMLResponse)
def explore_page(request: Request, settings: SettingsDep) -> HTMLResponse:
    config = {"resolution": EXPLORER_RESOLUTION_M, "max_rooms": EXPLORER_MAX_ROOMS}
    response = templates.TemplateResponse(
        request,
        "explore.html",
        {
            "config": config,
            "resolution": EXPLORER_RESOLUTION_M,
            "default_weight": EXPLORER_DEFAULT_WEIGHT,
        },
    )
    if not settings.api_reads_open:
        return response  # every call needs a key (app.api.auth.plan_access): no grant
    response.set_cookie(
        GRANT_COOKIE,
        issue_grant(settings.resolved_secret_key(), time.time()),
        max_age=GRANT_TTL_S,
        path="/api/v1/plan",
        httponly=True,
        samesite="strict",
        secure=settings.secure_cookies,
    )
    return response
