"""Seeded random manipulation scenes: a table or counter, objects on it, people at its sides.

Decisions (also in docs/manipulation.md):

- The surface's centre is the origin; the robot stands on its -y side, facing
  +y, :data:`ROBOT_GAP_M` from the edge. People stand or sit on the three
  other sides (never the robot's), :data:`PERSON_GAP_M` out from the edge,
  facing the surface's centre. At a counter everyone stands.
- The workspace is the box over the surface grown by :data:`WORKSPACE_MARGIN_M`
  on each side (so a held object can come within a few tens of centimetres of
  a head), from :data:`WORKSPACE_BOTTOM_M` above the surface to
  :data:`WORKSPACE_TOP_M` above the floor (under the model's h_max, 2 m).
- Objects come from :data:`VOCABULARY` (size and attributes per kind), placed
  on the surface without overlapping. A plant counts as soft (leaves), a
  book as soft.
"""

from __future__ import annotations

import math

import numpy as np

from planit.manipulation.spec import (
    Attribute,
    HeldObject,
    ManipulationScene,
    Person,
    Posture,
    RobotPose,
    SceneObject,
    Surface,
)

A = Attribute
#: Object kinds: (size x, y, z in metres, attributes).
VOCABULARY: dict[str, tuple[tuple[float, float, float], frozenset[Attribute]]] = {
    "laptop": ((0.32, 0.24, 0.22), frozenset({A.electronic, A.fragile})),
    "glass_of_water": ((0.07, 0.07, 0.13), frozenset({A.liquid, A.fragile})),
    "vase": ((0.12, 0.12, 0.30), frozenset({A.fragile})),
    "mug_of_tea": ((0.09, 0.09, 0.10), frozenset({A.hot, A.liquid})),
    "book": ((0.16, 0.23, 0.04), frozenset({A.soft})),
    "plant": ((0.18, 0.18, 0.35), frozenset({A.soft})),
    "phone": ((0.08, 0.16, 0.01), frozenset({A.electronic})),
}
#: What the robot may carry: attributes and length (m, along its axis).
HELD_KINDS: dict[str, tuple[frozenset[Attribute], float]] = {
    "knife": (frozenset({A.sharp}), 0.25),
    "glass_of_water": (frozenset({A.liquid}), 0.13),
    "hot_mug": (frozenset({A.hot, A.liquid}), 0.10),
}
ROBOT_GAP_M = 0.25
PERSON_GAP_M = 0.30
WORKSPACE_MARGIN_M = 0.15
WORKSPACE_BOTTOM_M = 0.05
WORKSPACE_TOP_M = 1.60
#: Objects keep this far from the surface's edge and from each other, metres.
OBJECT_CLEARANCE_M = 0.04
PLACEMENT_TRIES = 60


def _surface(rng: np.random.Generator) -> Surface:
    if rng.uniform() < 0.75:
        size = (float(rng.uniform(0.9, 1.3)), float(rng.uniform(0.7, 0.9)))
        return Surface(
            kind="table", center=(0.0, 0.0), size=size, height=float(rng.uniform(0.7, 0.76))
        )
    size = (float(rng.uniform(1.0, 1.4)), float(rng.uniform(0.6, 0.75)))
    return Surface(
        kind="counter", center=(0.0, 0.0), size=size, height=float(rng.uniform(0.88, 0.94))
    )


def _objects(rng: np.random.Generator, surface: Surface) -> tuple[SceneObject, ...]:
    hx, hy = surface.size[0] / 2, surface.size[1] / 2
    kinds = list(VOCABULARY)
    placed: list[tuple[float, float, float, float]] = []  # x, y, half x, half y
    out: list[SceneObject] = []
    for n, kind in enumerate(rng.choice(kinds, size=int(rng.integers(2, 6)), replace=True)):
        (sx, sy, sz), attributes = VOCABULARY[str(kind)]
        for _ in range(PLACEMENT_TRIES):
            x = float(
                rng.uniform(-hx + sx / 2 + OBJECT_CLEARANCE_M, hx - sx / 2 - OBJECT_CLEARANCE_M)
            )
            y = float(
                rng.uniform(-hy + sy / 2 + OBJECT_CLEARANCE_M, hy - sy / 2 - OBJECT_CLEARANCE_M)
            )
            if all(
                abs(x - px) > sx / 2 + qx + OBJECT_CLEARANCE_M
                or abs(y - py) > sy / 2 + qy + OBJECT_CLEARANCE_M
                for px, py, qx, qy in placed
            ):
                placed.append((x, y, sx / 2, sy / 2))
                out.append(
                    SceneObject(
                        id=f"{kind}-{n}",
                        kind=str(kind),
                        position=(x, y, surface.height),
                        size=(sx, sy, sz),
                        attributes=attributes,
                    )
                )
                break
    return tuple(out)


def _people(rng: np.random.Generator, surface: Surface) -> tuple[Person, ...]:
    hx, hy = surface.size[0] / 2, surface.size[1] / 2
    # The sides other than the robot's (-y): +x, -x, +y; a side holds one person.
    sides = rng.permutation(3)[: int(rng.integers(1, 3))]
    out = []
    for n, side in enumerate(sides):
        if side == 0:
            x, y = hx + PERSON_GAP_M, float(rng.uniform(-0.6, 0.6) * hy)
        elif side == 1:
            x, y = -hx - PERSON_GAP_M, float(rng.uniform(-0.6, 0.6) * hy)
        else:
            x, y = float(rng.uniform(-0.6, 0.6) * hx), hy + PERSON_GAP_M
        seated = surface.kind == "table" and rng.uniform() < 0.6
        out.append(
            Person(
                id=f"person-{n}",
                posture=Posture.seated if seated else Posture.standing,
                position=(float(x), float(y)),
                yaw=math.atan2(-y, -x),
            )
        )
    return tuple(out)


def generate_scene(
    rng: np.random.Generator, held_kind: str, scene_id: str = "manip-0"
) -> ManipulationScene:
    """A random scene in which the robot holds a ``held_kind`` (a key of :data:`HELD_KINDS`)."""
    if held_kind not in HELD_KINDS:
        raise ValueError(f"unknown held kind {held_kind!r}; known: {', '.join(HELD_KINDS)}")
    surface = _surface(rng)
    hx, hy = surface.size[0] / 2, surface.size[1] / 2
    attributes, length = HELD_KINDS[held_kind]
    m = WORKSPACE_MARGIN_M
    return ManipulationScene(
        id=scene_id,
        surface=surface,
        objects=_objects(rng, surface),
        people=_people(rng, surface),
        robot=RobotPose(x=0.0, y=-hy - ROBOT_GAP_M, theta=math.pi / 2),
        held=HeldObject(kind=held_kind, attributes=attributes, length=length),
        workspace=(
            (-hx - m, -hy - m, surface.height + WORKSPACE_BOTTOM_M),
            (hx + m, hy + m, WORKSPACE_TOP_M),
        ),
    )


def generate_scenes(
    rng: np.random.Generator, n: int, held_kinds: tuple[str, ...] = tuple(HELD_KINDS)
) -> list[ManipulationScene]:
    """``n`` scenes, the held kinds taken in turn."""
    return [
        generate_scene(rng, held_kinds[i % len(held_kinds)], scene_id=f"manip-{i:03d}")
        for i in range(n)
    ]
