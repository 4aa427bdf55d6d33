"""The admin annotators pages over HTTP, on the real app and a real database, logged in
through the real form: the table's stats, filters, sorting and pages, an annotator's page,
ban and unban (CSRF, 303 + flash), and hostile parameters answered 4xx, never 500."""

from __future__ import annotations

import re
from collections.abc import Iterator
from urllib.parse import unquote

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from app.db import SessionFactory, transaction
from app.models import Annotator, Assignment, AssignmentStatus, LabelSubmission
from app.pages.admin import FLASH_COOKIE
from app.pages.admin_annotators import ANNOTATORS_PER_PAGE
from app.settings import Settings
from tests.admin_fixtures import logged_in, page_csrf
from tests.annotator_fixtures import add_annotator, seed_crowd


@pytest.fixture
def client(settings: Settings, session_factory: SessionFactory) -> Iterator[TestClient]:
    """The app with the environment's admin logged in through the login form."""
    with logged_in(settings) as test_client:
        yield test_client


@pytest.fixture
def csrf(client: TestClient) -> str:
    return page_csrf(client, "/admin/annotators")


@pytest.fixture
def crowd(session_factory: SessionFactory) -> dict[str, int]:
    return seed_crowd(session_factory)


def _row(html: str, annotator_id: int) -> str:
    match = re.search(rf'<tr id="annotator-{annotator_id}" data-annotator-id=.*?</tr>', html, re.S)
    assert match, html
    return match.group(0)


def _ids(html: str) -> list[int]:
    return [int(i) for i in re.findall(r'data-annotator-id="(\d+)"', html)]


def test_the_table_shows_each_annotators_stats(client: TestClient, crowd: dict[str, int]) -> None:
    page = client.get("/admin/annotators")
    assert page.status_code == 200
    assert 'aria-current="page">Annotators' in page.text
    assert "5 annotators" in page.text
    ann = _row(page.text, crowd["ann"])
    assert "generic:ann" in ann
    assert f'href="/admin/annotators/{crowd["ann"]}"' in ann
    assert 'data-labels="2"' in ann
    assert "80% of 2" in ann  # gold agreement over two gold tasks
    assert "75% on 2" in ann  # agreement with the others on two shared trajectories
    assert "20.0" in ann  # median seconds per video
    assert "study study-1" in ann
    assert "session ps-1, ps-2" in ann
    assert 'data-status="active"' in ann
    assert re.search(r"<button type=\"submit\">Ban</button>", ann)
    dan = _row(page.text, crowd["dan"])
    assert "0% on 1" in dan
    assert "\u2013" in _row(page.text, crowd["eve"])  # no agreement (a dash): labelled alone


def test_filter_sort_and_pages(
    client: TestClient, csrf: str, crowd: dict[str, int], session_factory: SessionFactory
) -> None:
    client.post(f"/admin/annotators/{crowd['dan']}/ban", data={"csrf_token": csrf})
    banned = client.get("/admin/annotators", params={"show": "banned"})
    assert _ids(banned.text) == [crowd["dan"]]
    active = client.get("/admin/annotators", params={"show": "active"})
    assert crowd["dan"] not in _ids(active.text)
    assert len(_ids(active.text)) == 4
    gold = client.get("/admin/annotators", params={"sort": "gold"})
    assert _ids(gold.text)[0] == crowd["ann"]  # the only one with gold
    with transaction(session_factory) as session:
        for i in range(ANNOTATORS_PER_PAGE):
            add_annotator(session, f"extra-{i}")
    first = client.get("/admin/annotators")
    second = client.get("/admin/annotators", params={"page": 2})
    assert len(_ids(first.text)) == ANNOTATORS_PER_PAGE
    assert len(_ids(second.text)) == 5
    assert 'rel="next"' in first.text
    assert 'href="/admin/annotators?show=all&amp;sort=labels&amp;page=2"' in first.text
    assert 'rel="prev"' in second.text
    assert set(_ids(first.text)).isdisjoint(_ids(second.text))
    assert "No annotators match." in client.get("/admin/annotators?page=99").text


@pytest.mark.parametrize(
    "query",
    [
        "show=everyone",
        "sort=speed",
        "page=0",
        "page=100001",
        "page=x",
        "show=" + "a" * 5000,
    ],
)
def test_bad_list_parameters_are_422(client: TestClient, query: str) -> None:
    response = client.get(f"/admin/annotators?{query}")
    assert response.status_code == 422, response.text


@pytest.mark.parametrize(
    ("path", "code"),
    [
        ("/admin/annotators/999", 404),
        ("/admin/annotators/0", 422),
        (f"/admin/annotators/{2**31}", 422),
        ("/admin/annotators/abc", 422),
    ],
)
def test_bad_annotator_ids(client: TestClient, path: str, code: int) -> None:
    assert client.get(path).status_code == code


