"""The dataset as streamed JSON Lines, for key holders: ``/api/v1/export/*.jsonl``.

The body is streamed from a generator with sessions of its own
(:mod:`app.services.exports`), not the request's ``SessionDep``: that one is
committed and closed before the body starts to stream (see
:mod:`app.api.deps`), and one transaction held for a whole download would,
on SQLite, keep every writer waiting.
"""

from __future__ import annotations

from collections.abc import Iterator

from fastapi import APIRouter, Request
from fastapi.responses import StreamingResponse

from app.api.auth import AUTH_RESPONSES, KeyRequired
from app.db import SessionFactory
from app.services import exports

router = APIRouter(prefix="/api/v1/export", tags=["exports"], responses=AUTH_RESPONSES)

NDJSON = "application/x-ndjson"

EXAMPLES = {
    "environments.jsonl": {
        "id": "living_room-s0-0",
        "description": "a living room where a person watches TV",
        "seed": 0,
        "spec": {"category": "living_room", "name": "living room 0", "...": "..."},
    },
    "trajectories.jsonl": {
        "id": "living_room-s0-0-t0",
        "environment_id": "living_room-s0-0",
        "speed_mps": 0.5,
        "length_m": 4.2,
        "duration_s": 8.4,
        "seed": 0,
        "source": "sampled",
        "waypoints": [[0.5, 0.5, 0.0, 0.0], [0.6, 0.5, 0.0, 0.2]],
        "gold_segments": [],
    },
    "labels.jsonl": {
        "id": "3f1c9a0e-sub",
        "trajectory_id": "living_room-s0-0-t0",
        "annotator": {"source": "prolific", "external_id": "P1"},
        "source": "crowd",
        "excluded": False,
        "created_at": "2026-12-01T12:00:00Z",
        "segments": [{"start_s": 0.0, "end_s": 2.5, "label": "bad"}],
    },
}


def _responses(name: str) -> dict[int | str, dict[str, object]]:
    return {
        200: {
            "description": f"`{name}`: one compact JSON object per line (docs/dataset.md), "
            "sorted by id.",
            "content": {NDJSON: {"schema": {"type": "string"}, "example": EXAMPLES[name]}},
        },
        **AUTH_RESPONSES,
    }


def _stream(request: Request, name: str) -> StreamingResponse:
    factory: SessionFactory = request.app.state.session_factory
    body: Iterator[bytes] = exports.STREAMS[name](factory)
    return StreamingResponse(
        body, media_type=NDJSON, headers={"Content-Disposition": f'attachment; filename="{name}"'}
    )


@router.get(
    "/environments.jsonl",
    response_class=StreamingResponse,
    responses=_responses("environments.jsonl"),
    summary="Every environment, as JSON Lines",
)
def export_environments(request: Request, _caller: KeyRequired) -> StreamingResponse:
    """Every room: `{"id", "description", "seed", "spec"}` per line, exactly as
    `planit data export` writes `environments.jsonl`. Needs an API key."""
    return _stream(request, "environments.jsonl")


@router.get(
    "/trajectories.jsonl",
    response_class=StreamingResponse,
    responses=_responses("trajectories.jsonl"),
    summary="Every trajectory, as JSON Lines",
)
def export_trajectories(request: Request, _caller: KeyRequired) -> StreamingResponse:
    """Every trajectory with its waypoints `[x, y, theta, t]` and gold segments, exactly as
    `planit data export` writes `trajectories.jsonl`. Needs an API key."""
    return _stream(request, "trajectories.jsonl")


@router.get(
    "/labels.jsonl",
    response_class=StreamingResponse,
    responses=_responses("labels.jsonl"),
    summary="Every label submission, as JSON Lines",
)
def export_labels(request: Request, _caller: KeyRequired) -> StreamingResponse:
    """Every label submission with its annotator and segments, exactly as
    `planit data export` writes `labels.jsonl`. Needs an API key."""
    return _stream(request, "labels.jsonl")
