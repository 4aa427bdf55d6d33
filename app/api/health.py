"""Liveness and readiness probes."""

from __future__ import annotations

from typing import Any, Literal

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict
from sqlalchemy.exc import SQLAlchemyError

from app.api.deps import EngineDep
from app.migrate import SchemaState, schema_status

router = APIRouter(tags=["health"])


class Health(BaseModel):
    """The process answers; says nothing of the database."""

    status: Literal["ok"] = "ok"

    model_config = ConfigDict(json_schema_extra={"examples": [{"status": "ok"}]})


#: The body of a 503 from ``/readyz``: the database is behind the code's migrations.
UNAVAILABLE_EXAMPLE: dict[str, Any] = {
    "status": "unavailable",
    "database": "postgresql",
    "revision": "0002",
    "detail": "database is at 0002 but this code needs revision 0003: run `planit db upgrade`",
}


class Readiness(BaseModel):
    """Whether the database answers and is at the migration revision this code expects."""

    status: Literal["ready", "unavailable"]
    database: str
    revision: str | None
    detail: str

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "status": "ready",
                    "database": "postgresql",
                    "revision": "0003",
                    "detail": "database is at revision 0003",
                }
            ]
        }
    )


@router.get("/healthz", response_model=Health)
def healthz() -> Health:
    """The process is alive and serving."""
    return Health()


@router.get(
    "/readyz",
    response_model=Readiness,
    responses={
        503: {
            "model": Readiness,
            "description": "database unreachable or not migrated",
            "content": {"application/json": {"example": UNAVAILABLE_EXAMPLE}},
        }
    },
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
