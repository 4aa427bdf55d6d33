"""Every operation in ``/openapi.json`` is documented, and every example in it is valid.

For each operation: a non-empty description; a JSON request body with at least one
example; each 2xx JSON response with at least one example. An example may sit on the
media type (``example`` or ``examples``) or on the schema it uses (inline, or the
component a ``$ref`` names). "JSON" means ``application/json`` or a ``+json`` type;
a 2xx of other types only (PNG, NumPy, ndjson streams) needs no example.

Then every example in the document (JSON media types, parameters, and any schema or
sub-schema with ``examples``) must validate against the schema it belongs to,
``$ref``s resolved against ``components`` (OpenAPI 3.1 schemas are JSON Schema 2020-12;
``format`` is checked too, so a date-time must be one). Each failure message lists
every offending place, not only the first.

Examples on non-JSON media types are not validated: an ndjson stream's schema is the
body as a string while its example shows one record as an object, so no JSON Schema
check applies to it.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import jsonschema_rs
import pytest
from pydantic import BaseModel, TypeAdapter

from app.api.health import UNAVAILABLE_EXAMPLE, Health, Readiness
from app.main import create_app
from app.schemas.crowd import (
    LabelSubmissionIn,
    LabelSubmissionOut,
    ProgressOut,
    SessionOut,
    SessionStartIn,
)
from app.schemas.models import EXAMPLE_SUMMARIES, ModelSummaryOut, ModelVersionOut
from app.settings import Settings

HTTP_METHODS = ("get", "put", "post", "delete", "options", "head", "patch", "trace")


@pytest.fixture(scope="module")
def document(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The app's OpenAPI document (no server, no database access: only routes are read)."""
    tmp_path: Path = tmp_path_factory.mktemp("openapi")
    app = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'x.db'}"))
    return app.openapi()


def operations(document: dict[str, Any]) -> Iterator[tuple[str, dict[str, Any]]]:
    """("METHOD /path", operation object) for every operation of the document."""
    for path, item in document["paths"].items():
        for method in HTTP_METHODS:
            if method in item:
                yield f"{method.upper()} {path}", item[method]


def is_json(media_type: str) -> bool:
    base = media_type.split(";", 1)[0].strip().lower()
    return base == "application/json" or base.endswith("+json")


def component(document: dict[str, Any], ref: str) -> dict[str, Any]:
    """The object a local ``$ref`` ("#/components/schemas/Name") points at."""
    assert ref.startswith("#/"), ref
    node: Any = document
    for part in ref[2:].split("/"):
        node = node[part.replace("~1", "/").replace("~0", "~")]
    assert isinstance(node, dict), ref
    return node


def has_example(document: dict[str, Any], media: dict[str, Any]) -> bool:
    """Whether a media type object carries an example, itself or through its schema."""
    if "example" in media or media.get("examples"):
        return True
    schema = media.get("schema", {})
    if schema.get("examples"):
        return True
    return "$ref" in schema and bool(component(document, schema["$ref"]).get("examples"))


def undocumented(document: dict[str, Any]) -> list[str]:
    """One line per missing description or example."""
    problems: list[str] = []
    for name, operation in operations(document):
        if not str(operation.get("description", "")).strip():
            problems.append(f"{name}: no description (give the route function a docstring)")
        body = operation.get("requestBody", {}).get("content", {})
        for media_type, media in body.items():
            if is_json(media_type) and not has_example(document, media):
                problems.append(f"{name}: request body {media_type} has no example")
        for code, response in operation.get("responses", {}).items():
            if not str(code).startswith("2"):
                continue
            for media_type, media in response.get("content", {}).items():
                if is_json(media_type) and not has_example(document, media):
                    problems.append(f"{name}: response {code} {media_type} has no example")
    return problems


def schema_examples(schema: Any, where: str) -> Iterator[tuple[str, dict[str, Any], Any]]:
    """(place, schema, example) for every ``examples`` entry of ``schema`` and its sub-schemas."""
    if isinstance(schema, list):
        for i, item in enumerate(schema):
            yield from schema_examples(item, f"{where}/{i}")
        return
    if not isinstance(schema, dict):
        return
    examples = schema.get("examples")
    if isinstance(examples, list):
        for i, example in enumerate(examples):
            yield f"{where} examples[{i}]", schema, example
    for key, value in schema.items():
        if key in ("examples", "default", "const", "enum"):
            continue  # values, not sub-schemas
        if key == "properties" and isinstance(value, dict):
            for prop, sub in value.items():
                yield from schema_examples(sub, f"{where}/properties/{prop}")
        else:
            yield from schema_examples(value, f"{where}/{key}")


