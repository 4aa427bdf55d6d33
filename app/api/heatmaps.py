"""The learned model's pictures: per-activity heatmaps, edge curves, room cost maps."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Query
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.api.auth import AUTH_RESPONSES, ReadAccess, read_access
from app.api.deps import SessionDep
from app.models import Artefact
from app.schemas.models import HeatmapOut
from app.schemas.research import ERROR_RESPONSES, HeatmapsOut, ModelVersionId
from app.services.research import resolve_version

# The caller is checked (and rate-limited) before anything else, the database included.
router = APIRouter(
    prefix="/api/v1/heatmaps",
    tags=["models"],
    responses=AUTH_RESPONSES,
    dependencies=[Depends(read_access)],
)


def heatmaps_of(session: Session, version_id: int) -> list[HeatmapOut]:
    """A model version's images, by kind and key, each with its URL under ``/media``."""
    rows = session.scalars(
        select(Artefact)
        .where(Artefact.model_version_id == version_id)
        .order_by(Artefact.kind, Artefact.key)
    )
    return [HeatmapOut(kind=a.kind, key=a.key, url=f"/media/{a.path}") for a in rows]


@router.get("", responses=ERROR_RESPONSES, summary="The model's heatmap images")
def list_heatmaps(
    session: SessionDep,
    _caller: ReadAccess,
    model_version: Annotated[ModelVersionId | None, Query(description="Default: current.")] = None,
) -> HeatmapsOut:
    """The images written when the model version was learned (kind, key, URL under
    `/media`): one heatmap per activity type, its edge curve, cost maps of rooms."""
    version = resolve_version(session, model_version)
    return HeatmapsOut(model_version=version.id, items=heatmaps_of(session, version.id))
