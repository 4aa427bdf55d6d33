"""A whole crowd campaign, simulated through the real system (docs/active.md, "Campaigns").

Simulated annotators arrive over time and label through the services the web
API runs: a labeling session (:func:`app.services.annotators.start_session`),
a task from the hand-out (:func:`app.services.assignment.hand_out`, under the
policy asked for), a submission (:func:`app.services.labels.submit_labels`,
source ``crowd``, so it counts toward K like a real label). Every
``learn_every`` labels (sooner while labels are few, :func:`learn_gap`), and
at each checkpoint, the learn job's own function runs
(:func:`app.services.learning.prepare`, what ``worker.handlers.learn`` runs,
then its switch in one transaction): it fits the model and, under ``active``,
scores the trajectories that the next hand-outs read. At each checkpoint the
current model is scored on held-out rooms the campaign never hands out:
misclassification and nDCG of its trajectory cost (``max``) against those
rooms' crowd labels, as in ``planit evaluate``, and against the crowd's true
preference.

The campaign runs in a scratch SQLite database of its own (a temporary
directory), built from the rooms it is given: the configured database is only
read. Its trajectories get video rows that point at no file (the hand-out and
the labels service read only a video's frame grid), so nothing is rendered.

The held-out rooms and their labels, the annotators and their thresholds are
drawn from ``seed`` alone, so two policies run with one seed meet the same
crowd on the same rooms and are compared room by room (paired).
"""

from __future__ import annotations

import datetime as dt
import math
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from sqlalchemy import insert, select

from app import migrate
from app.db import SessionFactory, build_engine, build_session_factory, transaction
from app.models import (
    AnnotatorSource,
    Environment,
    EnvironmentCategory,
    LabelingSession,
    LabelSource,
    Trajectory,
    Video,
)
from app.services import annotators, assignment, labels, learning, world
from app.settings import Settings
from planit.affordance.params import AffordanceParams
from planit.crowd_sim import Crowd, make_crowd
from planit.evaluation.metrics import evaluate
from planit.evaluation.protocol import Labelled, Room, Scorers, truth
from planit.preferences import DEFAULT_PREFERENCE, get_preference
from planit.segments import Segment
from planit.world.spec import EnvironmentSpec

Policy = Literal["balanced", "active"]
POLICIES: tuple[Policy, ...] = ("balanced", "active")
#: Labels at which the current model is scored (then at the campaign's last label).
CHECKPOINTS: tuple[int, ...] = (20, 50, 100, 200, 400, 800, 1600)
#: The learned trajectory cost the curve scores (as the evaluation's learning curve).
AGGREGATION = "planit-max"
#: Simulated seconds between two labels of the campaign (reservations never expire in it).
SECONDS_PER_LABEL = 30.0
#: Labels per held-out trajectory: its ground truth is their median score, as in Table I.
TEST_LABELS = 3


@dataclass(frozen=True)
class CampaignSpec:
    """One campaign: who labels, how tasks are chosen, how long it runs."""

    policy: Policy
    #: The informativeness score under ``active``; None: the settings' (PLANIT_CROWD_ACTIVE_METHOD).
    method: Literal["committee", "coverage"] | None = None
    #: Labels to collect; None: until no session can get a task (every trajectory at K).
    labels: int | None = None
    annotators: int = 200
    preference: str = DEFAULT_PREFERENCE
    noise: float = 0.1
    spammers: float = 0.1
    seed: int = 0
    #: Share of each category's rooms held out for scoring (never handed out).
    holdout: float = 0.3
    #: A learn job at least every this many labels (sooner early on, :func:`learn_gap`,
    #: and at every checkpoint).
    learn_every: int = 100
    #: Sessions labelling at once: each holds its reservation while the others label.
    concurrent: int = 5
    checkpoints: tuple[int, ...] = CHECKPOINTS


@dataclass(frozen=True)
class Scores:
    """A model's misclassification on the held-out rooms against one ground truth."""

    misclassification: float
    se: float
    #: Each held-out room's misclassification (None where its truth ties), room order fixed.
    per_room: tuple[float | None, ...]
    #: nDCG over each room's whole ranking, averaged over rooms.
    ndcg: float


