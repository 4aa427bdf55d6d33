"""PlanIt's concepts as a JSON-LD knowledge graph (the paper shared them with RoboBrain).

Nodes: the activity types, the current model's planning affordances (their
parameters, prior and heatmaps), object types and their attributes, a person
(what ``interacting`` targets), the heatmap images and the model versions; when
the current model has a manipulation model, its attribute pairs (held attribute
→ target attribute, their parameters and prior, the held attribute's heat
cloud), the attributes they name and the person's parts.
Edges are properties whose value is a node's ``@id`` (``@type: @id`` in the
context). Every term is documented in docs/api.md ("Knowledge graph").
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.models import Artefact, ModelVersion
from app.services.learning import current_version
from app.services.manipulation_learning import version_pair_params
from app.services.manipulation_pictures import CLOUD_KIND
from planit.affordance.params import Component, params_from_json, params_to_json
from planit.manipulation.params import PAIRS, pair_name
from planit.manipulation.params import params_to_json as pairs_to_json
from planit.manipulation.spec import HUMAN_ATTRIBUTES
from planit.world.vocabulary import ACTIVITY_TARGETS, OBJECT_KINDS, ActivityType, ObjectType

#: Most model versions listed (the newest); a graph is a summary, /api/v1/models pages
#: through them all (``before=``).
MAX_MODEL_VERSIONS = 100
#: Terms whose values are links to other nodes.
EDGE_TERMS = (
    "targets",
    "hasAffordance",
    "ofActivity",
    "aroundPerson",
    "learnedIn",
    "heatmap",
    "hasAttribute",
    "ofModel",
    "heldAttribute",
    "targetAttribute",
    "partOf",
)
PERSON_ID = "person"
#: The artefacts that picture one affordance (app.services.learning.publish_heatmaps).
AFFORDANCE_IMAGE_KINDS = frozenset({"activity_heatmap", "edge_curve"})


def context(public_base_url: str) -> dict[str, Any]:
    """The ``@context``: our vocabulary under ``{base}/vocab#``, node ids under ``{base}/kg/``."""
    base = public_base_url.rstrip("/")
    terms: dict[str, Any] = {
        "@version": 1.1,
        "@vocab": f"{base}/vocab#",
        "@base": f"{base}/kg/",
        "xsd": "http://www.w3.org/2001/XMLSchema#",
        "parameters": {"@type": "@json"},
        "defaultSizeM": {"@type": "@json"},
        "createdAt": {"@type": "xsd:dateTime"},
        "publishedAt": {"@type": "xsd:dateTime"},
    }
    for term in EDGE_TERMS:
        terms[term] = {"@type": "@id", "@container": "@set"}
    return terms


def _id(kind: str, name: str | int) -> str:
    return f"{kind}/{name}"


def _activity_nodes(affordances: dict[str, str]) -> list[dict[str, Any]]:
    nodes = []
    for activity in ActivityType:
        targets = sorted(
            PERSON_ID if t == "human" else _id("object", t) for t in ACTIVITY_TARGETS[activity]
        )
        node: dict[str, Any] = {
            "@id": _id("activity", activity.value),
            "@type": "ActivityType",
            "name": activity.value,
            "atADistance": activity.at_a_distance,
            "targets": targets,
        }
        if activity.value in affordances:
            node["hasAffordance"] = [affordances[activity.value]]
        nodes.append(node)
    return nodes


def _object_nodes() -> list[dict[str, Any]]:
    nodes: list[dict[str, Any]] = []
    attributes: set[str] = set()
    for object_type in ObjectType:
        kind = OBJECT_KINDS[object_type]
        attributes.update(kind.attributes)
        nodes.append(
            {
                "@id": _id("object", object_type.value),
                "@type": "ObjectType",
                "name": object_type.value,
                "obstacle": kind.obstacle,
                "seat": kind.seat,
                "onTop": kind.on_top,
                "inWall": kind.in_wall,
                "defaultSizeM": {"width": kind.width, "depth": kind.depth, "height": kind.height},
                "hasAttribute": [_id("attribute", a) for a in kind.attributes],
            }
        )
    nodes += [
        {"@id": _id("attribute", a), "@type": "ObjectAttribute", "name": a}
        for a in sorted(attributes)
    ]
    nodes.append({"@id": PERSON_ID, "@type": "Person", "name": "human"})
    return nodes


def _model_nodes(versions: list[ModelVersion], base: str) -> list[dict[str, Any]]:
    return [
        {
            "@id": _id("model", v.id),
            "@type": "ModelVersion",
            "isCurrent": v.is_current,
            "createdAt": v.created_at.isoformat(),
            **({"publishedAt": v.published_at.isoformat()} if v.published_at else {}),
            "nLabels": v.n_labels,
            "nIter": v.n_iter,
            "converged": v.converged,
            "apiUrl": f"{base}/api/v1/models/{v.id}",
        }
        for v in versions
    ]


