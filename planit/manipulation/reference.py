"""A fixed reference scene per held attribute, and its heat cloud: the pictures of a model.

The model's pictures (``/models``, the knowledge graph) show each held
attribute's learned cost on one scene that every version shares, so two
versions can be compared by eye: a 1 m x 0.8 m table with a laptop
(electronic, fragile), a mug of tea (hot, liquid) and a book (soft), a person
seated on its +x side, the robot on its -y side holding an object with that
one attribute, its axis pointing at the person (+x), where the simulator's
truths differ most from pointing away.
"""

from __future__ import annotations

import math

import numpy as np

from planit.manipulation.generator import HELD_KINDS, VOCABULARY
from planit.manipulation.heatcloud import cloud_image, cost_grid
from planit.manipulation.params import PairParams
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

#: The held axis of the reference pictures: towards the seated person.
REFERENCE_AXIS = (1.0, 0.0, 0.0)
#: The held kind that stands for each held attribute (its length is the kind's).
REFERENCE_KIND: dict[Attribute, str] = {
    Attribute.sharp: "knife",
    Attribute.liquid: "glass_of_water",
    Attribute.hot: "hot_mug",
}
#: Cell side of the reference clouds, m (coarser than the docs' picture: drawn at every learn).
REFERENCE_CELL_M = 0.05
#: The cloud keeps the reachable cells above this quantile of the cost.
REFERENCE_QUANTILE = 0.9


def _object(object_id: str, kind: str, x: float, y: float, top: float) -> SceneObject:
    size, attributes = VOCABULARY[kind]
    return SceneObject(
        id=object_id, kind=kind, position=(x, y, top), size=size, attributes=attributes
    )


def reference_scene(held: Attribute) -> ManipulationScene:
    """The reference scene with the robot holding an object whose only attribute is ``held``."""
    top = 0.74
    _, length = HELD_KINDS[REFERENCE_KIND[held]]
    return ManipulationScene(
        id=f"reference-{held.value}",
        surface=Surface(kind="table", center=(0.0, 0.0), size=(1.0, 0.8), height=top),
        objects=(
            _object("laptop", "laptop", -0.3, 0.15, top),
            _object("mug", "mug_of_tea", 0.25, 0.25, top),
            _object("book", "book", 0.2, -0.2, top),
        ),
        people=(Person(id="person", posture=Posture.seated, position=(0.8, 0.0), yaw=math.pi),),
        robot=RobotPose(x=0.0, y=-0.65, theta=math.pi / 2),
        held=HeldObject(kind=REFERENCE_KIND[held], attributes=frozenset({held}), length=length),
        workspace=((-0.65, -0.55, 0.79), (1.0, 0.55, 1.6)),
    )


def reference_cloud(params: PairParams, held: Attribute) -> np.ndarray:
    """The heat cloud of ``held`` on :func:`reference_scene`, axis :data:`REFERENCE_AXIS`:
    a BGR uint8 image (520, 640, 3) of the costliest tenth of the reachable cells."""
    scene = reference_scene(held)
    grid = cost_grid(scene, params, REFERENCE_AXIS, cell_m=REFERENCE_CELL_M)
    title = f"{held.value}: costliest 10% of reachable cells, pointing at the person"
    return cloud_image(scene, grid, quantile=REFERENCE_QUANTILE, title=title)