@dataclass(frozen=True)
class CampaignPoint:
    """The current model after ``labels`` labels, scored on the held-out rooms against
    their crowd labels (``crowd``, as Table I) and against the crowd's noise-free
    preference (``truth``: a trajectory's true cost is its largest waypoint cost)."""

    labels: int
    model_version: int
    crowd: Scores
    truth: Scores


@dataclass
class CampaignResult:
    spec: CampaignSpec
    points: list[CampaignPoint] = field(default_factory=list)
    train_rooms: int = 0
    test_rooms: int = 0
    trajectories: int = 0
    #: Labels stored; trajectories labelled at least once when the campaign ended.
    stored: int = 0
    labelled_trajectories: int = 0
    learns: int = 0
    learn_seconds: float = 0.0
    seconds: float = 0.0


def split_rooms(rooms: Sequence[Room], holdout: float, seed: int) -> tuple[list[Room], list[Room]]:
    """(training, held-out) rooms: ``holdout`` of each category's rooms (at least one,
    never all) held out, drawn by ``seed``. ValueError if a category has one room."""
    if not rooms:
        raise ValueError(
            "no rooms with trajectories to play a campaign on: "
            "run `planit envs generate` and `planit trajectories sample` first"
        )
    rng = np.random.default_rng([seed, 16])
    train: list[Room] = []
    test: list[Room] = []
    for category in sorted({r.category for r in rooms}):
        mine = sorted((r for r in rooms if r.category == category), key=lambda r: r.id)
        if len(mine) < 2:
            raise ValueError(
                f"a campaign needs at least two {category} rooms (one to label, one to score)"
            )
        n_test = min(len(mine) - 1, max(1, round(holdout * len(mine))))
        order = rng.permutation(len(mine))
        test += [mine[i] for i in order[:n_test]]
        train += [mine[i] for i in order[n_test:]]
    return train, test


def load_world(session_factory: SessionFactory) -> list[Room]:
    """Every navigation room of a database with all its trajectories (labels not read)."""
    with session_factory() as session:
        specs = {
            e.id: EnvironmentSpec.model_validate(e.spec)
            for e in session.scalars(select(Environment).where(world.is_navigation()))
        }
        rooms = {env_id: Room(spec) for env_id, spec in specs.items()}
        for t in session.scalars(
            select(Trajectory).where(world.on_navigation()).order_by(Trajectory.id)
        ):
            waypoints = np.asarray(t.waypoints, dtype=float)
            rooms[t.environment_id].trajectories.append(
                Labelled(t.id, t.environment_id, waypoints, [])
            )
    return [r for r in rooms.values() if r.trajectories]


def _trajectory_row(t: Labelled) -> dict[str, object]:
    steps = np.diff(t.waypoints[:, :2], axis=0)
    length = float(np.hypot(steps[:, 0], steps[:, 1]).sum())
    duration = float(t.waypoints[-1, 3])
    return {
        "id": t.id,
        "environment_id": t.environment_id,
        "waypoints": t.waypoints.tolist(),
        "duration_s": duration,
        "length_m": length,
        "speed_mps": length / duration if duration > 0 else 0.0,
        "source": "campaign",
    }


def _video_row(t: Labelled, fps: float) -> dict[str, object]:
    """A video row for a file that is not there (the frame grid is all that is read)."""
    n_frames = int(float(t.waypoints[-1, 3]) * fps) + 1
    return {
        "trajectory_id": t.id,
        "path": f"videos/{t.id}.webm",
        "poster_path": None,
        "fps": fps,
        "duration_s": n_frames / fps,
        "n_frames": n_frames,
        "width": 160,
        "height": 120,
        "codec": "vp9",
        "size_bytes": 1,
        "sha256": "0" * 64,
    }