def _affordance_nodes(
    session: Session, version: ModelVersion, base: str
) -> tuple[list[dict[str, Any]], dict[str, str]]:
    """The current model's affordances and heatmaps, and each activity's affordance id."""
    try:
        doc = params_to_json(params_from_json(version.parameters))
    except ValueError:
        return [], {}  # a version this code cannot read has no affordances to show
    # Room cost maps are keyed by environment id, not by component: they are not an
    # affordance's, and there is one per room drawn, so they are not even read.
    artefacts = list(
        session.scalars(
            select(Artefact)
            .where(
                Artefact.model_version_id == version.id,
                Artefact.kind.in_(sorted(AFFORDANCE_IMAGE_KINDS)),
            )
            .order_by(Artefact.kind, Artefact.key)
        )
    )
    model_id = _id("model", version.id)
    nodes: list[dict[str, Any]] = []
    by_activity: dict[str, str] = {}
    for component, parameters in doc["activities"].items():
        node_id = f"affordance/{component}/v{version.id}"
        images = [a for a in artefacts if a.key == component]
        node: dict[str, Any] = {
            "@id": node_id,
            "@type": "PlanningAffordance",
            "name": component,
            "parameters": parameters,
            "prior": doc["eta"][component],
            "learnedIn": [model_id],
            "heatmap": [f"{base}/media/{a.path}" for a in images],
        }
        if component == Component.presence.value:
            node["aroundPerson"] = [PERSON_ID]
        else:
            node["ofActivity"] = [_id("activity", component)]
            by_activity[component] = node_id
        nodes.append(node)
    nodes += [
        {
            "@id": f"{base}/media/{a.path}",
            "@type": "Heatmap",
            "kind": a.kind,
            "key": a.key,
            "encodingFormat": a.media_type,
            "ofModel": [model_id],
        }
        for a in artefacts
        if a.key in doc["activities"]
    ]
    return nodes, by_activity


def _manipulation_nodes(
    session: Session, version: ModelVersion, base: str, known_attributes: set[str]
) -> list[dict[str, Any]]:
    """The current version's manipulation pairs, the attributes they name that the navigation
    vocabulary lacks (a person's parts with ``partOf``), and the reference heat clouds."""
    try:
        params = version_pair_params(version.parameters)
    except ValueError:
        return []  # unreadable: nothing to show, as for the affordances
    if params is None:
        return []
    model_id = _id("model", version.id)
    clouds = {
        a.key: a
        for a in session.scalars(
            select(Artefact).where(
                Artefact.model_version_id == version.id, Artefact.kind == CLOUD_KIND
            )
        )
    }
    doc = pairs_to_json(params)
    nodes: list[dict[str, Any]] = []
    for i, (held, target) in enumerate(PAIRS):
        name = pair_name(i)
        numbers = doc[name]
        cloud = clouds.get(held.value)
        nodes.append(
            {
                "@id": f"manipulation/{name}/v{version.id}",
                "@type": "ManipulationPreference",
                "name": name,
                "heldAttribute": [_id("attribute", held.value)],
                "targetAttribute": [_id("attribute", target.value)],
                "parameters": {k: v for k, v in numbers.items() if k != "eta"},
                "prior": numbers["eta"],
                "learnedIn": [model_id],
                "heatmap": [] if cloud is None else [f"{base}/media/{cloud.path}"],
            }
        )
    named = sorted({a.value for pair in PAIRS for a in pair} - known_attributes)
    for attribute in named:
        if attribute in {a.value for a in HUMAN_ATTRIBUTES}:
            nodes.append(
                {
                    "@id": _id("attribute", attribute),
                    "@type": "PersonPart",
                    "name": attribute,
                    "partOf": [PERSON_ID],
                }
            )
        else:
            nodes.append(
                {"@id": _id("attribute", attribute), "@type": "ObjectAttribute", "name": attribute}
            )
    nodes += [
        {
            "@id": f"{base}/media/{a.path}",
            "@type": "Heatmap",
            "kind": a.kind,
            "key": a.key,
            "encodingFormat": a.media_type,
            "ofModel": [model_id],
        }
        for a in sorted(clouds.values(), key=lambda a: a.key)
    ]
    return nodes


def knowledge_graph(session: Session, public_base_url: str) -> dict[str, Any]:
    """The whole graph as one JSON-LD document: ``{"@context": …, "@graph": [nodes]}``."""
    base = public_base_url.rstrip("/")
    versions = list(
        session.scalars(
            select(ModelVersion).order_by(ModelVersion.id.desc()).limit(MAX_MODEL_VERSIONS)
        )
    )
    current = current_version(session)
    if current is not None and current.id not in {v.id for v in versions}:
        versions.append(current)
    affordances: list[dict[str, Any]] = []
    by_activity: dict[str, str] = {}
    if current is not None:
        affordances, by_activity = _affordance_nodes(session, current, base)
    objects = _object_nodes()
    known = {n["name"] for n in objects if n["@type"] == "ObjectAttribute"}
    manipulation = [] if current is None else _manipulation_nodes(session, current, base, known)
    graph = [
        *_activity_nodes(by_activity),
        *affordances,
        *objects,
        *manipulation,
        *_model_nodes(versions, base),
    ]
    return {"@context": context(public_base_url), "@graph": graph}
