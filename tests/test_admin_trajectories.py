"""The admin's trajectories pages and gold from the page, over HTTP with a real login.

The ``client`` fixture logs in through the real ``/admin/login``; ``csrf`` is
that session's token, read off a page. Annotators' reliabilities are checked in
the database after each form post: making a trajectory gold rescores every
submission of it, and removing the gold reverts them.
"""

from __future__ import annotations

import datetime as dt
import json
import re
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select

from app.db import SessionFactory, transaction
from app.models import (
    Annotator,
    GoldSegment,
    LabelingSession,
    LabelSource,
    LabelSubmission,
    Trajectory,
    utcnow,
)
from app.pages import admin_trajectories as pages
from app.pages.admin import FLASH_COOKIE
from app.services import assignment, gold, labels
from app.settings import Settings
from planit.segments import Segment
from tests.admin_fixtures import assert_guarded, logged_in, page_csrf
from tests.crowd_fixtures import (
    FPS,
    VIDEO_DURATION_S,
    add_annotator,
    add_submission,
    open_session,
    seed_trajectories,
)

#: The reference the tests make gold: bad over [0.5, 1.5) s, as the crowd fixtures' gold.
REFERENCE = [{"start_s": 0.5, "end_s": 1.5, "label": "bad"}]


@pytest.fixture
def client(settings: Settings, session_factory: SessionFactory) -> Iterator[TestClient]:
    """The app with the environment's admin logged in through the login form."""
    with logged_in(settings) as test_client:
        yield test_client


@pytest.fixture
def csrf(client: TestClient) -> str:
    return page_csrf(client, "/admin/trajectories")


def _reliabilities(
    session_factory: SessionFactory, *ids: int
) -> dict[int, tuple[float | None, int]]:
    with session_factory() as session:
        rows = session.scalars(select(Annotator).where(Annotator.id.in_(ids)))
        return {
            a.id: (None if a.reliability is None else round(a.reliability, 6), a.n_gold_scored)
            for a in rows
        }


def _agreements(session_factory: SessionFactory, trajectory_id: str) -> dict[int, float | None]:
    with session_factory() as session:
        rows = session.scalars(
            select(LabelSubmission).where(LabelSubmission.trajectory_id == trajectory_id)
        )
        return {s.id: s.gold_agreement for s in rows}


@dataclass(frozen=True)
class Crowd:
    plain: str
    other: str
    gold: str
    no_video: str
    annotators: dict[str, int]
    submissions: dict[str, int]


@pytest.fixture
def crowd(session_factory: SessionFactory) -> Crowd:
    """Three trajectories with videos (the last gold) and one without; four annotators.

    On ``plain`` (not gold): ``right`` marks [0.5, 1.5) bad (score 1), ``wrong`` marks it
    all good (5), ``middle`` neutral (3), and ``left_out`` bad in an excluded submission.
    ``right`` already has one gold agreement of 0.5 on ``gold`` (reliability 0.5).
    """
    plain, other, gold_id = seed_trajectories(session_factory, 3, n_gold=1)
    no_video = "test-room-t99"
    with transaction(session_factory) as session:
        session.add(
            Trajectory(
                id=no_video,
                environment_id="test-room",
                waypoints=[[1.0, 3.2, 0.0, 0.0], [1.5, 3.2, 0.0, 1.0]],
                duration_s=1.0,
                length_m=0.5,
                speed_mps=0.5,
            )
        )
    ids = {
        name: add_annotator(session_factory, name) for name in ("right", "wrong", "middle", "out")
    }
    subs = {
        "right": add_submission(
            session_factory, ids["right"], plain, [(0.0, 0.5, "good"), (0.5, 1.5, "bad")]
        ),
        "wrong": add_submission(
            session_factory, ids["wrong"], plain, [(0.0, VIDEO_DURATION_S, "good")]
        ),
        "middle": add_submission(
            session_factory,
            ids["middle"],
            plain,
            [(0.0, 2.0, "neutral")],
            source=LabelSource.simulated,
        ),
        "out": add_submission(
            session_factory, ids["out"], plain, [(0.5, 1.5, "bad")], excluded=True
        ),
        "right_on_gold": add_submission(
            session_factory, ids["right"], gold_id, [(0.5, 1.0, "bad")], gold_agreement=0.5
        ),
    }
    return Crowd(plain, other, gold_id, no_video, ids, subs)