def scratch_settings(base: Settings, directory: Path, spec: CampaignSpec) -> Settings:
    """``base`` pointed at a database and media folder under ``directory``, under the
    campaign's policy (and informativeness method, if it names one).

    Room cost maps are not pre-drawn (``learn_publish_rooms`` 0): nobody looks at them.
    """
    method = {} if spec.method is None else {"crowd_active_method": spec.method}
    return base.model_copy(
        update={
            **method,
            "var_dir": directory,
            "database_url": f"sqlite:///{directory / 'campaign.db'}",
            "media_root": directory / "media",
            "datasets_dir": directory / "datasets",
            "crowd_assignment": spec.policy,
            "learn_publish_rooms": 0,
        }
    )


def build_database(factory: SessionFactory, rooms: Sequence[Room], fps: float) -> None:
    """The training rooms and their trajectories, each with a video row, in an empty database."""
    with transaction(factory) as session:
        session.add_all(
            Environment(
                id=r.id,
                category=EnvironmentCategory(r.category),
                name=r.spec.name,
                description="",
                spec=r.spec.model_dump(mode="json"),
                seed=None,
            )
            for r in rooms
        )
        session.flush()
        trajectories = [t for r in rooms for t in r.trajectories]
        for at in range(0, len(trajectories), 1000):
            batch = trajectories[at : at + 1000]
            session.execute(insert(Trajectory), [_trajectory_row(t) for t in batch])
            session.execute(insert(Video), [_video_row(t, fps) for t in batch])


class _Judges:
    """The simulated crowd: who they are, their thresholds, the true cost of each trajectory."""

    def __init__(self, rooms: Sequence[Room], spec: CampaignSpec, fps: float) -> None:
        prefer = get_preference(spec.preference)
        self.rng = np.random.default_rng([spec.seed, 1])
        self.fps = fps
        self.costs = {t.id: prefer(t.waypoints, r.spec) for r in rooms for t in r.trajectories}
        people = make_crowd(
            spec.annotators,
            noise=spec.noise,
            spammers=spec.spammers,
            rng=self.rng,
            prefix="campaign",
        )
        self.crowd = Crowd.judging(people, list(self.costs.values()))
        #: Each trajectory's true cost: its largest waypoint cost (one bad moment is bad).
        self.true_cost = {tid: float(np.max(c)) for tid, c in self.costs.items()}

    def segments(self, person: int, t: Labelled) -> list[Segment]:
        """What annotator ``person`` marks on trajectory ``t``."""
        return self.crowd.judge_one(
            person,
            t.waypoints,
            self.costs[t.id],
            duration_s=float(t.waypoints[-1, 3]),
            fps=self.fps,
            rng=self.rng,
        )

    def label_rooms(self, rooms: Sequence[Room], k: int) -> list[Room]:
        """``rooms`` with ``k`` labels per trajectory from random annotators (the test truth)."""
        out = []
        for room in rooms:
            labelled = []
            for t in room.trajectories:
                judged = self.crowd.label(
                    t.waypoints,
                    self.costs[t.id],
                    k=k,
                    duration_s=float(t.waypoints[-1, 3]),
                    fps=self.fps,
                    rng=self.rng,
                )
                labelled.append(
                    Labelled(t.id, t.environment_id, t.waypoints, [(p.id, s) for p, s in judged])
                )
            out.append(Room(room.spec, labelled))
        return out


def score_on(
    params: AffordanceParams, test: Sequence[Room], true_cost: Mapping[str, float]
) -> tuple[Scores, Scores]:
    """``params`` (trajectory cost ``max``) on the ``test`` rooms: against their labels'
    median scores, and against ``true_cost`` (by trajectory id, lower is better)."""
    scorers = Scorers(params, None, np.random.default_rng(0))
    costs = [scorers.costs(AGGREGATION, room) for room in test]
    by_labels = [[truth(t) for t in room.trajectories] for room in test]
    by_truth = [[-true_cost[t.id] for t in room.trajectories] for room in test]
    out = []
    for scores in (by_labels, by_truth):
        metrics = evaluate(list(zip(costs, scores, strict=True)))
        mis = metrics["misclassification"]
        out.append(Scores(mis.mean, mis.se, tuple(mis.values), metrics["ndcg@all"].mean))
    return out[0], out[1]


