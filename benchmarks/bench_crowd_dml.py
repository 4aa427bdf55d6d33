"""The crowd's writes as ORM-enabled DML against the same writes in Core (app.services.core_dml).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_crowd_dml.py \\
        --database-url sqlite:////tmp/load-2k.db [--rounds 15 --per-round 200]

On a ``benchmarks/load_setup.py`` database (it is only read: every round rolls
back), times each pair of ways to make one write of the hot path, in
alternating rounds so both meet the same machine, and prints the median cost
per statement and the ratio Core / ORM:

- reserving a task: ``insert(Assignment).returning(Assignment)`` (the ORM's
  bulk insert) against :func:`app.services.core_dml.insert_persistent`;
- expiring reservations: ``update(Assignment)`` against ``update`` of its table;
- completing a session: setting the attributes and flushing against a Core
  ``UPDATE`` and ``set_committed_value``, as
  :func:`app.services.annotators.complete_session` does.
"""

from __future__ import annotations

import argparse
import datetime as dt
import statistics
import time
from collections.abc import Callable
from typing import Any

from sqlalchemy import insert, select, update
from sqlalchemy.orm import Session
from sqlalchemy.orm.attributes import set_committed_value

from app.db import build_engine, build_session_factory
from app.models import (
    Annotator,
    AnnotatorSource,
    Assignment,
    AssignmentStatus,
    LabelingSession,
    SessionStatus,
    TrajectoryLoad,
)
from app.services import assignment
from app.services.core_dml import insert_persistent, update_by_id
from app.settings import Settings

Write = Callable[[Session, int], Any]


def _reservation(labeling: LabelingSession, trajectory_id: str, now: dt.datetime) -> dict[str, Any]:
    return {
        "session_id": labeling.id,
        "annotator_id": labeling.annotator_id,
        "trajectory_id": trajectory_id,
        "position": 0,
        "is_gold": False,
        "status": AssignmentStatus.reserved,
        "reserved_at": now,
        "expires_at": now + dt.timedelta(minutes=10),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--database-url", required=True)
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--per-round", type=int, default=200)
    args = parser.parse_args()

    engine = build_engine(Settings(database_url=args.database_url))
    factory = build_session_factory(engine)
    now = dt.datetime.now(dt.UTC)
    with factory() as session:
        trajectory_ids = list(
            session.scalars(select(TrajectoryLoad.trajectory_id).limit(args.per_round))
        )
    if len(trajectory_ids) < args.per_round:
        raise SystemExit(f"{args.database_url} holds fewer than {args.per_round} trajectories")

    def open_session(session: Session) -> LabelingSession:
        annotator = Annotator(
            source=AnnotatorSource.anonymous, external_id="bench", n_gold_scored=0
        )
        session.add(annotator)
        session.flush()
        labeling = LabelingSession(
            annotator_id=annotator.id,
            status=SessionStatus.active,
            n_tasks=5,
            consented_at=now,
            created_at=now,
        )
        session.add(labeling)
        session.flush()
        return labeling

    orm_reserve = insert(Assignment).returning(Assignment)
    orm_expire = (
        update(Assignment)
        .where(Assignment.status == AssignmentStatus.reserved, Assignment.expires_at <= now)
        .values(status=AssignmentStatus.expired)
        .execution_options(synchronize_session=False)
    )

    def pairs(labeling: LabelingSession) -> dict[str, tuple[Write, Write]]:
        def reserve_orm(session: Session, i: int) -> Any:
            row = _reservation(labeling, trajectory_ids[i], now)
            return session.scalars(orm_reserve, [row]).one()

        def reserve_core(session: Session, i: int) -> Any:
            return insert_persistent(
                session, Assignment, _reservation(labeling, trajectory_ids[i], now)
            )

        def complete_orm(session: Session, i: int) -> None:
            labeling.status = SessionStatus.completed if i % 2 else SessionStatus.active
            labeling.completed_at = now
            session.flush()

        def complete_core(session: Session, i: int) -> None:
            status = SessionStatus.completed if i % 2 else SessionStatus.active
            session.execute(
                update_by_id(LabelingSession, ("status", "completed_at")),
                {"row_id": labeling.id, "status": status, "completed_at": now},
            )
            set_committed_value(labeling, "status", status)
            set_committed_value(labeling, "completed_at", now)

        return {
            "reserve a task (INSERT ... RETURNING)": (reserve_orm, reserve_core),
            "expire reservations (UPDATE)": (
                lambda session, i: session.execute(orm_expire),
                lambda session, i: assignment.expire_reservations(session, now),
            ),
            "complete a session (UPDATE)": (complete_orm, complete_core),
        }

    timings: dict[str, tuple[list[float], list[float]]] = {}
    for _ in range(args.rounds):
        for way in (0, 1):
            with factory() as session:
                labeling = open_session(session)
                for name, pair in pairs(labeling).items():
                    write = pair[way]
                    start = time.perf_counter()
                    for i in range(args.per_round):
                        write(session, i)
                    per_call = (time.perf_counter() - start) / args.per_round
                    timings.setdefault(name, ([], []))[way].append(per_call)
                session.rollback()

    print(f"{args.database_url}: {args.rounds} alternating rounds of {args.per_round} per way")
    print(f"{'write':40s} {'ORM µs':>9s} {'Core µs':>9s} {'Core / ORM':>11s}")
    for name, (orm, core) in timings.items():
        orm_us, core_us = 1e6 * statistics.median(orm), 1e6 * statistics.median(core)
        print(f"{name:40s} {orm_us:9.1f} {core_us:9.1f} {core_us / orm_us:11.2f}")


if __name__ == "__main__":
    main()
