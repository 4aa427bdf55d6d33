"""The active hand-out (``PLANIT_CROWD_ASSIGNMENT=active``): least ``load + band`` first.

Bands are set directly here (``UPDATE trajectory_loads SET band``), as the learn
job sets them after scoring. Each test checks one statement of docs/crowd.md
("Active assignment") at every hand-out.
"""

from __future__ import annotations

import datetime as dt
import random
import threading
from collections import Counter
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import httpx
import pytest
from sqlalchemy import func, select, text, update

from app.db import SessionFactory, trajectory_rank, transaction
from app.models import (
    Assignment,
    AssignmentStatus,
    LabelSource,
    LabelSubmission,
    TrajectoryLoad,
)
from app.services import assignment
from app.services.assignment import AssignmentPolicy
from app.settings import Settings
from tests.crowd_fixtures import (
    load_session,
    next_task,
    open_session,
    seed_trajectories,
    submit_task,
)
from tests.helpers import serving

T0 = dt.datetime(2026, 12, 1, 12, 0, tzinfo=dt.UTC)


def _set_bands(factory: SessionFactory, bands: dict[str, int]) -> None:
    with transaction(factory) as session:
        for tid, band in bands.items():
            session.execute(
                update(TrajectoryLoad).where(TrajectoryLoad.trajectory_id == tid).values(band=band)
            )


def _random_bands(ids: Iterable[str], n_bands: int, seed: int) -> dict[str, int]:
    rng = random.Random(seed)
    return {tid: rng.randrange(n_bands) for tid in ids}


@dataclass(frozen=True)
class Row:
    """One trajectory as the hand-out sees it, recounted naively."""

    load: int
    band: int
    rank: int
    is_gold: bool

    @property
    def key(self) -> tuple[int, int]:
        return self.load + self.band, self.rank


def _rows(factory: SessionFactory, now: dt.datetime = T0) -> dict[str, Row]:
    """Crowd labels plus live reservations per trajectory, the band and gold flag stored."""
    with factory() as session:
        subs = Counter(
            session.scalars(
                select(LabelSubmission.trajectory_id).where(
                    LabelSubmission.source == LabelSource.crowd,
                    LabelSubmission.excluded.is_(False),
                )
            )
        )
        live = Counter(
            session.scalars(
                select(Assignment.trajectory_id).where(
                    Assignment.status == AssignmentStatus.reserved, Assignment.expires_at > now
                )
            )
        )
        stored = session.execute(
            select(TrajectoryLoad.trajectory_id, TrajectoryLoad.band, TrajectoryLoad.is_gold)
        ).all()
    return {
        tid: Row(subs[tid] + live[tid], band, trajectory_rank(tid), gold)
        for tid, band, gold in stored
    }


def _seen(factory: SessionFactory, session_id: int) -> set[str]:
    """Every trajectory the session's annotator was given or labelled."""
    annotator_id = load_session(factory, session_id).annotator_id
    with factory() as session:
        given = session.scalars(
            select(Assignment.trajectory_id).where(Assignment.annotator_id == annotator_id)
        )
        labelled = session.scalars(
            select(LabelSubmission.trajectory_id).where(
                LabelSubmission.annotator_id == annotator_id
            )
        )
        return set(given) | set(labelled)


def _next(
    factory: SessionFactory, session_id: int, policy: AssignmentPolicy, now: dt.datetime = T0
) -> Assignment | None:
    return next_task(factory, session_id, policy, now)


def _submit(
    factory: SessionFactory, session_id: int, task: Assignment, now: dt.datetime = T0
) -> None:
    submit_task(factory, session_id, task, now)


def _check_active_pick(
    before: dict[str, Row], seen: set[str], task: Assignment, target: int
) -> bool:
    """The statements of docs/crowd.md about one regular hand-out under active; whether
    it was the exception (the annotator had seen every trajectory of a lower key)."""
    chosen = before[task.trajectory_id]
    assert task.trajectory_id not in seen, "an annotator got a trajectory twice"
    assert not chosen.is_gold
    assert chosen.load < target, "handed out past K"
    open_ = {t: r for t, r in before.items() if not r.is_gold and r.load < target}
    eligible = {t: r for t, r in open_.items() if t not in seen}
    # The order: least load + band of what this annotator may take, ties by rank.
    assert chosen.key == min(r.key for r in eligible.values())
    # Relaxed balance: no trajectory gets its (n+1)th label while another of band b
    # that this annotator may take has fewer than n + band - b ...
    n = chosen.load
    assert all(r.load >= n + chosen.band - r.band for r in eligible.values())
    # ... and of all open trajectories, only those this annotator has seen come first.
    ahead = {t for t, r in open_.items() if r.key < chosen.key}
    assert ahead <= seen
    return bool(ahead)


