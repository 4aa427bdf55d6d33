"""``POST /api/v1/plan`` through the real app: the library's plans, keys, the explorer's
grant, and errors that name what to change."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.db import SessionFactory, transaction
from app.main import create_app
from app.services import api_keys, world
from app.services.page_grants import GRANT_COOKIE, GRANT_TTL_S, issue_grant, verify_grant
from app.settings import Settings
from planit.affordance.params import params_from_json, params_to_json
from planit.dataset import EnvironmentRecord
from planit.planning.preference import plan
from tests.planning_fixtures import (
    GOAL,
    START,
    WATCHING_ROOM,
    WEIGHT,
    crosses_line_of_sight,
    learned,
    true_cost,
    watching_room,
)
from tests.research_fixtures import store_model

pytestmark = pytest.mark.slow  # the learned model takes ~10 s once per session


@pytest.fixture
def key(session_factory: SessionFactory) -> str:
    with transaction(session_factory) as session:
        return api_keys.create(session, "planner").plaintext


@pytest.fixture
def client(settings: Settings, session_factory: SessionFactory) -> Iterator[TestClient]:
    store_model(session_factory, learned())
    with TestClient(create_app(settings)) as test_client:
        yield test_client


def body(**extra: Any) -> dict[str, Any]:
    return {"environment": WATCHING_ROOM, "start": list(START), "goal": list(GOAL), **extra}


def test_the_api_plans_what_the_library_plans(client: TestClient, key: str) -> None:
    auth = {"Authorization": f"Bearer {key}"}
    served = {}
    for planner in ("shortest", "grid"):
        response = client.post(
            "/api/v1/plan", json=body(planner=planner, weight=WEIGHT), headers=auth
        )
        assert response.status_code == 200, response.text
        served[planner] = response.json()
    model = params_from_json(params_to_json(learned()))  # as the server reads it back
    ours = plan(watching_room(), model, START, GOAL, planner="grid", weight=WEIGHT)
    grid = served["grid"]
    assert grid["cost"] == pytest.approx(ours.cost, rel=1e-9)
    assert np.allclose(np.array(grid["path"]), ours.path)
    assert grid["model_version"] == 1
    assert crosses_line_of_sight(np.array(served["shortest"]["path"]), watching_room())
    # As the crowd judges it (tests/test_preference_planning.py says why not "never crosses").
    shortest = true_cost(np.array(served["shortest"]["path"]), watching_room())
    assert true_cost(np.array(grid["path"]), watching_room()) <= 0.5 * shortest
    assert grid["cost"] < served["shortest"]["cost"]


def test_planning_needs_a_key_or_the_explorers_grant(
    client: TestClient, session_factory: SessionFactory, settings: Settings
) -> None:
    spec = watching_room()
    with transaction(session_factory) as session:
        world.add_environments(
            session, [EnvironmentRecord(id=spec.id, description="", seed=None, spec=spec)]
        )
    stored = {"environment_id": spec.id, "start": list(START), "goal": list(GOAL)}
    quick = {**stored, "planner": "shortest"}
    response = client.post("/api/v1/plan", json=quick)
    assert response.status_code == 401
    assert "planit keys create" in response.json()["detail"]
    page = client.get("/explore")
    assert page.status_code == 200
    assert GRANT_COOKIE in page.cookies
    # The grant cookie is scoped to the plan route and sent back there.
    assert client.post("/api/v1/plan", json=quick).status_code == 200
    assert client.post("/api/v1/plan", json={**stored, "planner": "grid"}).status_code == 200
    # …for what the page asks, not as a free key.
    for more in (
        {**stored, "planner": "rrtstar"},
        {**stored, "planner": "grid", "resolution": 0.02},
        body(planner="shortest"),  # an inline room
    ):
        refused = client.post("/api/v1/plan", json=more)
        assert refused.status_code == 403, more
        assert "API key" in refused.json()["detail"]
    client.cookies.clear()
    assert client.post("/api/v1/plan", json=quick).status_code == 401
    secret = settings.resolved_secret_key()
    now = time.time()
    genuine = issue_grant(secret, now)
    forged = genuine[: -len("0000")] + ("0000" if not genuine.endswith("0000") else "1111")
    expired = issue_grant(secret, now - GRANT_TTL_S - 60)
    for token in (forged, expired, "x" * 500):
        client.cookies.set(GRANT_COOKIE, token)
        assert client.post("/api/v1/plan", json=quick).status_code == 401, token
    client.cookies.clear()
    for raw in ("1.a.\u00e9\u00e9", "\u00b2.a.b"):  # bytes a browser could send: 401, not 500
        cookie = f"{GRANT_COOKIE}={raw}".encode()
        response = client.post("/api/v1/plan", json=quick, headers={b"Cookie": cookie})
        assert response.status_code == 401, raw
    client.cookies.set(GRANT_COOKIE, genuine)
    assert client.post("/api/v1/plan", json=quick).status_code == 200


def test_the_grant_verifies_only_its_own_tokens() -> None:
    now = 1_800_000_000.0
    token = issue_grant("secret", now)
    assert verify_grant("secret", token, now + 10) is not None
    assert verify_grant("other secret", token, now + 10) is None
    assert verify_grant("secret", token, now + GRANT_TTL_S + 1) is None
    assert verify_grant("secret", token, now - 5) is None  # from the future
    for junk in ("", "1.a.\u00e9", "\u00b2.a.b", "no dots", None):
        assert verify_grant("secret", junk, now) is None


@pytest.mark.parametrize(
    ("change", "status", "field"),
    [
        ({"start": [3.6, 2.5]}, 422, "start"),  # on the watcher
        ({"goal": [-1.0, 2.0]}, 422, "goal"),  # outside the room
        ({"weight": -1}, 422, "weight"),
        ({"time_limit_s": 60}, 422, "time_limit_s"),
        ({"planner": "astar"}, 422, "planner"),
        ({"model_version": 99}, 404, None),
    ],
)
def test_bad_plans_say_what_to_change(
    client: TestClient, key: str, change: dict[str, Any], status: int, field: str | None
) -> None:
    response = client.post(
        "/api/v1/plan", json=body(**change), headers={"Authorization": f"Bearer {key}"}
    )
    assert response.status_code == status, response.text
    error = response.json()
    if field in ("start", "goal"):
        assert error["field"] == field
        assert error["detail"].startswith(field)
    elif field is not None:
        assert error["detail"].startswith(field)
    else:  # a version that does not exist: no hint about the planner that needs none
        assert error["detail"] == "model version 99 does not exist"


def test_shortest_plans_before_any_model(settings: Settings, key: str) -> None:
    with TestClient(create_app(settings)) as bare:
        auth = {"Authorization": f"Bearer {key}"}
        shortest = bare.post("/api/v1/plan", json=body(planner="shortest"), headers=auth)
        assert shortest.status_code == 200, shortest.text
        assert shortest.json()["model_version"] is None
        grid = bare.post("/api/v1/plan", json=body(planner="grid"), headers=auth)
        assert grid.status_code == 404
        assert "shortest" in grid.json()["detail"]