def _rows(html: str) -> list[str]:
    return re.findall(r'<tr id="trajectory-([^"]+)"', html)


def test_list_shows_each_trajectory_with_its_counts(client: TestClient, crowd: Crowd) -> None:
    response = client.get("/admin/trajectories")
    assert response.status_code == 200, response.text
    html = response.text
    assert _rows(html) == sorted([crowd.plain, crowd.other, crowd.gold, crowd.no_video])
    plain = html[html.index(f'id="trajectory-{crowd.plain}"') :].split("</tr>")[0]
    assert f'href="/admin/trajectories/{crowd.plain}"' in plain
    assert 'data-n-labels="4"' in plain
    assert "<td>3.0</td>" in plain  # the median of 1, 5 and 3 (the excluded one left out)
    assert "<td>rendered</td>" in plain
    assert 'data-gold="true"' in html.split(f'id="trajectory-{crowd.gold}"')[1][:40]
    assert 'aria-current="page">Trajectories' in html


@pytest.mark.parametrize(
    ("params", "expected"),
    [
        ({"gold": "yes"}, ["gold"]),
        ({"gold": "no", "rendered": "yes"}, ["plain", "other"]),
        ({"labelled": "yes"}, ["plain", "gold"]),
        ({"labelled": "no"}, ["other", "no_video"]),
        ({"rendered": "no"}, ["no_video"]),
        (
            {"environment": "test-room", "gold": "", "labelled": ""},
            ["plain", "other", "gold", "no_video"],
        ),
        ({"environment": "elsewhere"}, []),
    ],
)
def test_list_filters(
    client: TestClient, crowd: Crowd, params: dict[str, str], expected: list[str]
) -> None:
    response = client.get("/admin/trajectories", params=params)
    assert response.status_code == 200, response.text
    assert _rows(response.text) == sorted(getattr(crowd, name) for name in expected)


@pytest.mark.parametrize(
    "params",
    [
        {"gold": "maybe"},
        {"rendered": "1"},
        {"labelled": "YES"},
        {"environment": "x" * 65},
        {"environment": "drop table;"},
        {"page": "0"},
        {"page": "100001"},
    ],
)
def test_list_filters_are_bounded(client: TestClient, params: dict[str, str]) -> None:
    assert client.get("/admin/trajectories", params=params).status_code == 422


def test_list_pages(client: TestClient, session_factory: SessionFactory) -> None:
    seed_trajectories(session_factory, pages.PER_PAGE + 3)
    first = client.get("/admin/trajectories").text
    second = client.get("/admin/trajectories", params={"page": 2}).text
    assert len(_rows(first)) == pages.PER_PAGE
    assert len(_rows(second)) == 3
    assert 'href="/admin/trajectories?page=2" rel="next"' in first
    assert _rows(client.get("/admin/trajectories", params={"page": 3}).text) == []


def test_the_stacked_timeline(client: TestClient, crowd: Crowd) -> None:
    response = client.get(f"/admin/trajectories/{crowd.plain}")
    assert response.status_code == 200, response.text
    html = response.text
    plain = crowd.plain
    assert (
        f'<video id="video" src="/media/videos/{plain}.webm" poster="/media/videos/{plain}.jpg"'
        in html
    )
    assert 'id="timeline"' in html
    subs = crowd.submissions
    rows = [int(i) for i in re.findall(r'data-submission-id="(\d+)"', html)]
    assert rows == [subs["right"], subs["wrong"], subs["middle"], subs["out"]]
    assert "data-gold" not in html  # not gold yet
    assert re.search(r'id="ground-truth-score" data-score="3.0">3.0<', html)
    for name in ("right", "wrong", "middle", "out"):
        assert f'href="/admin/annotators/{crowd.annotators[name]}"' in html
    # The bad segment of "right" over [0.5, 1.5) of the 2.1 s video.
    left, width = 100 * 0.5 / VIDEO_DURATION_S, 100 * 1.0 / VIDEO_DURATION_S
    assert f'class="segment bad" style="left: {left:.4f}%; width: {width:.4f}%"' in html
    assert 'class="lane excluded"' in html
    found = re.search(r'id="timeline-config">(.*?)</script>', html)
    assert found
    config = json.loads(found.group(1))
    assert config["fps"] == FPS
    assert config["gold"] == []
    assert re.search(r'<script src="/static/admin-timeline\.js\?v=\w+" defer>', html)
    assert 'action="/admin/trajectories/' + plain + '/gold"' in html
    assert "Remove the gold" not in html


