"""A generator of plausible, varied bedrooms and living rooms with people busy in them.

Rooms are rectangles with the origin at the south-west corner. Furniture is
placed with its back against a wall (but for an opt-in free-standing seat,
``free_standing_seat``), kept clear of doors and of each other;
people are posed as their activity demands (a watcher faces the TV from a seat
or standing, a worker sits at the desk facing the laptop, two people talking
face each other 1-2 m apart, a walker heads for a door, a reacher stands at a
lamp or shelf, a sitter sits on a chair, sofa or bed).

Everything is drawn from the ``numpy.random.Generator`` passed in, so a seed
gives the same rooms on every machine.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pydantic import ValidationError

from planit.world import geometry
from planit.world.spec import (
    Activity,
    EnvironmentSpec,
    Human,
    Pose,
    Room,
    SceneObject,
    object_distances,
)
from planit.world.vocabulary import (
    HUMAN_RADIUS_M,
    OBJECT_KINDS,
    ActivityType,
    ObjectType,
    Posture,
)

Category = str  # "bedroom" | "living_room"

#: Number of activities per room: values and probabilities. Rooms where the drawn number
#: does not fit are drawn again, which pulls the mean down a little; these give about
#: 3 (bedrooms) and 2 (living rooms) over a dataset, as in the paper.
ACTIVITY_COUNTS: dict[Category, tuple[tuple[int, ...], tuple[float, ...]]] = {
    "bedroom": ((1, 2, 3, 4), (0.05, 0.25, 0.35, 0.35)),
    "living_room": ((1, 2, 3, 4), (0.25, 0.45, 0.22, 0.08)),
}
#: Room sizes (width range, depth range), metres; small enough that paths stay under 15 s.
ROOM_SIZES: dict[Category, tuple[tuple[float, float], tuple[float, float]]] = {
    "bedroom": ((4.4, 5.6), (4.2, 5.4)),
    "living_room": ((5.2, 6.6), (4.6, 5.8)),
}
#: Free floor kept in front of a door (depth into the room), metres.
DOOR_CLEARANCE_M = 1.1
#: Gap left between furniture and the wall behind it, and between pieces.
WALL_GAP_M = 0.02
FURNITURE_GAP_M = 0.05
#: Tries before a placement or a whole room is given up.
PLACEMENT_TRIES = 60
ROOM_TRIES = 30
#: A free-standing seat (opt-in, ``free_standing_seat``): its distance from the TV, how far
#: off the TV's axis it may stand, and the free floor kept behind and beside it, metres.
#: 1.0 m passes the PR2's 0.77 m footprint (base plus margins) with room to spare.
FREE_SEAT_DISTANCE_M = (2.0, 3.0)
FREE_SEAT_OFF_AXIS = math.radians(45)
FREE_SEAT_PASSAGE_M = 1.0
#: The seat is an armchair this often, otherwise a sofa.
FREE_SEAT_ARMCHAIR_P = 0.6


class GenerationError(RuntimeError):
    pass


@dataclass(frozen=True)
class Wall:
    """A straight wall: ``start`` to ``end``, with the room on its left."""

    start: np.ndarray
    end: np.ndarray

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end - self.start))

    @property
    def along(self) -> np.ndarray:
        direction: np.ndarray = (self.end - self.start) / self.length
        return direction

    @property
    def inward(self) -> np.ndarray:
        a = self.along
        return np.array([-a[1], a[0]])

    @property
    def facing(self) -> float:
        """Heading of something with its back to this wall."""
        n = self.inward
        return math.atan2(n[1], n[0])

    def point(self, u: float) -> np.ndarray:
        point: np.ndarray = self.start + self.along * u
        return point


@dataclass
class _Room:
    """A room being furnished and peopled."""

    category: Category
    rng: np.random.Generator
    width: float
    depth: float
    objects: list[SceneObject] = field(default_factory=list)
    humans: list[Human] = field(default_factory=list)
    activities: list[Activity] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    keep_clear: list[np.ndarray] = field(default_factory=list)  # (4, 2) zones without furniture

    @property
    def outline(self) -> list[tuple[float, float]]:
        w, d = self.width, self.depth
        return [(0.0, 0.0), (w, 0.0), (w, d), (0.0, d)]

    @property
    def walls(self) -> list[Wall]:
        pts = [np.array(p) for p in self.outline]
        return [Wall(pts[i], pts[(i + 1) % 4]) for i in range(4)]

    def new_id(self, stem: str) -> str:
        self.counts[stem] = self.counts.get(stem, 0) + 1
        return f"{stem}-{self.counts[stem]}"

    @property
    def objects_by_id(self) -> dict[str, SceneObject]:
        return {o.id: o for o in self.objects}

    def of_type(self, *types: ObjectType) -> list[SceneObject]:
        return [o for o in self.objects if o.type in types]

    # -- furniture -------------------------------------------------------

    def fits(self, candidate: SceneObject) -> bool:
        corners = candidate.corners()
        x, y = corners[:, 0], corners[:, 1]
        if x.min() < -1e-9 or y.min() < -1e-9 or x.max() > self.width + 1e-9:
            return False
        if y.max() > self.depth + 1e-9:
            return False
        others = [o.corners() for o in self.objects if o.obstacle] + self.keep_clear
        if not others:
            return True
        overlap = geometry.rects_overlap(corners[None], np.stack(others), margin=FURNITURE_GAP_M)
        return not bool(overlap.any())

    def make(
        self, kind: ObjectType, center: np.ndarray, facing: float, **extra: object
    ) -> SceneObject:
        spec = OBJECT_KINDS[kind]
        scale = float(self.rng.uniform(0.9, 1.1)) if kind not in _FIXED_SIZE else 1.0
        return SceneObject(
            id=self.new_id(kind.value.replace("_", "-")),
            type=kind,
            pose=Pose(
                x=round(float(center[0]), 3),
                y=round(float(center[1]), 3),
                theta=round(float(geometry.wrap_angle(facing)), 4),
            ),
            width=round(spec.width * scale, 3),
            depth=round(spec.depth * (scale if kind is not ObjectType.bed else 1.0), 3),
            height=spec.height,
            attributes=list(spec.attributes),
            **extra,
        )

    def against_wall(
        self,
        kind: ObjectType,
        *,
        walls: list[int] | None = None,
        u: float | None = None,
    ) -> SceneObject | None:
        """Put an object with its back to a wall, somewhere it fits; ``None`` if nowhere."""
        spec = OBJECT_KINDS[kind]
        for _ in range(PLACEMENT_TRIES):
            index = int(self.rng.choice(walls)) if walls else int(self.rng.integers(4))
            wall = self.walls[index]
            half = spec.width / 2 + 0.05
            if wall.length < 2 * half:
                continue
            along = u if u is not None else float(self.rng.uniform(half, wall.length - half))
            center = wall.point(along) + wall.inward * (spec.depth / 2 + WALL_GAP_M)
            candidate = self.make(kind, center, wall.facing)
            # Re-centre for the drawn size so the back stays on the wall.
            center = wall.point(along) + wall.inward * (candidate.depth / 2 + WALL_GAP_M)
            candidate = candidate.model_copy(
                update={
                    "pose": Pose(
                        x=round(float(center[0]), 3),
                        y=round(float(center[1]), 3),
                        theta=candidate.pose.theta,
                    )
                }
            )
            if self.fits(candidate):
                self.objects.append(candidate)
                return candidate
            if u is not None:
                return None
        return None

    def in_front_of(
        self,
        base: SceneObject,
        kind: ObjectType,
        gap: float,
        *,
        turn: float = 0.0,
        offset: float = 0.0,
    ) -> SceneObject | None:
        """Place ``kind`` ``gap`` metres in front of ``base``, facing ``base.theta + turn``."""
        spec = OBJECT_KINDS[kind]
        facing = np.array([math.cos(base.pose.theta), math.sin(base.pose.theta)])
        side = np.array([-facing[1], facing[0]])
        center = base.pose.xy + facing * (base.depth / 2 + gap + spec.depth / 2) + side * offset
        candidate = self.make(kind, center, base.pose.theta + turn)
        if self.fits(candidate):
            self.objects.append(candidate)
            return candidate
        return None

    def on_top_of(
        self,
        base: SceneObject,
        kind: ObjectType,
        *,
        toward_front: float = 0.0,
        facing: float | None = None,
    ) -> SceneObject:
        front = np.array([math.cos(base.pose.theta), math.sin(base.pose.theta)])
        center = base.pose.xy + front * toward_front
        obj = self.make(kind, center, base.pose.theta if facing is None else facing, on=base.id)
        self.objects.append(obj)
        return obj

    def door(self, walls: list[int] | None = None) -> SceneObject | None:
        spec = OBJECT_KINDS[ObjectType.door]
        for _ in range(PLACEMENT_TRIES):
            index = int(self.rng.choice(walls)) if walls else int(self.rng.integers(4))
            wall = self.walls[index]
            along = float(
                self.rng.uniform(0.35 + spec.width / 2, wall.length - 0.35 - spec.width / 2)
            )
            center = wall.point(along)
            clear = geometry.rect_corners(
                center + wall.inward * (DOOR_CLEARANCE_M / 2),
                geometry.footprint_angle(wall.facing),
                spec.width + 0.3,
                DOOR_CLEARANCE_M,
            )[0]
            if any(
                np.linalg.norm(o.pose.xy - center) < spec.width + 0.4
                for o in self.of_type(ObjectType.door)
            ):
                continue
            self.keep_clear.append(clear)
            door = self.make(ObjectType.door, center, wall.facing)
            self.objects.append(door)
            return door
        return None

    def window(self) -> None:
        spec = OBJECT_KINDS[ObjectType.window]
        doors = self.of_type(ObjectType.door, ObjectType.window)
        for _ in range(PLACEMENT_TRIES):
            wall = self.walls[int(self.rng.integers(4))]
            along = float(
                self.rng.uniform(0.3 + spec.width / 2, wall.length - 0.3 - spec.width / 2)
            )
            center = wall.point(along)
            if all(
                np.linalg.norm(o.pose.xy - center) > (spec.width + o.width) / 2 + 0.2 for o in doors
            ):
                self.objects.append(self.make(ObjectType.window, center, wall.facing))
                return

    # -- people ------------------------------------------------------------

    def free_floor(self, clearance: float) -> np.ndarray:
        """(K, 2) grid points with ``clearance`` to walls, obstacles, door zones and people."""
        step = 0.1
        xs = np.arange(clearance, self.width - clearance + 1e-9, step)
        ys = np.arange(clearance, self.depth - clearance + 1e-9, step)
        if len(xs) == 0 or len(ys) == 0:
            return np.zeros((0, 2))
        grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
        ok = np.ones(len(grid), dtype=bool)
        for obj in self.objects:
            if obj.obstacle:
                ok &= object_distances(obj, grid) >= clearance
        for zone in self.keep_clear:
            ok &= ~geometry.points_in_polygon(grid, zone)
        for human in self.humans:
            ok &= np.linalg.norm(grid - human.pose.xy, axis=1) >= clearance + human.radius
        return grid[ok]

    def add_human(
        self, xy: np.ndarray, facing: float, posture: Posture, seat: SceneObject | None = None
    ) -> Human:
        human = Human(
            id=self.new_id("person"),
            pose=Pose(
                x=round(float(xy[0]), 3),
                y=round(float(xy[1]), 3),
                theta=round(float(geometry.wrap_angle(facing)), 4),
            ),
            posture=posture,
            seat=seat.id if seat else None,
        )
        self.humans.append(human)
        return human

    def add_activity(self, kind: ActivityType, human: Human, target: str) -> None:
        self.activities.append(
            Activity(id=self.new_id(kind.value), type=kind, human=human.id, target=target)
        )

    def seat_spots(self, seat: SceneObject) -> list[np.ndarray]:
        """Where people sit on a seat: several along a sofa or bed, one on a chair."""
        facing = np.array([math.cos(seat.pose.theta), math.sin(seat.pose.theta)])
        side = np.array([-facing[1], facing[0]])
        if seat.type is ObjectType.bed:
            # On the foot end, facing out of the bed.
            offsets = [-0.45, 0.45]
            base = seat.pose.xy + facing * (seat.depth / 2 - 0.3)
        elif seat.type is ObjectType.sofa:
            offsets = [-0.6, 0.0, 0.6]
            base = seat.pose.xy + facing * 0.1
        else:
            offsets = [0.0]
            base = seat.pose.xy + facing * 0.05
        taken = [h.pose.xy for h in self.humans]
        spots = [base + side * o for o in offsets]
        return [s for s in spots if all(np.linalg.norm(s - t) > 2 * HUMAN_RADIUS_M for t in taken)]


_FIXED_SIZE = frozenset({ObjectType.door, ObjectType.window, ObjectType.laptop, ObjectType.tv})


def _face(from_xy: np.ndarray, to_xy: np.ndarray) -> float:
    d = to_xy - from_xy
    return math.atan2(float(d[1]), float(d[0]))


# -- furnishing ----------------------------------------------------------------


def _furnish_bedroom(room: _Room) -> None:
    rng = room.rng
    room.door()
    if rng.random() < 0.25:
        room.door()
    bed = room.against_wall(ObjectType.bed)
    if bed is None:
        raise GenerationError("no wall for the bed")
    bed_wall = _wall_of(room, bed)
    bed_u = _along(room, bed, bed_wall)
    for side in (-1, 1)[: int(rng.integers(1, 3))]:
        room.against_wall(
            ObjectType.nightstand, walls=[bed_wall], u=bed_u + side * (bed.width / 2 + 0.3)
        )
    if rng.random() < 0.7:
        room.against_wall(ObjectType.wardrobe)
    if rng.random() < 0.75:
        _desk_corner(room)
    if rng.random() < 0.6:
        opposite = (bed_wall + 2) % 4
        stand = room.against_wall(ObjectType.tv_stand, walls=[opposite]) or room.against_wall(
            ObjectType.tv_stand
        )
        if stand:
            room.on_top_of(stand, ObjectType.tv)
    for kind, p in ((ObjectType.bookshelf, 0.5), (ObjectType.lamp, 0.7), (ObjectType.plant, 0.4)):
        if rng.random() < p:
            room.against_wall(kind)
    for _ in range(int(rng.integers(1, 3))):
        room.window()


def _furnish_living_room(room: _Room) -> None:
    rng = room.rng
    room.door()
    if rng.random() < 0.4:
        room.door()
    sofa = room.against_wall(ObjectType.sofa)
    if sofa is None:
        raise GenerationError("no wall for the sofa")
    sofa_wall = _wall_of(room, sofa)
    room.in_front_of(sofa, ObjectType.coffee_table, gap=0.4)
    if rng.random() < 0.9:
        opposite = (sofa_wall + 2) % 4
        stand = room.against_wall(
            ObjectType.tv_stand, walls=[opposite], u=_along(room, sofa, sofa_wall, mirror=True)
        ) or room.against_wall(ObjectType.tv_stand, walls=[opposite])
        if stand:
            room.on_top_of(stand, ObjectType.tv)
    for _ in range(int(rng.choice([0, 1, 1, 2]))):
        room.against_wall(ObjectType.armchair, walls=[(sofa_wall + 1) % 4, (sofa_wall + 3) % 4])
    if rng.random() < 0.45:
        _desk_corner(room)
    if rng.random() < 0.35:
        table = room.against_wall(ObjectType.table)
        if table:
            room.in_front_of(table, ObjectType.chair, gap=0.08, turn=math.pi)
    for kind, p in ((ObjectType.bookshelf, 0.6), (ObjectType.lamp, 0.8), (ObjectType.plant, 0.6)):
        if rng.random() < p:
            room.against_wall(kind)
    for _ in range(int(rng.integers(1, 3))):
        room.window()


def _free_standing_watcher(room: _Room, rng: np.random.Generator) -> bool:
    """Stand an armchair or sofa free in the floor facing the TV, and seat a watcher on it.

    Every draw comes from ``rng``, not ``room.rng``, so that the furniture drawn
    before is the default room's. The seat is 2-3 m from the TV, within 45° of
    the TV's axis, with 1 m of free floor (inside the room, clear of every
    obstacle) behind it and on both sides, and nothing but the TV's stand on
    the line from it to the TV. Returns whether it found such a place.
    """
    tvs = room.of_type(ObjectType.tv)
    if not tvs:
        return False
    tv = tvs[0]
    kind = ObjectType.armchair if rng.random() < FREE_SEAT_ARMCHAIR_P else ObjectType.sofa
    spec = OBJECT_KINDS[kind]
    scale = float(rng.uniform(0.9, 1.1))
    width, depth = round(spec.width * scale, 3), round(spec.depth * scale, 3)
    for _ in range(PLACEMENT_TRIES):
        distance = float(rng.uniform(*FREE_SEAT_DISTANCE_M))
        angle = tv.pose.theta + float(rng.uniform(-FREE_SEAT_OFF_AXIS, FREE_SEAT_OFF_AXIS))
        center = tv.pose.xy + distance * np.array([math.cos(angle), math.sin(angle)])
        center = np.round(center, 3)
        facing = round(float(geometry.wrap_angle(_face(center, tv.pose.xy))), 4)
        seat = SceneObject(
            id=f"{kind.value}-free",  # renamed below once it is kept
            type=kind,
            pose=Pose(x=float(center[0]), y=float(center[1]), theta=facing),
            width=width,
            depth=depth,
            height=spec.height,
            attributes=list(spec.attributes),
        )
        if not room.fits(seat):
            continue
        # Free floor behind and beside the seat: its footprint grown by the passage on the
        # back and both sides must lie inside the room and touch no obstacle.
        front = np.array([math.cos(facing), math.sin(facing)])
        passage = geometry.rect_corners(
            center - front * FREE_SEAT_PASSAGE_M / 2,
            geometry.footprint_angle(facing),
            width + 2 * FREE_SEAT_PASSAGE_M,
            depth + FREE_SEAT_PASSAGE_M,
        )
        x, y = passage[0, :, 0], passage[0, :, 1]
        if x.min() < 0 or y.min() < 0 or x.max() > room.width or y.max() > room.depth:
            continue
        obstacles = [o.corners() for o in room.objects if o.obstacle]
        if obstacles and geometry.rects_overlap(passage, np.stack(obstacles)).any():
            continue
        # Nothing but the TV's own stand between the seat and the TV.
        sight = center + np.linspace(0.0, 1.0, 20)[:, None] * (tv.pose.xy - center)
        if any(
            (object_distances(o, sight) < 0.05).any()
            for o in room.objects
            if o.obstacle and o.id != tv.on
        ):
            continue
        placed = seat.model_copy(update={"id": room.new_id(kind.value.replace("_", "-"))})
        room.objects.append(placed)
        spots = room.seat_spots(placed)
        spot = spots[int(rng.integers(len(spots)))]
        human = room.add_human(spot, _face(spot, tv.pose.xy), Posture.sitting, placed)
        room.add_activity(ActivityType.watching, human, tv.id)
        return True
    return False


def _desk_corner(room: _Room) -> None:
    desk = room.against_wall(ObjectType.desk)
    if desk is None:
        return
    chair = room.in_front_of(desk, ObjectType.chair, gap=0.08, turn=math.pi)
    if chair is None:
        room.objects.remove(desk)
        return
    room.on_top_of(desk, ObjectType.laptop, toward_front=0.05)


def _wall_of(room: _Room, obj: SceneObject) -> int:
    return min(
        range(4), key=lambda i: abs(geometry.wrap_angle(room.walls[i].facing - obj.pose.theta))
    )


def _along(room: _Room, obj: SceneObject, wall_index: int, *, mirror: bool = False) -> float:
    wall = room.walls[wall_index]
    u = float(np.dot(obj.pose.xy - wall.start, wall.along))
    return wall.length - u if mirror else u


# -- peopling ------------------------------------------------------------------

ActivityMaker = Callable[[_Room], bool]


def _watching(room: _Room) -> bool:
    tvs = room.of_type(ObjectType.tv)
    if not tvs:
        return False
    tv = tvs[0]
    seats = [
        s
        for s in room.of_type(ObjectType.sofa, ObjectType.armchair, ObjectType.bed)
        if _sees(s, tv)
    ]
    rng = room.rng
    if seats and rng.random() < 0.75:
        seat = seats[int(rng.integers(len(seats)))]
        spots = room.seat_spots(seat)
        if spots:
            spot = spots[int(rng.integers(len(spots)))]
            human = room.add_human(spot, _face(spot, tv.pose.xy), Posture.sitting, seat)
            room.add_activity(ActivityType.watching, human, tv.id)
            return True
    floor = room.free_floor(0.45)
    distance = np.linalg.norm(floor - tv.pose.xy, axis=1)
    facing = np.array([math.cos(tv.pose.theta), math.sin(tv.pose.theta)])
    ahead = ((floor - tv.pose.xy) @ facing) / np.maximum(distance, 1e-9)
    good = floor[(distance > 1.5) & (distance < 3.5) & (ahead > 0.7)]
    if len(good) == 0:
        return False
    spot = good[int(rng.integers(len(good)))]
    human = room.add_human(spot, _face(spot, tv.pose.xy), Posture.standing)
    room.add_activity(ActivityType.watching, human, tv.id)
    return True


def _sees(seat: SceneObject, tv: SceneObject) -> bool:
    """The seat faces the TV roughly (within 60°) and the TV faces back."""
    to_tv = _face(seat.pose.xy, tv.pose.xy)
    seat_turn = abs(float(geometry.wrap_angle(to_tv - seat.pose.theta)))
    tv_turn = abs(float(geometry.wrap_angle(to_tv + math.pi - tv.pose.theta)))
    return seat_turn < math.radians(60) and tv_turn < math.radians(60)


def _working(room: _Room) -> bool:
    for laptop in room.of_type(ObjectType.laptop):
        desk = room.objects_by_id[laptop.on] if laptop.on else None
        chairs = [
            c
            for c in room.of_type(ObjectType.chair)
            if desk is not None and np.linalg.norm(c.pose.xy - desk.pose.xy) < desk.depth + 0.6
        ]
        for chair in chairs:
            spots = room.seat_spots(chair)
            if spots:
                human = room.add_human(
                    spots[0], _face(spots[0], laptop.pose.xy), Posture.sitting, chair
                )
                room.add_activity(ActivityType.working, human, laptop.id)
                return True
    return False


def _sitting(room: _Room) -> bool:
    seats = room.of_type(ObjectType.chair, ObjectType.armchair, ObjectType.sofa, ObjectType.bed)
    order = room.rng.permutation(len(seats))
    for i in order:
        seat = seats[int(i)]
        spots = room.seat_spots(seat)
        if spots:
            spot = spots[int(room.rng.integers(len(spots)))]
            human = room.add_human(spot, seat.pose.theta, Posture.sitting, seat)
            room.add_activity(ActivityType.sitting, human, seat.id)
            return True
    return False


def _reaching(room: _Room) -> bool:
    targets = room.of_type(ObjectType.lamp, ObjectType.bookshelf)
    order = room.rng.permutation(len(targets))
    for i in order:
        target = targets[int(i)]
        facing = np.array([math.cos(target.pose.theta), math.sin(target.pose.theta)])
        spot = target.pose.xy + facing * (target.depth / 2 + 0.35)
        floor = room.free_floor(0.3)
        if len(floor) and np.min(np.linalg.norm(floor - spot, axis=1)) < 0.1:
            human = room.add_human(spot, _face(spot, target.pose.xy), Posture.standing)
            room.add_activity(ActivityType.reaching, human, target.id)
            return True
    return False


def _walking(room: _Room) -> bool:
    doors = room.of_type(ObjectType.door)
    if not doors:
        return False
    door = doors[int(room.rng.integers(len(doors)))]
    floor = room.free_floor(0.45)
    distance = np.linalg.norm(floor - door.pose.xy, axis=1)
    good = floor[(distance > 1.6) & (distance < 3.2)]
    if len(good) == 0:
        return False
    spot = good[int(room.rng.integers(len(good)))]
    human = room.add_human(spot, _face(spot, door.pose.xy), Posture.walking)
    room.add_activity(ActivityType.walking, human, door.id)
    return True


def _interacting(room: _Room) -> bool:
    floor = room.free_floor(0.45)
    if len(floor) < 2:
        return False
    rng = room.rng
    for _ in range(PLACEMENT_TRIES):
        a = floor[int(rng.integers(len(floor)))]
        gap = float(rng.uniform(1.0, 2.0))
        angle = float(rng.uniform(-math.pi, math.pi))
        b = a + gap * np.array([math.cos(angle), math.sin(angle)])
        if np.min(np.linalg.norm(floor - b, axis=1)) < 0.08:
            first = room.add_human(a, _face(a, b), Posture.standing)
            second = room.add_human(b, _face(b, a), Posture.standing)
            room.add_activity(ActivityType.interacting, first, second.id)
            return True
    return False


ACTIVITY_MAKERS: dict[ActivityType, ActivityMaker] = {
    ActivityType.watching: _watching,
    ActivityType.working: _working,
    ActivityType.sitting: _sitting,
    ActivityType.reaching: _reaching,
    ActivityType.walking: _walking,
    ActivityType.interacting: _interacting,
}

#: How likely each activity is chosen when possible, per category.
ACTIVITY_WEIGHTS: dict[Category, dict[ActivityType, float]] = {
    "bedroom": {
        ActivityType.sitting: 1.0,
        ActivityType.working: 1.2,
        ActivityType.watching: 1.0,
        ActivityType.reaching: 1.0,
        ActivityType.walking: 0.8,
        ActivityType.interacting: 0.6,
    },
    "living_room": {
        ActivityType.watching: 1.6,
        ActivityType.interacting: 1.2,
        ActivityType.walking: 0.8,
        ActivityType.sitting: 0.8,
        ActivityType.reaching: 0.7,
        ActivityType.working: 0.6,
    },
}


def _people(room: _Room, n_activities: int) -> None:
    weights = dict(ACTIVITY_WEIGHTS[room.category])
    while len(room.activities) < n_activities and weights:
        kinds = list(weights)
        p = np.array([weights[k] for k in kinds])
        kind = kinds[int(room.rng.choice(len(kinds), p=p / p.sum()))]
        if not ACTIVITY_MAKERS[kind](room):
            del weights[kind]
        elif kind in (ActivityType.working,):
            del weights[kind]  # one desk, one worker


# -- entry point ---------------------------------------------------------------


def generate_environment(
    category: Category,
    rng: np.random.Generator,
    *,
    env_id: str,
    name: str = "",
    accept: Callable[[EnvironmentSpec], bool] | None = None,
    free_standing_seat: float = 0.0,
    seat_rng: np.random.Generator | None = None,
) -> EnvironmentSpec:
    """One furnished, peopled room of ``category`` ("bedroom" or "living_room").

    ``accept`` may reject a valid room (for example one the robot cannot get
    around); the generator then draws another.

    ``free_standing_seat`` is the probability (0-1) that a living room with a
    TV also gets an armchair or sofa standing free in the floor, facing the TV
    2-3 m away with 1 m to pass behind and beside it, and a person on it
    watching the TV (one of the room's activities). The decision and the seat
    are drawn from ``seat_rng`` (by default a stream spawned from ``rng``), never
    from ``rng``: with the option at 0 (the default) the rooms are exactly
    those of a generator without it, and with it on a room that draws no seat
    is too.
    """
    if category not in ROOM_SIZES:
        raise ValueError(f"unknown category {category!r}; use bedroom or living_room")
    if not 0.0 <= free_standing_seat <= 1.0:  # also rejects NaN
        raise ValueError(
            f"free_standing_seat must be a probability in [0, 1], not {free_standing_seat}"
        )
    if free_standing_seat > 0 and seat_rng is None:
        seat_rng = rng.spawn(1)[0]  # spawning leaves rng's own stream where it was
    values, probs = ACTIVITY_COUNTS[category]
    last_error: Exception | None = None
    for _ in range(ROOM_TRIES):
        (w_lo, w_hi), (d_lo, d_hi) = ROOM_SIZES[category]
        room = _Room(
            category,
            rng,
            round(float(rng.uniform(w_lo, w_hi)), 2),
            round(float(rng.uniform(d_lo, d_hi)), 2),
        )
        n_activities = int(rng.choice(values, p=probs))
        try:
            (_furnish_bedroom if category == "bedroom" else _furnish_living_room)(room)
            if (
                seat_rng is not None
                and category == "living_room"
                and seat_rng.random() < free_standing_seat
            ):
                _free_standing_watcher(room, seat_rng)
            _people(room, n_activities)
            if len(room.activities) < n_activities:
                raise GenerationError(
                    f"only {len(room.activities)} of {n_activities} activities fit"
                )
            spec = EnvironmentSpec(
                id=env_id,
                category=category,
                name=name,
                room=Room(outline=room.outline),
                objects=room.objects,
                humans=room.humans,
                activities=room.activities,
            )
            if accept is not None and not accept(spec):
                raise GenerationError("rejected by the caller's acceptance test")
            return spec
        except (GenerationError, ValidationError) as exc:
            last_error = exc
    raise GenerationError(f"could not generate {env_id} after {ROOM_TRIES} tries: {last_error}")
