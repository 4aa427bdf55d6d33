"""Labels of manipulation videos from the simulated crowd, stored like real ones.

The manipulation counterpart of :mod:`app.services.simulation`: the true
preference is one of :data:`planit.manipulation.simulator.PREFERENCES`
(``pairs``, the fitted family; ``clearance``, a hand-written rule), the
annotators are :mod:`planit.crowd_sim`'s with thresholds at the manipulation
bad share (:data:`planit.manipulation.simulator.MANIPULATION_BAD_SHARE`), and
every label goes through :func:`app.services.labels.submit_labels` by
:func:`app.services.simulation.store_judged`. Annotators are
``manip-PREFERENCE-NNNN`` and client submission ids ``msimSEED-…``, so a rerun
stores nothing new and never replays a navigation crowd's labels.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from sqlalchemy import select

from app.db import SessionFactory, transaction
from app.models import Environment, EnvironmentCategory, Trajectory, utcnow
from app.services import learning, manipulation
from app.services.simulation import SimulationOutcome, store_judged
from app.settings import Settings
from planit.crowd_sim import GOOD_SHARE, Crowd, make_crowd, personal_thresholds
from planit.manipulation.simulator import MANIPULATION_BAD_SHARE, PREFERENCES, timed


@dataclass(frozen=True)
class ManipulationCrowdSpec:
    n_annotators: int = 30
    labels_per_path: int = 3
    noise: float = 0.1
    spammers: float = 0.0
    seed: int = 0
    #: The annotators' true preference, a key of ``planit.manipulation.simulator.PREFERENCES``.
    preference: str = "pairs"


def simulate_manipulation_crowd(
    session_factory: SessionFactory,
    settings: Settings,
    crowd: ManipulationCrowdSpec,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> SimulationOutcome:
    """Have ``crowd`` label every manipulation path (``labels_per_path`` annotators each).

    ValueError for an unknown preference or when there is no manipulation path.
    """
    if crowd.preference not in PREFERENCES:
        raise ValueError(
            f"unknown preference {crowd.preference!r}; known: {', '.join(sorted(PREFERENCES))}"
        )
    preference = PREFERENCES[crowd.preference]
    rng = np.random.default_rng(crowd.seed)
    with session_factory() as session:
        rows = session.execute(
            select(Trajectory, Environment)
            .join(Environment, Environment.id == Trajectory.environment_id)
            .where(Environment.category == EnvironmentCategory.manipulation)
            .order_by(Trajectory.id)
        ).all()
        paths = [
            (t.id, manipulation.scene_of(e), manipulation.held_path(t.waypoints), t.duration_s)
            for t, e in rows
        ]
    if not paths:
        raise ValueError("no manipulation paths to label: run `planit manipulation generate`")
    costs = [preference(scene, path) for _, scene, path, _ in paths]
    people = make_crowd(
        crowd.n_annotators,
        noise=crowd.noise,
        spammers=crowd.spammers,
        rng=rng,
        prefix=f"manip-{crowd.preference}",
    )
    cuts = personal_thresholds(
        costs, people, bad_share=MANIPULATION_BAD_SHARE, good_share=GOOD_SHARE
    )
    judges = Crowd(people, cuts)
    stored = replayed = 0
    tally: Counter[str] = Counter()
    now = utcnow()
    batch = 100
    for first in range(0, len(paths), batch):
        with transaction(session_factory) as session:
            for (tid, _scene, path, duration), cost in zip(
                paths[first : first + batch], costs[first : first + batch], strict=True
            ):
                judged = judges.label(
                    timed(path),
                    cost,
                    k=crowd.labels_per_path,
                    duration_s=duration,
                    fps=settings.video_fps,
                    rng=rng,
                )
                n_stored, n_replayed = store_judged(
                    session, settings, f"msim{crowd.seed}", tid, judged, now, tally
                )
                stored += n_stored
                replayed += n_replayed
            learning.request_relearn(session, settings)
        if progress:
            progress(min(first + batch, len(paths)), len(paths))
    return SimulationOutcome(stored, replayed, len(paths), tally)