def test_a_gold_trajectory_has_a_gold_row(client: TestClient, crowd: Crowd) -> None:
    html = client.get(f"/admin/trajectories/{crowd.gold}").text
    gold_row = html[html.index("data-gold") :].split("data-submission-id")[0]
    assert 'class="segment bad"' in gold_row
    assert re.search(r'id="gold-score">1<', html)
    assert 'data-gold-agreement="0.5"' in html
    assert "gold 50%" in html
    assert 'id="remove-gold"' in html


def test_a_trajectory_without_video_still_shows_a_timeline(
    client: TestClient, crowd: Crowd
) -> None:
    html = client.get(f"/admin/trajectories/{crowd.no_video}").text
    assert 'id="timeline"' in html
    assert "<video" not in html
    assert "no video yet" in html
    assert re.search(r'id="ground-truth-score" data-score="">—<', html)


def test_unknown_and_malformed_ids(client: TestClient, csrf: str) -> None:
    missing = client.get("/admin/trajectories/no-such-t00")
    assert missing.status_code == 404
    assert "'no-such-t00' does not exist" in missing.json()["detail"]
    for bad in ("-leading-dash", "x" * 65, "a b"):
        assert client.get(f"/admin/trajectories/{bad}").status_code == 422, bad
    posted = client.post(
        "/admin/trajectories/no-such-t00/gold",
        data={"csrf_token": csrf, "segments": json.dumps(REFERENCE)},
    )
    assert posted.status_code == 404
    removed = client.post("/admin/trajectories/no-such-t00/gold/remove", data={"csrf_token": csrf})
    assert removed.status_code == 404


def test_making_it_gold_from_the_page_rescores_its_annotators(
    client: TestClient, csrf: str, session_factory: SessionFactory, crowd: Crowd
) -> None:
    plain, ids, subs = crowd.plain, crowd.annotators, crowd.submissions
    everyone = list(ids.values())
    before = _reliabilities(session_factory, *everyone)
    assert before[ids["right"]] == (0.5, 1)
    assert before[ids["wrong"]] == (None, 0)

    posted = client.post(
        f"/admin/trajectories/{plain}/gold",
        data={"csrf_token": csrf, "segments": json.dumps(REFERENCE)},
    )
    assert posted.status_code == 303, posted.text
    assert posted.headers["location"] == f"/admin/trajectories/{plain}"

    agreements = _agreements(session_factory, plain)
    assert agreements[subs["right"]] == 1.0
    assert agreements[subs["wrong"]] == 0.0
    assert agreements[subs["middle"]] == 0.0
    assert agreements[subs["out"]] == 1.0  # excluded from learning, still scored
    assert _reliabilities(session_factory, *everyone) == {
        ids["right"]: (0.75, 2),  # mean of 1.0 here and 0.5 on the other gold trajectory
        ids["wrong"]: (0.0, 1),
        ids["middle"]: (0.0, 1),
        ids["out"]: (1.0, 1),
    }
    with session_factory() as session:
        stored = session.scalars(select(GoldSegment).where(GoldSegment.trajectory_id == plain))
        assert [(g.start_s, g.end_s, g.label.value, g.created_by) for g in stored] == [
            (0.5, 1.5, "bad", "admin")
        ]

    page = client.get(posted.headers["location"]).text
    assert f"{plain} is gold with 1 segment(s) by admin" in page
    assert "data-gold" in page
    assert 'data-gold-agreement="1.0"' in page
    assert "Gold</strong> by admin" in page
    assert re.search(r'id="gold-score">1<', page)
    assert re.search(r'id="ground-truth-score" data-score="3.0">', page)  # the crowd's, unchanged
    assert FLASH_COOKIE not in client.cookies

    # Replacing the gold rescores again: now "wrong" is right.
    everything_good = [{"start_s": 0.0, "end_s": VIDEO_DURATION_S, "label": "good"}]
    again = client.post(
        f"/admin/trajectories/{plain}/gold",
        data={"csrf_token": csrf, "segments": json.dumps(everything_good)},
    )
    assert again.status_code == 303
    assert _reliabilities(session_factory, ids["right"], ids["wrong"]) == {
        ids["right"]: (round((5 / 21 + 0.5) / 2, 6), 2),  # good on [0, 0.5): 5 of 21 frames
        ids["wrong"]: (1.0, 1),
    }

    removed = client.post(f"/admin/trajectories/{plain}/gold/remove", data={"csrf_token": csrf})
    assert removed.status_code == 303
    assert removed.headers["location"] == f"/admin/trajectories/{plain}"
    assert set(_agreements(session_factory, plain).values()) == {None}
    assert _reliabilities(session_factory, *everyone) == before
    page = client.get(removed.headers["location"]).text
    assert f"{plain} is no longer gold (1 segment(s) removed by admin)" in page
    assert "data-gold" not in page


