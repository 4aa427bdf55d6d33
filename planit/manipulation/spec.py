"""The manipulation scene spec: a work surface, objects and people with attributes, a held object.

Metres, z up, the frame of the room (as :mod:`planit.world.spec`). The robot
stands at ``robot`` and holds ``held`` in its right gripper; a trajectory is a
sequence of poses of the held object (:class:`HeldPath`). Every object and
every person part the held object can come near is a *target* with one
attribute (:func:`targets`): an object yields one target per attribute it
carries, a person yields their head and their body.

Decisions not in the model note (also in docs/manipulation.md):

- A target is a point: an object's centre of its top face, a head's centre,
  a body's point at chest height on the torso axis. ``height`` is the height
  of its top above the floor, the ``h_obj`` of the note's normalised height.
- The held object has an axis (a knife's tip, a glass's open top turned
  sideways is its spilling direction): a unit 3-vector in the room frame per
  pose. The orientation term of a pair is about the angle between that axis
  and the direction from the held object to the target.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

FloatArray = np.ndarray

Metres = Annotated[float, Field(allow_inf_nan=False, ge=-50, le=50)]
PositiveMetres = Annotated[float, Field(gt=0, le=10, allow_inf_nan=False)]
Identifier = Annotated[
    str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
]
Point3 = tuple[Metres, Metres, Metres]


class Attribute(StrEnum):
    """What an object or a person part is, as far as carrying something near it goes."""

    sharp = "sharp"
    liquid = "liquid"
    hot = "hot"
    fragile = "fragile"
    electronic = "electronic"
    soft = "soft"
    human_head = "human_head"
    human_body = "human_body"


#: The attributes of people's parts: their pairs have the height (Beta) term.
HUMAN_ATTRIBUTES = frozenset({Attribute.human_head, Attribute.human_body})


class Posture(StrEnum):
    seated = "seated"
    standing = "standing"


#: Head centre and chest point heights (m) by posture; the body point is on the torso axis.
HEAD_HEIGHT_M = {Posture.seated: 1.20, Posture.standing: 1.62}
CHEST_HEIGHT_M = {Posture.seated: 0.85, Posture.standing: 1.25}


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Surface(Strict):
    """The table or counter the scene happens at: an axis-aligned box top."""

    kind: Literal["table", "counter"] = "table"
    center: tuple[Metres, Metres]
    size: tuple[PositiveMetres, PositiveMetres]
    height: PositiveMetres = 0.75


class SceneObject(Strict):
    """An object standing on the surface (or the floor): a box with attributes."""

    id: Identifier
    kind: Identifier  # laptop, glass, vase, book, pan, plant, ...
    position: Point3  # centre of its base
    size: tuple[PositiveMetres, PositiveMetres, PositiveMetres]
    attributes: frozenset[Attribute] = Field(min_length=1)

    @model_validator(mode="after")
    def _no_human_attributes(self) -> SceneObject:
        if self.attributes & HUMAN_ATTRIBUTES:
            raise ValueError("attributes: an object cannot carry a human part's attribute")
        return self


class Person(Strict):
    """A person near the surface, facing ``yaw`` (radians, counter-clockwise from +x)."""

    id: Identifier
    posture: Posture
    position: tuple[Metres, Metres]
    yaw: Annotated[float, Field(ge=-7, le=7, allow_inf_nan=False)] = 0.0

    @property
    def head(self) -> FloatArray:
        """Head centre, shape (3,)."""
        return np.array([*self.position, HEAD_HEIGHT_M[self.posture]])

    @property
    def body(self) -> FloatArray:
        """Chest point on the torso axis, shape (3,)."""
        return np.array([*self.position, CHEST_HEIGHT_M[self.posture]])


class HeldObject(Strict):
    """What the robot carries: a knife is sharp, a glass of water is liquid."""

    kind: Identifier
    attributes: frozenset[Attribute] = Field(min_length=1)
    length: PositiveMetres = 0.2

    @model_validator(mode="after")
    def _no_human_attributes(self) -> HeldObject:
        if self.attributes & HUMAN_ATTRIBUTES:
            raise ValueError("attributes: the held object cannot be a human part")
        return self


class RobotPose(Strict):
    x: Metres
    y: Metres
    theta: Annotated[float, Field(ge=-7, le=7, allow_inf_nan=False)] = 0.0


class ManipulationScene(Strict):
    """One manipulation scene: where the robot works, with what, near whom."""

    id: Identifier
    surface: Surface
    objects: tuple[SceneObject, ...] = ()
    people: tuple[Person, ...] = Field(min_length=1)
    robot: RobotPose
    held: HeldObject
    #: The box the held object may move in: (x, y, z) lower and upper corners.
    workspace: tuple[Point3, Point3]

    @model_validator(mode="after")
    def _check(self) -> ManipulationScene:
        ids = [o.id for o in self.objects] + [p.id for p in self.people]
        if len(set(ids)) != len(ids):
            raise ValueError("objects, people: ids must be unique across both")
        lo, hi = self.workspace
        if not all(a < b for a, b in zip(lo, hi, strict=True)):
            raise ValueError("workspace: each lower corner coordinate must be below the upper")
        return self


class Target(BaseModel):
    """One attribute of one object or person part, as a point with a height."""

    model_config = ConfigDict(frozen=True, arbitrary_types_allowed=True)

    owner: str
    attribute: Attribute
    position: tuple[float, float, float]
    #: Height of the target's top above the floor (h_obj of the normalised height).
    height: float

    @property
    def is_human(self) -> bool:
        return self.attribute in HUMAN_ATTRIBUTES


def targets(scene: ManipulationScene) -> list[Target]:
    """Every target of ``scene``: per object one per attribute, per person head and body."""
    out: list[Target] = []
    for obj in scene.objects:
        x, y, z = obj.position
        top = z + obj.size[2]
        for attribute in sorted(obj.attributes):
            out.append(Target(owner=obj.id, attribute=attribute, position=(x, y, top), height=top))
    for person in scene.people:
        head, body = person.head, person.body
        top = float(head[2]) + 0.12
        out.append(
            Target(
                owner=person.id,
                attribute=Attribute.human_head,
                position=(float(head[0]), float(head[1]), float(head[2])),
                height=top,
            )
        )
        out.append(
            Target(
                owner=person.id,
                attribute=Attribute.human_body,
                position=(float(body[0]), float(body[1]), float(body[2])),
                height=top,
            )
        )
    return out


class HeldPath(BaseModel):
    """A trajectory of the held object: positions and axis directions over time.

    ``positions`` (T, 3) metres; ``axes`` (T, 3) unit vectors; ``times`` (T,)
    seconds, increasing from 0. Stored as lists so it is JSON.
    """

    model_config = ConfigDict(frozen=True)

    positions: list[tuple[float, float, float]] = Field(min_length=2, max_length=5000)
    axes: list[tuple[float, float, float]] = Field(min_length=2, max_length=5000)
    times: list[float] = Field(min_length=2, max_length=5000)

    @model_validator(mode="after")
    def _check(self) -> HeldPath:
        n = len(self.positions)
        if len(self.axes) != n or len(self.times) != n:
            raise ValueError("positions, axes, times: must have the same length")
        t = np.asarray(self.times)
        if not np.all(np.isfinite(t)) or t[0] != 0.0 or np.any(np.diff(t) <= 0):
            raise ValueError("times: must start at 0 and increase")
        a = np.asarray(self.axes, dtype=float)
        if not np.all(np.isfinite(a)) or np.any(np.abs(np.linalg.norm(a, axis=1) - 1) > 1e-6):
            raise ValueError("axes: every axis must be a unit vector")
        if not np.all(np.isfinite(np.asarray(self.positions, dtype=float))):
            raise ValueError("positions: must be finite")
        return self

    def arrays(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(positions (T, 3), axes (T, 3), times (T,))`` as float arrays."""
        return (
            np.asarray(self.positions, dtype=float),
            np.asarray(self.axes, dtype=float),
            np.asarray(self.times, dtype=float),
        )
