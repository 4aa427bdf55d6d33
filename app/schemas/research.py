"""Request and response bodies of the researchers' read API (docs/api.md).

Every bound here is part of the public contract: a request outside it is a
422 naming the field, never a 500.
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import Annotated, Any, Literal, Self

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, field_validator, model_validator

from app.api.params import RowId
from app.schemas.errors import ErrorOut
from app.schemas.models import HeatmapOut
from planit.evaluation.learned import Aggregation
from planit.planning.costmap import MAX_RESOLUTION_M, MIN_RESOLUTION_M
from planit.world.spec import MAX_OUTLINE_VERTICES, EnvironmentSpec, Identifier

#: Most waypoints one ``POST /api/v1/cost`` scores.
MAX_WAYPOINTS = 10_000
#: Largest |coordinate| of a waypoint, metres: far beyond any room, and keeps the features finite.
MAX_COORDINATE_M = 10_000.0
#: Largest |theta| or |t| of a waypoint (both ignored by the cost, but bounded like all input).
MAX_EXTRA = 1e9
DEFAULT_RESOLUTION_M = 0.05

Coordinate = Annotated[float, Field(ge=-MAX_COORDINATE_M, le=MAX_COORDINATE_M, allow_inf_nan=False)]
#: A model version's id in a request: the shared bounded row id (app.api.params).
ModelVersionId = RowId
Resolution = Annotated[
    float,
    Field(
        ge=MIN_RESOLUTION_M,
        le=MAX_RESOLUTION_M,
        allow_inf_nan=False,
        description=(
            f"Metres per cell, {MIN_RESOLUTION_M} to {MAX_RESOLUTION_M}, rounded to whole "
            "millimetres; at most 250 000 cells without an API key, 1 000 000 with one."
        ),
    ),
]


class CostMapFormat(StrEnum):
    json = "json"
    png = "png"
    npy = "npy"
    ros = "ros"


#: A small valid room: one person on a sofa watching a TV (used in the OpenAPI examples).
EXAMPLE_SPEC: dict[str, Any] = {
    "id": "example-room",
    "category": "living_room",
    "name": "Example living room",
    "room": {"outline": [[0, 0], [4, 0], [4, 4], [0, 4]]},
    "objects": [
        {
            "id": "sofa-1",
            "type": "sofa",
            "pose": {"x": 2.0, "y": 3.5, "theta": -math.pi / 2},
            "width": 2.0,
            "depth": 0.9,
            "height": 0.85,
        },
        {
            "id": "stand-1",
            "type": "tv_stand",
            "pose": {"x": 2.0, "y": 0.25, "theta": math.pi / 2},
            "width": 1.4,
            "depth": 0.45,
            "height": 0.5,
        },
        {
            "id": "tv-1",
            "type": "tv",
            "pose": {"x": 2.0, "y": 0.25, "theta": math.pi / 2},
            "width": 1.1,
            "depth": 0.12,
            "height": 0.65,
            "on": "stand-1",
        },
    ],
    "humans": [
        {
            "id": "watcher",
            "pose": {"x": 2.0, "y": 3.4, "theta": -math.pi / 2},
            "posture": "sitting",
            "seat": "sofa-1",
        }
    ],
    "activities": [{"id": "watching-1", "type": "watching", "human": "watcher", "target": "tv-1"}],
}


def _first_unbounded_number(value: Any, path: str) -> str | None:
    """The path of the first number in a JSON document beyond ±MAX_COORDINATE_M, if any."""
    if isinstance(value, bool):
        return None
    if isinstance(value, int | float):
        return None if abs(value) <= MAX_COORDINATE_M else (path or "environment")
    items: list[tuple[str, Any]] = []
    if isinstance(value, dict):
        items = [(f"{path}.{k}" if path else str(k), v) for k, v in value.items()]
    elif isinstance(value, list):
        items = [(f"{path}.{i}", v) for i, v in enumerate(value)]
    for child_path, child in items:
        found = _first_unbounded_number(child, child_path)
        if found is not None:
            return found
    return None


class Closed(BaseModel):
    """A request body: unknown fields are an error, not silently dropped."""

    model_config = ConfigDict(extra="forbid")


class EnvironmentRef(Closed):
    """Which room, and which model: a stored room by id, or a room given inline (exactly one)."""

    environment_id: Identifier | None = Field(None, description="A stored environment's id.")
    environment: EnvironmentSpec | None = Field(
        None, description="A room of your own (docs/schema/environment.schema.json)."
    )
    model_version: ModelVersionId | None = Field(
        None, description="A model version's id; the current model when left out."
    )

    @field_validator("environment", mode="before")
    @classmethod
    def _bounded_room(cls, value: Any) -> Any:
        # EnvironmentSpec bounds sizes but not positions; a room at 1e308 m would overflow its
        # geometry checks. Refuse such numbers before the spec is validated.
        if isinstance(value, dict):
            outline = (
                value.get("room", {}).get("outline")
                if isinstance(value.get("room"), dict)
                else None
            )
            if isinstance(outline, list) and len(outline) > MAX_OUTLINE_VERTICES:
                raise ValueError(
                    f"room.outline: at most {MAX_OUTLINE_VERTICES} vertices, got {len(outline)}"
                )
            where = _first_unbounded_number(value, "")
            if where is not None:
                raise ValueError(
                    f"{where}: every number of an inline room must be within "
                    f"±{MAX_COORDINATE_M:g} (metres)"
                )
        return value

    @model_validator(mode="after")
    def _exactly_one_environment(self) -> Self:
        if (self.environment_id is None) == (self.environment is None):
            raise ValueError("give exactly one of environment_id and environment")
        return self


def _planar_in_range(waypoint: list[float]) -> list[float]:
    # Per waypoint, so a 422 names it: errors[0].field is "waypoints[3]".
    if abs(waypoint[0]) > MAX_COORDINATE_M or abs(waypoint[1]) > MAX_COORDINATE_M:
        raise ValueError(f"x and y must be within ±{MAX_COORDINATE_M:g} m")
    return waypoint


class CostIn(EnvironmentRef):
    waypoints: list[
        Annotated[
            list[Annotated[float, Field(ge=-MAX_EXTRA, le=MAX_EXTRA, allow_inf_nan=False)]],
            Field(min_length=2, max_length=4),
            AfterValidator(_planar_in_range),
        ]
    ] = Field(
        min_length=1,
        max_length=MAX_WAYPOINTS,
        description=(
            "[x, y], [x, y, theta] or [x, y, theta, t] per waypoint, metres (and radians, "
            "seconds); only x and y enter the cost."
        ),
    )
    aggregation: Aggregation = Field(
        "product", description="The trajectory cost reported as `trajectory_cost`."
    )

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "environment_id": "living-room-s0-001",
                    "waypoints": [[0.5, 1.0], [1.0, 1.5, 0.8], [1.5, 2.0, 0.8, 2.0]],
                    "aggregation": "product",
                },
                {"environment": EXAMPLE_SPEC, "waypoints": [[1.0, 2.0], [3.0, 2.0]]},
            ]
        },
    )


class InstanceOut(BaseModel):
    """One activity instance the model scores in the room (the columns of `responsibilities`)."""

    index: int = Field(description="Column in `responsibilities`; value in `responsible`.")
    activity: str = Field(description='The activity\'s id, or "presence of <human id>".')
    type: str = Field(description="Activity type (walking, watching, …, or presence).")
    human: str = Field(description="The person's id.")
    target: str | None = Field(description="The target object's or person's id; null: presence.")


class TrajectoryCostsOut(BaseModel):
    """The trajectory's cost under every aggregation (planit.evaluation.learned)."""

    product: float
    mean: float
    max: float
    logsum: float


