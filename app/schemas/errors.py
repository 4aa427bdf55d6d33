"""The bodies of error responses, so the OpenAPI document describes what clients get."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field


class ErrorOut(BaseModel):
    """Any 4xx: ``detail`` says what is wrong and what to change."""

    detail: str = Field(examples=["environment living-room-s0-999 does not exist"])
    field: str | None = Field(None, description="The offending field, where there is one.")


class FieldError(BaseModel):
    field: str = Field(examples=["waypoints[3]"])
    message: str = Field(examples=["Input should be a finite number"])
    type: str | None = Field(None, examples=["finite_number"])


class ValidationErrorOut(BaseModel):
    """A 422: ``detail`` names the first problem; a request that does not match its
    schema also lists every problem (at most 20) under ``errors``."""

    detail: str = Field(examples=["waypoints[3]: Input should be a finite number"])
    field: str | None = Field(None, description="The offending field, where there is one.")
    errors: list[FieldError] | None = Field(None, description="Each schema problem, at most 20.")


#: Responses every route may give, documented once for the whole API (FastAPI would
#: otherwise document its own 422 body, which is not the one we send).
COMMON_RESPONSES: dict[int | str, dict[str, Any]] = {
    422: {"model": ValidationErrorOut, "description": "The request is not acceptable."},
}
