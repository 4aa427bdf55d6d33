"""The admin data page's JSON: what ``GET /admin/data/progress.json`` answers."""

from __future__ import annotations

import datetime as dt
from typing import Any

from pydantic import BaseModel, Field

from app.schemas.admin import RenderProgress


class DataJobOut(BaseModel):
    """One job the data page started (or a learn), with how far it is."""

    id: int
    kind: str
    status: str = Field(description="queued, running, done or failed.")
    payload: dict[str, Any]
    progress_done: int | None = Field(description="Steps done, as the handler reported.")
    progress_total: int | None = Field(description="Steps in all, when known.")
    created_at: dt.datetime
    finished_at: dt.datetime | None
    result: dict[str, Any] | None
    last_error: str | None = Field(description="The last error's final line.")


class DataProgressOut(BaseModel):
    """The data page's counts, its recent jobs and the render progress."""

    generated_at: dt.datetime
    rooms: int = Field(ge=0)
    rooms_without_trajectories: int = Field(ge=0)
    trajectories: int = Field(ge=0)
    without_video: int = Field(ge=0, description="Trajectories with no video row.")
    render: RenderProgress
    jobs: list[DataJobOut] = Field(description="The newest jobs of the data kinds, newest first.")
    active: bool = Field(
        description="Whether one of those, or a render_video job, is queued or running "
        "(the page polls then)."
    )
