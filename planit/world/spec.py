"""The environment spec: a room, its objects, its people and what they are doing.

This is the document researchers write to bring their own rooms, the JSON the
database stores per environment, and a line of ``environments.jsonl``. Its
JSON Schema is published in ``docs/schema/environment.schema.json``.

Validation rejects what cannot be, with messages that start with the path of
the offending field in the same form pydantic uses (``activities.2.target``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from functools import cached_property
from typing import Annotated, Literal, Self

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from planit.world import geometry
from planit.world.vocabulary import (
    ACTIVITY_TARGETS,
    HUMAN_RADIUS_M,
    OBJECT_KINDS,
    PROXIMITY_MAX_DISTANCE_M,
    SEATED_HUMAN_RADIUS_M,
    ActivityType,
    ObjectType,
    Posture,
)

SCHEMA_VERSION = 1

Identifier = Annotated[
    str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
]
Metres = Annotated[float, Field(allow_inf_nan=False)]
PositiveMetres = Annotated[float, Field(gt=0, le=50, allow_inf_nan=False)]

#: Two floor obstacles may touch but not interpenetrate by more than this.
OVERLAP_TOLERANCE_M = 0.01
#: How far a door or window centre may sit off the room outline.
WALL_TOLERANCE_M = 0.05


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Pose(Strict):
    """A position on the floor and a heading (radians, counter-clockwise from +x)."""

    x: Metres
    y: Metres
    theta: Annotated[float, Field(ge=-2 * math.pi, le=2 * math.pi, allow_inf_nan=False)] = 0.0

    @property
    def xy(self) -> geometry.FloatArray:
        return np.array([self.x, self.y])


class SceneObject(Strict):
    """A piece of furniture, a device, a door… ``pose.theta`` is where its front faces."""

    id: Identifier
    type: ObjectType
    pose: Pose
    width: PositiveMetres
    depth: PositiveMetres
    height: PositiveMetres
    #: Words such as ``fragile`` (planit.world.vocabulary gives each kind's); bounded, as a
    #: room may come from a client: at most 16, each an identifier.
    attributes: list[Identifier] = Field(default_factory=list, max_length=16)
    on: Identifier | None = Field(None, description="The object this one rests on.")

    @property
    def obstacle(self) -> bool:
        return OBJECT_KINDS[self.type].obstacle and not OBJECT_KINDS[self.type].on_top

    def corners(self) -> geometry.FloatArray:
        """(4, 2) footprint corners."""
        corners: geometry.FloatArray = geometry.rect_corners(
            self.pose.xy, geometry.footprint_angle(self.pose.theta), self.width, self.depth
        )[0]
        return corners


class Human(Strict):
    id: Identifier
    pose: Pose
    posture: Posture
    seat: Identifier | None = Field(None, description="The object a sitting human sits on.")

    @property
    def radius(self) -> float:
        return SEATED_HUMAN_RADIUS_M if self.posture is Posture.sitting else HUMAN_RADIUS_M


class Activity(Strict):
    """One human engaged with one target (an object or another human)."""

    id: Identifier
    type: ActivityType
    human: Identifier
    target: Identifier


#: Most vertices of a room's outline: rooms are polygons of a few to a few dozen corners;
#: every floor mask costs cells x vertices (planit.world.geometry.points_in_polygon).
MAX_OUTLINE_VERTICES = 256


class Room(Strict):
    outline: list[tuple[Metres, Metres]] = Field(
        min_length=3,
        max_length=MAX_OUTLINE_VERTICES,
        description="Floor polygon, counter-clockwise, metres.",
    )

    @property
    def polygon(self) -> geometry.FloatArray:
        return np.asarray(self.outline, dtype=float)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max)."""
        p = self.polygon
        return (
            float(p[:, 0].min()),
            float(p[:, 1].min()),
            float(p[:, 0].max()),
            float(p[:, 1].max()),
        )


