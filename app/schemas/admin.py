"""The admin dashboard's JSON: what ``GET /admin/overview.json`` answers (docs/admin-pages.md)."""

from __future__ import annotations

import datetime as dt

from pydantic import BaseModel, ConfigDict, Field


class HourOfLabels(BaseModel):
    """Label submissions received in one hour, by where they came from."""

    hour: dt.datetime = Field(description="Start of the hour (UTC).")
    crowd: int = Field(ge=0)
    simulated: int = Field(ge=0)
    imported: int = Field(ge=0)


class RenderProgress(BaseModel):
    """How far the videos are: rows in ``videos`` against trajectories, and the render jobs."""

    trajectories: int = Field(ge=0)
    rendered: int = Field(ge=0, description="Trajectories with a video row.")
    queued: int = Field(ge=0, description="render_video jobs queued.")
    running: int = Field(ge=0, description="render_video jobs running.")
    failed: int = Field(
        ge=0,
        description="Trajectories without a video whose render_video job failed or was cancelled.",
    )


class OverviewOut(BaseModel):
    """Counts of everything the dashboard shows, and the data of its two charts."""

    model_config = ConfigDict(
        json_schema_extra={
            "example": {
                "generated_at": "2026-12-15T09:00:00Z",
                "rooms": 12,
                "scenes": 0,
                "trajectories": 240,
                "labels": {"crowd": 410, "simulated": 2000, "imported": 0},
                "annotators": {"generic": 30, "simulated": 20},
                "jobs": {"queued": 3, "running": 1, "done": 250, "failed": 2},
                "workers_alive": 1,
                "model_versions": 4,
                "current_model_id": 4,
                "active": True,
                "render": {
                    "trajectories": 240,
                    "rendered": 236,
                    "queued": 3,
                    "running": 1,
                    "failed": 0,
                },
                "labels_per_hour": [
                    {"hour": "2026-12-15T08:00:00Z", "crowd": 12, "simulated": 0, "imported": 0}
                ],
            }
        }
    )

    generated_at: dt.datetime
    rooms: int = Field(ge=0, description="Navigation rooms.")
    scenes: int = Field(ge=0, description="Manipulation scenes.")
    trajectories: int = Field(ge=0)
    labels: dict[str, int] = Field(description="Label submissions per source (crowd, simulated…).")
    annotators: dict[str, int] = Field(description="Annotators per source, none left out.")
    jobs: dict[str, int] = Field(description="Jobs per status, every status present.")
    workers_alive: int = Field(
        ge=0, description="Distinct lease owners of running jobs whose lease has not expired."
    )
    model_versions: int = Field(ge=0)
    current_model_id: int | None
    active: bool = Field(description="Whether any job is queued or running (the page polls then).")
    render: RenderProgress
    labels_per_hour: list[HourOfLabels] = Field(
        description="The last 48 hours, oldest first, the current hour last; empty hours included."
    )