def test_the_active_order_with_random_bands(session_factory: SessionFactory) -> None:
    """Interleaved annotators, 3 bands: order, relaxed balance, no repeats, K, gold rate."""
    n_bands, target = 3, 3
    ids = seed_trajectories(session_factory, 20, n_gold=4)
    regular, gold = ids[:16], ids[16:]
    _set_bands(session_factory, _random_bands(ids, n_bands, seed=11))  # gold too: ignored
    policy = AssignmentPolicy(target=target, gold_rate=0.25, reservation_s=600.0, active=True)
    rng = random.Random(3)
    sessions = [open_session(session_factory, f"w{i}", n_tasks=4)[0] for i in range(12)]
    held: dict[int, Assignment] = {}
    remaining = dict.fromkeys(sessions, 4)
    spread = exceptions = 0
    while any(remaining.values()) or held:
        sid = rng.choice([s for s in sessions if remaining[s] or s in held])
        if sid in held:
            _submit(session_factory, sid, held.pop(sid))
            continue
        before = _rows(session_factory)
        seen = _seen(session_factory, sid)
        task = _next(session_factory, sid, policy)
        assert task is not None
        remaining[sid] -= 1
        if task.is_gold:
            assert task.trajectory_id in gold
            # The gold pool is not scored: least load, ties by rank, bands ignored.
            assert task.trajectory_id not in seen
            unseen_gold = [before[t] for t in gold if t not in seen]
            got = before[task.trajectory_id]
            assert (got.load, got.rank) == min((r.load, r.rank) for r in unseen_gold)
        else:
            exceptions += _check_active_pick(before, seen, task, target)
            loads = [before[t].load for t in regular]
            spread = max(spread, max(loads) - min(loads))
        held[sid] = task
    with session_factory() as session:
        per_session = Counter(
            session.scalars(select(Assignment.session_id).where(Assignment.is_gold.is_(True)))
        )
        pairs = session.execute(
            select(LabelSubmission.annotator_id, LabelSubmission.trajectory_id)
        ).all()
    assert per_session == dict.fromkeys(sessions, 1)  # 4 tasks at 0.25: exactly one gold
    assert len(pairs) == len(set(pairs)) == 48
    after = _rows(session_factory)
    assert all(after[t].load <= target for t in regular)
    # Loads stay within B of each other (B = 1: balanced's "within one"); guaranteed only
    # without exceptions (there were 2 here), it held on this sequence all the same.
    assert exceptions <= 3
    assert spread <= n_bands


def test_every_trajectory_gets_a_first_label_within_the_floor(
    session_factory: SessionFactory,
) -> None:
    """A trajectory of band b waiting for its first label: no other goes past b + 1 labels."""
    n_bands, target, n = 4, 10, 24
    ids = seed_trajectories(session_factory, n)
    bands = _random_bands(ids, n_bands, seed=5)
    _set_bands(session_factory, bands)
    policy = AssignmentPolicy(target=target, gold_rate=0.0, reservation_s=600.0, active=True)
    waited: dict[str, int] = {}
    handouts = 0
    annotator = 0
    while len(waited) < n:
        sid, _ = open_session(session_factory, f"a{annotator}", n_tasks=3)
        annotator += 1
        for _ in range(3):
            before = _rows(session_factory)
            task = _next(session_factory, sid, policy)
            assert task is not None
            waiting = [row.band for row in before.values() if row.load == 0]
            # Nothing is handed out at a load above the band of one waiting.
            assert all(before[task.trajectory_id].load <= band for band in waiting)
            waited.setdefault(task.trajectory_id, handouts)
            handouts += 1
            _submit(session_factory, sid, task)
    for tid, wait in waited.items():
        assert wait <= min(bands[tid] + 1, target) * (n - 1)
    # Not vacuous: the least informative waited longer than balanced's N - 1 hand-outs.
    assert max(waited[t] for t in ids if bands[t] == n_bands - 1) > n - 1


