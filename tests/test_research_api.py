"""The researchers' read API through the real app on a real database: rooms, costs, cost maps,
heatmaps; the numbers are the planit library's, hostile input is a 4xx naming the problem."""

from __future__ import annotations

import base64
import io
import json
import math
import threading
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient
from pydantic import BaseModel

from app.db import SessionFactory, transaction
from app.schemas.errors import ErrorOut
from app.schemas.research import (
    EXAMPLE_SPEC,
    CostIn,
    CostMapFormat,
    CostMapIn,
    CostMapOut,
    CostOut,
    EnvironmentOut,
    EnvironmentPageOut,
    HeatmapsOut,
    KnowledgeGraphOut,
)
from app.services import api_keys
from app.services.costs import compute_costmap, costmap_bytes, costmap_job, spec_key
from app.services.research import KeyedLocks, ResearchCache
from app.settings import Settings
from planit.affordance.params import (
    REFERENCE_PARAMS,
    AffordanceParams,
    params_from_json,
    params_to_json,
)
from planit.evaluation.learned import AGGREGATIONS, trajectory_cost
from planit.planning.costmap import (
    CHUNK_VALUES,
    WaypointCosts,
    cells_per_chunk,
    cost_grid,
    room_instances,
    waypoint_costs,
)
from planit.world.geometry import polygon_area
from planit.world.spec import EnvironmentSpec
from tests.research_fixtures import (
    BEDROOMS,
    ROOM_IDS,
    l_shaped_spec,
    presence_params,
    research_app,
    room_spec,
    seed_rooms,
    store_heatmaps,
    store_model,
)

Body = dict[str, Any]
WAYPOINTS = [[0.5, 0.5], [1.5, 1.0, 0.3], [2.5, 2.0, 0.3, 1.0], [3.0, 3.6], [0.6, 3.0]]


@pytest.fixture
def versions(session_factory: SessionFactory) -> dict[str, int]:
    seed_rooms(session_factory)
    presence = store_model(session_factory, presence_params(), current=False)
    reference = store_model(session_factory, REFERENCE_PARAMS)
    store_heatmaps(session_factory, reference, ["watching", "walking"])
    return {"reference": reference, "presence": presence}


@pytest.fixture
def client(settings: Settings, versions: dict[str, int]) -> Iterator[TestClient]:
    with TestClient(research_app(settings)) as test_client:
        yield test_client


def stored(params: AffordanceParams) -> AffordanceParams:
    """The model as the server reads it back from the database (JSON angles and priors)."""
    return params_from_json(params_to_json(params))


def spec_of(room_id: str) -> EnvironmentSpec:
    return EnvironmentSpec.model_validate(room_spec(room_id))


# --- environments ---------------------------------------------------------------------------


def test_environments_paginate_in_id_order_to_the_end(client: TestClient) -> None:
    seen: list[str] = []
    cursor: str | None = None
    pages = 0
    while True:
        params: dict[str, Any] = {"limit": 2, **({"cursor": cursor} if cursor else {})}
        response = client.get("/api/v1/environments", params=params)
        assert response.status_code == 200, response.text
        page = response.json()
        assert len(page["items"]) <= 2
        seen += [item["id"] for item in page["items"]]
        assert set(page["items"][0]) == {"id", "category", "name", "description"}
        pages += 1
        cursor = page["next"]
        if cursor is None:
            break
    assert seen == sorted(ROOM_IDS)
    assert pages == 3


def test_environments_filter_by_category(client: TestClient) -> None:
    response = client.get("/api/v1/environments", params={"category": "bedroom"})
    assert response.status_code == 200
    assert [i["id"] for i in response.json()["items"]] == sorted(BEDROOMS)
    assert all(i["category"] == "bedroom" for i in response.json()["items"])
    assert response.json()["next"] is None


def _b64(raw: bytes) -> str:
    return base64.urlsafe_b64encode(raw).decode().rstrip("=")


@pytest.mark.parametrize(
    ("params", "needle"),
    [
        ({"cursor": "not-a-cursor!"}, "cursor"),
        ({"cursor": _b64(b"[1, 2]")}, "cursor"),
        ({"cursor": _b64(b'{"after": 7}')}, "cursor"),
        ({"cursor": _b64(b"\xff\xfe")}, "cursor"),
        ({"cursor": "x" * 600}, "cursor"),
        ({"limit": 0}, "limit"),
        ({"limit": 101}, "limit"),
        ({"category": "kitchen"}, "category"),
    ],
)
def test_environments_bad_query_is_422(
    client: TestClient, params: dict[str, Any], needle: str
) -> None:
    response = client.get("/api/v1/environments", params=params)
    assert response.status_code == 422, response.text
    assert needle in response.json()["detail"]


