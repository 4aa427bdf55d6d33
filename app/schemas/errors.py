"""The body of every error response (app/api/errors.py), so OpenAPI says what clients get."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class FieldErrorOut(BaseModel):
    field: str = Field(examples=["waypoints[3]"])
    message: str = Field(examples=["Input should be a finite number"])
    type: str | None = Field(None, examples=["finite_number"])


class ErrorOut(BaseModel):
    """Every 4xx: ``detail`` says what is wrong and what to change. A request that does not
    match its schema also lists each problem (at most 20) under ``errors``."""

    detail: str
    field: str | None = Field(None, description="The offending field, when one is to blame.")
    errors: list[FieldErrorOut] | None = Field(None, description="Per field (validation only).")

    model_config = ConfigDict(
        json_schema_extra={"examples": [{"detail": "environment 'nowhere' does not exist"}]}
    )


#: Responses every route may give, documented once for the whole API (FastAPI would
#: otherwise document its own 422 body, which is not the one we send).
COMMON_RESPONSES: dict[int | str, dict[str, Any]] = {
    422: {"model": ErrorOut, "description": "The request is not acceptable (the detail says why)."},
}
