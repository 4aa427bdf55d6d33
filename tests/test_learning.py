"""Learning from labels: staleness, the learn job, versions, heatmaps, the API, end to end."""

from __future__ import annotations

import signal
import subprocess
import time
from collections.abc import Iterator, Mapping
from typing import Any

import cv2
import httpx
import numpy as np
import pytest
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.db import SessionFactory
from app.models import (
    Artefact,
    Environment,
    Job,
    JobStatus,
    LabelSource,
    LabelSubmission,
    ModelVersion,
    Trajectory,
)
from app.services import learning, simulation
from app.services.jobs import Outcome
from app.settings import Settings
from planit.affordance.features import instances_of
from planit.affordance.params import REFERENCE_PARAMS, params_from_json
from planit.crowd_sim import SimulatedAnnotator, judge, thresholds, waypoint_costs
from planit.world.spec import EnvironmentSpec
from planit.world.vocabulary import ActivityType
from tests.crowd_fixtures import seed_sampled_rooms
from tests.helpers import REPO_ROOT, planit_command, serving, settings_env
from worker.handlers import FOLLOW_UPS, HANDLERS
from worker.runner import JobContext, Worker

pytestmark = pytest.mark.slow


@pytest.fixture
def rooms(session_factory: SessionFactory) -> list[str]:
    return seed_sampled_rooms(session_factory)


@pytest.fixture
def learn_settings(settings: Settings) -> Settings:
    return settings.model_copy(update={"learn_delay_s": 0.2, "learn_restarts": 2})


def _count(factory: SessionFactory, model: type[object]) -> int:
    with factory() as session:
        return session.scalar(select(func.count()).select_from(model)) or 0


def test_simulated_crowd_then_learn_publishes_a_current_version(
    session_factory: SessionFactory, learn_settings: Settings, rooms: list[str]
) -> None:
    crowd = simulation.CrowdSpec(n_annotators=6, labels_per_trajectory=3, noise=0.1, seed=1)
    outcome = simulation.simulate_crowd(session_factory, learn_settings, crowd)
    assert outcome.stored == 3 * len(rooms)
    assert outcome.labels["bad"] > 0
    again = simulation.simulate_crowd(session_factory, learn_settings, crowd)
    assert (again.stored, again.replayed) == (0, 3 * len(rooms))  # nothing stored twice
    with session_factory() as session:
        sources = set(session.scalars(select(LabelSubmission.source)))
        learn_jobs = session.scalars(select(Job).where(Job.kind == "learn")).all()
    assert sources == {LabelSource.simulated}
    assert [j.status for j in learn_jobs] == [JobStatus.queued]  # one, however many labels

    summary = learning.learn(session_factory, learn_settings, job_id=learn_jobs[0].id)
    with session_factory() as session:
        version = session.scalars(select(ModelVersion)).one()
        artefacts = session.scalars(select(Artefact)).all()
    assert version.is_current
    assert version.published_at is not None
    assert version.n_labels == 3 * len(rooms)
    assert version.n_annotators == 6
    assert np.all(np.diff(version.log_likelihood_trace) >= -1e-9)
    kinds = sorted({a.kind for a in artefacts})
    assert kinds == ["activity_heatmap", "cost_map", "edge_curve"]
    # Six activities and each person's presence, three edges, four rooms.
    assert len(artefacts) == len(ActivityType) + 1 + 3 + 4
    for a in artefacts:
        image = cv2.imread(str(learn_settings.media_root / a.path))
        assert image is not None
        assert image.shape[0] > 100
    # A rerun of the same job changes nothing.
    assert learning.learn(session_factory, learn_settings, job_id=learn_jobs[0].id) == {
        "model_version": summary["model_version"],
        "already_current": True,
    }
    assert _count(session_factory, ModelVersion) == 1


