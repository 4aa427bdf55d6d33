"""The admin's environments pages: the rooms with their counts, and one room in full."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.models import Environment, Trajectory, Video
from app.models.enums import NAVIGATION_CATEGORIES
from app.services import room_maps
from app.services.errors import NotFound
from app.services.learning import current_version
from app.services.paging import Page
from app.services.world import environment_spec, is_navigation
from planit.world.spec import EnvironmentSpec


@dataclass(frozen=True)
class EnvironmentRow:
    """One line of the environments list."""

    id: str
    category: str
    name: str
    activities: int
    trajectories: int
    videos: int


def list_environments(
    session: Session, *, page: int = 1, per_page: int = 50
) -> Page[EnvironmentRow]:
    """Page ``page`` (1-based) of the rooms in id order, each with its activities,
    trajectories and videos, and how many rooms there are."""
    total = int(
        session.scalar(select(func.count()).select_from(Environment).where(is_navigation())) or 0
    )
    envs = session.scalars(
        select(Environment)
        .where(is_navigation())
        .order_by(Environment.id)
        .offset((page - 1) * per_page)
        .limit(per_page)
    ).all()
    ids = [e.id for e in envs]
    paths: dict[str, int] = {}
    videos: dict[str, int] = {}
    if ids:
        paths = dict(
            session.execute(
                select(Trajectory.environment_id, func.count())
                .where(Trajectory.environment_id.in_(ids))
                .group_by(Trajectory.environment_id)
            ).all()
        )
        videos = dict(
            session.execute(
                select(Trajectory.environment_id, func.count())
                .join(Video, Video.trajectory_id == Trajectory.id)
                .where(Trajectory.environment_id.in_(ids))
                .group_by(Trajectory.environment_id)
            ).all()
        )
    rows = [
        EnvironmentRow(
            id=e.id,
            category=e.category.value,
            name=e.name,
            activities=len(e.spec.get("activities", [])),
            trajectories=paths.get(e.id, 0),
            videos=videos.get(e.id, 0),
        )
        for e in envs
    ]
    return Page(rows=rows, total=total, page=page, per_page=per_page)


@dataclass(frozen=True)
class ActivityRow:
    """An activity as the page lists it: who does what with what."""

    id: str
    type: str
    person: str
    posture: str
    target: str


@dataclass(frozen=True)
class TrajectoryRow:
    """One of the room's trajectories, with its colour in the drawing (``#rrggbb``)."""

    id: str
    duration_s: float
    length_m: float
    rendered: bool
    colour: str


@dataclass(frozen=True)
class CostMap:
    """The current model's cost map of the room (drawn on first request if need be), or none."""

    model_version: int | None
    url: str | None


@dataclass(frozen=True)
class EnvironmentDetail:
    """Everything the environment page shows."""

    environment: Environment
    spec: EnvironmentSpec
    activities: list[ActivityRow]
    trajectories: list[TrajectoryRow]
    cost_map: CostMap


def get_environment(session: Session, env_id: str) -> Environment:
    """The room ``env_id``; :class:`NotFound` if there is none or it is a manipulation scene
    (the admin's room pages draw navigation rooms only)."""
    env = session.get(Environment, env_id)
    if env is None:
        raise NotFound(f"no environment {env_id}")
    if env.category not in NAVIGATION_CATEGORIES:
        raise NotFound(f"{env_id} is a manipulation scene: see /admin/scenes/{env_id}")
    return env


def environment_detail(session: Session, env_id: str) -> EnvironmentDetail:
    """The room, its activities, its trajectories (in drawing order) and its cost map."""
    from planit.world.draw import TRAJECTORY_COLOURS

    env = get_environment(session, env_id)
    spec = environment_spec(env)
    objects = spec.objects_by_id
    humans = spec.humans_by_id
    activities = []
    for activity in spec.activities:
        human = humans[activity.human]
        if activity.target in humans:
            target = f"person {activity.target}"
        else:
            target = f"{objects[activity.target].type.value.replace('_', ' ')} {activity.target}"
        activities.append(
            ActivityRow(
                id=activity.id,
                type=activity.type.value,
                person=human.id,
                posture=human.posture.value,
                target=target,
            )
        )
    rendered = set(
        session.scalars(
            select(Video.trajectory_id)
            .join(Trajectory, Trajectory.id == Video.trajectory_id)
            .where(Trajectory.environment_id == env_id)
        )
    )
    trajectories = [
        TrajectoryRow(
            id=t.id,
            duration_s=t.duration_s,
            length_m=t.length_m,
            rendered=t.id in rendered,
            colour=_hex(TRAJECTORY_COLOURS[i % len(TRAJECTORY_COLOURS)]),
        )
        for i, t in enumerate(_trajectories(session, env_id))
    ]
    return EnvironmentDetail(env, spec, activities, trajectories, cost_map(session, env_id))


def cost_map(session: Session, env_id: str) -> CostMap:
    """The current model version's cost map of the room (a ``/media`` URL): the file the
    learn drew, or, for a room it did not draw, drawn on the URL's first request
    (:func:`app.services.room_maps.ensure_cost_map`)."""
    version = current_version(session)
    if version is None:
        return CostMap(model_version=None, url=None)
    _kind, _key, path = room_maps.cost_map_picture(version.id, env_id)
    return CostMap(model_version=version.id, url=f"/media/{path}")


def drawing_png(session: Session, env_id: str) -> bytes:
    """The room from above (``planit.world.draw``) with its trajectories over it, as PNG."""
    from planit.world.draw import draw_environment, encode_png

    env = get_environment(session, env_id)
    spec = environment_spec(env)
    paths = [np.asarray(t.waypoints, dtype=float) for t in _trajectories(session, env_id)]
    return encode_png(draw_environment(spec, paths))


def _trajectories(session: Session, env_id: str) -> Sequence[Trajectory]:
    # The drawing and the list share this order, so colour i is trajectory i in both.
    return session.scalars(
        select(Trajectory).where(Trajectory.environment_id == env_id).order_by(Trajectory.id)
    ).all()


def _hex(bgr: tuple[int, int, int]) -> str:
    b, g, r = bgr
    return f"#{r:02x}{g:02x}{b:02x}"
