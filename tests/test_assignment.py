"""Task assignment: balanced loads toward K labels, no repeats, gold at its rate, expiry."""

from __future__ import annotations

import datetime as dt
import random
from collections import Counter

import pytest
from sqlalchemy import func, select

from app.db import SessionFactory, transaction
from app.models import (
    Annotator,
    AnnotatorSource,
    Assignment,
    AssignmentStatus,
    LabelingSession,
    LabelSource,
    LabelSubmission,
)
from app.services import assignment, labels
from app.services.assignment import AssignmentPolicy, is_gold_slot
from planit.segments import Segment
from tests.crowd_fixtures import load_session, open_session, seed_trajectories

T0 = dt.datetime(2026, 12, 1, 12, 0, tzinfo=dt.UTC)
POLICY = AssignmentPolicy(target=3, gold_rate=0.0, reservation_s=600.0)


def _next(
    factory: SessionFactory, session_id: int, policy: AssignmentPolicy, now: dt.datetime = T0
) -> Assignment | None:
    with transaction(factory) as session:
        labeling = load_session(factory, session_id)
        return assignment.next_assignment(session, session.merge(labeling), policy, now)


def _submit(
    factory: SessionFactory, session_id: int, task: Assignment, now: dt.datetime = T0
) -> None:
    with transaction(factory) as session:
        labeling = session.merge(load_session(factory, session_id))
        labels.submit_labels(
            session,
            labeling,
            client_submission_id=f"sub-{task.id:08d}",
            assignment_id=task.id,
            trajectory_id=task.trajectory_id,
            segments=[Segment(0.0, 1.0, "bad")],
            max_segments=100,
            now=now,
        )


def _loads(factory: SessionFactory, ids: list[str], now: dt.datetime) -> dict[str, int]:
    """Labels plus live reservations per trajectory, counted naively."""
    with factory() as session:
        subs = Counter(session.scalars(select(LabelSubmission.trajectory_id)))
        live = Counter(
            session.scalars(
                select(Assignment.trajectory_id).where(
                    Assignment.status == AssignmentStatus.reserved, Assignment.expires_at > now
                )
            )
        )
    return {tid: subs[tid] + live[tid] for tid in ids}


def test_loads_stay_balanced_while_annotators_interleave(session_factory: SessionFactory) -> None:
    ids = seed_trajectories(session_factory, 8)
    rng = random.Random(7)
    sessions = {open_session(session_factory, f"w{i}", n_tasks=3)[0]: i for i in range(8)}
    seen: dict[int, set[str]] = {sid: set() for sid in sessions}
    held: dict[int, Assignment] = {}
    remaining = dict.fromkeys(sessions, 3)
    exceptions = 0
    while any(remaining.values()) or held:
        sid = rng.choice([s for s in sessions if remaining[s] or s in held])
        if sid in held:  # this annotator submits the video they hold
            _submit(session_factory, sid, held.pop(sid))
            continue
        before = _loads(session_factory, ids, T0)
        task = _next(session_factory, sid, POLICY)
        assert task is not None
        remaining[sid] -= 1
        assert task.trajectory_id not in seen[sid], "an annotator got a trajectory twice"
        eligible = [before[t] for t in ids if t not in seen[sid]]
        # Least loaded of what this annotator may take ...
        assert before[task.trajectory_id] == min(eligible)
        # ... which is the least loaded of all, unless they had seen every one of those.
        if before[task.trajectory_id] != min(before.values()):
            exceptions += 1
            least = {t for t in ids if before[t] == min(before.values())}
            assert least <= seen[sid]
        seen[sid].add(task.trajectory_id)
        held[sid] = task
    # 8 annotators x 3 tasks fill 8 trajectories x K = 3 labels exactly.
    assert _loads(session_factory, ids, T0) == dict.fromkeys(ids, 3)
    assert exceptions <= 2


def test_no_trajectory_is_given_past_its_target(session_factory: SessionFactory) -> None:
    seed_trajectories(session_factory, 2)
    policy = AssignmentPolicy(target=1, gold_rate=0.0, reservation_s=600.0)
    got = []
    for i in range(3):
        sid, _ = open_session(session_factory, f"w{i}", n_tasks=1)
        got.append(_next(session_factory, sid, policy))
    assert [g is not None for g in got] == [True, True, False]
    assert got[0] is not None
    assert got[1] is not None
    assert got[0].trajectory_id != got[1].trajectory_id


def test_an_annotator_never_gets_a_trajectory_twice(session_factory: SessionFactory) -> None:
    ids = seed_trajectories(session_factory, 3)
    policy = AssignmentPolicy(target=10, gold_rate=0.0, reservation_s=600.0)
    sid, _ = open_session(session_factory, "keen", n_tasks=3)
    given = []
    for _ in range(3):
        task = _next(session_factory, sid, policy)
        assert task is not None
        given.append(task.trajectory_id)
        _submit(session_factory, sid, task)
    assert sorted(given) == ids
    # The same annotator again, in a new session: nothing left for them.
    annotator_id = load_session(session_factory, sid).annotator_id
    with transaction(session_factory) as session:
        second = LabelingSession(annotator_id=annotator_id, n_tasks=3, consented_at=T0)
        session.add(second)
        session.flush()
        second_id = second.id
    assert _next(session_factory, second_id, policy) is None


