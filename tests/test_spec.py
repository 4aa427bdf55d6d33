"""The environment spec accepts real rooms and rejects impossible ones, naming the field."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any

import pytest
from pydantic import ValidationError

from planit.world.spec import EnvironmentSpec, json_schema
from tests.helpers import REPO_ROOT
from tests.world_fixtures import base_spec, human_index, object_index

Mutation = Callable[[dict[str, Any]], None]


def test_the_hand_made_room_is_valid() -> None:
    spec = EnvironmentSpec.model_validate(base_spec())
    assert len(spec.activities) == 4
    assert EnvironmentSpec.model_validate_json(spec.model_dump_json()) == spec


def _set(path: str, value: Any) -> Mutation:
    def apply(spec: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        node: Any = spec
        for key in parents:
            node = node[int(key)] if key.isdigit() else node[key]
        node[int(last) if last.isdigit() else last] = value

    return apply


def _move_human(human_id: str, x: float, y: float) -> Mutation:
    def apply(spec: dict[str, Any]) -> None:
        pose = spec["humans"][human_index(spec, human_id)]["pose"]
        pose["x"], pose["y"] = x, y

    return apply


def _move_object(object_id: str, x: float, y: float) -> Mutation:
    def apply(spec: dict[str, Any]) -> None:
        pose = spec["objects"][object_index(spec, object_id)]["pose"]
        pose["x"], pose["y"] = x, y

    return apply


def _clockwise(spec: dict[str, Any]) -> None:
    spec["room"]["outline"] = list(reversed(spec["room"]["outline"]))


def _duplicate_id(spec: dict[str, Any]) -> None:
    spec["humans"][0]["id"] = "sofa-1"


BAD_SPECS: list[tuple[str, Mutation, str]] = [
    (
        "unknown human",
        _set("activities.0.human", "ghost"),
        "activities.0.human: unknown human 'ghost'",
    ),
    (
        "unknown target",
        _set("activities.1.target", "nothing"),
        "activities.1.target: unknown object",
    ),
    (
        "wrong target type",
        _set("activities.0.target", "sofa-1"),
        "activities.0.target: watching needs a tv",
    ),
    ("proximity target far", _move_human("reacher", 3.0, 2.8), "activities.2.target: 'lamp-1' is"),
    (
        "person inside furniture",
        _move_human("talker-a", 5.35, 0.3),
        "humans.3.pose: 'talker-a' is inside objects.8",
    ),
    (
        "objects overlap",
        _move_object("chair-1", 5.5, 2.5),
        "objects.6.pose: 'chair-1' (chair) overlaps objects.4",
    ),
    (
        "object outside the room",
        _move_object("lamp-1", 6.1, 4.8),
        "objects.7.pose: 'lamp-1' (lamp) reaches outside",
    ),
    ("duplicate id", _duplicate_id, "humans.0.id: 'sofa-1' is already used by objects.1.id"),
    ("clockwise outline", _clockwise, "room.outline: vertices run clockwise"),
    ("NaN coordinate", _set("objects.1.pose.x", math.nan), "objects.1.pose.x"),
    ("negative size", _set("objects.1.width", -1.0), "objects.1.width"),
    ("unknown object type", _set("objects.1.type", "spaceship"), "objects.1.type"),
    ("sitting without a seat", _set("humans.0.seat", None), "humans.0.seat: a sitting human needs"),
    (
        "seat that is no seat",
        _set("humans.1.seat", "lamp-1"),
        "humans.1.seat: nobody sits on a lamp",
    ),
    ("laptop on nothing", _set("objects.5.on", None), "objects.5.on: a laptop rests on something"),
    (
        "talking to oneself",
        _set("activities.3.target", "talker-a"),
        "activities.3.target: 'talker-a' cannot",
    ),
    (
        "door off the wall",
        _move_object("door-1", 3.0, 1.0),
        "objects.0.pose: a door belongs in a wall",
    ),
    (
        "people in each other",
        _move_human("talker-b", 2.2, 1.5),
        "humans.4.pose: 'talker-b' stands in humans.3",
    ),
    ("unknown field", _set("objects.2.colour", "red"), "objects.2.colour"),
    ("tiny room", _set("room.outline", [[0, 0], [0.5, 0], [0.5, 0.5]]), "room.outline: encloses"),
]


@pytest.mark.parametrize(
    ("mutate", "message"),
    [(m, msg) for _, m, msg in BAD_SPECS],
    ids=[name for name, _, _ in BAD_SPECS],
)
def test_bad_specs_are_rejected_naming_the_field(mutate: Mutation, message: str) -> None:
    spec = base_spec()
    mutate(spec)
    with pytest.raises(ValidationError) as caught:
        EnvironmentSpec.model_validate(spec)
    assert message in str(caught.value)


def test_published_json_schema_is_current() -> None:
    committed = json.loads((REPO_ROOT / "docs" / "schema" / "environment.schema.json").read_text())
    assert committed == json_schema(), (
        "regenerate with: python -m planit.world.spec > docs/schema/environment.schema.json"
    )
