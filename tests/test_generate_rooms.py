"""Generating rooms into a database: ids that are stored already are found before any
room is generated (a clash costs a query, not the generation), and a rerun that skips
them generates only the new ones, the same rooms a whole run would give."""

from __future__ import annotations

import pytest
from sqlalchemy import select

from app.db import SessionFactory
from app.models import Environment
from app.services import data_jobs, world
from planit.dataset import environment_ids, generate_rooms


def _stored(factory: SessionFactory) -> dict[str, dict[str, object]]:
    with factory() as session:
        return {e.id: e.spec for e in session.scalars(select(Environment))}


def test_the_planned_ids_are_the_generated_ones() -> None:
    assert environment_ids(2, 1, seed=4) == [r.id for r in generate_rooms(2, 1, seed=4)]


def test_a_clash_is_refused_before_any_room_is_generated(
    session_factory: SessionFactory,
) -> None:
    data_jobs.generate_rooms(session_factory, 1, 0, seed=4)
    calls: list[tuple[int, int]] = []
    with pytest.raises(world.AlreadyExists, match=r"1 environment\(s\) already exist"):
        data_jobs.generate_rooms(
            session_factory, 2, 1, seed=4, progress=lambda d, t: calls.append((d, t))
        )
    assert calls == []  # not even the start of the bar
    assert list(_stored(session_factory)) == ["bedroom-s4-000"]


def test_skipping_stored_rooms_generates_only_the_new_ones(
    session_factory: SessionFactory,
) -> None:
    data_jobs.generate_rooms(session_factory, 1, 0, seed=4)
    calls: list[tuple[int, int]] = []
    done = data_jobs.generate_rooms(
        session_factory,
        2,
        1,
        seed=4,
        progress=lambda d, t: calls.append((d, t)),
        skip_existing=True,
    )
    assert done.already_there == ["bedroom-s4-000"]
    assert [r.id for r in done.stored] == ["bedroom-s4-001", "living-room-s4-000"]
    assert calls == [(0, 2), (1, 2), (2, 2)]
    whole = {r.id: r.spec.model_dump(mode="json") for r in generate_rooms(2, 1, seed=4)}
    assert _stored(session_factory) == whole
