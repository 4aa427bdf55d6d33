"""Request and response bodies of ``POST /api/v1/plan`` (docs/api.md, "Planning")."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from app.schemas.research import (
    DEFAULT_RESOLUTION_M,
    EXAMPLE_SPEC,
    Coordinate,
    EnvironmentRef,
)
from planit.planning.preference import GRID_TIME_LIMIT_S

#: Longest a plan may search, seconds (the library allows 30; one request holds a
#: planner thread this long, so the API keeps it shorter).
MAX_TIME_LIMIT_S = 10.0
#: Largest weight of preference cost against length a request may ask for.
MAX_WEIGHT = 1000.0
#: Planning grids: no finer than the collision field's 2 cm, no coarser than 20 cm.
MIN_PLAN_RESOLUTION_M = 0.02
MAX_PLAN_RESOLUTION_M = 0.2
#: Seeds are 31-bit (OMPL's generator takes a positive int).
MAX_SEED = 2**31 - 2

Point = Annotated[tuple[Coordinate, Coordinate], Field(description="[x, y], metres.")]


class PlanIn(EnvironmentRef):
    """Where to go, how to plan, and what a metre of annoyance is worth."""

    start: Point
    goal: Point
    planner: Literal["grid", "rrtstar", "shortest"] = Field(
        "grid",
        description="grid: the optimum on the cost grid; rrtstar: OMPL RRT* on the learned "
        "cost; shortest: ignores preferences (its cost is still reported under the model).",
    )
    weight: float = Field(
        1.0,
        ge=0,
        le=MAX_WEIGHT,
        allow_inf_nan=False,
        description="J = ∫ (1 + weight · planning cost) ds: how many metres of detour one unit "
        "of planning cost per metre is worth.",
    )
    time_limit_s: float = Field(
        1.0,
        gt=0,
        le=MAX_TIME_LIMIT_S,
        allow_inf_nan=False,
        description="rrtstar's whole budget, retries included (grid and shortest are "
        f"deterministic and stop at a fixed {GRID_TIME_LIMIT_S:g} s).",
    )
    seed: int = Field(0, ge=0, le=MAX_SEED, description="Seeds rrtstar's sampling.")
    resolution: float = Field(
        DEFAULT_RESOLUTION_M,
        ge=MIN_PLAN_RESOLUTION_M,
        le=MAX_PLAN_RESOLUTION_M,
        allow_inf_nan=False,
        description="The cost grid the planners work on, metres per cell.",
    )

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "environment_id": "living-room-s0-002",
                    "start": [0.6, 0.7],
                    "goal": [3.5, 2.2],
                    "planner": "grid",
                    "weight": 1.0,
                },
                {
                    "environment": EXAMPLE_SPEC,
                    "start": [0.6, 0.6],
                    "goal": [3.4, 0.6],
                    "planner": "rrtstar",
                    "time_limit_s": 1.0,
                    "seed": 7,
                },
            ]
        },
    )


class PlanOut(BaseModel):
    """A collision-free base path and what it costs under one evaluator for every planner."""

    environment_id: str
    model_version: int | None = Field(
        description="The model that scored (and, but for shortest, shaped) the path; null "
        "for shortest when no model has been learned yet."
    )
    planner: str
    path: list[Annotated[list[float], Field(min_length=3, max_length=3)]] = Field(
        description="[x, y, theta] every 5 cm, start and goal included; every pose's PR2 "
        "footprint is collision-free."
    )
    length_m: float
    cost: float = Field(description="J = ∫ (1 + weight · planning cost) ds.")
    preference_cost: float = Field(description="∫ planning cost ds.")
    weight: float
    stats: dict[str, float | int | str] = Field(
        description="Planner statistics: times, iterations, the footprint margin used…"
    )

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "environment_id": "living-room-s0-002",
                    "model_version": 1,
                    "planner": "grid",
                    "path": [[0.6, 0.7, 1.2], [0.62, 0.75, 1.2], [3.5, 2.2, 0.3]],
                    "length_m": 4.21,
                    "cost": 4.73,
                    "preference_cost": 0.52,
                    "weight": 1.0,
                    "stats": {"total_s": 0.08, "footprint_margin_m": 0.0},
                }
            ]
        }
    )
