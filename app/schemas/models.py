"""Response bodies of the model API."""

from __future__ import annotations

import datetime as dt
from typing import Any

from pydantic import BaseModel, Field


class HeatmapOut(BaseModel):
    kind: str = Field(description="activity_heatmap, edge_curve or cost_map.")
    key: str = Field(description="The activity type, or the environment id of a cost map.")
    url: str


class ModelVersionOut(BaseModel):
    id: int
    is_current: bool
    created_at: dt.datetime
    published_at: dt.datetime | None
    schema_version: int
    parameters: dict[str, Any] = Field(description="Per activity: von Mises, Beta, Gaussian; η.")
    log_likelihood_trace: list[float] = Field(description="Mean per waypoint, per iteration.")
    n_iter: int
    converged: bool
    n_labels: int
    n_waypoints: int
    n_annotators: int
    fit_seconds: float
    heatmaps: list[HeatmapOut]


class ModelSummaryOut(BaseModel):
    id: int
    is_current: bool
    created_at: dt.datetime
    n_labels: int
    n_iter: int
    converged: bool
