"""Learning from the crowd's labels: when to relearn, the fit, publishing, switching.

A new label makes the current model stale. :func:`request_relearn` runs in the
same transaction as the label and queues one ``learn`` job (a singleton,
delayed by ``learn_delay_s`` so a burst of labels makes one job); when that job
finishes, the worker asks again, so labels that arrived while it ran get their
own relearn.

:func:`learn` is the job: read a snapshot of every bad-labelled segment not
excluded, fit EM warm-started from the current model, insert the model version
(once per job), write its heatmaps under ``heatmaps/v<id>/``, and only then, in
one transaction, record the heatmaps and make the version current. The current
heatmaps are those of the current version, so they switch with it, atomically.
With ``learn_reliability_weights`` each waypoint weighs its annotator's
reliability (:func:`annotator_weights`), recorded in ``ModelVersionAnnotator.weight``.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import ColumnElement, delete, func, insert, select, update
from sqlalchemy.orm import Session

from app.db import SessionFactory, transaction
from app.models import (
    Annotator,
    Artefact,
    Environment,
    LabelSegment,
    LabelSubmission,
    ModelVersion,
    ModelVersionAnnotator,
    SegmentLabel,
    Trajectory,
    utcnow,
)
from app.services import (
    annotator_stats,
    informativeness,
    jobs,
    manipulation_learning,
    manipulation_pictures,
    room_maps,
    world,
)
from app.settings import Settings
from planit.affordance import exposure
from planit.affordance.em import EMConfig, FitResult, fit, training_set
from planit.affordance.em import NothingToLearn as NothingToLearn  # raised by learn()
from planit.affordance.features import Instances, instances_of
from planit.affordance.params import (
    SCHEMA_VERSION,
    AffordanceParams,
    params_from_json,
    params_to_json,
)
from planit.affordance.priors import Prior
from planit.affordance.training import segment_waypoints
from planit.reliability import DEFAULT_WEIGHT
from planit.world.geometry import polygon_area
from planit.world.spec import EnvironmentSpec

log = logging.getLogger("planit.learning")

HEATMAP_DIR = "heatmaps"


def current_version(session: Session) -> ModelVersion | None:
    return session.scalars(select(ModelVersion).where(ModelVersion.is_current)).one_or_none()


def current_params(session: Session) -> AffordanceParams | None:
    version = current_version(session)
    return None if version is None else params_from_json(version.parameters)


def new_labels_since_current(session: Session, *, at_most: int | None = None) -> int:
    """Learnable submissions no published model has learned from yet (``learned_in`` unset),
    counted up to ``at_most`` when given (so the count stops early).

    The mark is set, in the transaction that makes a version current, on exactly
    the submissions that version's snapshot took: a label that commits after a
    snapshot was read stays unmarked, whatever its id (PostgreSQL allocates ids
    at insert, not at commit).
    """
    new = (
        select(LabelSubmission.id)
        .join(Annotator, Annotator.id == LabelSubmission.annotator_id)
        .where(LabelSubmission.learned_in.is_(None), *learnable_submissions())
    )
    if at_most is not None:
        new = new.limit(at_most)
    return session.scalar(select(func.count()).select_from(new.subquery())) or 0


def request_relearn(session: Session, settings: Settings) -> int | None:
    """Queue a ``learn`` job if the current model is stale and none is queued or running.

    It runs with every label, so it is cheap: while a learn is queued or running
    (the worker asks again when it finishes) it is one look-up on the active-lock-key
    index, and otherwise it counts new labels only up to ``learn_min_new_labels``.
    """
    if jobs.active_job_id(session, "learn", {}) is not None:
        return None  # enqueue would find it too and queue nothing
    if new_labels_since_current(session, at_most=settings.learn_min_new_labels) < (
        settings.learn_min_new_labels
    ):
        return None
    run_after = utcnow() + dt.timedelta(seconds=settings.learn_delay_s)
    return jobs.enqueue(session, "learn", {}, run_after=run_after)


def learnable_submissions() -> list[ColumnElement[bool]]:
    """The filter on ``LabelSubmission`` (joined to ``Annotator``) of what learning uses:
    submissions no admin excluded, from annotators no admin banned."""
    return [LabelSubmission.excluded.is_(False), Annotator.banned_at.is_(None)]


@dataclass(frozen=True)
class Snapshot:
    """What one fit learns from."""

    rooms: list[tuple[np.ndarray, Instances]]
    #: Floor area of each room, m², for the background component.
    areas: list[float]
    n_labels: int
    n_annotators: int
    last_submission_id: int | None
    #: Annotator id -> how many of their label submissions the fit uses.
    labels_by_annotator: dict[int, int] = field(default_factory=dict)
    #: Per room (as ``rooms``), the annotator id of each waypoint (N_r,).
    waypoint_annotators: list[np.ndarray] = field(default_factory=list)
    #: Ids of every learnable submission the snapshot saw (marked ``learned_in`` on publish).
    submission_ids: tuple[int, ...] = ()
    #: The room of each entry of ``rooms``.
    environment_ids: tuple[str, ...] = ()
    #: Per room (as ``rooms``), every waypoint of its labelled trajectories (M_r, 2) and how
    #: many learnable labels saw it (M_r,): the exposure of :mod:`planit.affordance.exposure`.
    seen: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)


def snapshot(session: Session, k: int, *, presence: bool = False) -> Snapshot:
    """Every bad segment learning may use, as up to ``k`` waypoints each, grouped by room
    (with each person's presence instance too when ``presence``).

    Excluded submissions and banned annotators' labels stay in the database and
    are left out here (:func:`learnable_submissions`).
    """
    learnable = learnable_submissions()
    taken = session.execute(
        select(LabelSubmission.id, LabelSubmission.annotator_id)
        .join(Annotator, Annotator.id == LabelSubmission.annotator_id)
        .where(*learnable)
        .order_by(LabelSubmission.id)
    ).all()
    by_annotator: dict[int, int] = {}
    for _submission_id, annotator_id in taken:
        by_annotator[int(annotator_id)] = by_annotator.get(int(annotator_id), 0) + 1
    last_submission_id = taken[-1][0] if taken else None
    rows = session.execute(
        select(
            LabelSubmission.trajectory_id,
            LabelSegment.start_s,
            LabelSegment.end_s,
            LabelSubmission.annotator_id,
        )
        .join(LabelSegment, LabelSegment.submission_id == LabelSubmission.id)
        .join(Annotator, Annotator.id == LabelSubmission.annotator_id)
        # The navigation fit: a manipulation path's waypoints are not base poses.
        .where(*learnable, LabelSegment.label == SegmentLabel.bad, world.labels_on_navigation())
    ).all()
    trajectory_ids = {r.trajectory_id for r in rows}
    trajectories = {
        t.id: t
        for t in session.scalars(select(Trajectory).where(Trajectory.id.in_(trajectory_ids)))
    }
    env_ids = {t.environment_id for t in trajectories.values()}
    specs = {
        e.id: EnvironmentSpec.model_validate(e.spec)
        for e in session.scalars(select(Environment).where(Environment.id.in_(env_ids)))
    }
    points: dict[str, list[np.ndarray]] = {}
    owners: dict[str, list[np.ndarray]] = {}
    for trajectory_id, start_s, end_s, annotator_id in rows:
        traj = trajectories[trajectory_id]
        waypoints = np.asarray(traj.waypoints, dtype=float)
        part = segment_waypoints(waypoints, start_s, end_s, k)
        points.setdefault(traj.environment_id, []).append(part)
        owners.setdefault(traj.environment_id, []).append(np.full(len(part), annotator_id))
    ordered = sorted(points.items())
    rooms = [
        (np.concatenate(parts), instances_of(specs[env_id], presence=presence))
        for env_id, parts in ordered
    ]
    areas = [polygon_area(specs[env_id].room.polygon) for env_id, _ in ordered]
    return Snapshot(
        rooms,
        areas,
        sum(by_annotator.values()),
        len(by_annotator),
        last_submission_id,
        by_annotator,
        [np.concatenate(owners[env_id]) for env_id, _ in ordered],
        tuple(int(submission_id) for submission_id, _ in taken),
        tuple(env_id for env_id, _ in ordered),
    )


def labelled_waypoints(
    session: Session, environment_ids: Sequence[str], weights: dict[int, float] | None = None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per room, every waypoint (M, 2) of its trajectories that learnable labels saw, with how
    many did (M,), or the sum of their annotators' ``weights``: where the crowd watched the
    robot go, marked or not (the exposure of :mod:`planit.affordance.exposure`)."""
    counts = session.execute(
        select(LabelSubmission.trajectory_id, LabelSubmission.annotator_id, func.count())
        .join(Annotator, Annotator.id == LabelSubmission.annotator_id)
        .join(Trajectory, Trajectory.id == LabelSubmission.trajectory_id)
        .where(*learnable_submissions(), Trajectory.environment_id.in_(environment_ids))
        .group_by(LabelSubmission.trajectory_id, LabelSubmission.annotator_id)
    ).all()
    saw: dict[str, float] = {}
    for trajectory_id, annotator_id, n in counts:
        weight = 1.0 if weights is None else weights.get(int(annotator_id), DEFAULT_WEIGHT)
        saw[trajectory_id] = saw.get(trajectory_id, 0.0) + weight * int(n)
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for t in session.scalars(select(Trajectory).where(Trajectory.id.in_(list(saw)))):
        xy = np.asarray(t.waypoints, dtype=float)[:, :2]
        parts.setdefault(t.environment_id, []).append((xy, np.full(len(xy), saw[t.id])))
    return [
        (
            np.concatenate([xy for xy, _ in parts[env_id]]),
            np.concatenate([n for _, n in parts[env_id]]).astype(float),
        )
        for env_id in environment_ids
    ]


def annotator_weights(session: Session, settings: Settings) -> dict[int, float] | None:
    """With ``learn_reliability_weights``, each learnable annotator's weight
    (:func:`app.services.annotator_stats.learning_weights` over the learnable
    submissions: gold agreement, else agreement with the others, else 0.5); else None."""
    if not settings.learn_reliability_weights:
        return None
    return annotator_stats.learning_weights(session, learnable_submissions())


def waypoint_weights(data: Snapshot, weights: dict[int, float] | None) -> list[np.ndarray] | None:
    """Per room of ``data``, each waypoint's annotator's weight (None: unweighted)."""
    if weights is None:
        return None
    return [
        np.array([weights.get(int(a), DEFAULT_WEIGHT) for a in owners], dtype=float)
        for owners in data.waypoint_annotators
    ]


def learn_settings(settings: Settings) -> dict[str, Any]:
    """The PLANIT_LEARN_* settings a fit runs with, as recorded on its model version."""
    return {
        name: getattr(settings, name)
        for name in type(settings).model_fields
        if name.startswith("learn_")
    }


def _write_png(image: np.ndarray, path: Path) -> tuple[int, str]:
    from planit.world.draw import write_png

    write_png(image, path)
    data = path.read_bytes()
    return len(data), hashlib.sha256(data).hexdigest()


def publish_heatmaps(
    session_factory: SessionFactory, settings: Settings, version_id: int, params: AffordanceParams
) -> list[Artefact]:
    """Write the version's pictures under the media root; the rows to record them by.

    Every activity heatmap and edge curve, and the cost maps of at most
    ``learn_publish_rooms`` rooms (:func:`app.services.room_maps.rooms_to_publish`);
    the other rooms' maps are drawn on demand (:func:`app.services.room_maps.ensure_cost_map`).
    """
    from planit.affordance import heatmaps
    from planit.affordance.params import AT_A_DISTANCE, TYPES

    base = Path(HEATMAP_DIR) / f"v{version_id}"
    out: list[Artefact] = []

    def record(kind: str, key: str, image: np.ndarray) -> None:
        relative = base / f"{kind}-{key}.png"
        size, sha = _write_png(image, settings.media_root / relative)
        out.append(
            Artefact(
                model_version_id=version_id,
                kind=kind,
                key=key,
                path=relative.as_posix(),
                media_type="image/png",
                size_bytes=size,
                sha256=sha,
            )
        )

    for i in params.components:
        record("activity_heatmap", TYPES[i].value, heatmaps.activity_heatmap(params, i))
        if AT_A_DISTANCE[i]:
            record("edge_curve", TYPES[i].value, heatmaps.edge_curve(params, i))
    with session_factory() as session:
        chosen = room_maps.rooms_to_publish(session, settings.learn_publish_rooms)
        rooms = session.execute(
            select(Environment.id, Environment.spec).where(Environment.id.in_(chosen))
        ).all()
    # The other rooms' maps are drawn on first request (app.services.room_maps).
    for env_id, spec_doc in sorted(rooms):
        out.append(room_maps.draw_cost_map(settings, version_id, params, env_id, spec_doc))
    return out


def learn(
    session_factory: SessionFactory, settings: Settings, *, job_id: int | None = None, seed: int = 0
) -> dict[str, Any]:
    """Fit, store, publish and switch to a new model version; a summary of what happened.

    :func:`prepare` and then its switch in one transaction (``planit learn``;
    the worker runs the switch in the transaction that completes the job).
    """
    outcome = prepare(session_factory, settings, job_id=job_id, seed=seed)
    if outcome.effects is not None:
        with transaction(session_factory) as session:
            outcome.effects(session)
    return dict(outcome.result)


def prepare(
    session_factory: SessionFactory, settings: Settings, *, job_id: int | None = None, seed: int = 0
) -> jobs.Outcome:
    """Fit and store a model version and write its heatmaps; the switch is left to the caller.

    Returns the summary and, as its effects, the switch: record the heatmaps,
    make the version current, mark the submissions its snapshot took
    (``learned_in``). Idempotent per job: a rerun of a job whose version is
    current has no effects; one whose version exists but was not yet published
    publishes it (without marks: its snapshot is gone, so those labels count as
    new and the next learn marks them; one relearn too many, never one too few).
    """
    taken: tuple[int, ...] = ()
    with transaction(session_factory) as session:
        if session.get_bind().dialect.name == "postgresql":
            # Every statement of the snapshot sees the same committed labels (on SQLite,
            # BEGIN IMMEDIATE already excludes writers), so "what it took" is exact.
            session.connection(execution_options={"isolation_level": "REPEATABLE READ"})
        version = None
        if job_id is not None:
            version = session.scalars(
                select(ModelVersion).where(ModelVersion.job_id == job_id)
            ).one_or_none()
            if version is not None and version.is_current:
                return jobs.Outcome({"model_version": version.id, "already_current": True})
        data = snapshot(
            session, settings.learn_waypoints_per_segment, presence=settings.learn_presence
        )
        manipulation_data = manipulation_learning.snapshot(
            session,
            settings.learn_waypoints_per_segment,
            learnable_submissions(),
            with_exposure=settings.learn_exposure,
        )
        warm = current_params(session)
        weights = annotator_weights(session, settings)
        if settings.learn_exposure:
            seen = labelled_waypoints(session, data.environment_ids, weights)
            data = replace(data, seen=seen)
    if version is None:
        if not data.rooms:
            raise NothingToLearn("no bad-labelled segments yet: label some videos first")
        training = training_set(
            data.rooms, areas=data.areas, weights=waypoint_weights(data, weights)
        )
        result = fit(training, np.random.default_rng(seed), em_config(settings), init=warm)
        if settings.learn_exposure:
            result = refit_on_exposure(data, result, settings, waypoint_weights(data, weights))
        parameters = params_to_json(result.params)
        if manipulation_data is not None:
            parameters[manipulation_learning.KEY] = manipulation_learning.document(
                manipulation_data, seed
            )
        with transaction(session_factory) as session:
            version = ModelVersion(
                job_id=job_id,
                schema_version=SCHEMA_VERSION,
                parameters=parameters,
                log_likelihood_trace=result.trace,
                n_iter=result.n_iter,
                converged=result.converged,
                n_labels=data.n_labels,
                n_waypoints=result.n_waypoints,
                n_annotators=data.n_annotators,
                last_submission_id=data.last_submission_id,
                fit_seconds=result.seconds,
                learn_settings=learn_settings(settings),
            )
            session.add(version)
            session.flush()
            session.add_all(
                ModelVersionAnnotator(
                    model_version_id=version.id,
                    annotator_id=annotator_id,
                    n_labels=n,
                    weight=1.0 if weights is None else weights.get(annotator_id, DEFAULT_WEIGHT),
                )
                for annotator_id, n in sorted(data.labels_by_annotator.items())
            )
            session.flush()
        taken = data.submission_ids
        log.info(
            "model version %d: %d waypoints from %d labels, %d iterations, %.2fs",
            version.id,
            result.n_waypoints,
            data.n_labels,
            result.n_iter,
            result.seconds,
        )
    params = params_from_json(version.parameters)
    artefacts = publish_heatmaps(session_factory, settings, version.id, params)
    artefacts += manipulation_pictures.publish_clouds(settings, version.id, version.parameters)
    rows = [_artefact_row(a) for a in artefacts]
    version_id = version.id
    scores = None
    if settings.crowd_assignment == "active":
        scores = score(session_factory, settings, params, data, weights, seed)
        log.info(
            "model version %d: informativeness of %d trajectories (%s) in %.2fs",
            version_id,
            len(scores.by_trajectory),
            settings.crowd_active_method,
            scores.seconds,
        )

    def switch(session: Session) -> None:
        make_current(session, version_id, rows, taken)
        # With the version, so the bands always belong to the current model.
        if scores is not None:
            informativeness.store_scores(
                session, version_id, scores.by_trajectory, settings.crowd_active_bands
            )
        else:
            informativeness.clear_scores(session)

    summary: dict[str, Any] = {
        "model_version": version.id,
        "n_iter": version.n_iter,
        "converged": version.converged,
        "n_labels": version.n_labels,
        "n_waypoints": version.n_waypoints,
        "heatmaps": len(artefacts),
    }
    if scores is not None:
        summary["scored"] = len(scores.by_trajectory)
        summary["scoring_seconds"] = round(scores.seconds, 3)
    return jobs.Outcome(summary, switch)


def refit_on_exposure(
    data: Snapshot,
    mixture: FitResult,
    settings: Settings,
    weights: Sequence[np.ndarray] | None = None,
) -> FitResult:
    """The exposure-normalised EM (:mod:`planit.affordance.exposure`) from the paper's
    mixture's fit ``mixture`` of the same labels (each room's bad waypoints weighted by
    ``weights`` when given); its seconds include the mixture's."""
    rooms = [
        exposure.ExposureRoom(bad[:, :2], xy, n, instances, None if weights is None else weights[i])
        for i, ((bad, instances), (xy, n)) in enumerate(zip(data.rooms, data.seen, strict=True))
    ]
    result = exposure.fit(exposure.exposure_set(rooms), mixture.params, em_config(settings))
    return replace(result, seconds=result.seconds + mixture.seconds)


def em_config(settings: Settings) -> EMConfig:
    """The EM settings of a fit (PLANIT_LEARN_*)."""
    return EMConfig(
        n_restarts=settings.learn_restarts,
        max_iter=settings.learn_max_iter,
        background=settings.learn_background,
        corridor=settings.learn_corridor,
        planar_distance=settings.learn_planar_distance,
        prior=Prior(settings.learn_prior_strength),
    )


def score(
    session_factory: SessionFactory,
    settings: Settings,
    params: AffordanceParams,
    data: Snapshot,
    weights: dict[int, float] | None,
    seed: int,
) -> informativeness.Scores:
    """Every candidate trajectory's informativeness under ``params``, fitted to ``data``
    (:func:`app.services.informativeness.score_trajectories`; no transaction held)."""
    training = informativeness.Training(
        data.rooms, data.areas, data.environment_ids, waypoint_weights(data, weights)
    )
    return informativeness.score_trajectories(
        session_factory, settings, params, training, em_config(settings), seed=seed
    )


#: Submission ids per ``UPDATE … WHERE id IN (…)`` when marking them learned.
MARK_CHUNK = 500


def make_current(
    session: Session,
    version_id: int,
    artefacts: Sequence[Mapping[str, Any]],
    taken: Sequence[int],
) -> None:
    """Record a version's heatmaps (rows of ``artefacts``), make it the current one, and mark
    the submissions ``taken`` by its snapshot as learned in it (those not marked before).

    Idempotent: a second run in a new transaction writes the same rows.
    """
    session.execute(delete(Artefact).where(Artefact.model_version_id == version_id))
    if artefacts:
        session.execute(insert(Artefact), [dict(a) for a in artefacts])
    session.execute(update(ModelVersion).where(ModelVersion.is_current).values(is_current=False))
    session.flush()
    session.execute(
        update(ModelVersion)
        .where(ModelVersion.id == version_id)
        .values(is_current=True, published_at=utcnow())
    )
    for start in range(0, len(taken), MARK_CHUNK):
        session.execute(
            update(LabelSubmission)
            .where(
                LabelSubmission.id.in_(list(taken[start : start + MARK_CHUNK])),
                LabelSubmission.learned_in.is_(None),
            )
            .values(learned_in=version_id)
            .execution_options(synchronize_session=False)
        )
    session.flush()


def _artefact_row(artefact: Artefact) -> dict[str, Any]:
    return {
        "model_version_id": artefact.model_version_id,
        "kind": artefact.kind,
        "key": artefact.key,
        "path": artefact.path,
        "media_type": artefact.media_type,
        "size_bytes": artefact.size_bytes,
        "sha256": artefact.sha256,
    }
