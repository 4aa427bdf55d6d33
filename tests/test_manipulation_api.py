"""The manipulation model in the learn job and ``POST /api/v1/manipulation/cost``.

The learn job fits the pair model on the bad segments of manipulation videos
(labelled here by the simulated manipulation crowd through the labels
service) and keeps it in the version's parameters; the route scores a scene
and a held-object path with it, with the library's numbers, and refuses
unbounded or malformed input with a 422 naming the field.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select

from app.db import SessionFactory, transaction
from app.models import Artefact, LabelSubmission, ModelVersion, Trajectory
from app.services import learning, manipulation, manipulation_learning, simulation
from app.services.manipulation_learning import KEY, version_pair_params
from app.services.manipulation_pictures import CLOUD_KIND
from app.services.manipulation_sim import ManipulationCrowdSpec, simulate_manipulation_crowd
from app.settings import Settings
from planit.manipulation import exposure
from planit.manipulation.model import cost, instances_of
from planit.manipulation.params import HELD_ATTRIBUTES, N_PAIRS
from tests.crowd_fixtures import seed_sampled_rooms
from tests.manipulation_fixtures import reachable_carry, reachable_scene, straight_path
from tests.research_fixtures import research_app

pytestmark = pytest.mark.slow


def _carries() -> list[Any]:
    """Carries over the table of the knife scene, some passing the seated person's head."""
    return [
        reachable_carry(2.0),
        straight_path((0.7, -0.3, 1.0), (1.25, 0.2, 1.2), (1.0, 0.0, 0.0), n=21),
        straight_path((1.25, 0.2, 1.2), (0.7, 0.4, 0.9), (0.0, 1.0, 0.0), n=21),
        straight_path((0.6, 0.3, 0.9), (1.2, -0.4, 1.0), (0.0, -1.0, 0.0), n=21),
    ]


@pytest.fixture
def learned(session_factory: SessionFactory, settings: Settings) -> int:
    """Navigation rooms and two knife scenes, labelled by simulated crowds, then learned."""
    seed_sampled_rooms(session_factory, per_category=1, per_room=3)
    with transaction(session_factory) as session:
        for i in range(2):
            scene = reachable_scene("knife", scene_id=f"knife-{i}")
            manipulation.add_scene(session, scene, seed=None)
            manipulation.add_paths(session, scene.id, _carries(), seed=None)
    simulation.simulate_crowd(
        session_factory, settings, simulation.CrowdSpec(n_annotators=5, labels_per_trajectory=3)
    )
    simulate_manipulation_crowd(
        session_factory,
        settings,
        ManipulationCrowdSpec(n_annotators=6, labels_per_path=4, noise=0.0),
    )
    summary = learning.learn(session_factory, settings)
    return int(summary["model_version"])


def test_the_learn_job_keeps_the_manipulation_model_in_the_version(
    session_factory: SessionFactory, learned: int
) -> None:
    with session_factory() as session:
        version = session.get_one(ModelVersion, learned)
        doc = version.parameters[KEY]
        params = version_pair_params(version.parameters)
        # The navigation model beside it is read as before.
        assert learning.current_params(session) is not None
    assert params is not None
    assert params.volume is True
    assert doc["exposure_normalised"] is True  # PLANIT_LEARN_EXPOSURE's default
    assert doc["n_labels"] > 0
    assert doc["n_waypoints"] > 0
    assert len(doc["pairs"]) == N_PAIRS
    assert math.isclose(float(params.eta.sum()), 1.0, rel_tol=1e-9)
    trace = doc["log_likelihood_trace"]
    assert all(b >= a - 1e-9 for a, b in itertools.pairwise(trace))


def test_the_exposure_counts_every_held_pose_once_per_learnable_label(
    session_factory: SessionFactory, settings: Settings, learned: int
) -> None:
    k = settings.learn_waypoints_per_segment
    with transaction(session_factory) as session:  # an admin excludes one label of knife-1
        first = session.scalars(
            select(LabelSubmission)
            .join(Trajectory, Trajectory.id == LabelSubmission.trajectory_id)
            .where(Trajectory.environment_id == "knife-1")
            .order_by(LabelSubmission.id)
        ).first()
        assert first is not None
        first.excluded = True
    with session_factory() as session:
        data = manipulation_learning.snapshot(
            session, k, learning.learnable_submissions(), with_exposure=True
        )
        without = manipulation_learning.snapshot(session, k, learning.learnable_submissions())
        # By hand: each scene's paths in id order, each pose weighted by its path's
        # learnable labels, every EXPOSURE_STRIDE-th pose of the scene in a row.
        expected = {}
        for scene_id in ("knife-0", "knife-1"):
            paths = session.scalars(
                select(Trajectory)
                .where(Trajectory.environment_id == scene_id)
                .order_by(Trajectory.id)
            ).all()
            weights = [
                np.full(len(t.waypoints), float(len(session.scalars(
                    select(LabelSubmission.id).where(
                        LabelSubmission.trajectory_id == t.id,
                        LabelSubmission.excluded.is_(False),
                    )
                ).all())))
                for t in paths
            ]  # fmt: skip
            expected[scene_id] = float(np.concatenate(weights)[:: exposure.EXPOSURE_STRIDE].sum())
    assert expected["knife-0"] != expected["knife-1"]  # so the scenes' order is tested
    assert data is not None
    assert data.seen is not None
    assert set(data.scene_ids) == {"knife-0", "knife-1"}
    got = np.exp(data.seen.log_scene_weight)
    assert got == pytest.approx([expected[s] for s in data.scene_ids])
    assert without is not None
    assert without.seen is None