def _snapshot(session_factory: SessionFactory) -> tuple[object, ...]:
    with session_factory() as session:
        return (
            sorted(
                (g.trajectory_id, g.start_s, g.end_s, g.label.value)
                for g in session.scalars(select(GoldSegment))
            ),
            sorted((s.id, s.gold_agreement) for s in session.scalars(select(LabelSubmission))),
            sorted(
                (a.id, a.reliability, a.n_gold_scored) for a in session.scalars(select(Annotator))
            ),
        )


@pytest.mark.parametrize(
    ("segments", "status", "fragment"),
    [
        ("[{", 422, "not valid JSON"),
        ("", 422, "no segments were sent"),
        ("  ", 422, "no segments were sent"),
        ('{"start_s": 0}', 422, "segments: Input should be a valid array"),
        ("[]", 422, "at least one segment is needed"),
        ('[{"start_s": 0, "end_s": 1, "label": "awful"}]', 422, "segments[0].label"),
        ('[{"start_s": 0, "end_s": 1, "label": "bad", "x": 1}]', 422, "segments[0].x"),
        ('[{"start_s": "0", "end_s": 1, "label": "bad"}]', 422, "segments[0].start_s"),
        ('[{"start_s": -1, "end_s": 1, "label": "bad"}]', 422, "segments[0].start_s"),
        ('[{"start_s": 1.5, "end_s": 0.5, "label": "bad"}]', 422, "segments[0].end_s"),
        ('[{"start_s": 0, "end_s": 30, "label": "bad"}]', 422, "after the video ends"),
        ('[{"start_s": 1.0, "end_s": 1.02, "label": "bad"}]', 422, "shorter than one frame"),
        (json.dumps([*REFERENCE, {"start_s": 1.0, "end_s": 2, "label": "good"}]), 422, "overlap"),
    ],
)
def test_bad_gold_is_refused_with_the_reason(
    client: TestClient,
    csrf: str,
    session_factory: SessionFactory,
    crowd: Crowd,
    segments: str,
    status: int,
    fragment: str,
) -> None:
    before = _snapshot(session_factory)
    response = client.post(
        f"/admin/trajectories/{crowd.gold}/gold", data={"csrf_token": csrf, "segments": segments}
    )
    assert response.status_code == status, response.text
    assert fragment in response.text
    assert 'id="gold-error"' in response.text  # the page again, saying what to change
    assert _snapshot(session_factory) == before


