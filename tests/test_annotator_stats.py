"""Annotator stats, bans and reliability weights (``app.services.annotator_stats``), on a real
database: numbers worked by hand, a page's query count independent of its length, a banned
annotator refused a task by the crowd API and pages, and learning without (and weighted by)
the annotators it should leave out (or weigh)."""

from __future__ import annotations

import datetime as dt

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Engine, func, select

from app.db import SessionFactory, transaction
from app.main import create_app
from app.models import (
    Annotator,
    Assignment,
    AssignmentStatus,
    LabelSource,
    LabelSubmission,
    ModelVersion,
    ModelVersionAnnotator,
)
from app.services import annotator_stats, learning, simulation
from app.services.annotator_stats import BanFilter, SortKey
from app.services.errors import Conflict, NotFound
from app.settings import Settings
from planit.reliability import DEFAULT_WEIGHT
from tests.annotator_fixtures import (
    BAD,
    T0,
    add_annotator,
    add_label,
    add_labeling_session,
    seed_crowd,
)
from tests.crowd_fixtures import open_session, seed_sampled_rooms, seed_trajectories
from tests.helpers import recorded_statements


@pytest.fixture
def crowd(session_factory: SessionFactory) -> dict[str, int]:
    """The hand-made crowd of :func:`tests.annotator_fixtures.seed_crowd`."""
    return seed_crowd(session_factory)


def test_stats_worked_by_hand(session_factory: SessionFactory, crowd: dict[str, int]) -> None:
    with session_factory() as session:
        listing = annotator_stats.list_annotators(session)
    stats = {s.external_id: s for s in listing.rows}
    assert listing.total == 5
    assert [s.external_id for s in listing.rows][:2] == ["ann", "bob"]  # 2 labels each
    ann, bob, cat, dan, eve = (stats[n] for n in ("ann", "bob", "cat", "dan", "eve"))
    assert ann.agreement_with_others == pytest.approx((1.0 + 0.5) / 2)
    assert bob.agreement_with_others == pytest.approx((1.0 + 0.5) / 2)
    assert cat.agreement_with_others == pytest.approx(1.0)
    assert dan.agreement_with_others == pytest.approx(0.0)
    assert eve.agreement_with_others is None
    assert (ann.n_shared, bob.n_shared, cat.n_shared, dan.n_shared, eve.n_shared) == (2, 2, 1, 1, 0)
    assert ann.gold_agreement == pytest.approx(0.8)
    assert ann.n_gold_scored == 2
    assert dan.gold_agreement is None
    assert ann.median_seconds_per_video == pytest.approx(20.0)  # 10 s and 30 s
    assert bob.median_seconds_per_video == pytest.approx(5.0)
    assert ann.n_labels == 2
    assert ann.labels_by_source == {LabelSource.crowd: 2}
    assert dan.n_labels == 2  # the excluded one is still a label of theirs
    assert ann.n_sessions == 2
    assert ann.platform.study_ids == ["study-1"]
    assert ann.platform.n_study_ids == 1
    assert ann.platform.session_ids == ["ps-1", "ps-2"]
    assert bob.platform.n_session_ids == 0
    assert ann.first_seen == T0
    assert ann.last_seen == T0 + dt.timedelta(minutes=5, seconds=30)  # their newest label
    assert bob.last_seen == T0 + dt.timedelta(days=2)  # last_seen_at is later
    assert not ann.banned
    assert ann.banned_by is None
    with session_factory() as session:
        one = annotator_stats.annotator_stats(session, crowd["ann"])
        recent = annotator_stats.recent_submissions(session, crowd["bob"])
        with pytest.raises(NotFound, match="no annotator 999"):
            annotator_stats.annotator_stats(session, 999)
    assert one == ann
    assert [(r.score, r.n_segments) for r in recent] == [(3, 1), (1, 2)]  # newest first


def test_filter_sort_and_pages(session_factory: SessionFactory, crowd: dict[str, int]) -> None:
    with transaction(session_factory) as session:
        annotator_stats.ban(session, crowd["dan"], by="root")
        session.get_one(Annotator, crowd["cat"]).reliability = 0.9
        session.get_one(Annotator, crowd["cat"]).n_gold_scored = 1
    with session_factory() as session:
        banned = annotator_stats.list_annotators(session, ban=BanFilter.banned)
        active = annotator_stats.list_annotators(session, ban=BanFilter.active)
        gold = annotator_stats.list_annotators(session, sort=SortKey.gold)
        page2 = annotator_stats.list_annotators(session, page=2, per_page=2)
        past = annotator_stats.list_annotators(session, page=9, per_page=2)
    assert [(s.external_id, s.banned_by) for s in banned.rows] == [("dan", "root")]
    assert banned.rows[0].banned_at is not None
    assert {s.external_id for s in active.rows} == {"ann", "bob", "cat", "eve"}
    # Best gold first, those without gold after (by labels, then id).
    assert [s.external_id for s in gold.rows] == ["cat", "ann", "bob", "dan", "eve"]
    assert (page2.total, page2.n_pages, len(page2.rows)) == (5, 3, 2)
    assert past.rows == []
    assert past.total == 5


