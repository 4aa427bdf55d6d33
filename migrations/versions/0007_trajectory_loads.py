"""trajectory_loads: each trajectory's hand-out load, kept exact by triggers

Revision ID: 0007
Revises: 0008
Create Date: 2026-12-15 11:40:00.000000

It follows 0008 (the branches landed in that order): 0008 recreates
label_submissions on SQLite, so the triggers are created after it.

The triggers keep ``trajectory_loads`` in step with trajectories, assignments,
label_submissions, videos and gold_segments inside the writer's own
transaction. On SQLite, a later migration that *recreates* one of those tables
(``batch_alter_table`` with ``recreate``, e.g. to drop a column) drops its
triggers with it: such a migration must run ``create_triggers`` again
(tests/test_trajectory_loads.py checks every trigger exists at head).
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

#: The triggers, by name, on SQLite (PostgreSQL has one trigger per table).
SQLITE_TRIGGERS = (
    "trajectory_loads_trajectory_insert",
    "trajectory_loads_assignment_insert",
    "trajectory_loads_assignment_update",
    "trajectory_loads_assignment_delete",
    "trajectory_loads_submission_insert",
    "trajectory_loads_submission_update",
    "trajectory_loads_submission_delete",
    "trajectory_loads_video_change",
    "trajectory_loads_video_delete",
    "trajectory_loads_video_insert",
    "trajectory_loads_gold_change",
    "trajectory_loads_gold_delete",
    "trajectory_loads_gold_insert",
)
PG_TABLES = ("trajectories", "assignments", "label_submissions", "videos", "gold_segments")

# The same 60 bits of sha256 as app.db.trajectory_rank.
PG_RANK = "('x' || substr(encode(sha256(convert_to({id}, 'UTF8')), 'hex'), 1, 15))::bit(60)::bigint"

_SQLITE = [
    """CREATE TRIGGER trajectory_loads_trajectory_insert AFTER INSERT ON trajectories
    BEGIN
        INSERT INTO trajectory_loads (trajectory_id, load, is_gold, has_video, rank)
        VALUES (NEW.id, 0, 0, 0, planit_rank(NEW.id));
    END""",
    """CREATE TRIGGER trajectory_loads_assignment_insert AFTER INSERT ON assignments
    WHEN NEW.status = 'reserved'
    BEGIN
        UPDATE trajectory_loads SET load = load + 1 WHERE trajectory_id = NEW.trajectory_id;
    END""",
    """CREATE TRIGGER trajectory_loads_assignment_update
    AFTER UPDATE OF status, trajectory_id ON assignments
    WHEN (OLD.status = 'reserved') IS NOT (NEW.status = 'reserved')
        OR OLD.trajectory_id IS NOT NEW.trajectory_id
    BEGIN
        UPDATE trajectory_loads SET load = load - 1
        WHERE trajectory_id = OLD.trajectory_id AND OLD.status = 'reserved';
        UPDATE trajectory_loads SET load = load + 1
        WHERE trajectory_id = NEW.trajectory_id AND NEW.status = 'reserved';
    END""",
    """CREATE TRIGGER trajectory_loads_assignment_delete AFTER DELETE ON assignments
    WHEN OLD.status = 'reserved'
    BEGIN
        UPDATE trajectory_loads SET load = load - 1 WHERE trajectory_id = OLD.trajectory_id;
    END""",
    """CREATE TRIGGER trajectory_loads_submission_insert AFTER INSERT ON label_submissions
    WHEN NOT NEW.excluded AND NEW.source = 'crowd'
    BEGIN
        UPDATE trajectory_loads SET load = load + 1 WHERE trajectory_id = NEW.trajectory_id;
    END""",
    """CREATE TRIGGER trajectory_loads_submission_update
    AFTER UPDATE OF excluded, source, trajectory_id ON label_submissions
    WHEN (NOT OLD.excluded AND OLD.source = 'crowd')
        IS NOT (NOT NEW.excluded AND NEW.source = 'crowd')
        OR OLD.trajectory_id IS NOT NEW.trajectory_id
    BEGIN
        UPDATE trajectory_loads SET load = load - 1
        WHERE trajectory_id = OLD.trajectory_id AND NOT OLD.excluded AND OLD.source = 'crowd';
        UPDATE trajectory_loads SET load = load + 1
        WHERE trajectory_id = NEW.trajectory_id AND NOT NEW.excluded AND NEW.source = 'crowd';
    END""",
    """CREATE TRIGGER trajectory_loads_submission_delete AFTER DELETE ON label_submissions
    WHEN NOT OLD.excluded AND OLD.source = 'crowd'
    BEGIN
        UPDATE trajectory_loads SET load = load - 1 WHERE trajectory_id = OLD.trajectory_id;
    END""",
    """CREATE TRIGGER trajectory_loads_video_insert AFTER INSERT ON videos
    BEGIN
        UPDATE trajectory_loads SET has_video = 1 WHERE trajectory_id = NEW.trajectory_id;
    END""",
    """CREATE TRIGGER trajectory_loads_video_delete AFTER DELETE ON videos
    BEGIN
        UPDATE trajectory_loads
        SET has_video = EXISTS (SELECT 1 FROM videos WHERE trajectory_id = OLD.trajectory_id)
        WHERE trajectory_id = OLD.trajectory_id;
    END""",
    """CREATE TRIGGER trajectory_loads_video_change AFTER UPDATE OF trajectory_id ON videos
    BEGIN
        UPDATE trajectory_loads
        SET has_video = EXISTS (SELECT 1 FROM videos WHERE trajectory_id = OLD.trajectory_id)
        WHERE trajectory_id = OLD.trajectory_id;
        UPDATE trajectory_loads SET has_video = 1 WHERE trajectory_id = NEW.trajectory_id;
    END""",
    """CREATE TRIGGER trajectory_loads_gold_insert AFTER INSERT ON gold_segments
    BEGIN
        UPDATE trajectory_loads SET is_gold = 1 WHERE trajectory_id = NEW.trajectory_id;
    END""",
    """CREATE TRIGGER trajectory_loads_gold_delete AFTER DELETE ON gold_segments
    BEGIN
        UPDATE trajectory_loads
        SET is_gold = EXISTS (SELECT 1 FROM gold_segments WHERE trajectory_id = OLD.trajectory_id)
        WHERE trajectory_id = OLD.trajectory_id;
    END""",
    """CREATE TRIGGER trajectory_loads_gold_change AFTER UPDATE OF trajectory_id ON gold_segments
    BEGIN
        UPDATE trajectory_loads
        SET is_gold = EXISTS (SELECT 1 FROM gold_segments WHERE trajectory_id = OLD.trajectory_id)
        WHERE trajectory_id = OLD.trajectory_id;
        UPDATE trajectory_loads SET is_gold = 1 WHERE trajectory_id = NEW.trajectory_id;
    END""",
]

_PG_FUNCTIONS = {
    "trajectories": f"""
        INSERT INTO trajectory_loads (trajectory_id, load, is_gold, has_video, rank)
        VALUES (NEW.id, 0, false, false, {PG_RANK.format(id="NEW.id")});
        RETURN NULL;""",
    "assignments": """
        IF TG_OP <> 'INSERT' THEN
            IF OLD.status = 'reserved' THEN
                UPDATE trajectory_loads SET load = load - 1
                WHERE trajectory_id = OLD.trajectory_id;
            END IF;
        END IF;
        IF TG_OP <> 'DELETE' THEN
            IF NEW.status = 'reserved' THEN
                UPDATE trajectory_loads SET load = load + 1
                WHERE trajectory_id = NEW.trajectory_id;
            END IF;
        END IF;
        RETURN NULL;""",
    "label_submissions": """
        IF TG_OP <> 'INSERT' THEN
            IF NOT OLD.excluded AND OLD.source = 'crowd' THEN
                UPDATE trajectory_loads SET load = load - 1
                WHERE trajectory_id = OLD.trajectory_id;
            END IF;
        END IF;
        IF TG_OP <> 'DELETE' THEN
            IF NOT NEW.excluded AND NEW.source = 'crowd' THEN
                UPDATE trajectory_loads SET load = load + 1
                WHERE trajectory_id = NEW.trajectory_id;
            END IF;
        END IF;
        RETURN NULL;""",
    "videos": """
        IF TG_OP <> 'INSERT' THEN
            UPDATE trajectory_loads
            SET has_video = EXISTS (SELECT 1 FROM videos WHERE trajectory_id = OLD.trajectory_id)
            WHERE trajectory_id = OLD.trajectory_id;
        END IF;
        IF TG_OP <> 'DELETE' THEN
            UPDATE trajectory_loads SET has_video = true WHERE trajectory_id = NEW.trajectory_id;
        END IF;
        RETURN NULL;""",
    "gold_segments": """
        IF TG_OP <> 'INSERT' THEN
            UPDATE trajectory_loads
            SET is_gold = EXISTS (
                SELECT 1 FROM gold_segments WHERE trajectory_id = OLD.trajectory_id)
            WHERE trajectory_id = OLD.trajectory_id;
        END IF;
        IF TG_OP <> 'DELETE' THEN
            UPDATE trajectory_loads SET is_gold = true WHERE trajectory_id = NEW.trajectory_id;
        END IF;
        RETURN NULL;""",
}

# Which writes fire each PostgreSQL trigger (the rest cannot change a load).
_PG_EVENTS = {
    "trajectories": "INSERT",
    "assignments": "INSERT OR DELETE OR UPDATE OF status, trajectory_id",
    "label_submissions": "INSERT OR DELETE OR UPDATE OF excluded, source, trajectory_id",
    "videos": "INSERT OR DELETE OR UPDATE OF trajectory_id",
    "gold_segments": "INSERT OR DELETE OR UPDATE OF trajectory_id",
}


def create_triggers() -> None:
    """Create the triggers that keep trajectory_loads exact (both databases)."""
    if op.get_bind().dialect.name == "sqlite":
        for ddl in _SQLITE:
            op.execute(ddl)
        return
    for table, body in _PG_FUNCTIONS.items():
        op.execute(
            f"CREATE FUNCTION trajectory_loads_on_{table}() RETURNS trigger "
            f"LANGUAGE plpgsql AS $$\nBEGIN{body}\nEND\n$$"
        )
        op.execute(
            f"CREATE TRIGGER trajectory_loads_on_{table} AFTER {_PG_EVENTS[table]} "
            f"ON {table} FOR EACH ROW EXECUTE FUNCTION trajectory_loads_on_{table}()"
        )


def drop_triggers() -> None:
    """Drop what :func:`create_triggers` made."""
    if op.get_bind().dialect.name == "sqlite":
        for name in SQLITE_TRIGGERS:
            op.execute(f"DROP TRIGGER IF EXISTS {name}")
        return
    for table in PG_TABLES:
        op.execute(f"DROP TRIGGER IF EXISTS trajectory_loads_on_{table} ON {table}")
        op.execute(f"DROP FUNCTION IF EXISTS trajectory_loads_on_{table}()")


def recount() -> None:
    """Fill trajectory_loads from the tables it summarises (rows for every trajectory)."""
    sqlite = op.get_bind().dialect.name == "sqlite"
    rank = "planit_rank(id)" if sqlite else PG_RANK.format(id="id")
    op.execute(
        "INSERT INTO trajectory_loads (trajectory_id, load, is_gold, has_video, rank) "
        f"SELECT id, 0, false, false, {rank} FROM trajectories "
        "WHERE id NOT IN (SELECT trajectory_id FROM trajectory_loads)"
    )
    op.execute(
        """UPDATE trajectory_loads SET
        load = (SELECT count(*) FROM label_submissions s
                WHERE s.trajectory_id = trajectory_loads.trajectory_id
                  AND NOT s.excluded AND s.source = 'crowd')
             + (SELECT count(*) FROM assignments a
                WHERE a.trajectory_id = trajectory_loads.trajectory_id
                  AND a.status = 'reserved'),
        is_gold = EXISTS (SELECT 1 FROM gold_segments g
                          WHERE g.trajectory_id = trajectory_loads.trajectory_id),
        has_video = EXISTS (SELECT 1 FROM videos v
                            WHERE v.trajectory_id = trajectory_loads.trajectory_id)"""
    )


def upgrade() -> None:
    op.create_table(
        "trajectory_loads",
        sa.Column("trajectory_id", sa.String(length=64), nullable=False),
        sa.Column("load", sa.Integer(), nullable=False),
        sa.Column("is_gold", sa.Boolean(), nullable=False),
        sa.Column("has_video", sa.Boolean(), nullable=False),
        sa.Column("rank", sa.BigInteger(), nullable=False),
        sa.ForeignKeyConstraint(
            ["trajectory_id"],
            ["trajectories.id"],
            name=op.f("fk_trajectory_loads_trajectory_id_trajectories"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("trajectory_id", name=op.f("pk_trajectory_loads")),
    )
    op.create_index(
        "ix_trajectory_loads_handout",
        "trajectory_loads",
        ["has_video", "is_gold", "load", "rank"],
        unique=False,
    )
    create_triggers()
    recount()


def downgrade() -> None:
    drop_triggers()
    op.drop_index("ix_trajectory_loads_handout", table_name="trajectory_loads")
    op.drop_table("trajectory_loads")