def run_campaign(
    rooms: Sequence[Room],
    base: Settings,
    spec: CampaignSpec,
    *,
    progress: Callable[[str], None] | None = None,
) -> CampaignResult:
    """Play the campaign ``spec`` over ``rooms`` (the module docstring); its learning curve."""
    started = time.perf_counter()
    say = progress or (lambda _m: None)
    train, test = split_rooms(rooms, spec.holdout, spec.seed)
    fps = base.video_fps
    judges = _Judges([*train, *test], spec, fps)
    test_labelled = judges.label_rooms(test, TEST_LABELS)
    by_id = {t.id: t for r in train for t in r.trajectories}
    result = CampaignResult(
        spec, train_rooms=len(train), test_rooms=len(test), trajectories=len(by_id)
    )
    with tempfile.TemporaryDirectory(prefix="planit-campaign-") as tmp:
        settings = scratch_settings(base, Path(tmp), spec)
        engine = build_engine(settings, name="planit-campaign")
        try:
            migrate.upgrade(engine)
            factory = build_session_factory(engine)
            build_database(factory, train, fps)
            _play(factory, settings, spec, judges, by_id, test_labelled, result, say)
        finally:
            engine.dispose()
    result.seconds = time.perf_counter() - started
    return result


def _play(
    factory: SessionFactory,
    settings: Settings,
    spec: CampaignSpec,
    judges: _Judges,
    by_id: dict[str, Labelled],
    test: Sequence[Room],
    result: CampaignResult,
    say: Callable[[str], None],
) -> None:
    # Its sessions have no client address, so the per-address cap never applies.
    policy = assignment.policy_of(settings)
    rng = np.random.default_rng([spec.seed, 2])
    arrivals = _arrivals(spec.annotators, rng)
    now = dt.datetime(2026, 1, 1, tzinfo=dt.UTC)
    in_flight: list[tuple[int, int]] = []  # (annotator index, labeling session id)
    labelled: set[str] = set()
    checkpoints = set(spec.checkpoints)
    limit = math.inf if spec.labels is None else spec.labels
    dry = 0  # sessions in a row that found nothing to take: the pool is exhausted
    last_learn = 0  # labels at the last learn
    while result.stored < limit and dry < spec.annotators:
        while len(in_flight) < spec.concurrent:
            person = next(arrivals)
            with transaction(factory) as session:
                labeling, _token = annotators.start_session(
                    session,
                    annotators.Arrival(AnnotatorSource.simulated, f"campaign-{person:04d}"),
                    n_tasks=settings.crowd_tasks_per_session,
                    now=now,
                )
                in_flight.append((person, labeling.id))
        # Every session in flight holds a task; the oldest labels it.
        tasks = {}
        with transaction(factory) as session:
            for person, labeling_id in list(in_flight):
                labeling = session.get_one(LabelingSession, labeling_id)
                task, position = assignment.hand_out(session, labeling, policy, now)
                if task is None:
                    in_flight.remove((person, labeling_id))
                    if position < labeling.n_tasks:
                        dry += 1  # nothing this annotator may take
                else:
                    tasks[labeling_id] = (task.id, task.trajectory_id)
        if not tasks:
            continue
        person, labeling_id = next(p for p in in_flight if p[1] in tasks)
        dry = 0
        task_id, trajectory_id = tasks[labeling_id]
        segments = judges.segments(person, by_id[trajectory_id])
        with transaction(factory) as session:
            labeling = session.get_one(LabelingSession, labeling_id)
            labels.submit_labels(
                session,
                labeling,
                client_submission_id=f"campaign-{labeling_id}-{task_id}",
                assignment_id=task_id,
                trajectory_id=trajectory_id,
                segments=segments,
                max_segments=settings.crowd_max_segments,
                now=now,
                source=LabelSource.crowd,
                fallback_fps=settings.video_fps,
            )
        in_flight.remove((person, labeling_id))
        in_flight.append((person, labeling_id))  # to the back of the queue
        result.stored += 1
        labelled.add(trajectory_id)
        now += dt.timedelta(seconds=SECONDS_PER_LABEL)
        at_checkpoint = result.stored in checkpoints
        if at_checkpoint or result.stored - last_learn >= learn_gap(last_learn, spec.learn_every):
            _learn(factory, settings, spec, result)
            last_learn = result.stored
        if at_checkpoint:
            _checkpoint(factory, test, judges.true_cost, result, say)
    if not result.points or result.points[-1].labels != result.stored:
        if last_learn != result.stored:
            _learn(factory, settings, spec, result)
        _checkpoint(factory, test, judges.true_cost, result, say)
    result.labelled_trajectories = len(labelled)


