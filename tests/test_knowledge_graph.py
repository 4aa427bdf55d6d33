"""``GET /api/v1/knowledge-graph``: JSON-LD-shaped (@context, @graph, ids and types), every
edge lands on a node, and the concepts and their links are the ones PlanIt has."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient

from app.db import SessionFactory
from app.services.knowledge_graph import context
from app.settings import Settings
from planit.affordance.params import REFERENCE_PARAMS
from planit.world.vocabulary import ActivityType, ObjectType
from tests.research_fixtures import (
    presence_params,
    research_app,
    store_heatmaps,
    store_model,
)

BASE = "https://planit.example.org"


@pytest.fixture
def kg_settings(settings: Settings) -> Settings:
    return settings.model_copy(update={"public_base_url": BASE + "/"})


def fetch(settings: Settings) -> dict[str, Any]:
    with TestClient(research_app(settings)) as client:
        response = client.get("/api/v1/knowledge-graph")
    assert response.status_code == 200, response.text
    assert response.headers["content-type"].startswith("application/ld+json")
    document: dict[str, Any] = response.json()
    return document


def edge_terms(context: dict[str, Any]) -> set[str]:
    return {k for k, v in context.items() if isinstance(v, dict) and v.get("@type") == "@id"}


def check_shape(document: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The JSON-LD shape every graph has; the nodes by id."""
    assert set(document) == {"@context", "@graph"}
    context = document["@context"]
    assert context["@vocab"] == f"{BASE}/vocab#"
    assert context["@base"] == f"{BASE}/kg/"
    nodes = {}
    for node in document["@graph"]:
        assert isinstance(node.get("@id"), str), node
        assert node["@id"], node
        assert isinstance(node.get("@type"), str), node
        assert node["@type"], node
        assert node["@id"] not in nodes, f"{node['@id']} twice"
        nodes[node["@id"]] = node
    edges = edge_terms(context)
    assert edges >= {"targets", "hasAffordance", "learnedIn", "hasAttribute", "heatmap"}
    for node in nodes.values():
        for term in edges & set(node):
            assert isinstance(node[term], list), (node["@id"], term)
            for target in node[term]:
                assert target in nodes, f"{node['@id']} {term} {target}: no such node"
    return nodes


def test_graph_with_a_current_model(kg_settings: Settings, session_factory: SessionFactory) -> None:
    old = store_model(session_factory, presence_params())
    current = store_model(session_factory, REFERENCE_PARAMS)
    store_heatmaps(session_factory, current, ["watching", "walking"])
    store_heatmaps(session_factory, current, ["room-a"], kind="cost_map")
    nodes = check_shape(fetch(kg_settings))

    watching = nodes["activity/watching"]
    assert watching["@type"] == "ActivityType"
    assert watching["atADistance"] is True
    assert watching["targets"] == ["object/tv"]
    assert "person" in nodes["activity/interacting"]["targets"]
    affordance = nodes[watching["hasAffordance"][0]]
    assert affordance["@type"] == "PlanningAffordance"
    assert affordance["ofActivity"] == ["activity/watching"]
    assert affordance["learnedIn"] == [f"model/{current}"]
    assert set(affordance["parameters"]) == {"human", "target", "edge"}
    assert affordance["prior"] == pytest.approx(float(REFERENCE_PARAMS.eta[1]))
    heatmap = f"{BASE}/media/heatmaps/v{current}/activity_heatmap-watching.png"
    assert affordance["heatmap"] == [heatmap]
    assert nodes[heatmap]["@type"] == "Heatmap"
    assert not any("cost_map" in node_id for node_id in nodes)  # a room's, not an affordance's
    assert nodes["affordance/sitting/v" + str(current)]["parameters"]["distance"]
    types = {n["@type"] for n in nodes.values()}
    assert types == {
        "ActivityType",
        "PlanningAffordance",
        "ObjectType",
        "ObjectAttribute",
        "Person",
        "Heatmap",
        "ModelVersion",
    }
    assert {n["name"] for n in nodes.values() if n["@type"] == "ActivityType"} == set(ActivityType)
    assert {n["name"] for n in nodes.values() if n["@type"] == "ObjectType"} == set(ObjectType)
    assert nodes["object/tv"]["hasAttribute"] == ["attribute/electronic", "attribute/fragile"]
    assert nodes[f"model/{current}"]["isCurrent"] is True
    assert nodes[f"model/{old}"]["isCurrent"] is False
    # Only the current model's affordances: the old one had presence, this one has not.
    assert not any(n["@id"].startswith("affordance/presence") for n in nodes.values())


def test_presence_affordance_hangs_off_the_person(
    kg_settings: Settings, session_factory: SessionFactory
) -> None:
    current = store_model(session_factory, presence_params())
    nodes = check_shape(fetch(kg_settings))
    presence = nodes[f"affordance/presence/v{current}"]
    assert presence["aroundPerson"] == ["person"]
    assert "ofActivity" not in presence


def test_graph_without_a_model(kg_settings: Settings, engine: object) -> None:
    nodes = check_shape(fetch(kg_settings))
    assert not any(n["@type"] in {"PlanningAffordance", "ModelVersion"} for n in nodes.values())
    assert "hasAffordance" not in nodes["activity/watching"]


def test_check_shape_catches_a_dangling_edge() -> None:
    document = {
        "@context": context(BASE),
        "@graph": [{"@id": "activity/watching", "@type": "ActivityType", "targets": ["object/tv"]}],
    }
    with pytest.raises(AssertionError, match="no such node"):
        check_shape(document)
