"""Request and response bodies of ``POST /api/v1/manipulation/cost`` (docs/manipulation.md)."""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from app.schemas.research import ModelVersionId
from planit.manipulation.spec import HeldPath, ManipulationScene

#: Bounds of one request: the cost is O(waypoints x instances), instances = held attributes
#: x (object attributes + 2 per person).
MAX_OBJECTS = 20
MAX_PEOPLE = 6
MAX_WAYPOINTS = 2000
#: Largest coordinate, m (the scene's own bound, :data:`planit.manipulation.spec.Metres`).
MAX_COORDINATE_M = 50.0


#: A small valid scene: a knife over a table with a laptop, a person seated at its end.
EXAMPLE_SCENE: dict[str, Any] = {
    "id": "knife-at-table",
    "surface": {"kind": "table", "center": [1.0, 0.0], "size": [0.8, 1.4], "height": 0.75},
    "objects": [
        {
            "id": "laptop",
            "kind": "laptop",
            "position": [1.1, 0.35, 0.75],
            "size": [0.32, 0.24, 0.22],
            "attributes": ["electronic", "fragile"],
        }
    ],
    "people": [{"id": "p", "posture": "seated", "position": [1.75, 0.2], "yaw": 3.1416}],
    "robot": {"x": 0.2, "y": 0.0, "theta": 0.0},
    "held": {"kind": "knife", "attributes": ["sharp"], "length": 0.25},
    "workspace": [[0.5, -0.7, 0.8], [1.3, 0.5, 1.4]],
}
EXAMPLE_PATH: dict[str, Any] = {
    "positions": [[0.7, -0.3, 1.0], [1.0, -0.05, 1.1], [1.25, 0.2, 1.2]],
    "axes": [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
    "times": [0.0, 1.0, 2.0],
}


class ManipulationCostIn(BaseModel):
    """A scene and a held-object path to score with a version's manipulation model."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={"examples": [{"scene": EXAMPLE_SCENE, "path": EXAMPLE_PATH}]},
    )

    scene: ManipulationScene = Field(
        description="The scene: surface, objects and people with attributes, the robot, "
        "what it holds (planit.manipulation.spec.ManipulationScene)."
    )
    path: HeldPath = Field(
        description="Positions (m), unit axes and times (s, from 0, increasing) of the held object."
    )
    model_version: ModelVersionId | None = Field(
        None, description="A model version id; the current model when left out."
    )

    @field_validator("scene")
    @classmethod
    def _bounded_scene(cls, scene: ManipulationScene) -> ManipulationScene:
        if len(scene.objects) > MAX_OBJECTS:
            raise ValueError(f"at most {MAX_OBJECTS} objects")
        if len(scene.people) > MAX_PEOPLE:
            raise ValueError(f"at most {MAX_PEOPLE} people")
        return scene

    @field_validator("path")
    @classmethod
    def _bounded_path(cls, path: HeldPath) -> HeldPath:
        if len(path.times) > MAX_WAYPOINTS:
            raise ValueError(f"at most {MAX_WAYPOINTS} waypoints")
        if np.abs(np.asarray(path.positions, dtype=float)).max() > MAX_COORDINATE_M:
            raise ValueError(f"positions: coordinates within ±{MAX_COORDINATE_M:g} m")
        return path


class WaypointCost(BaseModel):
    cost: float = Field(
        description="c(t | E) at the waypoint (a density, 1/m³ with the volume term)."
    )
    pair: str | None = Field(
        description="The attribute pair of the instance that contributes most, "
        "e.g. `sharp-human_head`; null where the scene has no instance."
    )
    owner: str | None = Field(description="The object or person of that instance.")


class ManipulationCostOut(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "model_version": 3,
                    "scene_id": "knife-at-table",
                    "waypoints": [
                        {"cost": 0.02, "pair": "sharp-fragile", "owner": "laptop"},
                        {"cost": 0.4, "pair": "sharp-human_body", "owner": "p"},
                        {"cost": 2.7, "pair": "sharp-human_head", "owner": "p"},
                    ],
                    "cost_max": 2.7,
                    "cost_mean": 1.04,
                }
            ]
        }
    )

    model_version: int
    scene_id: str
    waypoints: list[WaypointCost]
    cost_max: Annotated[
        float, Field(description="The path's cost for ranking: max over waypoints.")
    ]
    cost_mean: Annotated[float, Field(description="The mean over waypoints.")]


#: Held axes the heat cloud may be drawn for: a name, the unit vector.
HEAT_CLOUD_AXES: dict[str, tuple[float, float, float]] = {
    "x": (1.0, 0.0, 0.0),
    "-x": (-1.0, 0.0, 0.0),
    "y": (0.0, 1.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
    "z": (0.0, 0.0, 1.0),
    "-z": (0.0, 0.0, -1.0),
}
#: Cell side of a heat cloud, m: the default and the bounds of the ``cell_m`` query.
HEAT_CLOUD_CELL_M = 0.05
HEAT_CLOUD_MIN_CELL_M = 0.02
HEAT_CLOUD_MAX_CELL_M = 0.25
#: Most cells of one heat cloud: c(t) is O(cells x instances), the JSON about 12 bytes a cell.
MAX_HEAT_CLOUD_CELLS = 60_000


class HeatCloudOut(BaseModel):
    """A scene's learned cost on its workspace grid for one fixed held axis."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "model_version": 3,
                    "scene_id": "knife-at-table",
                    "axis": [1.0, 0.0, 0.0],
                    "cell_m": 0.4,
                    "shape": [2, 3, 1],
                    "ticks": [[0.7, 1.1], [-0.5, -0.1, 0.3], [1.0]],
                    "values": [0.0012, 0.0031, 0.0107, 0.0009, 0.0154, 0.0862],
                    "reachable": [True, True, True, False, True, True],
                    "max": 0.0862,
                    "heads": [[1.75, 0.2, 1.2]],
                    "scene": EXAMPLE_SCENE,
                }
            ]
        }
    )

    model_version: int
    scene_id: str
    axis: tuple[float, float, float] = Field(description="The held object's unit axis.")
    cell_m: float = Field(description="Cell side, m.")
    shape: tuple[int, int, int] = Field(description="Cells along x, y, z: (nx, ny, nz).")
    ticks: tuple[list[float], list[float], list[float]] = Field(
        description="The cell centres along x, y and z, m."
    )
    values: list[float] = Field(
        description="c(t | E) of each cell, flat in C order: cell (i, j, k) at (i·ny + j)·nz + k."
    )
    reachable: list[bool] = Field(
        description="Whether the robot's arm reaches each cell (the shoulder annulus), same order."
    )
    max: float = Field(description="The largest value over the reachable cells (0 if none).")
    heads: list[tuple[float, float, float]] = Field(description="Each person's head centre, m.")
    scene: ManipulationScene = Field(description="The scene, to draw it beside the cost.")