#: The fewest new labels that make the campaign learn again.
MIN_LEARN_GAP = 10


def learn_gap(labels_at_last_learn: int, learn_every: int) -> int:
    """New labels after which the campaign learns again: half the labels the last model
    saw, between :data:`MIN_LEARN_GAP` and ``learn_every``.

    The service relearns as soon as a label arrives (``PLANIT_LEARN_MIN_NEW_LABELS``
    1) and a fit takes longer as labels grow, so early models are refreshed often
    and later ones every ``learn_every``. With the checkpoints' own learns (which
    restart the count) the default campaign learns at 10, 20, 30, 45, 50, 75, 100,
    150, 200, 300, 400, 500, ... labels.
    """
    return max(MIN_LEARN_GAP, min(learn_every, labels_at_last_learn // 2))


def _arrivals(n: int, rng: np.random.Generator) -> _Cycle:
    return _Cycle(n, rng)


class _Cycle:
    """Annotators arriving: everyone once in a random order, then again in another."""

    def __init__(self, n: int, rng: np.random.Generator) -> None:
        self.n, self.rng, self.order = n, rng, list[int]()

    def __iter__(self) -> _Cycle:
        return self

    def __next__(self) -> int:
        if not self.order:
            self.order = [int(i) for i in self.rng.permutation(self.n)]
        return self.order.pop()


def _learn(
    factory: SessionFactory, settings: Settings, spec: CampaignSpec, result: CampaignResult
) -> None:
    """The learn job's fit and switch (what ``worker.handlers.learn`` runs), timed."""
    began = time.perf_counter()
    try:
        outcome = learning.prepare(factory, settings, seed=spec.seed)
    except learning.NothingToLearn:
        return  # no bad segment yet
    if outcome.effects is not None:
        with transaction(factory) as session:
            outcome.effects(session)
    result.learns += 1
    result.learn_seconds += time.perf_counter() - began


def _checkpoint(
    factory: SessionFactory,
    test: Sequence[Room],
    true_cost: Mapping[str, float],
    result: CampaignResult,
    say: Callable[[str], None],
) -> None:
    with factory() as session:
        version = learning.current_version(session)
        params = learning.current_params(session)
        if version is None or params is None:
            return
        version_id = version.id
    crowd, true = score_on(params, test, true_cost)
    result.points.append(CampaignPoint(result.stored, version_id, crowd, true))
    say(
        f"  {result.stored:5d} labels: misclassification {crowd.misclassification:.3f} "
        f"(se {crowd.se:.3f}) against the labels, {true.misclassification:.3f} "
        f"(se {true.se:.3f}) against the true preference; nDCG {crowd.ndcg:.3f} "
        f"(model {version_id}, {result.learns} learns)"
    )


def as_json(result: CampaignResult) -> dict[str, object]:
    """``result`` as a JSON document (the spec, the counts and the curve)."""
    return {
        "spec": dict(vars(result.spec)),
        "train_rooms": result.train_rooms,
        "test_rooms": result.test_rooms,
        "trajectories": result.trajectories,
        "stored": result.stored,
        "labelled_trajectories": result.labelled_trajectories,
        "learns": result.learns,
        "learn_seconds": round(result.learn_seconds, 2),
        "seconds": round(result.seconds, 2),
        "curve": [
            {
                "labels": p.labels,
                "model_version": p.model_version,
                "misclassification": p.crowd.misclassification,
                "misclassification_se": p.crowd.se,
                "ndcg": p.crowd.ndcg,
                "truth_misclassification": p.truth.misclassification,
                "truth_misclassification_se": p.truth.se,
            }
            for p in result.points
        ],
    }