class CostOut(BaseModel):
    environment_id: str
    model_version: int
    instances: list[InstanceOut]
    cost: list[float] = Field(description="c(t | E) per waypoint, the fitted mixture's units.")
    planning_cost: list[float] = Field(
        description="log(1 + c_act / c_bg) per waypoint: dimensionless, 0 far from everyone."
    )
    responsibilities: list[list[float]] = Field(
        description="Per waypoint, each instance's share of c(t | E); sums to 1 (0 where c = 0)."
    )
    aggregation: Aggregation
    trajectory_cost: float = Field(description="The cost under the requested aggregation.")
    trajectory_costs: TrajectoryCostsOut

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "environment_id": "living-room-s0-001",
                    "model_version": 3,
                    "instances": [
                        {
                            "index": 0,
                            "activity": "watching-1",
                            "type": "watching",
                            "human": "watcher",
                            "target": "tv-1",
                        }
                    ],
                    "cost": [0.012, 0.41],
                    "planning_cost": [0.05, 1.3],
                    "responsibilities": [[1.0], [1.0]],
                    "aggregation": "product",
                    "trajectory_cost": 1.35,
                    "trajectory_costs": {
                        "product": 1.35,
                        "mean": 0.211,
                        "max": 0.41,
                        "logsum": -5.3,
                    },
                }
            ]
        }
    )