def test_a_page_costs_the_same_few_queries_however_many_annotators(
    engine: Engine, session_factory: SessionFactory
) -> None:
    (t0,) = seed_trajectories(session_factory, 1)

    def page_queries() -> int:
        with session_factory() as session, recorded_statements(engine) as statements:
            annotator_stats.list_annotators(session)
        # SELECTs only: not SQLite's BEGIN IMMEDIATE.
        return sum(1 for sql in statements if sql.lstrip().upper().startswith("SELECT"))

    def add(n: int, start: int) -> None:
        with transaction(session_factory) as session:
            for i in range(start, start + n):
                annotator = add_annotator(session, f"a{i}")
                add_label(
                    session, add_labeling_session(session, annotator, study=f"s{i}"), t0, [BAD]
                )

    add(2, 0)
    few = page_queries()
    add(20, 2)
    many = page_queries()
    assert few == many == 6  # docs/admin-pages.md says six


def test_ban_expires_reservations_keeps_labels_and_unban_lifts_it(
    session_factory: SessionFactory, crowd: dict[str, int]
) -> None:
    ann = crowd["ann"]
    with transaction(session_factory) as session:
        banned = annotator_stats.ban(session, ann, by="root")
        assert (banned.banned_by, banned.banned_at is not None) == ("root", True)
    with session_factory() as session:
        statuses = set(
            session.scalars(select(Assignment.status).where(Assignment.annotator_id == ann))
        )
        n_labels = session.scalar(select(func.count()).where(LabelSubmission.annotator_id == ann))
    assert statuses == {AssignmentStatus.submitted, AssignmentStatus.expired}
    assert n_labels == 2  # never deleted
    with transaction(session_factory) as session:
        with pytest.raises(Conflict, match="already banned \\(by root\\)"):
            annotator_stats.ban(session, ann, by="other")
        with pytest.raises(NotFound):
            annotator_stats.ban(session, 999, by="root")
        annotator_stats.unban(session, ann)
    with session_factory() as session:
        stats = annotator_stats.annotator_stats(session, ann)
        assert (stats.banned_at, stats.banned_by) == (None, None)
        with pytest.raises(Conflict, match="is not banned"):
            annotator_stats.unban(session, ann)


def _ban(factory: SessionFactory, annotator_id: int) -> None:
    with transaction(factory) as session:
        annotator_stats.ban(session, annotator_id, by="root")


def test_a_banned_annotator_gets_no_new_task(
    settings: Settings, session_factory: SessionFactory
) -> None:
    seed_trajectories(session_factory, 3)
    with TestClient(create_app(settings), follow_redirects=False) as client:
        started = client.post(
            "/api/v1/crowd/sessions", json={"consent": True, "worker_id": "spammer-1"}
        )
        assert started.status_code == 201, started.text
        token = started.json()["token"]
        bearer = {"Authorization": f"Bearer {token}"}
        first = client.get("/api/v1/crowd/progress", headers=bearer)
        assert first.status_code == 200
        assert first.json()["task"] is not None
        assert client.get("/crowd/task").status_code == 200  # the cookie's session
        with session_factory() as session:
            annotator_id = session.scalars(
                select(Annotator.id).where(Annotator.external_id == "spammer-1")
            ).one()
        _ban(session_factory, annotator_id)
        refused = client.get("/api/v1/crowd/progress", headers=bearer)
        assert refused.status_code == 403
        assert "no more tasks for you" in refused.json()["detail"]
        page = client.get("/crowd/task")
        assert page.status_code == 403
        assert "There are no more tasks for you" in page.text
        # A fresh session of the same platform worker is refused too.
        again = client.post(
            "/api/v1/crowd/sessions", json={"consent": True, "worker_id": "spammer-1"}
        )
        other = {"Authorization": f"Bearer {again.json()['token']}"}
        assert client.get("/api/v1/crowd/progress", headers=other).status_code == 403
        # Someone else still gets tasks.
        _, token2 = open_session(session_factory, "honest")
        ok = client.get("/api/v1/crowd/progress", headers={"Authorization": f"Bearer {token2}"})
        assert ok.status_code == 200
        assert ok.json()["task"] is not None
    with session_factory() as session:
        live = session.scalar(
            select(func.count()).where(
                Assignment.annotator_id == annotator_id,
                Assignment.status == AssignmentStatus.reserved,
            )
        )
    assert live == 0


