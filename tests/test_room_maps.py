"""Publishing that scales: a learn draws a bounded sample of room cost maps; every other
room's map is drawn on its first request, stored with its model version, then served."""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, func, make_url, select, text, update

from app import migrate
from app.api import heatmaps
from app.db import SessionFactory, build_engine, build_session_factory, transaction
from app.models import Annotator, Artefact, LabelSubmission, ModelVersion, Trajectory, utcnow
from app.services import learning, room_maps, simulation, world
from app.settings import Settings
from planit.affordance.params import REFERENCE_PARAMS
from planit.dataset import EnvironmentRecord
from planit.world.spec import EnvironmentSpec
from tests.conftest import PG_ENV
from tests.crowd_fixtures import seed_sampled_rooms
from tests.research_fixtures import (
    ROOM_IDS,
    research_app,
    room_spec,
    seed_rooms,
    store_heatmaps,
    store_model,
)


def _cost_maps(factory: SessionFactory, version_id: int) -> dict[str, str]:
    with factory() as session:
        rows = session.execute(
            select(Artefact.key, Artefact.path).where(
                Artefact.model_version_id == version_id, Artefact.kind == "cost_map"
            )
        ).all()
        return dict(rows)


def _most_recently_labelled(factory: SessionFactory, n: int) -> list[str]:
    """The naive reference: each room's newest learnable submission id, highest first."""
    newest: dict[str, int] = {}
    with factory() as session:
        rows = session.execute(
            select(Trajectory.environment_id, LabelSubmission.id)
            .join(LabelSubmission, LabelSubmission.trajectory_id == Trajectory.id)
            .join(Annotator, Annotator.id == LabelSubmission.annotator_id)
            .where(LabelSubmission.excluded.is_(False), Annotator.banned_at.is_(None))
        ).all()
        for env_id, submission_id in rows:
            newest[env_id] = max(newest.get(env_id, 0), submission_id)
    return sorted(newest, key=lambda env_id: (-newest[env_id], env_id))[:n]


@pytest.mark.slow
def test_a_learn_draws_the_bound_and_the_other_rooms_are_drawn_once_on_request(
    session_factory: SessionFactory, settings: Settings
) -> None:
    seed_sampled_rooms(session_factory)  # four rooms
    bounded = settings.model_copy(update={"learn_publish_rooms": 2, "learn_restarts": 1})
    simulation.simulate_crowd(
        session_factory, bounded, simulation.CrowdSpec(n_annotators=4, seed=2)
    )
    summary = learning.learn(session_factory, bounded)
    version_id = summary["model_version"]
    drawn = _cost_maps(session_factory, version_id)
    assert sorted(drawn) == sorted(_most_recently_labelled(session_factory, 2))
    assert summary["heatmaps"] == len(_all_artefacts(session_factory, version_id))

    with TestClient(research_app(bounded)) as client:
        listing = client.get("/api/v1/heatmaps").json()["items"]
        rooms = [h for h in listing if h["kind"] == "cost_map"]
        assert len(rooms) == 4  # every room is listed, drawn or not
        missing = next(h for h in rooms if h["key"] not in drawn)
        assert missing["url"] == f"/media/heatmaps/v{version_id}/cost_map-{missing['key']}.png"

        first = client.get(missing["url"])
        assert first.status_code == 200, first.text
        assert first.headers["content-type"] == "image/png"
        image = cv2.imdecode(np.frombuffer(first.content, np.uint8), cv2.IMREAD_COLOR)
        assert image is not None
        assert image.shape[0] > 100
        stored = _cost_maps(session_factory, version_id)
        assert stored[missing["key"]] == f"heatmaps/v{version_id}/cost_map-{missing['key']}.png"
        path = bounded.media_root / stored[missing["key"]]
        made = path.stat().st_mtime_ns

        second = client.get(missing["url"])
        assert second.content == first.content
        assert path.stat().st_mtime_ns == made  # served, not drawn again
        assert len(_cost_maps(session_factory, version_id)) == 3
        # The model's page names the same pictures, by its template, and counts them.
        latest = client.get("/api/v1/models/latest").json()
        assert not [h for h in latest["heatmaps"] if h["kind"] == "cost_map"]
        where = latest["room_cost_maps"]
        assert where["count"] == 4
        template = where["url_template"]
        assert {template.format(environment_id=h["key"]) for h in rooms} == {
            h["url"] for h in rooms
        }
        assert client.get(where["listing"]).json()["items"] == rooms


def _all_artefacts(factory: SessionFactory, version_id: int) -> list[int]:
    with factory() as session:
        return list(
            session.scalars(select(Artefact.id).where(Artefact.model_version_id == version_id))
        )