def test_the_learn_job_draws_the_reference_heat_clouds(
    session_factory: SessionFactory, settings: Settings, learned: int
) -> None:
    """One heat cloud per held attribute, stored with the version like its heatmaps."""
    with session_factory() as session:
        clouds = session.scalars(
            select(Artefact)
            .where(Artefact.model_version_id == learned, Artefact.kind == CLOUD_KIND)
            .order_by(Artefact.id)
        ).all()
        assert sorted(a.key for a in clouds) == sorted(h.value for h in HELD_ATTRIBUTES)
        for a in clouds:
            assert (settings.media_root / a.path).stat().st_size == a.size_bytes


@pytest.fixture
def client(settings: Settings, learned: int) -> Iterator[TestClient]:
    with TestClient(research_app(settings)) as test_client:
        yield test_client


def _body(path: Any | None = None) -> dict[str, Any]:
    return {
        "scene": reachable_scene("knife", scene_id="inline").model_dump(mode="json"),
        "path": (path or _carries()[1]).model_dump(mode="json"),
    }


def test_the_cost_route_gives_the_library_numbers(
    client: TestClient, session_factory: SessionFactory, learned: int
) -> None:
    response = client.post("/api/v1/manipulation/cost", json=_body())
    assert response.status_code == 200, response.text
    out = response.json()
    with session_factory() as session:
        version = session.get_one(ModelVersion, learned)
        params = version_pair_params(version.parameters)
    assert params is not None
    path = _carries()[1]
    positions, axes, _ = path.arrays()
    scene = reachable_scene("knife", scene_id="inline")
    want = cost(positions, axes, instances_of(scene), params)
    got = np.array([w["cost"] for w in out["waypoints"]])
    np.testing.assert_allclose(got, want, rtol=1e-9)
    assert out["model_version"] == learned
    assert out["scene_id"] == "inline"
    assert out["cost_max"] == pytest.approx(want.max())
    assert out["cost_mean"] == pytest.approx(want.mean())
    # A knife carries only "sharp": every contributing pair is sharp-something.
    assert {w["pair"].split("-")[0] for w in out["waypoints"]} == {"sharp"}
    assert {w["owner"] for w in out["waypoints"]} <= {"laptop", "p"}


def _long_path(n: int) -> dict[str, Any]:
    return {
        "positions": [[0.8, 0.0, 1.0]] * n,
        "axes": [[1.0, 0.0, 0.0]] * n,
        "times": [i / 10 for i in range(n)],
    }


@pytest.mark.parametrize(
    ("change", "field", "needle"),
    [
        (lambda b: b["path"].update(_long_path(2001)), "path", "at most 2000"),
        (
            lambda b: b["path"].update(times=[0.0] + [0.0] * 20),
            "path",
            "times: must start at 0 and increase",
        ),
        (
            lambda b: b["path"]["positions"].__setitem__(0, [1e6, 0.0, 1.0]),
            "path",
            "within ±50 m",
        ),
        (
            lambda b: b["scene"].__setitem__(
                "people",
                [
                    {"id": f"p{i}", "posture": "seated", "position": [2.0 + i, 0.0]}
                    for i in range(7)
                ],
            ),
            "scene",
            "at most 6 people",
        ),
        (lambda b: b.update(model_version=0), "model_version", ""),
        (lambda b: b.update(extra=1), "extra", ""),
    ],
)
def test_hostile_bodies_get_422_naming_the_field(
    client: TestClient, change: Any, field: str, needle: str
) -> None:
    body = _body()
    change(body)
    response = client.post("/api/v1/manipulation/cost", json=body)
    assert response.status_code == 422, response.text
    detail = response.json()["detail"]
    assert detail.startswith(field), detail
    assert needle in detail


def test_a_version_without_a_manipulation_model_is_404(
    client: TestClient, session_factory: SessionFactory, learned: int
) -> None:
    with transaction(session_factory) as session:
        version = session.get_one(ModelVersion, learned)
        version.parameters = {k: v for k, v in version.parameters.items() if k != KEY}
    response = client.post("/api/v1/manipulation/cost", json=_body())
    assert response.status_code == 404
    assert "no manipulation model" in response.json()["detail"]
    missing = client.post("/api/v1/manipulation/cost", json={**_body(), "model_version": 999})
    assert missing.status_code == 404


def test_closed_reads_need_a_key(settings: Settings, learned: int) -> None:
    closed = settings.model_copy(update={"api_reads_open": False})
    with TestClient(research_app(closed)) as test_client:
        response = test_client.post("/api/v1/manipulation/cost", json=_body())
    assert response.status_code == 401
