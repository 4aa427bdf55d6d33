"""Answering a hot route with its response model, serialised in the route's own thread.

FastAPI validates and serialises a sync route's return value in a second trip
to the thread pool; on the crowd's three calls per label that trip cost as much
as the route's SQL. A route that returns :func:`model_response` keeps its
``response_model`` (the OpenAPI document is unchanged) and skips that trip: the
model was built by our own code from typed values, so validating it again would
check nothing. Headers and cookies then go on the returned response itself.
"""

from __future__ import annotations

from fastapi import Response
from pydantic import BaseModel


def model_response(model: BaseModel, status_code: int = 200) -> Response:
    """``model`` as an ``application/json`` response, as FastAPI would serialise it."""
    return Response(
        model.model_dump_json(by_alias=True),
        status_code=status_code,
        media_type="application/json",
    )
