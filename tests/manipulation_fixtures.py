"""Small manipulation scenes and paths for the tests of planit.manipulation."""

from __future__ import annotations

import math
from typing import Any

from planit.manipulation.generator import HELD_KINDS, VOCABULARY
from planit.manipulation.spec import (
    HeldPath,
    ManipulationScene,
    Person,
    Posture,
    RobotPose,
    SceneObject,
    Surface,
)


def scene_with(
    held: str = "knife", *, laptop: bool = True, posture: str = "seated"
) -> ManipulationScene:
    """A 1 m x 0.8 m table, a person on its +x side, optionally a laptop, the robot on -y."""
    objects: tuple[SceneObject, ...] = ()
    if laptop:
        size, attributes = VOCABULARY["laptop"]
        objects = (
            SceneObject(
                id="laptop",
                kind="laptop",
                position=(-0.2, 0.1, 0.74),
                size=size,
                attributes=attributes,
            ),
        )
    attributes, length = HELD_KINDS[held]
    from planit.manipulation.spec import HeldObject

    return ManipulationScene(
        id="fixture",
        surface=Surface(center=(0.0, 0.0), size=(1.0, 0.8), height=0.74),
        objects=objects,
        people=(Person(id="p", posture=Posture(posture), position=(0.8, 0.0), yaw=math.pi),),
        robot=RobotPose(x=0.0, y=-0.65, theta=math.pi / 2),
        held=HeldObject(kind=held, attributes=attributes, length=length),
        workspace=((-0.65, -0.55, 0.79), (0.65, 0.55, 1.6)),
    )


def straight_path(
    start: tuple[float, float, float],
    end: tuple[float, float, float],
    axis: tuple[float, float, float],
    n: int = 11,
) -> HeldPath:
    """A straight path at 10 Hz with one fixed axis."""
    return HeldPath(
        positions=[
            tuple(s + (e - s) * i / (n - 1) for s, e in zip(start, end, strict=True))
            for i in range(n)
        ],
        axes=[axis] * n,
        times=[i / 10 for i in range(n)],
    )


def reachable_scene(held: str = "knife", scene_id: str = "manip-web") -> ManipulationScene:
    """A table with a laptop and a seated person; the robot at its -x end, the PR2's right
    arm able to carry the held object along :func:`reachable_carry` (inverse kinematics)."""
    attributes, length = HELD_KINDS[held]
    from planit.manipulation.spec import HeldObject

    size, laptop = VOCABULARY["laptop"]
    return ManipulationScene(
        id=scene_id,
        surface=Surface(center=(1.0, 0.0), size=(0.8, 1.4), height=0.75),
        objects=(
            SceneObject(
                id="laptop", kind="laptop", position=(1.1, 0.35, 0.75), size=size, attributes=laptop
            ),
        ),
        people=(Person(id="p", posture=Posture.seated, position=(1.75, 0.2), yaw=math.pi),),
        robot=RobotPose(x=0.2, y=0.0, theta=0.0),
        held=HeldObject(kind=held, attributes=attributes, length=length),
        workspace=((0.5, -0.7, 0.8), (1.3, 0.5, 1.4)),
    )


def reachable_carry(duration_s: float = 2.0) -> HeldPath:
    """A straight carry over the table of :func:`reachable_scene` at 10 Hz, the axis ahead."""
    n = round(duration_s * 10) + 1
    return straight_path((0.65, -0.45, 0.95), (0.95, 0.05, 1.1), (1.0, 0.0, 0.0), n=n)


def store_manipulation_model(factory: Any, params: Any, *, current: bool = True) -> int:
    """A model version with the reference navigation model and ``params`` (PairParams) as its
    manipulation model, in the document the learn job writes; its id."""
    from app.db import transaction
    from app.models import ModelVersion
    from app.services.manipulation_learning import KEY
    from planit.affordance.params import REFERENCE_PARAMS
    from planit.manipulation.params import params_to_json
    from tests.research_fixtures import store_model

    version_id = store_model(factory, REFERENCE_PARAMS, current=current)
    with transaction(factory) as session:
        version = session.get_one(ModelVersion, version_id)
        version.parameters = {
            **version.parameters,
            KEY: {
                "volume": params.volume,
                "pairs": params_to_json(params),
                "n_iter": 7,
                "converged": True,
                "n_waypoints": 120,
                "n_labels": 12,
                "log_likelihood_trace": [-2.0, -1.5],
            },
        }
    return version_id
