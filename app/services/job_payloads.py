"""What each job kind's payload may hold: one pydantic model per kind, with bounds.

A payload is checked twice: by :func:`app.services.jobs.enqueue` (so the CLI,
the admin pages and the API refuse it at once) and by the kind's handler
before any work starts (a job queued before these bounds existed, or written
into the table by hand, fails for good instead of running for ever). Unknown
keys are refused, so a typo is not silently ignored.

The bounds are the admin data page's (``app/pages/admin_data.py`` imports them
from here): a job can ask for no more than its form can.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from app.models.base import MAX_ROW_ID
from app.services.data_jobs import MAX_FOLDER_CHARS
from app.services.errors import Invalid
from planit.world.spec import Identifier

#: Most rooms of one category one job (or one form) asks for.
MAX_ROOMS = 100
#: Most trajectories per room one sampling job asks for (as ``planit trajectories sample``).
MAX_PER_ENV = 200
#: Longest a diagnostic ping may hold its job, seconds.
MAX_PING_SLEEP_S = 3600.0
#: Longest free text in a ping's payload (its note, its exclusive key, its file).
MAX_PING_TEXT = 1000

Rooms = Annotated[int, Field(ge=0, le=MAX_ROOMS)]
Seed = Annotated[int, Field(ge=0, le=MAX_ROW_ID)]
PingText = Annotated[str, Field(min_length=1, max_length=MAX_PING_TEXT)]
Folder = Annotated[str, Field(min_length=1, max_length=MAX_FOLDER_CHARS)]


class Payload(BaseModel):
    """Base of every kind's payload: unknown keys are an error."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class PingPayload(Payload):
    """``ping``: all optional (see :func:`worker.handlers.ping`)."""

    sleep_s: float = Field(0.0, ge=0.0, le=MAX_PING_SLEEP_S)
    fail_attempts: int = Field(0, ge=0, le=100)
    append_to: PingText | None = None
    exclusive: PingText | None = None
    note: str | None = Field(None, max_length=MAX_PING_TEXT)


class LearnPayload(Payload):
    """``learn``: nothing (it refits from every label)."""


class RenderVideoPayload(Payload):
    """``render_video``: the trajectory to render."""

    trajectory_id: Identifier


class EvaluateModelPayload(Payload):
    """``evaluate_model``: the model version to score."""

    model_version_id: int = Field(ge=1, le=MAX_ROW_ID)


class GenerateRoomsPayload(Payload):
    """``generate_rooms``: how many rooms of each category, and the seed."""

    bedrooms: Rooms = 0
    living_rooms: Rooms = 0
    seed: Seed = 0


class SampleTrajectoriesPayload(Payload):
    """``sample_trajectories``: trajectories per room without any, and the seed."""

    per_env: int = Field(ge=1, le=MAX_PER_ENV)
    seed: Seed = 0


class DatasetFolderPayload(Payload):
    """``import_dataset`` and ``export_dataset``: a folder under PLANIT_DATASETS_DIR."""

    path: Folder


P = TypeVar("P", bound=Payload)


class InvalidPayload(Invalid):
    """A job's payload does not fit its kind's model; retrying would fail the same way."""


def parse(kind: str, model: type[P], payload: Mapping[str, Any]) -> P:
    """``payload`` as ``kind``'s ``model``; :class:`InvalidPayload` naming the first bad field."""
    try:
        return model.model_validate(dict(payload))
    except ValidationError as exc:
        error = exc.errors()[0]
        where = ".".join(str(part) for part in error["loc"]) or "payload"
        raise InvalidPayload(
            f"{kind} payload: {where}: {_reason(error)}", field=where.split(".")[0]
        ) from None


def _reason(error: Any) -> str:
    if error["type"] == "extra_forbidden":
        return "unknown key"
    if error["type"] == "missing":
        return "required"
    return str(error["msg"])