def test_an_annotators_page_lists_their_submissions(
    client: TestClient, crowd: dict[str, int], session_factory: SessionFactory
) -> None:
    page = client.get(f"/admin/annotators/{crowd['bob']}")
    assert page.status_code == 200
    assert "generic:bob" in page.text
    assert "Active." in page.text
    with session_factory() as session:
        submissions = session.execute(
            select(LabelSubmission.id, LabelSubmission.trajectory_id)
            .where(LabelSubmission.annotator_id == crowd["bob"])
            .order_by(LabelSubmission.id.desc())
        ).all()
    assert [int(i) for i in re.findall(r'data-submission-id="(\d+)"', page.text)] == [
        s.id for s in submissions
    ]
    for s in submissions:
        assert f'href="/admin/trajectories/{s.trajectory_id}"' in page.text
    ann = client.get(f"/admin/annotators/{crowd['ann']}").text
    assert "Study ids: study-1" in ann
    assert "Platform session ids: ps-1, ps-2" in ann


def test_ban_and_unban_through_the_forms(
    client: TestClient, csrf: str, crowd: dict[str, int], session_factory: SessionFactory
) -> None:
    ann = crowd["ann"]
    back = "/admin/annotators?show=all&sort=gold"
    response = client.post(
        f"/admin/annotators/{ann}/ban", params={"back": back}, data={"csrf_token": csrf}
    )
    assert response.status_code == 303
    assert response.headers["location"] == back
    flash = unquote(response.cookies[FLASH_COOKIE])
    assert f"Annotator {ann} (generic:ann) banned by admin" in flash
    listed = client.get(back)
    assert "banned by admin" in listed.text
    row = _row(listed.text, ann)
    assert 'data-status="banned"' in row
    assert re.search(r"<button type=\"submit\">Unban</button>", row)
    assert f"/admin/annotators/{ann}/unban" in row
    assert client.get(back).text.count('role="status"') == 0  # the flash shows once
    with session_factory() as session:
        annotator = session.get_one(Annotator, ann)
        assert (annotator.banned_by, annotator.banned_at is not None) == ("admin", True)
        live = session.scalar(
            select(func.count()).where(
                Assignment.annotator_id == ann, Assignment.status == AssignmentStatus.reserved
            )
        )
        assert live == 0
        assert session.scalar(select(func.count()).where(LabelSubmission.annotator_id == ann))
    page = client.get(f"/admin/annotators/{ann}")
    assert "Banned" in page.text
    again = client.post(f"/admin/annotators/{ann}/ban", data={"csrf_token": csrf})
    assert again.status_code == 303
    assert again.headers["location"] == "/admin/annotators"
    assert "already banned" in unquote(again.cookies[FLASH_COOKIE])
    lifted = client.post(
        f"/admin/annotators/{ann}/unban",
        params={"back": f"/admin/annotators/{ann}"},
        data={"csrf_token": csrf},
    )
    assert lifted.status_code == 303
    assert lifted.headers["location"] == f"/admin/annotators/{ann}"
    assert "unbanned" in unquote(lifted.cookies[FLASH_COOKIE])
    assert "Active." in client.get(f"/admin/annotators/{ann}").text
    with session_factory() as session:
        assert session.get_one(Annotator, ann).banned_at is None
    twice = client.post(f"/admin/annotators/{ann}/unban", data={"csrf_token": csrf})
    assert "is not banned" in unquote(twice.cookies[FLASH_COOKIE])


@pytest.mark.parametrize("action", ["ban", "unban"])
def test_forms_need_the_csrf_token(
    client: TestClient, crowd: dict[str, int], session_factory: SessionFactory, action: str
) -> None:
    for data in ({}, {"csrf_token": "wrong"}):
        response = client.post(f"/admin/annotators/{crowd['ann']}/{action}", data=data)
        assert response.status_code == 403
    with session_factory() as session:
        assert session.get_one(Annotator, crowd["ann"]).banned_at is None


@pytest.mark.parametrize(
    "back", ["https://evil.example/", "//evil.example/admin/annotators", "/admin/jobs", "/x"]
)
def test_back_goes_nowhere_but_our_pages(
    client: TestClient, csrf: str, crowd: dict[str, int], back: str
) -> None:
    response = client.post(
        f"/admin/annotators/{crowd['cat']}/ban", params={"back": back}, data={"csrf_token": csrf}
    )
    assert response.status_code == 303
    assert response.headers["location"] == "/admin/annotators"


@pytest.mark.parametrize("action", ["ban", "unban"])
def test_unknown_annotator_is_404(client: TestClient, csrf: str, action: str) -> None:
    response = client.post(f"/admin/annotators/999/{action}", data={"csrf_token": csrf})
    assert response.status_code == 404
    assert response.json()["detail"] == "no annotator 999"
