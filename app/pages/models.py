"""``/models``: the current model's heatmaps, for people who would rather look than read."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from app.api.deps import SessionDep
from app.api.models import version_out
from app.services.learning import current_version
from app.web import templates

router = APIRouter(include_in_schema=False)


@router.get("/models", response_class=HTMLResponse)
def models_page(request: Request, session: SessionDep) -> HTMLResponse:
    version = current_version(session)
    model = None if version is None else version_out(session, version)
    return templates.TemplateResponse(request, "models.html", {"model": model})
