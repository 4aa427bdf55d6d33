"""Furniture as a few coloured boxes and cylinders, recognisable by shape and colour.

Each builder works in the object's own frame: +x is the way its front faces,
``depth`` runs along x, ``width`` along y, the floor (or the top of what it
rests on) is z = 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from planit.render.shapes import RGBA, Part, box, place
from planit.world.spec import EnvironmentSpec, SceneObject
from planit.world.vocabulary import ObjectType

WOOD: RGBA = (0.55, 0.38, 0.24, 1.0)
DARK_WOOD: RGBA = (0.36, 0.24, 0.15, 1.0)
LIGHT_WOOD: RGBA = (0.76, 0.6, 0.42, 1.0)
FABRIC: RGBA = (0.35, 0.42, 0.6, 1.0)
FABRIC_DARK: RGBA = (0.27, 0.33, 0.5, 1.0)
LINEN: RGBA = (0.95, 0.95, 0.92, 1.0)
BLANKET: RGBA = (0.55, 0.7, 0.85, 1.0)
METAL: RGBA = (0.3, 0.3, 0.32, 1.0)
BLACK: RGBA = (0.08, 0.08, 0.1, 1.0)
SCREEN: RGBA = (0.45, 0.75, 1.0, 1.0)
LAMP_SHADE: RGBA = (1.0, 0.9, 0.55, 1.0)
LEAF: RGBA = (0.25, 0.6, 0.25, 1.0)
POT: RGBA = (0.7, 0.35, 0.2, 1.0)
BOOK_COLOURS: tuple[RGBA, ...] = (
    (0.75, 0.2, 0.2, 1.0),
    (0.2, 0.45, 0.75, 1.0),
    (0.85, 0.7, 0.2, 1.0),
    (0.25, 0.6, 0.35, 1.0),
)

Builder = Callable[[float, float, float], list[Part]]


def _legs(d: float, w: float, h: float, r: float, colour: RGBA) -> list[Part]:
    inset_x, inset_y = d / 2 - r * 1.5, w / 2 - r * 1.5
    return [
        Part("cylinder", (r, h), colour, (sx * inset_x, sy * inset_y, h / 2))
        for sx in (-1, 1)
        for sy in (-1, 1)
    ]


def _table(top: RGBA, legs: RGBA) -> Builder:
    def build(d: float, w: float, h: float) -> list[Part]:
        return [box(0, 0, h - 0.02, d, w, 0.04, top), *_legs(d, w, h - 0.04, 0.025, legs)]

    return build


def _cabinet(colour: RGBA, trim: RGBA) -> Builder:
    def build(d: float, w: float, h: float) -> list[Part]:
        parts = [box(0, 0, h / 2, d, w, h, colour)]
        rows = max(1, round(h / 0.35))
        for i in range(1, rows):  # drawer or door lines on the front
            parts.append(box(d / 2, 0, h * i / rows, 0.01, w * 0.9, 0.015, trim))
        if h > 1.5:  # wardrobe: the split between its two doors
            parts.append(box(d / 2, 0, h / 2, 0.01, 0.015, h * 0.9, trim))
        return parts

    return build


def _bed(d: float, w: float, h: float) -> list[Part]:
    return [
        box(0, 0, 0.15, d, w, 0.3, DARK_WOOD),
        box(0.02, 0, h - 0.12, d - 0.06, w - 0.06, 0.24, LINEN),
        box(0.15, 0, h + 0.01, d * 0.6, w - 0.02, 0.06, BLANKET),
        box(-d / 2 + 0.03, 0, 0.5, 0.06, w, 1.0, DARK_WOOD),
        *[box(-d / 2 + 0.28, s * w / 4, h + 0.05, 0.3, w / 2 - 0.12, 0.1, LINEN) for s in (-1, 1)],
    ]


def _sofa(d: float, w: float, h: float) -> list[Part]:
    seat_h = 0.45
    parts = [
        box(0.05, 0, seat_h / 2, d - 0.1, w - 0.3, seat_h, FABRIC),
        box(-d / 2 + 0.1, 0, h / 2, 0.2, w, h, FABRIC_DARK),
        *[box(0, s * (w / 2 - 0.08), 0.31, d, 0.16, 0.62, FABRIC_DARK) for s in (-1, 1)],
    ]
    cushions = max(1, round((w - 0.3) / 0.6))
    step = (w - 0.3) / cushions
    for i in range(cushions):
        y = -(w - 0.3) / 2 + step * (i + 0.5)
        parts.append(box(0.08, y, seat_h + 0.05, d - 0.3, step - 0.04, 0.1, FABRIC))
    return parts


def _chair(d: float, w: float, h: float) -> list[Part]:
    seat_h = 0.47
    return [
        box(0, 0, seat_h, d, w, 0.05, WOOD),
        *_legs(d, w, seat_h - 0.025, 0.02, DARK_WOOD),
        box(-d / 2 + 0.03, 0, (seat_h + h) / 2, 0.05, w, h - seat_h, WOOD),
    ]


def _tv(d: float, w: float, h: float) -> list[Part]:
    return [
        box(-0.02, 0, 0.02, 0.2, 0.3, 0.04, BLACK),
        box(-0.02, 0, 0.08, 0.04, 0.06, 0.12, BLACK),
        box(-0.02, 0, 0.14 + (h - 0.14) / 2, 0.06, w, h - 0.14, BLACK),
        # The lit screen, just in front of the bezel.
        box(0.015, 0, 0.14 + (h - 0.14) / 2, 0.01, w * 0.92, (h - 0.14) * 0.88, SCREEN),
    ]


def _laptop(d: float, w: float, h: float) -> list[Part]:
    screen = Part(
        "box",
        (0.006, w / 2, 0.11),
        METAL,
        (-d / 2 + 0.02, 0, 0.115),
        (0.0, math.sin(-0.15), 0.0, math.cos(-0.15)),
    )
    glow = Part(
        "box",
        (0.002, w / 2 - 0.02, 0.095),
        SCREEN,
        (-d / 2 + 0.03, 0, 0.115),
        (0.0, math.sin(-0.15), 0.0, math.cos(-0.15)),
    )
    return [box(0, 0, 0.01, d, w, 0.02, METAL), screen, glow]


def _lamp(d: float, w: float, h: float) -> list[Part]:
    return [
        Part("cylinder", (w / 2 * 0.8, 0.03), METAL, (0, 0, 0.015)),
        Part("cylinder", (0.015, h - 0.3), METAL, (0, 0, (h - 0.3) / 2)),
        Part("cylinder", (w / 2, 0.3), LAMP_SHADE, (0, 0, h - 0.15)),
    ]


def _bookshelf(d: float, w: float, h: float) -> list[Part]:
    parts = [box(-0.02, 0, h / 2, d - 0.04, w, h, DARK_WOOD)]
    shelves = 4
    for i in range(shelves):
        z = 0.1 + i * (h - 0.15) / shelves
        parts.append(box(d / 2 - 0.02, 0, z, 0.04, w, 0.02, WOOD))
        colour = BOOK_COLOURS[i % len(BOOK_COLOURS)]
        parts.append(box(d / 2 - 0.05, -w * 0.1, z + 0.13, 0.06, w * 0.7, 0.24, colour))
    return parts


def _plant(d: float, w: float, h: float) -> list[Part]:
    return [
        Part("cylinder", (w / 2 * 0.6, 0.3), POT, (0, 0, 0.15)),
        Part("sphere", (w / 2,), LEAF, (0, 0, h - w / 2)),
        Part("sphere", (w / 2 * 0.7,), LEAF, (0.05, 0.06, h - w)),
    ]


def _door(d: float, w: float, h: float) -> list[Part]:
    return [
        box(0, 0, h / 2, 0.05, w, h, LIGHT_WOOD),
        box(0.04, w / 2 - 0.1, 1.0, 0.04, 0.1, 0.03, METAL),
        *[box(0, s * (w / 2 + 0.04), h / 2, 0.08, 0.08, h, (0.9, 0.9, 0.88, 1.0)) for s in (-1, 1)],
    ]


def _window(d: float, w: float, h: float) -> list[Part]:
    return [box(0, 0, 0.42, 0.04, w, 0.06, (0.7, 0.85, 1.0, 1.0))]


def _rug(d: float, w: float, h: float) -> list[Part]:
    return [box(0, 0, 0.005, d, w, 0.01, (0.8, 0.55, 0.45, 1.0))]


BUILDERS: dict[ObjectType, Builder] = {
    ObjectType.bed: _bed,
    ObjectType.nightstand: _cabinet(WOOD, DARK_WOOD),
    ObjectType.wardrobe: _cabinet(LIGHT_WOOD, DARK_WOOD),
    ObjectType.dresser: _cabinet(WOOD, DARK_WOOD),
    ObjectType.sofa: _sofa,
    ObjectType.armchair: _sofa,
    ObjectType.chair: _chair,
    ObjectType.tv: _tv,
    ObjectType.tv_stand: _cabinet((0.25, 0.25, 0.28, 1.0), BLACK),
    ObjectType.table: _table(LIGHT_WOOD, DARK_WOOD),
    ObjectType.coffee_table: _table(WOOD, DARK_WOOD),
    ObjectType.desk: _table(LIGHT_WOOD, METAL),
    ObjectType.laptop: _laptop,
    ObjectType.lamp: _lamp,
    ObjectType.bookshelf: _bookshelf,
    ObjectType.door: _door,
    ObjectType.window: _window,
    ObjectType.plant: _plant,
    ObjectType.rug: _rug,
}

#: Height people sit at, per seat type.
SEAT_HEIGHTS: dict[ObjectType, float] = {
    ObjectType.sofa: 0.5,
    ObjectType.armchair: 0.5,
    ObjectType.chair: 0.5,
    ObjectType.bed: 0.55,
}


def object_parts(obj: SceneObject, spec: EnvironmentSpec) -> list[Part]:
    """World-placed parts of one object (resting on its support, if it has one)."""
    base_z = spec.objects_by_id[obj.on].height if obj.on else 0.0
    local = BUILDERS[obj.type](obj.depth, obj.width, obj.height)
    return [place(part, obj.pose.x, obj.pose.y, obj.pose.theta, base_z) for part in local]
