"""The OpenAPI document names every error a route answers, and each body is ``ErrorOut``.

Each request below provokes one 4xx the issue found undocumented (a crowd route's 401,
a label's 409, a 413, a model's 404, …) or answered outside the contract (an
unparsable body's 400); the test checks that the operation documents that status and
that the body validates against the schema the document gives for it.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import jsonschema_rs
import pytest
from fastapi import HTTPException, status
from fastapi.testclient import TestClient

from app.api.openapi import raised_statuses
from app.db import SessionFactory
from app.main import create_app
from app.services import labels
from app.services.errors import Conflict, NotFound
from app.settings import Settings
from tests.crowd_fixtures import seed_trajectories

#: Bodies FastAPI cannot read as JSON, each of which it answered with a bare 400.
UNPARSABLE = {
    "not UTF-8": b'{"consent": "\xff"}',
    "an integer of 5000 digits": b'{"consent": ' + b"1" * 5000 + b"}",
    "nesting 100000 deep": b"[" * 100_000,
}


@pytest.fixture
def client(settings: Settings, session_factory: SessionFactory) -> Iterator[TestClient]:
    seed_trajectories(session_factory, 2, n_gold=0)
    crowd = settings.model_copy(update={"crowd_gold_rate": 0.0, "max_request_bytes": 200_000})
    with TestClient(create_app(crowd)) as test_client:
        yield test_client


@pytest.fixture
def document(client: TestClient) -> dict[str, Any]:
    response = client.get("/openapi.json")
    assert response.status_code == 200
    loaded: dict[str, Any] = response.json()
    return loaded


def assert_documented(
    document: dict[str, Any], method: str, path: str, response: Any, code: int
) -> None:
    """``response`` has status ``code``, which the operation documents, with a valid body."""
    assert response.status_code == code, response.text
    responses = document["paths"][path][method]["responses"]
    assert str(code) in responses, f"{method.upper()} {path}: {code} is not documented"
    content = responses[str(code)]["content"]
    assert list(content) == ["application/json"]
    assert response.headers["content-type"].startswith("application/json")
    schema = {**content["application/json"]["schema"], "components": document["components"]}
    errors = [
        e.message for e in jsonschema_rs.Draft202012Validator(schema).iter_errors(response.json())
    ]
    assert not errors, f"{method.upper()} {path} {code}: {errors}"


def start(client: TestClient, worker: str) -> tuple[dict[str, str], dict[str, Any]]:
    """A session for ``worker``: its auth header and its current task."""
    started = client.post("/api/v1/crowd/sessions", json={"consent": True, "worker_id": worker})
    assert started.status_code == 201, started.text
    client.cookies.clear()
    auth = {"Authorization": f"Bearer {started.json()['token']}"}
    task = client.get("/api/v1/crowd/progress", headers=auth).json()["task"]
    return auth, task


def label_body(task: dict[str, Any], client_id: str) -> dict[str, Any]:
    return {
        "client_submission_id": client_id,
        "assignment_id": task["assignment_id"],
        "trajectory_id": task["trajectory_id"],
        "segments": [{"start_s": 0.0, "end_s": 0.8, "label": "good"}],
    }


@pytest.mark.parametrize("what", list(UNPARSABLE))
def test_an_unparsable_body_is_a_documented_422(
    client: TestClient, document: dict[str, Any], what: str
) -> None:
    response = client.post(
        "/api/v1/crowd/sessions",
        content=UNPARSABLE[what],
        headers={"content-type": "application/json"},
    )
    assert_documented(document, "post", "/api/v1/crowd/sessions", response, 422)
    body = response.json()
    assert body["detail"].startswith("body: not valid JSON")
    assert body["errors"] == [
        {"field": "body", "message": body["detail"].removeprefix("body: "), "type": "json_invalid"}
    ]


@pytest.mark.parametrize("path", ["/crowd/start", "/crowd/finish", "/admin/login"])
def test_an_unreadable_form_is_a_422(client: TestClient, path: str) -> None:
    """A multipart body without a boundary, which Starlette answers with a bare 400."""
    response = client.post(path, content=b"x", headers={"content-type": "multipart/form-data"})
    assert response.status_code == 422, response.text
    message = "not a readable form: Missing boundary in multipart."
    assert response.json() == {
        "detail": f"body: {message}",
        "errors": [{"field": "body", "message": message, "type": "form_invalid"}],
    }


def test_a_syntax_error_says_where(client: TestClient, document: dict[str, Any]) -> None:
    response = client.post(
        "/api/v1/labels", content=b"{bad", headers={"content-type": "application/json"}
    )
    assert_documented(document, "post", "/api/v1/labels", response, 422)
    assert response.json()["errors"][0]["type"] == "json_invalid"


def test_every_422_has_a_string_detail(client: TestClient, document: dict[str, Any]) -> None:
    # FastAPI's own 422 body has a list in ``detail``; ours always a string.
    refused = client.post("/api/v1/crowd/sessions", json={"consent": False})
    assert_documented(document, "post", "/api/v1/crowd/sessions", refused, 422)
    invalid = client.post("/api/v1/labels", json={"segments": "none"})
    assert_documented(document, "post", "/api/v1/labels", invalid, 422)
    huge = client.get("/api/v1/models/99999999999999999999")
    assert_documented(document, "get", "/api/v1/models/{version_id}", huge, 422)
    for response in (refused, invalid, huge):
        assert isinstance(response.json()["detail"], str)
    schema = document["components"]["schemas"]["ErrorOut"]
    assert schema["properties"]["detail"]["type"] == "string"
    assert "HTTPValidationError" not in document["components"]["schemas"]


def test_the_crowds_errors_are_documented(client: TestClient, document: dict[str, Any]) -> None:
    anonymous = client.get("/api/v1/crowd/progress")
    assert_documented(document, "get", "/api/v1/crowd/progress", anonymous, 401)
    auth, task = start(client, "W1")
    body = label_body(task, "client-1")
    assert client.post("/api/v1/labels", json=body, headers=auth).status_code == 201
    again = client.post(
        "/api/v1/labels", json={**body, "client_submission_id": "client-2"}, headers=auth
    )
    assert_documented(document, "post", "/api/v1/labels", again, 409)
    other, _ = start(client, "W2")
    stolen = client.post("/api/v1/labels", json=label_body(task, "client-3"), headers=other)
    # Another session's task is not one of this session's (docs/crowd.md, "Abuse cases").
    assert stolen.status_code == 404
    assert_documented(document, "post", "/api/v1/labels", stolen, 404)
    missing = client.post(
        "/api/v1/labels",
        json={**label_body(task, "client-4"), "assignment_id": 10**6},
        headers=auth,
    )
    assert_documented(document, "post", "/api/v1/labels", missing, 404)
    unsigned = client.post("/api/v1/labels", json=body)
    assert_documented(document, "post", "/api/v1/labels", unsigned, 401)


def test_a_body_over_the_limit_is_a_documented_413(
    client: TestClient, document: dict[str, Any]
) -> None:
    response = client.post(
        "/api/v1/crowd/sessions",
        content=b" " * 300_000,
        headers={"content-type": "application/json"},
    )
    assert_documented(document, "post", "/api/v1/crowd/sessions", response, 413)


def test_the_research_errors_are_documented(client: TestClient, document: dict[str, Any]) -> None:
    no_model = client.get("/api/v1/models/latest")
    assert_documented(document, "get", "/api/v1/models/latest", no_model, 404)
    unknown = client.get("/api/v1/models/12")
    assert_documented(document, "get", "/api/v1/models/{version_id}", unknown, 404)
    bad_key = client.get("/api/v1/knowledge-graph", headers={"Authorization": "Bearer nope"})
    assert_documented(document, "get", "/api/v1/knowledge-graph", bad_key, 401)
    keyless = client.get("/api/v1/export/labels.jsonl")
    assert_documented(document, "get", "/api/v1/export/labels.jsonl", keyless, 401)


def test_only_errors_that_can_happen_are_documented(document: dict[str, Any]) -> None:
    def errors(method: str, path: str) -> set[int]:
        responses = document["paths"][path][method]["responses"]
        return {int(code) for code in responses if code.startswith("4")}

    assert errors("get", "/healthz") == set()  # no input: no 422
    assert errors("get", "/api/v1/crowd/progress") == {401, 403, 409, 429}
    assert errors("post", "/api/v1/labels") == {401, 403, 404, 409, 413, 415, 422, 429}
    assert errors("get", "/api/v1/environments") == {401, 422, 429}
    assert errors("get", "/api/v1/knowledge-graph") == {401, 429}
    assert errors("post", "/api/v1/plan") == {401, 403, 404, 413, 422, 429}
    for path, item in document["paths"].items():
        for method, operation in item.items():
            for code, response in operation["responses"].items():
                if code.startswith("4"):
                    # Errors are JSON even where the success is not (JSON-LD, ndjson, PNG).
                    assert list(response["content"]) == ["application/json"], (method, path)
                    assert response["content"]["application/json"]["schema"] == {
                        "$ref": "#/components/schemas/ErrorOut"
                    }
                    if code == "429":
                        assert "Retry-After" in response["headers"]


def _raises_conflict() -> None:
    raise Conflict("taken")


def _raises_http() -> None:
    raise HTTPException(status.HTTP_429_TOO_MANY_REQUESTS, "slow down")


def test_raised_statuses_follow_calls_into_app() -> None:
    assert raised_statuses(_raises_conflict) == {409}
    assert raised_statuses(_raises_http) == {429}
    assert raised_statuses(NotFound) == set()  # not a function
    # The labels route names labels.submit_labels, which raises through helpers.
    assert raised_statuses(labels.submit_labels) == {404, 409, 422}


def test_media_before_anything_was_written_is_a_404(
    settings: Settings, session_factory: SessionFactory
) -> None:
    # The media directory does not exist until the first video or heatmap is written.
    assert not settings.media_root.exists()
    with TestClient(create_app(settings)) as fresh:
        assert fresh.get("/media/videos/nothing.webm").status_code == 404
