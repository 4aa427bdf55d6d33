"""Liveness and readiness probes."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from sqlalchemy.exc import SQLAlchemyError

from app.api.deps import EngineDep
from app.migrate import SchemaState, schema_status

router = APIRouter(tags=["health"])


class Health(BaseModel):
    status: Literal["ok"] = "ok"


class Readiness(BaseModel):
    status: Literal["ready", "unavailable"]
    database: str
    revision: str | None
    detail: str


@router.get("/healthz", response_model=Health)
def healthz() -> Health:
    """The process is alive and serving."""
    return Health()


@router.get(
    "/readyz",
    response_model=Readiness,
    responses={503: {"model": Readiness, "description": "database unreachable or not migrated"}},
)
def readyz(request: Request, engine: EngineDep) -> Readiness | JSONResponse:
    """The database answers and is at the revision this code expects."""
    head: str = request.app.state.head_revision
    backend = engine.dialect.name
    try:
        status = schema_status(engine, head=head)
    except SQLAlchemyError as exc:
        body = Readiness(
            status="unavailable",
            database=backend,
            revision=None,
            detail=f"database unreachable: {exc.__class__.__name__}",
        )
        return JSONResponse(body.model_dump(), status_code=503)
    ready = status.state is SchemaState.current
    body = Readiness(
        status="ready" if ready else "unavailable",
        database=backend,
        revision=status.database_revision,
        detail=status.message,
    )
    return body if ready else JSONResponse(body.model_dump(), status_code=503)