def _published_model(factory: SessionFactory) -> int:
    seed_rooms(factory)
    version_id = store_model(factory, REFERENCE_PARAMS)
    with transaction(factory) as session:
        session.execute(
            update(ModelVersion).where(ModelVersion.id == version_id).values(published_at=utcnow())
        )
    return version_id


def test_concurrent_requests_for_one_map_draw_it_once(
    session_factory: SessionFactory, settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    version_id = _published_model(session_factory)
    draws: list[str] = []
    real_draw = room_maps.draw_cost_map
    gate = threading.Barrier(4)

    def counted(*args: Any) -> Artefact:
        draws.append(args[3])
        return real_draw(*args)

    monkeypatch.setattr(room_maps, "draw_cost_map", counted)

    def ask() -> str:
        gate.wait()
        return room_maps.ensure_cost_map(session_factory, settings, version_id, "room-b")

    with ThreadPoolExecutor(4) as pool:
        paths = list(pool.map(lambda _: ask(), range(4)))
    assert draws == ["room-b"]
    assert set(paths) == {f"heatmaps/v{version_id}/cost_map-room-b.png"}
    assert list(_cost_maps(session_factory, version_id)) == ["room-b"]
    # Nothing but the picture is left in the folder (no temporary files).
    assert [p.name for p in (settings.media_root / "heatmaps" / f"v{version_id}").iterdir()] == [
        "cost_map-room-b.png"
    ]


def test_unknown_rooms_and_unpublished_versions_are_404(
    session_factory: SessionFactory, settings: Settings
) -> None:
    version_id = _published_model(session_factory)
    unpublished = store_model(session_factory, REFERENCE_PARAMS, current=False)
    with TestClient(research_app(settings)) as client:
        for url in (
            f"/media/heatmaps/v{version_id}/cost_map-no-such-room.png",
            f"/media/heatmaps/v{unpublished}/cost_map-room-a.png",
            f"/media/heatmaps/v{version_id + 100}/cost_map-room-a.png",
        ):
            assert client.get(url).status_code == 404, url
        for url in (
            f"/media/heatmaps/v{2**63}/cost_map-room-a.png",
            f"/media/heatmaps/v{version_id}/cost_map-%2e%2e.png",
        ):
            assert client.get(url).status_code in (404, 422), url
        listing = client.get("/api/v1/heatmaps").json()["items"]
        assert sorted(h["key"] for h in listing if h["kind"] == "cost_map") == sorted(ROOM_IDS)
    assert _cost_maps(session_factory, version_id) == {}
    with session_factory() as session:
        assert session.scalar(select(func.count()).select_from(Artefact)) == 0


def _pages(client: TestClient, **query: str | int) -> list[list[tuple[str, str]]]:
    """Every page of ``GET /api/v1/heatmaps`` with ``query``, following ``next``."""
    pages: list[list[tuple[str, str]]] = []
    cursor: str | None = None
    while True:
        params = dict(query) if cursor is None else {**query, "cursor": cursor}
        response = client.get("/api/v1/heatmaps", params=params)
        assert response.status_code == 200, response.text
        body = response.json()
        pages.append([(h["kind"], h["key"]) for h in body["items"]])
        cursor = body["next"]
        if cursor is None:
            return pages


def test_the_pictures_are_listed_a_page_at_a_time_across_kinds(
    session_factory: SessionFactory, settings: Settings
) -> None:
    version_id = _published_model(session_factory)  # five rooms, no cost map drawn
    store_heatmaps(session_factory, version_id, ["walking", "watching"])
    store_heatmaps(session_factory, version_id, ["watching"], kind="edge_curve")
    store_heatmaps(session_factory, version_id, ["room-b"], kind="cost_map")  # one drawn
    every = sorted(
        [("activity_heatmap", "walking"), ("activity_heatmap", "watching")]
        + [("cost_map", room) for room in ROOM_IDS]
        + [("edge_curve", "watching")]
    )
    with TestClient(research_app(settings)) as client:
        assert _pages(client) == [every]  # the default page holds a model's pictures
        for limit in (1, 2, 3, 7, 8):
            pages = _pages(client, limit=limit)
            assert [p for page in pages for p in page] == every, limit
            assert all(len(page) == limit for page in pages[:-1])
            assert 1 <= len(pages[-1]) <= limit
        assert _pages(client, kind="cost_map", limit=2) == [
            [("cost_map", "room-a"), ("cost_map", "room-b")],
            [("cost_map", "room-c"), ("cost_map", "room-d")],
            [("cost_map", "room-e")],
        ]
        assert _pages(client, kind="edge_curve") == [[("edge_curve", "watching")]]
        assert _pages(client, kind="manipulation_cloud") == [[]]
        drawn = client.get("/api/v1/heatmaps", params={"kind": "cost_map", "limit": 2})
        assert (
            drawn.json()["items"][1]["url"] == f"/media/heatmaps/v{version_id}/cost_map-room-b.png"
        )
        for query in (
            {"kind": "room"},
            {"limit": 0},
            {"limit": heatmaps.MAX_LISTED_PICTURES + 1},
            {"cursor": "nope"},
            {"cursor": "eyJhZnRlciI6ICJyb29tLWEifQ"},  # an environments cursor: one id
            {"cursor": "x" * 513},
        ):
            refused = client.get("/api/v1/heatmaps", params=query)
            assert refused.status_code == 422, (query, refused.text)
        model = client.get(f"/api/v1/models/{version_id}").json()
        assert [(h["kind"], h["key"]) for h in model["heatmaps"]] == [
            p for p in every if p[0] != "cost_map"
        ]
        assert model["room_cost_maps"] == {
            "count": len(ROOM_IDS),
            "url_template": f"/media/heatmaps/v{version_id}/cost_map-{{environment_id}}.png",
            "listing": f"/api/v1/heatmaps?model_version={version_id}&kind=cost_map",
        }
        unpublished = store_model(session_factory, REFERENCE_PARAMS, current=False)
        assert client.get(f"/api/v1/models/{unpublished}").json()["room_cost_maps"]["count"] == 0
        assert _pages(client, model_version=unpublished) == [[]]


def test_rooms_to_publish_fills_up_with_unlabelled_rooms_in_id_order(
    session_factory: SessionFactory,
) -> None:
    seed_rooms(session_factory)
    with session_factory() as session:
        assert room_maps.rooms_to_publish(session, 3) == ["room-a", "room-b", "room-c"]
        assert room_maps.rooms_to_publish(session, 0) == []
        assert room_maps.rooms_to_publish(session, 100) == list(ROOM_IDS)


def test_one_address_may_have_only_so_many_maps_drawn_a_minute(
    session_factory: SessionFactory, settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    version_id = _published_model(session_factory)
    monkeypatch.setattr(heatmaps, "ROOM_MAPS_DRAWN_PER_MINUTE", 1)
    url = f"/media/heatmaps/v{version_id}/cost_map-{{}}.png"
    with TestClient(research_app(settings)) as client:
        assert client.get(url.format("room-a")).status_code == 200
        refused = client.get(url.format("room-b"))
        assert refused.status_code == 429
        assert int(refused.headers["retry-after"]) > 0
        # A map already drawn is a file: serving it costs nothing.
        assert client.get(url.format("room-a")).status_code == 200
    assert list(_cost_maps(session_factory, version_id)) == ["room-a"]


def test_pages_keep_every_room_under_a_locale_collation(tmp_path: Path) -> None:
    """PostgreSQL with a locale's collation (compose's postgres:16 defaults to en_US) orders
    '-' and '_' unlike Python; the pages must still join to every room."""
    base = os.environ.get(PG_ENV)
    if not base:
        pytest.skip(f"{PG_ENV} is not set; PostgreSQL runs skip")
    name = f"planit_icu_{os.getpid()}"
    admin = create_engine(make_url(base), isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as connection:
            connection.execute(text(f"DROP DATABASE IF EXISTS {name}"))
            connection.execute(
                text(
                    f"CREATE DATABASE {name} TEMPLATE template0 LOCALE_PROVIDER icu "
                    "ICU_LOCALE 'en-US' LOCALE 'C.UTF-8'"
                )
            )
        url = make_url(base).set(database=name).render_as_string(hide_password=False)
        settings = Settings(
            database_url=url,
            var_dir=tmp_path / "var",
            media_root=tmp_path / "var" / "media",
            environment="test",
        )
        engine = build_engine(settings, name="planit-icu")
        try:
            migrate.upgrade(engine)
            factory = build_session_factory(engine)
            ids = ["living-room-s1-001", "living_room-a", "living-room-s10-001", "bedroom-s2-001"]
            with transaction(factory) as session:
                world.add_environments(
                    session,
                    [
                        EnvironmentRecord(
                            id=i, description="", spec=EnvironmentSpec.model_validate(room_spec(i))
                        )
                        for i in ids
                    ],
                )
            version_id = store_model(factory, REFERENCE_PARAMS)
            with transaction(factory) as session:
                session.get_one(ModelVersion, version_id).published_at = utcnow()
            with TestClient(research_app(settings)) as client:
                for limit in (1, 2, 3):
                    pages = _pages(client, kind="cost_map", limit=limit)
                    assert [key for page in pages for _, key in page] == sorted(ids), limit
        finally:
            engine.dispose()
    finally:
        with admin.connect() as connection:
            connection.execute(text(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)"))
        admin.dispose()
