"""Manipulation scenes and their held-object paths in the database (docs/manipulation.md).

A scene is an ``Environment`` with category ``manipulation`` whose ``spec`` is
a :class:`planit.manipulation.spec.ManipulationScene`; a held-object path is a
``Trajectory`` whose ``waypoints`` are rows ``[x, y, z, ax, ay, az, t_s]``
(position in metres, the held object's unit axis, seconds). Assignments,
labels and videos key on ``trajectories.id`` and so work unchanged. The
environment's ``description``, which the crowd page shows, says what the
robot carries.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from sqlalchemy.orm import Session

from app.models import Environment, EnvironmentCategory, Trajectory
from app.services import world
from planit.manipulation.spec import HeldPath, ManipulationScene, Posture

#: Columns of one stored waypoint row.
ROW_WIDTH = 7


class NotManipulation(ValueError):
    pass


def waypoint_rows(path: HeldPath) -> list[list[float]]:
    """``path`` as stored rows, shape (T, 7): position, axis, time."""
    positions, axes, times = path.arrays()
    rows: list[list[float]] = np.column_stack([positions, axes, times]).tolist()
    return rows


def held_path(rows: Sequence[Sequence[float]]) -> HeldPath:
    """The :class:`HeldPath` of stored rows (T, 7) (validated: unit axes, increasing times)."""
    a = np.asarray(rows, dtype=float)
    if a.ndim != 2 or a.shape[1] != ROW_WIDTH:
        raise NotManipulation(f"waypoints: expected rows of {ROW_WIDTH} numbers, got {a.shape}")
    return HeldPath(
        positions=[tuple(p) for p in a[:, 0:3].tolist()],
        axes=[tuple(x) for x in a[:, 3:6].tolist()],
        times=a[:, 6].tolist(),
    )


def scene_of(env: Environment) -> ManipulationScene:
    """``env``'s scene; :class:`NotManipulation` for a navigation room."""
    if env.category is not EnvironmentCategory.manipulation:
        raise NotManipulation(f"{env.id} is a {env.category.value}, not a manipulation scene")
    return ManipulationScene.model_validate(env.spec)


def _kind(name: str) -> str:
    return name.replace("_", " ")


def _listed(words: list[str]) -> str:
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


def describe(scene: ManipulationScene) -> str:
    """What the annotator reads beside the video: what is carried, near what and whom."""
    held = scene.held
    carried = f"a {_kind(held.kind)} ({', '.join(sorted(a.value for a in held.attributes))})"
    lines = [f"The robot is carrying {carried} over a {scene.surface.kind}."]
    if scene.objects:
        things = [
            f"a {_kind(o.kind)} ({', '.join(sorted(a.value for a in o.attributes))})"
            for o in scene.objects
        ]
        lines.append(f"On the {scene.surface.kind}: {_listed(things)}.")
    seated = sum(p.posture is Posture.seated for p in scene.people)
    standing = len(scene.people) - seated
    people = []
    if seated:
        people.append(f"{seated} {'person' if seated == 1 else 'people'} seated")
    if standing:
        people.append(f"{standing} {'person' if standing == 1 else 'people'} standing")
    lines.append(f"Near it: {_listed(people)}.")
    return " ".join(lines)


def add_scene(session: Session, scene: ManipulationScene, *, seed: int | None) -> Environment:
    """Insert ``scene`` as a manipulation environment; refuses an id that exists."""
    if world.existing_environment_ids(session, [scene.id]):
        raise world.AlreadyExists(f"environment {scene.id} already exists: use another --seed")
    env = Environment(
        id=scene.id,
        category=EnvironmentCategory.manipulation,
        name=f"{_kind(scene.held.kind)} at a {scene.surface.kind}",
        description=describe(scene),
        spec=scene.model_dump(mode="json"),
        seed=seed,
    )
    session.add(env)
    session.flush()
    return env


def add_paths(
    session: Session, scene_id: str, paths: Sequence[HeldPath], *, seed: int | None
) -> list[str]:
    """Insert ``paths`` as trajectories ``{scene_id}-tNN`` of the scene; their ids."""
    ids = []
    for i, path in enumerate(paths):
        positions, _, times = path.arrays()
        length = float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum())
        duration = float(times[-1])
        trajectory_id = f"{scene_id}-t{i:02d}"
        session.add(
            Trajectory(
                id=trajectory_id,
                environment_id=scene_id,
                waypoints=waypoint_rows(path),
                duration_s=duration,
                length_m=length,
                speed_mps=length / duration,
                source="manipulation",
                seed=seed,
            )
        )
        ids.append(trajectory_id)
    session.flush()
    return ids
