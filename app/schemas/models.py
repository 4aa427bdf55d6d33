"""Response bodies of the model API."""

from __future__ import annotations

import datetime as dt
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

#: A learned model's parameters (``planit.affordance.params.params_to_json``, schema version 1).
EXAMPLE_PARAMETERS: dict[str, Any] = {
    "schema_version": 1,
    "activities": {
        "walking": {
            "human": {"mu": [0.9298, -0.3679], "kappa": 2.47},
            "target": {"mu": [0.9385, 0.3452], "kappa": 3.31},
            "edge": {"alpha": 0.85, "beta": 1.11},
        },
        "watching": {
            "human": {"mu": [0.9513, 0.3081], "kappa": 0.89},
            "target": {"mu": [0.9903, -0.139], "kappa": 3.95},
            "edge": {"alpha": 1.04, "beta": 1.98},
        },
        "interacting": {
            "human": {"mu": [0.9973, 0.074], "kappa": 8.2},
            "target": {"mu": [0.9973, 0.074], "kappa": 8.2},
            "edge": {"alpha": 1.5, "beta": 1.5},
        },
        "sitting": {
            "human": {"mu": [0.9808, 0.195], "kappa": 4.11},
            "distance": {"mean_m": 0.55, "variance_m2": 0.09},
        },
        "working": {
            "human": {"mu": [-0.9955, -0.095], "kappa": 2.35},
            "distance": {"mean_m": 0.6, "variance_m2": 0.09},
        },
        "reaching": {
            "human": {"mu": [-0.6749, -0.7379], "kappa": 2.4},
            "distance": {"mean_m": 0.5, "variance_m2": 0.1225},
        },
    },
    "eta": {
        "walking": 0.5367,
        "watching": 0.1376,
        "interacting": 0.078,
        "sitting": 0.0459,
        "working": 0.1055,
        "reaching": 0.0963,
    },
}


class HeatmapOut(BaseModel):
    """One published picture of a model version."""

    kind: str = Field(description="activity_heatmap, edge_curve, manipulation_cloud or cost_map.")
    key: str = Field(
        description="The activity type, the held attribute of a manipulation cloud, or the "
        "environment id of a cost map."
    )
    url: str


class RoomCostMapsOut(BaseModel):
    """Where a model version's room cost maps are: one per room, so listed a page at a time."""

    count: int = Field(description="How many rooms have a cost map (0 before publishing).")
    url_template: str = Field(
        description="A room's cost map: replace `{environment_id}`; drawn on first request."
    )
    listing: str = Field(description="`GET` this for the cost maps, a page at a time.")


class ModelVersionOut(BaseModel):
    """A learned model version: its parameters, how the fit went, and its pictures."""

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
    heatmaps: list[HeatmapOut] = Field(
        description="The version's own pictures; the rooms' cost maps are in `room_cost_maps`."
    )
    room_cost_maps: RoomCostMapsOut

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "id": 3,
                    "is_current": True,
                    "created_at": "2026-05-04T11:02:13.504000Z",
                    "published_at": "2026-05-04T11:02:58.117000Z",
                    "schema_version": 1,
                    "parameters": EXAMPLE_PARAMETERS,
                    "log_likelihood_trace": [-3.912, -3.105, -2.874, -2.861, -2.8603],
                    "n_iter": 5,
                    "converged": True,
                    "n_labels": 214,
                    "n_waypoints": 6420,
                    "n_annotators": 31,
                    "fit_seconds": 4.87,
                    "heatmaps": [
                        {
                            "kind": "activity_heatmap",
                            "key": "watching",
                            "url": "/media/heatmaps/v3/activity_heatmap-watching.png",
                        },
                        {
                            "kind": "edge_curve",
                            "key": "watching",
                            "url": "/media/heatmaps/v3/edge_curve-watching.png",
                        },
                    ],
                    "room_cost_maps": {
                        "count": 122,
                        "url_template": "/media/heatmaps/v3/cost_map-{environment_id}.png",
                        "listing": "/api/v1/heatmaps?model_version=3&kind=cost_map",
                    },
                }
            ]
        }
    )


#: The example list of model versions, newest first.
EXAMPLE_SUMMARIES: list[Any] = [
    {
        "id": 3,
        "is_current": True,
        "created_at": "2026-05-04T11:02:13.504000Z",
        "n_labels": 214,
        "n_iter": 5,
        "converged": True,
    },
    {
        "id": 2,
        "is_current": False,
        "created_at": "2026-05-03T16:45:02.880000Z",
        "n_labels": 96,
        "n_iter": 200,
        "converged": False,
    },
]


class ModelSummaryOut(BaseModel):
    """One model version in the list."""

    id: int
    is_current: bool
    created_at: dt.datetime
    n_labels: int
    n_iter: int
    converged: bool

    model_config = ConfigDict(json_schema_extra={"examples": EXAMPLE_SUMMARIES[:1]})
