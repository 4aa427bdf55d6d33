"""Labels from the simulated crowd (:mod:`planit.crowd_sim`), stored like real ones.

Every simulated label goes through :func:`app.services.labels.submit_labels`,
the path of ``POST /api/v1/labels``: a simulated annotator (source
``simulated``), a labeling session, an assignment, a submission flagged
``simulated``. Client submission ids are derived from the seed, the annotator
and the trajectory, so running the same simulation twice stores nothing new.
A crowd with another preference than ``planit`` is another set of annotators
(``sim-proxemic-0000`` …), so its labels never replay another crowd's.
"""

from __future__ import annotations

import datetime as dt
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db import SessionFactory, transaction
from app.models import (
    AnnotatorSource,
    Assignment,
    AssignmentStatus,
    Environment,
    LabelSource,
    Trajectory,
    utcnow,
)
from app.services import annotators, labels, learning, world
from app.settings import Settings
from planit.crowd_sim import Crowd, SimulatedAnnotator, make_crowd
from planit.preferences import DEFAULT_PREFERENCE, get_preference
from planit.segments import Segment
from planit.world.spec import EnvironmentSpec


@dataclass(frozen=True)
class CrowdSpec:
    n_annotators: int = 20
    labels_per_trajectory: int = 3
    noise: float = 0.1
    spammers: float = 0.0
    seed: int = 0
    #: The annotators' true preference, a name in :data:`planit.preferences.PREFERENCES`.
    preference: str = DEFAULT_PREFERENCE

    @property
    def prefix(self) -> str:
        """Annotator ids start with this: one crowd per preference."""
        return "sim" if self.preference == DEFAULT_PREFERENCE else f"sim-{self.preference}"


@dataclass(frozen=True)
class SimulationOutcome:
    stored: int
    replayed: int
    trajectories: int
    labels: Counter[str]


def simulate_crowd(
    session_factory: SessionFactory,
    settings: Settings,
    crowd: CrowdSpec,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> SimulationOutcome:
    """Have ``crowd`` label every trajectory (``labels_per_trajectory`` annotators each).

    Raises :class:`planit.preferences.UnknownPreference` (a ValueError) for an
    unknown ``crowd.preference``, and ValueError when there is nothing to label.
    """
    preference = get_preference(crowd.preference)
    rng = np.random.default_rng(crowd.seed)
    with session_factory() as session:
        specs = {
            e.id: EnvironmentSpec.model_validate(e.spec)
            for e in session.scalars(select(Environment).where(world.is_navigation()))
        }
        trajectories = [
            (t.id, t.environment_id, np.asarray(t.waypoints, dtype=float), t.duration_s)
            for t in session.scalars(
                select(Trajectory).where(world.on_navigation()).order_by(Trajectory.id)
            )
        ]
    if not trajectories:
        raise ValueError("no trajectories to label: run `planit trajectories sample` first")
    costs = [preference(w, specs[env]) for _, env, w, _ in trajectories]
    people = make_crowd(
        crowd.n_annotators,
        noise=crowd.noise,
        spammers=crowd.spammers,
        rng=rng,
        prefix=crowd.prefix,
    )
    judges = Crowd.judging(people, costs)
    stored = replayed = 0
    tally: Counter[str] = Counter()
    now = utcnow()
    batch = 100
    for first in range(0, len(trajectories), batch):
        with transaction(session_factory) as session:
            for (tid, _env, waypoints, duration), cost in zip(
                trajectories[first : first + batch], costs[first : first + batch], strict=True
            ):
                judged = judges.label(
                    waypoints,
                    cost,
                    k=crowd.labels_per_trajectory,
                    duration_s=duration,
                    fps=settings.video_fps,
                    rng=rng,
                )
                n_stored, n_replayed = store_judged(
                    session, settings, f"sim{crowd.seed}", tid, judged, now, tally
                )
                stored += n_stored
                replayed += n_replayed
            learning.request_relearn(session, settings)
        if progress:
            progress(min(first + batch, len(trajectories)), len(trajectories))
    return SimulationOutcome(stored, replayed, len(trajectories), tally)


def store_judged(
    session: Session,
    settings: Settings,
    prefix: str,
    trajectory_id: str,
    judged: list[tuple[SimulatedAnnotator, list[Segment]]],
    now: dt.datetime,
    tally: Counter[str],
) -> tuple[int, int]:
    """Store each simulated annotator's segments on ``trajectory_id`` through the labels
    service (a one-task session, an assignment, a submission); (stored, replayed)."""
    stored = replayed = 0
    for person, segments in judged:
        client_id = f"{prefix}-{person.id}-{trajectory_id}"[:64]
        if labels.stored_submission(session, client_id) is not None:
            replayed += 1  # this simulation ran before
            continue
        labeling, _token = annotators.start_session(
            session,
            annotators.Arrival(AnnotatorSource.simulated, person.id),
            n_tasks=1,
            now=now,
        )
        task = Assignment(
            session_id=labeling.id,
            annotator_id=labeling.annotator_id,
            trajectory_id=trajectory_id,
            position=0,
            status=AssignmentStatus.reserved,
            reserved_at=now,
            expires_at=now,
        )
        session.add(task)
        session.flush()
        outcome = labels.submit_labels(
            session,
            labeling,
            client_submission_id=client_id,
            assignment_id=task.id,
            trajectory_id=trajectory_id,
            segments=segments,
            max_segments=settings.crowd_max_segments,
            now=now,
            source=LabelSource.simulated,
            fallback_fps=settings.video_fps,
        )
        stored += 1
        tally.update(s.label for s in outcome.submission.segments)
    return stored, replayed