class EnvironmentSpec(Strict):
    """A whole room. Ids are unique across objects and humans."""

    schema_version: Literal[1] = 1
    id: Identifier
    category: Literal["bedroom", "living_room"]
    name: str = Field("", max_length=200)
    room: Room
    objects: list[SceneObject] = Field(default_factory=list, max_length=200)
    humans: list[Human] = Field(default_factory=list, max_length=50)
    activities: list[Activity] = Field(default_factory=list, max_length=100)

    @cached_property
    def objects_by_id(self) -> dict[str, SceneObject]:
        return {o.id: o for o in self.objects}

    @cached_property
    def humans_by_id(self) -> dict[str, Human]:
        return {h.id: h for h in self.humans}

    def target_position(self, activity: Activity) -> geometry.FloatArray:
        """Where an activity's target is: the object's or the other human's centre."""
        if activity.target in self.humans_by_id:
            return self.humans_by_id[activity.target].pose.xy
        return self.objects_by_id[activity.target].pose.xy

    @model_validator(mode="after")
    def _check_consistency(self) -> Self:
        problems = list(_problems(self))
        if problems:
            raise ValueError("; ".join(problems))
        return self


def _problems(spec: EnvironmentSpec) -> Iterable[str]:
    """Every reason ``spec`` cannot be, each starting with the field's path."""
    yield from _room_problems(spec.room)
    yield from _id_problems(spec)
    yield from _object_problems(spec)
    yield from _human_problems(spec)
    yield from _activity_problems(spec)


def _room_problems(room: Room) -> Iterable[str]:
    polygon = room.polygon
    area = geometry.polygon_area(polygon)
    if abs(area) < 1.0:
        yield f"room.outline: encloses {abs(area):.2f} m², a room needs at least 1 m²"
    elif area < 0:
        yield "room.outline: vertices run clockwise; list them counter-clockwise"
    elif not geometry.polygon_is_simple(polygon):
        yield "room.outline: edges cross each other; the outline must be a simple polygon"


def _id_problems(spec: EnvironmentSpec) -> Iterable[str]:
    seen: dict[str, str] = {}
    named: list[tuple[str, Sequence[SceneObject | Human]]] = [
        ("objects", spec.objects),
        ("humans", spec.humans),
    ]
    for field, items in named:
        for i, item in enumerate(items):
            here = f"{field}.{i}.id"
            if item.id in seen:
                yield f"{here}: {item.id!r} is already used by {seen[item.id]}"
            else:
                seen[item.id] = here
    activity_ids: set[str] = set()
    for i, activity in enumerate(spec.activities):
        if activity.id in activity_ids:
            yield f"activities.{i}.id: {activity.id!r} is used twice"
        activity_ids.add(activity.id)


def _object_problems(spec: EnvironmentSpec) -> Iterable[str]:
    polygon = spec.room.polygon
    edges_a, edges_b = geometry.polygon_edges(polygon)
    floor: list[tuple[int, SceneObject]] = []
    for i, obj in enumerate(spec.objects):
        kind = OBJECT_KINDS[obj.type]
        if kind.in_wall:
            off = geometry.points_to_segments_distance(obj.pose.xy[None], edges_a, edges_b).min()
            if off > WALL_TOLERANCE_M:
                yield f"objects.{i}.pose: a {obj.type} belongs in a wall, but is {off:.2f} m off it"
            continue
        corners = obj.corners()
        inside = geometry.points_in_polygon(corners, polygon)
        on_outline = geometry.points_to_segments_distance(corners, edges_a, edges_b).min(1) < (
            OVERLAP_TOLERANCE_M
        )
        if not (inside | on_outline).all():
            yield f"objects.{i}.pose: {obj.id!r} ({obj.type}) reaches outside the room"
        if kind.on_top:
            support = spec.objects_by_id.get(obj.on) if obj.on else None
            if obj.on is None:
                yield f"objects.{i}.on: a {obj.type} rests on something; name it"
            elif support is None:
                yield f"objects.{i}.on: unknown object {obj.on!r}"
            elif _distance_to(support, obj.pose.xy) > OVERLAP_TOLERANCE_M:
                yield f"objects.{i}.on: {obj.id!r} is not above {support.id!r}"
        elif obj.on is not None:
            yield f"objects.{i}.on: a {obj.type} stands on the floor"
        if obj.obstacle:
            floor.append((i, obj))
    if len(floor) > 1:
        corners = np.stack([o.corners() for _, o in floor])
        overlap = geometry.rects_overlap(corners, corners, margin=-OVERLAP_TOLERANCE_M)
        for a in range(len(floor)):
            for b in range(a + 1, len(floor)):
                if overlap[a, b]:
                    (i, first), (j, second) = floor[a], floor[b]
                    yield (
                        f"objects.{j}.pose: {second.id!r} ({second.type}) overlaps "
                        f"objects.{i} {first.id!r} ({first.type})"
                    )