def test_a_new_version_replaces_the_current_one(
    session_factory: SessionFactory, learn_settings: Settings, rooms: list[str]
) -> None:
    simulation.simulate_crowd(
        session_factory, learn_settings, simulation.CrowdSpec(n_annotators=4, seed=2)
    )
    first = learning.learn(session_factory, learn_settings)
    simulation.simulate_crowd(
        session_factory, learn_settings, simulation.CrowdSpec(n_annotators=4, seed=3)
    )
    second = learning.learn(session_factory, learn_settings)
    with session_factory() as session:
        current = session.scalars(select(ModelVersion).where(ModelVersion.is_current)).all()
    assert [v.id for v in current] == [second["model_version"]] != [first["model_version"]]


def test_labels_that_arrive_during_a_learn_get_the_next_one(
    session_factory: SessionFactory, learn_settings: Settings, rooms: list[str]
) -> None:
    settings = learn_settings.model_copy(update={"learn_delay_s": 0.0})
    simulation.simulate_crowd(
        session_factory, settings, simulation.CrowdSpec(n_annotators=4, seed=4)
    )
    queued_during: list[int] = []

    def learn_while_labels_arrive(ctx: JobContext) -> Mapping[str, Any] | Outcome:
        result = HANDLERS["learn"](ctx)
        # More labels while this job still runs: the singleton refuses a second learn now.
        simulation.simulate_crowd(
            session_factory, settings, simulation.CrowdSpec(n_annotators=4, seed=5)
        )
        with session_factory() as session:
            queued_during.append(_queued_learns(session))
        return result or {}

    worker = Worker(
        settings=settings,
        session_factory=session_factory,
        handlers={**HANDLERS, "learn": learn_while_labels_arrive},
        follow_ups=FOLLOW_UPS,
        kinds=["learn"],
    )
    assert worker.run(max_jobs=1) == 1
    assert _count(session_factory, ModelVersion) == 1
    assert queued_during == [0]
    with session_factory() as session:
        assert _queued_learns(session) == 1  # queued by the follow-up as the job finished
    # That one learns from everything; afterwards nothing is stale, nothing queued.
    plain = Worker(
        settings=settings,
        session_factory=session_factory,
        handlers=HANDLERS,
        follow_ups=FOLLOW_UPS,
        kinds=["learn"],
    )
    assert plain.run(max_jobs=1) == 1
    with session_factory() as session:
        assert _queued_learns(session) == 0
        current = session.scalars(select(ModelVersion).where(ModelVersion.is_current)).one()
        assert current.n_labels == 2 * 3 * len(rooms)


def _queued_learns(session: Session) -> int:
    return (
        session.scalar(
            select(func.count())
            .select_from(Job)
            .where(Job.kind == "learn", Job.status == JobStatus.queued)
        )
        or 0
    )


def test_no_labels_nothing_to_learn(
    session_factory: SessionFactory, learn_settings: Settings, rooms: list[str]
) -> None:
    with pytest.raises(learning.NothingToLearn, match="no bad-labelled segments"):
        learning.learn(session_factory, learn_settings)


