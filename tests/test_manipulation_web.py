"""Manipulation scenes in the web system: migration 0009, storage, the readers that skip them.

A manipulation scene is an environment of category ``manipulation`` and its
held-object paths are trajectories (docs/manipulation.md), so every navigation
reader of ``Environment.spec`` must leave them out or refuse them by name.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import sqlalchemy as sa
from sqlalchemy import Engine, func, select
from sqlalchemy.exc import DataError, IntegrityError
from sqlalchemy.orm import selectinload

from app import migrate
from app.db import SessionFactory, transaction
from app.models import (
    Annotator,
    Assignment,
    Environment,
    EnvironmentCategory,
    LabelSource,
    LabelSubmission,
    Trajectory,
)
from app.models.base import JSONDoc
from app.services import (
    admin_envs,
    datasets,
    learning,
    manipulation,
    research,
    room_maps,
    simulation,
    world,
)
from app.services.errors import NotFound
from app.services.manipulation_sim import ManipulationCrowdSpec, simulate_manipulation_crowd
from app.settings import Settings
from tests.admin_fixtures import logged_in
from tests.crowd_fixtures import add_annotator, add_submission, seed_trajectories
from tests.helpers import run_planit
from tests.manipulation_fixtures import reachable_carry, reachable_scene

ENVIRONMENTS = sa.table(
    "environments",
    sa.column("id"),
    sa.column("category"),
    sa.column("name"),
    sa.column("description"),
    sa.column("spec", JSONDoc),
)
TRAJECTORIES = sa.table(
    "trajectories",
    sa.column("id"),
    sa.column("environment_id"),
    sa.column("waypoints", JSONDoc),
    sa.column("duration_s"),
    sa.column("length_m"),
    sa.column("speed_mps"),
    sa.column("source"),
)


#: Before 0009 "manipulation" breaks the CHECK (SQLite) or VARCHAR(11) (PostgreSQL).
REFUSED = (IntegrityError, DataError)


def _insert_environment(engine: Engine, env_id: str, category: str) -> None:
    with engine.begin() as conn:
        conn.execute(
            ENVIRONMENTS.insert().values(
                id=env_id, category=category, name=env_id, description="", spec={}
            )
        )


def _count(engine: Engine, table: str) -> int:
    with engine.connect() as conn:
        return int(conn.execute(sa.text(f"SELECT count(*) FROM {table}")).scalar_one())


def test_migration_admits_the_category_and_keeps_every_trajectory(bare_engine: Engine) -> None:
    migrate.upgrade(bare_engine, "0007")
    _insert_environment(bare_engine, "room", "bedroom")
    with bare_engine.begin() as conn:
        conn.execute(
            TRAJECTORIES.insert().values(
                id="room-t00",
                environment_id="room",
                waypoints=[[0, 0, 0, 0], [1, 0, 0, 2]],
                duration_s=2.0,
                length_m=1.0,
                speed_mps=0.5,
                source="sampled",
            )
        )
    with pytest.raises(REFUSED):
        _insert_environment(bare_engine, "scene", "manipulation")

    migrate.upgrade(bare_engine)
    # A table recreate would have cascaded the room's trajectory away (and its load row).
    assert (_count(bare_engine, "trajectories"), _count(bare_engine, "trajectory_loads")) == (1, 1)
    _insert_environment(bare_engine, "scene", "manipulation")
    with pytest.raises(IntegrityError):
        _insert_environment(bare_engine, "kitchen", "kitchen")

    migrate.downgrade(bare_engine, "0007")
    with bare_engine.connect() as conn:
        left = conn.execute(sa.text("SELECT id FROM environments")).scalars().all()
    assert left == ["room"]
    assert _count(bare_engine, "trajectories") == 1
    with pytest.raises(REFUSED):
        _insert_environment(bare_engine, "scene", "manipulation")
    migrate.upgrade(bare_engine)
    assert migrate.current_revision(bare_engine) == "0010"


def _seed(factory: SessionFactory) -> tuple[list[str], list[str]]:
    """A navigation room with two trajectories and a knife scene with two carries."""
    rooms = seed_trajectories(factory, 2)
    scene = reachable_scene("knife")
    with transaction(factory) as session:
        manipulation.add_scene(session, scene, seed=0)
        carries = manipulation.add_paths(
            session, scene.id, [reachable_carry(2.0), reachable_carry(3.0)], seed=0
        )
    return rooms, carries


def test_a_scene_and_its_paths_round_trip_through_the_database(
    session_factory: SessionFactory,
) -> None:
    _, carries = _seed(session_factory)
    with session_factory() as session:
        env = session.get_one(Environment, "manip-web")
        assert env.category is EnvironmentCategory.manipulation
        assert manipulation.scene_of(env) == reachable_scene("knife")
        assert env.description.startswith("The robot is carrying a knife (sharp) over a table.")
        assert "a laptop (electronic, fragile)" in env.description
        assert "1 person seated" in env.description
        stored = session.get_one(Trajectory, carries[1])
        path = manipulation.held_path(stored.waypoints)
        want = reachable_carry(3.0)
        for got, expected in zip(path.arrays(), want.arrays(), strict=True):
            np.testing.assert_allclose(got, expected)
        assert stored.duration_s == pytest.approx(3.0)
        assert stored.length_m == pytest.approx(np.linalg.norm([0.3, 0.5, 0.15]))
        with pytest.raises(world.NotNavigation, match="manipulation scene"):
            world.environment_spec(env)
        with pytest.raises(manipulation.NotManipulation):
            manipulation.scene_of(session.get_one(Environment, "test-room"))
        with pytest.raises(manipulation.NotManipulation, match="rows of 7"):
            manipulation.held_path([[0.0, 0.0, 0.0, 0.0]])


def test_navigation_readers_leave_manipulation_scenes_out(
    session_factory: SessionFactory, settings: Settings, tmp_path: Path
) -> None:
    rooms, carries = _seed(session_factory)
    annotator = add_annotator(session_factory, "a")
    add_submission(session_factory, annotator, carries[0], [(0.0, 1.5, "bad")])

    with transaction(session_factory) as session:
        # Learning: a bad stretch of a carry is no base path; nothing to fit yet.
        assert learning.snapshot(session, 10).rooms == []
        assert room_maps.rooms_to_publish(session, 5) == ["test-room"]
        assert [e.id for e in world.environments_without_trajectories(session)] == []
        # The research API's rooms.
        page, _ = research.environment_page(session, limit=10, cursor=None, category=None)
        assert [e.id for e in page] == ["test-room"]
        with pytest.raises(NotFound, match="manipulation scene"):
            research.get_environment(session, "manip-web")
        # The admin's room pages.
        assert [r.id for r in admin_envs.list_environments(session).rows] == ["test-room"]
        with pytest.raises(NotFound, match="manipulation scene"):
            admin_envs.environment_detail(session, "manip-web")
        # The dataset export: rooms, their trajectories, their labels only.
        counts = datasets.export_dataset(session, tmp_path / "export")
    assert counts["environments"] == 1
    assert counts["trajectories"] == len(rooms)
    assert counts["labels"] == 0
    exported = (tmp_path / "export" / "trajectories.jsonl").read_text().splitlines()
    assert {json.loads(line)["id"] for line in exported} == set(rooms)

    add_submission(session_factory, annotator, rooms[0], [(0.0, 1.0, "bad")])
    with session_factory() as session:
        snap = learning.snapshot(session, 10)
    assert len(snap.rooms) == 1
    assert len(snap.rooms[0][0]) == 10

    # The simulated (navigation) crowd labels the room's trajectories, not the carries.
    crowd = simulation.CrowdSpec(n_annotators=2, labels_per_trajectory=1, seed=0)
    simulation.simulate_crowd(session_factory, settings, crowd)
    with session_factory() as session:
        labelled = session.scalars(
            select(LabelSubmission.trajectory_id).where(LabelSubmission.trajectory_id.in_(carries))
        ).all()
        n = session.scalar(select(func.count()).select_from(LabelSubmission))
    assert labelled == [carries[0]]  # only the one added by hand
    assert n == 2 + len(rooms)


@pytest.mark.slow
def test_the_cli_generates_scenes_and_the_navigation_commands_refuse_them(
    engine: Engine, settings: Settings, session_factory: SessionFactory
) -> None:
    out = run_planit(
        settings,
        "manipulation",
        "generate",
        "--scenes",
        "2",
        "--paths",
        "2",
        "--held",
        "knife",
        "--held",
        "glass",
        "--seed",
        "4",
        "--grid-step",
        "0.3",
    )
    assert out.returncode == 0, out.stderr
    assert "stored 2 manipulation scenes with 4 paths" in out.stdout
    with session_factory() as session:
        envs = session.scalars(select(Environment).order_by(Environment.id)).all()
        assert [(e.id, e.spec["held"]["kind"]) for e in envs] == [
            ("manip-s4-000", "knife"),
            ("manip-s4-001", "glass_of_water"),
        ]
        assert envs[1].description.startswith("The robot is carrying a glass of water (liquid)")
        for env in envs:
            scene = manipulation.scene_of(env)
            for t in env.trajectories:
                positions, _, _ = manipulation.held_path(t.waypoints).arrays()
                lo, hi = (np.asarray(c) for c in scene.workspace)
                assert np.all(positions >= lo)
                assert np.all(positions <= hi)
    again = run_planit(settings, "manipulation", "generate", "--seed", "4", "--grid-step", "0.3")
    assert again.returncode == 1
    assert "already exists" in again.stderr

    simulated = run_planit(
        settings, "manipulation", "simulate", "--annotators", "3", "--labels-per-path", "1"
    )
    assert simulated.returncode == 0, simulated.stderr
    assert "stored 4 labels on 4 manipulation paths (0 already stored)" in simulated.stdout

    listed = run_planit(settings, "envs", "list")
    assert listed.returncode == 0, listed.stderr
    assert "manip-s4-000" in listed.stdout
    assert "manipulation" in listed.stdout
    drawn = run_planit(settings, "envs", "draw", "manip-s4-000", "--out", "/dev/null")
    assert drawn.returncode == 2
    assert "not a navigation room" in drawn.stderr


def test_a_simulated_crowd_labels_the_carries_through_the_labels_service(
    session_factory: SessionFactory, settings: Settings
) -> None:
    rooms, carries = _seed(session_factory)
    crowd = ManipulationCrowdSpec(n_annotators=4, labels_per_path=2, noise=0.0, seed=1)
    first = simulate_manipulation_crowd(session_factory, settings, crowd)
    assert (first.stored, first.replayed, first.trajectories) == (4, 0, 2)
    with session_factory() as session:
        subs = session.scalars(
            select(LabelSubmission).options(selectinload(LabelSubmission.segments))
        ).all()
        sources = {s.source for s in subs}
        ids = {a.external_id for a in session.scalars(select(Annotator))}
        assignments = session.scalar(select(func.count()).select_from(Assignment))
    assert sorted(s.trajectory_id for s in subs) == sorted(carries * 2)
    assert sources == {LabelSource.simulated}
    assert all(i.startswith("manip-pairs-") for i in ids)
    assert assignments == 4
    # What was judged is what was stored: the segments cover each video, in order.
    for sub in subs:
        spans = [(s.start_s, s.end_s) for s in sub.segments]
        assert spans == sorted(spans)
    assert sum(first.labels.values()) == sum(len(s.segments) for s in subs)
    assert first.labels["bad"] > 0  # the costliest tenth of the pooled waypoints is bad
    again = simulate_manipulation_crowd(session_factory, settings, crowd)
    assert (again.stored, again.replayed) == (0, 4)
    with pytest.raises(ValueError, match="unknown preference"):
        simulate_manipulation_crowd(
            session_factory, settings, ManipulationCrowdSpec(preference="nope")
        )
    assert rooms  # the navigation room's trajectories were not labelled
    with session_factory() as session:
        on_rooms = session.scalar(
            select(func.count())
            .select_from(LabelSubmission)
            .where(LabelSubmission.trajectory_id.in_(rooms))
        )
    assert on_rooms == 0


def test_the_pages_and_the_api_refuse_a_scene_by_name_and_show_its_paths(
    session_factory: SessionFactory, settings: Settings
) -> None:
    _, carries = _seed(session_factory)
    with logged_in(settings) as client:
        listing = client.get("/admin/environments")
        assert listing.status_code == 200
        assert "test-room" in listing.text
        assert "manip-web" not in listing.text
        page = client.get("/admin/environments/manip-web")
        assert page.status_code == 404
        assert "manipulation scene" in page.text
        assert client.get("/admin/environments/manip-web/drawing.png").status_code == 404
        # The trajectory pages are the crowd flow's and show a carry like any path.
        carry = client.get(f"/admin/trajectories/{carries[0]}")
        assert carry.status_code == 200, carry.text
        assert "knife at a table" in carry.text
        api = client.get("/api/v1/environments/manip-web")
        assert api.status_code == 404
        assert "manipulation scene, not a navigation room" in api.json()["detail"]
        rooms = client.get("/api/v1/environments").json()["items"]
        assert [r["id"] for r in rooms] == ["test-room"]
        cost = client.post(
            "/api/v1/cost", json={"environment_id": "manip-web", "waypoints": [[0.5, 0.5]]}
        )
        assert cost.status_code == 404
        assert "manipulation scene" in cost.json()["detail"]
