"""``GET /api/v1/models``: newest first, a bounded page, and ``before`` for the next; the
``/models`` page's bounded gallery of rooms."""

from __future__ import annotations

import re
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from app.api.models import MAX_LISTED_VERSIONS
from app.db import SessionFactory, transaction
from app.models import ModelVersion, utcnow
from app.pages import models as models_pages
from app.settings import Settings
from planit.affordance.params import REFERENCE_PARAMS
from tests.research_fixtures import (
    ROOM_IDS,
    research_app,
    seed_rooms,
    store_heatmaps,
    store_model,
)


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


def test_the_models_page_shows_a_bounded_gallery_of_rooms(
    settings: Settings, session_factory: SessionFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The rooms drawn first (in the order they were), then others by id, up to the cap;
    the rest a count."""
    seed_rooms(session_factory)
    version = store_model(session_factory, REFERENCE_PARAMS)
    with transaction(session_factory) as session:
        session.get_one(ModelVersion, version).published_at = utcnow()
    store_heatmaps(session_factory, version, ["room-e"], kind="cost_map")  # the learn's
    store_heatmaps(session_factory, version, ["room-c"], kind="cost_map")  # on a request
    monkeypatch.setattr(models_pages, "MAX_GALLERY_ROOMS", 3)
    with TestClient(research_app(settings)) as client:
        html = client.get("/models").text
        listed = client.get(f"/api/v1/models/{version}").json()
        maps = client.get(listed["room_cost_maps"]["listing"]).json()["items"]
    gallery = re.search(r'<div class="gallery" id="rooms">(.*?)</div>', html, re.S)
    assert gallery
    shown = re.findall(r'alt="cost map of ([\w-]+)"', gallery.group(1))
    assert shown == ["room-e", "room-c", "room-a"]  # drawn first, in that order, then by id
    assert "And 2 more rooms" in html
    # The API still has every room's cost map, a page at a time.
    assert not [h for h in listed["heatmaps"] if h["kind"] == "cost_map"]
    assert listed["room_cost_maps"]["count"] == len(ROOM_IDS)
    assert sorted(h["key"] for h in maps) == sorted(ROOM_IDS)
