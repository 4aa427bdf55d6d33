"""The dataset's JSON Lines files as streams, in bounded memory, for the export API.

Each stream yields the bytes of one chunk of lines at a time, exactly as
``planit data export`` writes them (docs/dataset.md): the same record
conversions (:mod:`app.services.world`, :func:`app.services.datasets.label_record`),
the same encoding, sorted by id in code-point order like ``sorted()``.

Rows are read by keyset pagination (``WHERE id > last ORDER BY id LIMIT n``),
each chunk in a short transaction of its own, so nothing grows with the table:
not the rows held, not a transaction (on SQLite every transaction takes the
write lock, so one open for a slow download would stop all writers). A row
added or removed while a stream runs appears, or not, according to whether
its id was already passed; none is repeated or skipped otherwise.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from sqlalchemy import Select, select
from sqlalchemy.orm import InstrumentedAttribute, Session, selectinload

from app.db import SessionFactory, transaction
from app.models import Annotator, Environment, GoldSegment, LabelSubmission, Trajectory
from app.services import datasets, world
from app.services.collation import code_point_order
from planit.dataset import encode_line

#: Rows read per chunk (per transaction).
CHUNK_ROWS = 200

#: The files the export API streams, by name.
EXPORT_FILES = ("environments.jsonl", "trajectories.jsonl", "labels.jsonl")


def _chunks(
    factory: SessionFactory,
    column: InstrumentedAttribute[str],
    base: Select[Any],
    lines: Callable[[Session, Sequence[Any]], list[str]],
    chunk_rows: int,
) -> Iterator[bytes]:
    after: str | None = None
    while True:
        with transaction(factory) as session:
            key = code_point_order(session, column)
            statement = base.order_by(key).limit(chunk_rows)
            if after is not None:
                statement = statement.where(key > after)
            rows = session.scalars(statement).all()
            if not rows:
                return
            text = "".join(line + "\n" for line in lines(session, rows))
            after = getattr(rows[-1], column.key)
        yield text.encode("utf-8")
        if len(rows) < chunk_rows:
            return


def environment_lines(factory: SessionFactory, *, chunk_rows: int = CHUNK_ROWS) -> Iterator[bytes]:
    """``environments.jsonl``, chunk by chunk."""

    def lines(_session: Session, rows: Sequence[Environment]) -> list[str]:
        return [encode_line(world.environment_record(e)) for e in rows]

    query = select(Environment).where(world.is_navigation())
    return _chunks(factory, Environment.id, query, lines, chunk_rows)


def trajectory_lines(factory: SessionFactory, *, chunk_rows: int = CHUNK_ROWS) -> Iterator[bytes]:
    """``trajectories.jsonl`` with each trajectory's gold segments, chunk by chunk."""

    def lines(session: Session, rows: Sequence[Trajectory]) -> list[str]:
        gold: dict[str, list[GoldSegment]] = defaultdict(list)
        for segment in session.scalars(
            select(GoldSegment).where(GoldSegment.trajectory_id.in_([t.id for t in rows]))
        ):
            gold[segment.trajectory_id].append(segment)
        return [encode_line(world.trajectory_record(t, gold[t.id])) for t in rows]

    query = select(Trajectory).where(world.on_navigation())
    return _chunks(factory, Trajectory.id, query, lines, chunk_rows)


def label_lines(factory: SessionFactory, *, chunk_rows: int = CHUNK_ROWS) -> Iterator[bytes]:
    """``labels.jsonl``: every submission with its segments and annotator, chunk by chunk."""

    def lines(session: Session, rows: Sequence[LabelSubmission]) -> list[str]:
        ids = {s.annotator_id for s in rows}
        found = session.scalars(select(Annotator).where(Annotator.id.in_(ids)))
        annotators = {a.id: a for a in found}
        return [encode_line(datasets.label_record(s, annotators[s.annotator_id])) for s in rows]

    return _chunks(
        factory,
        LabelSubmission.client_submission_id,
        select(LabelSubmission)
        .where(world.labels_on_navigation())
        .options(selectinload(LabelSubmission.segments)),
        lines,
        chunk_rows,
    )


#: The stream of each exported file.
STREAMS: dict[str, Callable[..., Iterator[bytes]]] = {
    "environments.jsonl": environment_lines,
    "trajectories.jsonl": trajectory_lines,
    "labels.jsonl": label_lines,
}
