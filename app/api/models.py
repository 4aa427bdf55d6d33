"""The learned models: the current one, any version by id, and the list."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Query
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.api.auth import AUTH_RESPONSES, read_access
from app.api.deps import SessionDep
from app.api.params import MAX_ROW_ID, RowIdPath
from app.models import ModelVersion
from app.schemas.models import (
    EXAMPLE_SUMMARIES,
    HeatmapOut,
    ModelSummaryOut,
    ModelVersionOut,
    RoomCostMapsOut,
)
from app.services import room_maps
from app.services.errors import NotFound
from app.services.learning import current_version

# The caller is checked (and rate-limited) before anything else, the database included.
router = APIRouter(
    prefix="/api/v1/models",
    tags=["models"],
    responses=AUTH_RESPONSES,
    dependencies=[Depends(read_access)],
)


def version_out(session: Session, version: ModelVersion) -> ModelVersionOut:
    """The version as the API shows it: its own pictures, and where its rooms' cost maps
    are (one per room, so not listed here; each is drawn on its first request when the
    learn did not draw it, app.services.room_maps)."""
    cost_map = room_maps.artefact_path(version.id, room_maps.COST_MAP_KIND, "{environment_id}")
    return ModelVersionOut(
        id=version.id,
        is_current=version.is_current,
        created_at=version.created_at,
        published_at=version.published_at,
        schema_version=version.schema_version,
        parameters=version.parameters,
        log_likelihood_trace=version.log_likelihood_trace,
        n_iter=version.n_iter,
        converged=version.converged,
        n_labels=version.n_labels,
        n_waypoints=version.n_waypoints,
        n_annotators=version.n_annotators,
        fit_seconds=version.fit_seconds,
        heatmaps=[
            HeatmapOut(kind=k, key=key, url=f"/media/{path}")
            for k, key, path in room_maps.model_pictures(session, version)
        ],
        room_cost_maps=RoomCostMapsOut(
            count=room_maps.count_cost_maps(session, version),
            url_template=f"/media/{cost_map}",
            listing=f"/api/v1/heatmaps?model_version={version.id}&kind={room_maps.COST_MAP_KIND}",
        ),
    )


@router.get("/latest")
def latest_model(session: SessionDep) -> ModelVersionOut:
    """The current model: its parameters, log-likelihood trace and heatmaps."""
    version = current_version(session)
    if version is None:
        raise NotFound("no model has been learned yet: label some videos (or run `planit learn`)")
    return version_out(session, version)


#: Most versions one ``GET /api/v1/models`` lists (the default too).
MAX_LISTED_VERSIONS = 100


@router.get("", responses={200: {"content": {"application/json": {"example": EXAMPLE_SUMMARIES}}}})
def list_models(
    session: SessionDep,
    limit: Annotated[
        int, Query(ge=1, le=MAX_LISTED_VERSIONS, description="How many versions, at most.")
    ] = MAX_LISTED_VERSIONS,
    before: Annotated[
        int | None,
        Query(
            ge=1,
            le=MAX_ROW_ID,
            description="Only versions older than this id: the last id of a page, for the next.",
        ),
    ] = None,
) -> list[ModelSummaryOut]:
    """The model versions, newest first: at most ``limit`` of them, those older than
    ``before`` when given (pass the last id of a page to get the next)."""
    query = select(ModelVersion).order_by(ModelVersion.id.desc()).limit(limit)
    if before is not None:
        query = query.where(ModelVersion.id < before)
    versions = session.scalars(query)
    return [
        ModelSummaryOut(
            id=v.id,
            is_current=v.is_current,
            created_at=v.created_at,
            n_labels=v.n_labels,
            n_iter=v.n_iter,
            converged=v.converged,
        )
        for v in versions
    ]


@router.get("/{version_id}")
def get_model(version_id: RowIdPath, session: SessionDep) -> ModelVersionOut:
    """One model version by id, current or not: its parameters, trace and heatmaps."""
    version = session.get(ModelVersion, version_id)
    if version is None:
        raise NotFound(f"model version {version_id} does not exist")
    return version_out(session, version)