def _human_problems(spec: EnvironmentSpec) -> Iterable[str]:
    polygon = spec.room.polygon
    for j, human in enumerate(spec.humans):
        here = f"humans.{j}"
        if not geometry.points_in_polygon(human.pose.xy[None], polygon)[0]:
            yield f"{here}.pose: {human.id!r} stands outside the room"
        seat = spec.objects_by_id.get(human.seat) if human.seat else None
        if human.posture is Posture.sitting:
            if human.seat is None:
                yield f"{here}.seat: a sitting human needs the id of what they sit on"
            elif seat is None:
                yield f"{here}.seat: unknown object {human.seat!r}"
            elif not OBJECT_KINDS[seat.type].seat:
                yield f"{here}.seat: nobody sits on a {seat.type} ({seat.id!r})"
            elif _distance_to(seat, human.pose.xy) > HUMAN_RADIUS_M:
                yield f"{here}.seat: {human.id!r} is not on {seat.id!r}"
        elif human.seat is not None:
            yield f"{here}.seat: only a sitting human has a seat"
        for i, obj in enumerate(spec.objects):
            if not obj.obstacle or obj.id == human.seat:
                continue
            if _distance_to(obj, human.pose.xy) < HUMAN_RADIUS_M * 0.5:
                yield f"{here}.pose: {human.id!r} is inside objects.{i} {obj.id!r} ({obj.type})"
    for j, human in enumerate(spec.humans):
        for k in range(j):
            other = spec.humans[k]
            gap = float(np.linalg.norm(human.pose.xy - other.pose.xy))
            if gap < 2 * HUMAN_RADIUS_M:
                yield (
                    f"humans.{j}.pose: {human.id!r} stands in humans.{k} {other.id!r} ({gap:.2f} m)"
                )


def _activity_problems(spec: EnvironmentSpec) -> Iterable[str]:
    for k, activity in enumerate(spec.activities):
        here = f"activities.{k}"
        human = spec.humans_by_id.get(activity.human)
        if human is None:
            yield f"{here}.human: unknown human {activity.human!r}"
            continue
        allowed = ACTIVITY_TARGETS[activity.type]
        if activity.target in spec.humans_by_id:
            if activity.target == activity.human:
                yield f"{here}.target: {activity.human!r} cannot {activity.type} with themselves"
                continue
            target_kind = "human"
        elif activity.target in spec.objects_by_id:
            target_kind = spec.objects_by_id[activity.target].type.value
        else:
            yield f"{here}.target: unknown object or human {activity.target!r}"
            continue
        if target_kind not in allowed:
            wanted = " or ".join(sorted(allowed))
            yield f"{here}.target: {activity.type} needs a {wanted}, not a {target_kind}"
            continue
        if not activity.type.at_a_distance:
            target = spec.objects_by_id[activity.target]
            gap = _distance_to(target, human.pose.xy)
            if gap > PROXIMITY_MAX_DISTANCE_M:
                yield (
                    f"{here}.target: {activity.target!r} is {gap:.1f} m from {activity.human!r}; "
                    f"{activity.type} happens within {PROXIMITY_MAX_DISTANCE_M} m"
                )


def _distance_to(obj: SceneObject, point: geometry.FloatArray) -> float:
    return float(object_distances(obj, point[None])[0])


def object_distances(obj: SceneObject, points: geometry.FloatArray) -> geometry.FloatArray:
    """Distance from each of ``points`` (N, 2) to ``obj``'s footprint, (N,); 0 inside."""
    return geometry.points_to_rect_distance(
        points, obj.pose.xy, geometry.footprint_angle(obj.pose.theta), obj.width, obj.depth
    )


def json_schema() -> dict[str, object]:
    """The published JSON Schema of :class:`EnvironmentSpec`."""
    schema = EnvironmentSpec.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["$id"] = "https://planit.example/schema/environment.schema.json"
    return schema


if __name__ == "__main__":
    import json

    print(json.dumps(json_schema(), indent=2))