def test_environment_has_its_spec_and_trajectory_count(client: TestClient) -> None:
    response = client.get("/api/v1/environments/room-a")
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["n_trajectories"] == 2
    assert EnvironmentSpec.model_validate(body["spec"]) == spec_of("room-a")
    assert client.get("/api/v1/environments/room-b").json()["n_trajectories"] == 0


def test_unknown_environment_is_404(client: TestClient) -> None:
    response = client.get("/api/v1/environments/nowhere")
    assert response.status_code == 404
    assert "'nowhere' does not exist" in response.json()["detail"]


# --- POST /api/v1/cost ----------------------------------------------------------------------


def library_costs(
    spec: EnvironmentSpec, params: AffordanceParams, waypoints: list[list[float]]
) -> tuple[WaypointCosts, dict[str, float]]:
    points = np.array([w[:2] for w in waypoints])
    area = polygon_area(spec.room.polygon)
    instances = room_instances(spec, params)
    totals: dict[str, float] = {
        h: trajectory_cost(points, instances, params, h, area=area) for h in AGGREGATIONS
    }
    return waypoint_costs(points, spec, params), totals


@pytest.mark.parametrize("model", ["reference", "presence"])
def test_cost_equals_the_library(client: TestClient, versions: dict[str, int], model: str) -> None:
    params = stored(REFERENCE_PARAMS if model == "reference" else presence_params())
    body: Body = {"environment_id": "room-a", "waypoints": WAYPOINTS}
    if model == "presence":
        body["model_version"] = versions["presence"]
    response = client.post("/api/v1/cost", json=body)
    assert response.status_code == 200, response.text
    out = response.json()
    at, totals = library_costs(spec_of("room-a"), params, WAYPOINTS)
    assert out["model_version"] == versions[model]
    np.testing.assert_array_equal(out["cost"], at.cost)
    np.testing.assert_array_equal(out["planning_cost"], at.planning_cost)
    np.testing.assert_array_equal(out["responsibilities"], at.responsibilities)
    assert out["trajectory_costs"] == totals
    assert out["aggregation"] == "product"
    assert out["trajectory_cost"] == totals["product"]
    assert max(out["cost"]) > 0  # the waypoints pass people: a test that can fail
    n_activities = 4
    instances = out["instances"]
    assert [i["index"] for i in instances] == list(range(len(instances)))
    assert instances[0] == {
        "index": 0,
        "activity": "watching-1",
        "type": "watching",
        "human": "watcher",
        "target": "tv-1",
    }
    if model == "presence":
        assert len(instances) == n_activities + 5  # one presence per person
        assert instances[n_activities]["activity"] == "presence of watcher"
        assert instances[n_activities]["target"] is None
    else:
        assert len(instances) == n_activities
    assert all(len(row) == len(instances) for row in out["responsibilities"])


@pytest.mark.parametrize("how", AGGREGATIONS)
def test_cost_of_an_inline_room_under_each_aggregation(client: TestClient, how: str) -> None:
    spec = l_shaped_spec()
    response = client.post(
        "/api/v1/cost", json={"environment": spec, "waypoints": WAYPOINTS, "aggregation": how}
    )
    assert response.status_code == 200, response.text
    out = response.json()
    _, totals = library_costs(
        EnvironmentSpec.model_validate(spec), stored(REFERENCE_PARAMS), WAYPOINTS
    )
    assert out["environment_id"] == "l-room"
    assert out["aggregation"] == how
    assert out["trajectory_cost"] == totals[how]


def _spec_with(**changes: Any) -> Body:
    spec = room_spec("bad-room")
    spec.update(changes)
    return spec


