"""PlanIt's concepts as JSON-LD (activities, affordances, objects, model versions)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends
from fastapi.responses import JSONResponse

from app.api.auth import AUTH_RESPONSES, ReadAccess, read_access
from app.api.deps import SessionDep, SettingsDep
from app.schemas.research import KnowledgeGraphOut
from app.services.knowledge_graph import knowledge_graph

# The caller is checked (and rate-limited) before anything else, the database included.
router = APIRouter(
    prefix="/api/v1",
    tags=["knowledge graph"],
    responses=AUTH_RESPONSES,
    dependencies=[Depends(read_access)],
)

JSON_LD = "application/ld+json"


class JsonLdResponse(JSONResponse):
    media_type = JSON_LD


@router.get(
    "/knowledge-graph",
    response_class=JsonLdResponse,
    responses={200: {"model": KnowledgeGraphOut, "content": {JSON_LD: {}}}},
    summary="The knowledge graph (JSON-LD)",
)
def get_knowledge_graph(
    session: SessionDep, settings: SettingsDep, _caller: ReadAccess
) -> JsonLdResponse:
    """Activity types, the current model's planning affordances (parameters, prior,
    heatmaps), object types and their attributes, and the model versions, with the edges
    between them, as one JSON-LD document (`application/ld+json`). Every term of its
    `@context` is documented in docs/api.md."""
    document: dict[str, Any] = knowledge_graph(session, settings.public_base_url)
    return JsonLdResponse(document)