def test_an_expired_reservation_is_handed_out_again(session_factory: SessionFactory) -> None:
    """An expired reservation returns its trajectory to the pool with its band."""
    low, high = seed_trajectories(session_factory, 2)
    _set_bands(session_factory, {low: 0, high: 2})
    policy = AssignmentPolicy(target=1, gold_rate=0.0, reservation_s=60.0, active=True)
    quitter, _ = open_session(session_factory, "quitter", n_tasks=1)
    other, _ = open_session(session_factory, "other", n_tasks=2)
    abandoned = _next(session_factory, quitter, policy)
    assert abandoned is not None
    assert abandoned.trajectory_id == low  # key 0 before key 2
    held = _next(session_factory, other, policy, T0 + dt.timedelta(seconds=30))
    assert held is not None
    assert held.trajectory_id == high  # the only one under K
    _submit(session_factory, other, held, T0 + dt.timedelta(seconds=31))
    assert _next(session_factory, other, policy, T0 + dt.timedelta(seconds=32)) is None
    later = _next(session_factory, other, policy, T0 + dt.timedelta(seconds=61))
    assert later is not None
    assert later.trajectory_id == low
    with session_factory() as session:
        assert session.get_one(Assignment, abandoned.id).status is AssignmentStatus.expired


def test_cold_start_hands_out_what_balanced_would(session_factory: SessionFactory) -> None:
    """Every band 0 (no model yet): at every step active picks balanced's trajectory."""
    seed_trajectories(session_factory, 15, n_gold=3)
    active = AssignmentPolicy(target=2, gold_rate=0.2, reservation_s=600.0, active=True)
    rng = random.Random(9)
    sessions = [open_session(session_factory, f"c{i}", n_tasks=5)[0] for i in range(7)]
    remaining = dict.fromkeys(sessions, 5)
    held: dict[int, Assignment] = {}
    sequence: list[str | None] = []
    while any(remaining.values()) or held:
        sid = rng.choice([s for s in sessions if remaining[s] or s in held])
        if sid in held:
            _submit(session_factory, sid, held.pop(sid))
            continue
        annotator_id = load_session(session_factory, sid).annotator_id
        with session_factory() as session:
            picks = {
                (gold, on): assignment.least_loaded(
                    session, annotator_id, gold=gold, below=None if gold else 2, active=on
                )
                for gold in (False, True)
                for on in (False, True)
            }
        assert picks[False, True] == picks[False, False]
        assert picks[True, True] == picks[True, False]
        task = _next(session_factory, sid, active)
        remaining[sid] -= 1
        sequence.append(None if task is None else task.trajectory_id)
        if task is None:
            assert picks[False, False] is None
            continue
        wanted = picks[task.is_gold, False]
        assert wanted is not None
        assert task.trajectory_id == wanted.trajectory_id
        held[sid] = task
    assert sequence.count(None) < len(sequence) // 2


def test_the_active_hand_out_reads_its_index_in_order(session_factory: SessionFactory) -> None:
    """SQLite: ix_trajectory_loads_active, no sort; PostgreSQL: the index, seq scans off."""
    ids = seed_trajectories(session_factory, 6, n_gold=2)
    _set_bands(session_factory, _random_bands(ids, 3, seed=1))
    with session_factory() as session:
        dialect = session.get_bind().dialect
        sqlite = dialect.name == "sqlite"
        if not sqlite:
            session.execute(text("SET LOCAL enable_seqscan = off"))
        for gold, below, index in (
            (False, 3, "ix_trajectory_loads_active"),
            (True, None, "ix_trajectory_loads_handout"),  # gold keeps the balanced order
        ):
            query = assignment.hand_out_query(
                gold=gold, capped=below is not None, lock=not sqlite, active=True
            )
            query = query.params(annotator_id=1, below=below)
            sql = str(query.compile(dialect=dialect, compile_kwargs={"literal_binds": True}))
            explain = "EXPLAIN QUERY PLAN" if sqlite else "EXPLAIN"
            rows = session.execute(text(f"{explain} {sql}")).all()
            plan = " | ".join(str(r[-1]) for r in rows)
            assert index in plan, plan
            if sqlite:
                assert "TEMP B-TREE" not in plan, plan  # no sort: the index gives the order
            else:
                assert "Sort" not in plan, plan