BAD_COSTS: list[tuple[str, Body | str, int, str]] = [
    (
        "both rooms",
        {"environment_id": "room-a", "environment": room_spec("x"), "waypoints": [[0, 0]]},
        422,
        "exactly one",
    ),
    ("no room", {"waypoints": [[0, 0]]}, 422, "exactly one"),
    (
        "unknown room",
        {"environment_id": "nowhere", "waypoints": [[0, 0]]},
        404,
        "'nowhere' does not exist",
    ),
    ("bad room id", {"environment_id": "../etc", "waypoints": [[0, 0]]}, 422, "environment_id"),
    (
        "unknown model",
        {"environment_id": "room-a", "waypoints": [[0, 0]], "model_version": 999},
        404,
        "model version 999",
    ),
    (
        "model 0",
        {"environment_id": "room-a", "waypoints": [[0, 0]], "model_version": 0},
        422,
        "model_version",
    ),
    ("no waypoints", {"environment_id": "room-a", "waypoints": []}, 422, "waypoints"),
    ("one coordinate", {"environment_id": "room-a", "waypoints": [[1.0]]}, 422, "waypoints[0]"),
    (
        "five numbers",
        {"environment_id": "room-a", "waypoints": [[1, 2, 3, 4, 5]]},
        422,
        "waypoints[0]",
    ),
    ("a string", {"environment_id": "room-a", "waypoints": [["a", 1]]}, 422, "waypoints[0][0]"),
    ("NaN", '{"environment_id": "room-a", "waypoints": [[NaN, 1]]}', 422, "finite"),
    ("Infinity", '{"environment_id": "room-a", "waypoints": [[1, Infinity]]}', 422, "finite"),
    (
        "far away",
        {"environment_id": "room-a", "waypoints": [[0, 0], [1e5, 1]]},
        422,
        "waypoints[1]: Value error, x and y must be within",  # the waypoint, named
    ),
    ("too many", {"environment_id": "room-a", "waypoints": [[0, 0]] * 10_001}, 422, "waypoints"),
    (
        "aggregation",
        {"environment_id": "room-a", "waypoints": [[0, 0]], "aggregation": "sum"},
        422,
        "aggregation",
    ),
    ("extra field", {"environment_id": "room-a", "waypoints": [[0, 0]], "speed": 1}, 422, "speed"),
    (
        "clockwise room",
        {
            "environment": _spec_with(room={"outline": [[0, 0], [0, 5], [6, 5], [6, 0]]}),
            "waypoints": [[0, 0]],
        },
        422,
        "clockwise",
    ),
    (
        "unknown target",
        {
            "environment": _spec_with(
                activities=[{"id": "a", "type": "watching", "human": "watcher", "target": "ghost"}]
            ),
            "waypoints": [[0, 0]],
        },
        422,
        "activities",
    ),
    (
        "room at 1e300 m",
        {
            "environment": _spec_with(room={"outline": [[0, 0], [1e300, 0], [1e300, 1e300]]}),
            "waypoints": [[0, 0]],
        },
        422,
        "room.outline.1.0: every number",
    ),
    ("not JSON", "{", 422, "not valid JSON"),
]


@pytest.mark.parametrize(
    ("body", "status", "needle"),
    [pytest.param(b, s, n, id=name) for name, b, s, n in BAD_COSTS],
)
def test_bad_cost_requests_are_refused(
    client: TestClient, body: Body | str, status: int, needle: str
) -> None:
    if isinstance(body, str):
        response = client.post(
            "/api/v1/cost", content=body, headers={"content-type": "application/json"}
        )
    else:
        response = client.post("/api/v1/cost", json=body)
    assert response.status_code == status, response.text
    assert needle in response.json()["detail"], response.json()


# --- cost maps ------------------------------------------------------------------------------


def test_costmap_json_is_the_library_grid(client: TestClient, versions: dict[str, int]) -> None:
    response = client.get("/api/v1/environments/room-a/costmap", params={"resolution": 0.1})
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "application/json"
    out = response.json()
    grid = cost_grid(spec_of("room-a"), stored(REFERENCE_PARAMS), 0.1)
    assert (out["height"], out["width"]) == grid.shape == (50, 60)
    assert out["origin"] == [0.0, 0.0]
    assert out["model_version"] == versions["reference"]
    cost = np.array(out["cost"])
    np.testing.assert_allclose(cost, grid.cost, atol=1e-6, rtol=0)
    assert out["max_cost"] == pytest.approx(grid.cost.max())
    responsible = np.array(out["responsible"])
    assert responsible.shape == grid.shape
    assert set(np.unique(responsible)) <= {-1, 0, 1, 2, 3}
    # Row 0 is the lowest y: the talkers stand at y = 1.5 (rows 15), the worker at x 5.05, y 2.5.
    assert responsible[15, 27] == 3  # between the two talkers: interacting-1
    assert responsible[25, 47] == 1  # just in front of the worker: working-1
    assert (responsible[cost < 1e-3 * cost.max()] == -1).all()


