"""50 annotators at once against a real server: tasks balanced, every submission stored once."""

from __future__ import annotations

import threading
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import httpx
import pytest
from sqlalchemy import func, select

from app.db import SessionFactory
from app.models import Assignment, LabelSegment, LabelSubmission
from app.settings import Settings
from tests.crowd_fixtures import seed_trajectories
from tests.helpers import serving

pytestmark = pytest.mark.slow

N_ANNOTATORS = 50
N_TRAJECTORIES = 20  # x K = 3 gives 60 slots for 50 annotators


def test_fifty_annotators_at_once(settings: Settings, session_factory: SessionFactory) -> None:
    seed_trajectories(session_factory, N_TRAJECTORIES)
    crowd = settings.model_copy(
        update={
            "crowd_gold_rate": 0.0,
            "crowd_labels_per_trajectory": 3,
            "db_pool_size": 10,
            "rate_limits": False,  # 50 annotators from one address, as a load benchmark
        }
    )
    with serving(crowd) as base:
        arrive = threading.Barrier(N_ANNOTATORS)

        def take_task(i: int) -> tuple[dict[str, str], dict[str, Any]]:
            with httpx.Client(base_url=base, timeout=60) as client:
                arrive.wait()  # everyone asks for a task at the same moment
                started = client.post(
                    "/api/v1/crowd/sessions", json={"consent": True, "worker_id": f"crowd-{i:02d}"}
                )
                assert started.status_code == 201, started.text
                auth = {"Authorization": f"Bearer {started.json()['token']}"}
                task = client.get("/api/v1/crowd/progress", headers=auth).json()["task"]
                return auth, task

        with ThreadPoolExecutor(N_ANNOTATORS) as pool:
            tasks = list(pool.map(take_task, range(N_ANNOTATORS)))
        loads = Counter(task["trajectory_id"] for _, task in tasks)
        assert sum(loads.values()) == N_ANNOTATORS
        assert max(loads.values()) - min(loads.values()) <= 1
        assert len(loads) == N_TRAJECTORIES

        # Each annotator sends their labels twice at once, as a client retrying a slow request.
        submit = threading.Barrier(2 * N_ANNOTATORS)

        def send(job: tuple[int, int]) -> tuple[int, int, dict[str, Any]]:
            i, _copy = job
            auth, task = tasks[i]
            body = {
                "client_submission_id": f"crowd-{i:02d}-submission",
                "assignment_id": task["assignment_id"],
                "trajectory_id": task["trajectory_id"],
                "segments": [
                    {"start_s": 0.0, "end_s": 0.7, "label": "good"},
                    {"start_s": 0.7, "end_s": 1.4, "label": "bad"},
                ],
            }
            with httpx.Client(base_url=base, timeout=120) as client:
                submit.wait()
                response = client.post("/api/v1/labels", json=body, headers=auth)
            assert response.status_code == 201, response.text
            return i, response.json()["id"], response.json()

        jobs = [(i, copy) for i in range(N_ANNOTATORS) for copy in range(2)]
        with ThreadPoolExecutor(len(jobs)) as pool:
            answers = list(pool.map(send, jobs))

    by_annotator: dict[int, list[dict[str, Any]]] = {}
    for i, _, body in answers:
        by_annotator.setdefault(i, []).append(body)
    assert all(a == b for a, b in by_annotator.values()), "a retry got a different answer"
    with session_factory() as session:
        submissions = session.scalars(select(LabelSubmission)).all()
        n_segments = session.scalar(select(func.count()).select_from(LabelSegment))
        submitted = session.scalar(
            select(func.count()).select_from(Assignment).where(Assignment.submitted_at.is_not(None))
        )
    assert len(submissions) == N_ANNOTATORS
    assert len({s.annotator_id for s in submissions}) == N_ANNOTATORS
    assert len({s.assignment_id for s in submissions}) == N_ANNOTATORS
    assert n_segments == 2 * N_ANNOTATORS
    assert submitted == N_ANNOTATORS