def media_examples(media: dict[str, Any], where: str) -> Iterator[tuple[str, dict[str, Any], Any]]:
    """(place, schema, example) for the ``example``/``examples`` of a media type or parameter."""
    schema = media.get("schema", {})
    if "example" in media:
        yield f"{where} example", schema, media["example"]
    for key, named in (media.get("examples") or {}).items():
        if "value" in named:
            yield f"{where} examples.{key}", schema, named["value"]
    yield from schema_examples(schema, f"{where} schema")


def all_examples(document: dict[str, Any]) -> Iterator[tuple[str, dict[str, Any], Any]]:
    """Every example in the document, with the schema it must satisfy."""
    for name, schema in document.get("components", {}).get("schemas", {}).items():
        yield from schema_examples(schema, f"#/components/schemas/{name}")
    for name, operation in operations(document):
        for parameter in operation.get("parameters", []):
            yield from media_examples(parameter, f"{name} parameter {parameter.get('name')}")
        body = operation.get("requestBody", {}).get("content", {})
        for media_type, media in body.items():
            if is_json(media_type):
                yield from media_examples(media, f"{name} request body {media_type}")
        for code, response in operation.get("responses", {}).items():
            for media_type, media in response.get("content", {}).items():
                if is_json(media_type):
                    yield from media_examples(media, f"{name} response {code} {media_type}")


def invalid_examples(document: dict[str, Any]) -> list[str]:
    """One line per example that does not validate against its schema (and why)."""
    components = document.get("components", {})
    problems: list[str] = []
    for where, schema, example in all_examples(document):
        # Local refs ("#/components/...") resolve against the root, so carry components along.
        rooted = {**schema, "components": components}
        validator = jsonschema_rs.Draft202012Validator(rooted, validate_formats=True)
        for error in validator.iter_errors(example):
            at = "/".join(str(p) for p in error.instance_path) or "(root)"
            problems.append(f"{where}: at {at}: {error.message}")
    return problems


def test_every_operation_has_a_description_and_examples(document: dict[str, Any]) -> None:
    problems = undocumented(document)
    assert not problems, "undocumented operations:\n" + "\n".join(problems)


def test_every_example_validates_against_its_schema(document: dict[str, Any]) -> None:
    examples = list(all_examples(document))
    assert len(examples) >= len(list(operations(document)))  # the walk finds them at all
    problems = invalid_examples(document)
    assert not problems, "invalid examples:\n" + "\n".join(problems)


def test_the_checks_catch_a_missing_example_and_an_invalid_one(document: dict[str, Any]) -> None:
    broken: dict[str, Any] = {
        "openapi": "3.1.0",
        "paths": {
            "/things": {
                "post": {
                    "requestBody": {
                        "content": {
                            "application/json": {"schema": {"$ref": "#/components/schemas/In"}}
                        }
                    },
                    "responses": {
                        "201": {
                            "content": {
                                "application/json": {
                                    "schema": {"type": "array", "items": {"type": "integer"}},
                                    "example": [1, "two"],
                                }
                            }
                        }
                    },
                }
            }
        },
        "components": {
            "schemas": {
                "In": {
                    "type": "object",
                    "properties": {"at": {"type": "string", "format": "date-time"}},
                }
            }
        },
    }
    assert undocumented(broken) == [
        "POST /things: no description (give the route function a docstring)",
        "POST /things: request body application/json has no example",
    ]
    broken["components"]["schemas"]["In"]["examples"] = [
        {"at": "yesterday"},
        {"at": "2026-05-04T10:00:00Z"},
    ]
    assert undocumented(broken)[1:] == []
    problems = invalid_examples(broken)
    assert len(problems) == 2, problems
    assert problems[0].startswith("#/components/schemas/In examples[0]: at at:")
    assert problems[1].startswith("POST /things response 201 application/json example: at 1:")


@pytest.mark.parametrize(
    "model",
    [
        Health,
        Readiness,
        SessionStartIn,
        SessionOut,
        ProgressOut,
        LabelSubmissionIn,
        LabelSubmissionOut,
        ModelVersionOut,
        ModelSummaryOut,
    ],
)
def test_model_examples_are_valid_instances(model: type[BaseModel]) -> None:
    # Beyond the JSON schema: the model's own validation (strict fields, validators) accepts them.
    extra = model.model_config.get("json_schema_extra")
    assert isinstance(extra, dict)
    examples = extra.get("examples")
    assert isinstance(examples, list)
    assert examples
    for example in examples:
        model.model_validate_json(TypeAdapter(Any).dump_json(example))


def test_route_level_examples_are_valid_instances() -> None:
    Readiness.model_validate(UNAVAILABLE_EXAMPLE)
    TypeAdapter(list[ModelSummaryOut]).validate_python(EXAMPLE_SUMMARIES)