def test_costmap_of_an_inline_l_shaped_room(client: TestClient) -> None:
    spec = l_shaped_spec()
    response = client.post("/api/v1/costmap", json={"environment": spec, "resolution": 0.25})
    assert response.status_code == 200, response.text
    out = response.json()
    grid = cost_grid(EnvironmentSpec.model_validate(spec), stored(REFERENCE_PARAMS), 0.25)
    np.testing.assert_allclose(np.array(out["cost"]), grid.cost, atol=1e-6, rtol=0)
    responsible = np.array(out["responsible"])
    assert not grid.inside.all()
    assert (responsible[~grid.inside] == -1).all()
    assert (np.array(out["cost"])[~grid.inside] == 0).all()


def test_costmap_png_and_npy(client: TestClient) -> None:
    url = "/api/v1/environments/room-a/costmap"
    grid = cost_grid(spec_of("room-a"), stored(REFERENCE_PARAMS), 0.1)
    png = client.get(url, params={"resolution": 0.1, "format": "png"})
    assert png.status_code == 200
    assert png.headers["content-type"] == "image/png"
    image = cv2.imdecode(np.frombuffer(png.content, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None
    assert image.shape == (*grid.shape, 3)
    # +y up: the image's first row is the grid's last.
    hot = np.unravel_index(np.argmax(grid.cost), grid.shape)
    assert (
        image[grid.shape[0] - 1 - hot[0], hot[1]].tolist()
        == cv2.applyColorMap(np.array([[255]], np.uint8), cv2.COLORMAP_VIRIDIS)[0, 0].tolist()
    )
    npy = client.get(url, params={"resolution": 0.1, "format": "npy"})
    assert npy.status_code == 200
    array = np.load(io.BytesIO(npy.content), allow_pickle=False)
    assert array.dtype == np.float32
    np.testing.assert_array_equal(array, grid.cost.astype(np.float32))


def test_costmaps_are_cached_per_room_model_and_resolution(
    client: TestClient, versions: dict[str, int]
) -> None:
    url = "/api/v1/environments/room-a/costmap"
    first = client.get(url, params={"resolution": 0.2})
    cache = client.app.state.research_cache  # type: ignore[attr-defined]
    assert isinstance(cache, ResearchCache)
    hits = cache.costmaps.hits
    again = client.get(url, params={"resolution": 0.2})
    assert again.content == first.content
    assert cache.costmaps.hits == hits + 1
    other = client.get(url, params={"resolution": 0.2, "model_version": versions["presence"]})
    assert other.status_code == 200
    assert other.json()["model_version"] == versions["presence"]
    assert other.content != first.content
    assert cache.costmaps.hits == hits + 1  # a different model version is a different map


@pytest.mark.parametrize(
    ("params", "status", "needle"),
    [
        ({"resolution": 0.001}, 422, "resolution"),
        ({"resolution": 0.6}, 422, "resolution"),
        ({"resolution": "nan"}, 422, "resolution"),
        ({"resolution": "fine"}, 422, "resolution"),
        ({"format": "tiff"}, 422, "format"),
        ({"model_version": 999}, 404, "model version 999"),
        ({"model_version": -1}, 422, "model_version"),
    ],
)
def test_bad_costmap_queries(
    client: TestClient, params: dict[str, Any], status: int, needle: str
) -> None:
    response = client.get("/api/v1/environments/room-a/costmap", params=params)
    assert response.status_code == status, response.text
    assert needle in response.json()["detail"]


def test_costmap_of_an_unknown_room_is_404(client: TestClient) -> None:
    response = client.get("/api/v1/environments/nowhere/costmap")
    assert response.status_code == 404
    assert "'nowhere' does not exist" in response.json()["detail"]


def test_a_grid_with_too_many_cells_is_422(client: TestClient) -> None:
    spec = room_spec("big-room")
    spec["room"]["outline"] = [[0, 0], [20, 0], [20, 20], [0, 20]]
    response = client.post("/api/v1/costmap", json={"environment": spec, "resolution": 0.01})
    assert response.status_code == 422, response.text
    assert "cells" in response.json()["detail"]
    assert response.json()["field"] == "resolution"


def test_open_reads_may_ask_250k_cells_key_holders_1m(
    client: TestClient, session_factory: SessionFactory
) -> None:
    url = "/api/v1/environments/room-a/costmap"
    fine: dict[str, float | str] = {"resolution": 0.01, "format": "npy"}  # 300 000 cells
    response = client.get(url, params=fine)
    assert response.status_code == 422, response.text
    out = response.json()
    assert out["field"] == "resolution"
    assert "300000 cells, more than the 250000" in out["detail"]
    assert "coarser resolution" in out["detail"]
    assert client.get(url, params={**fine, "resolution": 0.011}).status_code == 200  # 248 430
    with transaction(session_factory) as session:
        key = api_keys.create(session, "researcher").plaintext
    keyed = client.get(url, params=fine, headers={"Authorization": f"Bearer {key}"})
    assert keyed.status_code == 200, keyed.text
    assert keyed.headers["x-model-version"]
    array = np.load(io.BytesIO(keyed.content), allow_pickle=False)
    grid = cost_grid(spec_of("room-a"), stored(REFERENCE_PARAMS), 0.01)
    np.testing.assert_array_equal(array, grid.cost.astype(np.float32))
    # The cap holds whatever the cache has: the key holder's map is not served anonymously.
    assert client.get(url, params=fine).status_code == 422


def test_resolutions_are_whole_millimetres(client: TestClient) -> None:
    url = "/api/v1/environments/room-a/costmap"
    first = client.get(url, params={"resolution": 0.05})
    assert first.status_code == 200
    cache = client.app.state.research_cache  # type: ignore[attr-defined]
    entries, hits = len(cache.costmaps), cache.costmaps.hits
    for below_a_millimetre in (0.0500001, 0.0504, 0.04951):
        again = client.get(url, params={"resolution": below_a_millimetre})
        assert again.status_code == 200
        assert again.content == first.content
        assert again.json()["resolution"] == 0.05
    assert len(cache.costmaps) == entries
    assert cache.costmaps.hits == hits + 3
    other = client.get(url, params={"resolution": 0.0506})  # 0.051: another map
    assert other.json()["resolution"] == 0.051
    assert len(cache.costmaps) == entries + 2  # its grid and its JSON
    inline = client.post(
        "/api/v1/costmap", json={"environment": l_shaped_spec(), "resolution": 0.2500004}
    )
    assert inline.json()["resolution"] == 0.25


def test_chunked_cost_maps_are_the_unchunked_ones() -> None:
    spec = EnvironmentSpec.model_validate(l_shaped_spec())
    params = stored(presence_params())
    whole = compute_costmap(spec, "l-room", 1, params, 0.2)
    assert whole.inside.sum() > 500
    library = cost_grid(spec, params, 0.2)
    floor = waypoint_costs(library.centres()[library.inside], spec, params)
    np.testing.assert_array_equal(library.cost[library.inside], floor.cost)
    np.testing.assert_array_equal(whole.cost, library.cost)
    for chunk in (1, 7, 100):
        pieces = compute_costmap(spec, "l-room", 1, params, 0.2, chunk_cells=chunk)
        np.testing.assert_array_equal(pieces.cost, whole.cost)
        np.testing.assert_array_equal(pieces.responsible, whole.responsible)
        np.testing.assert_array_equal(pieces.inside, whole.inside)
        grid = cost_grid(spec, params, 0.2, chunk_cells=chunk)
        np.testing.assert_array_equal(grid.cost, library.cost)
        np.testing.assert_array_equal(grid.planning_cost, library.planning_cost)
    assert (whole.responsible >= 0).any()
    assert cells_per_chunk(150) == CHUNK_VALUES // 150
    assert cells_per_chunk(0) == CHUNK_VALUES
    with pytest.raises(ValueError, match="chunk_cells"):
        cost_grid(spec, params, 0.2, chunk_cells=0)


def test_concurrent_misses_compute_a_map_once() -> None:
    cache = ResearchCache()
    spec = EnvironmentSpec.model_validate(l_shaped_spec())
    job = costmap_job(
        spec_key(spec), spec, spec.id, 1, stored(REFERENCE_PARAMS), 0.02, CostMapFormat.json
    )
    start = threading.Barrier(4)

    def fetch() -> bytes:
        start.wait()
        return costmap_bytes(cache, job)

    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(lambda _: fetch(), range(4)))
    assert len(set(results)) == 1
    # One thread missed the encoding and the grid and computed; three found its encoding.
    assert (cache.costmaps.misses, cache.costmaps.hits) == (2, 3)
    assert len(cache.computing) == 0


def test_keyed_locks_take_turns_per_key() -> None:
    locks: KeyedLocks[str] = KeyedLocks()
    inside, release = threading.Event(), threading.Event()
    order: list[str] = []

    def first() -> None:
        with locks.hold("a"):
            inside.set()
            release.wait(5)
            order.append("first")

    def second() -> None:
        inside.wait(5)
        with locks.hold("a"):
            order.append("second")

    threads = [threading.Thread(target=first), threading.Thread(target=second)]
    for thread in threads:
        thread.start()
    inside.wait(5)
    with locks.hold("b"):  # another key does not wait
        order.append("other key")
    release.set()
    for thread in threads:
        thread.join(5)
    assert order == ["other key", "first", "second"]
    assert len(locks) == 0


# --- heatmaps, no model, access -------------------------------------------------------------


def test_heatmaps_of_the_current_and_of_another_version(
    client: TestClient, versions: dict[str, int]
) -> None:
    response = client.get("/api/v1/heatmaps")
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["model_version"] == versions["reference"]
    assert [(h["kind"], h["key"]) for h in body["items"]] == [
        ("activity_heatmap", "walking"),
        ("activity_heatmap", "watching"),
    ]
    assert body["items"][1]["url"] == (
        f"/media/heatmaps/v{versions['reference']}/activity_heatmap-watching.png"
    )
    other = client.get("/api/v1/heatmaps", params={"model_version": versions["presence"]})
    assert other.json() == {"model_version": versions["presence"], "items": [], "next": None}
    assert client.get("/api/v1/heatmaps", params={"model_version": 999}).status_code == 404


def test_without_a_model_costs_say_so(settings: Settings, session_factory: SessionFactory) -> None:
    seed_rooms(session_factory)
    with TestClient(research_app(settings)) as bare:
        for response in (
            bare.get("/api/v1/heatmaps"),
            bare.get("/api/v1/environments/room-a/costmap"),
            bare.post("/api/v1/cost", json={"environment_id": "room-a", "waypoints": [[1, 1]]}),
        ):
            assert response.status_code == 404
            assert "no model has been learned yet" in response.json()["detail"]


RESEARCH_ROUTES = [
    ("GET", "/api/v1/environments", None),
    ("GET", "/api/v1/environments/room-a", None),
    ("GET", "/api/v1/environments/room-a/costmap", None),
    ("POST", "/api/v1/costmap", {"environment_id": "room-a"}),
    ("POST", "/api/v1/cost", {"environment_id": "room-a", "waypoints": [[1, 1]]}),
    ("GET", "/api/v1/heatmaps", None),
    ("GET", "/api/v1/knowledge-graph", None),
]


def test_every_research_route_asks_read_access(
    settings: Settings, versions: dict[str, int]
) -> None:
    closed = settings.model_copy(update={"api_reads_open": False})
    with TestClient(research_app(closed)) as keyless:
        for method, path, body in RESEARCH_ROUTES:
            response = keyless.request(method, path, json=body)
            assert response.status_code == 401, (method, path)
            assert response.headers["www-authenticate"] == "Bearer"


def test_every_research_operation_is_documented(client: TestClient) -> None:
    schema = client.get("/openapi.json").json()
    components = schema["components"]["schemas"]
    paths = {p for _, p, _ in RESEARCH_ROUTES}
    documented = {
        p.replace("{environment_id}", "room-a"): ops for p, ops in schema["paths"].items()
    }
    for method, path, _ in RESEARCH_ROUTES:
        operation = documented[path][method.lower()]
        assert operation.get("description"), path
        assert operation.get("summary"), path
        content = operation["responses"]["200"]["content"]
        json_content = content.get("application/json") or content["application/ld+json"]
        ref = json_content["schema"]["$ref"].rsplit("/", 1)[-1]
        assert components[ref].get("examples"), (path, ref)
        if "requestBody" in operation:
            body_ref = operation["requestBody"]["content"]["application/json"]["schema"]["$ref"]
            assert components[body_ref.rsplit("/", 1)[-1]].get("examples"), path
    assert paths <= set(documented)
    json.dumps(schema)


@pytest.mark.parametrize(
    "model",
    [
        CostIn,
        CostOut,
        CostMapIn,
        CostMapOut,
        EnvironmentPageOut,
        EnvironmentOut,
        HeatmapsOut,
        KnowledgeGraphOut,
        ErrorOut,
    ],
)
def test_openapi_examples_are_valid(model: type[BaseModel]) -> None:
    extra = model.model_config.get("json_schema_extra")
    assert isinstance(extra, dict)
    examples = extra.get("examples")
    assert isinstance(examples, list)
    assert examples
    for example in examples:
        model.model_validate(example)


def test_the_inline_example_room_scores(client: TestClient) -> None:
    response = client.post(
        "/api/v1/cost", json={"environment": EXAMPLE_SPEC, "waypoints": [[2.0, 2.0]]}
    )
    assert response.status_code == 200, response.text
    assert response.json()["cost"][0] > 0  # between the watcher and the TV


def busy_spec(n_pairs: int = 25) -> Body:
    """A 10 m x 10 m room of ``n_pairs`` pairs of people talking, each to the other: 2 x
    n_pairs humans and as many interacting instances (the reference model has no presence)."""
    humans: list[Body] = []
    activities: list[Body] = []
    for i in range(n_pairs):
        x, y = 1.0 + 1.6 * (i % 5), 1.0 + 1.6 * (i // 5)
        a, b = f"a{i}", f"b{i}"
        humans += [
            {"id": a, "pose": {"x": x, "y": y, "theta": 0.0}, "posture": "standing"},
            {"id": b, "pose": {"x": x + 0.9, "y": y, "theta": math.pi}, "posture": "standing"},
        ]
        activities += [
            {"id": f"{a}-talks", "type": "interacting", "human": a, "target": b},
            {"id": f"{b}-talks", "type": "interacting", "human": b, "target": a},
        ]
    return {
        "id": "busy-room",
        "category": "living_room",
        "name": "Busy room",
        "room": {"outline": [[0, 0], [10, 0], [10, 10], [0, 10]]},
        "humans": humans,
        "activities": activities,
    }


def test_open_reads_are_bounded_by_cells_times_instances(
    client: TestClient, session_factory: SessionFactory
) -> None:
    with transaction(session_factory) as session:
        key = api_keys.create(session, "busy-researcher").plaintext
    keyed = {"Authorization": f"Bearer {key}"}
    busy = busy_spec()  # 50 instances
    # A cost map: 0.02 m is 250 000 cells, within the cell cap, but 1.25e7 cell-instance pairs.
    body = {"environment": busy, "resolution": 0.02, "format": "npy"}
    refused = client.post("/api/v1/costmap", json=body)
    assert refused.status_code == 422, refused.text
    assert refused.json()["field"] == "resolution"
    assert "12500000 cell-instance pairs, more than the 5000000" in refused.json()["detail"]
    assert client.post("/api/v1/costmap", json={**body, "resolution": 0.05}).status_code == 200
    assert client.post("/api/v1/costmap", json=body, headers=keyed).status_code == 200
    # Waypoints: 10 000 in 50 instances are 500 000 responsibilities.
    waypoints = [[1 + (i % 90) / 10, 1 + (i // 90) / 12] for i in range(10_000)]
    scored = {"environment": busy, "waypoints": waypoints}
    refused = client.post("/api/v1/cost", json=scored)
    assert refused.status_code == 422, refused.text
    assert refused.json()["field"] == "waypoints"
    assert "send at most 5000 waypoints" in refused.json()["detail"]
    fine = client.post("/api/v1/cost", json={**scored, "waypoints": waypoints[:5000]})
    assert fine.status_code == 200, fine.text
    assert len(fine.json()["responsibilities"][0]) == 50
    assert client.post("/api/v1/cost", json=scored, headers=keyed).status_code == 200


def test_an_outline_has_at_most_256_vertices(client: TestClient) -> None:
    ring = [
        [5 + 4 * math.cos(2 * math.pi * k / 257), 5 + 4 * math.sin(2 * math.pi * k / 257)]
        for k in range(257)
    ]
    talk = busy_spec(1)
    talk["humans"][0]["pose"].update(x=4.5, y=5.0)
    talk["humans"][1]["pose"].update(x=5.4, y=5.0)
    spec = {**talk, "room": {"outline": ring}}
    response = client.post("/api/v1/costmap", json={"environment": spec, "resolution": 0.1})
    assert response.status_code == 422, response.text
    assert "at most 256 vertices, got 257" in response.json()["detail"]
    spec["room"]["outline"] = ring[:256]
    assert client.post("/api/v1/costmap", json={"environment": spec}).status_code == 200