def test_gold_form_bounds_and_csrf(
    client: TestClient, csrf: str, session_factory: SessionFactory, crowd: Crowd
) -> None:
    before = _snapshot(session_factory)
    url = f"/admin/trajectories/{crowd.plain}/gold"
    too_long = json.dumps(REFERENCE) + " " * pages.MAX_SEGMENTS_CHARS
    assert client.post(url, data={"csrf_token": csrf, "segments": too_long}).status_code == 422
    assert client.post(url, data={"csrf_token": csrf}).status_code == 422
    forged = {"csrf_token": "nope", "segments": json.dumps(REFERENCE)}
    assert client.post(url, data=forged).status_code == 403
    assert client.post(url + "/remove", data={"csrf_token": "nope"}).status_code == 403
    assert _snapshot(session_factory) == before


def test_every_route_needs_an_admin_and_posts_check_csrf() -> None:
    assert_guarded(
        pages.router,
        {
            "/admin/trajectories",
            "/admin/trajectories/{trajectory_id}",
            "/admin/trajectories/{trajectory_id}/gold",
            "/admin/trajectories/{trajectory_id}/gold/remove",
        },
    )


# --- the service, without the page ---------------------------------------------------------


def test_rescoring_agrees_with_the_running_mean(
    settings: Settings, session_factory: SessionFactory
) -> None:
    """Gold tasks scored one by one as they are submitted, then rescored: the same numbers."""
    ids = seed_trajectories(session_factory, 3, n_gold=3)
    session_id, _ = open_session(session_factory, "annotator-a", n_tasks=3)
    policy = assignment.AssignmentPolicy(target=3, gold_rate=1.0, reservation_s=600)
    answers = [
        [Segment(0.0, 1.0, "bad")],
        [Segment(0.5, 1.5, "bad")],
        [Segment(0.0, 2.0, "good")],
    ]
    for i, answer in enumerate(answers):
        with transaction(session_factory) as session:
            labeling = session.get_one(LabelingSession, session_id)
            task = assignment.next_assignment(session, labeling, policy, utcnow())
            assert task is not None
            assert task.is_gold
            labels.submit_labels(
                session,
                labeling,
                client_submission_id=f"a-{i}",
                assignment_id=task.id,
                trajectory_id=task.trajectory_id,
                segments=answer,
                max_segments=100,
                now=utcnow(),
            )
    with session_factory() as session:
        annotator = session.scalars(select(Annotator)).one()
        running = (annotator.reliability, annotator.n_gold_scored)
        assert running[0] is not None
    assert running[1] == 3
    for tid in ids:
        with transaction(session_factory) as session:
            gold.rescore_trajectory(session, tid)
    with session_factory() as session:
        annotator = session.scalars(select(Annotator)).one()
        assert annotator.n_gold_scored == 3
        assert annotator.reliability == pytest.approx(running[0], abs=1e-12)


def test_a_task_handed_out_before_the_gold_is_scored_when_submitted(
    settings: Settings, session_factory: SessionFactory
) -> None:
    (tid,) = seed_trajectories(session_factory, 1)
    session_id, _ = open_session(session_factory, "early", n_tasks=1)
    policy = assignment.AssignmentPolicy(target=3, gold_rate=0.0, reservation_s=600)
    with transaction(session_factory) as session:
        labeling = session.get_one(LabelingSession, session_id)
        task = assignment.next_assignment(session, labeling, policy, utcnow())
        assert task is not None
        assert not task.is_gold
        task_id = task.id
    with transaction(session_factory) as session:
        gold.set_gold(session, tid, [Segment(0.5, 1.5, "bad")], settings, created_by="someone")
    with transaction(session_factory) as session:
        labeling = session.get_one(LabelingSession, session_id)
        labels.submit_labels(
            session,
            labeling,
            client_submission_id="late",
            assignment_id=task_id,
            trajectory_id=tid,
            segments=[Segment(0.5, 1.5, "bad")],
            max_segments=100,
            now=utcnow() + dt.timedelta(seconds=1),
        )
    newcomer = add_annotator(session_factory, "newcomer")
    with session_factory() as session:
        annotator = session.scalars(select(Annotator).where(Annotator.external_id == "early")).one()
        assert (annotator.reliability, annotator.n_gold_scored) == (1.0, 1)
        new_tasks = assignment.candidates(session, newcomer)
        assert [c.is_gold for c in new_tasks] == [True]  # a new task on it is a gold one