def test_the_cap_and_order_hold_with_the_index(session_factory: SessionFactory) -> None:
    """What the indexed scan returns is the least load + band under K, ties by rank."""
    ids = seed_trajectories(session_factory, 12)
    bands = _random_bands(ids, 4, seed=2)
    _set_bands(session_factory, bands)
    order = sorted(ids, key=lambda t: (bands[t], trajectory_rank(t)))
    policy = AssignmentPolicy(target=1, gold_rate=0.0, reservation_s=600.0, active=True)
    # Another annotator takes the first two in the order to K (one label each) ...
    other, _ = open_session(session_factory, "other", n_tasks=2)
    for expected in order[:2]:
        task = _next(session_factory, other, policy)
        assert task is not None
        assert task.trajectory_id == expected
        _submit(session_factory, other, task)
    # ... so the scan passes over them: one annotator sees the rest once, in the order
    # of (band, rank) (all at load 0), and then nothing (the first two are at K).
    sid, _ = open_session(session_factory, "solo", n_tasks=13)
    got = []
    for _ in range(10):
        task = _next(session_factory, sid, policy)
        assert task is not None
        got.append(task.trajectory_id)
        _submit(session_factory, sid, task)
    assert got == order[2:]
    assert _next(session_factory, sid, policy) is None


@pytest.mark.slow
def test_fifty_annotators_at_once_under_active(
    settings: Settings, session_factory: SessionFactory
) -> None:
    """50 annotators, 3 tasks each, asking and submitting at once against a real server:
    nothing past K, no trajectory twice for one annotator, every label stored once."""
    n_annotators, n_tasks, target = 50, 3, 3
    ids = seed_trajectories(session_factory, 30)  # x K = 3 gives 90 slots for 150 asks
    _set_bands(session_factory, _random_bands(ids, 4, seed=8))
    crowd = settings.model_copy(
        update={
            "crowd_assignment": "active",
            "crowd_gold_rate": 0.0,
            "crowd_labels_per_trajectory": target,
            "crowd_tasks_per_session": n_tasks,
            "db_pool_size": 10,
            "rate_limits": False,  # 50 annotators from one address
        }
    )
    with serving(crowd) as base:
        arrive = threading.Barrier(n_annotators)

        def label(i: int) -> list[str]:
            got: list[str] = []
            with httpx.Client(base_url=base, timeout=60) as client:
                arrive.wait()
                started = client.post(
                    "/api/v1/crowd/sessions", json={"consent": True, "worker_id": f"act-{i:02d}"}
                )
                assert started.status_code == 201, started.text
                auth = {"Authorization": f"Bearer {started.json()['token']}"}
                for n in range(n_tasks):
                    progress = client.get("/api/v1/crowd/progress", headers=auth)
                    assert progress.status_code == 200, progress.text
                    task: dict[str, Any] | None = progress.json()["task"]
                    if task is None:
                        break
                    body = {
                        "client_submission_id": f"act-{i:02d}-{n}",
                        "assignment_id": task["assignment_id"],
                        "trajectory_id": task["trajectory_id"],
                        "segments": [{"start_s": 0.0, "end_s": 0.7, "label": "bad"}],
                    }
                    sent = client.post("/api/v1/labels", json=body, headers=auth)
                    assert sent.status_code == 201, sent.text
                    got.append(task["trajectory_id"])
            return got

        with ThreadPoolExecutor(n_annotators) as pool:
            given = list(pool.map(label, range(n_annotators)))
    assert all(len(g) == len(set(g)) for g in given), "an annotator got a trajectory twice"
    loads = Counter(t for g in given for t in g)
    assert max(loads.values()) <= target
    with session_factory() as session:
        stored = Counter(session.scalars(select(LabelSubmission.trajectory_id)))
        pairs = session.execute(
            select(LabelSubmission.annotator_id, LabelSubmission.trajectory_id)
        ).all()
        n_reserved = session.scalar(
            select(func.count())
            .select_from(Assignment)
            .where(Assignment.status == AssignmentStatus.reserved)
        )
    assert stored == loads
    assert len(pairs) == len(set(pairs))
    assert n_reserved == 0
    assert sum(loads.values()) >= 80  # most of the 90 slots filled, none past K


def test_the_setting_chooses_the_policy(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PLANIT_CROWD_ASSIGNMENT", "active")
    assert assignment.policy_of(Settings(_env_file=None)).active
    monkeypatch.setenv("PLANIT_CROWD_ASSIGNMENT", "balanced")
    assert not assignment.policy_of(Settings(_env_file=None)).active
