"""``GET /api/v1/models``: newest first, a bounded page, and ``before`` for the next."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from app.api.models import MAX_LISTED_VERSIONS
from app.db import SessionFactory
from app.settings import Settings
from planit.affordance.params import REFERENCE_PARAMS
from tests.research_fixtures import research_app, store_model


@pytest.fixture
def client(settings: Settings, session_factory: SessionFactory) -> Iterator[TestClient]:
    for _ in range(3):
        store_model(session_factory, REFERENCE_PARAMS)
    with TestClient(research_app(settings)) as test_client:
        yield test_client


def _ids(client: TestClient, **query: int | str) -> list[int]:
    response = client.get("/api/v1/models", params=query)
    assert response.status_code == 200, response.text
    return [v["id"] for v in response.json()]


def test_the_list_pages_newest_first(client: TestClient) -> None:
    every = _ids(client)
    assert len(every) == 3
    assert every == sorted(every, reverse=True)
    first = _ids(client, limit=2)
    assert first == every[:2]
    assert _ids(client, limit=2, before=first[-1]) == every[2:]
    assert _ids(client, before=every[-1]) == []


@pytest.mark.parametrize(
    "query",
    [
        {"limit": 0},
        {"limit": MAX_LISTED_VERSIONS + 1},
        {"limit": "nan"},
        {"before": 0},
        {"before": 2**31},
    ],
)
def test_the_list_refuses_bad_bounds(client: TestClient, query: dict[str, int | str]) -> None:
    response = client.get("/api/v1/models", params=query)
    assert response.status_code == 422, response.text
    assert response.json()["detail"].split(":")[0] in query
