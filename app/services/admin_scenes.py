"""The admin's manipulation scenes pages: the scenes with their counts, one scene in full,
and its learned cost as a heat cloud (docs/admin-pages.md); read-only queries.

A scene is an ``environments`` row of category ``manipulation`` and its held-object
paths are ``trajectories`` rows (docs/manipulation.md, "In the web system"), so the
counts are the navigation rooms' queries on other rows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.models import Environment, EnvironmentCategory, LabelSubmission, Trajectory, Video
from app.schemas.manipulation import HEAT_CLOUD_AXES, MAX_HEAT_CLOUD_CELLS
from app.services.errors import NotFound
from app.services.learning import current_version
from app.services.manipulation_learning import KEY
from app.services.manipulation_views import grid_shape, manipulation_params, stored_scene
from app.services.paging import Page
from planit.manipulation.spec import HUMAN_ATTRIBUTES, Attribute, ManipulationScene

#: The heat cloud's cell side, m, and the share of reachable cells it leaves out: the
#: reference clouds' (``planit.manipulation.reference``), so the two pictures compare.
CLOUD_CELL_M = 0.05
CLOUD_QUANTILE = 0.9


@dataclass(frozen=True)
class SceneRow:
    """One line of the scenes list."""

    id: str
    name: str
    held: str
    objects: int
    people: int
    trajectories: int
    videos: int
    labels: int


def _counts(session: Session, ids: Sequence[str]) -> tuple[dict[str, int], ...]:
    """Per scene id: its trajectories, rendered videos and label submissions."""
    if not ids:
        return {}, {}, {}
    by_scene = Trajectory.environment_id.in_(ids)
    paths = session.execute(
        select(Trajectory.environment_id, func.count())
        .where(by_scene)
        .group_by(Trajectory.environment_id)
    ).all()
    videos = session.execute(
        select(Trajectory.environment_id, func.count())
        .join(Video, Video.trajectory_id == Trajectory.id)
        .where(by_scene)
        .group_by(Trajectory.environment_id)
    ).all()
    labels = session.execute(
        select(Trajectory.environment_id, func.count())
        .join(LabelSubmission, LabelSubmission.trajectory_id == Trajectory.id)
        .where(by_scene)
        .group_by(Trajectory.environment_id)
    ).all()
    return dict(paths), dict(videos), dict(labels)


def list_scenes(session: Session, *, page: int = 1, per_page: int = 50) -> Page[SceneRow]:
    """Page ``page`` (1-based) of the manipulation scenes in id order, each with its counts."""
    manipulation = Environment.category == EnvironmentCategory.manipulation
    total = int(
        session.scalar(select(func.count()).select_from(Environment).where(manipulation)) or 0
    )
    envs = session.scalars(
        select(Environment)
        .where(manipulation)
        .order_by(Environment.id)
        .offset((page - 1) * per_page)
        .limit(per_page)
    ).all()
    paths, videos, labels = _counts(session, [e.id for e in envs])
    rows = []
    for env in envs:
        scene = ManipulationScene.model_validate(env.spec)
        rows.append(
            SceneRow(
                id=env.id,
                name=env.name,
                held=scene.held.kind.replace("_", " "),
                objects=len(scene.objects),
                people=len(scene.people),
                trajectories=paths.get(env.id, 0),
                videos=videos.get(env.id, 0),
                labels=labels.get(env.id, 0),
            )
        )
    return Page(rows=rows, total=total, page=page, per_page=per_page)


@dataclass(frozen=True)
class ThingRow:
    """An object on the surface or a person near it, as the scene page lists them."""

    id: str
    kind: str
    attributes: str
    position: str


@dataclass(frozen=True)
class PathRow:
    """One of the scene's held-object paths."""

    id: str
    duration_s: float
    length_m: float
    rendered: bool
    labels: int


@dataclass(frozen=True)
class SceneDetail:
    """Everything the scene page shows; ``model_version`` is the current version when it
    has a manipulation model (the heat cloud's), else None."""

    environment: Environment
    scene: ManipulationScene
    held_attributes: str
    things: list[ThingRow]
    paths: list[PathRow]
    model_version: int | None