@pytest.fixture
def learn_settings(settings: Settings) -> Settings:
    return settings.model_copy(update={"learn_restarts": 1})


def _versions(
    factory: SessionFactory,
) -> list[tuple[ModelVersion, dict[int, ModelVersionAnnotator]]]:
    with factory() as session:
        versions = session.scalars(select(ModelVersion).order_by(ModelVersion.id)).all()
        rows = session.scalars(select(ModelVersionAnnotator)).all()
    return [(v, {r.annotator_id: r for r in rows if r.model_version_id == v.id}) for v in versions]


@pytest.mark.slow
def test_a_banned_annotators_labels_are_left_out_of_the_next_version(
    session_factory: SessionFactory, learn_settings: Settings
) -> None:
    seed_sampled_rooms(session_factory, per_category=1, per_room=4)
    simulation.simulate_crowd(
        session_factory, learn_settings, simulation.CrowdSpec(n_annotators=4, seed=2)
    )
    learning.learn(session_factory, learn_settings)
    ((first, used),) = _versions(session_factory)
    assert len(used) == 4
    assert all(r.weight == 1.0 for r in used.values())
    banned = max(used, key=lambda a: used[a].n_labels)
    _ban(session_factory, banned)
    learning.learn(session_factory, learn_settings)
    _, (second, used_after) = _versions(session_factory)
    assert banned not in used_after
    assert set(used_after) == set(used) - {banned}
    assert second.n_labels == first.n_labels - used[banned].n_labels
    assert second.n_annotators == 3
    assert second.is_current
    assert second.learn_settings is not None
    assert not second.learn_settings["learn_reliability_weights"]
    with session_factory() as session:  # their labels are still there
        kept = session.scalar(select(func.count()).where(LabelSubmission.annotator_id == banned))
    assert kept == used[banned].n_labels


@pytest.mark.slow
def test_reliability_weights_weigh_gold_then_agreement(
    session_factory: SessionFactory, learn_settings: Settings
) -> None:
    seed_sampled_rooms(session_factory, per_category=1, per_room=4)
    simulation.simulate_crowd(
        session_factory,
        learn_settings,
        simulation.CrowdSpec(n_annotators=5, spammers=0.4, seed=3),
    )
    with transaction(session_factory) as session:
        gold_one = session.scalars(select(Annotator.id).order_by(Annotator.id)).first()
        assert gold_one is not None
        session.get_one(Annotator, gold_one).reliability = 0.25
        session.get_one(Annotator, gold_one).n_gold_scored = 3
        loner = add_annotator(session, "loner")
        alone = session.scalars(select(LabelSubmission.trajectory_id)).first()
        assert alone is not None
        # Their only label is excluded: nothing of theirs is learnt, so no weight either.
        add_label(session, add_labeling_session(session, loner), alone, [BAD], excluded=True)
    weighted = learn_settings.model_copy(update={"learn_reliability_weights": True})
    learning.learn(session_factory, weighted)
    ((version, used),) = _versions(session_factory)
    with session_factory() as session:
        expected = annotator_stats.learning_weights(session, learning.learnable_submissions())
        agreement = annotator_stats.agreement(session, learning.learnable_submissions())
    assert version.learn_settings is not None
    assert version.learn_settings["learn_reliability_weights"] is True
    assert loner.id not in used
    assert used[gold_one].weight == pytest.approx(0.25)  # gold wins over agreement
    for annotator_id, row in used.items():
        assert row.weight == pytest.approx(expected[annotator_id])
        if annotator_id != gold_one:
            assert row.weight == pytest.approx(agreement.get(annotator_id, DEFAULT_WEIGHT))
    assert len({round(r.weight, 6) for r in used.values()}) > 1  # spammers weigh less
    # The weights changed the fit: unweighted, the same labels give other parameters.
    learning.learn(session_factory, learn_settings)
    (_, _), (plain, plain_used) = _versions(session_factory)
    assert all(r.weight == 1.0 for r in plain_used.values())
    assert plain.parameters != version.parameters


def test_the_setting_reads_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PLANIT_LEARN_RELIABILITY_WEIGHTS", "true")
    assert Settings(_env_file=None).learn_reliability_weights is True
    monkeypatch.delenv("PLANIT_LEARN_RELIABILITY_WEIGHTS")
    assert Settings(_env_file=None).learn_reliability_weights is False