@pytest.fixture
def worker_process(learn_settings: Settings) -> Iterator[subprocess.Popen[bytes]]:
    child = subprocess.Popen(
        planit_command("worker"),
        env=settings_env(learn_settings),
        cwd=REPO_ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    yield child
    child.send_signal(signal.SIGTERM)
    try:
        child.wait(timeout=30)
    except subprocess.TimeoutExpired:
        child.kill()
        child.wait()


def test_labels_through_the_api_produce_a_current_model_within_a_minute(
    session_factory: SessionFactory,
    learn_settings: Settings,
    rooms: list[str],
    worker_process: subprocess.Popen[bytes],
) -> None:
    with session_factory() as session:
        trajectories = {t.id: t for t in session.scalars(select(Trajectory))}
        specs = {e.id: e.spec for e in session.scalars(select(Environment))}
    instances = {k: instances_of(EnvironmentSpec.model_validate(v)) for k, v in specs.items()}
    costs = {
        tid: waypoint_costs(np.asarray(t.waypoints), instances[t.environment_id], REFERENCE_PARAMS)
        for tid, t in trajectories.items()
    }
    bad_above, good_below = thresholds(list(costs.values()))
    rng = np.random.default_rng(0)
    with serving(learn_settings.model_copy(update={"crowd_gold_rate": 0.0})) as base:
        began = time.monotonic()
        for i in range(6):
            person = SimulatedAnnotator(f"api-sim-{i}", noise=0.1)
            with httpx.Client(base_url=base, timeout=30) as client:
                started = client.post(
                    "/api/v1/crowd/sessions", json={"consent": True, "worker_id": person.id}
                )
                auth = {"Authorization": f"Bearer {started.json()['token']}"}
                while task := client.get("/api/v1/crowd/progress", headers=auth).json()["task"]:
                    traj = trajectories[task["trajectory_id"]]
                    segments = judge(
                        np.asarray(traj.waypoints),
                        costs[traj.id],
                        person,
                        bad_above=bad_above,
                        good_below=good_below,
                        duration_s=traj.duration_s,
                        fps=task["video"]["fps"],
                        rng=rng,
                    )
                    posted = client.post(
                        "/api/v1/labels",
                        headers=auth,
                        json={
                            "client_submission_id": f"api-sim-{i}-{task['assignment_id']}",
                            "assignment_id": task["assignment_id"],
                            "trajectory_id": traj.id,
                            "segments": [
                                {"start_s": s.start_s, "end_s": s.end_s, "label": s.label}
                                for s in segments
                            ],
                        },
                    )
                    assert posted.status_code == 201, posted.text
        deadline = began + 60
        latest = httpx.get(f"{base}/api/v1/models/latest")
        while latest.status_code == 404 and time.monotonic() < deadline:
            time.sleep(0.5)
            latest = httpx.get(f"{base}/api/v1/models/latest")
        waited = time.monotonic() - began
        assert latest.status_code == 200, f"no model within 60 s: {latest.text}"
        model = latest.json()
        print(f"labels posted and a model current after {waited:.1f} s")
        assert model["is_current"]
        assert model["parameters"]["schema_version"] == 1
        assert len(model["log_likelihood_trace"]) == model["n_iter"] + 1
        assert {h["kind"] for h in model["heatmaps"]} == {"activity_heatmap", "edge_curve"}
        assert model["room_cost_maps"]["count"] > 0
        picture = httpx.get(base + model["heatmaps"][0]["url"])
        assert picture.status_code == 200
        assert picture.headers["content-type"] == "image/png"
        assert httpx.get(f"{base}/api/v1/models/{model['id']}").json()["id"] == model["id"]
        assert httpx.get(f"{base}/api/v1/models/9999").status_code == 404


def test_an_exposure_learn_reads_every_labelled_waypoint(
    session_factory: SessionFactory, learn_settings: Settings, rooms: list[str]
) -> None:
    exposed = learn_settings.model_copy(update={"learn_exposure": True})
    crowd = simulation.CrowdSpec(n_annotators=6, labels_per_trajectory=3, noise=0.1, seed=1)
    simulation.simulate_crowd(session_factory, exposed, crowd)
    with session_factory() as session:
        data = learning.snapshot(session, 10, presence=True)
        seen = learning.labelled_waypoints(session, data.environment_ids)
        labels = dict(
            session.execute(
                select(LabelSubmission.trajectory_id, func.count()).group_by(
                    LabelSubmission.trajectory_id
                )
            ).all()
        )
        trajectories = session.scalars(
            select(Trajectory).where(Trajectory.id.in_(list(labels)))
        ).all()
    assert data.environment_ids
    assert len(seen) == len(data.rooms)
    for env_id, (xy, n) in zip(data.environment_ids, seen, strict=True):
        mine = [t for t in trajectories if t.environment_id == env_id]
        assert len(xy) == sum(len(t.waypoints) for t in mine)
        assert xy.shape[1] == 2
        assert sorted(set(n.tolist())) == sorted({float(labels[t.id]) for t in mine})
    learning.learn(session_factory, exposed)
    with session_factory() as session:
        version = session.scalars(select(ModelVersion)).one()
    params = params_from_json(version.parameters)
    assert params.exposure_normalised
    assert version.is_current
    assert version.learn_settings is not None
    assert version.learn_settings["learn_exposure"] is True
    assert np.all(np.diff(version.log_likelihood_trace) >= -1e-9)