def _attributes(attributes: frozenset[Attribute]) -> str:
    return ", ".join(sorted(a.value for a in attributes))


def scene_detail(session: Session, scene_id: str) -> SceneDetail:
    """The scene, what is on and around its surface, its paths; NotFound for no scene."""
    scene = stored_scene(session, scene_id)
    env = session.get_one(Environment, scene_id)  # loaded by stored_scene: no second query
    things = [
        ThingRow(
            id=o.id,
            kind=o.kind.replace("_", " "),
            attributes=_attributes(o.attributes),
            position=f"({o.position[0]:.2f}, {o.position[1]:.2f}, {o.position[2]:.2f})",
        )
        for o in scene.objects
    ]
    things += [
        ThingRow(
            id=p.id,
            kind=f"person, {p.posture.value}",
            attributes=_attributes(HUMAN_ATTRIBUTES),
            position=f"({p.position[0]:.2f}, {p.position[1]:.2f}), head at {p.head[2]:.2f} m",
        )
        for p in scene.people
    ]
    # The columns the page shows, not the waypoints.
    trajectories = session.execute(
        select(Trajectory.id, Trajectory.duration_s, Trajectory.length_m)
        .where(Trajectory.environment_id == scene_id)
        .order_by(Trajectory.id)
    ).all()
    rendered = set(
        session.scalars(
            select(Video.trajectory_id)
            .join(Trajectory, Trajectory.id == Video.trajectory_id)
            .where(Trajectory.environment_id == scene_id)
        )
    )
    per_path = dict(
        session.execute(
            select(LabelSubmission.trajectory_id, func.count())
            .join(Trajectory, Trajectory.id == LabelSubmission.trajectory_id)
            .where(Trajectory.environment_id == scene_id)
            .group_by(LabelSubmission.trajectory_id)
        ).all()
    )
    paths = [
        PathRow(
            id=t.id,
            duration_s=t.duration_s,
            length_m=t.length_m,
            rendered=t.id in rendered,
            labels=int(per_path.get(t.id, 0)),
        )
        for t in trajectories
    ]
    version = current_version(session)
    with_model = version is not None and KEY in version.parameters
    return SceneDetail(
        environment=env,
        scene=scene,
        held_attributes=_attributes(scene.held.attributes),
        things=things,
        paths=paths,
        model_version=version.id if version is not None and with_model else None,
    )


def cloud_cell_m(scene: ManipulationScene) -> float:
    """:data:`CLOUD_CELL_M`, doubled until the workspace's grid has at most
    :data:`MAX_HEAT_CLOUD_CELLS` cells (a stored scene's workspace is not bounded)."""
    cell = CLOUD_CELL_M
    while True:
        nx, ny, nz = grid_shape(scene, cell)
        if nx * ny * nz <= MAX_HEAT_CLOUD_CELLS:
            return cell
        cell *= 2


def cloud_png(session: Session, scene_id: str, axis: str) -> bytes:
    """The current model's cost in the scene with the held axis ``axis`` (a name of
    :data:`HEAT_CLOUD_AXES`): the costliest tenth of the reachable cells as a point cloud
    (PNG, 640 x 520). NotFound for no scene, no model, or a model without manipulation."""
    from planit.manipulation.heatcloud import cloud_image, cost_grid
    from planit.world.draw import encode_png

    scene = stored_scene(session, scene_id)
    version = current_version(session)
    if version is None:
        raise NotFound("no model has been learned yet: label some videos (or run `planit learn`)")
    params = manipulation_params(version)
    grid = cost_grid(scene, params, HEAT_CLOUD_AXES[axis], cell_m=cloud_cell_m(scene))
    if not grid.reachable.any():
        raise NotFound(f"no cell of {scene_id}'s workspace is within the arm's reach")
    title = f"model v{version.id}, held axis {axis}: costliest 10% of reachable cells"
    return encode_png(cloud_image(scene, grid, quantile=CLOUD_QUANTILE, title=title))
