"""The closed vocabularies of a room: object types, postures, activity types.

Sizes are metres; ``width`` runs along the object's local x axis (its front
edge), ``depth`` along local y (front to back), and an object's pose angle is
the direction its front faces.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class ObjectType(StrEnum):
    bed = "bed"
    nightstand = "nightstand"
    wardrobe = "wardrobe"
    dresser = "dresser"
    sofa = "sofa"
    armchair = "armchair"
    chair = "chair"
    tv = "tv"
    tv_stand = "tv_stand"
    table = "table"
    coffee_table = "coffee_table"
    desk = "desk"
    laptop = "laptop"
    lamp = "lamp"
    bookshelf = "bookshelf"
    door = "door"
    window = "window"
    plant = "plant"
    rug = "rug"


@dataclass(frozen=True)
class ObjectKind:
    """Defaults and rules for one object type."""

    width: float
    depth: float
    height: float
    #: An obstacle blocks the robot; doors, windows and rugs do not.
    obstacle: bool = True
    #: People may sit on it.
    seat: bool = False
    #: Rests on top of another object (``on`` names it) instead of the floor.
    on_top: bool = False
    #: Set into a wall (doors, windows): its back edge lies on the wall.
    in_wall: bool = False
    attributes: tuple[str, ...] = ()


OBJECT_KINDS: dict[ObjectType, ObjectKind] = {
    ObjectType.bed: ObjectKind(1.6, 2.0, 0.55, seat=True, attributes=("soft",)),
    ObjectType.nightstand: ObjectKind(0.45, 0.4, 0.55),
    ObjectType.wardrobe: ObjectKind(1.2, 0.6, 2.0),
    ObjectType.dresser: ObjectKind(1.2, 0.5, 0.8),
    ObjectType.sofa: ObjectKind(2.0, 0.9, 0.85, seat=True, attributes=("soft",)),
    ObjectType.armchair: ObjectKind(0.85, 0.85, 0.9, seat=True, attributes=("soft",)),
    ObjectType.chair: ObjectKind(0.5, 0.5, 0.9, seat=True),
    ObjectType.tv: ObjectKind(1.1, 0.12, 0.65, on_top=True, attributes=("electronic", "fragile")),
    ObjectType.tv_stand: ObjectKind(1.4, 0.45, 0.5),
    ObjectType.table: ObjectKind(1.2, 0.8, 0.75),
    ObjectType.coffee_table: ObjectKind(1.1, 0.6, 0.45, attributes=("fragile",)),
    ObjectType.desk: ObjectKind(1.2, 0.6, 0.75),
    ObjectType.laptop: ObjectKind(0.35, 0.25, 0.02, on_top=True, attributes=("electronic",)),
    ObjectType.lamp: ObjectKind(0.35, 0.35, 1.6, attributes=("fragile", "electronic")),
    ObjectType.bookshelf: ObjectKind(0.9, 0.35, 1.8),
    ObjectType.door: ObjectKind(0.9, 0.05, 2.05, obstacle=False, in_wall=True),
    ObjectType.window: ObjectKind(1.2, 0.05, 1.2, obstacle=False, in_wall=True),
    ObjectType.plant: ObjectKind(0.4, 0.4, 1.0, attributes=("fragile",)),
    ObjectType.rug: ObjectKind(2.0, 1.4, 0.01, obstacle=False),
}


class Posture(StrEnum):
    standing = "standing"
    sitting = "sitting"
    walking = "walking"


class ActivityType(StrEnum):
    """The paper's six activities. The first three are at a distance, the rest close."""

    walking = "walking"
    watching = "watching"
    interacting = "interacting"
    sitting = "sitting"
    working = "working"
    reaching = "reaching"

    @property
    def at_a_distance(self) -> bool:
        return self in AT_A_DISTANCE


AT_A_DISTANCE = frozenset({ActivityType.walking, ActivityType.watching, ActivityType.interacting})

#: What each activity may target: object types, or ``"human"``.
ACTIVITY_TARGETS: dict[ActivityType, frozenset[str]] = {
    ActivityType.walking: frozenset({ObjectType.door}),
    ActivityType.watching: frozenset({ObjectType.tv}),
    ActivityType.interacting: frozenset({"human"}),
    ActivityType.sitting: frozenset(
        {ObjectType.chair, ObjectType.sofa, ObjectType.armchair, ObjectType.bed}
    ),
    ActivityType.working: frozenset({ObjectType.desk, ObjectType.laptop, ObjectType.table}),
    ActivityType.reaching: frozenset({ObjectType.lamp, ObjectType.bookshelf}),
}

#: Farthest a close-proximity activity's target may be from its human (centre to centre).
PROXIMITY_MAX_DISTANCE_M = 1.5

#: Radius of a person seen from above, for collisions (standing or walking).
HUMAN_RADIUS_M = 0.25
#: A seated person reaches further: knees and feet in front of the seat.
SEATED_HUMAN_RADIUS_M = 0.35
