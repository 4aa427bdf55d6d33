"""The manipulation model in pictures: ``GET /api/v1/manipulation/scenes/{id}/heatcloud``
(its numbers, bounds and 404s), the reference heat clouds a learn publishes and ``/models``
shows, the viewer page, and the attribute pairs in the knowledge graph."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.db import SessionFactory, transaction
from app.models import ModelVersion
from app.services import manipulation
from app.services.manipulation_pictures import CLOUD_KIND, publish_clouds
from app.services.manipulation_views import grid_shape
from app.settings import Settings
from planit.affordance.params import REFERENCE_PARAMS
from planit.manipulation.model import cost, instances_of
from planit.manipulation.params import HELD_ATTRIBUTES, PAIRS, pair_name
from planit.manipulation.simulator import TRUE_PARAMS
from planit.manipulation.trajectories import shoulder_reach
from tests.manipulation_fixtures import reachable_scene, store_manipulation_model
from tests.research_fixtures import research_app, seed_rooms, store_model

SCENE = "knife-0"


@pytest.fixture
def stored(session_factory: SessionFactory) -> dict[str, int]:
    """Navigation rooms, one knife scene, a version without and a current one with a
    manipulation model (the simulator's truth)."""
    seed_rooms(session_factory)
    with transaction(session_factory) as session:
        manipulation.add_scene(session, reachable_scene("knife", scene_id=SCENE), seed=None)
    plain = store_model(session_factory, REFERENCE_PARAMS)
    with_pairs = store_manipulation_model(session_factory, TRUE_PARAMS)
    return {"plain": plain, "pairs": with_pairs}


@pytest.fixture
def client(settings: Settings, stored: dict[str, int]) -> Iterator[TestClient]:
    with TestClient(research_app(settings)) as test_client:
        yield test_client


def cloud(client: TestClient, scene: str = SCENE, **query: Any) -> Any:
    return client.get(f"/api/v1/manipulation/scenes/{scene}/heatcloud", params=query)


def test_the_heat_cloud_is_the_library_cost_at_every_cell(
    client: TestClient, stored: dict[str, int]
) -> None:
    response = cloud(client, axis="-y", cell_m=0.1)
    assert response.status_code == 200, response.text
    out = response.json()
    scene = reachable_scene("knife", scene_id=SCENE)
    assert out["model_version"] == stored["pairs"]
    assert out["scene_id"] == SCENE
    assert out["axis"] == [0.0, -1.0, 0.0]
    nx, ny, nz = out["shape"]
    assert (nx, ny, nz) == (8, 12, 6)  # workspace 0.8 x 1.2 x 0.6 m at 0.1 m
    assert len(out["values"]) == len(out["reachable"]) == nx * ny * nz
    assert out["heads"] == [pytest.approx(list(scene.people[0].head))]
    reach = shoulder_reach(scene.robot)
    instances = instances_of(scene)
    # Cell by cell, the naive way: its centre from the workspace corner, its cost alone.
    lo = np.asarray(scene.workspace[0])
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                centre = lo + 0.1 * (np.array([i, j, k]) + 0.5)
                n = (i * ny + j) * nz + k
                want = cost(centre[None], np.array([[0.0, -1.0, 0.0]]), instances, TRUE_PARAMS)[0]
                assert out["values"][n] == pytest.approx(want, rel=1e-3), (i, j, k)
                assert out["reachable"][n] == bool(reach(centre)), (i, j, k)
    assert out["ticks"][2][0] == pytest.approx(lo[2] + 0.05)
    reachable = np.array(out["values"])[np.array(out["reachable"])]
    assert out["max"] == pytest.approx(reachable.max(), rel=1e-3)


def test_the_axis_and_the_version_change_the_cloud(
    client: TestClient, session_factory: SessionFactory, stored: dict[str, int]
) -> None:
    at = cloud(client, axis="x", cell_m=0.1).json()["values"]
    away = cloud(client, axis="-x", cell_m=0.1).json()["values"]
    # The person sits at +x: a knife pointing at them costs more than pointing away.
    assert sum(at) > 1.5 * sum(away)
    other = TRUE_PARAMS.replace(g=TRUE_PARAMS.g + 0.2)
    older = store_manipulation_model(session_factory, other, current=False)
    shown = cloud(client, axis="x", cell_m=0.1, model_version=older).json()
    assert shown["model_version"] == older
    assert shown["values"] != at


@pytest.mark.parametrize(
    ("query", "field"),
    [
        ({"cell_m": 0.01}, "cell_m"),  # under the bound
        ({"cell_m": 0.3}, "cell_m"),  # over it
        ({"cell_m": "wide"}, "cell_m"),
        ({"cell_m": 0.02}, "cell_m"),  # in bounds, but 40 x 60 x 30 cells is over the cap
        ({"axis": "w"}, "axis"),
        ({"axis": "+x"}, "axis"),
        ({"model_version": 0}, "model_version"),
        ({"model_version": "latest"}, "model_version"),
    ],
)
def test_hostile_queries_are_422_naming_the_field(
    client: TestClient, query: dict[str, Any], field: str
) -> None:
    response = cloud(client, **query)
    assert response.status_code == 422, response.text
    body = response.json()
    named = {e["field"] for e in body.get("errors", [])} | {body.get("field")}
    assert field in named, body


def test_the_cell_cap_is_the_one_the_route_enforces() -> None:
    from app.schemas.manipulation import MAX_HEAT_CLOUD_CELLS

    scene = reachable_scene("knife", scene_id=SCENE)
    nx, ny, nz = grid_shape(scene, 0.02)
    assert nx * ny * nz > MAX_HEAT_CLOUD_CELLS  # so the 0.02 case above is the cap's 422
    assert np.prod(grid_shape(scene, 0.025)) <= MAX_HEAT_CLOUD_CELLS


def test_a_grid_at_the_cap_is_served(client: TestClient) -> None:
    response = cloud(client, cell_m=0.025)  # 32 x 48 x 24 = 36 864 cells
    assert response.status_code == 200, response.text
    assert len(response.json()["values"]) == 32 * 48 * 24


def test_unknown_scenes_rooms_and_versions_are_404(
    client: TestClient, stored: dict[str, int]
) -> None:
    cases = [
        (cloud(client, scene="no-such-scene"), "does not exist"),
        (cloud(client, scene="room-a"), "navigation room"),
        (cloud(client, model_version=9999), "model version 9999 does not exist"),
        (cloud(client, model_version=stored["plain"]), "has no manipulation model"),
    ]
    for response, needle in cases:
        assert response.status_code == 404, response.text
        assert needle in response.json()["detail"]


def test_a_closed_api_wants_a_key(settings: Settings, stored: dict[str, int]) -> None:
    closed = settings.model_copy(update={"api_reads_open": False})
    with TestClient(research_app(closed)) as client:
        response = cloud(client)
    assert response.status_code == 401


def test_publish_clouds_draws_one_png_per_held_attribute(
    settings: Settings, session_factory: SessionFactory, stored: dict[str, int]
) -> None:
    with session_factory() as session:
        with_pairs = session.get_one(ModelVersion, stored["pairs"]).parameters
        plain = session.get_one(ModelVersion, stored["plain"]).parameters
    assert publish_clouds(settings, stored["plain"], plain) == []
    artefacts = publish_clouds(settings, stored["pairs"], with_pairs)
    assert [a.key for a in artefacts] == [h.value for h in HELD_ATTRIBUTES]
    for a in artefacts:
        assert a.kind == CLOUD_KIND
        data = (settings.media_root / a.path).read_bytes()
        assert len(data) == a.size_bytes
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        assert image is not None
        assert image.shape == (520, 640, 3)
        # Something is drawn beyond the white background and the grey table outline.
        coloured = (image.max(axis=2).astype(int) - image.min(axis=2)) > 60
        assert coloured.sum() > 500, a.key


def _record(session_factory: SessionFactory, artefacts: list[Any]) -> None:
    with transaction(session_factory) as session:
        session.add_all(artefacts)


def test_models_page_shows_the_manipulation_clouds(
    client: TestClient,
    settings: Settings,
    session_factory: SessionFactory,
    stored: dict[str, int],
) -> None:
    with session_factory() as session:
        parameters = session.get_one(ModelVersion, stored["pairs"]).parameters
    _record(session_factory, publish_clouds(settings, stored["pairs"], parameters))
    page = client.get("/models").text
    assert 'id="manipulation"' in page
    assert "Learned from 12 labels of manipulation videos" in page
    assert f'href="/models/heatcloud?version={stored["pairs"]}"' in page
    for held in HELD_ATTRIBUTES:
        url = f"/media/heatmaps/v{stored['pairs']}/{CLOUD_KIND}-{held.value}.png"
        assert f'src="{url}"' in page
        image = client.get(url)
        assert image.status_code == 200
        assert image.headers["content-type"] == "image/png"


def test_models_page_has_no_manipulation_section_without_the_model(
    client: TestClient, session_factory: SessionFactory
) -> None:
    store_model(session_factory, REFERENCE_PARAMS)  # the newest, current, navigation only
    page = client.get("/models")
    assert page.status_code == 200
    assert "Planning affordances, model version" in page.text
    assert 'id="manipulation"' not in page.text


def test_the_viewer_page_lists_scenes_and_versions(
    client: TestClient, session_factory: SessionFactory, stored: dict[str, int]
) -> None:
    with transaction(session_factory) as session:
        manipulation.add_scene(session, reachable_scene("glass_of_water", "glass-0"), seed=None)
    response = client.get("/models/heatcloud", params={"version": stored["pairs"]})
    assert response.status_code == 200
    assert "script-src 'self'" in response.headers["content-security-policy"]
    page = response.text
    start = page.index('<script id="heatcloud-config" type="application/json">')
    config = json.loads(page[start:].split(">", 1)[1].split("</script>", 1)[0])
    assert config["scenes"] == ["glass-0", SCENE]  # manipulation scenes only, by id
    assert config["versions"] == [{"id": stored["pairs"], "current": True}]
    assert config["version"] == stored["pairs"]
    assert config["scene"] == "glass-0"
    assert "/static/heatcloud.js?v=" in page
    assert client.get("/models/heatcloud", params={"scene": SCENE}).status_code == 200


def test_the_knowledge_graph_has_the_pairs(
    client: TestClient,
    settings: Settings,
    session_factory: SessionFactory,
    stored: dict[str, int],
) -> None:
    with session_factory() as session:
        parameters = session.get_one(ModelVersion, stored["pairs"]).parameters
    _record(session_factory, publish_clouds(settings, stored["pairs"], parameters))
    document = client.get("/api/v1/knowledge-graph").json()
    nodes = {n["@id"]: n for n in document["@graph"]}
    pairs = [n for n in nodes.values() if n["@type"] == "ManipulationPreference"]
    assert len(pairs) == len(PAIRS)
    for i, (held, target) in enumerate(PAIRS):
        node = nodes[f"manipulation/{pair_name(i)}/v{stored['pairs']}"]
        assert node["heldAttribute"] == [f"attribute/{held.value}"]
        assert node["targetAttribute"] == [f"attribute/{target.value}"]
        assert node["learnedIn"] == [f"model/{stored['pairs']}"]
        assert node["prior"] == pytest.approx(TRUE_PARAMS.eta[i])
        assert node["parameters"]["g"] == pytest.approx(TRUE_PARAMS.g[i])
        assert node["parameters"]["kappa"] == pytest.approx(TRUE_PARAMS.kappa[i])
        (cloud_url,) = node["heatmap"]
        assert cloud_url.endswith(f"/{CLOUD_KIND}-{held.value}.png")
        assert nodes[cloud_url]["@type"] == "Heatmap"
    assert nodes["attribute/human_head"]["@type"] == "PersonPart"
    assert nodes["attribute/human_head"]["partOf"] == ["person"]
    assert nodes["attribute/sharp"]["@type"] == "ObjectAttribute"
    # Every edge lands on a node, the new ones included.
    edges = {k for k, v in document["@context"].items() if isinstance(v, dict) and "@id" in str(v)}
    assert {"heldAttribute", "targetAttribute", "partOf"} <= edges
    for node in nodes.values():
        for term in edges & set(node):
            for target_id in node[term]:
                assert target_id in nodes, (node["@id"], term, target_id)


def test_the_knowledge_graph_has_no_pairs_without_the_model(
    client: TestClient, session_factory: SessionFactory
) -> None:
    store_model(session_factory, REFERENCE_PARAMS)
    document = client.get("/api/v1/knowledge-graph").json()
    types = {n["@type"] for n in document["@graph"]}
    assert "ManipulationPreference" not in types
    assert "PersonPart" not in types
