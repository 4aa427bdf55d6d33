"""Request and response bodies of ``POST /api/v1/manipulation/cost`` (docs/manipulation.md)."""

from __future__ import annotations

from typing import Annotated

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


class ManipulationCostIn(BaseModel):
    """A scene and a held-object path to score with a version's manipulation model."""

    model_config = ConfigDict(extra="forbid")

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
    model_version: int
    scene_id: str
    waypoints: list[WaypointCost]
    cost_max: Annotated[
        float, Field(description="The path's cost for ranking: max over waypoints.")
    ]
    cost_mean: Annotated[float, Field(description="The mean over waypoints.")]
