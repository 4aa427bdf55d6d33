"""Informativeness of every trajectory under a model version, for the active hand-out.

Under ``PLANIT_CROWD_ASSIGNMENT=active`` the learn job scores every navigation
trajectory with a video that is not gold (:func:`score_trajectories`, outside
any transaction, by :mod:`planit.active.informativeness`) and, in the
transaction that makes the version current, stores the scores and their
quantile bands (:func:`store_scores`): ``trajectory_informativeness`` holds the
current version's rows, and ``trajectory_loads.band`` their band (0 for every
trajectory not scored), so bands and the current model change together.
"""

from __future__ import annotations

import functools
import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy import delete, func, insert, select, update
from sqlalchemy.orm import Session

from app.db import SessionFactory, trajectory_rank
from app.models import Environment, Trajectory, TrajectoryInformativeness, TrajectoryLoad
from app.services import world
from app.settings import Settings
from planit.active.informativeness import CandidateRoom, TrainingRoom, bands, informativeness
from planit.affordance.em import EMConfig
from planit.affordance.features import Instances, instances_of
from planit.affordance.params import AffordanceParams
from planit.world.geometry import polygon_area
from planit.world.spec import EnvironmentSpec


@dataclass(frozen=True)
class Training:
    """The data a fit learned from, per room (as ``learning.Snapshot``)."""

    rooms: Sequence[TrainingRoom]
    areas: Sequence[float]
    environment_ids: Sequence[str]
    #: Per room, each waypoint's weight (None: unweighted).
    weights: Sequence[np.ndarray] | None = None


@dataclass(frozen=True)
class Scores:
    """Each scored trajectory's score, and how long scoring took (loading included)."""

    by_trajectory: dict[str, float]
    seconds: float


@functools.lru_cache(maxsize=4096)
def _room(spec_json: str, presence: bool) -> tuple[Instances, float]:
    """A room's instances and floor area, m², from its spec's JSON (the key is the content,
    so a changed spec is parsed again). Validating a spec is most of the cost of loading
    the candidates (measured: 7 s of 14 for 1,000 rooms, docs/active.md)."""
    spec = EnvironmentSpec.model_validate_json(spec_json)
    return instances_of(spec, presence=presence), polygon_area(spec.room.polygon)


def _spec_key(spec_doc: dict[str, Any]) -> str:
    return json.dumps(spec_doc, sort_keys=True, separators=(",", ":"))


def candidates(session: Session, *, presence: bool) -> list[tuple[str, CandidateRoom, list[str]]]:
    """Every navigation trajectory with a video that is not gold, by room:
    (environment id, the room's candidates, their trajectory ids in path order), by room id."""
    rows = session.execute(
        select(Trajectory.environment_id, Trajectory.id, Trajectory.waypoints)
        .join(TrajectoryLoad, TrajectoryLoad.trajectory_id == Trajectory.id)
        .where(
            TrajectoryLoad.has_video.is_(True),
            TrajectoryLoad.is_gold.is_(False),
            world.on_navigation(),
        )
        .order_by(Trajectory.environment_id, Trajectory.id)
    ).all()
    by_room: dict[str, list[tuple[str, list[list[float]]]]] = {}
    for env_id, trajectory_id, waypoints in rows:
        by_room.setdefault(env_id, []).append((trajectory_id, waypoints))
    specs = dict(
        session.execute(
            select(Environment.id, Environment.spec).where(Environment.id.in_(list(by_room)))
        ).all()
    )
    out = []
    for env_id, paths in sorted(by_room.items()):
        instances, area = _room(_spec_key(specs[env_id]), presence)
        room = CandidateRoom(instances, area, [np.asarray(w, dtype=float) for _, w in paths])
        out.append((env_id, room, [t for t, _ in paths]))
    return out


def score_trajectories(
    session_factory: SessionFactory,
    settings: Settings,
    params: AffordanceParams,
    training: Training,
    config: EMConfig,
    *,
    seed: int = 0,
) -> Scores:
    """Score every candidate trajectory (:func:`candidates`) under ``params``, fitted with
    ``config`` to ``training``, by ``settings.crowd_active_method`` (docs/active.md)."""
    began = time.perf_counter()
    with session_factory() as session:
        found = candidates(session, presence=settings.learn_presence)
    labelled = {
        env_id: float(len(points))
        for env_id, (points, _) in zip(training.environment_ids, training.rooms, strict=True)
    }
    rooms = [
        CandidateRoom(room.instances, room.area, room.paths, labelled.get(env_id, 0.0))
        for env_id, room, _ in found
    ]
    scores = informativeness(
        settings.crowd_active_method,
        training.rooms,
        params,
        rooms,
        np.random.default_rng(seed),
        config,
        areas=training.areas,
        weights=training.weights,
        n_members=settings.crowd_active_committee,
    )
    by_trajectory = {
        trajectory_id: float(score)
        for (_, _, ids), room_scores in zip(found, scores, strict=True)
        for trajectory_id, score in zip(ids, room_scores, strict=True)
    }
    return Scores(by_trajectory, time.perf_counter() - began)


def unscored_band(n_bands: int) -> int:
    """The band of a trajectory the score does not cover: the middle one."""
    return (n_bands - 1) // 2


def clear_scores(session: Session) -> None:
    """Forget the stored scores and put every trajectory in band 0 (the active hand-out
    is then balanced), for a current model that has none. Flushes."""
    session.execute(delete(TrajectoryInformativeness))
    session.execute(
        update(TrajectoryLoad)
        .where(TrajectoryLoad.band != 0)
        .values(band=0)
        .execution_options(synchronize_session=False)
    )
    session.flush()


def store_scores(
    session: Session, model_version_id: int, scores: Mapping[str, float], n_bands: int
) -> None:
    """Replace the stored scores with ``scores`` of ``model_version_id`` and their bands
    (:func:`planit.active.informativeness.bands`, ties in the hand-out's own
    pseudo-random order, :func:`app.db.trajectory_rank`, so tied scores do not put
    whole rooms in one band), and set ``trajectory_loads.band`` to them. Every
    trajectory not in ``scores`` (manipulation carries, gold) gets the middle band,
    :func:`unscored_band`: neither served first nor held back. Flushes.

    Only the current version's rows are kept: every learn scores every trajectory,
    and keeping each version's would grow the table by that many rows per learn.
    """
    ids = sorted(scores, key=trajectory_rank)
    band = bands(np.array([scores[t] for t in ids], dtype=float), n_bands)
    session.execute(delete(TrajectoryInformativeness))
    if ids:
        session.execute(
            insert(TrajectoryInformativeness),
            [
                {
                    "model_version_id": model_version_id,
                    "trajectory_id": t,
                    "score": scores[t],
                    "band": int(b),
                }
                for t, b in zip(ids, band, strict=True)
            ],
        )
    stored = (
        select(TrajectoryInformativeness.band)
        .where(
            TrajectoryInformativeness.model_version_id == model_version_id,
            TrajectoryInformativeness.trajectory_id == TrajectoryLoad.trajectory_id,
        )
        .scalar_subquery()
    )
    wanted = func.coalesce(stored, unscored_band(n_bands))
    # One statement for every row, writing only the rows whose band changes.
    session.execute(
        update(TrajectoryLoad)
        .where(TrajectoryLoad.band != wanted)
        .values(band=wanted)
        .execution_options(synchronize_session=False)
    )
    session.flush()
