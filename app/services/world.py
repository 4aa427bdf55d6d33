"""Environments and trajectories in the database: add, look up, convert to records."""

from __future__ import annotations

from collections.abc import Collection, Iterable, Sequence

from sqlalchemy import ColumnElement, select
from sqlalchemy.orm import Session

from app.models import (
    Environment,
    EnvironmentCategory,
    GoldSegment,
    LabelSubmission,
    SegmentLabel,
    Trajectory,
)
from app.models.enums import NAVIGATION_CATEGORIES
from planit.dataset import EnvironmentRecord, SegmentRecord, TrajectoryRecord
from planit.world.spec import EnvironmentSpec


class AlreadyExists(ValueError):
    pass


class NotNavigation(ValueError):
    """A navigation reader was handed a manipulation scene (docs/manipulation.md)."""


def is_navigation() -> ColumnElement[bool]:
    """The filter on ``Environment`` of the rooms whose spec is a navigation ``EnvironmentSpec``.

    Every reader that parses ``Environment.spec`` as a room (learning, room maps,
    evaluation, exports, the admin's and the research API's room views) asks it;
    manipulation scenes share the table for the crowd flow's sake only.
    """
    return Environment.category.in_(NAVIGATION_CATEGORIES)


def on_navigation() -> ColumnElement[bool]:
    """The filter on ``Trajectory`` of the robot base paths (those of navigation rooms)."""
    return Trajectory.environment_id.in_(select(Environment.id).where(is_navigation()))


def labels_on_navigation() -> ColumnElement[bool]:
    """The filter on ``LabelSubmission`` of the labels of navigation trajectories."""
    return LabelSubmission.trajectory_id.in_(select(Trajectory.id).where(on_navigation()))


def existing_environment_ids(session: Session, ids: Iterable[str]) -> set[str]:
    wanted = list(ids)
    if not wanted:
        return set()
    found = session.scalars(select(Environment.id).where(Environment.id.in_(wanted)))
    return set(found)


def already_exist(clash: Collection[str]) -> AlreadyExists:
    """The refusal of room ids that are stored already, naming a few of them."""
    sample = ", ".join(sorted(clash)[:5])
    return AlreadyExists(
        f"{len(clash)} environment(s) already exist ({sample}…): every id must be new "
        "(rooms generated with another --seed have other ids)"
    )


def add_environments(session: Session, records: Sequence[EnvironmentRecord]) -> None:
    """Insert rooms; refuses (before writing anything) ids that already exist."""
    clash = existing_environment_ids(session, (r.id for r in records))
    if clash:
        raise already_exist(clash)
    session.add_all(
        Environment(
            id=r.id,
            category=EnvironmentCategory(r.spec.category),
            name=r.spec.name,
            description=r.description,
            spec=r.spec.model_dump(mode="json"),
            seed=r.seed,
        )
        for r in records
    )
    session.flush()


def add_trajectories(session: Session, records: Sequence[TrajectoryRecord]) -> None:
    """Insert trajectories (and their gold segments); ids must be new."""
    ids = [r.id for r in records]
    if ids:
        clash = set(session.scalars(select(Trajectory.id).where(Trajectory.id.in_(ids))))
        if clash:
            raise AlreadyExists(f"trajectories already exist: {', '.join(sorted(clash)[:5])}")
    for r in records:
        session.add(
            Trajectory(
                id=r.id,
                environment_id=r.environment_id,
                waypoints=[list(w) for w in r.waypoints],
                duration_s=r.duration_s,
                length_m=r.length_m,
                speed_mps=r.speed_mps,
                source=r.source,
                seed=r.seed,
            )
        )
    session.flush()  # gold segments refer to the trajectories, which must exist first
    session.add_all(
        GoldSegment(
            trajectory_id=r.id, start_s=g.start_s, end_s=g.end_s, label=SegmentLabel(g.label)
        )
        for r in records
        for g in r.gold_segments
    )
    session.flush()


def environment_spec(env: Environment) -> EnvironmentSpec:
    """``env``'s room; :class:`NotNavigation` for a manipulation scene."""
    if env.category not in NAVIGATION_CATEGORIES:
        raise NotNavigation(f"{env.id} is a {env.category.value} scene, not a navigation room")
    return EnvironmentSpec.model_validate(env.spec)


def environment_record(env: Environment) -> EnvironmentRecord:
    return EnvironmentRecord(
        id=env.id, description=env.description, seed=env.seed, spec=environment_spec(env)
    )


def trajectory_record(traj: Trajectory, gold: Sequence[GoldSegment] = ()) -> TrajectoryRecord:
    return TrajectoryRecord(
        id=traj.id,
        environment_id=traj.environment_id,
        speed_mps=traj.speed_mps,
        length_m=traj.length_m,
        duration_s=traj.duration_s,
        seed=traj.seed,
        source=traj.source,
        waypoints=[(w[0], w[1], w[2], w[3]) for w in traj.waypoints],
        gold_segments=[
            SegmentRecord(start_s=g.start_s, end_s=g.end_s, label=g.label.value)
            for g in sorted(gold, key=lambda g: (g.start_s, g.end_s))
        ],
    )


def environments_without_trajectories(session: Session) -> list[Environment]:
    """Navigation rooms with no trajectory (manipulation scenes get theirs when generated)."""
    has = select(Trajectory.environment_id).distinct()
    return list(
        session.scalars(
            select(Environment)
            .where(Environment.id.not_in(has), is_navigation())
            .order_by(Environment.id)
        )
    )