def test_a_reload_keeps_the_same_task(session_factory: SessionFactory) -> None:
    seed_trajectories(session_factory, 4)
    sid, _ = open_session(session_factory, "w", n_tasks=2)
    first = _next(session_factory, sid, POLICY)
    again = _next(session_factory, sid, POLICY)
    assert first is not None
    assert again is not None
    assert first.id == again.id


@pytest.mark.parametrize(("rate", "n_tasks", "expected"), [(0.25, 8, 2), (0.5, 6, 3), (0.0, 5, 0)])
def test_gold_tasks_come_at_the_configured_rate(
    session_factory: SessionFactory, rate: float, n_tasks: int, expected: int
) -> None:
    seed_trajectories(session_factory, 30, n_gold=10)
    policy = AssignmentPolicy(target=3, gold_rate=rate, reservation_s=600.0)
    for i in range(3):
        sid, _ = open_session(session_factory, f"w{i}", n_tasks=n_tasks)
        for _ in range(n_tasks):
            task = _next(session_factory, sid, policy)
            assert task is not None
            _submit(session_factory, sid, task)
        with session_factory() as session:
            gold = session.scalar(
                select(func.count())
                .select_from(Assignment)
                .where(Assignment.session_id == sid, Assignment.is_gold.is_(True))
            )
        assert gold == expected


def test_gold_slots_are_spread_over_sessions() -> None:
    positions = {
        tuple(p for p in range(10) if is_gold_slot(session_id, p, 0.2)) for session_id in range(40)
    }
    assert all(len(p) == 2 for p in positions)
    assert len(positions) >= 5  # not the same two positions for everyone


def test_an_expired_reservation_is_handed_out_again(session_factory: SessionFactory) -> None:
    (tid,) = seed_trajectories(session_factory, 1)
    policy = AssignmentPolicy(target=1, gold_rate=0.0, reservation_s=60.0)
    quitter, _ = open_session(session_factory, "quitter", n_tasks=1)
    other, _ = open_session(session_factory, "other", n_tasks=1)
    abandoned = _next(session_factory, quitter, policy)
    assert abandoned is not None
    assert abandoned.trajectory_id == tid
    assert _next(session_factory, other, policy, T0 + dt.timedelta(seconds=30)) is None
    later = _next(session_factory, other, policy, T0 + dt.timedelta(seconds=61))
    assert later is not None
    assert later.trajectory_id == tid
    with session_factory() as session:
        assert session.get_one(Assignment, abandoned.id).status is AssignmentStatus.expired
    # A late answer to the expired task is still kept.
    _submit(session_factory, quitter, abandoned, T0 + dt.timedelta(seconds=90))
    with session_factory() as session:
        assert session.scalar(select(func.count()).select_from(LabelSubmission)) == 1


def test_trajectories_without_a_video_wait(session_factory: SessionFactory) -> None:
    seed_trajectories(session_factory, 2, with_video=False)
    sid, _ = open_session(session_factory, "w", n_tasks=1)
    assert _next(session_factory, sid, POLICY) is None


def test_an_annotator_who_saw_the_least_loaded_gets_the_next_least(
    session_factory: SessionFactory,
) -> None:
    t0, t1, t2 = seed_trajectories(session_factory, 3)
    policy = AssignmentPolicy(target=10, gold_rate=0.0, reservation_s=600.0)
    alice, _ = open_session(session_factory, "alice", n_tasks=2)
    first = _next(session_factory, alice, policy)
    assert first is not None
    _submit(session_factory, alice, first)
    # Make the trajectory Alice labelled the least loaded: labels by others on the rest.
    labelled = first.trajectory_id
    rest = [t for t in (t0, t1, t2) if t != labelled]
    with transaction(session_factory) as session:
        importer = Annotator(source=AnnotatorSource.expert, external_id="import", n_gold_scored=0)
        session.add(importer)
        session.flush()
        for n, tid in zip((2, 3), rest, strict=True):
            session.add_all(
                LabelSubmission(
                    client_submission_id=f"import-{tid}-{i}",
                    annotator_id=importer.id,
                    trajectory_id=tid,
                    source=LabelSource.crowd,
                )
                for i in range(n)
            )
    assert _loads(session_factory, [labelled, *rest], T0) == {labelled: 1, rest[0]: 2, rest[1]: 3}
    again = _next(session_factory, alice, policy)
    assert again is not None
    assert again.trajectory_id == rest[0]  # the least loaded she has not seen
    bob, _ = open_session(session_factory, "bob", n_tasks=1)
    fresh = _next(session_factory, bob, policy)
    assert fresh is not None
    assert fresh.trajectory_id == labelled  # the least loaded of all