class CostMapIn(EnvironmentRef):
    resolution: Resolution = DEFAULT_RESOLUTION_M
    format: CostMapFormat = Field(CostMapFormat.json, description="json, png, npy or ros.")

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [{"environment": EXAMPLE_SPEC, "resolution": 0.05, "format": "json"}]
        },
    )


class CostMapOut(BaseModel):
    """The cost map as JSON. Row 0 of `cost` and `responsible` is the *lowest* y (ROS)."""

    environment_id: str
    model_version: int
    origin: list[float] = Field(description="[x, y] of cell [0][0]'s lower-left corner, metres.")
    resolution: float = Field(description="Metres per cell.")
    width: int = Field(description="Cells along x (columns).")
    height: int = Field(description="Cells along y (rows).")
    cost: list[list[float]] = Field(
        description="c(t | E) at cell centres, rows of `width`; 0 outside the room. "
        "Rounded to 1e-6."
    )
    max_cost: float
    instances: list[InstanceOut]
    responsible: list[list[int]] = Field(
        description="Index of the instance with the largest share per cell; -1 where the cost "
        "is below 1/1000 of `max_cost` or the cell is outside the room."
    )

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "environment_id": "living-room-s0-001",
                    "model_version": 3,
                    "origin": [0.0, 0.0],
                    "resolution": 2.0,
                    "width": 2,
                    "height": 2,
                    "cost": [[0.0, 0.12], [0.4, 0.0]],
                    "max_cost": 0.4,
                    "instances": [
                        {
                            "index": 0,
                            "activity": "watching-1",
                            "type": "watching",
                            "human": "watcher",
                            "target": "tv-1",
                        }
                    ],
                    "responsible": [[-1, 0], [0, -1]],
                }
            ]
        }
    )


class EnvironmentSummaryOut(BaseModel):
    id: str
    category: Literal["bedroom", "living_room"]
    name: str
    description: str


class EnvironmentPageOut(BaseModel):
    items: list[EnvironmentSummaryOut]
    next: str | None = Field(
        description="Pass as `cursor` to get the next page; null on the last page."
    )

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "items": [
                        {
                            "id": "living-room-s0-001",
                            "category": "living_room",
                            "name": "Living room 2",
                            "description": "A living room with a sofa facing a TV.",
                        }
                    ],
                    "next": "eyJhZnRlciI6ICJsaXZpbmctcm9vbS1zMC0wMDEifQ",
                }
            ]
        }
    )


class EnvironmentOut(EnvironmentSummaryOut):
    n_trajectories: int = Field(description="Trajectories stored for this room.")
    spec: EnvironmentSpec

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "id": "example-room",
                    "category": "living_room",
                    "name": "Example living room",
                    "description": "",
                    "n_trajectories": 20,
                    "spec": EXAMPLE_SPEC,
                }
            ]
        }
    )


#: The kinds of a model version's pictures (``GET /api/v1/heatmaps?kind=``).
PictureKind = Literal["activity_heatmap", "cost_map", "edge_curve", "manipulation_cloud"]


class HeatmapsOut(BaseModel):
    """A page of a model version's pictures, by kind and key."""

    model_version: int
    items: list[HeatmapOut]
    next: str | None = Field(
        default=None, description="Pass as `cursor` for the next page; `null` on the last."
    )

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "model_version": 3,
                    "items": [
                        {
                            "kind": "activity_heatmap",
                            "key": "watching",
                            "url": "/media/heatmaps/v3/activity_heatmap-watching.png",
                        }
                    ],
                    "next": None,
                }
            ]
        }
    )


class KnowledgeGraphOut(BaseModel):
    """A JSON-LD document: the vocabulary in `@context`, the nodes in `@graph` (docs/api.md)."""

    context: dict[str, Any] = Field(alias="@context")
    graph: list[dict[str, Any]] = Field(alias="@graph")

    model_config = ConfigDict(
        populate_by_name=True,
        json_schema_extra={
            "examples": [
                {
                    "@context": {
                        "@vocab": "http://127.0.0.1:8000/vocab#",
                        "@base": "http://127.0.0.1:8000/kg/",
                        "targets": {"@type": "@id"},
                    },
                    "@graph": [
                        {
                            "@id": "activity/watching",
                            "@type": "ActivityType",
                            "targets": ["object/tv"],
                        },
                        {"@id": "object/tv", "@type": "ObjectType"},
                    ],
                }
            ]
        },
    )


#: The error responses every research route documents.
ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    404: {"model": ErrorOut, "description": "Unknown environment or model version."},
    422: {
        "model": ErrorOut,
        "description": "A request outside the bounds (the detail says which).",
    },
}
