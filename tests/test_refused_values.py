"""Values no database may hold (a NUL, a control character) never reach one: PostgreSQL
refuses NUL in text where SQLite stores it, so each check runs on both. Where one would
slip through, the error handlers answer 422, not 500."""

from __future__ import annotations

import base64
import json
import re

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from pydantic import SecretStr
from sqlalchemy import func, select
from sqlalchemy.exc import DataError

from app.api.errors import install_error_handlers
from app.db import SessionFactory, transaction
from app.main import create_app
from app.models import ApiKey
from app.services import admins, api_keys
from app.services.errors import Invalid, NotFound
from app.settings import Settings
from planit.affordance.params import REFERENCE_PARAMS
from tests.admin_fixtures import ADMIN_PASSWORD, logged_in, page_csrf
from tests.research_fixtures import seed_rooms, store_model
from tests.world_fixtures import base_spec

NUL = "\x00"


def _cursor(after: object) -> str:
    return base64.urlsafe_b64encode(json.dumps({"after": after}).encode()).decode().rstrip("=")


@pytest.mark.parametrize("after", [f"a{NUL}b", "a\nb", "x" * 65, 7])
def test_a_cursor_holding_what_no_id_holds_is_refused(
    settings: Settings, session_factory: SessionFactory, after: object
) -> None:
    seed_rooms(session_factory)
    with TestClient(create_app(settings)) as client:
        response = client.get("/api/v1/environments", params={"cursor": _cursor(after)})
        assert response.status_code == 422, response.text
        assert response.json()["field"] == "cursor"
        good = client.get("/api/v1/environments", params={"cursor": _cursor("room-a")})
        assert good.status_code == 200


def test_a_login_name_with_a_nul_is_a_wrong_login_that_counts(
    settings: Settings, session_factory: SessionFactory
) -> None:
    app = create_app(settings.model_copy(update={"admin_password": SecretStr(ADMIN_PASSWORD)}))
    with TestClient(app, follow_redirects=False) as client:
        token = re.search(r'name="csrf_token" value="([0-9a-f]+)"', client.get("/admin/login").text)
        assert token
        form = {"name": f"ada{NUL}", "password": "x" * 12, "csrf_token": token.group(1)}
        for _ in range(5):
            assert client.post("/admin/login", data=form).status_code == 401
        # Five failures from this address: even the right password waits now.
        right = {**form, "name": "admin", "password": ADMIN_PASSWORD}
        assert client.post("/admin/login", data=right).status_code == 429


def test_names_with_control_characters_are_refused(session_factory: SessionFactory) -> None:
    with transaction(session_factory) as session:
        for name in (f"pg{NUL}key", "tab\tkey"):
            with pytest.raises(Invalid, match="printable"):
                api_keys.create(session, name)
            with pytest.raises(NotFound):
                api_keys.find(session, name)
        for name in ("\udcff", "\u00b2"):  # a lone surrogate; a digit that is not an id
            with pytest.raises(NotFound):
                api_keys.find(session, name)
        # A key named before names had to be printable is still found by its name.
        session.add(ApiKey(name="legacy\tkey", prefix="planit_x", key_hash="0" * 64))
        session.flush()
        assert api_keys.find(session, "legacy\tkey").name == "legacy\tkey"
        with pytest.raises(Invalid, match="printable"):
            admins.create(session, f"ada{NUL}", "a long enough password")
        assert admins.find(session, f"ada{NUL}") is None
        assert admins.verify(session, f"ada{NUL}", "a long enough password") is None


def test_the_keys_page_refuses_a_nul_name(
    settings: Settings, session_factory: SessionFactory
) -> None:
    with logged_in(settings) as client:
        csrf = page_csrf(client, "/admin/keys")
        response = client.post("/admin/keys", data={"name": f"pg{NUL}key", "csrf_token": csrf})
        assert response.status_code == 422
        assert "printable" in response.text
    with session_factory() as session:
        assert session.scalar(select(func.count()).select_from(ApiKey)) == 0


class _ServerError(Exception):
    """A DBAPI error as psycopg raises it from the server, with its SQLSTATE."""

    def __init__(self, sqlstate: str) -> None:
        super().__init__(sqlstate)
        self.sqlstate = sqlstate


@pytest.mark.parametrize(
    ("orig", "status"),
    [
        (ValueError("PostgreSQL text fields cannot contain NUL (0x00) bytes"), 422),
        (_ServerError("22021"), 422),  # character_not_in_repertoire
        (ValueError("timestamp too large (after year 10K)"), 500),  # the driver's, not text
        (_ServerError("22012"), 500),  # division_by_zero: a bug, not the client's value
        (_ServerError("22003"), 500),  # numeric_value_out_of_range
    ],
)
def test_text_the_database_refuses_is_a_422_and_other_data_errors_stay_500s(
    orig: Exception, status: int
) -> None:
    app = FastAPI()
    install_error_handlers(app)

    @app.get("/api/v1/probe")
    def probe() -> None:
        raise DataError("SELECT 1", {}, orig)

    with TestClient(app, raise_server_exceptions=False) as client:
        response = client.get("/api/v1/probe")
    assert response.status_code == status
    if status == 422:
        assert "cannot be stored or compared" in response.json()["detail"]


def test_an_inline_rooms_object_attributes_are_bounded(
    settings: Settings, session_factory: SessionFactory
) -> None:
    store_model(session_factory, REFERENCE_PARAMS)
    room = base_spec()
    body = {"environment": room, "waypoints": [[1.0, 1.0]]}
    with TestClient(create_app(settings)) as client:
        assert client.post("/api/v1/cost", json=body).status_code == 200
        for attributes in (["x" * 100_000], ["fragile"] * 17, [f"a{NUL}"]):
            room["objects"][0]["attributes"] = attributes
            response = client.post("/api/v1/cost", json=body)
            assert response.status_code == 422, response.text
            assert "attributes" in response.json()["detail"]
